"""An independent reference for the force between two magnets: the Maxwell stress on the mid-plane.

The force on the magnet at x > L/2 is the stress of the total field (both
magnets, magpylib's closed forms) integrated over the plane x = L/2 that
separates them, F = -int T . e_x dA with T = (B B - B^2 I / 2) / mu0 (the
paper's "mst"). It shares only magpylib's field with the exact (q-B) model,
not its quadrature nor its charges: a check of the charge model itself.

The plane is integrated with composite Gauss-Legendre panels graded towards
the magnets' nearest points (y = 0, and z = +-h/2 where a cylinder's edge is)
plus a mapped tail to infinity; the field's stress decays as 1/rho^6.
"""
from __future__ import annotations

import numpy as np

from ..units import MU0
from .fields import field_in_frame


def _panels(breaks, n):
    x, w = np.polynomial.legendre.leggauss(n)
    xs, ws = [], []
    for lo, hi in zip(breaks[:-1], breaks[1:]):
        xs.append(0.5 * (hi - lo) * x + 0.5 * (hi + lo))
        ws.append(0.5 * (hi - lo) * w)
    # tail [b, inf): y = b / (1 - t), t in [0, 1)
    b = breaks[-1]
    t = 0.5 * x + 0.5
    xs.append(b / (1.0 - t))
    ws.append(0.5 * w * b / (1.0 - t) ** 2)
    return np.concatenate(xs), np.concatenate(ws)


def _breaks(scale, edge=None, fine=0.02):
    pts = {0.0}
    s = fine * scale
    while s < 20 * scale:
        pts.add(s)
        s *= 2.0
    if edge is not None:
        for k in (-1, 1):
            e = fine * scale
            while e < edge:
                pts.add(max(edge + k * e, 0.0))
                e *= 2.0
        pts.add(edge)
    return np.array(sorted(pts))


def mst_force(shape, M, L, n=12, fine=0.02):
    """x-force (N) on the magnet at (L, 0) from the one at the origin, both ``shape`` with magnetization
    M (3,) A m^2/mm^3 in their frames (frame angle 0), by the Maxwell stress on the plane x = L / 2.

    Uses the mirror symmetries y -> -y and z -> -z of this setup (moments along or across x, or along z).
    n: Gauss points per panel; fine: the smallest panel as a fraction of the gap.
    """
    gap = L - 2.0 * shape.reach if shape.kind == "cylinder" else L - shape.a
    scale = max(gap, 1e-3 * L)
    y, wy = _panels(_breaks(scale, None, fine) * 1.0 + 0.0, n)
    z, wz = _panels(_breaks(scale, shape.h / 2.0, fine), n)
    Y, Z = np.meshgrid(y, z, indexing="ij")
    W = 4.0 * np.outer(wy, wz)
    pts = np.stack([np.full(Y.size, L / 2.0), Y.ravel(), Z.ravel()], 1)
    B = field_in_frame(shape, M, pts) + field_in_frame(shape, M, pts - np.array([L, 0.0, 0.0]))
    Txx = (B[:, 0] ** 2 - 0.5 * (B ** 2).sum(1)) / MU0
    return -float(W.ravel() @ Txx)
