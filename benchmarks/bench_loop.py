"""Loop rate of the driver: write + read cycles per second on the emulated bus with wire timing.

For 12 and 16 XL330 servos at 1 Mbps and 4 Mbps (Return Delay Time 0, as `configure` sets
it), runs `ServoBus.cycle` back to back (no sleeping) and prints, side by side in one run:

- achieved cycles/s, and the computed wire ceiling for exactly the same packets
  (SYNC_WRITE + FAST_SYNC_READ, or SYNC_READ for the fallback), and their ratio;
- for both loops the driver offers: ``cycle`` (one call per cycle: the host's work sits
  between a reply and the next request) and ``stream`` (`ServoBus.stream`, pipelined: the
  next packets are built while the bytes fly and leave the moment the reply is in);
- CPU time per cycle of this (host) process, and the mean write / read / total times
  of one cycle (`CycleResult` times; in ``stream`` a cycle's write time includes waiting
  for the previous reply, and its total overlaps the next cycle, so only cycles/s add up);
- beside them, two references measured in the same run on the same emulator: "bare SDK"
  (the same write + fast read with dynamixel-sdk alone, busy-polling) and "no host"
  (the same bytes, built once, written and read back with raw os.write/os.read: what the
  pty and the emulator allow when the host does no work at all).

The emulator runs in its own process and paces bytes at 10 bits each at the line rate, so
the ceiling is the wire's; what the ratio loses is the host's and the pty's overhead (the
"no host" column is the pty's share). Target: >= 80 % of the ceiling. For comparison,
users report pypot at ~50 Hz and LeRobot at 30-60 Hz for similar chains (with USB latency
and return delays they did not remove).

    /work/venv/bin/python benchmarks/bench_loop.py [--seconds 2] [--plain] [--repeat 3]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import time
from collections.abc import Iterator

import numpy as np
from _machine import machine  # benchmarks/_machine.py, beside this script

from hardware.driver import ServoBus, wire
from hardware.emulator import EmulatedBus, ServoSpec
from hardware.joints import JointServo


def run_case(n: int, baud: int, seconds: float, fast: bool, pipelined: bool = False) -> dict:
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

                def goals():
                    nonlocal k
                    while time.perf_counter() - t0 < seconds:
                        yield np.full(n, 0.2 * np.sin(k * 0.01))
                        k += 1

                results = bus.stream(goals()) if pipelined else map(bus.cycle, goals())
                for r in results:
                    tw += r.t_write_s
                    tr += r.t_read_s
                    tt += r.t_total_s
                    fails += not r.read_ok
                wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    ceiling = wire.cycle_wire(n, baud, fast=fast, return_delay_s=0.0)
    achieved = k / wall
    return {
        "n": n,
        "baud": baud,
        "read": "fast" if fast else "plain",
        "loop": "stream" if pipelined else "cycle",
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


@contextlib.contextmanager
def bare_sdk(n: int, baud: int) -> Iterator[tuple]:
    """An emulated chain (Return Delay 0) and the SDK's own PortHandler and PacketHandler."""
    from dynamixel_sdk import PacketHandler, PortHandler

    specs = [ServoSpec(i, registers={"return_delay_time": 0}) for i in range(1, n + 1)]
    with EmulatedBus(specs, baud=baud, wire_time=True) as emu:
        port = PortHandler(emu.port)
        port.openPort()
        port.setBaudRate(baud)
        try:
            yield port, PacketHandler(2.0)
        finally:
            port.closePort()


def run_sdk_case(n: int, baud: int, seconds: float) -> float:
    """The same cycle with the bare SDK (PortHandler, GroupSyncWrite, fastSyncRead): cycles/s.

    Busy-polling reads and the SDK's own timeouts; the servos configured the same way.
    """
    from dynamixel_sdk import GroupSyncRead, GroupSyncWrite

    with bare_sdk(n, baud) as (port, ph):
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
    return k / wall


def run_no_host_case(n: int, baud: int, seconds: float) -> float:
    """The cycle's bytes, built once by the SDK, then written and read back raw: cycles/s.

    No packet building, no CRC, no decoding: what the pty and the emulator allow.
    """
    from dynamixel_sdk import GroupSyncRead, GroupSyncWrite

    with bare_sdk(n, baud) as (port, ph):
        sent: list[bytes] = []
        write_port = port.writePort
        port.writePort = lambda packet: (sent.append(bytes(packet)), write_port(packet))[1]
        write = GroupSyncWrite(port, ph, 116, 4)
        for i in range(1, n + 1):
            write.addParam(i, [0, 8, 0, 0])
        write.txPacket()
        read = GroupSyncRead(port, ph, 132, 4)
        for i in range(1, n + 1):
            read.addParam(i)
        with contextlib.suppress(IndexError):
            read.fastSyncRead()
        request = sent[-2] + sent[-1]
        reply_len = wire.fast_sync_read_reply_bytes(n)
        fd = port.ser.fileno()
        k = 0
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            os.write(fd, request)
            got = 0
            while got < reply_len:
                with contextlib.suppress(BlockingIOError):
                    got += len(os.read(fd, reply_len - got))
            k += 1
        wall = time.perf_counter() - t0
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
        f"{'servos':>6} {'baud':>9} {'read':>5} {'loop':>6} {'cycles/s':>9} {'median':>7} "
        f"{'ceiling':>8} {'ratio':>6} {'med.':>5} {'cpu ms':>7} {'write ms':>8} "
        f"{'read ms':>8} {'cycle ms':>8} {'failed':>6} {'bare SDK':>8} {'no host':>8}"
    )
    print(header)
    modes = [True, False] if args.plain else [True]
    reps = range(max(1, args.repeat))
    for fast in modes:
        for baud in (1_000_000, 4_000_000):
            for n in (12, 16):
                refs = ["", ""]
                if fast:
                    ceiling = wire.cycle_wire(n, baud, fast=True, return_delay_s=0.0).ceiling_hz
                    sdk = max(run_sdk_case(n, baud, args.seconds) for _ in reps)
                    floor = max(run_no_host_case(n, baud, args.seconds) for _ in reps)
                    refs = [f"{sdk:.0f} {sdk / ceiling:.0%}", f"{floor:.0f} {floor / ceiling:.0%}"]
                for pipelined in (False, True):
                    runs = [run_case(n, baud, args.seconds, fast, pipelined) for _ in reps]
                    runs.sort(key=lambda x: x["hz"])
                    r, med = runs[-1], runs[len(runs) // 2]
                    print(
                        f"{r['n']:>6} {r['baud']:>9} {r['read']:>5} {r['loop']:>6} "
                        f"{r['hz']:>9.0f} {med['hz']:>7.0f} {r['ceiling_hz']:>8.0f} "
                        f"{r['ratio']:>6.0%} {med['ratio']:>5.0%} {r['cpu_ms']:>7.3f} "
                        f"{r['write_ms']:>8.3f} {r['read_ms']:>8.3f} {r['total_ms']:>8.3f} "
                        f"{r['fails']:>6} {refs[0]:>8} {refs[1]:>8}",
                        flush=True,
                    )
                    refs = ["", ""]


if __name__ == "__main__":
    main()
