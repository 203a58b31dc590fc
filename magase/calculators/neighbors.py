"""Neighbour search for contact: a numba cell list feeding a Verlet list with a skin.

Contact acts between *M* boundary nodes (disks of radius ``rad``) chosen out of
the model's N atoms by ``idx``. A pair (a, b) of those nodes is a candidate
when it may ever touch (its two node sets are allowed to, it is not inside one
rigid body, it is not an excluded bonded / same-triangle pair) and its centres
are closer than ``rad[a] + rad[b] + skin``. The list stays valid while every
node has moved less than ``skin / 2`` since it was built: then no pair outside
it can have come into contact. :class:`VerletList` checks that on each call and
rebuilds by itself.

All kernels work on *local* node numbers 0..M-1 (``idx`` maps them to atoms),
so the pair list can be used directly on per-node arrays (radius, set, mass).
Pairs come out with a < b.
"""
from __future__ import annotations

import numba
import numpy as np

from ..errors import NonFiniteError, ParameterError


@numba.njit(cache=True)
def _pair_ok(a, b, setid, allow, body, excl):
    """May nodes a < b ever interact? (set pair allowed, not one body, not excluded)."""
    if not allow[setid[a], setid[b]]:
        return False
    if body[a] >= 0 and body[a] == body[b]:
        return False
    if excl.size > 0:
        key = a * np.int64(setid.size) + b
        k = np.searchsorted(excl, key)
        if k < excl.size and excl[k] == key:
            return False
    return True


