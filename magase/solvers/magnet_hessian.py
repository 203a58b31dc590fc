"""The magnets' Hessian in the bodies' (cx, cy, L theta), pair by pair: point dipoles and tabulated cylinders.

:meth:`HessianAssembler.magnet_hessian` finite-differences the magnet terms'
generalized force: 6 evaluations of all pairs per body, a quarter of the S4
chain's settle (40 magnets). For point dipoles the pair energy

    U = c [ (a . b) / r^3 - 3 (a . d)(b . d) / r^5 ],  d = x_i - x_j, c = mu0 / 4pi,

has closed-form derivatives in s = (d, a, b) (in-plane parts; a body turns
only a moment's x and y), and s follows the bodies rigidly: for site i of
body A, x_i = c_A + R(theta_A) rho_i, a = R(theta_A) a_0, so

    dd/dc_A = I, dd/dtheta_A = J rho_i, da/dtheta_A = J a   (J: +90 deg turn),
    d2d/dtheta_A^2 = -rho_i, d2a/dtheta_A^2 = -a,

(and with the signs of -x_j for body B). Per pair, H_q = M^T H_s M plus the
gradient times those second derivatives on the two theta diagonals. Pairs within
one body are rigid (constant energy) and skipped; pairs beyond a hard cutoff
are skipped, as the energy skips them.

The tabulated cylinders (:class:`~magase.magnets.FiniteMagnets`, model
"tabulated": U = c / r^3 [-2 gx(r) a_u b_u + gy(r) a_p b_p + gz(r) a_z b_z],
u along d, p across it) map the same way. Their gradient in s is closed form
and U is bilinear in (a, b), so that block is exact; the rows and columns of d
are central differences of the gradient per pair (4 gradient evaluations a
pair, against 6 evaluations of all pairs per body: 0.7 against 48 ms for the
S4 chain's 40 magnets).

A term offers this by its ``body_hessian_form`` (``"point-dipole"`` or
``"tabulated"``, with its hard ``cutoff`` in mm or None); any other magnet term
(tapered cutoff, fields, other finite models) leaves
:func:`closed_form_magnet_hessian` returning None, and the caller
finite-differences as before.
"""
from __future__ import annotations

from types import SimpleNamespace

import numba
import numpy as np

from ..magnets.kernels import tabulated_gradient
from ..units import MU0_4PI

FORMS = ("point-dipole", "tabulated")  # the terms' body_hessian_form this module computes
_NO_TABLE = SimpleNamespace(dref=0.0, coef=np.zeros((3, 4, 1)), s_max=1.0, power=2)  # (point dipoles)


@numba.njit(cache=True, inline="always")
def _add_pair(out, Hs, gd, ga, gb, pos, i, j, A, B, ax, ay, bx, by, centres, L, M):
    """Add one pair's Hessian H_s (6, 6) in s = (d, a, b), with its gradient (gd, ga, gb), to ``out``
    in the bodies' (cx, cy, L theta): K = M^T H_s M plus the gradient times s's second derivatives."""
    rix, riy = pos[i, 0] - centres[A, 0], pos[i, 1] - centres[A, 1]
    rjx, rjy = pos[j, 0] - centres[B, 0], pos[j, 1] - centres[B, 1]
    M[:, :] = 0.0  # M = ds/dq, q = (cA_x, cA_y, thA, cB_x, cB_y, thB)
    M[0, 0] = 1.0
    M[1, 1] = 1.0
    M[0, 2] = -riy
    M[1, 2] = rix
    M[0, 3] = -1.0
    M[1, 4] = -1.0
    M[0, 5] = rjy
    M[1, 5] = -rjx
    M[2, 2] = -ay
    M[3, 2] = ax
    M[4, 5] = -by
    M[5, 5] = bx
    K = M.T @ Hs @ M
    K[2, 2] += -(gd[0] * rix + gd[1] * riy) - (ga[0] * ax + ga[1] * ay)
    K[5, 5] += (gd[0] * rjx + gd[1] * rjy) - (gb[0] * bx + gb[1] * by)
    for u in range(6):
        bu = A if u < 3 else B
        su = 1.0 / L[bu] if u % 3 == 2 else 1.0
        ru = 3 * bu + u % 3
        for v in range(6):
            bv = A if v < 3 else B
            sv = 1.0 / L[bv] if v % 3 == 2 else 1.0
            out[ru, 3 * bv + v % 3] += K[u, v] * su * sv


