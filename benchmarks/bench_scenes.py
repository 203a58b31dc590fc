"""Wall time of the S1 / S2 scenes against the published LAMMPS protocols (SCENES.md), and of the solvers.

    python benchmarks/bench_scenes.py            # full meshes (about 4 minutes)
    python benchmarks/bench_scenes.py --quick    # CI smoke size
    python benchmarks/bench_scenes.py --solvers  # one relaxation per solver (exact Newton vs the others)

The published LAMMPS times (one core of this machine, SCENES.md): the S1
folding test 10-15 min per modulus, the S2 actuation 0.7-1.7 h per lattice.
"""
from __future__ import annotations

import argparse
import tempfile
import time

PUBLISHED = {"beam-stability": "10-15 min per modulus (x4 moduli)",
             "beam-unfold": "not given (a sweep of MD relaxations)",
             "beam-critical-modulus": "10-15 min per modulus (x ~10 trials)",
             "lattice-actuation": "0.7-1.7 h per lattice (x4) + compact"}


def bench_scenes(quick):
    from magase.scenes import SCENES
    rows = []
    for name, scene in SCENES.items():
        with tempfile.TemporaryDirectory() as out:
            t0 = time.perf_counter()
            res = scene.run(out, quick=quick)
            rows.append((name, time.perf_counter() - t0, res))
    print(f"{'scene':24s} {'magase (s)':>11s}   published LAMMPS protocol")
    for name, t, res in rows:
        print(f"{name:24s} {t:11.1f}   {PUBLISHED[name]}")
        if name == "lattice-actuation":
            for k, v in res["lattices"].items():
                print(f"  {k:22s} {v['wall_time_s']:9.1f}   ({v['atoms']} atoms, {v['bonds']} bonds)")
            print(f"  {'compact 3x3':22s} {res['compact']['wall_time_s']:9.1f}")
    return rows


def bench_solvers():
    """The folded 100 MPa beam released (hairpin, free bodies): steps and time per solver."""
    from magase.scenes import beam, shapes
    from magase.scenes.solve import make_calc, relax

    model = beam.beam_model(100.0)
    a0 = model.to_atoms()
    a0.calc = make_calc(model, beam.beam_terms(model, contact=None))
    pos = shapes.hairpin(a0, [17.0])
    for solver in ("exact", "newton", "lbfgs", "fire"):
        a = model.to_atoms()
        a.calc = make_calc(model, beam.beam_terms(model))
        a.set_positions(pos, apply_constraint=False)
        t0 = time.perf_counter()
        r = relax(a, solver, fmax=1e-5, steps=20000)
        print(f"{solver:8s} converged={r.converged!s:5s} steps={r.steps:6d} fmax={r.fmax_N:.1e} N "
              f"time={time.perf_counter() - t0:7.2f} s  state={beam.classify(a)[0]}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--solvers", action="store_true")
    args = ap.parse_args()
    if args.solvers:
        bench_solvers()
    else:
        bench_scenes(args.quick)
