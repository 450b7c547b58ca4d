"""Fixtures for the driver tests: calibrated joints and an emulated chain behind a real pty.

Every bus test goes through the real dynamixel-sdk on pyserial to the emulator process, so
the bytes are the ones a real chain would see. Emulators started here are checked to be
gone after each test (like python-can's "no virtual bus left open").
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence

import pytest

from hardware.driver import ServoBus
from hardware.emulator import EmulatedBus, ServoSpec
from hardware.joints import JointServo

BAUD_1M = 1_000_000
BAUD_REGISTER = {57_600: 1, 115_200: 2, 1_000_000: 3, 2_000_000: 4, 3_000_000: 5, 4_000_000: 6}
# Generous: these tests check behaviour, not speed, on a shared 2-core machine.
TEST_MARGIN_S = 0.005

_started: list[EmulatedBus] = []


def make_joints(ids: Sequence[int], models: Sequence[str] | None = None) -> list[JointServo]:
    """Joints j<ID>: zero at mid-turn, alternating directions, +-1.2 rad."""
    models = models or ["XL330-M288"] * len(ids)
    return [
        JointServo(
            name=f"j{sid}",
            servo_id=sid,
            model=model,
            zero_ticks=2048,
            direction=1 if k % 2 == 0 else -1,
            min_rad=-1.2,
            max_rad=1.2,
            max_speed_rad_s=8.0,
        )
        for k, (sid, model) in enumerate(zip(ids, models, strict=True))
    ]


def specs_for(joints: Sequence[JointServo], baud: int = BAUD_1M, **registers) -> list[ServoSpec]:
    regs = {"baud_rate": BAUD_REGISTER[baud], **registers}
    return [ServoSpec(j.servo_id, j.model, dict(regs)) for j in joints]


@contextlib.contextmanager
def emulated(specs, *, at_ticks: int | None = 2048, **kw) -> Iterator[EmulatedBus]:
    """An emulated chain; each horn turned by hand to ``at_ticks`` (mid-range) first."""
    kw.setdefault("baud", BAUD_1M)
    with EmulatedBus(specs, **kw) as bus:
        _started.append(bus)
        if at_ticks is not None:
            for spec in specs:
                bus.move_by_hand(spec.id, at_ticks)
        yield bus


@contextlib.contextmanager
def streaming(port: str, joints, **kw) -> Iterator[ServoBus]:
    """A verified, configured bus with torque on (and the watchdog armed)."""
    watchdog_s = kw.pop("watchdog_s", 0.5)
    with servo_bus(port, joints, **kw) as bus:
        bus.verify()
        bus.configure()
        with bus.torque(watchdog_s=watchdog_s):
            yield bus


def servo_bus(port: str, joints, **kw) -> ServoBus:
    kw.setdefault("timeout_margin_s", TEST_MARGIN_S)
    kw.setdefault("check_unexpected", False)
    return ServoBus(port, BAUD_1M, joints, **kw)


@pytest.fixture(autouse=True)
def _no_emulator_left_running():
    yield
    alive = []
    for bus in _started:
        try:
            if bus.alive():
                alive.append(bus)
        except Exception:
            pass
    _started.clear()
    assert not alive, "an emulated bus was left running after the test"


class DriverKit:
    """The helpers above, handed to tests as the ``kit`` fixture (tests cannot import
    conftest under --import-mode=importlib)."""

    BAUD_1M = BAUD_1M
    make_joints = staticmethod(make_joints)
    specs_for = staticmethod(specs_for)
    emulated = staticmethod(emulated)
    streaming = staticmethod(streaming)
    servo_bus = staticmethod(servo_bus)


@pytest.fixture
def kit() -> type[DriverKit]:
    return DriverKit
