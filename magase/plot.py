"""Pictures of a model or a configuration: parts coloured, magnets as arrows, boundary marked.

``plot_model(model_or_atoms, path)`` writes a PNG (matplotlib, Agg backend).
From the shell: ``python -m magase.plot NAME_OR_FILE out.png`` where the input
is a structure name (see :data:`magase.structures.BUILDERS`), a saved model
(``.npz``) or an extxyz/traj frame (``--model`` gives its triangles; without
it a ``model.npz`` beside the frame is used, else the triangles are rebuilt
from the nodes, see :func:`triangulate`).

Magnets are numbered the same way in every picture and line plot
(:func:`magnet_numbers`): number = index of the magnet's rigid body + 1, and
each body has the same colour (:func:`body_colours`) in the model picture
and in the observables' line plots.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np


def body_colours(n):
    """``n`` distinct RGBA colours, one per rigid body (the same in pictures and line plots)."""
    import matplotlib

    if n <= 10:
        return [matplotlib.colormaps["tab10"](k) for k in range(n)]
    if n <= 20:
        cm = matplotlib.colormaps["tab20"]
        return [cm(2 * k if k < 10 else 2 * (k - 10) + 1) for k in range(n)]
    return [matplotlib.colormaps["viridis"](t) for t in np.linspace(0.0, 0.95, n)]


def magnet_numbers(body, dipole):
    """Number of every magnet (atoms with a moment, in atom order): its rigid body's index + 1.

    Magnets outside any rigid body are numbered after the bodies, in atom order.
    These are the numbers written on the model pictures and in the line plots' legends.
    """
    body = np.asarray(body, int)
    mags = np.flatnonzero(np.abs(np.asarray(dipole, float)).sum(1) > 0)
    nb = int(body.max(initial=-1)) + 1
    out, extra = [], nb
    for i in mags:
        if body[i] >= 0:
            out.append(int(body[i]) + 1)
        else:
            extra += 1
            out.append(extra)
    return np.array(out, int)


def _frame_dipole(atoms):
    """Per-atom moments of an Atoms, also when ASE's extxyz reader filed them under calc.results."""
    n = len(atoms)
    if "dipole" in atoms.arrays:
        return np.asarray(atoms.arrays["dipole"], float)
    res = getattr(atoms.calc, "results", None) or {}
    dip = res.get("dipole")
    if dip is not None and np.ndim(dip) == 2 and len(dip) == n:
        return np.asarray(dip, float)
    return np.zeros((n, 3))


def triangulate(pos, body, factor=2.0):
    """Triangles (M, 3) of a frame that carries no triangle list: Delaunay of the nodes, trimmed.

    A triangle is kept if it touches an elastic atom (body < 0), does not join
    two different rigid bodies nor lie inside one (centroid within the body's
    convex hull), and its longest edge is at most ``factor`` x
    the local node spacing: the larger of the median nearest-neighbour
    distance of all nodes and the largest nearest-neighbour distance among the
    triangle's elastic nodes (graded meshes). Holes, notches and gaps between
    parts wider than that are left open.
    """
    from matplotlib.tri import Triangulation
    from scipy.spatial import cKDTree

    pos = np.asarray(pos, float)[:, :2]
    body = np.asarray(body, int)
    if len(pos) < 3:
        return np.zeros((0, 3), int)
    tri = Triangulation(pos[:, 0], pos[:, 1]).triangles
    nn = cKDTree(pos).query(pos, k=2)[0][:, 1]
    b = body[tri]
    elastic = b < 0
    keep = elastic.any(1)
    rb = np.where(elastic, -1, b)
    two_bodies = (rb.max(1) >= 0) & (np.where(elastic, np.iinfo(int).max, b).min(1) != rb.max(1))
    keep &= ~two_bodies
    p = pos[tri]
    edges = np.linalg.norm(p - np.roll(p, 1, axis=1), axis=2).max(1)
    local = np.where(elastic, nn[tri], 0.0).max(1)
    keep &= edges <= factor * np.maximum(np.median(nn), local)
    # triangles inside a rigid body's outline are the body's own (drawn as its hull), not elastic
    from matplotlib.path import Path as MplPath
    cen = p.mean(1)
    for k in np.unique(body[body >= 0]):
        hull = _convex_hull(pos[body == k])
        if len(hull) >= 4:
            on_k = (b == k).any(1)
            inside = MplPath(hull).contains_points(cen, radius=-1e-9 * np.ptp(pos, axis=0).max())
            keep &= ~(on_k & inside)
    return tri[keep]


