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


