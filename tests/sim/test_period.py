"""Periods match the exact discrete formula k dt^2 / mu = 2 (1 - cos(omega dt))."""

from __future__ import annotations

import math

import numpy as np

from sim.engine import Simulation
from sim.model import Model, model_from_document


def build(doc: dict) -> Model:
    return model_from_document(doc, origin="verb:test")


def discrete_period(k: float, mu: float, dt: float) -> float:
    return 2.0 * math.pi * dt / math.acos(1.0 - k * dt * dt / (2.0 * mu))


def measured_period(t: np.ndarray, signal: np.ndarray) -> float:
    """Mean period from upward zero crossings, linearly interpolated."""
    s = signal - signal.mean()
    up = np.flatnonzero((s[:-1] < 0) & (s[1:] >= 0))
    crossings = t[up] - s[up] * (t[up + 1] - t[up]) / (s[up + 1] - s[up])
    return float(np.diff(crossings).mean())


def test_mass_on_spring_to_fixed_point():
    # omega dt = 0.3: the continuous period is off by 0.37 %, the discrete one is exact
    k, m, dt = 8930.0, 10.0, 0.01
    doc = {
        "model": {"dt": dt},
        "mass": [
            {"name": "anchor", "fixed": True, "position": [0.0, 0.0, 1.0]},
            {"name": "bob", "mass": m, "position": [0.05, 0.0, 1.0]},
        ],
        "link": [
            {
                "kind": "spring",
                "between": ["anchor", "bob"],
                "stiffness": k,
                "rest_length": 0.0,
                "axes": "x",
            }
        ],
    }
    traj = Simulation(build(doc)).run(40.0)
    period = measured_period(traj.t, traj.position("bob")[:, 0])
    expected = discrete_period(k, m, dt)
    assert abs(period / expected - 1) < 1e-3
    assert abs(period / (2 * math.pi * math.sqrt(m / k)) - 1) > 2e-3  # not the continuous


def test_two_free_masses_oscillate_at_the_reduced_mass_period():
    k, m1, m2, dt = 600.0, 2.0, 3.0, 0.01
    mu = m1 * m2 / (m1 + m2)
    doc = {
        "model": {"dt": dt},
        "mass": [
            {"name": "a", "mass": m1, "position": [0.0, 0.0, 0.0]},
            {"name": "b", "mass": m2, "position": [0.54, 0.0, 0.0]},
        ],
        "link": [{"kind": "spring", "between": ["a", "b"], "stiffness": k, "rest_length": 0.5}],
    }
    traj = Simulation(build(doc)).run(30.0)
    gap = traj.position("b")[:, 0] - traj.position("a")[:, 0]
    period = measured_period(traj.t, gap)
    expected = discrete_period(k, mu, dt)
    assert abs(period / expected - 1) < 1e-3
    assert abs(period / (2 * math.pi * math.sqrt(mu / k)) - 1) > 1e-3
    # free-free: the centre of mass does not move
    com = (m1 * traj.position("a") + m2 * traj.position("b")) / (m1 + m2)
    assert np.abs(com - com[0]).max() < 1e-12