def _model_beside(path, n):
    """A saved model (model.npz) in the folder of ``path`` or its parent with ``n`` atoms, or None."""
    from .model import Model

    here = Path(path).resolve().parent
    for folder in (here, here.parent):
        f = folder / "model.npz"
        if f.exists():
            try:
                m = Model.load(f)
            except Exception:  # not a magase model: triangulate instead
                continue
            if m.n_atoms == n:
                return m
    return None


def _arrays(obj, model):
    """positions (N,2), dipoles (N,3), body, part, boundary, triangles, body names."""
    if hasattr(obj, "get_positions"):  # ase.Atoms: current configuration
        pos = obj.get_positions()[:, :2]
        arr = obj.arrays
        n = len(pos)
        dip = _frame_dipole(obj)
        body = np.asarray(arr.get("body", np.full(n, -1)), int)
        part = np.asarray(arr.get("part", np.zeros(n, int)), int)
        bnd = arr.get("boundary", np.zeros(n, bool)).astype(bool)
        if model is not None:
            tri, names = model.triangles, model.body_names
        else:
            tri, names = triangulate(pos, body), []
        return pos, dip, body, part, bnd, tri, names
    m = obj
    return m.positions, m.dipole, m.body, m.part, m.boundary, m.triangles, m.body_names


def plot_model(model_or_atoms, path=None, *, model=None, ax=None, title=None, arrow_scale=None,
               boundary=True, numbers=True, dpi=150):
    """Draw a :class:`magase.model.Model` (rest state) or an ``ase.Atoms`` built from one.

    Elastic triangles are filled light (one shade per elastic part), rigid
    bodies filled (their convex hull) in their own colour (:func:`body_colours`)
    and numbered (index + 1, ``numbers=True``: the numbers of the line plots),
    in-plane moments drawn as arrows and out-of-plane ones as dots (+z) or
    crosses (-z), boundary atoms as small black dots. ``model`` supplies the
    triangles when an Atoms is drawn; without it they are rebuilt from the
    nodes (:func:`triangulate`). ``arrow_scale``: arrow length (mm) of the
    largest moment (default: a fifteenth of the picture). Returns the
    matplotlib Figure; writes ``path`` (PNG) if given.
    """
    import matplotlib

    if ax is None:
        matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    pos, dip, body, part, bnd, tri, names = _arrays(model_or_atoms, model)
    if ax is None:
        ext = np.ptp(pos, axis=0) + 1e-9
        aspect = float(np.clip(ext[1] / ext[0], 0.25, 4.0))
        fig, ax = plt.subplots(figsize=(8 if aspect <= 1 else 8 / aspect, 8 * aspect if aspect <= 1 else 8))
    else:
        fig = ax.figure
    nb = int(body.max(initial=-1)) + 1
    bcol = body_colours(nb)
    shades = ["#b8c9dc", "#d9c7a7", "#bfd8bf", "#d8bfd8", "#c9c9c9", "#e0d0a0"]
    if tri is not None and len(tri):
        el = tri[(body[tri] < 0).any(1)]  # triangles touching elastic atoms
        tpart = part[el].min(1)  # the elastic part (rigid parts come after the elastic ones)
        uparts = np.unique(tpart)
        colours = {p: shades[k % len(shades)] for k, p in enumerate(uparts)}
        ax.add_collection(PolyCollection(pos[el], facecolors=[colours[p] for p in tpart],
                                         edgecolors="0.45", linewidths=0.1))
    else:
        ax.scatter(*pos[body < 0].T, s=1, c="tab:blue")
    size = np.ptp(pos, axis=0).max()
    for k in range(nb):
        pts = pos[body == k]
        if not len(pts):
            continue
        hull = _convex_hull(pts)
        ax.fill(*hull.T, color=bcol[k], alpha=0.85, lw=0.4, ec="k", zorder=2)
    mags = np.flatnonzero(np.abs(dip).sum(1) > 0)
    if boundary and bnd.any():
        ax.scatter(*pos[bnd].T, s=0.6, c="k", lw=0, zorder=3)
    if len(mags):
        mmax = np.linalg.norm(dip[mags], axis=1).max()
        ext = [np.ptp(pos[body == k], axis=0).max() for k in range(nb) if (body == k).any()]
        default = min(size / 15, 1.1 * float(np.median(ext))) if ext else size / 15
        scale = (arrow_scale or default) / mmax
        inpl = np.hypot(dip[mags, 0], dip[mags, 1]) > 1e-3 * np.abs(dip[mags, 2])
        if inpl.any():
            i = mags[inpl]
            ax.quiver(pos[i, 0], pos[i, 1], dip[i, 0] * scale, dip[i, 1] * scale, angles="xy",
                      scale_units="xy", scale=1, color="crimson", width=0.005, zorder=4, pivot="middle")
        out = mags[~inpl]
        if len(out):
            up = dip[out, 2] > 0
            ax.scatter(*pos[out[up]].T, marker="o", s=30, facecolors="white", edgecolors="crimson", zorder=4)
            ax.scatter(*pos[out[up]].T, marker=".", s=20, c="crimson", zorder=5)
            ax.scatter(*pos[out[~up]].T, marker="x", s=30, c="crimson", zorder=5)
    if numbers:
        _number_magnets(ax, pos, dip, body, size)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    if title:
        ax.set_title(title)
    if path is not None:
        fig.savefig(os.fspath(path), dpi=dpi, bbox_inches="tight")
    return fig


