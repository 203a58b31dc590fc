"""The paper's accuracy studies of magnet models (SCENES.md A1, A2) as ``magase run`` scenes.

``magnet-pair-accuracy`` (A1, Fig. 11): two d = h cylinders magnetized across
their axis, head to tail (the paper's setup: on the mid-plane the field is
normal) and side by side (parallel moments, repulsive), force against L / d for
every model, each model's error against the Maxwell-stress reference
(:mod:`magase.magnets.reference`, independent of the charge quadrature), the
time per evaluation of each, and a chart of error against cost.

``distributed-dipoles`` (A2, Fig. 12): disks d / h = 5 head to tail at
L = 1.1 d, the distributed model's error against the exact (q-B) force as a
function of the mean element aspect ratio sqrt(area) / (h / layers), for
several cross-section mesh families, lumped on the mid-plane (1 layer) and
layered through the thickness.
"""
from __future__ import annotations

import numpy as np

from .. import _progress
from ..magnets import Cylinder, pair_term, evaluate
from ..magnets.pair import cost_per_pair
from ..magnets.reference import mst_force
from .common import Scene
from .model_choice import default_value, model_option as choice_option
from .options import Option

CONFIGS = {"head-to-tail": (1.0, 0.0, 0.0), "side-by-side": (0.0, 1.0, 0.0)}


def _model_options(model, v):
    if model == "distributed":
        return {"mesh_size": v["distributed_mesh_mm"], "layers": v["distributed_layers"]}
    if model == "tabulated":
        return {"table": {"nodes": v["table_nodes"], "components": (0, 1)}}
    return {}


def pair_accuracy(out, quick, solver, backend, d_mm, h_mm, M_A_per_m, L_over_d, models, distributed_mesh_mm,
                  distributed_layers, table_nodes):
    from ..analysis import rows_to_csv
    shape = Cylinder(d_mm, h_mm)
    Mi = M_A_per_m * 1e-9  # A m^2 / mm^3
    m = Mi * shape.volume
    rows, errors, costs = [], {}, {}
    settings = {"distributed_mesh_mm": distributed_mesh_mm, "distributed_layers": distributed_layers,
                "table_nodes": table_nodes}
    for cname, u in CONFIGS.items():
        mom = np.array(u) * m
        terms = {mod: pair_term(shape, shape, mom, mom, mod, **_model_options(mod, settings)) for mod in models}
        for q in L_over_d:
            L = q * d_mm
            ref = mst_force(shape, np.array(u) * Mi, L)
            row = {"config": cname, "L_over_d": q, "L_mm": L, "reference_N": ref}
            for mod, term in terms.items():
                f = evaluate(term, [[0, 0], [L, 0]], [mom, mom])[1][1, 0]
                row[f"{mod}_N"] = f
                row[f"{mod}_error"] = f / ref - 1.0
            rows.append(row)
            _progress.note(f"{cname} L = {q:g} d: reference {ref:.6g} N, " + ", ".join(
                f"{mod} {row[f'{mod}_error'] * 100:+.2f} %" for mod in models))
        # error at 1.1 d (computed there if it is not in the list) and time per evaluation
        L = 1.1 * d_mm
        at = [r for r in rows if r["config"] == cname and abs(r["L_over_d"] - 1.1) < 1e-12]
        ref = at[0]["reference_N"] if at else mst_force(shape, np.array(u) * Mi, L)
        errors[cname] = {"reference_N": ref}
        for mod, term in terms.items():
            f = at[0][f"{mod}_N"] if at else evaluate(term, [[0, 0], [L, 0]], [mom, mom])[1][1, 0]
            errors[cname][mod] = {"force_N": f, "error": f / ref - 1.0}
            if cname == "head-to-tail":
                costs[mod] = cost_per_pair(shape, mod, budget=0.1 if quick else 0.5, **_model_options(mod, settings))
    (out / "forces.csv").write_text(rows_to_csv(rows))
    plots = [_chart_forces(out, rows, models), _chart_cost(out, errors, costs, models)]
    return {"parameters": {"d_mm": d_mm, "h_mm": h_mm, "M_A_per_m": M_A_per_m, "moment_Am2": m},
            "reference": "Maxwell stress of magpylib's total field on the mid-plane (magase.magnets.reference)",
            "error_at_1.1d": errors, "time_per_pair_s": costs,
            "cost": "wall time per pair of one evaluation (magase.magnets.pair.cost_per_pair: many magnets, all pairs)",
            "point_excess_at_1.1d": {c: errors[c]["point"]["error"] for c in errors} if "point" in models else None,
            "rows": rows, "figures": plots, "failures": []}


