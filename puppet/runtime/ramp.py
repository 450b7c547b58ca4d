"""Minimum-jerk ramps between two poses at a capped joint speed.

Why minimum jerk: it starts and ends with zero velocity and acceleration, so a servo
moving from wherever it happens to be to the first frame of a dance (or back to rest)
never jerks. Its profile is ``s(u) = 10 u^3 - 15 u^4 + 6 u^5`` for ``u`` in [0, 1], whose
peak speed is ``15/8`` times the mean speed. The duration is chosen from the joint that
has the farthest to go so that its *peak* speed equals the cap; every other joint moves
slower. Sampled at the loop rate, the largest step between two frames is then at most
``cap / rate`` (the peak speed times one period), so no step exceeds the cap.
"""

from __future__ import annotations

import math

import numpy as np

PEAK_OVER_MEAN = 15.0 / 8.0
DEFAULT_RAMP_SPEED_RAD_S = 1.5


def min_jerk(u: np.ndarray) -> np.ndarray:
    """The minimum-jerk position profile on [0, 1] (clipped outside)."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10.0 + u * (-15.0 + 6.0 * u))


def ramp_duration(start: np.ndarray, end: np.ndarray, speed_cap_rad_s: float) -> float:
    """Shortest min-jerk duration (s) whose peak joint speed stays at ``speed_cap_rad_s``."""
    if not speed_cap_rad_s > 0:
        raise ValueError(f"ramp speed cap must be positive, got {speed_cap_rad_s!r} rad/s")
    distance = float(np.max(np.abs(np.asarray(end, float) - np.asarray(start, float)), initial=0))
    return PEAK_OVER_MEAN * distance / speed_cap_rad_s


def min_jerk_ramp(
    start: np.ndarray,
    end: np.ndarray,
    speed_cap_rad_s: float,
    rate_hz: float,
    min_duration_s: float = 0.0,
) -> np.ndarray:
    """Frames (K, J) at ``rate_hz`` going from ``start`` (excluded) to ``end`` (included).

    K is at least 1 so the end pose is always sent; with ``start == end`` and no minimum
    duration the ramp is just the end pose. Every step between consecutive frames (and
    from ``start`` to the first frame) is at most ``speed_cap_rad_s / rate_hz`` on every
    joint.
    """
    start = np.asarray(start, dtype=float)
    end = np.asarray(end, dtype=float)
    if start.shape != end.shape:
        raise ValueError(f"ramp poses differ in shape: {start.shape} vs {end.shape}")
    duration = max(ramp_duration(start, end, speed_cap_rad_s), min_duration_s)
    steps = max(1, math.ceil(duration * rate_hz - 1e-9))
    u = np.arange(1, steps + 1, dtype=float) / steps
    s = min_jerk(u)[:, None]
    frames = start[None, :] + s * (end - start)[None, :]
    frames[-1] = end
    return frames
