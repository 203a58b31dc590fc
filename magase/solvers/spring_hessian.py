"""The springs' part of the reduced Hessian, T^T H_springs T, straight into a fixed CSC pattern.

The generic path (:func:`magase.solvers.hessian.atom_hessian`) sums COO triplets
into a (2N, 2N) matrix and multiplies by the tangent T on both sides: four sparse
conversions and two products per Newton step, 0.11 s at the S4 chain's published
mesh (90k bonds), more than CHOLMOD's factorization of the result. The bonds
never change and T's pattern changes only with the coordinates, so the
pattern of T^T H_springs T is fixed: a *plan* (for every bond, block entry and
pair of T entries, the slot of the CSC data it adds to) is made once per
(bonds, T pattern) and kept; each step a numba kernel computes the bond blocks
2k [u u^T + (1 - r0/r)(I - u u^T)] (the same as :meth:`Springs.hessian
<magase.calculators.springs.Springs.hessian>`) and adds them through T into the
data. The result is symmetrized through the pattern's transpose permutation,
so it is exactly symmetric, as the generic path's 0.5 (H + H^T).
"""
from __future__ import annotations

import numba
import numpy as np
import scipy.sparse as sp


@numba.njit(cache=True)
def _blocks(pos, bi, bj, k, r0):
    """(B, 3) the bond blocks' Kxx, Kxy, Kyy (N/mm) of U = k (r - r0)^2."""
    out = np.empty((bi.shape[0], 3))
    for b in range(bi.shape[0]):
        dx = pos[bi[b], 0] - pos[bj[b], 0]
        dy = pos[bi[b], 1] - pos[bj[b], 1]
        r = max(np.sqrt(dx * dx + dy * dy), 1e-300)
        ux, uy = dx / r, dy / r
        a = 2.0 * k[b]  # d2U/dr2
        g = 2.0 * k[b] * (r - r0[b]) / r  # dU/dr / r
        out[b, 0] = a * ux * ux + g * (1.0 - ux * ux)
        out[b, 1] = (a - g) * ux * uy
        out[b, 2] = a * uy * uy + g * (1.0 - uy * uy)
    return out


@numba.njit(cache=True)
def _walk(bi, bj, Tp, Tj, Tx, K, slots, out, count):
    """Every bond's 4 blocks x 4 entries x (T entries of the row) x (T entries of the column), in one
    fixed order (:func:`_keys`' too). count: only return how many terms there are (K, slots, out
    unused); else add each term, K entry x T entry x T entry, into out[slots[term]]."""
    c = 0
    for b in range(bi.shape[0]):
        for blk in range(4):
            if blk == 0:
                A, C, s = bi[b], bi[b], 1.0
            elif blk == 1:
                A, C, s = bj[b], bj[b], 1.0
            elif blk == 2:
                A, C, s = bi[b], bj[b], -1.0
            else:
                A, C, s = bj[b], bi[b], -1.0
            for p in range(2):
                rr = 2 * A + p
                for q in range(2):
                    cc = 2 * C + q
                    if count:
                        c += (Tp[rr + 1] - Tp[rr]) * (Tp[cc + 1] - Tp[cc])
                        continue
                    kv = s * K[b, p + q]  # (0, 0) -> Kxx, (0, 1) and (1, 0) -> Kxy, (1, 1) -> Kyy
                    for e1 in range(Tp[rr], Tp[rr + 1]):
                        t1 = Tx[e1] * kv
                        for e2 in range(Tp[cc], Tp[cc + 1]):
                            out[slots[c]] += t1 * Tx[e2]
                            c += 1
    return c


