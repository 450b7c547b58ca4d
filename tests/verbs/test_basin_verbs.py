"""Basin-triggered verbs (paper section 4): the behaviour the paper describes, measured."""

from __future__ import annotations

import numpy as np
import pytest

from sim.verbs.basin import hip_yaw


def self_intersections(xy: np.ndarray) -> int:
    """Number of crossings between non-adjacent segments of a polyline."""
    a, b = xy[:-1], xy[1:]
    n = len(a)
    d = b - a
    i, j = np.triu_indices(n, k=2)
    p, r, q, s = a[i], d[i], a[j], d[j]
    den = r[:, 0] * s[:, 1] - r[:, 1] * s[:, 0]
    ok = np.abs(den) > 1e-15
    qp = q - p
    t = np.where(ok, (qp[:, 0] * s[:, 1] - qp[:, 1] * s[:, 0]) / np.where(ok, den, 1), -1)
    u = np.where(ok, (qp[:, 0] * r[:, 1] - qp[:, 1] * r[:, 0]) / np.where(ok, den, 1), -1)
    hit = ok & (t >= 0) & (t < 1) & (u >= 0) & (u < 1)
    return int(hit.sum())


# ----------------------------------------------------------------------------- sway


def test_sway_circle_traces_a_near_circle(run):
    traj = run("sway", 2.0, 100.0, {"shape": 0})
    xy = traj.position("basin")[:, :2]
    centre = xy.mean(axis=0)
    radius = np.linalg.norm(xy - centre, axis=1)
    assert radius.std() / radius.mean() < 0.01
    assert radius.mean() == pytest.approx(0.06, rel=0.05)
    assert self_intersections(xy[:100]) == 0  # one cycle, open: no crossing


def test_sway_eight_crosses_itself_at_the_centre_twice_per_cycle(run, measure):
    traj = run("sway", 2.0, 200.0, {"shape": 1})
    t, p = traj.t, traj.position("basin")
    x, y = p[:, 0], p[:, 1]
    cycle = slice(0, 201)  # one lateral cycle at 120 BPM (1 s)
    # forward-back at twice the lateral rate: two forward-back cycles per side-to-side one
    lateral = measure.crossings(t, y, 0.0, rising=True)
    forward = measure.crossings(t, x, float(np.mean(x[cycle])), rising=True)
    assert np.mean(np.diff(forward[:3])) == pytest.approx(np.mean(np.diff(lateral)) / 2, rel=0.05)
    assert self_intersections(p[cycle, :2]) >= 1
    # both passages through y = 0 of a cycle happen at the crossing point of the eight
    t_up = measure.crossings(t[cycle], y[cycle], 0.0, rising=True)
    t_down = measure.crossings(t[cycle], y[cycle], 0.0, rising=False)
    passes = np.concatenate([t_up, t_down])
    assert len(passes) >= 2
    x_at = np.interp(passes, t, x)
    assert np.ptp(x_at) < 0.1 * np.ptp(x[cycle])


def test_sway_u_swings_along_a_cup(run):
    traj = run("sway", 3.0, 100.0, {"shape": 2})
    p = traj.position("basin")
    x, y = p[:, 0], p[:, 1]
    # the hip goes back and forth along one curve: x is a parabola of y, behind at the ends
    coeffs = np.polyfit(y, x, 2)
    fit = np.polyval(coeffs, y)
    r2 = 1.0 - np.sum((x - fit) ** 2) / np.sum((x - x.mean()) ** 2)
    assert r2 > 0.9
    assert coeffs[0] < 0  # the ends of the U are pulled back
    assert np.ptp(y) > 0.1 and np.ptp(x) > 0.01


@pytest.mark.parametrize("shape", [0, 1, 2])
def test_sway_period_follows_the_tempo(run, measure, shape):
    traj = run("sway", 5.0, 1000.0, {"shape": shape}, tempo=100.0)
    measured = measure.period(traj.t, traj.position("basin")[:, 1], 0.0)
    assert measured == pytest.approx(2 * 60.0 / 100.0, rel=0.01)


def test_sway_energy_is_conserved(run):
    traj = run("sway", 2.0, 100.0, {"shape": 0})
    assert np.ptp(traj.total) < 1e-9 * abs(traj.total[0])


# ----------------------------------------------------------------------------- squat down


def test_squat_knee_goes_down_and_out_then_settles(run):
    traj = run("squat-down", 5.0, 100.0)
    hip, knee, foot = (traj.position(n) for n in ("hip", "knee", "foot"))
    lowest = int(np.argmin(hip[:, 2]))
    assert hip[lowest, 2] < hip[0, 2] - 0.1  # the hip descends under its weight
    assert knee[lowest, 2] < knee[0, 2] - 0.05  # the knee is pushed down...
    out0 = abs(knee[0, 1] - hip[0, 1])
    assert abs(knee[lowest, 1] - hip[0, 1]) > out0 + 0.1  # ...and outward
    # then a static balance at the documented depth
    last = traj.t > 4.5
    assert np.abs(np.diff(hip[last], axis=0)).max() / 0.01 < 2e-3
    assert hip[-1, 2] == pytest.approx(0.9 - 0.15, abs=0.005)
    # the leg keeps its length: thigh and shin within 1 %
    for a, b in ((hip, knee), (knee, foot)):
        length = np.linalg.norm(a - b, axis=1)
        assert np.abs(length / length[0] - 1.0).max() < 0.01


