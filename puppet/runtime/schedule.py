"""A fixed-rate scheduler on absolute deadlines.

Why absolute deadlines: relative sleeps (``sleep(period - work)``) accumulate every
oversleep into drift and turn jitter into tempo errors. Here deadline *k* is always
``t0 + k * period``; a late cycle never moves later deadlines.

Why skip instead of catching up: when a cycle overruns past one or more deadlines, running
the missed cycles back to back would send a burst of goals to the servos (a jerk). The
scheduler instead counts the missed deadlines as overruns and resumes at the next deadline
still in the future, reporting how many were skipped so a reference source can stay in
step with wall time.

Sleeping: ``time.sleep`` on Linux wakes typically 50-100 us late (more under load). To keep
sub-millisecond jitter the scheduler sleeps until ``spin_s`` before the deadline and then
spins on the clock for the rest. Measured here under load (300 cycles at 100 Hz, 1 ms of
work each): no spin p99 0.8-4 ms, 0.3 ms spin p99 0.8-2 ms, 1 ms spin p99 0-0.7 ms; so
1 ms is the default (`PerformanceConfig.spin` caps it at a quarter of the period).
`benchmarks/bench_runtime.py` measures the whole loop.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

DEFAULT_SPIN_S = 0.001


@dataclass(frozen=True)
class Tick:
    """One scheduled cycle.

    ``index`` is the deadline number since start (skipped deadlines included), so
    ``index / rate_hz`` is the cycle's nominal time; ``late_s`` how far after its deadline
    the cycle started (the jitter sample); ``skipped`` how many deadlines were missed just
    before this one.
    """

    index: int
    deadline_s: float
    woke_s: float
    late_s: float
    skipped: int

    @property
    def nominal_s(self) -> float:
        """Time of this cycle relative to the schedule start (s)."""
        return self.deadline_s


class FixedRateSchedule:
    """Wake at ``t0 + k / rate_hz`` for k = 0, 1, 2, ...; count overruns; never burst.

    Usage::

        schedule = FixedRateSchedule(100.0)
        schedule.start()
        while running:
            tick = schedule.wait()   # returns at (or just after) the next deadline
            ...work...
    """

    def __init__(
        self,
        rate_hz: float,
        spin_s: float = DEFAULT_SPIN_S,
        clock_ns: Callable[[], int] = time.perf_counter_ns,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate must be positive, got {rate_hz!r} Hz")
        self.rate_hz = float(rate_hz)
        self.period_ns = round(1e9 / self.rate_hz)
        self.spin_ns = max(0, round(spin_s * 1e9))
        self._clock_ns = clock_ns
        self._sleep = sleep
        self._t0_ns: int | None = None
        self._next = 0
        self.overruns = 0
        self.cycles = 0

    def start(self, now_ns: int | None = None) -> None:
        """Set deadline 0 to now (the first `wait` returns at once)."""
        self._t0_ns = self._clock_ns() if now_ns is None else now_ns
        self._next = 0
        self.overruns = 0
        self.cycles = 0

    @property
    def started(self) -> bool:
        return self._t0_ns is not None

    def now_s(self) -> float:
        """Seconds since the schedule start on the same clock as the deadlines."""
        if self._t0_ns is None:
            raise RuntimeError("schedule not started")
        return (self._clock_ns() - self._t0_ns) / 1e9

    def wait(self) -> Tick:
        """Block until the next deadline that is not already past; return its `Tick`.

        A deadline counts as missed (an overrun) when the clock is already past the
        *following* deadline when we get here: starting late but within the period is
        jitter, not an overrun.
        """
        if self._t0_ns is None:
            self.start()
        assert self._t0_ns is not None
        t0 = self._t0_ns
        period = self.period_ns
        now = self._clock_ns()
        k = self._next
        deadline = t0 + k * period
        skipped = 0
        if now >= deadline + period:
            # Late by at least one whole period: skip to the next deadline still ahead.
            behind = (now - deadline) // period
            skipped = int(behind)
            k += skipped
            deadline = t0 + k * period
            self.overruns += skipped
        remaining = deadline - now
        if remaining > 0:
            coarse = remaining - self.spin_ns
            if coarse > 0:
                self._sleep(coarse / 1e9)
            now = self._clock_ns()
            while now < deadline:
                now = self._clock_ns()
        self._next = k + 1
        self.cycles += 1
        return Tick(
            index=k,
            deadline_s=(deadline - t0) / 1e9,
            woke_s=(now - t0) / 1e9,
            late_s=max(0, now - deadline) / 1e9,
            skipped=skipped,
        )
