"""Fixtures for the verb tests: one cached simulation per (verb, settings), and the
measurements the tests make on trajectories (periods, onsets, moving phases...)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from types import SimpleNamespace

import numpy as np
import pytest

from sim.engine import Simulation
from sim.model import load_model
from sim.trajectory import Trajectory


def crossings(t: np.ndarray, x: np.ndarray, level: float = 0.0, rising: bool = True) -> np.ndarray:
    """Times (interpolated) at which x crosses `level` upward (or downward)."""
    s = np.asarray(x, dtype=float) - level
    if rising:
        idx = np.flatnonzero((s[:-1] < 0) & (s[1:] >= 0))
    else:
        idx = np.flatnonzero((s[:-1] > 0) & (s[1:] <= 0))
    return t[idx] + (t[idx + 1] - t[idx]) * (-s[idx]) / (s[idx + 1] - s[idx])


def period(t: np.ndarray, x: np.ndarray, level: float | None = None) -> float:
    """Mean interval between upward crossings of `level` (default: the mean)."""
    level = float(np.mean(x)) if level is None else level
    c = crossings(t, x, level)
    assert len(c) >= 2, "fewer than two crossings: no period to measure"
    return float(np.mean(np.diff(c)))


def dominant_frequency(t: np.ndarray, x: np.ndarray) -> float:
    """Frequency (Hz) of the largest peak of the (zero-padded, windowed) spectrum."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    n = len(x)
    pad = 16 * n
    spectrum = np.abs(np.fft.rfft(x * np.hanning(n), pad))
    freqs = np.fft.rfftfreq(pad, float(t[1] - t[0]))
    spectrum[0] = 0.0
    return float(freqs[int(np.argmax(spectrum))])


def speeds(traj: Trajectory, particle: str) -> np.ndarray:
    """(F-1,) speed in m/s between frames."""
    p = traj.position(particle)
    return np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(traj.t)


def moving(traj: Trajectory, particle: str, threshold: float = 0.02) -> np.ndarray:
    """(F-1,) True where the particle moves faster than `threshold` m/s."""
    return speeds(traj, particle) > threshold


def starts(traj: Trajectory, particle: str, threshold: float = 0.02) -> np.ndarray:
    """Times at which the particle starts moving (rest -> motion)."""
    mv = moving(traj, particle, threshold)
    idx = np.flatnonzero(~mv[:-1] & mv[1:]) + 1
    return traj.t[idx]


def onset(traj: Trajectory, particle: str, distance: float) -> float:
    """First time the particle is `distance` m away from where it started."""
    p = traj.position(particle)
    gone = np.linalg.norm(p - p[0], axis=1)
    away = gone >= distance
    assert away.any(), f"{particle} never moved {distance} m"
    k = int(np.argmax(away))
    if k == 0:
        return float(traj.t[0])
    frac = (distance - gone[k - 1]) / (gone[k] - gone[k - 1])  # interpolated between frames
    return float(traj.t[k - 1] + frac * (traj.t[k] - traj.t[k - 1]))


@pytest.fixture(scope="session")
def run():
    """run(name, duration, rate=1000, sets=None, tempo=None, quality=()) -> Trajectory,
    cached for the session so that each verb setting is simulated once."""
    cache: dict[tuple, Trajectory] = {}

    def _run(
        name: str,
        duration: float,
        rate: float = 1000.0,
        sets: Mapping[str, float] | None = None,
        tempo: float | None = None,
        quality: Sequence[str] = (),
    ) -> Trajectory:
        key = (name, duration, rate, tuple(sorted((sets or {}).items())), tempo, tuple(quality))
        if key not in cache:
            model = load_model(name, dict(sets or {}), tempo, tuple(quality))
            cache[key] = Simulation(model).run(duration, rate)
        return cache[key]

    return _run


@pytest.fixture(scope="session")
def measure() -> SimpleNamespace:
    return SimpleNamespace(
        crossings=crossings,
        period=period,
        dominant_frequency=dominant_frequency,
        speeds=speeds,
        moving=moving,
        starts=starts,
        onset=onset,
    )
