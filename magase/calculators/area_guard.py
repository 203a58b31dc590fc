"""AreaGuard: the elastomer's resistance to an element collapsing, which harmonic bonds lack.

A spring network stores no energy in a triangle's orientation
(:mod:`magase.solvers.inversion`): a triangle squeezed flat costs its bonds a
finite energy, and past flat it is inside out at no further cost. An
elastomer's strain energy grows without bound as an element's area goes to
zero. This term restores that, and only there: a barrier on each elastic
triangle's area ratio s = A / A0 (signed, > 0 at rest)

    U = kappa A0 phi(s),  phi(s) = -(s - c)^2 ln(s / c)  for s < c,  0 for s >= c,

the barrier of incremental potential contact (Li et al. 2020, IPC) applied
to areas. phi, phi' and phi'' vanish at s = c, so the term is C2 and adds
nothing while every triangle keeps more than ``c`` of its area: where the
paper's model is valid the energy, forces and Hessian are exactly the
springs'. Below ``s_floor`` phi continues as its second-order Taylor
polynomial, so the energy stays finite for a triangle already inside out (a
grip that moved its atoms through one) and pushes it back with a force that
keeps growing.

kappa (N/mm = MPa mm): the scene passes the elastomer's E x thickness, the
scale of its area stiffness (the 2D bulk modulus of the bond network is
E / (2 (1 - 1/3)) = 0.75 E).
"""
from __future__ import annotations

import numba
import numpy as np

from .base import State, Term, frozen
from .blocks import EMPTY


@numba.njit(cache=True)
def _phi(s, c, s_floor):
    """(phi, phi', phi'') of the barrier (module docstring) at area ratio s."""
    if s >= c:
        return 0.0, 0.0, 0.0
    x = s if s > s_floor else s_floor
    d = x - c
    lg = np.log(x / c)
    p0 = -d * d * lg
    p1 = -2.0 * d * lg - d * d / x
    p2 = -2.0 * lg - 4.0 * d / x + d * d / (x * x)
    if s > s_floor:
        return p0, p1, p2
    h = s - s_floor  # the Taylor continuation below the floor
    return p0 + p1 * h + 0.5 * p2 * h * h, p1 + p2 * h, p2


@numba.njit(cache=True)
def _phis(s, c, s_floor):
    """(n, 3): (phi, phi', phi'') at each area ratio of s (n,)."""
    out = np.empty((s.shape[0], 3))
    for t in range(s.shape[0]):
        out[t, 0], out[t, 1], out[t, 2] = _phi(s[t], c, s_floor)
    return out


@numba.njit(cache=True)
def guard_energy_forces(pos, tri, a0, kappa, c, s_floor, forces):
    """Energy (mJ) of the barrier over triangles tri (T, 3) with signed rest areas a0 (T,);
    adds forces (N) into ``forces``; returns (energy, triangles below c)."""
    e = 0.0
    active = 0
    for t in range(tri.shape[0]):
        i, j, k = tri[t, 0], tri[t, 1], tri[t, 2]
        xi, yi = pos[i, 0], pos[i, 1]
        xj, yj = pos[j, 0], pos[j, 1]
        xk, yk = pos[k, 0], pos[k, 1]
        area = 0.5 * ((xj - xi) * (yk - yi) - (yj - yi) * (xk - xi))
        s = area / a0[t]
        if s >= c:
            continue
        active += 1
        p0, p1, _ = _phi(s, c, s_floor)
        e += kappa * abs(a0[t]) * p0
        # dU/dx = kappa |A0| phi'(s) dA/dx / A0 = kappa sign(A0) phi' dA/dx
        g = kappa * p1 * (1.0 if a0[t] > 0 else -1.0) * 0.5
        forces[i, 0] -= g * (yj - yk)
        forces[i, 1] -= g * (xk - xj)
        forces[j, 0] -= g * (yk - yi)
        forces[j, 1] -= g * (xi - xk)
        forces[k, 0] -= g * (yi - yj)
        forces[k, 1] -= g * (xj - xi)
    return e, active


# d^2 A / (dx_a dy_b) for a, b in the triangle's corners (i, j, k): A is bilinear in the coordinates
_D2A = 0.5 * np.array([[0.0, 1.0, -1.0], [-1.0, 0.0, 1.0], [1.0, -1.0, 0.0]])


