"""Cost of the built-in verbs: building the model, simulating it, drawing it.

For each verb: the time to build its document and Model (tempo maths included), steps per
second of a 10 s run (1 kHz model) with frames at 100 Hz, and the real-time factor. Then
the pictures of `walk` (3 s at 50 Hz): `--plot` PNG and `--animate` GIF, seconds each.
A live dance needs 1 000 steps a second; every verb should be far above that.

Run:  /work/venv/bin/python benchmarks/bench_verbs.py [--seconds 10]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from _machine import machine  # benchmarks/_machine.py, beside this script

from sim import pictures
from sim.engine import Simulation
from sim.model import load_model
from sim.verbs import REGISTRY


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per verb")
    args = parser.parse_args()
    print(machine())
    print(f"{'verb':<15} {'masses':>6} {'links':>5} {'build ms':>9} {'steps/s':>10} {'x real':>7}")
    for name in REGISTRY:
        started = time.perf_counter()
        model = load_model(name)
        build = time.perf_counter() - started
        sim = Simulation(model)
        started = time.perf_counter()
        sim.run(args.seconds, 100.0)
        wall = time.perf_counter() - started
        rate = sim.steps / wall
        print(
            f"{name:<15} {int((~model.fixed).sum()):>6} {model.n_links:>5} "
            f"{build * 1e3:>9.1f} {rate:>10,.0f} {rate * model.dt:>7.0f}"
        )
    traj = Simulation(load_model("walk")).run(3.0, 50.0)
    with tempfile.TemporaryDirectory() as folder:
        started = time.perf_counter()
        pictures.plot(traj, os.path.join(folder, "walk.png"))
        png = time.perf_counter() - started
        started = time.perf_counter()
        pictures.animate(traj, os.path.join(folder, "walk.gif"), progress=False)
        gif = time.perf_counter() - started
    print(f"walk 3 s pictures: --plot PNG {png:.2f} s, --animate GIF (76 frames) {gif:.2f} s")


if __name__ == "__main__":
    main()
