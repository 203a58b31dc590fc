"""numba kernels of the finite-magnet models: sets of sub-dipoles or charges carried by rigid magnets.

Every magnet a has its centre c_a (mm, in the plane), its frame angle beta_a
(given as cos, sin) and elements e in ``estart[a]:estart[a+1]`` at offsets
p_e (3D, mm, in the magnet's own frame). An element's world position is
x_e = c_a + R(beta_a) p_e (z unchanged). For each pair (a, b) of ``pairs``
the kernels add every element-element interaction; the force on magnet a is
the sum of its elements' forces (in-plane part: the model is planar), its
torque about z (N mm, about c_a) the sum of (x_e - c_a) x f_e plus, for
dipoles, m_e x B. That torque is -dU/dbeta_a for a rigid turn of the whole
magnet (elements and moments together), which is what a rigid body needs.

Energies in mJ with MU0_4PI = 1e5: dipoles U = c / r^3 [m.m' - 3 (m.r)(m'.r)]
(moments A m^2); charges U = c q q' / r (charges A m^2 / mm).
"""
from __future__ import annotations

import numba
import numpy as np

from ..units import MU0_4PI


@numba.njit(cache=True)
def world_elements(cpos, cs, estart, epos, out):
    """World positions (K, 3) of all elements (rotated by each magnet's angle, shifted to its centre)."""
    for a in range(cpos.shape[0]):
        c, s = cs[a, 0], cs[a, 1]
        for e in range(estart[a], estart[a + 1]):
            x, y = epos[e, 0], epos[e, 1]
            out[e, 0] = cpos[a, 0] + c * x - s * y
            out[e, 1] = cpos[a, 1] + s * x + c * y
            out[e, 2] = epos[e, 2]


@numba.njit(cache=True)
def dipole_set_pairs(cpos, cs, estart, epos, emom, pairs, forces, torques):
    """Energy (mJ) of sub-dipole sets over ``pairs``; adds forces (M, 2) N and torques (M,) N mm."""
    K = epos.shape[0]
    x = np.empty((K, 3))
    world_elements(cpos, cs, estart, epos, x)
    m = np.empty((K, 3))
    for a in range(cpos.shape[0]):
        c, s = cs[a, 0], cs[a, 1]
        for e in range(estart[a], estart[a + 1]):
            m[e, 0] = c * emom[e, 0] - s * emom[e, 1]
            m[e, 1] = s * emom[e, 0] + c * emom[e, 1]
            m[e, 2] = emom[e, 2]
    energy = 0.0
    for p in range(pairs.shape[0]):
        a, b = pairs[p, 0], pairs[p, 1]
        fax = fay = ta = tb = 0.0
        for k in range(estart[a], estart[a + 1]):
            for l in range(estart[b], estart[b + 1]):
                dx = x[k, 0] - x[l, 0]
                dy = x[k, 1] - x[l, 1]
                dz = x[k, 2] - x[l, 2]
                r2 = dx * dx + dy * dy + dz * dz
                r = np.sqrt(r2)
                ux, uy, uz = dx / r, dy / r, dz / r
                mk = m[k]
                ml = m[l]
                mm = mk[0] * ml[0] + mk[1] * ml[1] + mk[2] * ml[2]
                mku = mk[0] * ux + mk[1] * uy + mk[2] * uz
                mlu = ml[0] * ux + ml[1] * uy + ml[2] * uz
                c3 = MU0_4PI / (r2 * r)
                energy += c3 * (mm - 3.0 * mku * mlu)
                c4 = 3.0 * c3 / r
                fx = c4 * (mm * ux + mku * ml[0] + mlu * mk[0] - 5.0 * mku * mlu * ux)
                fy = c4 * (mm * uy + mku * ml[1] + mlu * mk[1] - 5.0 * mku * mlu * uy)
                fax += fx
                fay += fy
                # lever arms about each magnet's centre, and m x B of each element
                ta += (x[k, 0] - cpos[a, 0]) * fy - (x[k, 1] - cpos[a, 1]) * fx
                tb -= (x[l, 0] - cpos[b, 0]) * fy - (x[l, 1] - cpos[b, 1]) * fx
                blx = c3 * (3.0 * mlu * ux - ml[0])
                bly = c3 * (3.0 * mlu * uy - ml[1])
                bkx = c3 * (3.0 * mku * ux - mk[0])
                bky = c3 * (3.0 * mku * uy - mk[1])
                ta += mk[0] * bly - mk[1] * blx
                tb += ml[0] * bky - ml[1] * bkx
        forces[a, 0] += fax
        forces[a, 1] += fay
        forces[b, 0] -= fax
        forces[b, 1] -= fay
        torques[a] += ta
        torques[b] += tb
    return energy


