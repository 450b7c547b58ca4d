"""Torque is off after every way out of a stream; a killed host is stopped by the watchdog."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

HOST = Path(__file__).with_name("stream_host.py")
ROOT = Path(__file__).resolve().parents[2]


def torques(emu, ids):
    return [emu.read(i, "torque_enable") for i in ids]


def test_torque_off_after_normal_exit_and_watchdog_disarmed(kit):
    joints = kit.make_joints(range(1, 5))
    ids = [j.servo_id for j in joints]
    with kit.emulated(kit.specs_for(joints)) as emu, kit.servo_bus(emu.port, joints) as bus:
        bus.verify()
        bus.configure()
        with bus.torque(watchdog_s=0.1):
            assert torques(emu, ids) == [1, 1, 1, 1]
            assert [emu.read(i, "bus_watchdog") for i in ids] == [5] * 4
            bus.cycle(np.zeros(4))
        assert torques(emu, ids) == [0, 0, 0, 0]
        assert [emu.read(i, "bus_watchdog") for i in ids] == [0] * 4


def test_torque_off_after_exception(kit):
    joints = kit.make_joints(range(1, 4))
    ids = [j.servo_id for j in joints]
    with kit.emulated(kit.specs_for(joints)) as emu:
        with pytest.raises(ZeroDivisionError), kit.streaming(emu.port, joints):
            assert torques(emu, ids) == [1, 1, 1]
            _ = 1 / 0
        assert torques(emu, ids) == [0, 0, 0]


def test_hold_keeps_torque_and_disarms_watchdog(kit):
    joints = kit.make_joints(range(1, 3))
    ids = [j.servo_id for j in joints]
    with kit.emulated(kit.specs_for(joints)) as emu:
        with kit.servo_bus(emu.port, joints) as bus:
            bus.verify()
            bus.configure()
            with bus.torque(hold=True, watchdog_s=0.1):
                bus.cycle(np.array([0.2, 0.2]))
            assert torques(emu, ids) == [1, 1]
            assert [emu.read(i, "bus_watchdog") for i in ids] == [0, 0]
            time.sleep(0.25)  # longer than the watchdog: nothing trips, it keeps holding
            assert [emu.read(i, "bus_watchdog") for i in ids] == [0, 0]
        assert torques(emu, ids) == [1, 1]  # closing the port does not undo a hold


def test_torque_on_needs_configure(kit):
    joints = kit.make_joints([1])
    with kit.emulated(kit.specs_for(joints)) as emu, kit.servo_bus(emu.port, joints) as bus:
        bus.verify()
        with pytest.raises(Exception, match="configure"), bus.torque():
            pass
        assert emu.read(1, "torque_enable") == 0


def start_host(port: str, ids, watchdog_s: float, pause_s: float = 0.01) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        [sys.executable, str(HOST), port, ",".join(map(str, ids)), str(watchdog_s), str(pause_s)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    line = proc.stdout.readline()  # blocks until the host streams (or dies)
    if line.strip() != "streaming":
        proc.kill()
        raise AssertionError(f"host did not start streaming: {line!r} {proc.stderr.read()}")
    return proc


@pytest.mark.parametrize("pause_s", [0.01, 0.0])  # 0: the signal lands mid-transaction
def test_torque_off_after_sigint(kit, pause_s):
    joints = kit.make_joints(range(1, 5))
    ids = [j.servo_id for j in joints]
    with kit.emulated(kit.specs_for(joints)) as emu:
        proc = start_host(emu.port, ids, watchdog_s=0.5, pause_s=pause_s)
        assert torques(emu, ids) == [1, 1, 1, 1]
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=20)
        assert proc.returncode == 130, err
        assert "stopped" in out
        assert torques(emu, ids) == [0, 0, 0, 0]
        assert [emu.read(i, "bus_watchdog") for i in ids] == [0] * 4


def test_sigkill_mid_stream_watchdog_stops_servos(kit):
    joints = kit.make_joints(range(1, 4))
    ids = [j.servo_id for j in joints]
    with kit.emulated(kit.specs_for(joints)) as emu:
        proc = start_host(emu.port, ids, watchdog_s=0.1)
        time.sleep(0.3)
        first = [emu.read(i, "present_position") for i in ids]
        time.sleep(0.1)
        assert [emu.read(i, "present_position") for i in ids] != first  # the sine moves them
        proc.kill()
        proc.wait(timeout=10)
        time.sleep(0.4)  # > 100 ms watchdog (+ emulator tick)
        assert [emu.read(i, "bus_watchdog") for i in ids] == [0xFF] * 3
        before = [emu.read(i, "present_position") for i in ids]
        time.sleep(0.2)
        after = [emu.read(i, "present_position") for i in ids]
        assert before == after  # stopped: nothing moves any more
        assert [emu.read(i, "moving") for i in ids] == [0, 0, 0]


def test_host_pause_longer_than_watchdog_is_reported_and_recoverable(kit):
    joints = kit.make_joints(range(1, 3))
    emu_cm = kit.emulated(kit.specs_for(joints))
    with emu_cm as emu, kit.streaming(emu.port, joints, watchdog_s=0.1) as bus:
        bus.cycle(np.zeros(2))
        time.sleep(0.35)  # the host stalls: the servos' watchdog expires
        r = bus.cycle(np.array([0.1, 0.1]))
        assert any("bus watchdog expired" in f and "servo 1 (j1)" in f for f in r.failures)
        assert r.hardware_errors == {"j1": ["watchdog"], "j2": ["watchdog"]}
        assert emu.read(1, "bus_watchdog") == 0xFF
        bus.recover(["j1", "j2"])
        assert [emu.read(i, "bus_watchdog") for i in (1, 2)] == [5, 5]
        target = np.array([0.2, 0.2])
        for _ in range(100):
            r = bus.cycle(target)
            if np.allclose(r.present_rad, target, atol=0.01):
                break
            time.sleep(0.005)
        assert np.allclose(r.present_rad, target, atol=0.01)
        assert r.hardware_errors == {}
