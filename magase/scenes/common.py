"""Shared pieces of the scenes: the Scene record, results files, side-by-side pictures."""
from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..protocols import MDSettings
from ..protocols.base import _jsonable


@dataclass
class Scene:
    """A named scene; ``run(out_dir, quick=False, solver=None, backend="numba", **options) -> dict``."""
    name: str
    description: str
    func: object
    options: dict

    def run(self, out_dir, quick=False, solver=None, backend="numba", **options):
        unknown = sorted(set(options) - set(self.options))
        if unknown:
            raise ValueError(f"{self.name}: unknown option(s) {unknown}; options: {sorted(self.options)}")
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        res = self.func(out, quick=quick, solver=solver or "exact", backend=backend,
                        **{**self.options, **options})
        res = {"scene": self.name, "quick": bool(quick), "solver": solver or "exact", "backend": backend,
               **res, "wall_time_s": time.perf_counter() - t0}
        write_json(out / "results.json", res)
        return res


def describe_term(t):
    """One line saying what a term is, read from the term itself (a LAMMPS wrapper: its inner term)."""
    t = getattr(t, "term", t)
    name = getattr(t, "name", type(t).__name__)
    kind = type(t).__name__
    if kind == "Dipoles":
        return name if t.cutoff is None else f"{name} (cutoff {t.cutoff:g} mm)"
    if kind == "Contact":
        k = t._k_all if t._pairs is None else {f"{a}-{b}": v for (a, b), v in t._pairs.items()}
        sets = sorted(t.groups) if t.groups is not None else ["boundary"]
        k = f"{k:g} N/mm" if not isinstance(k, dict) else f"{k} N/mm"
        return f"{name} ({k}, sets {sets}{', dissipative' if t.dissipative else ''})"
    if kind in ("HarmonicWall", "SoftWall"):
        return f"{name} ({kind}, strength {t.strength:g}, cutoff {t.cutoff:g} mm)"
    if kind == "CylindricalIndenter":
        return f"{name} (indenter R {t.radius:g} mm, K {t.stiffness:g} N/mm^2)"
    return name


def describe_terms(terms):
    """'springs + field + dipoles (cutoff 120 mm) + ...' for the terms actually used."""
    return " + ".join(describe_term(t) for t in terms)


def common_value(named, key):
    """``named[*][key]`` if all models agree, else {name: value} (never one model's value for all)."""
    vals = {k: d.get(key) for k, d in named.items()}
    uniq = []
    for v in vals.values():
        if v not in uniq:
            uniq.append(v)
    return uniq[0] if len(uniq) == 1 else vals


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
    for k, f in enumerate(frames):
        f = f.copy()
        f.set_constraint()
        write(path, f, format="extxyz", append=k > 0)
    return str(path)
