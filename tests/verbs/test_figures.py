"""Figures (paper section 6): salsa and waltz, composed from the verbs with [[part]]."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from sim.model import load_model

# ----------------------------------------------------------------------------- salsa


@pytest.fixture(scope="module")
def salsa(run):
    return run("salsa", 12.0, 100.0, tempo=100.0)


def test_salsa_is_built_from_the_verbs(salsa):
    names = set(salsa.names)
    assert {"sway.basin", "leg_l.hip", "leg_r.knee", "arm_l.elbow", "arm_r.finger"} <= names
    assert salsa.landmarks["pelvis"] == "sway.basin"
    assert salsa.landmarks["knee_l"] == "leg_l.knee"
    assert salsa.landmarks["hand_r"] == "arm_r.hand"
    # the arms are superposed: no link joins them to the rest of the body
    model = load_model("salsa")
    for group in model.links.values():
        for a, b in zip(group.i, group.j, strict=True):
            arm_a = model.names[a].startswith("arm_")
            arm_b = model.names[b].startswith("arm_")
            assert arm_a == arm_b or (model.fixed[a] or model.fixed[b])


def test_salsa_knees_share_the_sway_frequency(salsa, measure):
    t = salsa.t
    lm = salsa.landmark_positions()
    basin = measure.dominant_frequency(t, lm["pelvis"][:, 1])
    assert basin == pytest.approx(100.0 / 60.0 / 2.0, rel=0.02)
    for knee in ("knee_l", "knee_r"):
        assert measure.dominant_frequency(t, lm[knee][:, 1]) == pytest.approx(basin, rel=0.02)
        assert np.ptp(lm[knee][:, 1]) > 0.05  # the knees really swing


def test_salsa_arms_keep_their_own_rhythm(salsa, measure):
    t = salsa.t
    lm = salsa.landmark_positions()
    basin = measure.dominant_frequency(t, lm["pelvis"][:, 1])
    arm_rate = 90.0 / 60.0 / 4.0  # the default arm_bpm, 4 beats per development
    for elbow in ("elbow_l", "elbow_r"):
        f = measure.dominant_frequency(t, lm[elbow][:, 2])
        assert f == pytest.approx(arm_rate, rel=0.03)
        assert abs(f - basin) > 0.3 * basin


def test_salsa_period_follows_the_tempo(salsa, measure):
    y = salsa.landmark_positions()["pelvis"][:, 1]
    assert measure.period(salsa.t, y, 0.0) == pytest.approx(1.2, rel=0.01)


# ----------------------------------------------------------------------------- waltz


def placements(traj, beat: float, count: int) -> np.ndarray:
    """(count, 4) feet positions (xR, yR, xL, yL) at the middle of each beat."""
    rate = 1.0 / float(traj.t[1] - traj.t[0])
    rows = []
    for k in range(count):
        i = round((k + 0.5) * beat * rate)
        r = traj.position("steps.foot_r")[i, :2]
        left = traj.position("steps.foot_l")[i, :2]
        rows.append(np.concatenate([r, left]))
    return np.array(rows)


@pytest.mark.parametrize("bpm", [120.0, 84.0])
def test_waltz_six_distinct_placements_closing_on_itself(run, bpm):
    beat = 60.0 / bpm
    traj = run("waltz", 12 * beat + 0.1, 1000.0, tempo=bpm)
    p = placements(traj, beat, 12)
    first = p[:6]
    for a, b in itertools.combinations(range(6), 2):
        assert np.linalg.norm(first[a] - first[b]) > 0.04, (a, b)
    assert np.abs(p[6:] - first).max() < 0.005  # the basic step closes on itself


def test_waltz_feet_alternate(run):
    beat = 0.5
    traj = run("waltz", 12 * beat + 0.1, 1000.0, tempo=120.0)
    anchors_x = (0.0, 0.3)
    sides = []
    for row in placements(traj, beat, 6):
        out_r = abs(row[0] - anchors_x[0])
        out_l = abs(row[2] - anchors_x[1])
        sides.append("R" if out_r > out_l else "L")
        assert min(out_r, out_l) < 0.01  # one foot is placed while the other swings
    assert sides == ["R", "L"] * 3


def test_waltz_rhythms_follow_the_tempo(run, measure):
    traj = run("waltz", 8.0, 1000.0, tempo=100.0)
    beat = 0.6
    xr = traj.position("steps.foot_r")[:, 0]
    yr = traj.position("steps.foot_r")[:, 1] - traj.position("steps.foot_r")[0, 1]
    assert measure.period(traj.t, xr, 0.05) == pytest.approx(2 * beat, rel=0.01)
    assert measure.period(traj.t, yr, 0.03) == pytest.approx(3 * beat, rel=0.01)
