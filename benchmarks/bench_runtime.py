"""Benchmark the performance runtime on the emulated bus with wire timing.

Measures, for the default 16-servo puppet at 1 Mbps:

- the achieved loop rate and jitter (p50/p99 of how late each cycle started) dancing salsa
  live (simulation -> IK -> driver -> take) at 100 Hz;
- the highest rate the loop sustains (achieved >= 99 % of target, overruns <= 1 %), found
  by stepping up the rate, beside the computed wire ceiling for the same packets;
- the CPU time per cycle split into simulation, IK, bus and recording.

Run: ``python benchmarks/bench_runtime.py [--seconds 10] [--baud 1000000]``.
Prints the machine it ran on; no figure here is asserted by a test.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
from pathlib import Path

import numpy as np

from hardware.driver import wire
from puppet.ik import IKMapper
from puppet.runtime.performance import Performance, PerformanceConfig
from puppet.runtime.rig import open_rig
from puppet.runtime.sources import LiveSimulationSource
from puppet.runtime.take import TakeWriter
from sim.engine import Simulation
from sim.model import load_model


def machine() -> str:
    cpu = platform.processor() or "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (
        f"{platform.platform()} | {cpu} x{os.cpu_count()} | python {platform.python_version()}"
        f" | numpy {np.__version__}"
    )


def perform(baud: int, model, rate_hz: float, seconds: float, record_dir: Path) -> dict:
    """One live dance on a fresh emulated bus (the driver's cycle budget follows the rate)."""
    with open_rig(None, baud, rate_hz=rate_hz) as rig:
        assert len(rig.joints) == 16, f"default puppet has {len(rig.joints)} servos"
        return _perform(rig, model, rate_hz, seconds, record_dir)


def _perform(rig, model, rate_hz: float, seconds: float, record_dir: Path) -> dict:
    mapper = IKMapper(rig.description)
    source = LiveSimulationSource(Simulation(model), mapper, rig.joint_names, rate_hz)
    take_path = record_dir / f"bench-{rate_hz:.0f}.csv"
    take = TakeWriter(take_path, rig.joint_names, {"rate_hz": rate_hz}, force=True).open()
    config = PerformanceConfig(rate_hz=rate_hz, duration_s=seconds)
    stats = Performance(rig.bus, rig.joints, source, rig.rest_pose, config, take=take).run()
    return stats.to_dict()


def line(label: str, d: dict) -> str:
    cpu = d["cpu_us_per_cycle"]
    return (
        f"{label:<22} target {d['rate_hz_target']:7.1f} Hz"
        f"  achieved {d['rate_hz_achieved']:7.1f} Hz"
        f"  jitter p50 {d['jitter_us_p50']:6.1f} us  p99 {d['jitter_us_p99']:7.1f} us"
        f"  overruns {d['overruns']:4d}  read failures {d['read_failures']}"
        f"\n{'':<22} CPU us/cycle: sim {cpu['sim']:.1f}  ik {cpu['ik']:.1f}"
        f"  bus {cpu['bus']:.1f}  record {cpu['record']:.1f}"
        f"  (sim+ik+record = {100 * d['reference_cpu_fraction']:.2f} % of the period)"
    )


def sustained(d: dict) -> bool:
    return d["rate_hz_achieved"] >= 0.99 * d["rate_hz_target"] and d["overruns"] <= 0.01 * max(
        1, d["frames"]
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="dance length at 100 Hz")
    parser.add_argument("--probe-seconds", type=float, default=3.0, help="length per probe")
    parser.add_argument("--baud", type=int, default=1_000_000)
    parser.add_argument("--verb", default="salsa")
    args = parser.parse_args(argv)

    print("machine:", machine())
    n = 16
    ceiling = wire.cycle_wire(n, args.baud, fast=True)
    print(
        f"wire ceiling, {n} servos at {args.baud} bps, SYNC_WRITE + FAST_SYNC_READ: "
        f"{ceiling.total_s * 1e3:.3f} ms/cycle = {ceiling.ceiling_hz:.1f} Hz"
    )
    model = load_model(args.verb)
    with tempfile.TemporaryDirectory() as tmp:
        d100 = perform(args.baud, model, 100.0, args.seconds, Path(tmp))
        print(line("100 Hz", d100))
        best = None
        for fraction in (0.5, 0.6, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95):
            rate = round(fraction * ceiling.ceiling_hz, 1)
            d = perform(args.baud, model, rate, args.probe_seconds, Path(tmp))
            ok = sustained(d)
            print(line(f"{fraction:.0%} of ceiling", d) + ("" if ok else "   <- not sustained"))
            if not ok:
                break
            best = d
        if best is not None:
            print(
                f"highest sustained rate: {best['rate_hz_target']:.1f} Hz = "
                f"{100 * best['rate_hz_target'] / ceiling.ceiling_hz:.1f} % of the wire ceiling"
            )
        else:
            print("no probed rate was sustained")
    return 0


if __name__ == "__main__":
    sys.exit(main())