@numba.njit(cache=True)
def _keys(bi, bj, Tp, Tj, n, m):
    """The CSC key (column * m + row) of every term of :func:`_walk`, in its order."""
    keys = np.empty(n, np.int64)
    c = 0
    for b in range(bi.shape[0]):
        for blk in range(4):
            if blk == 0:
                A, C = bi[b], bi[b]
            elif blk == 1:
                A, C = bj[b], bj[b]
            elif blk == 2:
                A, C = bi[b], bj[b]
            else:
                A, C = bj[b], bi[b]
            for p in range(2):
                rr = 2 * A + p
                for q in range(2):
                    cc = 2 * C + q
                    for e1 in range(Tp[rr], Tp[rr + 1]):
                        for e2 in range(Tp[cc], Tp[cc + 1]):
                            keys[c] = np.int64(Tj[e2]) * m + Tj[e1]
                            c += 1
    return keys


class Plan:
    """Where each term of T^T H_springs T goes in the CSC data, for one (bonds, T pattern)."""

    def __init__(self, bi, bj, T):
        m = T.shape[1]
        self.bi, self.bj = bi, bj
        self.Tp, self.Tj = T.indptr.copy(), T.indices.copy()
        dummy = np.zeros((0, 3))
        n = _walk(bi, bj, self.Tp, self.Tj, T.data, dummy, np.zeros(0, np.int64), np.zeros(0), True)
        keys = _keys(bi, bj, self.Tp, self.Tj, n, m)
        uniq, inv = np.unique(keys, return_inverse=True)
        self.slots = inv.astype(np.int64)
        col, row = uniq // m, uniq % m
        self.indptr = np.searchsorted(col, np.arange(m + 1)).astype(np.int32 if uniq.size < 2**31 else np.int64)
        self.indices = row.astype(self.indptr.dtype)
        self.nnz, self.m = uniq.size, m
        # the transpose's slot of each slot: (row, col) -> (col, row), present as the pattern is symmetric
        tkey = row * m + col
        self.transpose = np.searchsorted(uniq, tkey)
        if not np.array_equal(uniq[self.transpose], tkey):
            raise AssertionError("spring Hessian pattern is not symmetric")

    def matches(self, bi, bj, T):
        return (T.shape[1] == self.m and self.Tp.shape == T.indptr.shape and self.Tj.shape == T.indices.shape
                and (bi is self.bi or np.array_equal(bi, self.bi)) and (bj is self.bj or np.array_equal(bj, self.bj))
                and np.array_equal(self.Tp, T.indptr) and np.array_equal(self.Tj, T.indices))

    def assemble(self, pos, k, r0, T):
        K = _blocks(pos, self.bi, self.bj, k, r0)
        data = np.zeros(self.nnz)
        _walk(self.bi, self.bj, self.Tp, self.Tj, T.data, K, self.slots, data, False)
        data = 0.5 * (data + data[self.transpose])
        return sp.csc_matrix((data, self.indices, self.indptr), shape=(self.m, self.m))


_PLANS = []  # the last few plans (a relaxation makes new Coordinates; the pattern is the same)


def is_springs(term):
    """A term whose Hessian this module computes: :class:`~magase.calculators.springs.Springs` itself
    (a subclass that computes another energy or Hessian keeps the generic path)."""
    from ..calculators.springs import Springs
    cls = type(term)
    return isinstance(term, Springs) and cls.compute is Springs.compute and cls.hessian is Springs.hessian


def reduced_springs(term, pos, T):
    """T^T H_springs T (m, m) CSC, exactly symmetric, for the Springs ``term`` at positions ``pos`` (N, 2)."""
    T = T.tocsr()
    if not T.has_sorted_indices:
        T = T.sorted_indices()
    bi, bj = np.asarray(term.bi, np.int64), np.asarray(term.bj, np.int64)
    for plan in _PLANS:
        if plan.matches(bi, bj, T):
            break
    else:
        plan = Plan(bi, bj, T)
        _PLANS.insert(0, plan)
        del _PLANS[2:]
    return plan.assemble(np.ascontiguousarray(pos, float), np.asarray(term.k, float), np.asarray(term.r0, float), T)