@numba.njit(cache=True, inline="always")
def _dipole_pair_hessian(dx, dy, r2, ax, ay, bx, by, zz, Hs, gd, ga, gb):
    """One point-dipole pair's Hessian (into Hs) and gradient (into gd, ga, gb) in s = (d, a, b)."""
    r = np.sqrt(r2)
    c = MU0_4PI
    r3 = 1.0 / (r2 * r)
    r5 = r3 / r2
    r7 = r5 / r2
    r9 = r7 / r2
    P = ax * bx + ay * by + zz
    al = ax * dx + ay * dy
    be = bx * dx + by * dy
    d = (dx, dy)
    a = (ax, ay)
    b = (bx, by)
    # gradient in s = (d, a, b)
    for k in range(2):
        gd[k] = c * (-3.0 * P * d[k] * r5 - 3.0 * (be * a[k] + al * b[k]) * r5 + 15.0 * al * be * d[k] * r7)
        ga[k] = c * (b[k] * r3 - 3.0 * be * d[k] * r5)
        gb[k] = c * (a[k] * r3 - 3.0 * al * d[k] * r5)
    Hs[:, :] = 0.0
    for k in range(2):
        for m in range(2):
            dk = 1.0 if k == m else 0.0
            w_k = be * a[k] + al * b[k]
            w_m = be * a[m] + al * b[m]
            Hs[k, m] = c * (-3.0 * P * r5 * dk + 15.0 * P * r7 * d[k] * d[m]
                            - 3.0 * r5 * (a[k] * b[m] + b[k] * a[m])
                            + 15.0 * r7 * (w_k * d[m] + d[k] * w_m)
                            + 15.0 * al * be * r7 * dk - 105.0 * al * be * r9 * d[k] * d[m])
            # rows d, columns a / b
            Hs[k, 2 + m] = c * (-3.0 * r5 * (d[k] * b[m] + b[k] * d[m] + be * dk) + 15.0 * be * r7 * d[k] * d[m])
            Hs[k, 4 + m] = c * (-3.0 * r5 * (d[k] * a[m] + a[k] * d[m] + al * dk) + 15.0 * al * r7 * d[k] * d[m])
            Hs[2 + k, 4 + m] = c * (r3 * dk - 3.0 * r5 * d[k] * d[m])  # U is bilinear in (a, b)
    for k in range(2):
        for m in range(2):
            Hs[2 + m, k] = Hs[k, 2 + m]
            Hs[4 + m, k] = Hs[k, 4 + m]
            Hs[4 + m, 2 + k] = Hs[2 + k, 4 + m]


@numba.njit(cache=True, inline="always")
def _tabulated_pair_hessian(dx, dy, r2, ax, ay, bx, by, zz, dref, coef, s_max, power, Hs, gd, ga, gb):
    """One tabulated pair's Hessian and gradient in s (as :func:`_dipole_pair_hessian`). U is bilinear in (a, b),
    so that block is exact; the rows and columns of d are central differences of the closed-form
    gradient over 1e-5 of the distance (the spline's second derivative jumps at its knots: a difference
    across one averages the two sides)."""
    _, g, (c3, kx, ky, ux, uy) = tabulated_gradient(dx, dy, ax, ay, bx, by, zz, dref, coef, s_max, power)
    for m in range(2):
        gd[m], ga[m], gb[m] = g[m], g[2 + m], g[4 + m]
    Hs[:, :] = 0.0
    h = 1e-5 * np.sqrt(r2)
    for k in range(2):
        ex, ey = (h, 0.0) if k == 0 else (0.0, h)
        gp = tabulated_gradient(dx + ex, dy + ey, ax, ay, bx, by, zz, dref, coef, s_max, power)[1]
        gm = tabulated_gradient(dx - ex, dy - ey, ax, ay, bx, by, zz, dref, coef, s_max, power)[1]
        for m in range(2):
            Hs[m, k] = (gp[m] - gm[m]) / (2.0 * h)
            Hs[2 + m, k] = Hs[k, 2 + m] = (gp[2 + m] - gm[2 + m]) / (2.0 * h)
            Hs[4 + m, k] = Hs[k, 4 + m] = (gp[4 + m] - gm[4 + m]) / (2.0 * h)
    Hs[0, 1] = Hs[1, 0] = 0.5 * (Hs[0, 1] + Hs[1, 0])
    # d2U / da db = c3 (kx u u^T + ky p p^T), exactly
    Hs[2, 4] = Hs[4, 2] = c3 * (kx * ux * ux + ky * uy * uy)
    Hs[3, 5] = Hs[5, 3] = c3 * (kx * uy * uy + ky * ux * ux)
    Hs[2, 5] = Hs[5, 2] = Hs[3, 4] = Hs[4, 3] = c3 * (kx - ky) * ux * uy