@numba.njit(cache=True)
def charge_set_pairs(cpos, cs, estart, epos, eq, pairs, forces, torques):
    """Energy (mJ) of surface-charge sets over ``pairs`` (Coulomb, q in A m^2/mm); adds forces and torques."""
    K = epos.shape[0]
    x = np.empty((K, 3))
    world_elements(cpos, cs, estart, epos, x)
    energy = 0.0
    for p in range(pairs.shape[0]):
        a, b = pairs[p, 0], pairs[p, 1]
        fax = fay = ta = tb = 0.0
        for k in range(estart[a], estart[a + 1]):
            for l in range(estart[b], estart[b + 1]):
                dx = x[k, 0] - x[l, 0]
                dy = x[k, 1] - x[l, 1]
                dz = x[k, 2] - x[l, 2]
                r2 = dx * dx + dy * dy + dz * dz
                r = np.sqrt(r2)
                u = MU0_4PI * eq[k] * eq[l] / r
                energy += u
                c = u / r2
                fx = c * dx
                fy = c * dy
                fax += fx
                fay += fy
                ta += (x[k, 0] - cpos[a, 0]) * fy - (x[k, 1] - cpos[a, 1]) * fx
                tb -= (x[l, 0] - cpos[b, 0]) * fy - (x[l, 1] - cpos[b, 1]) * fx
        forces[a, 0] += fax
        forces[a, 1] += fay
        forces[b, 0] -= fax
        forces[b, 1] -= fay
        torques[a] += ta
        torques[b] += tb
    return energy


@numba.njit(cache=True, inline="always")
def _spline(coef, c, s_max, s):
    """Value and d/ds of spline c of a table on a uniform grid of [0, s_max] (coef (3, 4, n):
    coef[c, 0, k] (s - s_k)^3 + ... + coef[c, 3, k])."""
    n = coef.shape[2]
    h = s_max / n
    k = int(s * (n / s_max))
    if k >= n:
        k = n - 1  # the last piece continued (pairs closer than the table's first distance)
    t = s - k * h
    c0, c1, c2, c3 = coef[c, 0, k], coef[c, 1, k], coef[c, 2, k], coef[c, 3, k]
    return ((c0 * t + c1) * t + c2) * t + c3, (3.0 * c0 * t + 2.0 * c1) * t + c2


@numba.njit(cache=True, inline="always")
def tabulated_gradient(dx, dy, ax, ay, bx, by, zz, dref, coef, s_max, power):
    """One pair of :func:`tabulated_pairs`: its energy and its gradient in s = (d, a, b), d = x_i - x_j,
    a and b the in-plane moments of i and j; zz the z parts' product. Returns (energy, (dU/dd_x,
    dU/dd_y, dU/da_x, dU/da_y, dU/db_x, dU/db_y), (c3, kx, ky, ux, uy)): U = c3 (kx a_u b_u + ky a_p b_p
    + gz zz), u = d / r, p across it."""
    r2 = dx * dx + dy * dy
    r = np.sqrt(r2)
    ux, uy = dx / r, dy / r
    s = dref * dref / r2 if power == 2 else dref / r
    gx, dgx = _spline(coef, 0, s_max, s)
    gy, dgy = _spline(coef, 1, s_max, s)
    gz, dgz = 1.0, 0.0
    if zz != 0.0:
        gz, dgz = _spline(coef, 2, s_max, s)
        gz += 1.0
    gx += 1.0
    gy += 1.0
    ai, aj = ax * ux + ay * uy, bx * ux + by * uy  # along the bearing
    bi, bj = -ax * uy + ay * ux, -bx * uy + by * ux  # across it
    c3 = MU0_4PI / (r2 * r)
    # U = c3 (Kx ai aj + Ky bi bj + Kz zi zj), Kx = -2 gx, Ky = gy, Kz = gz
    kx, ky = -2.0 * gx, gy
    u = c3 * (kx * ai * aj + ky * bi * bj + gz * zz)
    # dU/dr at fixed directions: c3' K + c3 dK/ds ds/dr, ds/dr = -power s / r
    dudr = -3.0 * u / r - power * s / r * c3 * (-2.0 * dgx * ai * aj + dgy * bi * bj + dgz * zz)
    # d/dphi of the bearing angle: dai/dphi = bi, dbi/dphi = -ai (same for j)
    dudphi = c3 * (kx - ky) * (bi * aj + ai * bj)
    # gradient w.r.t. d: dU/dr rhat + dU/dphi phihat / r, phihat = (-uy, ux); w.r.t. a: d(ai)/da = u,
    # d(bi)/da = (-uy, ux) (the same for b)
    g = (dudr * ux - dudphi * uy / r, dudr * uy + dudphi * ux / r,
         c3 * (kx * aj * ux - ky * bj * uy), c3 * (kx * aj * uy + ky * bj * ux),
         c3 * (kx * ai * ux - ky * bi * uy), c3 * (kx * ai * uy + ky * bi * ux))
    return u, g, (c3, kx, ky, ux, uy)


