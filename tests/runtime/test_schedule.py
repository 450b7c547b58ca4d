"""The fixed-rate scheduler: absolute deadlines, overruns counted, no bursts after a stall."""

from __future__ import annotations

import time

import numpy as np
import pytest

from puppet.runtime.schedule import FixedRateSchedule


class FakeClock:
    """A clock that only moves when slept on or told to, so tests do not depend on load."""

    def __init__(self) -> None:
        self.ns = 1_000_000_000

    def __call__(self) -> int:
        return self.ns

    def sleep(self, s: float) -> None:
        self.ns += round(s * 1e9)


def test_deadlines_are_absolute_and_do_not_drift() -> None:
    clock = FakeClock()
    sched = FixedRateSchedule(100.0, spin_s=0.0, clock_ns=clock, sleep=clock.sleep)
    sched.start()
    deadlines = []
    for _ in range(50):
        tick = sched.wait()
        deadlines.append(tick.deadline_s)
        clock.ns += 3_000_000  # 3 ms of work each cycle
    assert np.allclose(np.diff(deadlines), 0.01)
    assert deadlines[-1] == pytest.approx(0.49)
    assert sched.overruns == 0


def test_overrun_skips_missed_deadlines_without_a_burst() -> None:
    clock = FakeClock()
    sched = FixedRateSchedule(100.0, spin_s=0.0, clock_ns=clock, sleep=clock.sleep)
    sched.start()
    t1 = sched.wait()
    assert t1.index == 0
    clock.ns += 35_000_000  # a 35 ms stall: deadlines 1 and 2 are lost, 3 runs 5 ms late
    t2 = sched.wait()
    assert t2.skipped == 2
    assert t2.index == 3 and t2.late_s == pytest.approx(0.005)
    assert sched.overruns == 2
    # The next cycle waits for its own deadline: no burst of back-to-back cycles.
    t3 = sched.wait()
    assert t3.index == 4 and t3.skipped == 0
    assert t3.woke_s == pytest.approx(0.04, abs=1e-6)
    clock.ns += 95_000_000  # a longer stall
    t4 = sched.wait()
    assert t4.skipped == 8 and t4.index == 13
    t5 = sched.wait()
    assert t5.woke_s - t4.woke_s >= 0.005 - 1e-9


def test_late_within_a_period_is_jitter_not_overrun() -> None:
    clock = FakeClock()
    sched = FixedRateSchedule(100.0, spin_s=0.0, clock_ns=clock, sleep=clock.sleep)
    sched.start()
    sched.wait()
    clock.ns += 14_000_000  # 4 ms past deadline 1
    tick = sched.wait()
    assert tick.index == 1 and tick.skipped == 0
    assert tick.late_s == pytest.approx(0.004)
    assert sched.overruns == 0


def test_real_clock_holds_the_rate() -> None:
    """On the real clock 30 cycles at 200 Hz take about 145 ms (generous bound for load)."""
    sched = FixedRateSchedule(200.0)
    sched.start()
    t0 = time.perf_counter()
    ticks = [sched.wait() for _ in range(30)]
    elapsed = time.perf_counter() - t0
    assert elapsed >= 0.145 - 1e-3
    assert all(t.woke_s >= t.deadline_s for t in ticks)
    indices = [t.index for t in ticks]
    assert indices == sorted(set(indices))


def test_rejects_non_positive_rate() -> None:
    with pytest.raises(ValueError):
        FixedRateSchedule(0.0)
