"""PNG plots of a protocol's observables, from its output folder (``magase plot DIR``).

``results.json["plots"]`` lists the plots: x column, y columns (``*`` wildcards,
e.g. ``"magnet*_deg"``), file name, y label. Without a list every numeric
column is drawn against the load parameter.

What the pictures promise:

* axes in words with units (:func:`column_label`: one table of the known
  columns, ``x_unit`` -> "x (unit)" for the others);
* angles unwrapped along the load path (:func:`unwrap_deg`): a magnet turning
  through 180 deg is a continuous line, not a jump to -180;
* magnets numbered and coloured as on the model picture (:func:`magase.plot.magnet_numbers`,
  :func:`magase.plot.body_colours`): number = rigid body index + 1;
* legends outside the axes, never over the data (compact, several columns,
  when there are many magnets);
* a bisection's trials with its classes named (``bisect.png``).
"""
from __future__ import annotations

import fnmatch
import json
import re
from pathlib import Path

import numpy as np

from ..analysis import read_csv

UNITS = {"mm": "mm", "mT": "mT", "T": "T", "deg": "deg", "rad": "rad", "N": "N", "mJ": "mJ", "J": "J",
         "MPa": "MPa", "kPa": "kPa", "Pa": "Pa", "A": "A", "s": "s", "ms": "ms", "Am2": "A m$^2$",
         "Nmm": "N mm", "mm2": "mm$^2$"}

LABELS = {
    "increment": "increment",
    "B_mT": "magnetic field B (mT)",
    "angle_deg": "field direction (deg)",
    "current_A": "coil current (A)",
    "displacement_mm": "displacement (mm)",
    "strain": "strain",
    "stress_MPa": "nominal stress (MPa)",
    "stress_kPa": "nominal stress (kPa)",
    "reaction_N": "reaction force (N)",
    "reaction_x_N": "reaction force, x (N)",
    "reaction_y_N": "reaction force, y (N)",
    "energy_mJ": "energy (mJ)",
    "gap_mm": "gap (mm)",
    "gap_measured_mm": "measured gap (mm)",
    "separation_mm": "centre separation (mm)",
    "centre_distance_mm": "centre distance (mm)",
    "spread_mm": "magnet spread (mm)",
    "height_mm": "indenter height (mm)",
    "E_MPa": "Young's modulus E (MPa)",
    "rot_mean_abs_deg": "mean |magnet rotation| (deg)",
    "rot_max_abs_deg": "max |magnet rotation| (deg)",
    "fmax_N": "largest residual force (N)",
    "relax_s": "relaxation wall time (s)",
    "trial_s": "trial wall time (s)",
    "steps": "solver steps",
    "converged": "converged",
    "released": "released",
    "trial": "trial",
    "class": "class",
}

TERMS = {"springs": "elastic", "dipoles": "magnetic (dipole-dipole)", "field": "Zeeman (applied field)",
         "contact": "contact", "stop": "contact", "indenter": "indenter", "wall": "wall"}

# y label of a plot by its y patterns (first pattern decides), over the protocol's own
Y_LABELS = {"magnet*_deg": "magnet direction (deg)", "rot_*_deg": "magnet rotation from rest (deg)",
            "energy_mJ": "energy (mJ)", "force_*_N": "axial force on the body (N)"}

LOADS = ("B_mT", "current_A", "displacement_mm", "strain", "gap_mm", "height_mm")


def _split_unit(name):
    stem, _, unit = name.rpartition("_")
    return (stem, unit) if stem and unit in UNITS else (name, None)


#: families of columns: (pattern of the name, its label from the captured part)
PATTERNS = [
    (r"E_(.+)_mJ", lambda t: f"{TERMS.get(t, t.replace('_', ' '))} energy (mJ)"),
    (r"magnet(\d+)_deg", lambda k: f"direction of magnet {int(k) + 1} (deg)"),
    (r"rot_(.+)_deg", lambda b: f"rotation of {b} (deg)"),
    (r"force_(.+)_N", lambda b: f"force on {b} (N)"),
]


