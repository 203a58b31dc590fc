"""Accuracy against cost, one knob at a time (issue 17).

A study has a key number (``measure(settings) -> value``), a default setting of
every knob, and per knob the values to try, ordered from the cheapest to the
most faithful. Each variant changes one knob from the default. Its error is
measured against the most faithful answer the study can give:

* the mesh knob (``Knob(..., refinement=True)``, values from coarse to fine,
  numbers = mesh sizes h): Richardson extrapolation v(h) = v0 + C h^p through the
  three finest meshes, *only* when the last two differences have the same sign
  and shrink (a converging sequence); otherwise the finest mesh is the
  reference and the results say that the sequence has not converged;
* without a mesh knob: the last value of every knob together.

The chart (log-log, error against wall time) marks the Pareto front (no other
variant both cheaper and more accurate) and the default. ``results.json``
records every variant, the reference and how it was obtained, and the
default's error against the scene's stated tolerance.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import ParameterError
from ..parallel import describe, map_tasks, using


@dataclass
class Knob:
    """A fidelity knob: ``values`` from the cheapest to the most faithful; ``quick`` for CI.
    refinement: the values are mesh sizes h (mm) of a refinement path (extrapolated)."""
    name: str
    values: list
    quick: list | None = None
    unit: str = ""
    refinement: bool = False


def richardson(h, v):
    """(limit, order p) of v(h) = v0 + C h^p through three (h, v) with h decreasing, or
    (None, reason) when the differences change sign or grow (not converging)."""
    (h1, h2, h3), (v1, v2, v3) = h, v
    d1, d2 = v2 - v1, v3 - v2
    if d1 == 0 or d2 == 0:
        return (v3, math.inf) if d2 == 0 else (None, "differences vanish irregularly")
    if np.sign(d1) != np.sign(d2):
        return None, f"oscillates (differences {d1:+.4g}, {d2:+.4g})"
    ratio = d2 / d1

    def f(p):
        return (h2 ** p - h3 ** p) / (h1 ** p - h2 ** p) - ratio
    lo, hi = 1e-3, 8.0
    if f(lo) * f(hi) > 0:  # the differences shrink too slowly for any order p > 0: not converging
        return None, (f"not converging in this range (differences {d1:+.4g}, {d2:+.4g} for steps "
                      f"{h1 - h2:.3g}, {h2 - h3:.3g} mm: no order p > 0 fits)")
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if f(lo) * f(mid) <= 0:
            hi = mid
        else:
            lo = mid
    p = 0.5 * (lo + hi)
    C = d2 / (h3 ** p - h2 ** p)
    return v3 - C * h3 ** p, p


@dataclass
class AccuracyStudy:
    """See the module docstring. measure(settings dict) -> key number; tolerance: relative."""
    scene: str
    key: str
    unit: str
    knobs: list
    default: dict
    measure: Callable
    tolerance: float
    tolerance_why: str
    paper_model: dict = field(default_factory=dict)
    quick_default: dict = field(default_factory=dict)
    reference: Callable | None = None  # reference(quick) -> (value, how) or None: an independent answer (A1:
    # Maxwell stress; S2: the continuum limit)
    cost: str = "wall time (s)"  # what a measure's "wall_s" is (CPU time on a loaded machine; time per pair)

    def base(self, quick):
        """The default settings (with ``quick_default`` over them for a quick study)."""
        return {**self.default, **(self.quick_default if quick else {})}

    def variants(self, quick):
        seen, out = set(), []
        for k in self.knobs:
            for v in (k.quick if quick and k.quick is not None else k.values):
                s = {**self.base(quick), k.name: v}
                key = json.dumps(s, sort_keys=True, default=str)
                if key not in seen:
                    seen.add(key)
                    out.append((k.name, v, s))
        return out

    def run(self, out, quick=False, progress=None, jobs=None):
        """jobs: None / 1 (serial), N worker processes or an executor (:mod:`magase.parallel`) for the
        variants; wall times measured in parallel share the cores (charted as measured)."""
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        for k in self.knobs:
            if k.name not in self.base(quick):
                raise ParameterError(f"study {self.scene}: knob {k.name!r} has no default")
        variants = self.variants(quick)

        def done(i, row):
            if progress:
                knob, value, _ = variants[i]
                progress(f"{self.scene}: {knob}={value}: {self.key} = {row['key']:.6g} {self.unit} "
                         f"({row['wall_s']:.1f} s)")
        with using(jobs):  # BLAS single-threaded, serial or not: the same numbers either way
            rows = map_tasks(partial(_measure_row, self.measure, self.base(quick)), variants,
                             labels=[f"{k}={v}" for k, v, _ in variants], what="variant", on_done=done)
        ref, how = self._reference(rows, quick)
        for r in rows:
            r["error"] = abs(r["key"] - ref) / abs(ref) if ref else abs(r["key"] - ref)
        front = pareto(rows)
        for i, r in enumerate(rows):
            r["pareto"] = i in front
        d = next(r for r in rows if r["default"])
        res = {"scene": self.scene, "key": self.key, "unit": self.unit, "quick": quick,
               "reference": ref, "reference_how": how, "tolerance": self.tolerance,
               "tolerance_why": self.tolerance_why, "default": self.base(quick),
               "default_error": d["error"], "default_within_tolerance": d["error"] <= self.tolerance,
               "cheapest_within_tolerance": _cheapest(rows, self.tolerance),
               "paper_model": self.paper_model, "cost": self.cost, "variants": rows, "jobs": describe(jobs)}
        res["chart"] = str(chart(out / f"accuracy-{self.scene}.png", res))
        (out / "results.json").write_text(json.dumps(res, indent=1, default=str))
        return res

    def _reference(self, rows, quick):
        if self.reference is not None:
            got = self.reference(quick)  # None: not available here (an optional extra), use the mesh path
            if got is not None:
                return got
        mesh = [k for k in self.knobs if k.refinement]
        if mesh:
            k = mesh[0]
            path = [r for r in rows if r["knob"] == k.name]
            path.sort(key=lambda r: -float(r["value"]))
            if len(path) >= 3:
                h = [float(r["value"]) for r in path[-3:]]
                v = [r["key"] for r in path[-3:]]
                lim, p = richardson(h, v)
                if lim is not None:
                    return lim, f"Richardson limit of {k.name} = {h} (order {p:.2f})"
                return path[-1]["key"], f"finest {k.name} = {h[-1]}: the sequence {p}; the error " \
                                        "of the finest mesh itself is unknown"
            return path[-1]["key"], f"finest {k.name} (fewer than 3 meshes: no extrapolation)"
        best = {k.name: (k.quick if quick and k.quick else k.values)[-1] for k in self.knobs}
        hit = [r for r in rows if r["settings"] == {**self.base(quick), **best}]
        return (hit[0]["key"] if hit else rows[-1]["key"]), "the most faithful variant measured"


def _measure_row(measure, base, variant):
    """One variant measured (a task of :func:`magase.parallel.map_tasks`): its row of results.json."""
    knob, value, s = variant
    t0 = time.perf_counter()
    got = measure(s)
    wall = time.perf_counter() - t0
    value_key, info = (got if isinstance(got, tuple) else (got, {}))
    wall = info.pop("wall_s", wall)  # a measure may time its solve alone (models built once, cached)
    return {"knob": knob, "value": value, "settings": s, "key": float(value_key),
            "wall_s": wall, "default": s == base, **info}


def pareto(rows):
    """Indices of the rows no other row beats in both wall time and error."""
    out = []
    for i, r in enumerate(rows):
        if not any((o["wall_s"] <= r["wall_s"] and o["error"] < r["error"]) or
                   (o["wall_s"] < r["wall_s"] and o["error"] <= r["error"]) for o in rows):
            out.append(i)
    return out


def _cheapest(rows, tol):
    ok = [r for r in rows if r["error"] <= tol]
    if not ok:
        return None
    r = min(ok, key=lambda r: r["wall_s"])
    return {"knob": r["knob"], "value": r["value"], "error": r["error"], "wall_s": r["wall_s"]}


def chart(path, res):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import textwrap
    # the reference variant itself (error 0 by definition, its own error unknown) is named, not plotted
    rows = [r for r in res["variants"] if not (r["error"] == 0 and "Richardson" not in res["reference_how"])]
    ref_rows = [r for r in res["variants"] if r not in rows]
    floor = 1e-6
    fig, ax = plt.subplots(figsize=(7, 5.4))
    knobs = list(dict.fromkeys(r["knob"] for r in rows))
    for kname, mk in zip(knobs, "osD^v<>p"):
        rr = [r for r in rows if r["knob"] == kname]
        ax.scatter([r["wall_s"] for r in rr], [max(r["error"], floor) for r in rr], marker=mk, label=kname)
        for r in rr:
            ax.annotate(str(r["value"]), (r["wall_s"], max(r["error"], floor)), fontsize=7,
                        xytext=(3, 3), textcoords="offset points")
    front = sorted((r for r in rows if r["pareto"]), key=lambda r: r["wall_s"])
    if not rows:
        rows = res["variants"]
    ax.plot([r["wall_s"] for r in front], [max(r["error"], floor) for r in front], "k--", lw=0.8,
            label="Pareto front")
    d = next(r for r in rows if r["default"])
    ax.scatter([d["wall_s"]], [max(d["error"], floor)], s=160, facecolors="none", edgecolors="r", label="default")
    ax.axhline(res["tolerance"], color="gray", lw=0.6, ls=":", label=f"tolerance {res['tolerance']:g}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(res.get("cost", "wall time (s)"))
    ax.set_ylabel(f"relative error of {res['key']}")
    note = "" if not ref_rows else f" (the variant {ref_rows[0]['knob']} = {ref_rows[0]['value']}, " \
                                    f"{ref_rows[0]['wall_s']:.3g} s, not plotted)"
    ax.set_title("\n".join(textwrap.wrap(f"{res['scene']}: reference {res['reference']:.5g} {res['unit']}{note}: "
                                          f"{res['reference_how']}", 95)), fontsize=7)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
