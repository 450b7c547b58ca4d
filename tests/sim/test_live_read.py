"""`Simulation.landmarks`: the live loop's cheap read equals the frame stream's landmarks."""

from __future__ import annotations

import numpy as np
import pytest

from sim.engine import Simulation
from sim.errors import ModelError
from sim.model import load_model, model_from_document


def test_landmarks_read_equals_the_frames_landmarks_at_every_step():
    a, b = Simulation(load_model("salsa")), Simulation(load_model("salsa"))
    frames = b.frames()
    for _ in range(50):
        expected = next(frames).landmarks()
        got = a.landmarks()
        assert got.keys() == expected.keys() and len(got) >= 10
        for name in got:
            assert np.array_equal(got[name], expected[name])
        a.step()
    got = a.landmarks()
    a.step()
    assert not np.array_equal(a.landmarks()["pelvis"], got["pelvis"])  # copies, not views


def test_landmarks_read_refuses_a_diverged_state():
    doc = {
        "model": {"name": "blow-up", "dt": 0.001},
        "mass": [
            {"name": "m", "mass": 1.0, "position": [1.79e308, 0, 0], "velocity": [1e308, 0, 0]},
        ],
        "landmarks": {"pelvis": "m"},
    }
    sim = Simulation(model_from_document(doc, origin="test"))
    with np.errstate(over="ignore", invalid="ignore"):
        sim.step(20)  # x grows by 1e305 a step: past the largest float
        with pytest.raises(ModelError, match="diverged"):
            sim.landmarks()
