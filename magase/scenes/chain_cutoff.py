"""S4 cutoff study (paper Fig. 10): the Q = 1 tensile curve with dipole cutoffs against all pairs.

``chain-cutoff`` runs :func:`magase.scenes.chain.run_one` for every cutoff in
``cutoffs_mm`` (0 = all pairs, always run as the reference) and reports, per
cutoff, the largest stress difference from all pairs (kPa) on loading and on
unloading, at the same strains (each curve interpolated linearly onto the
reference's strains within their common range), and the wall time of its
loading; ``error_vs_time.png`` charts one against the other.

``taper_mm`` > 0 makes every cutoff smooth (:class:`magase.calculators.Dipoles`,
``taper``); 0 is the published hard cutoff, whose energy jumps as magnet
pairs cross it (at 24 mm the chain's magnets sit two cells apart, exactly on
it), so Newton may stall there: such runs are recorded as failed, not hidden.
Every run has chain-tensile's default area guard (on quasi-statically on numba).
"""
from __future__ import annotations

import numpy as np

from .._progress import note
from .chain import guard_choice, run_one


def _curve(rows, leg):
    rr = [r for r in rows if r.get("loading") in leg]
    e = np.array([r["strain_deck"] for r in rr])
    s = np.array([r["stress_kPa"] for r in rr])
    return e, s


def max_difference(rows, ref_rows, leg):
    """Largest |stress - reference stress| (kPa) at the reference's strains in the common range."""
    e, s = _curve(rows, leg)
    e0, s0 = _curve(ref_rows, leg)
    if len(e) < 2 or len(e0) < 1:
        return None
    order = np.argsort(e)
    e, s = e[order], s[order]
    inside = (e0 >= e[0]) & (e0 <= e[-1])
    if not inside.any():
        return None
    return float(np.abs(np.interp(e0[inside], e, s) - s0[inside]).max())


def study(out, quick, solver, backend, cutoffs_mm, taper_mm, Q, arrangement, cells, lc_mm, step_mm, strain_max,
          bracket_tol_mm, md_timestep, md_damping, md_steps):
    runs = {}
    guard = guard_choice("auto", solver, backend)  # as chain-tensile's default
    for rc in [0.0] + [c for c in cutoffs_mm if c > 0]:
        name = "all-pairs" if rc == 0 else f"cutoff-{rc:g}mm"
        taper = taper_mm if rc > 0 and taper_mm > 0 else None
        try:
            res = run_one(out / name, Q, arrangement, cells, lc_mm, 0.0, step_mm, strain_max,
                          None if rc == 0 else rc, taper, bracket_tol_mm, solver, backend, None, fmax=1e-5,
                          area_guard=guard)
        except RuntimeError as err:  # a settle that failed: recorded, the study goes on
            runs[name] = {"cutoff_mm": rc or None, "failed": str(err)}
            note(f"{name}: failed: {err}")
            continue
        runs[name] = {"cutoff_mm": rc or None, "taper_mm": taper, "result": res,
                      "wall_time_s": res["loading"]["wall_time_s"] + sum(s.get("relax_s", 0.0)
                                                                         for s in res["settle"]["stages"]),
                      "converged": res["loading"]["converged"], "failures": res["loading"]["failures"]}
        note(f"{name}: {runs[name]['wall_time_s']:.0f} s")
    ref = runs["all-pairs"].get("result")
    table = []
    for name, r in runs.items():
        row = {"run": name, "cutoff_mm": r["cutoff_mm"], "taper_mm": r.get("taper_mm"),
               "wall_time_s": r.get("wall_time_s"), "converged": r.get("converged", False)}
        if "result" in r and ref is not None:
            row["max_stress_difference_load_kPa"] = max_difference(r["result"]["rows"], ref["rows"], ("settled", "load"))
            row["max_stress_difference_unload_kPa"] = max_difference(r["result"]["rows"], ref["rows"], ("unload",))
        else:
            row["failed"] = r.get("failed")
        table.append(row)
    _plot(out, runs, table)
    return {"Q": Q, "arrangement": arrangement, "cells": cells, "lc_mm": lc_mm, "area_guard": guard, "table": table,
            "runs": {k: {kk: vv for kk, vv in v.items() if kk != "result"} |
                     ({"settle": v["result"]["settle"], "snaps": v["result"]["snaps"],
                       "transitions_summary": v["result"]["transitions_summary"]} if "result" in v else {})
                     for k, v in runs.items()},
            "plots": ["error_vs_time.png", "stress_strain.png"]}


def _plot(out, runs, table):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(5, 3.8))
    for row in table:
        err = max(v for v in (row.get("max_stress_difference_load_kPa"), row.get("max_stress_difference_unload_kPa"),
                              0.0) if v is not None)
        if row.get("wall_time_s") is None:
            continue
        ax.plot(row["wall_time_s"], err, "o")
        ax.annotate(row["run"], (row["wall_time_s"], err), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.set_xlabel("wall time (s)")
    ax.set_ylabel("largest stress difference from all pairs (kPa)")
    fig.tight_layout()
    fig.savefig(out / "error_vs_time.png", dpi=120)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 4.2))
    for k, (name, r) in enumerate(runs.items()):
        if "result" not in r:
            continue
        for leg, ls in ((("settled", "load"), "-"), (("unload",), "--")):
            e, s = _curve(r["result"]["rows"], leg)
            ax.plot(e, s, ls, color=f"C{k}", label=f"{name} {leg[-1]}", lw=1.1)
    ax.set_xlabel("strain (end magnets)")
    ax.set_ylabel("nominal stress (kPa)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "stress_strain.png", dpi=120)
    plt.close(fig)