@numba.njit(cache=True)
def cell_list_pairs(pos, idx, rad, setid, allow, body, excl, skin):
    """Candidate pairs (P, 2) int64 by a cell list, in O(M) for bounded density.

    pos (N, 2) mm; idx (M,) atom of each node; rad (M,) mm; setid (M,) int;
    allow (S, S) bool; body (M,) int (-1 elastic); excl sorted int64 keys
    a * M + b (a < b) of excluded pairs; skin mm. A pair is kept when
    _pair_ok and |x_a - x_b| < rad_a + rad_b + skin.
    """
    m = idx.size
    out = np.empty((max(16, 4 * m), 2), dtype=np.int64)
    if m < 2:
        return out[:0].copy()
    x = np.empty(m)
    y = np.empty(m)
    rmax = 0.0
    for a in range(m):
        x[a] = pos[idx[a], 0]
        y[a] = pos[idx[a], 1]
        rmax = max(rmax, rad[a])
    xmin, xmax, ymin, ymax = x.min(), x.max(), y.min(), y.max()
    # a cell is as wide as the longest possible interaction, so only the
    # 3 x 3 block around a node's cell can hold partners
    cell = 2.0 * rmax + skin
    nx = int((xmax - xmin) / cell) + 1
    ny = int((ymax - ymin) / cell) + 1
    # a sparse cloud (one node flown far away) must not allocate a huge grid
    if nx * ny > 4 * m + 64:
        grow = np.sqrt(nx * ny / (4.0 * m + 64.0)) + 1e-9
        cell *= grow
        nx = int((xmax - xmin) / cell) + 1
        ny = int((ymax - ymin) / cell) + 1
    ncell = nx * ny
    cx = np.empty(m, dtype=np.int64)
    cy = np.empty(m, dtype=np.int64)
    start = np.zeros(ncell + 1, dtype=np.int64)
    for a in range(m):
        cx[a] = min(int((x[a] - xmin) / cell), nx - 1)
        cy[a] = min(int((y[a] - ymin) / cell), ny - 1)
        start[cy[a] * nx + cx[a] + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(m, dtype=np.int64)
    for a in range(m):
        c = cy[a] * nx + cx[a]
        order[fill[c]] = a
        fill[c] += 1
    npair = 0
    for a in range(m):
        for jy in range(max(cy[a] - 1, 0), min(cy[a] + 2, ny)):
            for jx in range(max(cx[a] - 1, 0), min(cx[a] + 2, nx)):
                c = jy * nx + jx
                for q in range(start[c], start[c + 1]):
                    b = order[q]
                    if b <= a:
                        continue
                    cut = rad[a] + rad[b] + skin
                    dx = x[a] - x[b]
                    dy = y[a] - y[b]
                    if dx * dx + dy * dy >= cut * cut:
                        continue
                    if not _pair_ok(a, b, setid, allow, body, excl):
                        continue
                    if npair == out.shape[0]:
                        bigger = np.empty((2 * npair, 2), dtype=np.int64)
                        bigger[:npair] = out
                        out = bigger
                    out[npair, 0] = a
                    out[npair, 1] = b
                    npair += 1
    return out[:npair].copy()


@numba.njit(cache=True)
def brute_force_pairs(pos, idx, rad, setid, allow, body, excl, skin):
    """Same result as :func:`cell_list_pairs` by checking all M (M - 1) / 2 pairs (tests only)."""
    m = idx.size
    out = np.empty((m * (m - 1) // 2 + 1, 2), dtype=np.int64)
    npair = 0
    for a in range(m):
        for b in range(a + 1, m):
            cut = rad[a] + rad[b] + skin
            dx = pos[idx[a], 0] - pos[idx[b], 0]
            dy = pos[idx[a], 1] - pos[idx[b], 1]
            if dx * dx + dy * dy < cut * cut and _pair_ok(a, b, setid, allow, body, excl):
                out[npair, 0] = a
                out[npair, 1] = b
                npair += 1
    return out[:npair].copy()


@numba.njit(cache=True)
def moved_too_far(pos, idx, ref, limit):
    """True when a node moved more than ``limit`` from ``ref`` (M, 2), or a position is not finite."""
    lim2 = limit * limit
    for a in range(idx.size):
        dx = pos[idx[a], 0] - ref[a, 0]
        dy = pos[idx[a], 1] - ref[a, 1]
        # written as "not <=" so that a NaN also triggers a (checked) rebuild
        if not (dx * dx + dy * dy <= lim2):
            return True
    return False


def pair_keys(pairs, m):
    """Sorted int64 keys a * m + b (a < b) of an (K, 2) array of local pairs."""
    p = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    lo, hi = np.minimum(p[:, 0], p[:, 1]), np.maximum(p[:, 0], p[:, 1])
    keep = lo != hi
    return np.unique(lo[keep] * np.int64(m) + hi[keep])


class VerletList:
    """Candidate contact pairs with a skin, rebuilt when a node moved more than skin / 2.

    idx (M,) atoms taking part; radius (M,) mm; setid (M,) int in [0, S);
    allow (S, S) bool, which sets may touch; body (M,) int (-1 = elastic);
    excluded (K, 2) local pairs that never interact; skin (mm) > 0.
    ``update(positions)`` returns True when it rebuilt; ``pairs`` (P, 2) local.
    """

    def __init__(self, idx, radius, setid, allow, body, excluded=(), skin=0.1):
        self.idx = np.ascontiguousarray(idx, dtype=np.int64)
        m = self.idx.size
        self.radius = np.ascontiguousarray(radius, dtype=float)
        self.setid = np.ascontiguousarray(setid, dtype=np.int64)
        self.allow = np.ascontiguousarray(allow, dtype=np.bool_)
        self.body = np.ascontiguousarray(body, dtype=np.int64)
        if not (np.isfinite(skin) and skin > 0):
            raise ParameterError(f"neighbour skin: expected a finite length > 0 mm, got {skin!r}")
        self.skin = float(skin)
        self.excl = pair_keys(np.asarray(excluded, dtype=np.int64).reshape(-1, 2), m)
        self.pairs = np.empty((0, 2), dtype=np.int64)
        self._ref = None
        self.n_builds = 0

    def update(self, positions) -> bool:
        """Rebuild the list if needed for ``positions`` (N, 2); True when rebuilt."""
        if self._ref is not None and not moved_too_far(positions, self.idx, self._ref, 0.5 * self.skin):
            return False
        xy = positions[self.idx]
        bad = ~np.isfinite(xy).all(axis=1)
        if bad.any():
            atom = int(self.idx[np.argmax(bad)])
            raise NonFiniteError(f"contact: position of atom {atom} is not finite: {positions[atom]}")
        self.pairs = cell_list_pairs(positions, self.idx, self.radius, self.setid, self.allow,
                                     self.body, self.excl, self.skin)
        self._ref = np.ascontiguousarray(xy)
        self.n_builds += 1
        return True

    def invalidate(self):
        """Force a rebuild on the next update (e.g. after atoms were moved by hand)."""
        self._ref = None
