"""The compact lattice's spring model against its continuum limit (issue 17, item 2).

``python -m magase.continuum.compare [--quick] [--out DIR]`` relaxes the lattice
spring model (regular and area-weighted springs, several mesh sizes; springs +
field torque at 80 mT, exact Newton, fmax 1e-6 N: the lattice-compact study's
measure) and solves the same elastic problem by finite elements (P2 plane
stress, St Venant-Kirchhoff, on the lc 0.75 mm gmsh mesh refined uniformly 0, 1,
2 times, Richardson through the three), and writes ``continuum.json`` and the
chart ``continuum-lattice-compact.png``: rotation against mesh size, the FE
limit drawn across. ``--quick``: two coarse lattice meshes per rule, FE P2 on the
lc 1 mm mesh alone (no extrapolation: a CI check, not the number).
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

FULL = {"lattice_lc": [0.75, 0.5, 0.35, 0.25, 0.18, 0.13], "fe_lc": 0.75, "fe_refine": [0, 1, 2]}
PAPER_80MT_DEG = 25.2  # the paper's inner-magnet rotation at 80 mT (Sec. 3.2)
QUICK = {"lattice_lc": [1.0, 0.75], "fe_lc": 1.0, "fe_refine": [0]}


def continuum_limit(lc=0.75, refine=(0, 1, 2), B_mT=80.0, model="svk", order=2, progress=None):
    """The FE rotation (deg) of the compact lattice's inner magnets on the lc mesh refined ``refine``
    times, and the Richardson limit through the last three (None where they do not converge):
    {"rows": [...], "limit": value or None, "order": p or reason, "how": text}."""
    from ..study.accuracy import richardson
    from .lattice import compact_mesh, compact_rotation
    lat = compact_mesh(lc)
    rows = []
    for r in refine:
        v, rec = compact_rotation(lc, B_mT, order=order, refine=r, model=model, lattice=lat)
        rows.append({"refine": r, "h_mm": lc / 2 ** r, "rotation_deg": v,
                     **{k: rec[k] for k in ("dofs", "elements", "newton_iterations", "cpu_s", "wall_s")}})
        if progress:
            progress(f"FE P{order} {model}, lc {lc} refined {r}x: {rec['dofs']} dofs, {v:.4f} deg, "
                     f"{rec['cpu_s']:.1f} s CPU")
    lim, p = (None, "fewer than three meshes")
    if len(rows) >= 3:
        lim, p = richardson([r["h_mm"] for r in rows[-3:]], [r["rotation_deg"] for r in rows[-3:]])
    how = (f"Richardson limit of FE P{order} ({model}) on the lc {lc} mm mesh refined {list(refine)}x "
           f"(order {p:.2f})" if lim is not None else
           f"finest FE P{order} ({model}) mesh (lc {lc} mm refined {refine[-1]}x): {p}")
    return {"rows": rows, "limit": lim, "order": p if lim is not None else str(p),
            "value": lim if lim is not None else rows[-1]["rotation_deg"], "how": how}


def lattice_rows(lcs, rules=("regular", "area"), B_mT=80.0, progress=None):
    """The lattice-compact study's measure (springs + field, exact, fmax 1e-6 N) per rule and mesh."""
    from ..study.definitions import compact_rotation as lattice_rotation
    rows = []
    for rule in rules:
        for lc in lcs:
            v, info = lattice_rotation({"lc_mm": lc, "springs": rule, "solver": "exact", "fmax_N": 1e-6,
                                        "B_mT": B_mT})
            rows.append({"springs": rule, "lc_mm": lc, "rotation_deg": v, **info})
            if progress:
                progress(f"lattice {rule} lc {lc}: {info['atoms']} atoms, {v:.4f} deg ({info['wall_s']:.1f} s)")
    return rows


