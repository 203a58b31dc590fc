"""Cylindrical indenter with axis z, moving on a prescribed path (LAMMPS ``fix indent``).

An atom at distance r < R from the axis is pushed radially outward with

    F(r) = K (R - r)^2,    U = K / 3 (R - r)^3        (K in N/mm^2, R in mm)

so force and its derivative vanish at the rim (smooth onset). S1 folds the
beam with R = 7 mm rising from y = -7 mm to y = 24.5 mm.

The path: ``set_time(t)`` places the axis at ``path(t)`` (a callable t (ms) ->
(x, y) mm) or, without a path, at ``center0 + velocity t``. A protocol may
also set ``indenter.center`` directly. ``state_key()`` returns the centre so
the calculator recomputes after a move. ``results()`` holds
``f"{name}_reaction"`` (N, (2,)): the force the atoms push the indenter with,
minus the sum of its forces on them.
"""
from __future__ import annotations

import numba
import numpy as np

from ..errors import ParameterError
from .blocks import atom_triplets, radial_blocks
from .walls import PlacedTerm, check_positive, check_size, point2


@numba.njit(cache=True)
def cylinder_indent(pos, idx, center, R, K, forces):
    """Energy, reaction (2,) and number of atoms inside; adds forces (N, 2)."""
    e = 0.0
    rx = 0.0
    ry = 0.0
    count = 0
    for a in range(idx.size):
        i = idx[a]
        dx = pos[i, 0] - center[0]
        dy = pos[i, 1] - center[1]
        r2 = dx * dx + dy * dy
        if r2 >= R * R:
            continue
        r = np.sqrt(r2)
        pen = R - r
        e += K * pen * pen * pen / 3.0
        count += 1
        if r == 0.0:  # on the axis: no outward direction, the force is balanced
            continue
        f = K * pen * pen / r
        forces[i, 0] += f * dx
        forces[i, 1] += f * dy
        rx -= f * dx
        ry -= f * dy
    return e, np.array([rx, ry]), count


class CylindricalIndenter(PlacedTerm):
    """Cylindrical indenter (see the module docstring).

    center : (2,) mm, axis position at t = 0.
    radius : R, mm (> 0).
    stiffness : K, N/mm^2 (> 0).
    atoms : selector (part/body names, indices, mask), default all atoms.
    velocity : (2,) mm/ms, used by ``set_time`` when no ``path`` is given.
    path : callable t (ms) -> (x, y) mm, optional.
    """

    def __init__(self, center, radius, stiffness, atoms=None, velocity=(0.0, 0.0), path=None, name="indenter"):
        self.name = name
        try:
            R = float(radius)
        except (TypeError, ValueError):
            R = float("nan")
        if not (np.isfinite(R) and R > 0):
            raise ParameterError(f"{name}: radius: expected a finite radius > 0 mm, got {radius!r}")
        self.radius = R
        self.K = check_positive(stiffness, f"{name}: stiffness", "N/mm^2")  # not .stiffness: that is the method
        self.center0 = point2(center, f"{name}: center")
        self.velocity = point2(velocity, f"{name}: velocity")
        if path is not None and not callable(path):
            raise ParameterError(f"{name}: path: expected a callable t (ms) -> (x, y) mm, got {path!r}")
        self.path = path
        self.atoms = atoms
        self.center = self.center0.copy()
        self._results = {}

    def set_time(self, t):
        """Move the axis to where the path puts it at time t (ms)."""
        t = float(t)
        if self.path is not None:
            self.center = point2(self.path(t), f"{self.name}: path({t})")
        else:
            self.center = self.center0 + self.velocity * t

    place_attr = "center"

    def parameters(self):
        return {**super().parameters(), "radius": self.radius, "K": self.K,
                "center0": self.center0, "velocity": self.velocity, "path": self.path}

    def compute(self, state):
        check_size(state.positions, self.n_atoms, self.name)
        e, reaction, count = cylinder_indent(state.positions, self.idx, self._place(),
                                             self.radius, self.K, state.forces)
        self._record(reaction, count)
        return float(e)

    hessian_kind = "atoms"

    def describe(self):
        return f"{self.name} (indenter R {self.radius:g} mm, K {self.K:g} N/mm^2)"

    def hessian(self, state, gauss_newton=False):
        d = state.positions[self.idx] - self._place()
        r = np.hypot(d[:, 0], d[:, 1])
        on = (r < self.radius) & (r > 0)
        pen = self.radius - r[on]  # U = K pen^3 / 3: dU/dr = -K pen^2, d2U/dr2 = 2 K pen
        K = radial_blocks(d[on], r[on], -self.K * pen**2, 2 * self.K * pen)
        return atom_triplets(self.idx[on], K)

    def stiffness(self, state):
        out = np.zeros(len(state.positions))
        out[self.idx] = 2.0 * self.K * self.radius  # d2U/dr2 at full penetration
        return out

    def __repr__(self):
        return (f"CylindricalIndenter(center={np.asarray(self.center).tolist()}, radius={self.radius}, "
                f"stiffness={self.K}, name={self.name!r})")
