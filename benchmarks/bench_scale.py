"""Time and memory of one relaxation against model size: exact Newton with a direct or an iterative step.

    python benchmarks/bench_scale.py [--sizes 1e3 1e4 1e5 1e6] [--direct-max 3e5] [--markdown]
        [--chart docs/img/scale.png] [--json out.json] [--mem-gb 10] [--timeout 1800]
    python benchmarks/bench_scale.py --from-json a.json b.json --markdown --chart docs/img/scale.png

The model (:func:`magase.structures.grid.magnet_grid`): an elastic sheet of square
cells (10 node spacings of 1 mm, E = 1 MPa, 1 mm thick), a rigid 2 x 2 mm magnet
(1e6 A/m along +x or -x in a checkerboard) in each, the bottom edge held, relaxed from rest under a uniform
100 mT field along +y (neighbouring magnets turn opposite ways) by ``relax(atoms, "exact",
fmax=1e-6, linear=...)``. Each (size, linear) runs in its own process so its peak
resident memory (``ru_maxrss``) is its own; ``--mem-gb`` caps each process's address
space, so a direct solve that does not fit fails instead of swapping the machine.
OPENBLAS_NUM_THREADS=1 for both (threaded BLAS on a loaded 2-core machine made AMG
V-cycles 7x slower). Sizes above ``--direct-max`` nodes skip the direct solve.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

FIELD_mT = 100.0
FMAX_N = 1e-6


def _rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def one(nodes, linear):
    """Build and relax one model in this process; a dict of what happened."""
    import warnings

    import numpy as np

    from magase import Grip
    from magase.calculators import MagnetoMechanical, UniformField
    from magase.optimize import RigidBodyFilter
    from magase.solvers import Coordinates, relax
    from magase.structures.grid import cells_for_nodes, magnet_grid

    warnings.simplefilter("ignore")  # LOBPCG's "exited at maxiter" is read from its residual instead
    t0 = time.perf_counter()
    cells = cells_for_nodes(nodes)
    model = magnet_grid(cells, cell_nodes=10)
    atoms = model.to_atoms()
    y = model.positions[:, 1]
    Grip(np.flatnonzero(y < y.min() + 1e-9), name="base").attach(atoms)
    atoms.calc = MagnetoMechanical(model, terms=("springs",), field=UniformField((0.0, FIELD_mT, 0.0)))
    atoms.get_forces()
    build = time.perf_counter() - t0
    rss_model = _rss_mb()
    r = relax(atoms, "exact", fmax=FMAX_N, steps=200, linear=linear)
    turned = float(np.degrees(np.abs(RigidBodyFilter(atoms).fix.poses(atoms)[1]).max()))
    return {"nodes": (10 * cells[0] + 1) * (10 * cells[1] + 1),
            "atoms": len(atoms), "coords": int(Coordinates(atoms).m), "bodies": len(model.body_names),
            "linear": r.linear, "build_s": build, "relax_s": r.wall_s, "status": r.status, "steps": r.steps,
            "cg_iterations": r.linear_iterations, "fmax_N": r.fmax_N, "energy_mJ": r.energy_mJ,
            "lowest_N_per_mm": r.eigenvalues[0] if r.eigenvalues else None, "max_turn_deg": turned,
            "rss_model_MB": rss_model, "rss_peak_MB": _rss_mb()}


def _child(nodes, linear, mem_gb, timeout):
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    cap = int(mem_gb * 2**30)

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))

    t0 = time.perf_counter()
    try:
        p = subprocess.run([sys.executable, __file__, "--one", str(nodes), linear], env=env, capture_output=True,
                           text=True, timeout=timeout, preexec_fn=limit)
    except subprocess.TimeoutExpired:
        return {"nodes": nodes, "linear": linear, "status": f"timeout after {timeout} s", "mem_cap_GB": mem_gb}
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    if p.returncode or not lines:
        tail = (p.stderr.strip().splitlines() or ["?"])[-1]
        return {"nodes": nodes, "linear": linear, "status": f"failed after {time.perf_counter() - t0:.0f} s: {tail}",
                "mem_cap_GB": mem_gb}
    return json.loads(lines[-1])


def markdown(rows):
    out = ["| nodes | atoms | coords | linear | build s | relax s | steps | CG its | status | peak RSS MB | "
           "lowest eig N/mm |", "|---:|---:|---:|---|---:|---:|---:|---:|---|---:|---:|"]
    for r in rows:
        if "relax_s" not in r:
            out.append(f"| ~{r['nodes']:.0e} | | | {r['linear']} | | | | | {r['status']} | | |")
            continue
        lo = "" if r["lowest_N_per_mm"] is None else f"{r['lowest_N_per_mm']:.3g}"
        out.append(f"| {r['nodes']} | {r['atoms']} | {r['coords']} | {r['linear']} | {r['build_s']:.1f} | "
                   f"{r['relax_s']:.1f} | {r['steps']} | {r['cg_iterations']} | {r['status']} | "
                   f"{r['rss_peak_MB']:.0f} | {lo} |")
    return "\n".join(out)


def chart(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.6))
    for lin, mark in (("direct", "o-"), ("iterative", "s-")):
        ok = [r for r in rows if r.get("linear") == lin and "relax_s" in r]
        if not ok:
            continue
        n = [r["nodes"] for r in ok]
        a.loglog(n, [r["relax_s"] for r in ok], mark, label=f"{lin}")
        b.loglog(n, [r["rss_peak_MB"] / 1024 for r in ok], mark, label=lin)
    for r in rows:  # runs that did not finish: where, and why
        if "relax_s" not in r:
            for ax in (a, b):
                ax.axvline(r["nodes"], color="C0" if r["linear"] == "direct" else "C1", ls=":")
            b.annotate(f"{r['linear']}: {r['status'].split(': ')[-1]}\n(within {r.get('mem_cap_GB', 10):g} GB)", (r["nodes"], 0.5),
                       xycoords=("data", "axes fraction"), fontsize=7, rotation=90, ha="right", va="center")
    a.set_xlabel("mesh nodes")
    a.set_ylabel("relaxation wall time (s)")
    b.set_xlabel("mesh nodes")
    b.set_ylabel("peak resident memory (GB)")
    for ax in (a, b):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    fig.suptitle(f"exact Newton, sheet with magnets under {FIELD_mT:g} mT, fmax {FMAX_N:g} N", fontsize=9)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="+", type=float, default=[1e3, 1e4, 1e5, 1e6])
    ap.add_argument("--direct-max", type=float, default=3e5, help="largest size (nodes) for the direct solve")
    ap.add_argument("--linear", nargs="+", default=["direct", "iterative"])
    ap.add_argument("--mem-gb", type=float, default=10.0, help="address-space cap per run (GB)")
    ap.add_argument("--timeout", type=float, default=1800.0, help="s per run")
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("--chart", help="PNG path for the log-log chart")
    ap.add_argument("--json", help="write the rows as JSON")
    ap.add_argument("--from-json", nargs="+", help="no runs: table and chart from rows saved with --json")
    ap.add_argument("--one", nargs=2, metavar=("NODES", "LINEAR"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(one(int(float(args.one[0])), args.one[1])), flush=True)
        return
    rows = []
    for path in args.from_json or []:
        rows += json.loads(Path(path).read_text())
    rows.sort(key=lambda r: (r["nodes"], r["linear"]))
    for n in [] if args.from_json else args.sizes:
        for lin in args.linear:
            if lin == "direct" and n > args.direct_max:
                continue
            r = _child(int(n), lin, args.mem_gb, args.timeout)
            rows.append(r)
            print(json.dumps(r), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    if args.chart:
        chart(rows, args.chart)
    if args.markdown:
        print(markdown(rows))


if __name__ == "__main__":
    main()