def chart(path, res):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4.8))
    for rule, mk in (("regular", "o-"), ("area", "s-")):
        rr = sorted((r for r in res["lattice"] if r["springs"] == rule), key=lambda r: r["lc_mm"])
        if rr:
            ax.plot([r["lc_mm"] for r in rr], [r["rotation_deg"] for r in rr], mk, label=f"lattice, {rule} springs")
    fe = res["continuum"]
    ax.plot([r["h_mm"] for r in fe["rows"]], [r["rotation_deg"] for r in fe["rows"]], "^-", color="k",
            label="FE P2 (SVK), uniform refinement")
    ax.axhline(fe["value"], color="k", lw=0.8, ls="--",
               label=f"continuum {'limit' if fe['limit'] is not None else '(finest FE)'} {fe['value']:.2f} deg")
    ax.plot([0.25], [PAPER_80MT_DEG], "*", ms=12, color="tab:red", label=f"paper (its lattice at lc 0.25) {PAPER_80MT_DEG} deg")
    ax.set_xscale("log")
    ax.set_xlabel("mesh size (mm): lattice lc / FE element size")
    ax.set_ylabel("inner-magnet rotation at 80 mT (deg)")
    ax.set_title("compact 3 x 3 lattice: spring model against its continuum limit", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run(out, quick=False, progress=print):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cfg = QUICK if quick else FULL
    t0, c0 = time.perf_counter(), time.process_time()
    fe = continuum_limit(cfg["fe_lc"], cfg["fe_refine"], progress=progress)
    lat = lattice_rows(cfg["lattice_lc"], progress=progress)
    ref = fe["value"]
    for r in lat:
        r["error_vs_continuum"] = (r["rotation_deg"] - ref) / ref
    best = min(lat, key=lambda r: abs(r["error_vs_continuum"]))
    res = {"quick": quick, "continuum": fe, "lattice": lat, "closest": {k: best[k] for k in
           ("springs", "lc_mm", "rotation_deg", "error_vs_continuum")},
           "cpu_s": time.process_time() - c0, "wall_s": time.perf_counter() - t0}
    res["chart"] = str(chart(out / "continuum-lattice-compact.png", res))
    (out / "continuum.json").write_text(json.dumps(res, indent=1, default=str))
    return res


def sensitivity(lc=0.75, refine=1, progress=print):
    """How firm the continuum number is: the FE rotation on one mesh with another law (neo-Hookean,
    linear), another Poisson ratio (0.45) and P1 elements, beside the reference's (SVK, nu 1/3, P2)."""
    from .lattice import compact_mesh, compact_rotation
    lat = compact_mesh(lc)
    rows = []
    for model, nu, order in (("svk", 1 / 3, 2), ("neohooke", 1 / 3, 2), ("svk", 0.45, 2), ("linear", 1 / 3, 2),
                             ("svk", 1 / 3, 1)):
        v, rec = compact_rotation(lc, model=model, nu=nu, order=order, refine=refine, lattice=lat)
        rows.append({"model": model, "nu": nu, "order": order, "rotation_deg": v, "dofs": rec["dofs"],
                     "cpu_s": rec["cpu_s"]})
        if progress:
            progress(f"FE P{order} {model}, nu {nu:.3g}, lc {lc} refined {refine}x: {v:.4f} deg")
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m magase.continuum.compare", description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="out/continuum")
    ap.add_argument("--sensitivity", action="store_true", help="only the law / Poisson ratio / element checks "
                    "on the 0.75 mm mesh refined once (sensitivity.json)")
    a = ap.parse_args(argv)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    if a.sensitivity:
        Path(a.out).mkdir(parents=True, exist_ok=True)
        (Path(a.out) / "sensitivity.json").write_text(json.dumps(sensitivity(), indent=1))
        return 0
    res = run(a.out, a.quick)
    print(f"continuum: {res['continuum']['value']:.4f} deg ({res['continuum']['how']}); closest lattice: "
          f"{res['closest']}; chart {res['chart']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
