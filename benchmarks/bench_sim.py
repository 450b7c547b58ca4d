"""Steps per second of the engine, beside a per-link pure-Python loop of the same model.

Run: python benchmarks/bench_sim.py [--quick]

Three models: a 10-mass 3-D spring network (a chain with cross links, ~2N links, damped,
rest lengths, gravity, one end fixed), the documented salsa sketch (docs/examples:
zero-length and rest-length springs, a contact, axis masks: what dance verbs look like) and
a 100 x 100 spring grid (10 000 masses, ~20 000 links). Both engines run the same model
from the same state; the script checks that they agree and prints steps/s, link updates/s
and the ratio, measured in the same run (this machine is shared: only the side-by-side
ratio is meaningful).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from _machine import machine  # benchmarks/_machine.py, beside this script

from sim.engine import Simulation
from sim.model import Model, load_model, model_from_document


def network_document(n: int) -> dict:
    """A chain of n masses with second-neighbour links: about 2n links, mass 0 fixed."""
    rng = np.random.default_rng(1)
    masses = []
    for k in range(n):
        position = [0.1 * k, 0.02 * math.sin(k), 0.9 + 0.01 * rng.standard_normal()]
        masses.append({"name": f"m{k}", "mass": 0.5, "position": position})
    masses[0]["fixed"] = True
    del masses[0]["mass"]
    masses[-1]["velocity"] = [0.0, 0.3, 0.0]
    links = []
    for k in range(n - 1):
        links.append(
            {
                "kind": "spring",
                "between": [f"m{k}", f"m{k + 1}"],
                "stiffness": 300.0,
                "damping": 0.05,
            }
        )
    for k in range(n - 2):
        links.append(
            {
                "kind": "spring",
                "between": [f"m{k}", f"m{k + 2}"],
                "stiffness": 100.0,
                "damping": 0.05,
            }
        )
    return {
        "model": {"name": f"network{n}", "dt": 0.001, "gravity": [0.0, 0.0, -9.81]},
        "mass": masses,
        "link": links,
    }


def grid_document(side: int) -> dict:
    """A side x side grid of masses, springs to right and lower neighbours, corners fixed."""
    masses, links = [], []
    for r in range(side):
        for c in range(side):
            mass = {"name": f"g{r}_{c}", "position": [0.05 * c, 0.05 * r, 0.0]}
            if (r, c) in ((0, 0), (0, side - 1)):
                mass["fixed"] = True
            else:
                mass["mass"] = 0.1
            masses.append(mass)
            if c + 1 < side:
                links.append(
                    {
                        "kind": "spring",
                        "between": [f"g{r}_{c}", f"g{r}_{c + 1}"],
                        "stiffness": 50.0,
                        "damping": 0.01,
                    }
                )
            if r + 1 < side:
                links.append(
                    {
                        "kind": "spring",
                        "between": [f"g{r}_{c}", f"g{r + 1}_{c}"],
                        "stiffness": 50.0,
                        "damping": 0.01,
                    }
                )
    return {
        "model": {"name": f"grid{side}", "dt": 0.001, "gravity": [0.0, 0.0, -9.81]},
        "mass": masses,
        "link": links,
    }


class PythonLoop:
    """The straightforward engine: the same scheme and formulas, one link at a time.

    Handles what the benchmarked models use: springs (zero-length isotropic, or with a rest
    length and damping along the link), contacts, attractions, axis masks, constant forces.
    """

    def __init__(self, model: Model) -> None:
        self.dt = model.dt
        self.x = [list(map(float, p)) for p in model.x0]
        self.xp = [
            [p[a] - v[a] * model.dt for a in range(3)]
            for p, v in zip(model.x0, model.v0, strict=True)
        ]
        self.scale = [
            0.0 if f else model.dt**2 / m for f, m in zip(model.fixed, model.mass, strict=True)
        ]
        self.const = [list(map(float, f)) for f in model.force]
        self.links = []
        for group in (model.springs, model.contacts, model.attractions):
            for k in range(len(group)):
                self.links.append(
                    (
                        group.kind,
                        int(group.i[k]),
                        int(group.j[k]),
                        float(group.stiffness[k]),
                        float(group.damping[k]) / model.dt,
                        float(group.length[k]),
                        [float(a) for a in group.axes[k]],
                    )
                )

    def step(self, n: int) -> None:
        x, xp = self.x, self.xp
        for _ in range(n):
            f = [list(c) for c in self.const]
            for kind, i, j, k, z, length, (ax, ay, az) in self.links:
                xi, xj, pi, pj = x[i], x[j], xp[i], xp[j]
                dx, dy, dz = (xj[0] - xi[0]) * ax, (xj[1] - xi[1]) * ay, (xj[2] - xi[2]) * az
                rx = dx - (pj[0] - pi[0]) * ax
                ry = dy - (pj[1] - pi[1]) * ay
                rz = dz - (pj[2] - pi[2]) * az
                if kind == "spring" and length == 0.0:
                    fx, fy, fz = -k * dx - z * rx, -k * dy - z * ry, -k * dz - z * rz
                else:
                    d = math.sqrt(dx * dx + dy * dy + dz * dz)
                    if (kind == "contact" and d >= length) or (
                        kind == "attraction" and d <= length
                    ):
                        continue
                    rate = (rx * dx + ry * dy + rz * dz) / (d * d)
                    c = -(k * (d - length) / d + z * rate)
                    fx, fy, fz = c * dx, c * dy, c * dz
                fi, fj = f[i], f[j]
                fi[0] -= fx
                fi[1] -= fy
                fi[2] -= fz
                fj[0] += fx
                fj[1] += fy
                fj[2] += fz
            new = []
            for m, (p, q, fm) in enumerate(zip(x, xp, f, strict=True)):
                s = self.scale[m]
                new.append(
                    [
                        2 * p[0] - q[0] + fm[0] * s,
                        2 * p[1] - q[1] + fm[1] * s,
                        2 * p[2] - q[2] + fm[2] * s,
                    ]
                )
            x, xp = new, x
        self.x, self.xp = x, xp


def measure(step, steps: int, repeats: int) -> float:
    """Best steps/s over `repeats` runs of `steps` steps (best: least disturbed by others)."""
    best = 0.0
    for _ in range(repeats):
        start = time.perf_counter()
        step(steps)
        best = max(best, steps / (time.perf_counter() - start))
    return best


def bench(model: Model, numpy_steps: int, python_steps: int, repeats: int) -> None:
    links = model.n_links
    sim = Simulation(model)
    loop = PythonLoop(model)
    check = min(python_steps, 1000)  # longer runs of chaotic networks amplify rounding
    sim.step(check)
    loop.step(check)
    error = float(np.abs(sim._x - np.array(loop.x)).max())
    fast = measure(sim.step, numpy_steps, repeats)
    slow = measure(loop.step, python_steps, repeats)
    print(
        f"{model.name}: {len(model.names)} masses ({int(model.fixed.sum())} fixed), {links} links"
    )
    print(f"  numpy engine : {fast:12,.0f} steps/s  {fast * links:14,.0f} link updates/s")
    print(f"  python loop  : {slow:12,.0f} steps/s  {slow * links:14,.0f} link updates/s")
    print(
        f"  ratio numpy/python: {fast / slow:.1f}x   "
        f"(positions agree to {error:.1e} m after {check} steps)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps, for a smoke run")
    args = parser.parse_args()
    scale = 0.1 if args.quick else 1.0
    print(f"machine: {machine()}")
    network = model_from_document(network_document(10), origin="verb:network10")
    bench(network, int(200_000 * scale), int(20_000 * scale), 3)
    salsa = load_model(
        os.path.join(os.path.dirname(__file__), "..", "docs", "examples", "salsa-sketch.toml")
    )
    bench(salsa, int(200_000 * scale), int(20_000 * scale), 3)
    grid = model_from_document(grid_document(100), origin="verb:grid100")
    bench(grid, int(2_000 * scale) or 50, 5, 2)
    print("targets: >= 40,000 steps/s (10 masses), >= 1.5e7 link updates/s (grid)")


if __name__ == "__main__":
    main()
