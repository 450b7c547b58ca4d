"""Bus set-up and stop: verify, configure, torque on/off, the stop sequence, recovery.

Why apart from `bus.py`: these transactions run outside the control cycle, with no budget
to keep, so they are patient (`_patient`: a generous timeout margin) and retry; `bus.py`
keeps the per-cycle streaming path, where every transaction is budgeted. `BusSetup` is the
half of `ServoBus` that does them: it works on the state `ServoBus.__init__` sets (the joint
table, port, packet handler, torque/watchdog/fault bookkeeping) and through its small
transactions (`_write`, `_read`, `_read_raw`, `_reset_port`, `_read_present_ticks`).
Use `ServoBus`; this class is not meant to be instantiated on its own.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import math
import signal
import threading
import time
from collections.abc import Iterator, Sequence
from typing import Self

import numpy as np
from dynamixel_sdk import COMM_SUCCESS

from hardware.control_table import model_numbers
from hardware.driver import faults
from hardware.driver.port import wrong_baud_hint
from hardware.errors import HardwareError

log = logging.getLogger("hardware.driver")

POSITION_MODE = 3
WATCHDOG_UNIT_S = 0.02

# Firmware that first implements FAST_SYNC_READ (e-Manual): X330 46, X430/X540 45.
FAST_SYNC_READ_FIRMWARE = {"XL330": 46, "XC330": 46}
FAST_SYNC_READ_FIRMWARE_DEFAULT = 45


def fast_read_firmware(model: str) -> int:
    return FAST_SYNC_READ_FIRMWARE.get(model.upper()[:5], FAST_SYNC_READ_FIRMWARE_DEFAULT)


def _now() -> float:
    return time.perf_counter()


SETUP_MARGIN_S = 0.05  # timeout margin outside the cycle: no budget to keep, so be patient


def _patient(method):
    """Run a setup/stop method with a generous timeout margin (a loaded host is no error)."""

    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        port = self.port
        old = getattr(port, "margin_s", None)
        if old is None:
            return method(self, *args, **kwargs)
        port.margin_s = max(old, SETUP_MARGIN_S)
        try:
            return method(self, *args, **kwargs)
        finally:
            port.margin_s = old

    return wrapper


class BusSetup:
    """Set-up, torque and recovery of a `ServoBus` (see the module docstring)."""

    # ------------------------------------------------------------------ verify / configure
    @_patient
    def verify(self) -> None:
        """Check every calibrated servo answers with its model; read firmware; find strays."""
        self._require_open()
        found: dict[int, str | None] = {}
        for joint in self.table:
            head = self._read_raw(joint.servo_id, 0, 7, tries=4)
            if head is None:
                found[joint.servo_id] = None
                continue
            found[joint.servo_id] = model_name(int.from_bytes(head[0:2], "little"))
            self.firmware[joint.servo_id] = head[6]
        if all(v is None for v in found.values()):
            raise HardwareError(
                f"no calibrated servo answers ({len(self.table)} expected); "
                + wrong_baud_hint(self.port_name, self.baud)
            )
        if self.check_unexpected:
            replies, _ = self.ph.broadcastPing(self.port)
            self._reset_port()
            for sid, (number, _firmware) in replies.items():
                found.setdefault(int(sid), model_name(number))
        expected = {j.servo_id: (j.name, j.model) for j in self.table}
        problems = mismatch_report(expected, found)
        if problems:
            raise HardwareError(problems)
        self.fast = self._fast_option is not False and all(
            self.firmware[j.servo_id] >= fast_read_firmware(j.model) for j in self.table
        )
        if self._fast_option is True and not self.fast:
            old = [
                f"{self.table.label(i)} firmware {self.firmware[j.servo_id]}"
                for i, j in enumerate(self.table)
                if self.firmware[j.servo_id] < fast_read_firmware(j.model)
            ]
            raise HardwareError(
                "fast sync read was required but is not supported by: " + ", ".join(old)
            )
        self._verified = True

    @_patient
    def configure(
        self,
        *,
        profile_velocity_rad_s: float | None = None,
        profile_acceleration_rad_s2: float | None = None,
    ) -> None:
        """Put the calibration into the servos (torque off first; EEPROM only where it differs)."""
        self._require_open()
        for joint in self.table:
            joint.check_position_mode()
        if not self._verified:
            self.verify()
        problems: list[str] = []
        for i, joint in enumerate(self.table):
            low, high = joint.limit_ticks
            steps: list[tuple[str, int]] = [
                ("torque_enable", 0),
                ("bus_watchdog", 0),
                ("return_delay_time", 0),
                ("operating_mode", POSITION_MODE),
                ("homing_offset", joint.homing_offset),
                ("min_position_limit", low),
                ("max_position_limit", high),
            ]
            table = self.models[i]
            if profile_velocity_rad_s is not None:
                steps.append(
                    ("profile_velocity", table.profile_velocity.from_si(profile_velocity_rad_s))
                )
            if profile_acceleration_rad_s2 is not None:
                steps.append(
                    (
                        "profile_acceleration",
                        table.profile_acceleration.from_si(profile_acceleration_rad_s2),
                    )
                )
            for name, value in steps:
                problem = self._ensure(i, name, value)
                if problem:
                    problems.append(problem)
                    break
            self._torque_on[i] = False
        if problems:
            raise HardwareError("; ".join(problems))
        port_delay = getattr(self.port, "return_delay_s", None)
        if port_delay is not None:
            self.port.return_delay_s = 0.0
        self._configured = True

    def _ensure(self, i: int, name: str, value: int) -> str | None:
        """Write ``value`` unless the servo already holds it (EEPROM has limited writes)."""
        if self.models[i][name].eeprom:
            current = self._read(i, name)
            if current == value:
                return None
        return self._write(i, name, value, tries=3)

    # ------------------------------------------------------------------ torque
    @_patient
    def set_torque(self, enabled: bool, joints: Sequence[str] | None = None) -> None:
        """Torque on or off for the named joints (all when None), each write confirmed."""
        self._require_open()
        idx = self._indices(joints)
        if enabled and not self._configured:
            raise HardwareError("configure() the servos before turning torque on")
        if enabled:
            self._goal_to_present(idx)
        problems = []
        for i in idx:
            problem = self._write(i, "torque_enable", int(bool(enabled)), tries=3)
            if problem and enabled and "result fail" in problem:
                # a latched shutdown refuses torque: say which error, and what to do
                status = self._read(i, "hardware_error_status")
                if status:
                    self._hw_errors[i] = faults.decode_hardware_error(status)
                    problem = faults.describe(self.table.label(i), self._hw_errors[i])
            if problem:
                problems.append(problem)
            else:
                self._torque_on[i] = enabled
        if problems:
            raise HardwareError("; ".join(problems))

    def _goal_to_present(self, idx: Sequence[int]) -> None:
        """Before torque on, make Goal Position the present one so nothing jumps."""
        present = self._read_present_ticks(idx)
        bad = [self.table.label(i) for i in idx if np.isnan(present[i])]
        if bad:
            raise HardwareError(
                f"cannot read the present position of {', '.join(bad)}; not turning torque on"
            )
        for i in idx:
            ticks = int(np.clip(present[i], self.table.min_ticks[i], self.table.max_ticks[i]))
            problem = self._write(i, "goal_position", ticks, tries=3)
            if problem:
                raise HardwareError(problem + "; not turning torque on")
            self._prev_goal_rad[i] = self.table.joints[i].to_rad(ticks)

    @contextlib.contextmanager
    def torque(self, hold: bool = False, watchdog_s: float | None = 0.1) -> Iterator[Self]:
        """Torque on and the Bus Watchdog armed; on any exit torque off (or hold), watchdog off.

        ``watchdog_s`` (20 ms steps, up to 2.54 s) must exceed the longest pause between
        cycles; None streams without it. With ``hold`` the servos keep torque at exit (a
        raised limb does not fall) and the watchdog is disarmed so they keep holding.
        """
        self._require_open()
        self._holding = False
        self.stop_report = []
        try:
            self.set_torque(True)
            if watchdog_s is not None:
                self._arm_watchdog(watchdog_s)
            self._last_cycle_t = None
            yield self
        except BaseException:
            with _sigint_deferred():
                self._stop(hold=hold, raise_errors=False)
            raise
        with _sigint_deferred():
            self._stop(hold=hold, raise_errors=True)

    @_patient
    def _arm_watchdog(self, watchdog_s: float) -> None:
        units = math.ceil(watchdog_s / WATCHDOG_UNIT_S - 1e-9)
        if not 1 <= units <= 127:
            raise HardwareError(
                f"watchdog_s {watchdog_s} outside 0.02..2.54 s (Bus Watchdog counts 20 ms)"
            )
        problems = [
            p for i in range(len(self.table)) if (p := self._write(i, "bus_watchdog", units))
        ]
        if problems:
            raise HardwareError("; ".join(problems))
        self._watchdog_armed = True
        self._watchdog_s = units * WATCHDOG_UNIT_S

    def declare_faulted(self, joints: Sequence[str]) -> None:
        """The caller has given up on these joints (silent, or a hardware error).

        The stop sequence still tries to turn their torque off (a servo that went silent
        may be back), but when it cannot, that is expected: it is reported in
        `stop_report` and logged, not raised. Failures on any other servo still raise.
        `recover` clears the declaration of the joints it brings back.
        """
        self._declared_faulted.update(self._indices(joints))

    @property
    def declared_faulted(self) -> list[str]:
        return [self.table.names[i] for i in sorted(self._declared_faulted)]

    @_patient
    def _stop(self, *, hold: bool, raise_errors: bool) -> None:
        """The stop sequence: torque off (or hold) every calibrated servo, watchdog off.

        Every problem lands in `stop_report`; with ``raise_errors`` those on servos not
        declared faulted (`declare_faulted`) raise one `HardwareError` naming them all.
        """
        self._reset_port()
        problems: list[str] = []
        expected: list[str] = []
        all_idx = list(range(len(self.table)))
        faulted = self._declared_faulted

        def note(i: int, problem: str) -> None:
            (expected if i in faulted else problems).append(problem)

        if not hold:
            for i in all_idx:
                problem = self._write(i, "torque_enable", 0, tries=3)
                if problem:
                    note(i, problem)
                else:
                    self._torque_on[i] = False
        else:
            self._holding = True
        if self._watchdog_armed:
            for i in all_idx:
                problem = self._write(i, "bus_watchdog", 0, tries=3)
                if problem and hold:
                    note(i, problem)
            self._watchdog_armed = False
        self.stop_report = [f"{p} (declared faulted)" for p in expected] + problems
        if expected:
            log.warning("stop: " + "; ".join(self.stop_report[: len(expected)]))
        if problems:
            message = "stop: " + "; ".join(problems)
            if raise_errors:
                raise HardwareError(message)
            log.error(message)

    @_patient
    def hardware_errors(self) -> dict[str, list[str]]:
        """Latched hardware errors by joint name; reads register 70 of every servo now."""
        self._require_open()
        for i in range(len(self.table)):
            status = self._read(i, "hardware_error_status")
            if status:
                decoded = faults.decode_hardware_error(status)
                if self._hw_errors.get(i) != decoded:
                    self.counters["hardware_errors"] += 1
                self._hw_errors[i] = decoded
            elif status == 0:
                self._hw_errors.pop(i, None)
        return self._named_errors()

    @_patient
    def recover(self, joints: Sequence[str]) -> None:
        """REBOOT the named servos, re-configure them, torque on again (explicit only).

        After a reboot the servo comes back with torque off and its RAM at defaults, so the
        configuration is written again and Goal Position is set to where the joint is now
        before torque returns: the joint does not jump.
        """
        self._require_open()
        idx = self._indices(joints)
        torque_wanted = [i for i in idx if self._torque_on[i] or self._watchdog_armed]
        problems = []
        for i in idx:
            result, _ = self.ph.reboot(self.port, int(self.table.ids[i]))
            if result != COMM_SUCCESS:
                problems.append(f"{self.table.label(i)}: reboot: {self.ph.getTxRxResult(result)}")
                continue
            self._torque_on[i] = False
            self._hw_errors.pop(i, None)
            self._declared_faulted.discard(i)
        if problems:
            raise HardwareError("; ".join(problems))
        deadline = _now() + 2.0
        for i in idx:  # a rebooting servo answers again after a few hundred ms at most
            while self._read(i, "model_number", tries=1) is None:
                if _now() > deadline:
                    raise HardwareError(f"{self.table.label(i)}: silent after reboot")
                time.sleep(0.01)
        for i in idx:
            for name, value in (
                ("return_delay_time", 0),
                ("operating_mode", POSITION_MODE),
                ("homing_offset", self.table.joints[i].homing_offset),
                ("min_position_limit", int(self.table.min_ticks[i])),
                ("max_position_limit", int(self.table.max_ticks[i])),
            ):
                problem = self._ensure(i, name, value)
                if problem:
                    raise HardwareError(problem)
        if torque_wanted:
            self.set_torque(True, [self.table.names[i] for i in torque_wanted])
            if self._watchdog_armed and self._watchdog_s:
                units = round(self._watchdog_s / WATCHDOG_UNIT_S)
                for i in torque_wanted:
                    problem = self._write(i, "bus_watchdog", units)
                    if problem:
                        raise HardwareError(problem)


def model_name(number: int) -> str:
    return model_numbers().get(number, f"model number {number}")


def mismatch_report(expected: dict[int, tuple[str, str]], found: dict[int, str | None]) -> str:
    """One line: missing servos, wrong models, unexpected IDs ('' when all is as expected).

    ``expected``: ID -> (joint name, model); ``found``: ID -> model name, None if silent.
    """
    problems = []
    for sid, (name, model) in sorted(expected.items()):
        got = found.get(sid)
        label = f"servo {sid} ({name})" if name else f"servo {sid}"
        if got is None:
            problems.append(f"{label}: missing")
        elif got.upper() != model.upper():
            problems.append(f"{label}: expected {model}, found {got}")
    for sid in sorted(set(found) - set(expected)):
        if found[sid] is not None:
            problems.append(f"unexpected servo {sid} ({found[sid]})")
    return "; ".join(problems)


@contextlib.contextmanager
def _sigint_deferred() -> Iterator[None]:
    """Hold a second Ctrl+C until the stop sequence is done (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []

    def handler(signum, frame):
        received.append(signum)

    try:
        old = signal.signal(signal.SIGINT, handler)
    except ValueError:
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
    if received:
        raise KeyboardInterrupt
