"""Side-by-side solver comparison on the same relaxations (steps, wall time, final fmax and energy).

    python benchmarks/bench_solvers.py            # S1 beam quick + default mesh
    python benchmarks/bench_solvers.py --smoke    # tiny, for CI

Cases: the S1 beam bent by 150 deg relaxing under springs + dipoles (the
`magase run beam-relax` problem) at the --quick mesh and the default CLI
mesh, and the S1 beam at a fine mesh (lc_beam 0.2 mm). Every solver gets the
same start, fmax and step budget; numba JIT is warmed up first.
"""
from __future__ import annotations

import argparse
import time

from magase.calculators import MagnetoMechanical
from magase.deform import bend
from magase.protocols import relax
from magase.structures import beam_with_magnets


def beam_case(lc, lc_beam, angle=150.0, E=100.0):
    model = beam_with_magnets(E=E, lc=lc, lc_beam=lc_beam)

    def make():
        atoms = model.to_atoms()
        atoms.set_positions(bend(model, angle), apply_constraint=False)
        atoms.calc = MagnetoMechanical(model, terms=("springs", "dipoles"))
        return atoms
    return f"S1 beam lc_beam={lc_beam} mm ({model.n_atoms} atoms, {len(model.bonds)} bonds)", make


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--smoke", action="store_true")
    ap.add_argument("--fmax", type=float, default=1e-5)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--solvers", default="newton,lbfgs,fire")
    args = ap.parse_args(argv)
    cases = [beam_case(6.0, 0.6)] if args.smoke else [beam_case(6.0, 0.6), beam_case(4.0, 0.3),
                                                      beam_case(4.0, 0.2)]
    relax(cases[0][1](), "newton", fmax=1e-3, steps=5)  # JIT warm-up
    relax(cases[0][1](), "lbfgs", fmax=1e-3, steps=5)
    print(f"fmax = {args.fmax} N, budget {args.steps} steps")
    print(f"{'case':58s} {'solver':8s} {'ok':>3s} {'steps':>6s} {'wall s':>8s} {'fmax N':>9s} {'energy mJ':>12s}")
    for label, make in cases:
        for solver in args.solvers.split(","):
            atoms = make()
            t0 = time.perf_counter()
            r = relax(atoms, solver, fmax=args.fmax, steps=args.steps)
            dt = time.perf_counter() - t0
            print(f"{label:58s} {solver:8s} {'yes' if r.converged else 'NO':>3s} {r.steps:6d} {dt:8.2f} "
                  f"{r.fmax_N:9.2e} {r.energy_mJ:12.6f}", flush=True)


if __name__ == "__main__":
    main()
