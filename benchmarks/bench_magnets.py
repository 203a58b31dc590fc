"""Cost per magnet pair of every finite-magnet model, side by side with the point-dipole term.

    python benchmarks/bench_magnets.py            # d = h = 10 mm cylinders, interleaved repeats
    python benchmarks/bench_magnets.py --quick    # one repeat (CI smoke)
    python benchmarks/bench_magnets.py --s3       # S3's d 2.5 x h 15 mm stacks: pairs, and the coil's field

``--s3``: the stacks' tabulated table (moments along z, power 1) against the
point dipoles per pair, and the coil's field on nine magnets per evaluation,
the finite field (volume quadrature, FIELD_NODES) against the centre dipoles.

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


def s3_costs(budget=0.5):
    """(per-pair s of point / tabulated stacks, per-evaluation s of ExternalField / FiniteField on 9 magnets)."""
    from magase.calculators import ExternalField
    from magase.calculators.fields import DipoleSource
    from magase.magnets.external import FiniteField
    from magase.scenes.cell_magnets import TABLE, magnet_shape
    shape = magnet_shape()
    pairs = {mod: cost_per_pair(shape, mod, budget=budget, **({"table": TABLE} if mod == "tabulated" else {}))
             for mod in ("point", "tabulated")}
    pos = np.array([[10.0 * i, 10.0 * j] for j in (-1, 0, 1) for i in (-1, 0, 1)]) + 0.3
    mu = np.tile([0.0, 0.0, 0.07], (9, 1))
    coil = DipoleSource((0.0, 0.0, -15.0), (0.0, 0.0, 0.292), 2.0)
    fin = FiniteField(coil, shapes=shape)
    fin.setup(np.arange(9), [shape] * 9, mu)
    fields = {}
    for name, term in (("ExternalField", ExternalField(coil)), ("FiniteField", fin)):
        st = State(positions=pos, dipoles=mu, velocities=None, forces=np.zeros((9, 2)), torques=np.zeros(9),
                   magnets=np.arange(9))
        fields[name] = per_pair_time(term, st, 2, budget)  # n = 2: one "pair", i.e. the whole evaluation
    return pairs, fields


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--s3", action="store_true", help="S3's stacks and coil field instead")
    args = ap.parse_args()
    if args.s3:
        pairs, fields = s3_costs(0.2 if args.quick else 0.5)
        for k, v in pairs.items():
            print(f"stacks, {k:10s} {v * 1e6:10.4g} us per pair ({v / pairs['point']:.3g} x point)")
        for k, v in fields.items():
            print(f"coil field, {k:14s} {v * 1e6:10.4g} us per evaluation, 9 magnets "
                  f"({v / fields['ExternalField']:.3g} x)")
        return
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
