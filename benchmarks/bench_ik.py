"""IK mapper throughput for the default puppet: vectorised batch vs frame by frame.

    python benchmarks/bench_ik.py [--verb salsa] [--seconds 60] [--rate 100]

The landmarks come from a real simulation of a built-in verb (salsa has all 13 landmarks,
so every limb of the puppet is solved). Targets (issue 6): 60 s at 100 Hz (6000 frames) in
under 50 ms batch; one live frame (`map_frame`) in under 200 us. Both are measured in the
same run, side by side; times are medians over repeats (the machine is shared).

The live path (`puppet.ik_frame`, Python floats) is also timed against the vectorised
solver run on a one-frame array (what `map_frame` did before it), frame by frame
interleaved so that both see the same machine load.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from _machine import machine  # benchmarks/_machine.py, beside this script

from puppet.fk import fk
from puppet.ik import IKMapper
from sim.engine import Simulation
from sim.model import load_model


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--verb", default="salsa")
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--rate", type=float, default=100.0)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()

    trajectory = Simulation(load_model(args.verb)).run(args.seconds, args.rate)
    marks = trajectory.landmark_positions()
    frames = len(trajectory)
    mapper = IKMapper("dancer")
    print(f"machine: {machine()}")
    print(
        f"puppet dancer ({len(mapper.joint_names)} joints), verb {args.verb}: {frames} frames "
        f"({args.seconds:g} s at {args.rate:g} Hz), landmarks {', '.join(sorted(marks))}"
    )

    batch_mapper = IKMapper("dancer")
    batch_times = []
    for _ in range(args.repeats):
        batch_mapper.reset_clamps()
        t0 = time.perf_counter()
        batch = batch_mapper.map_trajectory(marks)
        batch_times.append(time.perf_counter() - t0)
    batch_s = statistics.median(batch_times)

    rows = [{k: v[f] for k, v in marks.items()} for f in range(frames)]
    mapper = IKMapper("dancer")
    mapper.reset(rows[0])
    # The vectorised solver on one frame: the private path `map_trajectory` runs, given
    # the live placement and a (1, L, 3) stack, as the old `map_frame` did.
    one_frame = IKMapper("dancer")
    one_frame.reset(rows[0])
    placement = one_frame._placement
    per_frame = np.empty(frames)
    per_frame_vectorised = np.empty(frames)
    live = np.empty_like(batch)
    for f, row in enumerate(rows):
        t0 = time.perf_counter()
        live[f] = mapper.map_frame(row)
        t1 = time.perf_counter()
        points = [row[k] for k in placement.real_names] + list(placement.planted.values())
        stacked = np.array([points], dtype=np.float64)
        one_frame._solve(placement, stacked)
        t2 = time.perf_counter()
        per_frame[f] = t1 - t0
        per_frame_vectorised[f] = t2 - t1
    agree = float(np.abs(live - batch).max())

    fk_times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        fk(mapper.description, batch)
        fk_times.append(time.perf_counter() - t0)

    frame_us = float(np.median(per_frame) * 1e6)
    vector_us = float(np.median(per_frame_vectorised) * 1e6)
    print(
        f"batch map_trajectory: {batch_s * 1e3:8.2f} ms for {frames} frames "
        f"= {frames / batch_s:12,.0f} frames/s   (target < 50 ms for 6000)"
    )
    print(
        f"live  map_frame:      {frame_us:8.1f} us per frame median, p99 "
        f"{np.percentile(per_frame, 99) * 1e6:.1f} us = {1e6 / frame_us:12,.0f} frames/s"
        "   (target < 200 us)"
    )
    print(
        f"vectorised, 1 frame:  {vector_us:8.1f} us per frame median, p99 "
        f"{np.percentile(per_frame_vectorised, 99) * 1e6:.1f} us   (interleaved with the above)"
    )
    print(f"live speed-up over the vectorised solver on one frame: {vector_us / frame_us:.1f}x")
    print(f"batch / live speed-up: {frame_us * 1e-6 * frames / batch_s:.0f}x (same run)")
    print(f"FK of the batch: {statistics.median(fk_times) * 1e3:.2f} ms")
    same = mapper.clamps == batch_mapper.clamps == one_frame.clamps
    print(
        f"live vs batch max difference: {agree:.2e} rad; clamps {sum(mapper.clamps.values())} "
        f"({'the same' if same else 'DIFFERENT'} on all three paths)"
    )


if __name__ == "__main__":
    main()