def test_squat_energy_never_rises(run):
    traj = run("squat-down", 5.0, 100.0)
    assert np.all(np.diff(traj.total) <= 1e-9)
    assert traj.total[-1] < traj.total[0]


def test_squat_bounce_follows_the_tempo(run, measure):
    traj = run("squat-down", 4.0, 1000.0, tempo=100.0)
    z = traj.position("hip")[:, 2]
    assert measure.period(traj.t, z, z[-1]) == pytest.approx(1.2, rel=0.01)


# ----------------------------------------------------------------------------- develop


def test_develop_wave_reaches_each_segment_later(run, measure):
    fluid = run("develop", 4.0, 1000.0, {"style": 0})
    times = [measure.onset(fluid, n, 0.002) for n in ("elbow", "hand", "finger")]
    assert times[0] < times[1] < times[2]
    assert times[2] - times[1] > 0.01  # a soft wave: visibly later at the finger
    # the jerky (rigid-like) arm: the elbow first, then hand and finger at once
    jerky = run("develop", 4.0, 1000.0, {"style": 1})
    rigid = [measure.onset(jerky, n, 0.002) for n in ("elbow", "hand", "finger")]
    assert rigid[0] < rigid[1]
    assert abs(rigid[2] - rigid[1]) < 0.002


def _jerk_rms(traj, particle: str) -> float:
    dt = float(traj.t[1] - traj.t[0])
    jerk = np.diff(traj.position(particle), n=3, axis=0) / dt**3
    return float(np.sqrt(np.mean(np.sum(jerk**2, axis=1))))


def test_develop_jerky_has_more_finger_jerk_than_fluid(run):
    fluid = _jerk_rms(run("develop", 4.0, 1000.0, {"style": 0}), "finger")
    jerky = _jerk_rms(run("develop", 4.0, 1000.0, {"style": 1}), "finger")
    assert jerky > 3.0 * fluid


@pytest.mark.parametrize("style", [0, 1])
def test_develop_period_follows_the_tempo(run, measure, style):
    traj = run("develop", 8.0, 1000.0, {"style": style}, tempo=100.0)
    measured = measure.period(traj.t, traj.position("elbow")[:, 2])
    assert measured == pytest.approx(4 * 60.0 / 100.0, rel=0.01)


# ----------------------------------------------------------------------------- turn


def _axis_share(traj) -> float:
    """Where on the hip line (0 right hip, 1 left hip) the point that moves least is."""
    hl, hr = traj.position("hip_l")[:, :2], traj.position("hip_r")[:, :2]
    shares = np.linspace(-0.5, 1.5, 401)
    rms = []
    for s in shares:
        p = hr + s * (hl - hr)
        rms.append(np.sqrt(np.mean(np.sum((p - p.mean(axis=0)) ** 2, axis=1))))
    return float(shares[int(np.argmin(rms))])


def test_turn_hip_yaw_oscillates(run, measure):
    traj = run("turn", 3.0, 100.0)
    yaw = hip_yaw(traj.position("hip_l"), traj.position("hip_r"))
    assert yaw[0] == pytest.approx(0.1, rel=0.02)
    assert len(measure.crossings(traj.t, yaw, 0.0, rising=False)) >= 3
    assert yaw.min() < -0.08  # it twists back past the rest pose: a torsion


def test_turn_axis_is_central_or_on_the_heavier_side(run):
    equal = _axis_share(run("turn", 3.0, 100.0))
    left = _axis_share(run("turn", 3.0, 100.0, {"heavy_side": 1}))
    right = _axis_share(run("turn", 3.0, 100.0, {"heavy_side": -1}))
    assert equal == pytest.approx(0.5, abs=0.03)
    assert left > 0.6
    assert right < 0.4
    assert left - 0.5 == pytest.approx(0.5 - right, abs=0.03)  # mirror images


@pytest.mark.parametrize("heavy", [0, 1])
def test_turn_period_follows_the_tempo(run, measure, heavy):
    traj = run("turn", 5.0, 1000.0, {"heavy_side": heavy}, tempo=100.0)
    yaw = hip_yaw(traj.position("hip_l"), traj.position("hip_r"))
    assert measure.period(traj.t, yaw, 0.0) == pytest.approx(1.2, rel=0.01)


def test_damped_verbs_keep_the_tempo(run, measure):
    """With damping the stiffness comes from the damped discrete relation."""
    sway = run("sway", 5.0, 1000.0, {"damping": 20.0}, tempo=100.0)
    y = sway.position("basin")[:, 1]
    assert np.abs(y[-500:]).max() < 0.01 * np.abs(y[:500]).max()  # it really is damped
    assert measure.period(sway.t, y, 0.0) == pytest.approx(1.2, rel=0.01)
    turn = run("turn", 5.0, 1000.0, {"damping_ratio": 0.1}, tempo=100.0)
    yaw = hip_yaw(turn.position("hip_l"), turn.position("hip_r"))
    assert np.abs(yaw[-500:]).max() < 0.2 * np.abs(yaw[:500]).max()
    assert measure.period(turn.t, yaw, 0.0) == pytest.approx(1.2, rel=0.01)
