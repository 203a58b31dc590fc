"""Shared pieces of the scenes: the Scene record, results files, side-by-side pictures."""
from __future__ import annotations

import json
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ParameterError
from ..protocols import MDSettings
from ..protocols.base import _jsonable


@dataclass
class Scene:
    """A named scene; ``run(out_dir, quick=False, solver=None, backend="numba", **options) -> dict``.

    ``params``: the scene's :class:`Option` declarations (help, validation and results.json);
    ``checks``: ``(function(values) -> bool, message)`` pairs relating options to each other;
    ``options``: the defaults by name.
    """
    name: str
    description: str
    func: object
    params: tuple
    default_solver: str = "exact"
    checks: tuple = ()

    @property
    def options(self):
        return {o.name: o.default for o in self.params}

    def option(self, name):
        return next((o for o in self.params if o.name == name), None)

    def values(self, quick=False, solver=None, backend="numba", **options):
        """The checked option values (defaults, quick defaults, then ``options``); raises ParameterError."""
        from ..protocols import BACKENDS, SOLVERS
        solver = solver or self.default_solver
        if solver not in SOLVERS:
            raise ParameterError(f"{self.name}: solver: expected one of {', '.join(SOLVERS)}, got {solver!r}")
        if backend not in BACKENDS:
            raise ParameterError(f"{self.name}: backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
        unknown = sorted(set(options) - set(self.options))
        if unknown:
            raise ParameterError(f"{self.name}: unknown option(s) {', '.join(unknown)}; its options: "
                                 f"{', '.join(self.options)} (magase run {self.name} --help)")
        vals = {o.name: o.quick if quick and o.quick is not None else o.default for o in self.params}
        for k, v in options.items():
            o = self.option(k)
            if o.solver and solver != o.solver:
                raise ParameterError(f"{self.name}: {o.label()} applies only with solver {o.solver!r} "
                                     f"(this run uses {solver!r})")
            vals[k] = o.check(v, self.name)
        if "model" in vals and self.name in _choices():  # model=paper: the paper's values (model_choice)
            vals = _resolve(self, vals, set(options), quick)
        for ok, msg in self.checks:
            if not ok(vals):
                raise ParameterError(f"{self.name}: {msg}")
        return vals

    def run(self, out_dir, quick=False, solver=None, backend="numba", jobs=None, **options):
        """jobs: None or 1 (serial), N worker processes, or an executor (``magase.parallel``) for the
        scene's independent sweeps; the results are the same whichever runs them."""
        from .. import parallel
        jobs = parallel.check_jobs(jobs, f"{self.name}: jobs")
        vals = self.values(quick, solver, backend, **options)
        solver = solver or self.default_solver
        out = Path(out_dir)
        with folder(out), parallel.using(jobs):
            t0 = time.perf_counter()
            chosen = "model" in vals and self.name in _choices()
            if chosen:
                from .model_choice import backend_note, record
                note = backend_note(self.name, vals, backend)
                if note:
                    print(note, file=sys.stderr)
            res = self.func(out, quick=quick, solver=solver, backend=backend,
                            **{k: v for k, v in vals.items() if not (chosen and k == "model")})
            if chosen:
                res = {"model_choice": record(self.name, vals, backend), **res}
            record = {o.name: {"value": vals[o.name], "unit": o.unit} for o in self.params
                      if not o.solver or o.solver == solver}
            res = {"scene": self.name, "quick": bool(quick), "solver": solver, "backend": backend,
                   "options": record, **res, "wall_time_s": time.perf_counter() - t0,
                   "jobs": parallel.describe(jobs)}
            write_json(out / "results.json", res)
        return res


def _choices():
    from .model_choice import CHOICES
    return CHOICES


def _resolve(scene, vals, explicit, quick):
    from .model_choice import resolve
    return resolve(scene.name, vals, explicit, quick, scene.params)


def describe_terms(terms):
    """'springs + field + dipoles (cutoff 120 mm) + ...' for the terms actually used (each term's
    ``describe()``; give a calculator's ``term_list()`` for a LAMMPS run)."""
    return " + ".join(t.describe() for t in terms)


def common_value(named, key):
    """``named[*][key]`` if all models agree, else {name: value} (never one model's value for all)."""
    vals = {k: d.get(key) for k, d in named.items()}
    uniq = []
    for v in vals.values():
        if v not in uniq:
            uniq.append(v)
    return uniq[0] if len(uniq) == 1 else vals


@contextmanager
def folder(out):
    """Create ``out`` (and parents); if the body fails, remove the folders it created that are empty."""
    out = Path(out)
    created, p = [], out.absolute()
    while not p.exists():
        created.append(p)
        p = p.parent
    before = set() if created else {q for q in out.rglob("*") if q.is_dir()}
    out.mkdir(parents=True, exist_ok=True)
    try:
        yield out
    except BaseException:
        new = [q for q in out.rglob("*") if q.is_dir() and q not in before] if out.is_dir() else []
        for d in sorted(new, key=lambda q: len(q.parts), reverse=True) + created:  # innermost first
            try:
                d.rmdir()  # only if empty
            except OSError:
                pass
        raise


def write_json(path, data):
    Path(path).write_text(json.dumps(_jsonable(data), indent=1))


def md_settings(timestep, damping, steps):
    """MDSettings from the paper's timestep and damping time (both ms)."""
    return MDSettings(timestep=float(timestep), friction=1.0 / float(damping), steps=int(steps), check_every=200)


def side_by_side(path, frames, titles, model, suptitle=None, outcomes=None):
    """PNG of several configurations of ``model`` next to each other (same axes limits).

    outcomes: one short text per panel (the scene's classification of that state, e.g.
    "folded"), written under the panel's title in bold. Magnets are numbered as in the
    line plots; the figure's height follows the configurations' extent.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..plot import plot_model

    lo = np.min([f.positions[:, :2].min(0) for f in frames], axis=0) - 2.0
    hi = np.max([f.positions[:, :2].max(0) for f in frames], axis=0) + 2.0
    aspect = float(np.clip((hi[1] - lo[1]) / (hi[0] - lo[0]), 0.3, 2.0))
    w = 4.2
    fig, axes = plt.subplots(1, len(frames), figsize=(w * len(frames), w * aspect + 1.0), squeeze=False)
    axes = axes[0]
    for k, (ax, f, t) in enumerate(zip(axes, frames, titles)):
        plot_model(f, model=model, ax=ax, boundary=False)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        if outcomes is not None and outcomes[k]:
            ax.set_title(t, fontsize=10, pad=19)
            ax.annotate(str(outcomes[k]), xy=(0.5, 1.0), xycoords="axes fraction", xytext=(0, 4),
                        textcoords="offset points", ha="center", va="bottom", fontsize=11,
                        fontweight="bold", color="darkred")
        else:
            ax.set_title(t, fontsize=10)
        if k:
            ax.set_ylabel("")
    if suptitle:
        fig.suptitle(suptitle)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


def frame(atoms):
    """A calculator-free copy of ``atoms`` (positions and arrays) for pictures and files."""
    a = atoms.copy()
    a.calc = None
    return a


def save_frames(path, frames):
    from ase.io import write
    from ..protocols.base import viewer_frame
    for k, f in enumerate(frames):
        write(path, viewer_frame(f), format="extxyz", append=k > 0)
    return str(path)
