"""Loop rate of the driver: write + read cycles per second on the emulated bus with wire timing.

For 12 and 16 XL330 servos at 1 Mbps and 4 Mbps (Return Delay Time 0, as `configure` sets
it), runs `ServoBus.cycle` back to back (no sleeping) and prints, side by side in one run:

- achieved cycles/s, and the computed wire ceiling for exactly the same packets
  (SYNC_WRITE + FAST_SYNC_READ, or SYNC_READ for the fallback), and their ratio;
- CPU time per cycle of this (host) process, and the mean write / read / total times.

The emulator runs in its own process and paces bytes at 10 bits each at the line rate, so
the ceiling is the wire's; what the ratio loses is the host's and the pty's overhead.
Target: >= 80 % of the ceiling. For comparison, users report pypot at ~50 Hz and LeRobot
at 30-60 Hz for similar chains (with USB latency and return delays they did not remove).

    /work/venv/bin/python benchmarks/bench_loop.py [--seconds 2] [--plain]
"""

from __future__ import annotations

import argparse
import contextlib
import time

import numpy as np
from _machine import machine  # benchmarks/_machine.py, beside this script

from hardware.driver import ServoBus, wire
from hardware.emulator import EmulatedBus, ServoSpec
from hardware.joints import JointServo


def run_case(n: int, baud: int, seconds: float, fast: bool) -> dict:
    joints = [
        JointServo(f"j{i}", i, "XL330-M288", 2048, 1, -1.0, 1.0, max_speed_rad_s=20.0)
        for i in range(1, n + 1)
    ]
    specs = [ServoSpec(j.servo_id) for j in joints]
    with EmulatedBus(specs, baud=baud, wire_time=True) as emu:
        for s in specs:
            emu.move_by_hand(s.id, 2048)
        bus = ServoBus(
            emu.port, baud, joints, check_unexpected=False, fast_read=None if fast else False
        )
        with bus:
            bus.verify()
            bus.configure()
            with bus.torque(watchdog_s=0.5):
                for _ in range(50):  # warm up
                    bus.cycle(np.zeros(n))
                k = 0
                tw = tr = tt = 0.0
                fails = 0
                t0, c0 = time.perf_counter(), time.process_time()
                while time.perf_counter() - t0 < seconds:
                    goal = np.full(n, 0.2 * np.sin(k * 0.01))
                    r = bus.cycle(goal)
                    tw += r.t_write_s
                    tr += r.t_read_s
                    tt += r.t_total_s
                    fails += not r.read_ok
                    k += 1
                wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    ceiling = wire.cycle_wire(n, baud, fast=fast, return_delay_s=0.0)
    achieved = k / wall
    return {
        "n": n,
        "baud": baud,
        "read": "fast" if fast else "plain",
        "cycles": k,
        "hz": achieved,
        "ceiling_hz": ceiling.ceiling_hz,
        "ratio": achieved / ceiling.ceiling_hz,
        "cpu_ms": cpu / k * 1e3,
        "write_ms": tw / k * 1e3,
        "read_ms": tr / k * 1e3,
        "total_ms": tt / k * 1e3,
        "fails": fails,
    }


def run_sdk_case(n: int, baud: int, seconds: float) -> float:
    """The same cycle with the bare SDK (PortHandler, GroupSyncWrite, fastSyncRead): cycles/s.

    Busy-polling reads and the SDK's own timeouts; the servos configured the same way.
    """
    from dynamixel_sdk import GroupSyncRead, GroupSyncWrite, PacketHandler, PortHandler

    specs = [ServoSpec(i, registers={"return_delay_time": 0}) for i in range(1, n + 1)]
    with EmulatedBus(specs, baud=baud, wire_time=True) as emu:
        port = PortHandler(emu.port)
        port.openPort()
        port.setBaudRate(baud)
        ph = PacketHandler(2.0)
        for i in range(1, n + 1):
            ph.write1ByteTxRx(port, i, 64, 1)
        write = GroupSyncWrite(port, ph, 116, 4)
        read = GroupSyncRead(port, ph, 132, 4)
        for i in range(1, n + 1):
            read.addParam(i)
        k = 0
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            write.clearParam()
            goal = 2048 + int(100 * np.sin(k * 0.01))
            for i in range(1, n + 1):
                write.addParam(i, list(goal.to_bytes(4, "little")))
            write.txPacket()
            with contextlib.suppress(IndexError):
                read.fastSyncRead()
            k += 1
        wall = time.perf_counter() - t0
        port.closePort()
    return k / wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="per case")
    ap.add_argument("--plain", action="store_true", help="also measure the SYNC_READ fallback")
    ap.add_argument(
        "--repeat", type=int, default=3, help="runs per case; best and median are printed"
    )
    args = ap.parse_args()
    print(f"machine: {machine()}")
    print("emulated bus with wire timing; write = SYNC_WRITE goal, read = (FAST_)SYNC_READ present")
    print(
        "'bare SDK': the same write + fast read with dynamixel-sdk alone (busy-polling), best run"
    )
    print(
        f"{args.repeat} runs of {args.seconds:g} s per case; best run shown, median beside it "
        "(the machine is shared: the median shows the noise)"
    )
    header = (
        f"{'servos':>6} {'baud':>9} {'read':>5} {'cycles/s':>9} {'median':>7} {'ceiling':>8} "
        f"{'ratio':>6} {'med.':>5} {'cpu ms':>7} {'write ms':>8} {'read ms':>8} "
        f"{'cycle ms':>8} {'failed':>6} {'bare SDK':>8}"
    )
    print(header)
    modes = [True, False] if args.plain else [True]
    for fast in modes:
        for baud in (1_000_000, 4_000_000):
            for n in (12, 16):
                runs = [run_case(n, baud, args.seconds, fast) for _ in range(max(1, args.repeat))]
                runs.sort(key=lambda x: x["hz"])
                r, med = runs[-1], runs[len(runs) // 2]
                sdk_text = f"{'':>8}"
                if fast:
                    reps = range(max(1, args.repeat))
                    sdk_text = f"{max(run_sdk_case(n, baud, args.seconds) for _ in reps):>8.0f}"
                print(
                    f"{r['n']:>6} {r['baud']:>9} {r['read']:>5} {r['hz']:>9.0f} "
                    f"{med['hz']:>7.0f} {r['ceiling_hz']:>8.0f} {r['ratio']:>6.0%} "
                    f"{med['ratio']:>5.0%} {r['cpu_ms']:>7.3f} {r['write_ms']:>8.3f} "
                    f"{r['read_ms']:>8.3f} {r['total_ms']:>8.3f} {r['fails']:>6} {sdk_text}",
                    flush=True,
                )


if __name__ == "__main__":
    main()
