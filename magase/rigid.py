"""Planar rigid bodies as flat arrays, with their numba kernels.

A body is a set of atoms with a fixed reference shape ``ref`` (local
coordinates about its mass-weighted centroid). Its pose is the centroid ``c``
and the angle ``theta`` of the best mass-weighted fit (2D Kabsch) of the
reference shape to the current positions:

    c = sum w x / W,   theta = atan2(sum w ref x b, sum w ref . b),  b = x - c

so the orientation of every magnet follows from positions alone and can
never be stale. At a rigid configuration d(theta)/dx_i = w_i z x b_i / I with
I = sum w |b|^2; a torque ``tau`` on the body is therefore exactly the force
set f_i = tau w_i (z x b_i) / I, which sums to zero and has moment ``tau``.

Used by :class:`magase.constraints.FixRigid` and by the calculator.
"""
from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def _centroid(pos, order, starts, w, k):
    """Total weight and mass-weighted centroid of body k."""
    W = 0.0
    cx = 0.0
    cy = 0.0
    for a in range(starts[k], starts[k + 1]):
        i = order[a]
        W += w[a]
        cx += w[a] * pos[i, 0]
        cy += w[a] * pos[i, 1]
    return W, cx / W, cy / W


@numba.njit(cache=True)
def _poses(pos, order, starts, ref, w):
    """Centroid (K, 2) and angle (K,) of each body from positions (N, 2)."""
    K = len(starts) - 1
    c = np.zeros((K, 2))
    th = np.zeros(K)
    for k in range(K):
        W, cx, cy = _centroid(pos, order, starts, w, k)
        S = 0.0
        C = 0.0
        for a in range(starts[k], starts[k + 1]):
            i = order[a]
            bx = pos[i, 0] - cx
            by = pos[i, 1] - cy
            S += w[a] * (ref[a, 0] * by - ref[a, 1] * bx)
            C += w[a] * (ref[a, 0] * bx + ref[a, 1] * by)
        c[k, 0] = cx
        c[k, 1] = cy
        th[k] = np.arctan2(S, C)
    return c, th


@numba.njit(cache=True)
def _increments(old, new, order, starts, w):
    """Rigid increment (dc (K, 2), dtheta (K,)) best matching a displacement field.

    The mass-weighted projection of d = new - old onto the rigid motions of
    each body about its centroid b = old - c: dc = sum w d / W and
    dtheta = sum w (b x d) / I. Applied as an exact rotation, this is the
    Verlet update of (c, theta) when d = dt v + dt^2 f / 2m with rigid v: no
    chord-versus-arc bias, which a best-fit angle (Kabsch) of the displaced
    points would put into every MD step.
    """
    K = len(starts) - 1
    dc = np.zeros((K, 2))
    dth = np.zeros(K)
    for k in range(K):
        W, cx, cy = _centroid(old, order, starts, w, k)
        dx = 0.0
        dy = 0.0
        S = 0.0
        I = 0.0
        for a in range(starts[k], starts[k + 1]):
            i = order[a]
            ux = new[i, 0] - old[i, 0]
            uy = new[i, 1] - old[i, 1]
            bx = old[i, 0] - cx
            by = old[i, 1] - cy
            dx += w[a] * ux
            dy += w[a] * uy
            S += w[a] * (bx * uy - by * ux)
            I += w[a] * (bx * bx + by * by)
        dc[k, 0] = dx / W
        dc[k, 1] = dy / W
        dth[k] = S / I if I > 0.0 else 0.0
    return dc, dth


@numba.njit(cache=True)
def _place(out, order, starts, ref, c, th):
    """Write the rigid positions c + R(theta) ref of every body into out (N, >=2)."""
    for k in range(len(starts) - 1):
        ct = np.cos(th[k])
        st = np.sin(th[k])
        for a in range(starts[k], starts[k + 1]):
            i = order[a]
            out[i, 0] = c[k, 0] + ct * ref[a, 0] - st * ref[a, 1]
            out[i, 1] = c[k, 1] + st * ref[a, 0] + ct * ref[a, 1]


