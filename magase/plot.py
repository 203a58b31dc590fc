"""Pictures of a model or a configuration: parts coloured, magnets as arrows, boundary marked.

``plot_model(model_or_atoms, path)`` writes a PNG (matplotlib, Agg backend).
From the shell: ``python -m magase.plot NAME_OR_FILE out.png`` where the input
is a structure name (see :data:`magase.structures.BUILDERS`), a saved model
(``.npz``) or an extxyz/traj frame (``--model`` gives its triangles).
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np


def _arrays(obj, model):
    """positions (N,2), dipoles (N,3), body, part, boundary, triangles, body names."""
    if hasattr(obj, "get_positions"):  # ase.Atoms: current configuration
        pos = obj.get_positions()[:, :2]
        arr = obj.arrays
        n = len(pos)
        dip = arr.get("dipole", np.zeros((n, 3)))
        body = arr.get("body", np.full(n, -1))
        part = arr.get("part", np.zeros(n, int))
        bnd = arr.get("boundary", np.zeros(n, bool)).astype(bool)
        tri = model.triangles if model is not None else None
        names = model.body_names if model is not None else []
        return pos, dip, body, part, bnd, tri, names
    m = obj
    return m.positions, m.dipole, m.body, m.part, m.boundary, m.triangles, m.body_names


def plot_model(model_or_atoms, path=None, *, model=None, ax=None, title=None, arrow_scale=None,
               boundary=True, dpi=150):
    """Draw a :class:`magase.model.Model` (rest state) or an ``ase.Atoms`` built from one.

    Elastic triangles are coloured by part, rigid bodies filled (their convex
    hull) in their own colour, in-plane moments drawn as arrows and
    out-of-plane ones as dots (+z) or crosses (-z), boundary atoms as small
    black dots. ``model`` supplies the triangles when an Atoms is drawn.
    ``arrow_scale``: arrow length (mm) of the largest moment (default: a
    twentieth of the picture). Returns the matplotlib Figure; writes ``path``
    (PNG) if given.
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
    cmap = plt.get_cmap("tab20")
    if tri is not None and len(tri):
        el = tri[(body[tri] < 0).any(1)]  # triangles touching elastic atoms
        tpart = part[el].max(1)
        uparts = np.unique(tpart)
        colours = {p: cmap((2 * k + 1) % 20) for k, p in enumerate(uparts)}
        ax.add_collection(PolyCollection(pos[el], facecolors=[colours[p] for p in tpart],
                                         edgecolors="0.35", linewidths=0.1))
    else:
        ax.scatter(*pos[body < 0].T, s=1, c="tab:blue")
    for k in range(int(body.max(initial=-1)) + 1):
        pts = pos[body == k]
        hull = _convex_hull(pts)
        ax.fill(*hull.T, color=cmap((2 * k) % 20), alpha=0.85, lw=0.4, ec="k")
    if boundary and bnd.any():
        ax.scatter(*pos[bnd].T, s=0.6, c="k", lw=0, zorder=3)
    mags = np.flatnonzero(np.abs(dip).sum(1) > 0)
    if len(mags):
        size = np.ptp(pos, axis=0).max()
        mmax = np.linalg.norm(dip[mags], axis=1).max()
        scale = (arrow_scale or size / 20) / mmax
        inpl = np.hypot(dip[mags, 0], dip[mags, 1]) > 1e-3 * np.abs(dip[mags, 2])
        if inpl.any():
            i = mags[inpl]
            ax.quiver(pos[i, 0], pos[i, 1], dip[i, 0] * scale, dip[i, 1] * scale, angles="xy",
                      scale_units="xy", scale=1, color="crimson", width=0.004, zorder=4, pivot="middle")
        out = mags[~inpl]
        if len(out):
            up = dip[out, 2] > 0
            ax.scatter(*pos[out[up]].T, marker="o", s=30, facecolors="white", edgecolors="crimson", zorder=4)
            ax.scatter(*pos[out[up]].T, marker=".", s=20, c="crimson", zorder=5)
            ax.scatter(*pos[out[~up]].T, marker="x", s=30, c="crimson", zorder=5)
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    if title:
        ax.set_title(title)
    if path is not None:
        fig.savefig(os.fspath(path), dpi=dpi, bbox_inches="tight")
    return fig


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
        from ase.io import read
        obj = read(args.input, index=-1)
    plot_model(obj, args.output, model=model, title=os.path.basename(args.input))
    print(args.output)
    return 0


if __name__ == "__main__":
    sys.exit(main())
