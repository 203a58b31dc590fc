"""Small helpers for the calculator's per-call bookkeeping.

For 1e4-1e5 atoms numpy's strided copies and fancy indexing cost more than
the spring kernel itself; these do each job in one pass.
"""
import numba
import numpy as np

from ..rigid import _poses, _torque_forces, turn_moments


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




# ---------------------------------------------------------------- the calculator's snapshot
# The cache compares exactly what a result depends on: every position; for atoms in a body their
# moment and the angle it is synced to; for atoms in no body, that their moment is zero (else the
# calculation must refuse it). Angles of atoms in no body are never read, so they are not compared,
# and the snapshot keeps moments and angles of body rows only.

@numba.njit(cache=True)
def _loose(dip, body):
    """First atom in no body with a nonzero moment, or -1 (a branch-free pass, then the search)."""
    d = dip.reshape(-1)
    any_loose = False
    for i in range(body.shape[0]):
        any_loose |= (body[i] < 0) & ((d[3 * i] != 0.0) | (d[3 * i + 1] != 0.0) | (d[3 * i + 2] != 0.0))
    if not any_loose:
        return -1
    for i in range(body.shape[0]):
        if body[i] < 0 and (dip[i, 0] != 0.0 or dip[i, 1] != 0.0 or dip[i, 2] != 0.0):
            return i
    return -1


@numba.njit(cache=True)
def same_state(pos, snap_pos, dip, snap_dip, ang, snap_ang, order, body):
    """True when ``pos`` equals ``snap_pos`` exactly (NaN never does) and the moments are unchanged:
    rows ``order`` (atoms in bodies) of dip and ang equal the snapshot's, the rest of dip is zero.
    Exits at the first difference: after a move that is the first position."""
    p = pos.reshape(-1)
    q = snap_pos.reshape(-1)
    m = p.size
    for s in range(0, m, 256):  # blocks: the inner loop has no exit, so it vectorizes (256: 0.6x
        d = False               # the time of blocks of 32 at 45k entries, as fast as no exit at all)
        for t in range(s, min(s + 256, m)):
            d |= p[t] != q[t]
        if d:
            return False
    for a in range(order.shape[0]):
        i = order[a]
        if (dip[i, 0] != snap_dip[i, 0] or dip[i, 1] != snap_dip[i, 1] or dip[i, 2] != snap_dip[i, 2]
                or ang[i] != snap_ang[i]):
            return False
    return _loose(dip, body) < 0


@numba.njit(cache=True)
def take_state(pos, pos2, snap_pos, dip, snap_dip, ang, snap_ang, order, body, f2, tau):
    """pos2 = pos[:, :2]; the snapshot takes pos and rows ``order`` of dip and ang; the force (N, 2)
    and torque (N,) accumulators f2 and tau are zeroed. Returns (first atom with a non-finite
    position, first atom in no body with a nonzero moment), -1 for none."""
    bad = -1
    for i in range(pos.shape[0]):
        x = pos[i, 0]
        y = pos[i, 1]
        z = pos[i, 2]
        pos2[i, 0] = x
        pos2[i, 1] = y
        f2[i, 0] = 0.0
        f2[i, 1] = 0.0
        tau[i] = 0.0
        snap_pos[i, 0] = x
        snap_pos[i, 1] = y
        snap_pos[i, 2] = z
        if bad < 0 and not (np.isfinite(x) and np.isfinite(y) and np.isfinite(z)):
            bad = i
    for a in range(order.shape[0]):
        i = order[a]
        snap_dip[i, 0] = dip[i, 0]
        snap_dip[i, 1] = dip[i, 1]
        snap_dip[i, 2] = dip[i, 2]
        snap_ang[i] = ang[i]
    return bad, _loose(dip, body)


@numba.njit(cache=True)
def write_back(dip, ang, snap_dip, snap_ang, mu, mu_ang, magnets, order):
    """The moments turned with their bodies back into the atoms' arrays and the snapshot."""
    for a in range(magnets.shape[0]):
        i = magnets[a]
        for c in range(3):
            dip[i, c] = mu[i, c]
            snap_dip[i, c] = mu[i, c]
    for a in range(order.shape[0]):
        i = order[a]
        ang[i] = mu_ang[i]
        snap_ang[i] = mu_ang[i]


@numba.njit(cache=True)
def body_torques(tau, order, body_of, n_bodies):
    """Per-body sum of the atoms' dipole torques (N,) -> (K,)."""
    out = np.zeros(n_bodies)
    for a in range(order.shape[0]):
        out[body_of[a]] += tau[order[a]]
    return out


@numba.njit(cache=True)
def turned_moments(dip, order, body_of, th, ang, mu, mu_ang):
    """mu (N, 3) = the moments dip turned with their bodies (angles th, synced at ang), mu_ang = the
    body angle of each body row; rows outside bodies are left as they are (zero: the caller keeps
    them so). Returns the magnets (body rows with a nonzero moment)."""
    for a in range(order.shape[0]):
        i = order[a]
        mu[i, 0] = 0.0
        mu[i, 1] = 0.0
        mu[i, 2] = dip[i, 2]  # turn_moments turns x and y; z is the copy's
    return turn_moments(dip, order, body_of, th, ang, mu, mu_ang)


@numba.njit(cache=True)
def moments_at(pos, dip, order, starts, ref, w, body_of, ang, mu, mu_ang):
    """turned_moments with the bodies' angles fitted at ``pos`` (RigidBodies.poses) in the same call."""
    _, th = _poses(pos, order, starts, ref, w)
    return turned_moments(dip, order, body_of, th, ang, mu, mu_ang)


@numba.njit(cache=True)
def finish(f2, tau, pos, order, starts, w, body_of, n_bodies, magnets, forces, torques):
    """The end of an evaluation in one call: per-body dipole torques (K,) turned into their force
    sets on f2 (RigidBodies.add_torque_forces), forces (N, 3) = f2 with z = 0, torques (N, 3) = the
    magnets' z-torques (zero elsewhere). Returns (body torques, first row of f2 not finite or -1)."""
    tau_body = body_torques(tau, order, body_of, n_bodies)
    _torque_forces(f2, tau_body, pos, order, starts, w)
    bad = to_xyz(f2, forces)
    for i in range(torques.shape[0]):
        torques[i, 0] = 0.0
        torques[i, 1] = 0.0
        torques[i, 2] = 0.0
    for a in range(magnets.shape[0]):
        torques[magnets[a], 2] = tau[magnets[a]]
    return tau_body, bad