@numba.njit(cache=True)
def _project(vec, pos, order, starts, w, tmask, tdir, rmask):
    """Mass-weighted projection of per-atom vectors (forces or momenta) onto rigid motion.

    Net F and moment tau of each body are reduced to the allowed motion
    (tmask: 0 none, 1 along tdir, 2 free; rmask: rotation allowed) and
    redistributed as w_i (F / W + tau / I z x b_i), the motion of a rigid body.
    """
    for k in range(len(starts) - 1):
        W, cx, cy = _centroid(pos, order, starts, w, k)
        Fx = 0.0
        Fy = 0.0
        tau = 0.0
        I = 0.0
        for a in range(starts[k], starts[k + 1]):
            i = order[a]
            bx = pos[i, 0] - cx
            by = pos[i, 1] - cy
            Fx += vec[i, 0]
            Fy += vec[i, 1]
            tau += bx * vec[i, 1] - by * vec[i, 0]
            I += w[a] * (bx * bx + by * by)
        if tmask[k] == 0:
            Fx = 0.0
            Fy = 0.0
        elif tmask[k] == 1:
            p = Fx * tdir[k, 0] + Fy * tdir[k, 1]
            Fx = p * tdir[k, 0]
            Fy = p * tdir[k, 1]
        if rmask[k] == 0 or I == 0.0:
            tau = 0.0
            I = 1.0
        for a in range(starts[k], starts[k + 1]):
            i = order[a]
            bx = pos[i, 0] - cx
            by = pos[i, 1] - cy
            vec[i, 0] = w[a] * (Fx / W - tau / I * by)
            vec[i, 1] = w[a] * (Fy / W + tau / I * bx)
            if vec.shape[1] > 2:
                vec[i, 2] = 0.0


@numba.njit(cache=True)
def _torque_forces(forces, torque_on_body, pos, order, starts, w):
    """Add f_i = tau w_i (z x b_i) / I for each body's torque (see module doc)."""
    for k in range(len(starts) - 1):
        tau = torque_on_body[k]
        if tau == 0.0:
            continue
        W, cx, cy = _centroid(pos, order, starts, w, k)
        I = 0.0
        for a in range(starts[k], starts[k + 1]):
            i = order[a]
            bx = pos[i, 0] - cx
            by = pos[i, 1] - cy
            I += w[a] * (bx * bx + by * by)
        for a in range(starts[k], starts[k + 1]):
            i = order[a]
            forces[i, 0] += -tau * w[a] * (pos[i, 1] - cy) / I
            forces[i, 1] += tau * w[a] * (pos[i, 0] - cx) / I


@numba.njit(cache=True)
def turn_moments(mu, order, body_of, th, synced, out, ang):
    """Every body atom's moment turned by (its body's angle - synced) into ``out``; ang = that angle.

    ``out`` must hold a copy of ``mu`` already (np.copyto is a memcpy; a 2D slice
    assignment here measured 7x slower), or be ``mu`` itself (each row is read before it is written);
    ``synced`` may be ``ang`` itself (turned in place from the angles last synced). Returns the indices
    of the atoms whose moment is nonzero (the magnets).
    """
    rows = np.empty(order.shape[0], np.int64)
    n = 0
    for a in range(order.shape[0]):
        i = order[a]
        t = th[body_of[a]]
        mx, my, mz = mu[i, 0], mu[i, 1], mu[i, 2]
        if mx != 0.0 or my != 0.0 or mz != 0.0:
            d = t - synced[i]  # read before ang[i] is written: synced may be ang itself
            c = np.cos(d)
            s = np.sin(d)
            out[i, 0] = c * mx - s * my
            out[i, 1] = s * mx + c * my
            rows[n] = i
            n += 1
        ang[i] = t
    return rows[:n]


