"""A Verlet list for point dipoles with a cutoff: pairs within cutoff + skin, kept while no magnet
has moved more than skin / 2 since the list was built.

Then no pair outside the list can have come within the cutoff, so evaluating the listed pairs (and
skipping those beyond the cutoff, as the all-pairs kernel does) gives the all-pairs result. The
pairs are kept in the all-pairs loop's order (a < b, by a then b), so the sums run in the same order
and the result is bit for bit the all-pairs kernel's. :class:`~magase.calculators.Dipoles` uses it
from ``LIST_MIN`` magnets on (below that the all-pairs loop costs less than the bookkeeping).
"""
from __future__ import annotations

import numba
import numpy as np

from .dipoles import _pair

#: magnets from which Dipoles with a cutoff uses a Verlet list
LIST_MIN = 64


@numba.njit(cache=True)
def build_pairs(pos, idx, reach):
    """Local pairs (a, b), a < b, of magnets ``idx`` closer than ``reach`` (mm), sorted by a then b,
    found through a cell list of cells at least ``reach`` wide."""
    m = idx.shape[0]
    x = np.empty(m)
    y = np.empty(m)
    for a in range(m):
        x[a] = pos[idx[a], 0]
        y[a] = pos[idx[a], 1]
    out = np.empty((max(16, 8 * m), 2), np.int64)
    if m < 2:
        return out[:0].copy()
    x0, y0 = x.min(), y.min()
    L = reach
    nx = int((x.max() - x0) / L) + 1
    ny = int((y.max() - y0) / L) + 1
    while nx * ny > 4 * m + 16:  # sparse magnets over a large area: wider cells, still >= reach
        L *= 2.0
        nx = int((x.max() - x0) / L) + 1
        ny = int((y.max() - y0) / L) + 1
    cell = np.empty(m, np.int64)
    for a in range(m):
        cell[a] = int((x[a] - x0) / L) * ny + int((y[a] - y0) / L)
    order = np.argsort(cell, kind="mergesort")
    start = np.zeros(nx * ny + 1, np.int64)
    for a in range(m):
        start[cell[a] + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    r2 = reach * reach
    cand = np.empty(m, np.int64)
    n = 0
    for a in range(m):
        cx, cy = cell[a] // ny, cell[a] % ny
        k = 0
        for gx in range(max(cx - 1, 0), min(cx + 2, nx)):
            for gy in range(max(cy - 1, 0), min(cy + 2, ny)):
                c = gx * ny + gy
                for s in range(start[c], start[c + 1]):
                    b = order[s]
                    if b > a:
                        dx = x[a] - x[b]
                        dy = y[a] - y[b]
                        if dx * dx + dy * dy < r2:
                            cand[k] = b
                            k += 1
        cand[:k].sort()
        if n + k > out.shape[0]:
            grown = np.empty((2 * (n + k), 2), np.int64)
            grown[:n] = out[:n]
            out = grown
        for q in range(k):
            out[n, 0] = a
            out[n, 1] = cand[q]
            n += 1
    return out[:n].copy()


@numba.njit(cache=True)
def max_move(pos, idx, ref):
    """Largest distance (mm) a magnet has moved from ``ref`` (M, 2); inf if any is not finite."""
    d2 = 0.0
    for a in range(idx.shape[0]):
        dx = pos[idx[a], 0] - ref[a, 0]
        dy = pos[idx[a], 1] - ref[a, 1]
        r = dx * dx + dy * dy
        if not r <= d2:  # NaN too
            d2 = r if r == r else np.inf
    return np.sqrt(d2)


@numba.njit(cache=True)
def listed_energy_forces(pos, mu, idx, pairs, rc2, forces, torques, bad):
    """dipole_energy_forces_checked over the listed pairs only (same order, same arithmetic)."""
    e = 0.0
    for p in range(pairs.shape[0]):
        i = idx[pairs[p, 0]]
        j = idx[pairs[p, 1]]
        dx = pos[i, 0] - pos[j, 0]
        dy = pos[i, 1] - pos[j, 1]
        r2 = dx * dx + dy * dy
        if r2 == 0.0:
            if bad[0] < 0:
                bad[0] = i
                bad[1] = j
            continue
        if r2 > rc2:
            continue
        u, fx, fy, ti, tj, _, _ = _pair(dx, dy, r2, mu, i, j)
        e += u
        forces[i, 0] += fx
        forces[i, 1] += fy
        forces[j, 0] -= fx
        forces[j, 1] -= fy
        torques[i] += ti
        torques[j] += tj
    return e


class DipoleVerletList:
    """The list and what it was built for (magnet indices, their positions, cutoff, skin)."""

    def __init__(self, skin):
        self.skin = float(skin)
        self.idx = None
        self.builds = 0

    def pairs_for(self, pos, idx, cutoff):
        """The pairs for magnets ``idx`` at ``pos`` (rebuilt when anything they depend on changed), or
        None where a magnet's position is not finite (the caller takes all pairs, which reports it)."""
        if not np.isfinite(max_move(pos, idx, np.zeros((idx.shape[0], 2)))):
            return None
        if (self.idx is None or self.idx.shape != idx.shape or not np.array_equal(self.idx, idx)
                or self.cutoff != cutoff or not max_move(pos, idx, self.ref) < 0.5 * self.skin):
            self.idx = np.array(idx, np.int64)
            self.cutoff = cutoff
            self.ref = np.ascontiguousarray(pos[self.idx, :2], dtype=float)
            self.pairs = build_pairs(pos, self.idx, float(cutoff) + self.skin)
            self.builds += 1
        return self.pairs
