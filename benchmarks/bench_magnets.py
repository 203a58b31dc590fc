"""Cost per magnet pair of every finite-magnet model, side by side with the point-dipole term.

    python benchmarks/bench_magnets.py            # d = h = 10 mm cylinders, interleaved repeats
    python benchmarks/bench_magnets.py --quick    # one repeat (CI smoke)

Each model is timed on identical cylinders on a square grid 1.5 d apart with
random in-plane moments (``magase.magnets.pair.cost_per_pair``; the number of
magnets per model hides per-call overhead: 40 for point / tabulated, 12 for
distributed / charges, 2 for exact), all pairs, median of repeats. The
existing :class:`magase.calculators.Dipoles` term is timed on the same layout.
Rounds are interleaved so that load from other processes spreads over all.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from magase.calculators import Dipoles
from magase.calculators.base import State
from magase.magnets import Cylinder
from magase.magnets.pair import cost_per_pair, per_pair_time

MODELS = (("point", {}), ("tabulated", {"table": {"nodes": 40, "components": (0, 1)}}),
          ("distributed", {"mesh_size": 2.0, "layers": 5}), ("distributed", {"mesh_size": 5.0, "layers": 1}),
          ("charges", {}), ("exact", {}))


def dipoles_per_pair(n=40, budget=0.5):
    k = int(np.ceil(np.sqrt(n)))
    pos = np.array([[15.0 * (i % k), 15.0 * (i // k)] for i in range(n)])
    a = np.random.default_rng(0).uniform(0, 2 * np.pi, n)
    mu = np.column_stack([0.785 * np.cos(a), 0.785 * np.sin(a), np.zeros(n)])
    t = Dipoles()
    st = State(positions=pos, dipoles=mu, velocities=None, forces=np.zeros((n, 2)), torques=np.zeros(n),
               magnets=np.arange(n))
    return per_pair_time(t, st, n, budget)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    shape = Cylinder(10.0, 10.0)
    rounds = 1 if args.quick else args.rounds
    res = {}
    for _ in range(rounds):
        res.setdefault("Dipoles term", []).append(dipoles_per_pair(budget=0.2 if args.quick else 0.5))
        for mod, opt in MODELS:
            label = mod + (f" ({opt['mesh_size']:g} mm, {opt['layers']} layers)" if mod == "distributed" else "")
            res.setdefault(label, []).append(cost_per_pair(shape, mod, budget=0.2 if args.quick else 0.5, **opt))
    base = min(res["point"])
    print(f"{'model':34s} {'us per pair (best of rounds)':>30s} {'x point':>9s}")
    for k, v in res.items():
        print(f"{k:34s} {min(v) * 1e6:30.4g} {min(v) / base:9.3g}")


if __name__ == "__main__":
    main()