def column_label(name):
    """Axis label, in words with the unit, of an observables column (``B_mT`` -> "magnetic field B (mT)")."""
    if name in LABELS:
        return LABELS[name]
    for pattern, label in PATTERNS:
        m = re.fullmatch(pattern, name)
        if m:
            return label(m.group(1))
    stem, unit = _split_unit(name)
    words = stem.replace("_", " ").strip()
    return f"{words} ({UNITS[unit]})" if unit else words


def _short(name):
    """Legend entry of a column within a plot whose axis already says what it is."""
    if name == "energy_mJ":
        return "total"
    m = re.fullmatch(r"E_(.+)_mJ", name)
    if m:
        return TERMS.get(m.group(1), m.group(1))
    m = re.fullmatch(r"force_(.+)_N", name)
    if m:
        return f"on {m.group(1)}"
    lab = column_label(name)
    return re.sub(r" \([^)]*\)$", "", lab)


def unwrap_deg(values):
    """Angles (deg) made continuous along the path: steps of more than 180 deg are taken the short way.

    The first angle is kept in (-180, 180] (-180 is read as +180, so moments that start
    antiparallel to x start on the same branch). NaNs are skipped and kept.
    """
    v = np.array(values, float)
    ok = np.isfinite(v)
    if ok.sum() == 0:
        return v
    w = v[ok]
    w[0] = -((-w[0] + 180.0) % 360.0 - 180.0)  # into (-180, 180]
    out = np.degrees(np.unwrap(np.radians(w)))
    out += w[0] - out[0]
    v[ok] = out
    return v


def _is_angle(name):
    return name == "angle_deg" or bool(re.fullmatch(r"(magnet\d+|rot_.+)_deg", name)) and "_abs_" not in name


def _float(s):
    try:
        return float(s)
    except (TypeError, ValueError):
        return np.nan


def _coerce(cols):
    """Columns mostly numbers with a few words (a load column's ``release`` row) as floats, words -> NaN."""
    out = dict(cols)
    for k, v in cols.items():
        if v.dtype == object:
            f = np.array([_float(s) for s in v])
            if np.isfinite(f).sum() >= max(2, len(f) // 2):
                out[k] = f
    return out


def _numeric(cols, key):
    v = cols.get(key)
    return v is not None and v.dtype != object and np.isfinite(v).any()


def _legend(ax, n, title=None):
    """Legend outside the axes, to the right; several compact columns when there are many entries."""
    if n <= 1:
        return None
    ncol = 1 if n <= 12 else int(np.ceil(n / 12))
    small = n > 6
    return ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, ncol=ncol,
                     fontsize=7 if small else 8, title=title, title_fontsize=7 if small else 8,
                     handlelength=1.2 if small else 2.0, columnspacing=0.8, frameon=False)


def _magnet_map(out, res):
    """{magnet index k of ``magnet<k>_deg``: its number (body index + 1)} and the number of bodies,
    from the folder's trajectory (None when it has none)."""
    from ..plot import magnet_numbers, read_frame

    traj = out / (res.get("files", {}).get("trajectory") or "trajectory.extxyz")
    if not traj.exists():
        return None, 0
    try:
        a = read_frame(traj, index=0)
    except Exception:  # an unreadable trajectory: number by column order
        return None, 0
    body = np.asarray(a.arrays.get("body", np.full(len(a), -1)), int)
    nums = magnet_numbers(body, a.arrays.get("dipole", np.zeros((len(a), 3))))
    return dict(enumerate(nums.tolist())), max(int(body.max(initial=-1)) + 1, int(nums.max(initial=0)))


