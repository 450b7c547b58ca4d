"""The emulated horn's motion: a trapezoidal profile planned in closed form.

A Dynamixel in position mode does not jump to Goal Position: its profile generator plans
a velocity trapezoid (Profile Acceleration up, Profile Velocity cruise, symmetric down),
re-planned from the current trajectory state on every new goal, and the motor follows that
trajectory with a small lag. Planning the segments once per goal and evaluating them in
closed form keeps the emulator's per-packet cost constant and makes "reaches the goal in
the time the profile predicts" exact rather than a function of the emulator's step.

Units here are raw ticks and seconds (ticks/s, ticks/s^2); the servo converts registers.
"""

from __future__ import annotations

import math
from typing import NamedTuple

INFINITE_ACCEL = 1.0e9  # ticks/s^2 for Profile Acceleration 0 ("infinite": a velocity step)


class Segment(NamedTuple):
    """Constant acceleration from (t0, p0, v0) for ``duration`` seconds (a tuple: cheap)."""

    t0: float
    p0: float
    v0: float
    a: float
    duration: float

    def at(self, t: float) -> tuple[float, float]:
        dt = t - self.t0
        return self.p0 + self.v0 * dt + 0.5 * self.a * dt * dt, self.v0 + self.a * dt


_segment = tuple.__new__  # builds a Segment without NamedTuple's argument handling (hot path)


def _advance(p: float, v: float, a: float, dur: float) -> tuple[float, float]:
    return p + v * dur + 0.5 * a * dur * dur, v + a * dur


def plan(t0: float, p0: float, v0: float, target: float, vmax: float, amax: float) -> list[Segment]:
    """Segments taking the trajectory from (p0, v0) at t0 to rest at ``target``.

    Handles moving away from the target (brake first), arriving too fast to stop (brake
    through, come back) and starting above ``vmax`` (slow to ``vmax`` first).
    """
    segments: list[Segment] = []
    t, p, v = t0, p0, v0
    vmax = max(vmax, 1e-9)
    amax = max(amax, 1e-9)
    for _ in range(4):  # at most: brake, (overshoot brake), slow to vmax, then the trapezoid
        d = target - p
        if abs(d) < 1e-9 and abs(v) < 1e-9:
            return segments
        s = 1.0 if d > 0 else -1.0 if d < 0 else (-1.0 if v > 0 else 1.0)
        u = v * s  # speed toward the target
        if u < 0 or u * u / (2 * amax) > abs(d) + 1e-9:
            # Moving away, or too fast to stop in time: brake to rest, then plan again.
            a = -amax if v > 0 else amax
            dur = abs(v) / amax
            segments.append(Segment(t, p, v, a, dur))
            p, v = _advance(p, v, a, dur)
            v = 0.0
            t += dur
            continue
        if u > vmax:
            dur = (u - vmax) / amax
            a = -s * amax
            segments.append(Segment(t, p, v, a, dur))
            p, v = _advance(p, v, a, dur)
            t += dur
            u = vmax
        dist = abs(target - p)
        vpeak = min(vmax, math.sqrt(max(0.0, (2 * amax * dist + u * u) / 2)))
        vpeak = max(vpeak, u)
        t1 = (vpeak - u) / amax
        d1 = (vpeak * vpeak - u * u) / (2 * amax)
        t3 = vpeak / amax
        d3 = vpeak * vpeak / (2 * amax)
        d2 = max(0.0, dist - d1 - d3)
        t2 = d2 / vpeak if vpeak > 0 else 0.0
        v = s * u
        a1 = s * amax
        if t1 > 0:  # accelerate
            segments.append(_segment(Segment, (t, p, v, a1, t1)))
            p += v * t1 + 0.5 * a1 * t1 * t1
            v += a1 * t1
            t += t1
        if t2 > 0:  # cruise
            segments.append(_segment(Segment, (t, p, v, 0.0, t2)))
            p += v * t2
            t += t2
        if t3 > 0:  # brake to rest at the target
            segments.append(_segment(Segment, (t, p, v, -a1, t3)))
        return segments
    return segments


class Profile:
    """A planned move: evaluate position and velocity at any time; exact at the end."""

    __slots__ = ("end_time", "kind", "segments", "target")

    def __init__(self, segments: list[Segment], target: float, kind: int):
        self.segments = segments
        self.target = target
        self.kind = kind  # Moving Status bits 4-5: 0 step, 1 rectangle, 2 triangle, 3 trapezoid
        self.end_time = segments[-1].t0 + segments[-1].duration if segments else -math.inf

    @classmethod
    def hold(cls, position: float) -> Profile:
        return cls([], position, 0)

    def at(self, t: float) -> tuple[float, float, bool]:
        """(position, velocity, done) at time t."""
        if t >= self.end_time:
            return self.target, 0.0, True
        for seg in self.segments:
            if t < seg.t0 + seg.duration:
                if t < seg.t0:
                    return seg.p0, seg.v0, False
                p, v = seg.at(t)
                return p, v, False
        return self.target, 0.0, True


def trapezoid_time(distance: float, vmax: float, amax: float) -> float:
    """Duration of a rest-to-rest move: what tests and the driver compare against."""
    distance = abs(distance)
    if distance == 0:
        return 0.0
    if vmax * vmax / amax >= distance:  # triangle: never reaches vmax
        return 2 * math.sqrt(distance / amax)
    return distance / vmax + vmax / amax
