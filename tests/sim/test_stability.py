"""The stability check: exact for one mass, reduced mass for a free pair, contacts counted."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim import stability
from sim.engine import Simulation
from sim.errors import ModelError
from sim.model import Model, model_from_document


def build(doc: dict) -> Model:
    return model_from_document(doc, origin="verb:test")


def one_mass(dt: float, k: float = 1000.0, z: float = 2.0, m: float = 0.5) -> dict:
    return {
        "model": {"dt": dt},
        "mass": [
            {"name": "wall", "fixed": True, "position": [0.0, 0.0, 0.0]},
            {"name": "bob", "mass": m, "position": [0.01, 0.0, 0.0]},
        ],
        "link": [
            {
                "kind": "spring",
                "between": ["wall", "bob"],
                "stiffness": k,
                "damping": z,
                "rest_length": 0.0,
            }
        ],
    }


def test_one_mass_bound_is_the_exact_limit_of_the_scheme():
    k, z, m = 1000.0, 2.0, 0.5
    limit = stability.largest_dt(k, z, m)
    assert k * limit**2 + 2 * z * limit == pytest.approx(4 * m)
    # just below: runs and stays bounded; just above: refused
    sim = Simulation(build(one_mass(0.995 * limit)))
    traj = sim.run(2000 * 0.995 * limit)
    assert np.abs(traj.position("bob")[-200:]).max() < 0.01  # decays, does not grow
    with pytest.raises(ModelError, match="unstable") as info:
        Simulation(build(one_mass(1.005 * limit)))
    message = str(info.value)
    assert "mass 'bob'" in message and "spring wall-bob k=1000" in message
    quoted = float(message.split("largest stable dt is ")[1].split(" s")[0])
    assert 0.99 * limit < quoted < limit


def test_the_refused_model_really_diverges():
    """What the check refuses is not a false alarm: without it, the scheme blows up."""
    k, z, m = 1000.0, 2.0, 0.5
    dt = 1.01 * stability.largest_dt(k, z, m)
    x, xp = 0.01, 0.01
    a, b = 2 - (k * dt * dt + z * dt) / m, -(1 - z * dt / m)
    for _ in range(2000):
        x, xp = a * x + b * xp, x
    assert abs(x) > 1.0


def test_free_pair_uses_the_reduced_mass():
    k, m = 5000.0, 0.2  # two equal free masses: mu = m / 2
    doc = {
        "model": {"dt": 0.001},
        "mass": [
            {"name": "a", "mass": m, "position": [0.0, 0.0, 0.0]},
            {"name": "b", "mass": m, "position": [0.1, 0.0, 0.0]},
        ],
        "link": [{"kind": "spring", "between": ["a", "b"], "stiffness": k}],
    }
    mu = m / 2
    assert stability.largest_stable_dt(build(doc)) == pytest.approx(2 * math.sqrt(mu / k))
    doc["model"]["dt"] = 2.02 * math.sqrt(mu / k)
    with pytest.raises(ModelError, match=r"mass 'a'.*mass 'b'"):
        Simulation(build(doc))


def test_contacts_count_even_while_inactive():
    doc = one_mass(0.001, k=10.0, z=0.0, m=0.01)
    doc["link"].append(
        {"kind": "contact", "between": ["wall", "bob"], "threshold": 0.001, "stiffness": 1e5}
    )
    with pytest.raises(ModelError, match="contact wall-bob"):
        Simulation(build(doc))
