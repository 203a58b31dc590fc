"""Command line: ``magase list``, ``magase run SCENE``.

    magase run beam-relax --out out/beam      # S1 beam, bent by hand, relaxes; writes beam.extxyz
    ase gui out/beam/beam.extxyz
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

SCENES = {
    "beam-relax": "S1 beam with two magnets, bent into an arc by hand, relaxed (springs + dipoles)",
}


def _beam_relax(args):
    import numpy as np
    from ase.io import write
    from ase.optimize import LBFGS

    from .calculators import MagnetoMechanical
    from .deform import bend
    from .optimize import RigidBodyFilter
    from .structures import beam_with_magnets

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    lc_beam = 0.6 if args.quick else 0.3
    model = beam_with_magnets(E=args.E, lc=6.0 if args.quick else 4.0, lc_beam=lc_beam)
    # the bent beam's magnets face each other across the opening: reverse one so they attract
    atoms = model.to_atoms()
    atoms.set_positions(bend(model, args.angle), apply_constraint=False)
    atoms.calc = MagnetoMechanical(model, terms=("springs", "dipoles"))
    traj = out / "beam.extxyz"
    if traj.exists():
        traj.unlink()

    def snapshot():
        write(traj, atoms, format="extxyz", append=True)

    snapshot()
    e0 = atoms.get_potential_energy()
    opt = LBFGS(RigidBodyFilter(atoms), logfile=str(out / "relax.log"), maxstep=0.5)
    opt.attach(snapshot, interval=10)
    converged = bool(opt.run(fmax=args.fmax, steps=args.steps))
    snapshot()
    fix = next(c for c in atoms.constraints if type(c).__name__ == "FixRigid")
    c, th = fix.poses(atoms)
    gap = float(np.linalg.norm(c[1] - c[0]))
    res = {"scene": "beam-relax", "backend": "numba", "solver": "LBFGS+RigidBodyFilter",
           "parameters": {"E_MPa": args.E, "bend_deg": args.angle, "lc_beam_mm": lc_beam,
                          "fmax_N": args.fmax, "thickness_mm": 10.0},
           "atoms": len(atoms), "bonds": int(len(model.bonds)),
           "converged": converged, "steps": int(opt.nsteps),
           "energy_start_mJ": float(e0), "energy_end_mJ": float(atoms.get_potential_energy()),
           "term_energies_mJ": atoms.calc.results["term_energies"],
           "magnet_distance_mm": gap, "body_angles_deg": np.rad2deg(th).tolist(),
           "wall_time_s": time.perf_counter() - t0, "trajectory": str(traj)}
    (out / "results.json").write_text(json.dumps(res, indent=2))
    print(json.dumps(res, indent=2))
    return 0 if converged else 1


def main(argv=None):
    ap = argparse.ArgumentParser(prog="magase", description="magneto-mechanical metamaterials on ASE")
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("list", help="list the scenes")
    run = sub.add_parser("run", help="run a scene")
    run.add_argument("scene", choices=sorted(SCENES))
    run.add_argument("--out", default="out", help="output folder")
    run.add_argument("--quick", action="store_true", help="coarse mesh, finishes in seconds")
    run.add_argument("--E", type=float, default=100.0, help="beam modulus, MPa")
    run.add_argument("--angle", type=float, default=150.0, help="initial bend, degrees")
    run.add_argument("--fmax", type=float, default=1e-5, help="force tolerance, N")
    run.add_argument("--steps", type=int, default=3000, help="step budget")
    args = ap.parse_args(argv)
    if args.cmd == "list":
        for k, v in SCENES.items():
            print(f"{k:20s} {v}")
        return 0
    return _beam_relax(args)


if __name__ == "__main__":
    sys.exit(main())
