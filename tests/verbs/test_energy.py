"""Energy behaves as the engine promises: conserved without damping, never rising with it."""

from __future__ import annotations

import numpy as np
import pytest

UNDAMPED = [
    ("sway", {"shape": 0}),
    ("sway", {"shape": 1}),
    ("sway", {"shape": 2}),
    ("turn", {}),
    ("foot-step", {}),
    ("walk", {}),
    ("half-turns", {}),
    ("swinging-steps", {}),
    ("waltz", {}),
]


@pytest.mark.parametrize(("name", "sets"), UNDAMPED)
def test_undamped_verbs_keep_their_energy(run, name, sets):
    traj = run(name, 6.0, 100.0, sets)
    # exact (1e-12) for linear springs and exchanges; a bounded ripple for rest lengths
    assert np.ptp(traj.total) < 1e-5 * abs(traj.total[0])


@pytest.mark.parametrize("name", ["squat-down", "develop", "salsa"])
def test_damped_verbs_only_lose_energy(run, name):
    traj = run(name, 6.0, 100.0)
    scale = abs(traj.total[0])
    assert np.all(np.diff(traj.total) <= 1e-6 * scale)
    assert traj.total[-1] < traj.total[0]
