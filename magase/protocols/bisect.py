"""Bisection on a parameter: find the critical value where a relaxed state changes class.

S1's critical modulus (the folded beam at contact stops being stable between
363 and 364 MPa) and S3's buckling current are found by relaxing at trial
values and classifying each relaxed state. ``evaluate(value, out_dir)``
builds, relaxes and classifies one trial and returns ``True`` / ``False``
(e.g. "straightened"), or ``(bool, dict of observables)``::

    def straightens(E, out_dir):
        ...relax the folded beam at modulus E...
        return analysis.body_gap(atoms, "left", "right") > 5.0, {"gap_mm": gap}

    res = bisect(straightens, lo=300.0, hi=400.0, tol=1.0, out="out/critical", parameter="E_MPa")
    res["critical"]      # (lo, hi) bracket, width < tol

Every trial is a row of ``bisect.csv`` and of ``results.json``; run again
with the same ``out`` and finished trials are read back, not recomputed
(resume). Each trial gets its own folder ``out/trial_<k>`` for its outputs.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

from .. import analysis
from ..errors import ParameterError
from .base import _atomic_write, _jsonable


def _call(evaluate, value, folder):
    got = evaluate(value, folder)
    cls, obs = (got if isinstance(got, tuple) else (got, {}))
    return bool(cls), dict(obs)


def bisect(evaluate, lo, hi, tol, out=None, parameter="value", max_trials=40, progress=False, key=None):
    """Bisect ``evaluate`` between ``lo`` and ``hi`` (classes must differ) until hi - lo < tol.

    Finished trials in ``out`` are read back (resume) only when they were made by the same
    evaluation: the same ``parameter``, the same function (its qualified name) and the same
    ``key`` (any JSON-able description of what else the class depends on: solver, backend,
    mesh...), by the same magase code (:func:`~magase.protocols.base.code_digest`). Anything else
    starts afresh rather than reuse another variant's answers.

    Returns a dict: critical (lo, hi), estimate (midpoint), class_lo, class_hi, trials (rows),
    parameter, wall_time_s; also written to ``out/results.json``.
    """
    if not hi > lo:
        raise ParameterError(f"bisect: expected lo < hi, got lo={lo!r}, hi={hi!r}")
    if not tol > 0:
        raise ParameterError(f"bisect: expected tol > 0, got {tol!r}")
    out = None if out is None else Path(out)
    t0 = time.perf_counter()
    cache = {}
    from .base import code_digest  # (trials of other magase code are not read back either)
    ident = _jsonable({"function": getattr(evaluate, "__qualname__", repr(evaluate)), "key": key,
                       "code": code_digest()})
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        if (out / "results.json").exists():
            old = json.loads((out / "results.json").read_text())
            if old.get("parameter") == parameter and old.get("evaluation") == ident:
                cache = {float(r[parameter]): r for r in old.get("trials", [])}
    trials = []

    def trial(v):
        v = float(v)
        if v in cache:
            row = cache[v]
        else:
            folder = None if out is None else out / f"trial_{len(trials):03d}"
            t1 = time.perf_counter()
            cls, obs = _call(evaluate, v, folder)
            row = _jsonable({"trial": len(trials), parameter: v, "class": int(cls), **obs,
                             "trial_s": time.perf_counter() - t1})
        trials.append(row)
        write(False)
        return bool(row["class"])

    def write(done):
        if out is None:
            return
        _atomic_write(out / "bisect.csv", analysis.rows_to_csv(trials))
        res = {"protocol": "bisect", "parameter": parameter, "evaluation": ident,
               "status": "complete" if done else "running",
               "critical": [lo_, hi_], "estimate": 0.5 * (lo_ + hi_), "tol": tol, "trials": trials,
               "wall_time_s": time.perf_counter() - t0,
               "plots": [{"x": parameter, "y": ["class"], "file": "bisect.png", "ylabel": "class",
                          "csv": "bisect.csv", "style": "o"}]}
        _atomic_write(out / "results.json", json.dumps(_jsonable(res), indent=1))

    lo_, hi_ = float(lo), float(hi)
    c_lo = trial(lo_)
    c_hi = trial(hi_)
    if c_lo == c_hi:
        raise ParameterError(f"bisect: both ends have class {c_lo} ({parameter} = {lo_} and {hi_}); "
                             "widen the bracket")
    n = 0
    while hi_ - lo_ >= tol and n < max_trials:
        mid = 0.5 * (lo_ + hi_)
        if trial(mid) == c_lo:
            lo_ = mid
        else:
            hi_ = mid
        n += 1
    write(True)
    return {"critical": (lo_, hi_), "estimate": 0.5 * (lo_ + hi_), "class_lo": c_lo, "class_hi": c_hi,
            "trials": trials, "parameter": parameter, "wall_time_s": time.perf_counter() - t0,
            "converged": hi_ - lo_ < tol}
