"""Small helpers for the calculator's per-call bookkeeping.

For 1e4-1e5 atoms numpy's strided copies and fancy indexing cost more than
the spring kernel itself; these do each job in one pass.
"""
import numba
import numpy as np


def same_array(a, b):
    """Exact equality of two arrays of the same dtype (NaN != NaN, as a cache should)."""
    if a is None or b is None:
        return a is b
    if a.shape != b.shape or a.dtype != b.dtype:
        return False
    return bool(np.array_equal(a, b))  # vectorized; a hand loop in numba measured 3x slower


@numba.njit(cache=True)
def first_loose_dipole(mu, body):
    """Index of the first atom with a nonzero moment outside every rigid body, or -1."""
    for i in range(mu.shape[0]):
        if body[i] < 0 and (mu[i, 0] != 0.0 or mu[i, 1] != 0.0 or mu[i, 2] != 0.0):
            return i
    return -1


@numba.njit(cache=True)
def to_xyz(f2, out):
    """out[:, :2] = f2, out[:, 2] = 0; returns the first row that is not finite, or -1."""
    bad = -1
    for i in range(f2.shape[0]):
        x = f2[i, 0]
        y = f2[i, 1]
        out[i, 0] = x
        out[i, 1] = y
        out[i, 2] = 0.0
        if bad < 0 and not (np.isfinite(x) and np.isfinite(y)):
            bad = i
    return bad


@numba.njit(cache=True)
def xy_checked(pos, out):
    """out = pos[:, :2]; returns the first row that is not finite, or -1 (one pass)."""
    bad = -1
    for i in range(pos.shape[0]):
        x = pos[i, 0]
        y = pos[i, 1]
        out[i, 0] = x
        out[i, 1] = y
        if bad < 0 and not (np.isfinite(x) and np.isfinite(y) and np.isfinite(pos[i, 2])):
            bad = i
    return bad


@numba.njit(cache=True)
def turn_moments(mu, order, body_of, th, synced, out, ang):
    """Every body atom's moment turned by (its body's angle - synced) into ``out``; ang = that angle.

    ``out`` must hold a copy of ``mu`` already (np.copyto is a memcpy; a 2D slice
    assignment here measured 7x slower). Returns the indices of the atoms whose
    moment is nonzero (the magnets).
    """
    rows = np.empty(order.shape[0], np.int64)
    n = 0
    for a in range(order.shape[0]):
        i = order[a]
        t = th[body_of[a]]
        ang[i] = t
        mx, my, mz = mu[i, 0], mu[i, 1], mu[i, 2]
        if mx != 0.0 or my != 0.0 or mz != 0.0:
            d = t - synced[i]
            c = np.cos(d)
            s = np.sin(d)
            out[i, 0] = c * mx - s * my
            out[i, 1] = s * mx + c * my
            rows[n] = i
            n += 1
    return rows[:n]
