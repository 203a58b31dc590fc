"""One energy + forces evaluation, numba (MagnetoMechanical) against LAMMPS (LammpsCalculator).

On each published data file (../shared/reference/lammps-data), terms springs +
dipoles (all pairs) + a uniform field, plus contact on the two files whose
boundary nodes have contact diameters. Each backend is warmed up (numba
compiled, LAMMPS set up), then evaluated ``--repeat`` times on freshly
jiggled positions (1e-6 mm, so LAMMPS keeps its neighbour lists as it would
in a relaxation); the median is reported, with LAMMPS' first call (instance
setup and neighbour build) beside it. ``--fixes`` adds a floor (HarmonicWall)
and a cylindrical indenter under the middle, both moving a little every call
(LAMMPS: fix wall/harmonic and fix indent following equal-style variables).

    python benchmarks/bench_backends.py [--repeat 20] [--markdown] [--fixes]
"""
from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from magase.calculators import MagnetoMechanical, UniformField
from magase.calculators.contact import Contact
from magase.calculators.indenter import CylindricalIndenter
from magase.calculators.walls import HarmonicWall
from magase.calculators.lammps import LammpsCalculator, lammps_status
from magase.io import read_lammps_data

REF = Path(__file__).resolve().parents[2] / "shared" / "reference" / "lammps-data"
FILES = {
    "beam-w2dip-100.0MPa.lam": "beam-w2dip-100.0MPa-rigid-ID.txt",
    "beam-w2dip-gran-100.0MPa.lam": "beam-w2dip-100.0MPa-rigid-ID.txt",
    "cell-lc025.lam": None,
    "square-achiral.lam": None,
    "square-achiral-compact-3x3.lam": None,
}


def terms_for(model, fixes=False):
    terms = ["springs", "dipoles"]
    if (model.radius > 0).any():
        terms.append(Contact(100.0))
    if fixes:
        lo, hi = model.positions.min(0), model.positions.max(0)
        mid = 0.5 * (lo + hi)
        terms += [HarmonicWall((0.0, lo[1] + 0.3), (0, 1), 50.0, velocity=(0.0, 1e-6), name="floor"),
                  CylindricalIndenter((mid[0], lo[1] - 4.0), 5.0, 30.0, velocity=(0.0, 1e-6))]
    return dict(terms=tuple(terms), field=UniformField((0.0, 80.0, 0.0)))


def time_calls(model, cls, repeat, seed=0, fixes=False):
    atoms = model.to_atoms()
    atoms.calc = cls(model, **terms_for(model, fixes))
    t0 = time.perf_counter()
    atoms.get_forces()
    first = time.perf_counter() - t0
    rng = np.random.default_rng(seed)
    times = []
    for k in range(repeat):
        atoms.positions[:, :2] += rng.normal(0.0, 1e-6, (len(atoms), 2))
        if fixes:
            atoms.calc.set_time(k + 1.0)
        t0 = time.perf_counter()
        atoms.get_potential_energy()
        atoms.get_forces()
        times.append(time.perf_counter() - t0)
    return first, statistics.median(times), atoms.calc


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--markdown", action="store_true", help="print a README table")
    ap.add_argument("--fixes", action="store_true", help="add a moving floor wall and indenter")
    args = ap.parse_args(argv)
    ok, why = lammps_status()
    if not ok:
        raise SystemExit(f"LAMMPS backend unavailable: {why}")
    if not REF.is_dir():
        raise SystemExit(f"published data files not found at {REF}")
    print(f"LAMMPS {why}; median of {args.repeat} evaluations (energy + forces), one core")
    rows = []
    for name, ids in FILES.items():
        model = read_lammps_data(REF / name, rigid_ids=None if ids is None else REF / ids)
        _, t_numba, _ = time_calls(model, MagnetoMechanical, args.repeat, fixes=args.fixes)
        first, t_lmp, calc = time_calls(model, LammpsCalculator, args.repeat, fixes=args.fixes)
        terms = "+".join(t if isinstance(t, str) else t.name
                         for t in terms_for(model, args.fixes)["terms"]) + "+field"
        rows.append((name, model.n_atoms, len(model.bonds), terms, t_numba * 1e3, t_lmp * 1e3,
                     t_lmp / t_numba, first * 1e3, calc.engine.n_setups))
        calc.engine.close()
    head = ("file", "atoms", "bonds", "terms", "numba ms", "LAMMPS ms", "LAMMPS/numba", "LAMMPS 1st call ms")
    if args.markdown:
        print("| " + " | ".join(head) + " |")
        print("|" + "---|" * len(head))
        for r in rows:
            print(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]} | {r[4]:.2f} | {r[5]:.2f} | {r[6]:.1f} | {r[7]:.0f} |")
    else:
        for r in rows:
            print(f"{r[0]:32s} {r[1]:6d} atoms {r[2]:6d} bonds {r[3]:30s} numba {r[4]:8.2f} ms  "
                  f"LAMMPS {r[5]:8.2f} ms  ratio {r[6]:6.1f}  (LAMMPS first call {r[7]:.0f} ms, "
                  f"{r[8]} setups)")


if __name__ == "__main__":
    main()
