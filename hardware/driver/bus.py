"""`ServoBus`: the bus policy on dynamixel-sdk (what to send, when, what to do on failure).

The backends (the SDK's packet handler, `TimedPortHandler`) only move bytes; this class
owns the policy, like python-can's bus base class:

- verify before anything is written: each calibrated ID answers with the calibrated model;
  unexpected servos are reported (and never written to: every write names its servo ID,
  there are no broadcast writes);
- configure from the calibration: torque off, Return Delay Time 0, position mode, Homing
  Offset, servo-side position limits matching the calibrated ones, optional profiles;
- per cycle: clamp to the calibrated limits, limit the step from the previous goal, one
  SYNC_WRITE of Goal Position, one FAST_SYNC_READ of Present Position (SYNC_READ where the
  firmware is too old), retries of only what failed while the cycle budget allows, then a
  ping to name a silent servo when nothing else tells (and a plain read next cycle);
  chains longer than the SDK's 1024-byte packets (202 servos a write, 127 a fast read)
  are sent in chunks;
- step limit design: a jump is not refused outright but cut to the joint's max speed over
  the time since the previous cycle (at least one period, at most `STEP_CATCH_UP_PERIODS`;
  counted, flagged in the result), so the joint catches up over a few cycles, also after
  the loop skipped deadlines;
- the Alert bit in any status -> Hardware Error Status is read once and reported by joint
  name; recovery (REBOOT, re-configure, torque on) only when asked;
- torque as a context manager that always ends with torque off (or a requested hold), the
  Bus Watchdog armed while streaming so a dead host stops the servos; servos the caller
  declared faulted (`declare_faulted`) that the stop cannot reach are reported in
  `stop_report`, not raised;
- slow telemetry interleaved one servo per slot inside the budget.

Set-up and stop (verify, configure, torque, the stop sequence, recovery) live in
`hardware.driver.setup` (`BusSetup`, which `ServoBus` extends); this module is the state, the
small transactions and the per-cycle streaming path.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np
from dynamixel_sdk import COMM_SUCCESS

from hardware.control_table import ControlTable, load_table
from hardware.driver import faults, telemetry, wire
from hardware.driver.groupread import ReadOutcome, StatusGroupRead, find_silent
from hardware.driver.packets import FastPacketHandler
from hardware.driver.port import DEFAULT_MARGIN_S, PortFactory, open_port
from hardware.driver.setup import BusSetup, _patient
from hardware.errors import HardwareError
from hardware.joints import JointServo, JointTable

log = logging.getLogger("hardware.driver")

GOAL_POSITION = 116
PRESENT_POSITION = 132
POSITION_LEN = 4
WATCHDOG_EXPIRED = 0xFF
# The step limit allows the travel of the time since the previous cycle, but never more than
# this many periods: a loop that skipped deadlines catches up at max speed, a long pause
# (a stall, a breakpoint) does not turn into a jump.
STEP_CATCH_UP_PERIODS = 3
# The SDK's packets hold at most 1024 bytes: a SYNC_WRITE of 4-byte goals fits 202 servos,
# a FAST_SYNC_READ reply of 4-byte positions 127. Longer chains are sent in chunks.
SDK_PACKET_MAX = 1024
MAX_SYNC_WRITE_SERVOS = (SDK_PACKET_MAX - wire.sync_write_bytes(0)) // (1 + POSITION_LEN)
MAX_FAST_READ_SERVOS = (SDK_PACKET_MAX - wire.fast_sync_read_reply_bytes(0)) // (4 + POSITION_LEN)


def _now() -> float:
    return time.perf_counter()


@dataclass(slots=True)
class _CycleState:
    """One cycle between its goal and its result (streaming keeps two of these alive)."""

    t0: float
    last: float | None
    failures: list[str] = field(default_factory=list)
    retries: int = 0
    goal_rad: np.ndarray | None = None
    ticks: np.ndarray | None = None
    clamped: np.ndarray | None = None
    step_limited: np.ndarray | None = None
    invalid: np.ndarray | None = None
    fast: bool = False
    write_ok: bool = True
    t_sent: float | None = None
    telemetry_joint: str | None = None


@dataclass
class CycleResult:
    """What one cycle wrote, read, and what failed (NaN present where a servo was not read).

    ``goal_ticks``: what was sent, after clamping and the step limit. ``present_ticks`` is
    float so that unread servos can be NaN like ``present_rad``. ``failures``: one line per
    problem, naming the servo and joint. ``hardware_errors``: latched errors by joint.
    Times: ``t_write_s`` from the call to the goal write handed to the OS (it leaves in the
    same system call as the read request), ``t_read_s`` the read with its retries,
    ``t_total_s`` everything including telemetry; ``overrun`` when over 1/rate_hz.
    """

    goal_ticks: np.ndarray
    present_rad: np.ndarray
    present_ticks: np.ndarray
    clamped: np.ndarray
    step_limited: np.ndarray
    read_ok: bool
    failures: list[str]
    retries: int
    hardware_errors: dict[str, list[str]]
    t_write_s: float
    t_read_s: float
    t_total_s: float
    fast_read: bool = True
    write_ok: bool = True
    invalid_goal: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    overrun: bool = False
    telemetry_joint: str | None = None

    @property
    def present_ok(self) -> np.ndarray:
        return ~np.isnan(self.present_rad)


def _new_counters(names: Sequence[str]) -> dict:
    per_joint = dict.fromkeys(names, 0)
    return {
        "cycles": 0,
        "write_failures": 0,
        "read_failures": 0,  # cycles whose read left at least one servo unread
        "missed_reads": dict(per_joint),  # per joint: cycles it ended unread
        "retries": 0,
        "clamps": dict(per_joint),
        "step_limits": dict(per_joint),
        "invalid_goals": dict(per_joint),
        "timeouts": 0,
        "crc_errors": 0,
        "stale_replies": 0,  # late replies of earlier reads, recognised and skipped
        "hardware_errors": 0,
        "fast_reads": 0,
        "plain_reads": 0,
        "silent_pings": 0,
        "telemetry_reads": 0,
        "telemetry_failures": 0,
        "overruns": 0,
    }


class ServoBus(BusSetup):
    """A chain of calibrated servos on one serial port (see module docstring).

    ``port``/``baud``: the serial device and the servos' line speed. ``joints``: the
    calibration; only these IDs are ever written to. ``rate_hz``: the loop rate the caller
    runs `cycle` at; it sets the per-cycle budget (retries, pings and telemetry only run
    if they fit in 1/rate_hz) and the step limit (max speed x time since the previous
    cycle, 1 to `STEP_CATCH_UP_PERIODS` periods). ``retries``: re-reads
    of the servos that did not answer, inside the budget. ``port_factory``: builds the
    `PortHandler` from the device name (default `TimedPortHandler`). ``timeout_margin_s``:
    added to the wire time of every packet timeout (host scheduling, servo processing).
    ``telemetry_hz``: slow telemetry slots per second (0: none). ``fast_read``: None picks
    FAST_SYNC_READ when every servo's firmware has it, False forces SYNC_READ, True
    requires it. ``check_unexpected``: `verify` also reports servos the calibration does
    not name (a broadcast PING: about 0.8 s at 1 Mbps).
    """

    def __init__(
        self,
        port: str,
        baud: int,
        joints: Sequence[JointServo],
        *,
        rate_hz: float = 100.0,
        retries: int = 1,
        port_factory: PortFactory | None = None,
        timeout_margin_s: float = DEFAULT_MARGIN_S,
        telemetry_hz: float = 20.0,
        fast_read: bool | None = None,
        check_unexpected: bool = True,
    ) -> None:
        if rate_hz <= 0:
            raise HardwareError(f"rate_hz must be > 0, got {rate_hz}")
        self.port_name = port
        self.baud = int(baud)
        self.table = JointTable(joints)
        self.rate_hz = float(rate_hz)
        self.period_s = 1.0 / self.rate_hz
        self.retries = max(0, int(retries))
        self.timeout_margin_s = timeout_margin_s
        self._port_factory = port_factory
        self._fast_option = fast_read  # None: by firmware; False: always plain SYNC_READ
        self.check_unexpected = check_unexpected
        self.models: list[ControlTable] = [load_table(j.model) for j in self.table]
        self.firmware: dict[int, int] = {}
        self.fast = False
        self.port = None
        self.ph = FastPacketHandler()
        self.counters = _new_counters(self.table.names)
        self.telemetry: dict[str, dict[str, float]] = {}
        self._telemetry = telemetry.TelemetryScheduler.for_rate(len(self.table), telemetry_hz)
        self._hw_errors: dict[int, list[str]] = {}  # index -> latched error names
        self._verified = False
        self._configured = False
        self._torque_on = np.zeros(len(self.table), dtype=bool)
        self._watchdog_armed = False
        self._holding = False
        self._watchdog_s: float | None = None
        self._declared_faulted: set[int] = set()  # the caller gave up on these (see below)
        self.stop_report: list[str] = []  # what the last stop could not do, one line each
        self._prev_goal_rad = np.full(len(self.table), np.nan)
        self._last_cycle_t: float | None = None
        self._sync_param_ids = [int(i) for i in self.table.ids]
        self._index_of = {sid: i for i, sid in enumerate(self._sync_param_ids)}
        self._index_by_id = np.full(256, -1, dtype=np.int64)  # the same, as a lookup array
        self._index_by_id[self.table.ids] = np.arange(len(self.table))
        # the SYNC_WRITE parameters, ID then 4-byte goal per servo, packed as they go out
        self._goal_block = np.zeros(len(self.table), dtype=[("id", "u1"), ("ticks", "<i4")])
        self._goal_block["id"] = self.table.ids
        self._groups: list[tuple[StatusGroupRead, StatusGroupRead]] = []
        self._flip = False
        self._plain_next = False  # after a blind fast-read failure: one plain read

    @property
    def cycle_wire(self) -> wire.CycleWire:
        """The computed wire time of one cycle for this chain (the loop's ceiling)."""
        delay = getattr(self.port, "return_delay_s", 0.0) if self._configured else 500e-6
        return wire.cycle_wire(len(self.table), self.baud, fast=self.fast, return_delay_s=delay)

    # ------------------------------------------------------------------ open / close
    def open(self) -> ServoBus:
        if self.port is None:
            self.port = open_port(
                self.port_name,
                self.baud,
                port_factory=self._port_factory,
                margin_s=self.timeout_margin_s,
            )
            ids = self._sync_param_ids
            # each chunk in ascending and descending ID order, alternated cycle by cycle,
            # so that a late fast reply to the previous request cannot pass for this one
            self._groups = [
                tuple(
                    StatusGroupRead(self.port, self.ph, PRESENT_POSITION, POSITION_LEN, order)
                    for order in (chunk, chunk[::-1])
                )
                for chunk in _chunks(ids, MAX_FAST_READ_SERVOS)
            ]
        return self

    def close(self) -> None:
        """Close the port; torque goes off first unless a hold was asked (see `torque`)."""
        if self.port is None:
            return
        try:
            if self._torque_on.any() and not self._holding:
                self._stop(hold=False, raise_errors=False)
        finally:
            with contextlib.suppress(Exception):
                self.port.closePort()
            self.port = None

    def __enter__(self) -> ServoBus:
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    def _require_open(self):
        if self.port is None:
            raise HardwareError("the bus is not open: use `with ServoBus(...) as bus` or open()")
        return self.port

    # ------------------------------------------------------------------ small transactions
    def _reset_port(self) -> None:
        reset = getattr(self.port, "reset", None)
        if reset is not None:
            reset()
        else:
            self.port.is_using = False

    def _write(self, i: int, name: str, value: int, tries: int = 2) -> str | None:
        """Write one register of joint ``i``; None on success, else what went wrong."""
        reg = self.models[i][name]
        sid = int(self.table.ids[i])
        data = list(reg.encode(int(value)))
        problem = None
        for _ in range(max(1, tries)):
            result, error = self.ph.writeTxRx(self.port, sid, reg.address, reg.size, data)
            if result == COMM_SUCCESS:
                self._note_alert(i, error)
                problem = faults.status_error(error)
                if problem is None:
                    return None
                return f"{self.table.label(i)}: writing {name}={value}: {problem}"
            self._count_comm(result)
            problem = f"{self.table.label(i)}: writing {name}: {self.ph.getTxRxResult(result)}"
        return problem

    def _read(self, i: int, name: str, tries: int = 2) -> int | None:
        reg = self.models[i][name]
        value = self._read_raw(int(self.table.ids[i]), reg.address, reg.size, tries, i)
        return None if value is None else reg.decode(value)

    def _read_raw(
        self, sid: int, address: int, length: int, tries: int = 2, index: int | None = None
    ) -> bytes | None:
        for _ in range(max(1, tries)):
            data, result, error = self.ph.readTxRx(self.port, sid, address, length)
            if result == COMM_SUCCESS and len(data) == length:
                if index is not None:
                    self._note_alert(index, error)
                return bytes(data)
            self._count_comm(result)
        return None

    def _count_comm(self, result: int) -> None:
        # COMM_RX_TIMEOUT -3001, COMM_RX_CORRUPT -3002
        if result == -3001:
            self.counters["timeouts"] += 1
        elif result == -3002:
            self.counters["crc_errors"] += 1

    # ------------------------------------------------------------------ reading positions
    def _read_present_ticks(self, idx: Sequence[int] | None = None) -> np.ndarray:
        """Present Position of all joints by a group read (+ retries), NaN where unread."""
        if not self._verified:
            self.verify()
        out = np.full(len(self.table), np.nan)
        outcome = self._group_read(self.fast)
        self._absorb(outcome, out)
        for _ in range(2):
            if not outcome.missing:
                break
            outcome = self._subset_read([self._id_index(s) for s in outcome.missing], fast=False)
            self._absorb(outcome, out)
        return out

    def read_present_rad(self) -> np.ndarray:
        """Joint angles now (torque on or off: teach mode); NaN for servos that did not answer."""
        self._require_open()
        return self.table.to_rad(self._read_present_ticks())

    def _id_index(self, sid: int) -> int:
        return self._index_of[sid]

    def _group_read(self, fast: bool) -> ReadOutcome:
        """All servos' Present Position: one group read, or one per chunk on long chains."""
        self._flip = not self._flip
        if len(self._groups) == 1:
            return self._groups[0][self._flip].read(fast)
        merged = ReadOutcome(fast=fast)
        parts = [pair[self._flip].read(fast) for pair in self._groups]
        merged.ids = np.concatenate([p.ids for p in parts])
        merged.values = np.concatenate([p.values for p in parts])
        merged.errors = np.concatenate([p.errors for p in parts])
        for part in parts:
            merged.missing.extend(part.missing)
            merged.timeouts += part.timeouts
            merged.crc_errors += part.crc_errors
            merged.stale += part.stale
            merged.tx_failed |= part.tx_failed
        return merged

    def _subset_read(self, idx: Sequence[int], fast: bool) -> ReadOutcome:
        ids = [self._sync_param_ids[i] for i in idx]
        group = StatusGroupRead(self.port, self.ph, PRESENT_POSITION, POSITION_LEN, ids)
        return group.read(fast)

    def _absorb(self, outcome: ReadOutcome, ticks: np.ndarray) -> None:
        self.counters["timeouts"] += outcome.timeouts
        self.counters["crc_errors"] += outcome.crc_errors
        self.counters["stale_replies"] += outcome.stale
        self.counters["fast_reads" if outcome.fast else "plain_reads"] += 1
        if len(outcome.ids):
            idx = self._index_by_id[outcome.ids]
            ticks[idx] = outcome.values
            if outcome.errors.any():  # rare: only then look at each ERROR byte
                for i, error in zip(idx.tolist(), outcome.errors.tolist(), strict=True):
                    self._note_alert(i, error)

    # ------------------------------------------------------------------ hardware errors
    def _note_alert(self, i: int, error_byte: int) -> None:
        if faults.has_alert(error_byte) and i not in self._hw_errors:
            self._hw_errors[i] = []  # to be read (once) by _read_hardware_errors

    def _read_hardware_errors(self, deadline: float | None = None) -> None:
        for i, names in list(self._hw_errors.items()):
            if names:
                continue
            if deadline is not None and _now() >= deadline:
                return
            status = self._read(i, "hardware_error_status")
            if status is None:
                continue
            decoded = faults.decode_hardware_error(status) or ["alert without hardware error"]
            self._hw_errors[i] = decoded
            self.counters["hardware_errors"] += 1
            log.warning(faults.describe(self.table.label(i), decoded))

    def _named_errors(self) -> dict[str, list[str]]:
        return {self.table.names[i]: list(v) for i, v in self._hw_errors.items() if v}

    def _indices(self, joints: Sequence[str] | None) -> list[int]:
        if joints is None:
            return list(range(len(self.table)))
        out = []
        for name in joints:
            if name not in self.table.index:
                raise HardwareError(
                    f"no joint named {name!r}; the calibration has {', '.join(self.table.names)}"
                )
            out.append(self.table.index[name])
        return out

    # ------------------------------------------------------------------ the cycle
    def cycle(self, goal_rad: np.ndarray) -> CycleResult:
        """One control cycle: clamp, step-limit, SYNC_WRITE goals, (FAST_)SYNC_READ present."""
        port = self._require_open()
        last = self._last_cycle_t
        gap = None if last is None else _now() - last
        watchdog_failures = self._after_pause(gap)
        state = self._begin(goal_rad)
        state.failures[:0] = watchdog_failures
        if self._pipelinable(port):
            # the goal write and the read request leave in one system call
            with port.deferring():
                self._write_goals(state)
                group = self._group_start(state.fast)
            self._release(state)
            outcome = group.finish(state.fast)
        else:  # a chain needing several read packets, or a port that cannot defer
            self._write_goals(state)
            state.t_sent = _now()
            self._commit(state)
            outcome = self._group_read(state.fast)
        return self._end(state, outcome, retry=True)

    def stream(self, goals: Iterable[np.ndarray]) -> Iterator[CycleResult]:
        """`cycle` for every goal of ``goals``, pipelined: one `CycleResult` per goal.

        Why: in `cycle` the host's work (limits, packets, CRCs, decoding, the result) sits
        between one reply and the next request, where the bus idles. Here the next cycle's
        packets are built while the current one's bytes are on the wire and sent the
        moment its reply is complete; decoding follows while the next bytes fly. The bytes
        on the wire are those of `cycle`, in the same order. The goals are taken one ahead
        (``goals`` is asked for goal k+1 before result k is yielded), so this suits goals
        that do not depend on the reading (a trajectory, a live reference). A read that
        misses servos is reported in its result like in `cycle`, without the in-cycle
        retry (the bus is already carrying the next cycle, which reads them again); after
        a blind fast read the next-but-one request is a plain SYNC_READ, which names the
        silent servo. Alerts, telemetry and watchdog checks run between two cycles. When
        ``goals`` raises (or gives a bad goal), the result of the cycle already sent is
        yielded first and the error follows.
        Chains needing more than one read packet, or a port without `deferring`, get
        plain `cycle` calls.
        """
        port = self._require_open()
        if not self._pipelinable(port):
            for goal in goals:
                yield self.cycle(goal)
            return
        in_flight: tuple[_CycleState, StatusGroupRead] | None = None
        goals = iter(goals)
        try:
            while True:
                try:
                    state = self._begin(next(goals))
                except StopIteration:
                    break
                except BaseException:
                    # the goals ran into an error (or a bad goal): what was sent is
                    # reported first, so that a recording keeps every goal that left
                    if in_flight is not None:
                        before, before_group = in_flight
                        in_flight = None
                        yield self._end(before, before_group.finish(before.fast), retry=False)
                    raise
                with port.deferring():  # built while the previous bytes fly, sent below
                    self._write_goals(state)
                    group = self._group_start(state.fast)
                done = None
                # from here `state` is the one to settle if anything fails (once it is sent)
                pending, in_flight = in_flight, (state, group)
                if pending is not None:
                    before, before_group = pending
                    if self._bus_wanted(before):  # a telemetry slot, an alert, a pause
                        outcome = before_group.finish(before.fast)
                        self._between_cycles(before, state)
                    else:  # the next request leaves the moment this reply is in
                        outcome = before_group.finish(
                            before.fast, on_complete=lambda s=state: self._release(s)
                        )
                    done = (before, outcome)
                if state.t_sent is None:
                    self._release(state)
                if done is not None:
                    yield self._end(*done, retry=False)
            if in_flight is not None:
                before, before_group = in_flight
                in_flight = None
                yield self._end(before, before_group.finish(before.fast), retry=False)
        finally:
            port.discard()  # built, never sent
            if in_flight is not None and in_flight[0].t_sent is not None:
                # left early (break, exception, Ctrl+C) with a request out: settle the bus
                with contextlib.suppress(Exception):
                    in_flight[1].finish(in_flight[0].fast)

    def _pipelinable(self, port) -> bool:
        """One read packet for the whole chain, on a port that can defer its bytes."""
        return len(self._groups) == 1 and hasattr(port, "deferring")

    def _release(self, state: _CycleState) -> None:
        self.port.release()
        state.t_sent = _now()
        self._commit(state)

    def _after_pause(self, gap_s: float | None) -> list[str]:
        """After a pause longer than the armed watchdog: the check (see `_check_watchdog`)."""
        if gap_s is None or not (self._watchdog_armed and self._watchdog_s):
            return []
        return self._check_watchdog(gap_s) if gap_s > self._watchdog_s else []

    def _bus_wanted(self, done: _CycleState) -> bool:
        """Whether `_between_cycles` has anything to do before the next send."""
        now = _now()
        pause = self._watchdog_armed and self._watchdog_s and done.t_sent is not None
        return (
            self._telemetry.due(now)
            or any(not v for v in self._hw_errors.values())
            or bool(pause and now - done.t_sent > self._watchdog_s)
        )

    def _between_cycles(self, done: _CycleState, upcoming: _CycleState) -> None:
        """Streaming, the bus free for a moment: what `cycle` does after its read.

        The watchdog check a pause calls for, Hardware Error Status of servos whose alert
        bit came up, and a telemetry slot, each only in the time the budget leaves.
        """
        now = _now()
        if done.t_sent is not None:
            upcoming.failures.extend(self._after_pause(now - done.t_sent))
        deadline = upcoming.t0 + self.period_s
        if any(not v for v in self._hw_errors.values()):
            self._read_hardware_errors(deadline)
        now = _now()
        if self._telemetry.due(now):
            cost = telemetry.read_cost_s(self.baud) + port_timeout(self.port, 0, 0, 1)
            if now + cost <= deadline:
                i = self._telemetry.take(now)
                upcoming.telemetry_joint = self.table.names[i]
                self._read_telemetry(i)

    def _begin(self, goal_rad: np.ndarray) -> _CycleState:
        """The goal side of a cycle: finite, clamped, step-limited, in ticks (not yet sent)."""
        t0 = _now()
        c = self.counters
        n = len(self.table)
        names = self.table.names
        state = _CycleState(t0=t0, last=self._last_cycle_t)
        self._last_cycle_t = t0
        # The servo has had the time since the previous cycle to travel, at least one
        # period, at most STEP_CATCH_UP_PERIODS (see there).
        step_s = self.period_s
        if state.last is not None:
            step_s = min(max(t0 - state.last, self.period_s), STEP_CATCH_UP_PERIODS * self.period_s)

        goal = np.array(goal_rad, dtype=np.float64)  # a copy: the caller keeps theirs
        if goal.shape != (n,):
            raise HardwareError(f"goal has shape {goal.shape}; expected ({n},) joints")
        if np.isfinite(goal).all():
            invalid = np.zeros(n, dtype=bool)
        else:
            invalid = ~np.isfinite(goal)
            prev = self._prev_goal_rad
            fallback = np.where(np.isnan(prev), self.table.to_rad(self.table.min_ticks), prev)
            goal = np.where(invalid, fallback, goal)
            for i in np.flatnonzero(invalid):
                c["invalid_goals"][names[i]] += 1
                state.failures.append(f"{self.table.label(i)}: goal not finite, previous goal kept")
        goal, clamped, step_limited = self.table.limit(goal, self._prev_goal_rad, step_s)
        if clamped.any():
            for i in np.flatnonzero(clamped):
                c["clamps"][names[i]] += 1
        if step_limited.any():
            for i in np.flatnonzero(step_limited):
                c["step_limits"][names[i]] += 1
        state.goal_rad = goal
        state.ticks = self.table.to_wire_ticks(goal)
        state.clamped, state.step_limited, state.invalid = clamped, step_limited, invalid
        state.fast = self.fast and not self._plain_next
        self._plain_next = False
        return state

    def _commit(self, state: _CycleState) -> None:
        """The goals are on their way: the next step limit starts from them."""
        self._prev_goal_rad = state.goal_rad

    def _group_start(self, fast: bool) -> StatusGroupRead:
        """Send (or, deferring, build) the read request of a one-packet chain."""
        self._flip = not self._flip
        group = self._groups[0][self._flip]
        group.start(fast)
        return group

    def _write_goals(self, state: _CycleState) -> None:
        """One SYNC_WRITE naming every calibrated ID (no status comes back), retried."""
        port = self.port
        block = self._goal_block
        block["ticks"] = state.ticks
        param = block.tobytes()  # the SDK copies the parameters into its packet list
        per_packet = MAX_SYNC_WRITE_SERVOS * block.itemsize
        result = COMM_SUCCESS
        for start in range(0, len(param), per_packet):
            chunk = param[start : start + per_packet]
            for attempt in range(self.retries + 1):
                result = self.ph.syncWriteTxOnly(
                    port, GOAL_POSITION, POSITION_LEN, chunk, len(chunk)
                )
                if result == COMM_SUCCESS:
                    break
                self._reset_port()
                if attempt < self.retries:
                    state.retries += 1
            else:
                state.write_ok = False
        if not state.write_ok:
            self.counters["write_failures"] += 1
            state.failures.append(f"goal write failed: {self.ph.getTxRxResult(result)}")

    def _end(self, state: _CycleState, outcome: ReadOutcome, retry: bool) -> CycleResult:
        """Decode the reading, name what failed, alerts and telemetry in the time left."""
        port = self.port
        c = self.counters
        names = self.table.names
        failures = state.failures
        deadline = state.t0 + self.period_s
        present_ticks = np.full(len(self.table), np.nan)
        self._absorb(outcome, present_ticks)
        used_fast = outcome.fast
        missing = outcome.missing
        blind = outcome.fast and bool(missing)  # a broken fast reply names nobody
        if not retry and len(outcome.ids):
            blind = False  # streaming: the servos that did answer name the missing ones
        tries = 0
        while retry and missing and tries < self.retries:
            cost = port_timeout(
                port,
                wire.sync_read_request_bytes(len(missing)),
                wire.sync_read_reply_bytes(len(missing)),
                len(missing),
            )
            if _now() + cost > deadline:
                break
            tries += 1
            state.retries += 1
            outcome = self._subset_read([self._id_index(s) for s in missing], fast=False)
            self._absorb(outcome, present_ticks)
            missing = outcome.missing
            blind = False
        if missing:
            c["read_failures"] += 1
            silent: list[int] = []
            unchecked: list[int] = list(missing) if (blind and not retry) else []
            if blind:
                # No per-servo answer at all: read plainly next time (a SYNC_READ names
                # whoever does not answer) and, when the bus is ours, ping within the
                # budget to name the silent one now.
                if retry:
                    ping_cost = port_timeout(port, *wire.ping_bytes(), 1)
                    silent, unchecked, codes = find_silent(
                        self.ph, port, missing, deadline, _now, ping_cost
                    )
                    c["silent_pings"] += len(missing) - len(unchecked)
                    for code in codes:
                        self._count_comm(code)
                self._plain_next = True
            for sid in missing:
                i = self._id_index(sid)
                c["missed_reads"][names[i]] += 1
                if sid in silent:
                    why = "silent (no answer to ping)"
                elif sid in unchecked:
                    why = (
                        "no status (not pinged: cycle budget spent)"
                        if retry
                        else "no status (not pinged: streaming; the next plain read names it)"
                    )
                elif blind:
                    why = "no status (answers ping)"
                else:
                    why = "no status"
                failures.append(f"{self.table.label(i)}: {why}")
        t2 = _now()

        # -- alerts: read Hardware Error Status once per newly alerting servo ---------------
        # (streaming: the next cycle is already on the wire; see _between_cycles)
        if retry and any(not v for v in self._hw_errors.values()):
            self._read_hardware_errors(deadline)

        # -- slow telemetry, only in the time left ----------------------------------------
        tele_joint = state.telemetry_joint
        now = _now()
        if retry and self._telemetry.due(now):
            cost = telemetry.read_cost_s(self.baud) + port_timeout(port, 0, 0, 1)
            if now + cost <= deadline:
                i = self._telemetry.take(now)
                tele_joint = names[i]
                self._read_telemetry(i)

        t3 = _now()
        c["cycles"] += 1
        c["retries"] += state.retries
        overrun = t3 - state.t0 > self.period_s
        c["overruns"] += overrun
        t_sent = state.t_sent if state.t_sent is not None else state.t0
        return CycleResult(
            goal_ticks=state.ticks,
            present_rad=self.table.to_rad(present_ticks),
            present_ticks=present_ticks,
            clamped=state.clamped,
            step_limited=state.step_limited,
            read_ok=not missing,
            failures=failures,
            retries=state.retries,
            hardware_errors=self._named_errors(),
            t_write_s=t_sent - state.t0,
            t_read_s=t2 - t_sent,
            t_total_s=t3 - state.t0,
            fast_read=used_fast,
            write_ok=state.write_ok,
            invalid_goal=state.invalid,
            overrun=overrun,
            telemetry_joint=tele_joint,
        )

    @_patient
    def _check_watchdog(self, gap_s: float) -> list[str]:
        """After a pause longer than the watchdog: which servos stopped and lock goals."""
        out = []
        for i in range(len(self.table)):
            value = self._read(i, "bus_watchdog", tries=1)
            if value == WATCHDOG_EXPIRED:
                self._hw_errors[i] = ["watchdog"]
                self.counters["hardware_errors"] += 1
                out.append(
                    f"{self.table.label(i)}: bus watchdog expired after a {gap_s * 1e3:.0f} ms "
                    "pause; goals are locked until recover()"
                )
        return out

    def _read_telemetry(self, i: int) -> None:
        data = self._read_raw(
            int(self.table.ids[i]), telemetry.BLOCK_START, telemetry.BLOCK_LEN, tries=1, index=i
        )
        if data is None:
            self.counters["telemetry_failures"] += 1
            return
        self.counters["telemetry_reads"] += 1
        values = telemetry.decode_block(self.models[i], data)
        values["t_s"] = time.monotonic()
        self.telemetry[self.table.names[i]] = values


def _chunks(items: list, size: int) -> list[list]:
    return [items[k : k + size] for k in range(0, len(items), size)] or [[]]


def port_timeout(port, request_bytes: int, reply_bytes: int, replies: int) -> float:
    """Worst-case time of one read transaction on ``port`` (s), for budgeting retries."""
    timeout_s = getattr(port, "timeout_s", None)
    baud = getattr(port, "baudrate", 1_000_000)
    if timeout_s is None:
        return (request_bytes + reply_bytes) * wire.byte_time_s(baud) + 0.034
    return request_bytes * wire.byte_time_s(baud) + timeout_s(reply_bytes, replies)
