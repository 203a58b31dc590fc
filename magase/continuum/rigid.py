"""Rigid inclusions: the dofs on an inclusion's boundary follow its pose (cx, cy, theta).

u_i = c[comp_i] + (R(theta) r_i - r_i)[comp_i],  r_i = X_i - C (the dof's node relative to the
inclusion's reference centre C). ``linear=True`` linearizes the rotation (u = c + theta z x r),
for the geometrically linear model. A body potential V(pose, t) (mJ) adds the loads that act on
the inclusion itself: a field torque -m(theta) . B, a prescribed torque or force.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import ParameterError


@dataclass
class Body:
    """A rigid inclusion. dofs: the global dof indices it carries (both components of every
    boundary node); centre (mm): its reference centre C; potential(pose, t) -> (V mJ, dV (3,),
    d2V (3, 3)) in (cx mm, cy mm, theta rad), or None for no load on it."""
    name: str
    dofs: np.ndarray
    centre: np.ndarray
    potential: Callable | None = None


def torque_potential(T):
    """A constant torque T (N mm) ramped with the load factor t: V = -t T theta."""
    def V(pose, t):
        return -t * T * pose[2], np.array([0.0, 0.0, -t * T]), np.zeros((3, 3))
    return V


def field_potential(moment, B):
    """An in-plane moment (A m^2, its direction at theta = 0) in a uniform field B (mT, (2,)) ramped
    with t: V = -m(theta) . (t B) in mJ, so the torque is m x B."""
    m = np.asarray(moment, float)[:2]
    B = np.asarray(B, float)[:2]

    def V(pose, t):
        th = pose[2]
        c, s = np.cos(th), np.sin(th)
        mt = np.array([c * m[0] - s * m[1], s * m[0] + c * m[1]])       # R m
        dm = np.array([-s * m[0] - c * m[1], c * m[0] - s * m[1]])      # R' m
        v, d1, d2 = -t * mt @ B, -t * dm @ B, t * mt @ B                # R'' m = -R m
        g = np.array([0.0, 0.0, d1])
        H = np.zeros((3, 3))
        H[2, 2] = d2
        return v, g, H
    return V


class RigidMap:
    """The bodies' share of u(q): value, Jacobian columns and the theta-theta curvature."""

    def __init__(self, bodies, doflocs, comp, linear=False):
        self.bodies, self.linear = bodies, linear
        seen = np.zeros(doflocs.shape[1], bool)
        self.rel, self.comp = [], []
        for b in bodies:
            d = np.asarray(b.dofs, np.int64)
            if seen[d].any():
                raise ParameterError(f"continuum: dof {int(d[seen[d]][0])} belongs to two rigid inclusions "
                                     f"(second: {b.name!r})")
            seen[d] = True
            self.rel.append(doflocs[:, d].T - np.asarray(b.centre, float)[:2])
            self.comp.append(comp[d])
        self.owned = seen

    def values(self, poses):
        """Displacements of each body's dofs, their d/d(cx, cy, theta) (n, 3) and d2/dtheta2 (n,)."""
        out = []
        for b, r, c, (cx, cy, th) in zip(self.bodies, self.rel, self.comp, poses):
            n = len(c)
            if self.linear:
                rot = np.stack([-th * r[:, 1], th * r[:, 0]], 1)
                drot = np.stack([-r[:, 1], r[:, 0]], 1)
                d2 = np.zeros((n, 2))
            else:
                co, si = np.cos(th), np.sin(th)
                Rr = np.stack([co * r[:, 0] - si * r[:, 1], si * r[:, 0] + co * r[:, 1]], 1)
                rot = Rr - r
                drot = np.stack([-si * r[:, 0] - co * r[:, 1], co * r[:, 0] - si * r[:, 1]], 1)
                d2 = -Rr
            idx = np.arange(n)
            u = np.where(c == 0, cx, cy) + rot[idx, c]
            J = np.zeros((n, 3))
            J[idx, c] = 1.0
            J[:, 2] = drot[idx, c]
            out.append((b.dofs, u, J, d2[idx, c]))
        return out
