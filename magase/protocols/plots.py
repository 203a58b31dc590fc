"""PNG plots of a protocol's observables, from its output folder (``magase plot DIR``).

``results.json["plots"]`` lists the plots: x column, y columns (``*`` wildcards,
e.g. ``"magnet*_deg"``), file name, y label. Without a list every numeric
column is drawn against the load parameter.
"""
from __future__ import annotations

import fnmatch
import json
from pathlib import Path

import numpy as np

from ..analysis import read_csv


def _numeric(cols, key):
    v = cols.get(key)
    return v is not None and v.dtype != object and np.isfinite(v).any()


def plot_folder(out):
    """Write the PNGs of ``out`` (a protocol's output folder); returns the paths written."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    res = json.loads((out / "results.json").read_text()) if (out / "results.json").exists() else {}
    specs = res.get("plots") or []
    default_csv = "observables.csv"
    if not specs:
        cols = read_csv(out / default_csv) if (out / default_csv).exists() else {}
        x = res.get("parameter", "increment")
        specs = [{"x": x, "y": [k], "file": f"{k}.png"} for k in cols
                 if k not in (x, "increment") and _numeric(cols, k)]
    written = []
    for spec in specs:
        path = out / spec.get("csv", default_csv)
        if not path.exists():
            continue
        cols = read_csv(path)
        x = spec["x"]
        if not _numeric(cols, x):
            continue
        ys = [k for pat in spec["y"] for k in cols if fnmatch.fnmatch(k, pat) and _numeric(cols, k)]
        if not ys:
            continue
        fig, ax = plt.subplots(figsize=(5, 3.5))
        for k in ys:
            ax.plot(cols[x], cols[k], spec.get("style", ".-"), label=k)
        ax.set_xlabel(x)
        ax.set_ylabel(spec.get("ylabel", ys[0]))
        if len(ys) > 1:
            ax.legend(fontsize=7)
        ax.set_title(res.get("protocol", out.name), fontsize=9)
        fig.tight_layout()
        fig.savefig(out / spec["file"], dpi=120)
        plt.close(fig)
        written.append(out / spec["file"])
    return written