class AreaGuard(Term):
    """Barrier on the area of the model's elastic triangles (module docstring).

    kappa : N/mm (area stiffness scale, e.g. E x thickness). threshold : the area ratio c below
    which it acts (0 < c < 1). floor : the ratio s_floor below which it continues quadratically
    (0 < floor < c). Triangles whose three nodes belong to one rigid body are left out (they do
    not deform), and so are triangles of zero rest area.
    """

    name = "area guard"
    hessian_kind = "atoms"

    def __init__(self, kappa, threshold=0.5, floor=0.02):
        from ..errors import ParameterError
        if not (np.isfinite(kappa) and kappa > 0):
            raise ParameterError(f"area guard: kappa must be a stiffness > 0 N/mm, got {kappa!r}")
        if not (0.0 < threshold < 1.0):
            raise ParameterError(f"area guard: threshold must be an area ratio in (0, 1), got {threshold!r}")
        if not (0.0 < floor < threshold):
            raise ParameterError(f"area guard: floor must be in (0, threshold = {threshold}), got {floor!r}")
        self.kappa, self.threshold, self.floor = float(kappa), float(threshold), float(floor)
        self.active = 0

    def bind(self, model):
        from ..solvers.inversion import elastic_triangles
        tri, a0 = elastic_triangles(model)
        self.tri = frozen(tri, np.int64)
        self.a0 = frozen(a0)

    def compute(self, state: State) -> float:
        e, self.active = guard_energy_forces(state.positions, self.tri, self.a0, self.kappa, self.threshold,
                                             self.floor, state.forces)
        return float(e)

    def results(self):
        return {"area_guard_active": int(self.active)}

    def ratios(self, positions):
        """Area ratio s = A / A0 of each guarded triangle at ``positions``."""
        from ..solvers.inversion import signed_areas
        return signed_areas(self.tri, positions) / self.a0

    def hessian(self, state: State, gauss_newton=False):
        """Blocks kappa [phi''(s) / |A0| dA dA^T + sign(A0) phi'(s) d2A] of the triangles below c
        (``gauss_newton``: the first, positive semidefinite part only)."""
        p = state.positions
        s = self.ratios(p)
        on = np.flatnonzero(s < self.threshold)
        if not on.size:
            return EMPTY
        tri, a0 = self.tri[on], self.a0[on]
        d = _phis(s[on], self.threshold, self.floor)
        x, y = p[tri, 0], p[tri, 1]  # (n, 3): corners i, j, k
        dA = 0.5 * np.stack([np.roll(y, -1, 1) - np.roll(y, -2, 1),  # d A / d x_a = (y_b - y_c) / 2
                             np.roll(x, -2, 1) - np.roll(x, -1, 1)], axis=2)  # d A / d y_a = (x_c - x_b) / 2
        g = dA.reshape(-1, 6)  # (n, 6): x_i, y_i, x_j, y_j, x_k, y_k
        K = self.kappa * (d[:, 2] / np.abs(a0))[:, None, None] * g[:, :, None] * g[:, None, :]
        if not gauss_newton:
            D = np.zeros((6, 6))
            D[0::2, 1::2] = _D2A  # d2A / dx_a dy_b
            D[1::2, 0::2] = _D2A.T
            K = K + (self.kappa * d[:, 1] * np.sign(a0))[:, None, None] * D[None]
        dof = (2 * tri[:, :, None] + np.arange(2)).reshape(-1, 6)  # (n, 6)
        rows = np.repeat(dof, 6, axis=1).ravel()
        cols = np.tile(dof, (1, 6)).ravel()
        return rows, cols, K.reshape(-1)

    def stiffness(self, state):
        """Per atom: the Gauss-Newton stiffness of its triangles below c, at their current ratio
        (zero while none is; the MD guard is evaluated where the run starts)."""
        out = np.zeros(len(state.positions))
        s = self.ratios(state.positions)
        on = np.flatnonzero(s < self.threshold)
        if on.size:
            tri = self.tri[on]
            p = state.positions
            edge = np.linalg.norm(p[tri] - p[np.roll(tri, 1, 1)], axis=2).max(1)
            k = self.kappa * _phis(s[on], self.threshold, self.floor)[:, 2] * edge ** 2 / (2 * np.abs(self.a0[on]))
            np.add.at(out, tri.ravel(), np.repeat(k, 3))
        return out

    def parameters(self):
        return {"kappa": self.kappa, "threshold": self.threshold, "floor": self.floor,
                "tri": getattr(self, "tri", None), "a0": getattr(self, "a0", None)}

    def describe(self):
        return (f"{self.name} (barrier on elastic triangles below {self.threshold:g} of their rest area, "
                f"kappa {self.kappa:g} N/mm)")
