"""The stability map (issue 17, item 4): every solver on each scene's hard steps.

``magase study stability SCENE [--quick] [--out DIR]``. A *hard step* is one
relaxation from a prepared start where methods are known to part ways (a
release after indentation, a snap, a buckling, a symmetric bifurcation, a
phase snap). Every solver relaxes it from the same start:

    exact, newton, lbfgs, bfgs, fire, precon-lbfgs, precon-fire,
    md at 0.25 / 0.5 / 0.9 x stable_timestep (0.9 = the largest MD accepts),
    and md at 1.5 x with the guard lifted (safety 2: where the estimate says it blows up)

Each cell of the map is one of

* ``right``   -- converged (a checked minimum) to the reference state: the
  exact solver's certified minimum from the same start, or, where the step is
  one jump across a bifurcation (S2), the state small load increments reach
  (``HardStep.path``; the exact solver's own jump is then a cell like any
  other): the scene's own classification agrees (folded / straight,
  buckled / straight, phases per cell) and the energy is within
  ``ENERGY_TOL_MJ`` of the exact minimum's (mirror images, equal in energy,
  count as the same state);
* ``wrong branch`` -- converged to another minimum (silently: the worst
  case), or ended on a saddle (status "saddle": flagged by the eigenvalue
  check) or with inverted triangles (status "inverted": flagged);
* ``stalled`` -- budget or line-search stall;
* ``blew up`` -- diverged, non-finite, or MD blow-up;
* ``refused`` -- the solver refused the input (MD above its guard).

with the status, the steps, CPU time (the proxy for idle wall time on this
shared machine), wall time, energy and RMS node distance to the exact state,
and the :class:`~magase.errors.MagaseWarning` classes the relaxation gave
(``warnings``: whether a failing cell is met by a warning).
The exact solver itself must end at a certified minimum, else the step is
reported unusable (no reference), not charted.

Results: ``stability-SCENE.json`` (every cell), ``stability-SCENE.md`` (the
table) and ``stability-SCENE.png`` (the map) in the output folder.
"""
from __future__ import annotations

import json
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import MagaseError, MagaseWarning, ParameterError

ENERGY_TOL_MJ = 1e-4  # mJ: two minima closer than this in energy (and of one class) are the same state
QUASI = ("exact", "newton", "lbfgs", "bfgs", "fire", "precon-lbfgs", "precon-fire")
MD_FRACTIONS = (0.25, 0.5, 0.9, 1.5)  # x stable_timestep; 1.5 runs with the guard lifted (safety 2)
CPU_BUDGET_S = {True: 8.0, False: 30.0}  # CPU seconds per cell (quick, full); the exact reference has none
VERDICTS = ("right", "wrong branch", "stalled", "blew up", "refused")


@dataclass
class HardStep:
    """prepare(quick) -> make: a function returning fresh atoms (calculator, constraints) at the start.
    label(atoms) -> the scene's classification of a state (str).
    path(quick) -> (positions, energy mJ) of the end state reached by small load increments, where the
    step is a jump across a bifurcation: then the reference is that path-followed state and the exact
    solver's own jump is judged like every other cell (None: the exact solver's jump is the reference)."""
    scene: str
    name: str
    what: str
    prepare: Callable
    label: Callable
    in_quick: bool = True  # part of the quick map (CI)
    path: Callable = None


def solvers(quick):
    return [(s, None) for s in QUASI] + [("md", f) for f in MD_FRACTIONS]


class _OutOfTime(Exception):
    pass


