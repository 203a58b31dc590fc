"""Sparse Hessian pieces shared by the terms: pair blocks of radial potentials, per-atom blocks.

A term with a closed-form Hessian returns COO triplets ``(rows, cols, vals)``
in the 2N planar coordinates (row 2 i + a is atom i, component a); the solvers
sum the triplets of every term (:mod:`magase.solvers.hessian`).
"""
from __future__ import annotations

import numpy as np

EMPTY = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))


def radial_blocks(d, r, dU, d2U):
    """2x2 blocks (P, 2, 2) of a radial potential U(r): d2U u u^T + dU / r (I - u u^T).

    d : (P, 2) separation vectors; r : (P,) > 0 their lengths; dU, d2U : (P,) dU/dr, d2U/dr2.
    """
    u = d / r[:, None]
    uu = u[:, :, None] * u[:, None, :]
    return d2U[:, None, None] * uu + (dU / r)[:, None, None] * (np.eye(2)[None] - uu)


def pair_triplets(i, j, K):
    """COO triplets of pair blocks K (P, 2, 2) between atoms i and j (+K on ii, jj; -K on ij, ji)."""
    rows, cols, vals = [], [], []
    for a, b, s in ((i, i, 1.0), (j, j, 1.0), (i, j, -1.0), (j, i, -1.0)):
        for p in range(2):
            for q in range(2):
                rows.append(2 * a + p)
                cols.append(2 * b + q)
                vals.append(s * K[:, p, q])
    if not rows or not len(i):
        return EMPTY
    return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)


def atom_triplets(idx, K):
    """COO triplets of per-atom blocks K (P, 2, 2) on atoms idx (a term against a fixed body)."""
    if not len(idx):
        return EMPTY
    rows, cols, vals = [], [], []
    for p in range(2):
        for q in range(2):
            rows.append(2 * idx + p)
            cols.append(2 * idx + q)
            vals.append(K[:, p, q])
    return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