def _number_magnets(ax, pos, dip, body, size):
    """Write every magnet's number (:func:`magnet_numbers`) beside its body, clear of the arrow."""
    mags = np.flatnonzero(np.abs(dip).sum(1) > 0)
    nums = magnet_numbers(body, dip)
    fs = 8 if len(mags) <= 20 else 6
    for i, n in zip(mags, nums):
        if body[i] >= 0:
            pts = pos[body == body[i]]
            c = pts.mean(0)
            corner = pts[np.argmax(pts[:, 1] - pts[:, 0])]  # top-left-most node of the body
            if np.ptp(pts, axis=0).max() < size / 12:  # a lattice's small magnet: number up-left, outside it
                r = np.linalg.norm(pts - c, axis=1).max()
                xy = c + 1.15 * r * np.array([-0.7071, 0.7071])
            else:
                xy = c + 0.6 * (corner - c)
        else:
            xy = pos[i] + size / 60
        ax.text(*xy, str(n), fontsize=fs, ha="center", va="center", zorder=6, fontweight="bold",
                bbox=dict(boxstyle="round,pad=0.12", fc="white", ec="none", alpha=0.8))


def _convex_hull(pts):
    """Monotone-chain convex hull of (n, 2) points (closed polygon)."""
    p = np.unique(np.round(pts, 12), axis=0)
    if len(p) < 3:
        return p
    p = p[np.lexsort((p[:, 1], p[:, 0]))]

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def half(points):  # runs over a body's skin atoms only, once per picture
        h = []
        for q in points:
            while len(h) >= 2 and cross(h[-2], h[-1], q) <= 0:
                h.pop()
            h.append(q)
        return h

    lower, upper = half(p), half(p[::-1])
    return np.array(lower[:-1] + upper[:-1] + [lower[0]])


def read_frame(path, index=-1):
    """One frame of an extxyz/traj file with its per-atom arrays (``dipole`` included) in ``atoms.arrays``."""
    if str(path).endswith((".xyz", ".extxyz")):
        from .protocols import read_trajectory
        return read_trajectory(path, index=index)
    from ase.io import read
    return read(path, index=index)


def main(argv=None):
    """``python -m magase.plot INPUT OUT.png [--model MODEL.npz] [--lc LC]``."""
    from .structures import BUILDERS

    ap = argparse.ArgumentParser(prog="magase-plot", description=__doc__.splitlines()[0])
    ap.add_argument("input", help=f"structure name ({', '.join(BUILDERS)}), model .npz, or extxyz/traj")
    ap.add_argument("output", help="PNG to write")
    ap.add_argument("--model", help="saved model (.npz) giving the triangles of an extxyz/traj frame")
    ap.add_argument("--lc", type=float, help="mesh size (mm) for a structure name")
    args = ap.parse_args(argv)
    from .model import Model

    model = Model.load(args.model) if args.model else None
    if args.input in BUILDERS:
        obj = BUILDERS[args.input](**({"lc": args.lc} if args.lc else {}))
    elif args.input.endswith(".npz"):
        obj = Model.load(args.input)
    else:
        obj = read_frame(args.input)
        if model is None:
            model = _model_beside(args.input, len(obj))
    plot_model(obj, args.output, model=model, title=os.path.basename(args.input))
    print(args.output)
    return 0


if __name__ == "__main__":
    sys.exit(main())
