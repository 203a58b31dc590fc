"""Command line: ``magase list``, ``magase run SCENE``, ``magase plot DIR``, ``magase plot-model``.

    magase run beam-relax --out out/beam      # S1 beam, bent by hand, relaxes; writes beam.extxyz
    ase gui out/beam/beam.extxyz
    magase run SCENE [--solver auto|exact|newton|lbfgs|bfgs|fire|fire2|md] [--backend numba|lammps]
                     [--out DIR] [--quick]
    magase plot DIR                           # PNGs from DIR/observables.csv and results.json

Scenes come from the registry ``magase.scenes.SCENES`` (name -> object with
``.name``, ``.description`` and ``.run(out_dir, quick=False, solver=None,
backend="numba", **options) -> dict``); ``beam-relax`` is built in.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

BUILTIN = {"beam-relax": "S1 beam with two magnets, bent into an arc by hand, relaxed (springs + dipoles)"}


def _registry():
    """Scenes of magase.scenes (if that package defines SCENES) plus the built-in ones."""
    try:
        from .scenes import SCENES as found
    except ImportError:
        found = {}
    scenes = {k: v for k, v in dict(found).items()}
    return scenes


def _beam_relax(args):
    import numpy as np
    from ase.io import write

    from .analysis import body_rotations, rigid_fix
    from .deform import bend
    from .protocols import make_calculator, relax
    from .structures import beam_with_magnets

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    lc_beam = 0.6 if args.quick else 0.3
    model = beam_with_magnets(E=args.E, lc=6.0 if args.quick else 4.0, lc_beam=lc_beam)
    atoms = model.to_atoms()
    atoms.set_positions(bend(model, args.angle), apply_constraint=False)
    atoms.calc = make_calculator(model, args.backend, terms=("springs", "dipoles"))
    traj = out / "beam.extxyz"
    traj.unlink(missing_ok=True)
    write(traj, atoms, format="extxyz")
    e0 = atoms.get_potential_energy()
    solver = args.solver or "auto"
    frame = (lambda: write(traj, atoms, format="extxyz", append=True), 5)
    r = relax(atoms, solver, fmax=args.fmax, steps=args.steps, logfile=str(out / "relax.log"), observer=frame)
    write(traj, atoms, format="extxyz", append=True)
    fix = rigid_fix(atoms)
    c, _ = fix.poses(atoms)
    res = {"scene": "beam-relax", "backend": args.backend, "solver": r.solver,
           "parameters": {"E_MPa": args.E, "bend_deg": args.angle, "lc_beam_mm": lc_beam,
                          "fmax_N": args.fmax, "thickness_mm": model.describe()["thickness_mm"], "steps": args.steps},
           "atoms": len(atoms), "bonds": int(len(model.bonds)),
           "converged": r.converged, "steps": r.steps, "message": r.message,
           "energy_start_mJ": float(e0), "energy_end_mJ": float(atoms.get_potential_energy()),
           "term_energies_mJ": atoms.calc.results["term_energies"],
           "magnet_distance_mm": float(np.linalg.norm(c[1] - c[0])),
           "body_angles_deg": body_rotations(atoms).tolist(),
           "failures": [] if r.converged else [r.message],
           "wall_time_s": time.perf_counter() - t0, "trajectory": str(traj)}
    (out / "results.json").write_text(json.dumps(res, indent=2))
    print(json.dumps(res, indent=2))
    return 0 if r.converged else 1


def _run_scene(scene, args):
    opts = {}
    for kv in args.option or []:
        k, _, v = kv.partition("=")
        try:
            opts[k] = json.loads(v)
        except json.JSONDecodeError:
            opts[k] = v
    res = scene.run(args.out, quick=args.quick, solver=args.solver, backend=args.backend, **opts)
    print(json.dumps(res, indent=2, default=str))
    ok = not (isinstance(res, dict) and (res.get("failures") or res.get("converged") is False))
    return 0 if ok else 1


def main(argv=None):
    from .solvers import SOLVERS
    from .protocols.solvers_backend import BACKENDS

    scenes = _registry()
    names = sorted(set(scenes) | set(BUILTIN))
    ap = argparse.ArgumentParser(prog="magase", description="magneto-mechanical metamaterials on ASE")
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("list", help="list the scenes")
    run = sub.add_parser("run", help="run a scene")
    run.add_argument("scene", choices=names)
    run.add_argument("--out", default=None, help="output folder (default out/SCENE)")
    run.add_argument("--quick", action="store_true", help="coarse version, finishes in seconds")
    run.add_argument("--solver", choices=SOLVERS, default=None, help="relaxation solver (default: the scene's)")
    run.add_argument("--backend", choices=BACKENDS, default="numba")
    run.add_argument("--option", "-o", action="append", help="scene option KEY=VALUE (JSON value)")
    run.add_argument("--E", type=float, default=100.0, help="beam-relax: beam modulus, MPa")
    run.add_argument("--angle", type=float, default=150.0, help="beam-relax: initial bend, degrees")
    run.add_argument("--fmax", type=float, default=1e-5, help="beam-relax: force tolerance, N")
    run.add_argument("--steps", type=int, default=3000, help="beam-relax: step budget")
    plot = sub.add_parser("plot", help="draw the PNG plots of an output folder")
    plot.add_argument("dir")
    sub.add_parser("plot-model", add_help=False,
                   help="picture of a model: magase plot-model NAME|model.npz|frame.extxyz OUT.png")
    if argv is None:
        argv = sys.argv[1:]
    if argv and argv[0] == "plot-model":  # its own parser: magase.plot.main
        from .plot import main as plot_main
        return plot_main(argv[1:])
    args = ap.parse_args(argv)
    if args.cmd == "list":
        for k in names:
            desc = scenes[k].description if k in scenes else BUILTIN[k]
            print(f"{k:24s} {desc}")
        return 0
    if args.cmd == "plot":
        from .protocols.plots import plot_folder
        written = plot_folder(args.dir)
        for p in written:
            print(p)
        return 0 if written else 1
    args.out = args.out or str(Path("out") / args.scene)
    if args.scene in scenes:
        return _run_scene(scenes[args.scene], args)
    return _beam_relax(args)


if __name__ == "__main__":
    sys.exit(main())