def _series(cols, ys, mapping, nbodies):
    """[(column, values, legend label, style dict)] of the y columns of one plot."""
    from ..plot import body_colours

    per_body = [k for k in ys if re.fullmatch(r"rot_.+_deg", k) and "_abs_" not in k]
    mags = [k for k in ys if re.fullmatch(r"magnet\d+_deg", k)]
    numbers = {}
    for k in mags:
        i = int(k[len("magnet"):-len("_deg")])
        numbers[k] = (mapping or {}).get(i, i + 1)
    for j, k in enumerate(per_body):
        numbers[k] = j + 1
    n = max([nbodies] + list(numbers.values()) or [0])
    colours = body_colours(n) if n else []
    rot_unwrapped = {k: unwrap_deg(cols[k]) for k in per_body}
    out = []
    for k in ys:
        v = unwrap_deg(cols[k]) if _is_angle(k) else np.asarray(cols[k], float)
        style = {}
        if k in numbers:
            lab = str(numbers[k])
            style["color"] = colours[numbers[k] - 1]
        elif k in ("rot_mean_abs_deg", "rot_max_abs_deg") and rot_unwrapped:
            # recomputed from the unwrapped rotations: |rotation| beyond 180 deg is not folded back
            r = np.abs(np.array(list(rot_unwrapped.values())))
            v = r.mean(0) if k == "rot_mean_abs_deg" else r.max(0)
            lab = "mean |rotation|" if k == "rot_mean_abs_deg" else "max |rotation|"
            style.update(color="k", ls="--" if k == "rot_mean_abs_deg" else ":", lw=1.6)
        elif k == "energy_mJ":
            lab, style["color"] = "total", "k"
        else:
            lab = _short(k)
        out.append((k, v, lab, style))
    return out, bool(numbers)


def _ylabel(spec, ys):
    for pat in spec["y"]:
        if pat in Y_LABELS:
            return Y_LABELS[pat]
        break
    given = spec.get("ylabel")
    if given and "(" in given or given in ("strain",):
        return given
    return column_label(ys[0]) if len(ys) == 1 else (given or column_label(ys[0]))


def plot_spec(cols, spec, res, out=Path("."), mapping=None, nbodies=0):
    """The Figure of one plot spec (x column, y patterns, style) over the columns ``cols``; None if no data."""
    import matplotlib.pyplot as plt

    x = spec["x"]
    if not _numeric(cols, x):
        return None
    ys = [k for pat in spec["y"] for k in cols if fnmatch.fnmatch(k, pat) and _numeric(cols, k)]
    ys = list(dict.fromkeys(ys))
    if not ys:
        return None
    if ys == ["class"] or res.get("protocol") == "bisect":
        return _plot_bisect(cols, spec, res)
    xv = unwrap_deg(cols[x]) if _is_angle(x) else np.asarray(cols[x], float)
    series, magnets = _series(cols, ys, mapping, nbodies)
    scale_kpa = ys == ["stress_MPa"] and np.nanmax(np.abs(cols["stress_MPa"])) < 0.1
    fig, ax = plt.subplots(figsize=(5.2, 3.6))
    many = len(series) > 8
    for k, v, lab, style in series:
        if scale_kpa:
            v = v * 1e3
        style = {"ms": 3 if many else 4, "lw": 1.0 if many else 1.4, **style}
        fmt = () if "ls" in style else (spec.get("style", ".-"),)
        ax.plot(xv, v, *fmt, label=lab, **style)
    ax.set_xlabel(column_label(x))
    ax.set_ylabel("nominal stress (kPa)" if scale_kpa else _ylabel(spec, ys))
    if x in LOADS and np.nanmin(xv) >= 0:
        ax.set_xlim(left=0.0)  # the unloaded end of the axis is shown (a missing zero-load row stays visible)
    if np.nanmin(xv) > 0 and x in LOADS:
        ax.annotate(f"no {column_label(x).split(' (')[0]} = 0 row recorded", xy=(0.01, 0.02),
                    xycoords="axes fraction", fontsize=6, color="0.4")
    _legend(ax, len(series), title="magnet" if magnets else None)
    name = res.get("protocol", "")
    ax.set_title(f"{out.name}  ({name})" if name and name != out.name else out.name, fontsize=8)
    ax.grid(alpha=0.25, lw=0.5)
    return fig  # no tight_layout: savefig(bbox_inches='tight') makes room for the outside legend


