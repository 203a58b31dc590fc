"""Small numba helpers for the calculator's per-call bookkeeping.

numpy's strided copies and ``array_equal`` allocate temporaries; for 1e4-1e5
atoms they cost more than the spring kernel itself.
"""
import numba
import numpy as np


@numba.njit(cache=True)
def copy_xy(pos, out):
    """out[:, :2] = pos[:, :2] for (N, 3) positions."""
    for i in range(pos.shape[0]):
        out[i, 0] = pos[i, 0]
        out[i, 1] = pos[i, 1]


@numba.njit(cache=True)
def _equal(a, b):
    for i in range(a.shape[0]):
        if a[i] != b[i]:
            return False
    return True


def same_array(a, b):
    """Exact equality of two arrays of the same dtype (NaN != NaN, as a cache should)."""
    if a is None or b is None:
        return a is b
    if a.shape != b.shape or a.dtype != b.dtype:
        return False
    return _equal(np.ascontiguousarray(a).reshape(-1), np.ascontiguousarray(b).reshape(-1))


@numba.njit(cache=True)
def first_loose_dipole(mu, body):
    """Index of the first atom with a nonzero moment outside every rigid body, or -1."""
    for i in range(mu.shape[0]):
        if body[i] < 0 and (mu[i, 0] != 0.0 or mu[i, 1] != 0.0 or mu[i, 2] != 0.0):
            return i
    return -1


@numba.njit(cache=True)
def moment_rows(mu, members):
    """The members (body atoms) whose moment is nonzero."""
    out = np.empty(members.shape[0], np.int64)
    n = 0
    for a in range(members.shape[0]):
        i = members[a]
        if mu[i, 0] != 0.0 or mu[i, 1] != 0.0 or mu[i, 2] != 0.0:
            out[n] = i
            n += 1
    return out[:n]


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