def _chart_forces(out, rows, models):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, cname in zip(axes, CONFIGS):
        rs = [r for r in rows if r["config"] == cname]
        q = [r["L_over_d"] for r in rs]
        ax.plot(q, [abs(r["reference_N"]) for r in rs], "k-", lw=3, alpha=0.3, label="Maxwell stress (reference)")
        for mod in models:
            ax.plot(q, [abs(r[f"{mod}_N"]) for r in rs], "o-", ms=3, label=mod)
        ax.set_yscale("log")
        ax.set_xlabel("centre distance L / d")
        ax.set_ylabel("|force| (N)")
        ax.set_title(f"{cname} ({'attracting' if cname == 'head-to-tail' else 'repelling'})")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "force_vs_distance.png", dpi=110)
    plt.close(fig)
    return str(out / "force_vs_distance.png")


def _chart_cost(out, errors, costs, models):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for cname, mk in zip(CONFIGS, ("o", "s")):
        for mod in models:
            err = max(abs(errors[cname][mod]["error"]), 1e-9)
            ax.loglog(costs[mod] * 1e6, err, mk, ms=8, label=f"{mod}, {cname}")
            ax.annotate(mod, (costs[mod] * 1e6, err), xytext=(4, 2), textcoords="offset points", fontsize=8)
    ax.set_xlabel("time per pair and evaluation (us)")
    ax.set_ylabel("|relative force error| at L = 1.1 d")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out / "error_vs_cost.png", dpi=110)
    plt.close(fig)
    return str(out / "error_vs_cost.png")


# ---------------------------------------------------------------- A2
FAMILIES = {"polar": ("polar", 6), "gmsh-frontal": ("gmsh", 6), "gmsh-meshadapt": ("gmsh", 1)}


def distributed(out, quick, solver, backend, d_mm, aspect_d_over_h, L_over_d, M_A_per_m, sizes_mm, layers,
                families):
    from ..analysis import rows_to_csv
    from ..magnets.shapes import distributed_dipoles
    h = d_mm / aspect_d_over_h
    shape = Cylinder(d_mm, h)
    Mi = M_A_per_m * 1e-9
    m = Mi * shape.volume
    mom = np.array([m, 0.0, 0.0])
    L = L_over_d * d_mm
    ex = evaluate(pair_term(shape, shape, mom, mom, "exact", exact_nodes={"n_phi": 192, "n_z": 16, "n_r": 16}),
                  [[0, 0], [L, 0]], [mom, mom])[1][1, 0]
    ref = mst_force(shape, np.array([Mi, 0, 0]), L)
    point = evaluate(pair_term(shape, shape, mom, mom, "point"), [[0, 0], [L, 0]], [mom, mom])[1][1, 0]
    rows = []
    for fam in families:
        mesh, alg = FAMILIES[fam]
        for nl in layers:
            nl = int(nl)
            for s in sizes_mm:
                _, _, aspect = distributed_dipoles(shape, [Mi, 0, 0], mesh, s, nl, alg)
                term = pair_term(shape, shape, mom, mom, "distributed", mesh=mesh, mesh_size=s, layers=nl,
                                 mesh_algorithm=alg)
                f = evaluate(term, [[0, 0], [L, 0]], [mom, mom])[1][1, 0]
                n_el = int(np.diff(term._elements["distributed"][0])[0])
                rows.append({"family": fam, "layers": nl, "size_mm": s, "elements": n_el, "aspect": aspect,
                             "force_N": f, "error": f / ex - 1.0})
            _progress.note(f"{fam}, {nl} layer(s): errors " + ", ".join(
                f"{r['aspect']:.2f}: {r['error'] * 100:+.1f} %" for r in rows if r["family"] == fam and r["layers"] == nl))
    (out / "distributed.csv").write_text(rows_to_csv(rows))
    summary = {}
    layers = [int(nl) for nl in layers]
    for fam in families:
        for nl in layers:
            rs = sorted((r for r in rows if r["family"] == fam and r["layers"] == nl), key=lambda r: r["aspect"])
            best = min(rs, key=lambda r: abs(r["error"]))
            # the zero of the signed error between neighbours (where it changes sign)
            cross = [rs[k]["aspect"] - rs[k]["error"] * (rs[k + 1]["aspect"] - rs[k]["aspect"])
                     / (rs[k + 1]["error"] - rs[k]["error"])
                     for k in range(len(rs) - 1) if rs[k]["error"] * rs[k + 1]["error"] < 0]
            summary[f"{fam}, {nl} layer(s)"] = {"best_aspect": best["aspect"], "best_error": best["error"],
                                                "error_finest": rs[0]["error"], "aspect_finest": rs[0]["aspect"],
                                                "error_coarsest": rs[-1]["error"], "zero_crossings": cross}
    fig = _chart_distributed(out, rows, families, layers, point / ex - 1.0)
    return {"parameters": {"d_mm": d_mm, "h_mm": h, "L_mm": L, "M_A_per_m": M_A_per_m, "moment_Am2": m},
            "exact_force_N": ex, "maxwell_stress_force_N": ref, "point_error": point / ex - 1.0,
            "summary": summary, "rows": rows, "figures": [fig], "failures": []}