@numba.njit(cache=True)
def rigid_increment(old, new, order, starts, ref, w, tmask, tdir, rmask):
    """Each body's rigid increment from ``old`` to ``new`` (reduced to its dof: tmask 0 none, 1 along
    tdir, 2 free; rmask 0 no rotation) applied exactly: the body rows of ``new`` placed rigidly (x, y).
    Returns True when a body turned (or its increment is not finite): then the moments must follow.
    FixRigid.adjust_positions and the fused MD step both move bodies by it."""
    c0, th0 = _poses(old, order, starts, ref, w)
    dc, dth = _increments(old, new, order, starts, w)
    turned = False
    for b in range(len(starts) - 1):
        if tmask[b] == 1:
            p = dc[b, 0] * tdir[b, 0] + dc[b, 1] * tdir[b, 1]
            dc[b, 0] = p * tdir[b, 0]
            dc[b, 1] = p * tdir[b, 1]
        elif tmask[b] == 0:
            dc[b, 0] = 0.0
            dc[b, 1] = 0.0
        if rmask[b] == 0:
            dth[b] = 0.0
        if dth[b] != 0.0:  # NaN too, as np.any
            turned = True
        c0[b, 0] += dc[b, 0]
        c0[b, 1] += dc[b, 1]
        th0[b] += dth[b]
    _place(new, order, starts, ref, c0, th0)
    return turned


@numba.njit(cache=True)
def _adjust_positions(old, new, order, starts, ref, w, tmask, tdir, rmask):
    """FixRigid.adjust_positions in one pass: :func:`rigid_increment`, the body rows given ``old``'s z.
    Returns True when a body turned: then the moments must follow (:func:`_sync_in_place`)."""
    turned = rigid_increment(old, new, order, starts, ref, w, tmask, tdir, rmask)
    for a in range(order.shape[0]):
        new[order[a], 2] = old[order[a], 2]
    return turned


@numba.njit(cache=True)
def _sync_in_place(mu, ang, positions, order, starts, ref, w, body_of):
    """RigidBodies.sync_moments without its copies: every body atom's moment turned by (its body's
    angle at ``positions`` - ang), in place, and ang set to that angle."""
    _, th = _poses(positions, order, starts, ref, w)
    turn_moments(mu, order, body_of, th, ang, mu, ang)


