"""The paper's virtual momentum exchange: exact momentum, elastic energy, once per crossing."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.engine import Simulation
from sim.model import Model, model_from_document


def build(doc: dict) -> Model:
    return model_from_document(doc, origin="verb:test")


def foot_and_medium(m_foot: float, m_medium: float, transfer: str = "full") -> dict:
    """Section 5.1: a foot with a velocity, a medium at rest, Dr < distance < Da."""
    return {
        "model": {"dt": 0.001},
        "mass": [
            {
                "name": "foot",
                "mass": m_foot,
                "position": [0.0, 0.0, 0.0],
                "velocity": [0.5, 0.0, 0.0],
            },
            {"name": "medium", "mass": m_medium, "position": [0.2, 0.0, 0.0]},
        ],
        "link": [
            {
                "kind": "exchange",
                "between": ["foot", "medium"],
                "repulsive": 0.1,
                "attractive": 0.3,
                "axes": "x",
                "transfer": transfer,
            }
        ],
    }


def velocities_per_step(sim: Simulation, steps: int) -> np.ndarray:
    out = np.empty((steps, len(sim.model.names), 3))
    for k in range(steps):
        sim.step()
        out[k] = sim.velocities()
    return out


def test_equal_masses_hand_over_the_whole_velocity_at_dr_and_da_once_per_crossing():
    sim = Simulation(build(foot_and_medium(1.0, 1.0)))
    v = velocities_per_step(sim, 2500)
    foot, medium = v[:, 0, 0], v[:, 1, 0]
    # at every step exactly one of the two moves, with the whole 0.5 m/s
    assert np.allclose(np.maximum(foot, medium), 0.5, atol=1e-9)
    assert np.allclose(np.minimum(foot, medium), 0.0, atol=1e-9)
    fired = sim.exchanges_fired
    kinds = [kind for _, _, kind in fired]
    # foot reaches Dr (0.1 m) after 0.2 s; the medium then gets away to Da (0.3 m) in
    # 0.4 s and hands the motion back, and so on: one exchange per crossing, alternating
    assert kinds[:6] == ["repulsive", "attractive"] * 3
    times = np.array([t for t, _, _ in fired])
    assert times[0] == pytest.approx(0.2, abs=2e-3)
    assert np.allclose(np.diff(times), 0.4, atol=3e-3)
    assert len(fired) == sim.exchange_count == 6  # 2.5 s: crossings at 0.2, 0.6, ..., 2.2 s
    handovers = np.flatnonzero(np.diff(foot > 0.25))
    assert len(handovers) == len(fired)


@pytest.mark.parametrize("transfer", ["full", "normal"])
def test_unequal_masses_conserve_momentum_exactly_and_energy(transfer: str):
    doc = foot_and_medium(1.3, 0.45, transfer)
    doc["mass"][0]["velocity"] = [0.5, 0.2, -0.1]
    doc["mass"][1]["velocity"] = [-0.1, 0.05, 0.3]
    doc["mass"][1]["position"] = [0.2, 0.03, 0.0]
    doc["link"][0]["axes"] = "xyz"
    model = build(doc)
    sim = Simulation(model)
    v = velocities_per_step(sim, 3000)
    assert len(sim.exchanges_fired) >= 2
    momentum = np.einsum("n,fnk->fk", model.mass, v)
    assert np.abs(momentum - momentum[0]).max() < 1e-12
    kinetic = 0.5 * np.einsum("n,fnk,fnk->f", model.mass, v, v)
    assert np.abs(kinetic - kinetic[0]).max() < 1e-10 * kinetic[0]
    # the motion did change hands (not a no-op)
    assert np.abs(v - v[0]).max() > 0.05


def test_full_transfer_swaps_all_components_even_when_measured_on_one_axis():
    """Half turns step over step: the foot stops entirely, the medium takes its Y motion."""
    doc = foot_and_medium(1.0, 1.0)
    doc["mass"][0]["velocity"] = [0.5, 0.3, 0.0]
    sim = Simulation(build(doc))
    sim.step(250)  # past the Dr crossing at 0.2 s
    v = sim.velocities()
    assert np.allclose(v[0], 0.0, atol=1e-9)
    assert np.allclose(v[1], [0.5, 0.3, 0.0], atol=1e-9)


def test_exchange_with_a_fixed_point_reverses_the_mass():
    doc = foot_and_medium(1.0, 1.0)
    doc["mass"][1] = {"name": "medium", "fixed": True, "position": [0.2, 0.0, 0.0]}
    sim = Simulation(build(doc))
    sim.step(250)
    assert np.allclose(sim.velocities()[0], [-0.5, 0.0, 0.0], atol=1e-9)
    assert np.allclose(sim.velocities()[1], 0.0)
    assert len(sim.exchanges_fired) == 1


def test_exchange_energy_is_in_the_frames():
    sim = Simulation(build(foot_and_medium(1.0, 1.0)))
    traj = sim.run(2.0, 100.0)
    assert np.allclose(traj.total, 0.125, rtol=1e-9)
    assert np.allclose(traj.potential, 0.0)


@settings(max_examples=25, deadline=None)
@given(
    m_a=st.floats(0.05, 20.0),
    m_b=st.floats(0.05, 20.0),
    v_a=st.tuples(*[st.floats(-2.0, 2.0)] * 3),
    approach=st.tuples(st.floats(0.3, 2.0), st.floats(-0.02, 0.02), st.floats(-0.02, 0.02)),
    transfer=st.sampled_from(["full", "normal"]),
    axes=st.sampled_from(["x", "xy", "xyz"]),
)
def test_any_exchange_conserves_momentum_and_energy(m_a, m_b, v_a, approach, transfer, axes):
    """Random masses, velocities, axes: the pair approaches, so Dr is crossed."""
    doc = foot_and_medium(m_a, m_b, transfer)
    doc["mass"][0]["velocity"] = list(v_a)
    doc["mass"][1]["velocity"] = [a - r for a, r in zip(v_a, approach, strict=True)]
    doc["mass"][1]["position"] = [0.2, 0.05, -0.03]
    doc["link"][0]["axes"] = axes
    model = build(doc)
    sim = Simulation(model)
    v0 = sim.velocities().copy()
    sim.step(1000)
    assert sim.exchanges_fired
    v = sim.velocities()
    scale = max(float(np.abs(model.mass[:, None] * v0).sum()), 1.0)
    assert np.abs(model.mass @ v - model.mass @ v0).max() < 1e-12 * scale
    e0 = 0.5 * np.einsum("n,nk,nk->", model.mass, v0, v0)
    e1 = 0.5 * np.einsum("n,nk,nk->", model.mass, v, v)
    assert abs(e1 - e0) <= 1e-10 * e0
