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