@numba.njit(cache=True)
def body_hessian(pos, mu, sites, site_body, centres, L, rc2, tabulated, dref, coef, s_max, power, out):
    """Add the magnets' Hessian (N/mm) in (cx, cy, L theta) per body to ``out`` (3K, 3K): point dipoles,
    or with ``tabulated`` the table (dref mm, coef, s_max, power) of
    :func:`~magase.magnets.kernels.tabulated_pairs`.

    pos (N, 2+) mm, mu (N, 3) A m^2 (current moments), sites (n,) magnet atoms, site_body (n,) their
    bodies, centres (K, 2) mm the bodies' centroids, L (K,) mm radii of gyration, rc2 cutoff^2 (mm^2).
    """
    n = sites.shape[0]
    Hs = np.zeros((6, 6))
    M = np.zeros((6, 6))
    gd, ga, gb = np.empty(2), np.empty(2), np.empty(2)
    for p in range(n):
        i = sites[p]
        A = site_body[p]
        for q in range(p + 1, n):
            j = sites[q]
            B = site_body[q]
            if A == B:
                continue
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            r2 = dx * dx + dy * dy
            if r2 == 0.0 or r2 > rc2:
                continue
            ax, ay, bx, by = mu[i, 0], mu[i, 1], mu[j, 0], mu[j, 1]
            zz = mu[i, 2] * mu[j, 2]
            if tabulated:
                _tabulated_pair_hessian(dx, dy, r2, ax, ay, bx, by, zz, dref, coef, s_max, power, Hs, gd, ga, gb)
            else:
                _dipole_pair_hessian(dx, dy, r2, ax, ay, bx, by, zz, Hs, gd, ga, gb)
            _add_pair(out, Hs, gd, ga, gb, pos, i, j, A, B, ax, ay, bx, by, centres, L, M)


def closed_form_magnet_hessian(assembler, pos):
    """(3K, 3K) magnet Hessian of ``assembler`` (a :class:`~magase.solvers.hessian.HessianAssembler`)
    at ``pos`` (N, 2) mm pair by pair, or None when a magnet term offers no such form (module docstring)."""
    terms = assembler.mterms
    if not terms or any(getattr(t, "body_hessian_form", None) not in FORMS for t in terms):
        return None
    co = assembler.coords
    Hb = np.zeros((3 * co.K, 3 * co.K))
    if not co.magnets.size or not co.K:
        return Hb
    b = co.fix.bodies
    c, _ = b.poses(pos)
    mu = np.ascontiguousarray(assembler._moments(pos), float)
    p2 = np.ascontiguousarray(pos[:, :2], float)
    c, L = np.ascontiguousarray(c), np.ascontiguousarray(co.L, float)
    for t in terms:
        rc2 = np.inf if t.cutoff is None else float(t.cutoff) ** 2
        tabulated = t.body_hessian_form == "tabulated"
        sites = np.ascontiguousarray(t.sites if tabulated else co.magnets, np.int64)
        T = t.table if tabulated else _NO_TABLE
        body_hessian(p2, mu, sites, np.ascontiguousarray(b.body[sites], np.int64), c, L, rc2, tabulated,
                     float(T.dref), np.ascontiguousarray(T.coef, float), float(T.s_max), int(T.power), Hb)
    return 0.5 * (Hb + Hb.T)