@numba.njit(cache=True, inline="always")
def _tabulated_pair(pos, mu, i, j, dref, coef, s_max, power, forces, torques):
    """One pair of :func:`tabulated_pairs` (atoms i, j); returns its energy."""
    ax, ay, bx, by = mu[i, 0], mu[i, 1], mu[j, 0], mu[j, 1]
    u, g, _ = tabulated_gradient(pos[i, 0] - pos[j, 0], pos[i, 1] - pos[j, 1], ax, ay, bx, by, mu[i, 2] * mu[j, 2],
                                 dref, coef, s_max, power)
    forces[i, 0] -= g[0]
    forces[i, 1] -= g[1]
    forces[j, 0] += g[0]
    forces[j, 1] += g[1]
    # turning a moment by dtheta moves it along (-ay, ax): torque = -dU/dtheta
    torques[i] -= -g[2] * ay + g[3] * ax
    torques[j] -= -g[4] * by + g[5] * bx
    return u


@numba.njit(cache=True)
def tabulated_pairs(pos, mu, sites, pairs, dref, coef, s_max, power, forces, torques):
    """Energy (mJ) of identical axisymmetric magnets from tabulated ratios to the point-dipole energy.

    U = c / r^3 [gx (-2) mx m'x + gy my m'y + gz mz m'z] with mx, my the moments' components along and
    across the bearing, gp = 1 + table_p(s), s = (dref / r)^power, power 2 or 1 (coef (3, 4, n) on
    [0, s_max]); beyond the table (s = 0) gp = 1, the point dipole. Adds forces (N, 2) and z-torques
    (N,) on atoms ``sites``.
    """
    energy = 0.0
    for p in range(pairs.shape[0]):
        energy += _tabulated_pair(pos, mu, sites[pairs[p, 0]], sites[pairs[p, 1]], dref, coef, s_max, power,
                                  forces, torques)
    return energy


@numba.njit(cache=True)
def tabulated_all(pos, mu, idx, dref, coef, s_max, power, rc2, contact2, forces, torques, bad):
    """:func:`tabulated_pairs` over all pairs of atoms ``idx`` within ``rc2`` (mm^2); the first pair
    closer than sqrt(contact2) (touching or overlapping cylinders, or coincident) goes into ``bad``."""
    energy = 0.0
    n = idx.shape[0]
    for a in range(n):
        i = idx[a]
        for b in range(a + 1, n):
            j = idx[b]
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            r2 = dx * dx + dy * dy
            if r2 <= contact2:
                if bad[0] < 0:
                    bad[0] = a
                    bad[1] = b
                continue
            if r2 > rc2:
                continue
            energy += _tabulated_pair(pos, mu, i, j, dref, coef, s_max, power, forces, torques)
    return energy


@numba.njit(cache=True)
def first_tilted(mu, sites, cosz0, tol):
    """Index (into ``sites``) of the first moment whose z direction cosine differs from ``cosz0`` by more
    than ``tol`` (a moment that is not its rest moment turned about z), or -1."""
    for a in range(sites.shape[0]):
        i = sites[a]
        n = np.sqrt(mu[i, 0] ** 2 + mu[i, 1] ** 2 + mu[i, 2] ** 2)
        c = mu[i, 2] / n if n > 0.0 else 0.0
        if abs(c - cosz0[a]) > tol:
            return a
    return -1
