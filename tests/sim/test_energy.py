"""Energy: no drift without damping over 1e5 steps, never rising with damping."""

from __future__ import annotations

import numpy as np

from sim.engine import Simulation
from sim.model import Model, model_from_document


def build(doc: dict) -> Model:
    return model_from_document(doc, origin="verb:test")


def network(damping: float, rest_length: float | None) -> dict:
    """Five free masses and a fixed point joined by a closed web of springs, set moving."""
    rng = np.random.default_rng(7)
    masses = [{"name": "ground", "fixed": True, "position": [0.0, 0.0, 0.0]}]
    for k in range(5):
        masses.append(
            {
                "name": f"m{k}",
                "mass": 0.5 + 0.3 * k,
                "position": [0.2 * np.cos(k), 0.2 * np.sin(k), 0.1 * k],
                "velocity": list(rng.normal(0.0, 0.3, 3)),
            }
        )
    pairs = [
        ("ground", "m0"),
        ("m0", "m1"),
        ("m1", "m2"),
        ("m2", "m3"),
        ("m3", "m4"),
        ("m4", "m0"),
        ("m1", "m3"),
        ("ground", "m2"),
    ]
    links = []
    for a, b in pairs:
        link = {"kind": "spring", "between": [a, b], "stiffness": 150.0, "damping": damping}
        if rest_length is not None:
            link["rest_length"] = rest_length
        links.append(link)
    return {"model": {"dt": 0.001}, "mass": masses, "link": links}


def test_undamped_linear_network_conserves_the_scheme_energy_over_1e5_steps():
    sim = Simulation(build(network(0.0, 0.0)))
    traj = sim.run(100.0, 100.0)  # 1e5 steps, 1e4 frames
    assert sim.steps == 100_000
    e0 = traj.total[0]
    # the time-centred energy is an exact invariant of the scheme for linear links
    assert np.abs(traj.total - e0).max() < 1e-9 * e0
    # and the motion really exchanges energy between kinetic and potential
    assert np.ptp(traj.kinetic) > 0.3 * e0


def test_undamped_network_with_rest_lengths_stays_bounded_without_drift():
    sim = Simulation(build(network(0.0, None)))  # rest lengths = initial lengths
    traj = sim.run(100.0, 100.0)
    e0 = traj.total[0]
    assert np.abs(traj.total - e0).max() < 1e-3 * e0
    # the O((omega dt)^2) ripple of a nonlinear network does not grow: no drift
    first, last = traj.total[:1000] - e0, traj.total[-1000:] - e0
    assert abs(last.mean() - first.mean()) < 1e-4 * e0
    assert np.abs(last).max() < 3 * np.abs(first).max()
    assert np.ptp(traj.kinetic) > 0.3 * e0


def test_energy_never_rises_with_damping():
    sim = Simulation(build(network(0.4, 0.0)))
    traj = sim.run(20.0)  # every step
    rises = np.diff(traj.total)
    assert rises.max() <= 1e-12 * traj.total[0]
    assert traj.total[-1] < 0.2 * traj.total[0]  # damping did take energy out


def test_damped_contact_bounce_loses_energy_and_never_gains():
    """A ball dropped onto a contact buffer (with gravity): only damping loses energy."""
    doc = {
        "model": {"dt": 0.0005, "gravity": [0.0, 0.0, -9.81]},
        "mass": [
            {"name": "floor", "fixed": True, "position": [0.0, 0.0, 0.0]},
            {"name": "ball", "mass": 0.2, "position": [0.0, 0.0, 0.3]},
        ],
        "link": [
            {
                "kind": "contact",
                "between": ["floor", "ball"],
                "threshold": 0.1,
                "stiffness": 2000.0,
                "damping": 0.5,
            }
        ],
    }
    sim = Simulation(build(doc))
    traj = sim.run(3.0)
    z = traj.position("ball")[:, 2]
    assert z.min() < 0.1  # it reached the buffer
    assert (np.diff(np.sign(np.diff(z))) < 0).sum() >= 2  # and bounced, more than once
    assert np.diff(traj.total).max() <= 1e-6 * abs(traj.total[0])
    assert traj.total[-1] < traj.total[0] - 0.01
