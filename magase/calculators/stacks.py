"""Magnets as stacks of sub-magnets through the thickness (S3: five 0.014 A m^2 disks in 15 mm).

A planar model puts each magnet's whole moment at one point in its plane. A
thick magnet under a coil below it feels a field that decays through its
thickness; here each magnet is ``n`` equal sub-magnets at heights ``heights``
(mm, relative to the model's plane), each carrying moment m / n, and

* :class:`StackedField`: every sub-magnet feels the external field and its
  gradient at its own height, U = -sum_k (m/n) . B(x, y, z_k); the in-plane
  forces and the torques about z are summed on the magnet (its body);
* :class:`StackedDipoles`: magnet-magnet interaction between the sub-magnets
  of different magnets as 3D point dipoles (paper eqs. 2-4 with the height
  offsets in r), forces in the plane and torques about z summed per magnet.

With one height at 0 both reduce to :class:`~magase.calculators.ExternalField`
and :class:`~magase.calculators.Dipoles` (tests check this, and the forces
against finite differences of the energies).
"""
from __future__ import annotations

import numpy as np

from ..errors import CoincidentMagnetsError, ParameterError
from ..units import MU0_4PI
from .base import State, Term
from .fields import ExternalField


def stack_heights(thickness, n, base="mid"):
    """Centres (mm) of ``n`` equal slices of a ``thickness`` (mm) magnet: ``base="mid"`` puts the
    model's plane at the magnets' mid-height, ``"bottom"`` at their lower face (the side of a coil
    below)."""
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise ParameterError(f"stack: expected an integer number of sub-magnets >= 1, got {n!r}")
    if not (np.isfinite(thickness) and thickness > 0):
        raise ParameterError(f"stack thickness (mm): expected a finite number > 0, got {thickness!r}")
    if base not in ("mid", "bottom"):
        raise ParameterError(f"stack base: expected 'mid' or 'bottom', got {base!r}")
    z = (np.arange(n) + 0.5) * thickness / n
    return z - thickness / 2 if base == "mid" else z


def _heights(heights):
    h = np.atleast_1d(np.asarray(heights, float)).reshape(-1)
    if not h.size or not np.isfinite(h).all():
        raise ParameterError(f"heights (mm): expected one or more finite heights, got {heights!r}")
    return h


class StackedField(ExternalField):
    """An external field on magnets split into sub-magnets at ``heights`` (mm above the plane z)."""

    lammps = False  # LAMMPS' twin of ExternalField knows no heights: this term stays in numba

    def __init__(self, field, heights, z=0.0):
        super().__init__(field, z)
        self.heights = _heights(heights)

    def compute(self, state: State) -> float:
        idx = state.magnets
        if len(idx) == 0:
            return 0.0
        n, H = len(idx), len(self.heights)
        pts = np.empty((n * H, 3))
        pts[:, :2] = np.repeat(state.positions[idx], H, axis=0)
        pts[:, 2] = self.z + np.tile(self.heights, n)
        B, G = self.field.evaluate(pts)
        m = np.repeat(state.dipoles[idx], H, axis=0) / H
        if G is not None:
            f = np.einsum("ka,kab->kb", m, G)[:, :2].reshape(n, H, 2).sum(1)
            state.forces[idx] += f
        state.torques[idx] += (m[:, 0] * B[:, 1] - m[:, 1] * B[:, 0]).reshape(n, H).sum(1)
        return float(-(m * B).sum())

    def parameters(self):
        return {**super().parameters(), "heights": tuple(self.heights.tolist())}

    def describe(self):
        return f"{self.name} ({len(self.heights)} sub-magnets through the thickness)"

    def __repr__(self):
        return f"StackedField({type(self.field).__name__}, {len(self.heights)} heights)"


class StackedDipoles(Term):
    """Magnet-magnet interaction between stacks of sub-magnets at ``heights`` (mm): all pairs of
    sub-magnets of *different* magnets as point dipoles in 3D (a magnet's own slices do not
    interact: they are one rigid magnet)."""

    name = "dipoles"
    hessian_kind = "magnets"
    lammps = False

    def __init__(self, heights):
        self.heights = _heights(heights)

    def compute(self, state: State) -> float:
        idx = state.magnets
        n, H = len(idx), len(self.heights)
        if n < 2:
            return 0.0
        x = np.zeros((n * H, 3))
        x[:, :2] = np.repeat(state.positions[idx], H, axis=0)
        x[:, 2] = np.tile(self.heights, n)
        m = np.repeat(state.dipoles[idx], H, axis=0) / H
        owner = np.repeat(np.arange(n), H)
        i, j = np.triu_indices(n * H, 1)
        keep = owner[i] != owner[j]
        i, j = i[keep], j[keep]
        r = x[i] - x[j]
        d = np.linalg.norm(r, axis=1)
        if (d == 0).any():
            p = int(np.flatnonzero(d == 0)[0])
            raise CoincidentMagnetsError(f"{self.name}: magnets at atoms {idx[owner[i[p]]]} and "
                                         f"{idx[owner[j[p]]]} coincide")
        u = r / d[:, None]
        mi, mj = m[i], m[j]
        mu_i, mu_j, mm = (mi * u).sum(1), (mj * u).sum(1), (mi * mj).sum(1)
        c3 = MU0_4PI / d**3
        e = c3 * (mm - 3.0 * mu_i * mu_j)
        # force on i (paper eq. 3), minus it on j
        f = (3.0 * c3 / d)[:, None] * (mm[:, None] * u + mu_i[:, None] * mj + mu_j[:, None] * mi
                                       - 5.0 * (mu_i * mu_j)[:, None] * u)
        # torques about z: t_i = m_i x B_j(x_i), t_j = m_j x B_i(x_j), B = c3 (3 (m.u) u - m)
        Bj = c3[:, None] * (3.0 * mu_j[:, None] * u - mj)
        Bi = c3[:, None] * (3.0 * mu_i[:, None] * u - mi)
        ti = mi[:, 0] * Bj[:, 1] - mi[:, 1] * Bj[:, 0]
        tj = mj[:, 0] * Bi[:, 1] - mj[:, 1] * Bi[:, 0]
        F = np.zeros((n, 2))
        T = np.zeros(n)
        np.add.at(F, owner[i], f[:, :2])
        np.add.at(F, owner[j], -f[:, :2])
        np.add.at(T, owner[i], ti)
        np.add.at(T, owner[j], tj)
        state.forces[idx] += F
        state.torques[idx] += T
        return float(e.sum())

    def parameters(self):
        return {"heights": tuple(self.heights.tolist())}

    def describe(self):
        return f"{self.name} ({len(self.heights)} sub-magnets per magnet)"

    def __repr__(self):
        return f"StackedDipoles({len(self.heights)} heights)"