def run_cell(make, solver, frac, fmax, steps, md_steps, cpu_budget=np.inf):
    """One solver on one start: its record (without the verdict). cpu_budget: CPU seconds, after which a
    quasi-static solver is stopped and the cell recorded "budget" (dense BFGS costs O(n^3) per step)."""
    from ..solvers import relax, stable_timestep
    from ..solvers.md import BlowUpError, UnstableTimestepError
    from ..solvers.relax import MDSettings
    atoms = make()
    rec = {"solver": solver if frac is None else f"md {frac:g}x", "md_fraction": frac}
    md = None
    if solver == "md":
        est = stable_timestep(atoms)
        md = MDSettings(timestep=frac * est, steps=md_steps, safety=2.0 if frac > 0.9 else 0.9)
        rec["timestep_ms"], rec["estimate_ms"] = frac * est, est
    cpu, t0 = time.process_time(), time.perf_counter()

    def guard(info):
        if time.process_time() - cpu > cpu_budget:
            raise _OutOfTime(info["steps"])
    try:
        with warnings.catch_warnings(record=True) as seen:  # the map tries the failing methods on purpose:
            warnings.simplefilter("always", MagaseWarning)  # their warnings are recorded in the cell, not shown
            warnings.simplefilter("ignore", RuntimeWarning)
            try:
                r = relax(atoms, solver, fmax=fmax, steps=steps, md=md, progress=None if solver == "md" else guard)
            finally:
                rec["warnings"] = sorted({w.category.__name__ for w in seen if issubclass(w.category, MagaseWarning)})
        rec.update(status=r.status, converged=bool(r.converged), steps=int(r.steps), energy_mJ=float(r.energy_mJ),
                   fmax_N=float(r.fmax_N), message=r.message[:300])
    except _OutOfTime as exc:
        rec.update(status="budget", converged=False, steps=int(exc.args[0]), energy_mJ=float(atoms.get_potential_energy()),
                   message=f"stopped at the map's CPU budget of {cpu_budget:g} s per cell")
    except UnstableTimestepError as exc:
        rec.update(status="refused", converged=False, steps=0, message=str(exc)[:300])
    except (BlowUpError, FloatingPointError) as exc:
        import re
        n = re.search(r"after (\d+) steps", str(exc))
        rec.update(status="blew up", converged=False, steps=int(n.group(1)) if n else None, message=str(exc)[:300])
    except ParameterError as exc:  # the solver refuses the problem (dense BFGS beyond 3000 coordinates)
        rec.update(status="refused", converged=False, steps=0, message=f"{type(exc).__name__}: {exc}"[:300])
    except MagaseError as exc:  # non-finite forces and the like: the method ran away
        rec.update(status="blew up", converged=False, steps=None, message=f"{type(exc).__name__}: {exc}"[:300])
    rec["cpu_s"], rec["wall_s"] = time.process_time() - cpu, time.perf_counter() - t0
    rec["positions"] = atoms.get_positions()[:, :2].copy()
    rec["atoms_obj"] = atoms
    return rec


def verdict(rec, ref, label_of):
    """The cell's verdict against the exact reference ``ref`` (a record with its state and label)."""
    st = rec["status"]
    if st == "refused":
        return "refused"
    if st in ("blew up", "diverged") or not np.isfinite(rec.get("energy_mJ", np.nan)):
        return "blew up"
    if st in ("budget", "stall", "stopped", "uncertified"):
        return "stalled"
    if st in ("saddle", "inverted"):
        return "wrong branch"
    rec["label"] = label_of(rec["atoms_obj"])
    rec["dE_mJ"] = float(rec["energy_mJ"] - ref["energy_mJ"])
    rec["rms_mm"] = float(np.sqrt(((rec["positions"] - ref["positions"]) ** 2).sum(axis=1).mean()))
    same = rec["label"] == ref["label"] and abs(rec["dE_mJ"]) <= ENERGY_TOL_MJ
    return "right" if same else "wrong branch"


def run_step(step, quick, fmax=1e-5, steps=None, md_steps=None, progress=None):
    steps = steps or (3000 if quick else 10000)
    md_steps = md_steps or (20000 if quick else 50000)  # MD steps: 0.04 (beam) to 0.5 ms (lattice) each
    t0 = time.process_time()
    make = step.prepare(quick)
    prep = time.process_time() - t0
    start_label = step.label(make())  # the start's own class: a hard step changes it
    cells = []
    ref = None
    if step.path is not None:  # the path-followed end state is the reference; exact's jump is a cell
        t1 = time.process_time()
        a = make()
        pos, energy = step.path(quick)
        a.set_positions(pos, apply_constraint=False)
        ref = {"solver": "path", "positions": a.get_positions()[:, :2].copy(), "energy_mJ": float(energy),
               "label": step.label(a), "atoms_obj": a, "cpu_s": time.process_time() - t1}
    budget = CPU_BUDGET_S[quick]
    for solver, frac in solvers(quick):
        rec = run_cell(make, solver, frac, 1e-6 if solver == "exact" else fmax, steps, md_steps,
                       np.inf if solver == "exact" else budget)
        if solver == "exact" and step.path is not None:
            rec["verdict"] = verdict(rec, ref, step.label)
        elif solver == "exact":
            if rec["status"] != "minimum":
                raise RuntimeError(f"{step.scene} {step.name}: the exact solver ended {rec['status']!r} "
                                   f"({rec.get('message', '')}): no certified reference")
            rec["label"] = step.label(rec["atoms_obj"])
            ref = rec
            rec["verdict"], rec["dE_mJ"], rec["rms_mm"] = "right", 0.0, 0.0
        else:
            rec["verdict"] = verdict(rec, ref, step.label)
        if progress:
            warned = f" warned: {', '.join(rec['warnings'])}" if rec.get("warnings") else ""
            progress(f"{step.scene} / {step.name}: {rec['solver']}: {rec['verdict']} ({rec['status']}, "
                     f"{rec['steps']} steps, {rec['cpu_s']:.1f} s CPU){warned}")
        cells.append(rec)
    atoms = ref["atoms_obj"]
    for c in cells:
        c.pop("positions")
        c.pop("atoms_obj")
    ref.pop("positions", None)
    return {"step": step.name, "what": step.what, "atoms": len(atoms), "start_label": start_label,
            "reference": "path-followed (small increments)" if step.path is not None else "exact solver's jump",
            "reference_cpu_s": ref.get("cpu_s"), "reference_label": ref["label"],
            "reference_energy_mJ": ref["energy_mJ"], "prepare_cpu_s": prep, "fmax_N": fmax, "steps": steps,
            "md_steps": md_steps, "cells": cells}