def _verb_negation(verb):
    """'opens' -> 'does not open', 'straightens' -> 'does not straighten'."""
    if verb.endswith(("shes", "ches", "xes", "sses", "zes")):
        stem = verb[:-2]
    elif verb.endswith("s") and not verb.endswith("ss"):
        stem = verb[:-1]
    else:
        return f"not {verb}"
    return f"does not {stem}"


def class_names(cols, res):
    """{0: name, 1: name} of a bisection's classes: a text column that follows the class
    (e.g. ``state``), else the evaluating function's name (``opens`` / ``does not open``)."""
    cls = np.asarray(cols.get("class", []), float)
    if "class_names" in res:
        return {int(k): v for k, v in res["class_names"].items()}
    for k, v in cols.items():
        if v.dtype != object or k in ("solver",) or set(map(str, v)) <= {"True", "False", ""}:
            continue  # flags (converged) are not class names
        names = {}
        for c, s in zip(cls, v):
            names.setdefault(int(c), set()).add(str(s))
        if names and all(len(s) == 1 for s in names.values()) and \
                len({next(iter(s)) for s in names.values()}) == len(names):
            return {c: next(iter(s)) for c, s in names.items()}
    fn = str((res.get("evaluation") or {}).get("function") or "").split(".")[-1]
    if re.fullmatch(r"[a-z]+", fn or ""):
        return {1: fn, 0: _verb_negation(fn)}
    if fn:
        return {1: f"{fn}: true", 0: f"{fn}: false"}
    return {0: "class 0", 1: "class 1"}


def _plot_bisect(cols, spec, res):
    """Trials of a bisection: parameter (x) against trial number (y, first at the top), coloured by class."""
    import matplotlib.pyplot as plt

    x = spec["x"]
    xv = np.asarray(cols[x], float)
    cls = np.asarray(cols["class"], float).astype(int)
    trial = np.asarray(cols["trial"], float) if _numeric(cols, "trial") else np.arange(len(xv))
    names = class_names(cols, res)
    fig, ax = plt.subplots(figsize=(5.6, 3.6))
    ax.plot(xv, trial, "-", c="0.7", lw=0.8, zorder=1)
    for c, (colour, marker) in zip((0, 1), (("tab:blue", "o"), ("tab:orange", "s"))):
        sel = cls == c
        if sel.any():
            ax.scatter(xv[sel], trial[sel], c=colour, marker=marker, s=30, zorder=3, label=names.get(c, str(c)))
    crit = res.get("critical")
    if crit and len(crit) == 2 and res.get("status", "complete") == "complete":
        lo, hi = map(float, crit)
        stem, unit = _split_unit(x)
        u = f" {UNITS[unit]}" if unit else ""
        ax.axvspan(lo, hi, color="0.85", zorder=0)
        ax.axvline(0.5 * (lo + hi), c="k", ls="--", lw=0.8, zorder=2,
                   label=f"critical {stem.replace('_', ' ')}: {lo:g} - {hi:g}{u}")
    ax.invert_yaxis()
    ax.yaxis.get_major_locator().set_params(integer=True)
    ax.set_xlabel(column_label(x))
    ax.set_ylabel("trial")
    ax.set_title("bisection", fontsize=8)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, fontsize=8, frameon=False)
    ax.grid(alpha=0.25, lw=0.5)
    return fig  # no tight_layout: savefig(bbox_inches='tight') makes room for the outside legend


def plot_folder(out, figures=False):
    """Write the PNGs of ``out`` (a protocol's output folder); returns the paths written
    (``figures=True``: {path: open matplotlib Figure}, for inspection; close them after)."""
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
    mapping, nbodies = _magnet_map(out, res)
    written = {}
    for spec in specs:
        path = out / spec.get("csv", default_csv)
        if not path.exists():
            continue
        fig = plot_spec(_coerce(read_csv(path)), spec, res, out, mapping, nbodies)
        if fig is None:
            continue
        target = out / spec["file"]
        fig.savefig(target, dpi=130, bbox_inches="tight")
        if figures:
            written[target] = fig
        else:
            plt.close(fig)
            written[target] = None
    return written if figures else list(written)
