"""Clocks the runtime measures with (one place, so every figure uses the same ones).

``wall_ns`` is the monotonic high-resolution clock the scheduler's deadlines live on;
``cpu_ns`` is this thread's CPU time, which separates work done from time spent waiting
for the wire or the scheduler.
"""

from __future__ import annotations

import time

wall_ns = time.perf_counter_ns
cpu_ns = time.thread_time_ns


class Stopwatch:
    """Accumulate wall and CPU time per named section ("sim", "ik", "bus", "record").

    Why both: the bus section is mostly waiting on bytes (wall >> CPU); the simulation and
    IK are pure computation (wall ~ CPU unless the machine is loaded).
    """

    __slots__ = ("cpu", "wall")

    def __init__(self) -> None:
        self.wall: dict[str, int] = {}
        self.cpu: dict[str, int] = {}

    def add(self, section: str, wall: int, cpu: int) -> None:
        self.wall[section] = self.wall.get(section, 0) + wall
        self.cpu[section] = self.cpu.get(section, 0) + cpu

    def section(self, name: str) -> _Section:
        return _Section(self, name)


class _Section:
    __slots__ = ("_cpu", "_name", "_wall", "_watch")

    def __init__(self, watch: Stopwatch, name: str) -> None:
        self._watch = watch
        self._name = name
        self._wall = 0
        self._cpu = 0

    def __enter__(self) -> _Section:
        self._wall = wall_ns()
        self._cpu = cpu_ns()
        return self

    def __exit__(self, *exc: object) -> None:
        self._watch.add(self._name, wall_ns() - self._wall, cpu_ns() - self._cpu)
