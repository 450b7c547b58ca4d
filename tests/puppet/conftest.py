"""Fixtures for the puppet description, kinematics and calibration tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from puppet.description import LANDMARKS, Description, load_description
from puppet.fk import fk

HERE = Path(__file__).parent


@pytest.fixture(scope="session")
def dancer() -> Description:
    return load_description("dancer")


def landmarks_of(description: Description, angles: np.ndarray) -> dict[str, np.ndarray]:
    """The landmark points of poses, as a model with the puppet's own shape would give them."""
    return {k: v for k, v in fk(description, angles).items() if k in LANDMARKS}


def level_foot_poses(description: Description, n: int, seed: int) -> np.ndarray:
    """Random poses inside every limit, the rest pose first, ankles keeping the foot level
    (the only foot pitch the mapper produces)."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(description.min_rad, description.max_rad, size=(4 * n, len(description.joints)))
    i = description.index
    for s in "lr":
        q[:, i[f"ankle_{s}"]] = -(q[:, i[f"hip_pitch_{s}"]] + q[:, i[f"knee_{s}"]])
    ok = np.all((q >= description.min_rad) & (q <= description.max_rad), axis=1)
    return np.vstack([description.rest[None], q[ok][:n]])


@pytest.fixture(scope="session", name="landmarks_of")
def _landmarks_of_fixture():
    return landmarks_of


@pytest.fixture(scope="session", name="level_foot_poses")
def _level_foot_poses_fixture():
    return level_foot_poses