class RigidBodies:
    """Reference shapes of K planar rigid bodies.

    body: (N,) int, body index of each atom or -1; positions: (N, 2+) mm,
    the reference configuration; masses: (N,) g, the fit weights.
    """

    def __init__(self, body, positions, masses):
        body = np.asarray(body, dtype=np.int64)
        pos = np.ascontiguousarray(np.asarray(positions, float)[:, :2])
        masses = np.asarray(masses, float)
        self.n_atoms = len(body)
        self.n_bodies = int(body.max()) + 1 if len(body) and body.max() >= 0 else 0
        members = body >= 0
        self.order = np.flatnonzero(members)[np.argsort(body[members], kind="stable")]
        counts = np.bincount(body[members], minlength=self.n_bodies)
        self.starts = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self.w = np.ascontiguousarray(masses[self.order])
        if (self.w <= 0).any():
            bad = int(self.order[np.flatnonzero(self.w <= 0)[0]])
            raise ValueError(f"atom {bad} of a rigid body has mass {masses[bad]} g; masses must be > 0")
        if (counts == 0).any():
            raise ValueError(f"rigid body {int(np.flatnonzero(counts == 0)[0])} has no atoms")
        c, _ = _poses(pos, self.order, self.starts, np.zeros((len(self.order), 2)), self.w)
        kk = np.repeat(np.arange(self.n_bodies), counts)
        self.ref = np.ascontiguousarray(pos[self.order] - c[kk])
        self.body_of = kk  # body of each entry of order
        self.body = body

    def poses(self, positions):
        """(centroids (K, 2) mm, angles (K,) rad) of the bodies in ``positions``."""
        pos = np.asarray(positions, float)  # (N, 2) or (N, 3): the kernels read columns 0 and 1
        return _poses(pos, self.order, self.starts, self.ref, self.w)

    def increments(self, old, new):
        """(dc (K, 2), dtheta (K,)): the rigid motion closest to moving ``old`` to ``new``."""
        return _increments(np.asarray(old, float), np.asarray(new, float), self.order, self.starts, self.w)

    def place(self, out, centroids, angles):
        """Write rigid body positions for the given poses into ``out`` (N, 2 or 3)."""
        _place(out, self.order, self.starts, self.ref, np.ascontiguousarray(centroids, float),
               np.ascontiguousarray(angles, float))

    def project(self, vectors, positions, tmask, tdir, rmask):
        # the kernel reads columns 0 and 1: (N, 3) positions as they are (a copy of [:, :2] cost
        # more than the projection)
        pos = np.ascontiguousarray(positions, dtype=float)
        _project(vectors, pos, self.order, self.starts, self.w, tmask, tdir, rmask)

    def add_torque_forces(self, forces2d, torque_on_body, positions2d):
        _torque_forces(forces2d, np.ascontiguousarray(torque_on_body, float), positions2d,
                       self.order, self.starts, self.w)

    def adjust_positions(self, old, new, tmask, tdir, rmask):
        """In place: body rows of ``new`` (N, 3) moved rigidly by the increment from ``old`` (N, 3)
        reduced to each body's dof, with ``old``'s z; returns True when a body turned."""
        return _adjust_positions(old, new, self.order, self.starts, self.ref, self.w, tmask, tdir, rmask)

    def sync_moments(self, arrays, positions):
        """In place: ``arrays["dipole"]`` turned to the bodies' angles at ``positions`` and
        ``arrays["dipole_angle"]`` set to them -- the one law by which moments follow bodies (the
        calculator applies the same kernel to the moments it evaluates)."""
        mu = arrays.get("dipole")
        if mu is None or not self.n_bodies:
            return
        ang = arrays.get("dipole_angle")
        if ang is None:
            ang = arrays["dipole_angle"] = np.zeros(len(mu))
        if (type(mu) is np.ndarray and type(ang) is np.ndarray and mu.dtype == np.float64
                and ang.dtype == np.float64 and mu.shape == (self.n_atoms, 3) and ang.shape == (self.n_atoms,)
                and mu.flags.writeable and ang.flags.writeable):  # the common case: no copies
            _sync_in_place(mu, ang, np.asarray(positions, float), self.order, self.starts, self.ref, self.w,
                           self.body_of)
            return
        _, th = self.poses(positions)
        out, new = mu.copy(), ang.copy()
        turn_moments(np.ascontiguousarray(mu, float), self.order, self.body_of, th,
                     np.ascontiguousarray(ang, float), out, new)
        mu[...] = out
        ang[...] = new

    def body_torques(self, atom_torques):
        """Sum per-atom dipole torques (N,) into per-body torques (K,)."""
        return np.bincount(self.body_of, weights=atom_torques[self.order], minlength=self.n_bodies)

    def atom_angles(self, angles):
        """Angle of each atom's body (N,), 0 for atoms in no body."""
        out = np.zeros(self.n_atoms)
        out[self.order] = np.asarray(angles)[self.body_of]
        return out

    def subset(self, keep):
        """Bodies restricted to atoms ``keep`` (old indices, in new order)."""
        keep = np.asarray(keep)
        new = RigidBodies.__new__(RigidBodies)
        old_to_new = np.full(self.n_atoms, -1, np.int64)
        old_to_new[keep] = np.arange(len(keep))
        sel = old_to_new[self.order] >= 0
        kk_old = self.body_of[sel]
        alive, kk = np.unique(kk_old, return_inverse=True)
        new.n_atoms = len(keep)
        new.n_bodies = len(alive)
        order = old_to_new[self.order[sel]]
        srt = np.argsort(kk, kind="stable")
        new.order, new.body_of = order[srt], kk[srt]
        new.w = self.w[sel][srt]
        new.ref = self.ref[sel][srt]
        counts = np.bincount(new.body_of, minlength=new.n_bodies)
        new.starts = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        new.body = np.full(len(keep), -1, np.int64)
        new.body[new.order] = new.body_of
        # re-centre: the kept atoms' centroid is the new reference origin
        c = np.zeros((new.n_bodies, 2))
        np.add.at(c, new.body_of, new.w[:, None] * new.ref)
        c /= np.bincount(new.body_of, weights=new.w)[:, None]
        new.ref = np.ascontiguousarray(new.ref - c[new.body_of])
        return new, alive
