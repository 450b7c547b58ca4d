"""The documented example (docs/examples/) loads, runs, and does what the docs say."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sim.engine import Simulation
from sim.model import load_model
from sim.trajectory import Trajectory

EXAMPLES = Path(__file__).resolve().parents[2] / "docs" / "examples"
SALSA = EXAMPLES / "salsa-sketch.toml"


def test_salsa_sketch_composes_three_parts():
    model = load_model(SALSA)
    assert {n.split(".")[0] for n in model.names} == {"sway", "squat", "arm"}
    assert model.landmarks["pelvis"] == "sway.basin"
    assert model.landmarks["knee_r"] == "squat.knee"
    assert model.params["sway.radius"] == 0.05 and model.params["sway.bpm"] == 100.0
    traj = Simulation(model).run(3.0, 100.0)
    basin = traj.position("sway.basin")
    # the sway circles once per beat (100 BPM: 0.6 s); the driven hip follows its rhythm
    angle = np.unwrap(np.arctan2(basin[:, 1], basin[:, 0]))
    turns = (angle[-1] - angle[0]) / (2 * np.pi)
    assert 4.0 < abs(turns) < 6.0
    hip = traj.position("squat.hip")
    assert np.ptp(hip[:, 1]) > 0.02  # moved sideways by the basin (cross-part link)
    # the superposed arm is independent: same motion as develop.toml run alone
    alone = Simulation(load_model(EXAMPLES / "develop.toml")).run(3.0, 100.0)
    assert np.allclose(traj.position("arm.hand"), alone.position("hand"), atol=1e-12)
    # damping is the only loss
    assert np.diff(traj.total).max() <= 1e-9 * traj.total[0]


def test_simulate_prints_a_summary_and_writes_files(cli, tmp_path):
    status, out, err = cli("simulate", SALSA, "--duration", "2", "--rate", "100")
    assert (status, err) == (0, "")
    assert "salsa sketch" in out and "landmark pelvis" in out and "201 frames" in out
    first = out.splitlines()[0]  # counts in words a person reads, plurals included
    model = load_model(SALSA)
    springs = len(model.springs)
    assert springs > 1 and f"{springs} springs" in first, first
    status, out, err = cli(
        "simulate", SALSA, "--duration", "1", "--set", "bpm=120", "--out", tmp_path / "salsa.npz"
    )
    assert status == 0 and "wrote 1001 frames" in out
    traj = Trajectory.load(tmp_path / "salsa.npz")
    assert traj.meta["params"]["bpm"] == 120.0 and traj.meta["params"]["sway.bpm"] == 120.0


def test_tempo_sets_the_parameter_the_file_declares():
    model = load_model(SALSA, tempo=150.0)
    assert model.params["bpm"] == 150.0 and model.params["sway.bpm"] == 150.0
    assert model.tempo == 150.0
    # one circle per beat: omega = 2 pi 150 / 60
    assert model.params["sway.omega"] == np.float64(2 * np.pi * 150.0 / 60.0)