def run(scene, out, quick=False, progress=None):
    """Every hard step of ``scene``: results.json-like record, the markdown table and the chart in ``out``."""
    from .stability_steps import STEPS
    if scene not in STEPS:
        raise ParameterError(f"no stability map for {scene!r}; maps: {', '.join(STEPS)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cpu, t0 = time.process_time(), time.perf_counter()
    rows = [run_step(s, quick, progress=progress) for s in STEPS[scene] if s.in_quick or not quick]
    res = {"scene": scene, "quick": quick, "energy_tol_mJ": ENERGY_TOL_MJ, "steps": rows,
           "cpu_s": time.process_time() - cpu, "wall_s": time.perf_counter() - t0,
           "metric": f"right: converged, the scene's classification equal to the reference's and the energy "
                     f"within {ENERGY_TOL_MJ:g} mJ of it (reference: the exact solver's certified minimum, or "
                     "the path-followed state where marked 'path')"}
    stem = out / f"stability-{scene}"
    stem.with_suffix(".json").write_text(json.dumps(res, indent=1, default=str))
    stem.with_suffix(".md").write_text(table(res))
    res["chart"] = str(chart(stem.with_suffix(".png"), res))
    res["table"] = str(stem.with_suffix(".md"))
    return res


def _cell_text(c):
    n = "-" if c["steps"] is None else str(c["steps"])
    extra = ""
    if c["verdict"] == "wrong branch" and c.get("dE_mJ") is not None:  # another minimum: how far, which way
        extra = f", {c['label']}, dE {c['dE_mJ']:+.3g} mJ, {c['rms_mm']:.2g} mm"
    warned = f"; warned: {', '.join(c['warnings'])}" if c.get("warnings") else ""
    return f"{c['verdict']} ({c['status']}, {n} steps, {c['cpu_s']:.1f} s{extra}{warned})"


def table(res):
    lines = [f"Stability map, {res['scene']}{' (quick)' if res['quick'] else ''}: {res['metric']}; "
             f"CPU time per cell; {res['cpu_s']:.0f} s CPU in all.", ""]
    names = [c["solver"] for c in res["steps"][0]["cells"]]
    lines.append("| hard step | atoms | start -> reference state | " + " | ".join(names) + " |")
    lines.append("|---|---|---|" + "---|" * len(names))
    for s in res["steps"]:
        how = "path" if s.get("reference", "").startswith("path") else "exact"
        lines.append(f"| {s['step']} | {s['atoms']} | {s.get('start_label', '?')} -> {s['reference_label']} "
                     f"({how}) | " + " | ".join(_cell_text(c) for c in s["cells"]) + " |")
    md = [c for c in res["steps"][0]["cells"] if c["md_fraction"] is not None]
    if md:
        lines += ["", "MD time steps (ms): " + ", ".join(
            f"{c['solver']} = {c['timestep_ms']:.3g}" for c in md) + f" (stable_timestep {md[0]['estimate_ms']:.4g} ms "
            "on the first step's start)"]
    return "\n".join(lines) + "\n"


COLORS = {"right": "#4caf50", "wrong branch": "#ff9800", "stalled": "#9e9e9e", "blew up": "#e53935",
          "refused": "#1e88e5"}


def chart(path, res):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch
    steps = res["steps"]
    names = [c["solver"] for c in steps[0]["cells"]]
    fig, ax = plt.subplots(figsize=(1.0 + 1.0 * len(names), 1.2 + 0.9 * len(steps)))
    for i, s in enumerate(steps):
        for j, c in enumerate(s["cells"]):
            ax.add_patch(plt.Rectangle((j, i), 0.96, 0.9, color=COLORS[c["verdict"]]))
            n = "-" if c["steps"] is None else c["steps"]
            ax.text(j + 0.48, i + 0.45, f"{c['status']}\n{n} st\n{c['cpu_s']:.1f} s", ha="center", va="center",
                    fontsize=6)
    ax.set_xlim(0, len(names))
    ax.set_ylim(len(steps), 0)
    ax.set_xticks(np.arange(len(names)) + 0.48)
    ax.set_xticklabels(names, rotation=40, ha="right", fontsize=7)
    ax.set_yticks(np.arange(len(steps)) + 0.45)
    ax.set_yticklabels([f"{s['step']}\n({s.get('start_label', '?')} -> {s['reference_label']})" for s in steps],
                       fontsize=7)
    ax.legend(handles=[Patch(color=COLORS[v], label=v) for v in VERDICTS], fontsize=6, ncol=5,
              loc="lower center", bbox_to_anchor=(0.5, 1.0), frameon=False)
    ax.set_title(f"{res['scene']}: stability map{' (quick)' if res['quick'] else ''} (CPU s per cell)",
                 fontsize=8, pad=18)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