def _chart_distributed(out, rows, families, layers, point_err):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4.5))
    markers = "osd^v"
    for fi, fam in enumerate(families):
        for li, nl in enumerate(layers):
            rs = sorted((r for r in rows if r["family"] == fam and r["layers"] == nl), key=lambda r: r["aspect"])
            ax.plot([r["aspect"] for r in rs], [100 * r["error"] for r in rs], markers[fi % 5] + "-",
                    color=f"C{li}", ms=4, alpha=0.8, label=f"{fam}, {nl} layer(s)")
    ax.axhline(0, color="k", lw=0.8)
    ax.axhline(100 * point_err, color="gray", ls="--", lw=0.8, label="single point dipole")
    ax.set_xscale("log")
    ax.set_xlabel("mean element aspect ratio sqrt(area) / (h / layers)")
    ax.set_ylabel("force error against exact (%)")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out / "error_vs_aspect.png", dpi=110)
    plt.close(fig)
    return str(out / "error_vs_aspect.png")


def model_option(default="point"):
    """The ``magnets`` option of a scene whose magnet model can be chosen (S1, S3, S4; the default: the
    scene's chosen model, :mod:`.model_choice`)."""
    from ..magnets import MODELS
    return Option("magnets", "str", default, "", "magnet model: point dipoles (the paper's) or finite magnets "
                  "(magase.magnets; tabulated = exact at near point cost)", choices=MODELS)


def _pos(name, default, unit, help, **kw):
    return Option(name, "float", default, unit, help, lo=0.0, lo_open=True, **kw)


SCENES = (
    Scene("magnet-pair-accuracy", "A1 (Fig. 11): force between two d = h cylinders against L / d by every "
          "magnet model, errors against the Maxwell-stress reference, time per evaluation",
          pair_accuracy, (
              _pos("d_mm", 10.0, "mm", "cylinder diameter"),
              _pos("h_mm", 10.0, "mm", "cylinder height"),
              _pos("M_A_per_m", 1e6, "A/m", "magnetization"),
              Option("L_over_d", "floats", (1.05, 1.1, 1.15, 1.2, 1.3, 1.4, 1.5, 1.75, 2.0, 2.5, 3.0), "",
                     "centre distances / d", lo=1.0, lo_open=True, quick=(1.05, 1.1, 1.5, 3.0)),
              Option("models", "strs", ("point", "distributed", "charges", "exact", "tabulated"), "",
                     "models compared", choices=("point", "distributed", "charges", "exact", "tabulated")),
              _pos("distributed_mesh_mm", 2.0, "mm", "distributed model: cross-section element size"),
              Option("distributed_layers", "int", 5, "", "distributed model: layers through the thickness", lo=1),
              Option("table_nodes", "int", default_value("magnet-pair-accuracy", "table_nodes", 40), "",
                     "tabulated model: spline intervals", lo=4, quick=16),
              choice_option()),
          default_solver="exact"),
    Scene("distributed-dipoles", "A2 (Fig. 12): distributed-dipole error against the mean element aspect "
          "ratio, disks d / h = 5 at L = 1.1 d, several mesh families, lumped and layered",
          distributed, (
              _pos("d_mm", 10.0, "mm", "disk diameter"),
              _pos("aspect_d_over_h", 5.0, "", "d / h"),
              _pos("L_over_d", 1.1, "", "centre distance / d"),
              _pos("M_A_per_m", 1e6, "A/m", "magnetization"),
              Option("sizes_mm", "floats", (5.0, 2.5, 1.7, 1.25, 0.85, 0.63, 0.42, 0.32), "mm",
                     "cross-section element sizes (polar: 1, 2, 3, 4, 6, 8, 12, 16 rings on d = 10 mm)",
                     lo=0.0, lo_open=True, quick=(5.0, 2.5, 1.25, 0.63)),
              Option("layers", "floats", (1, 2, 4), "", "layers through the thickness", lo=1, quick=(1, 2)),
              Option("families", "strs", tuple(FAMILIES), "", "cross-section mesh families",
                     choices=tuple(FAMILIES), quick=("polar", "gmsh-frontal")),
              choice_option()),
          default_solver="exact",
          checks=((lambda v: all(float(x).is_integer() for x in v["layers"]),
                   "option layers: expected whole numbers of layers (1, 2, 4, ...)"),)),
)
