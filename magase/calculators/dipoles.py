"""Magnet-magnet interaction between point dipoles (paper eqs. 2-4).

With r = x_i - x_j, rhat = r / r and c = mu0 / 4pi (MU0_4PI = 1e5 in internal units):

    U   = c / r^3 [m_i . m_j - 3 (m_i . rhat)(m_j . rhat)]
    f_i = 3c / r^4 [(m_i . m_j) rhat + (m_i . rhat) m_j + (m_j . rhat) m_i
                    - 5 (m_i . rhat)(m_j . rhat) rhat]
    t_i = m_i x B_j,  B_j = c / r^3 [3 (m_j . rhat) rhat - m_j]

Planar scenes keep the in-plane force and the torque about z; moments may
point out of plane (S3). An optional cutoff truncates pairs with r > rc
(LAMMPS ``lj/cut/dipole/cut`` style: the energy jumps by a term ~ m^2 / rc^3
there; choose rc where that is negligible).

A *smooth* cutoff (``Dipoles(cutoff, taper=w)``) multiplies each pair's energy
by the switch S(r) = 1 - 10 x^3 + 15 x^4 - 6 x^5, x = (r - r_on) / w,
r_on = rc - w (S = 1 below r_on, 0 beyond rc): S, S' and S'' vanish
continuously at both ends, so energy, forces and their derivatives are
continuous everywhere (what Newton needs where magnets sit at a lattice
distance equal to the cutoff, as the S4 chain's 24 mm). Forces are the exact
gradient, f_i = S f_i(plain) - U S'(r) rhat, torques S t_i. Below r_on the
interaction is the plain one. The LAMMPS backend has no such switch for
``lj/cut/dipole/cut`` and refuses a tapered cutoff.
"""
from __future__ import annotations

import numba
import numpy as np

from ..errors import CoincidentMagnetsError, ParameterError
from ..units import MU0_4PI
from .base import State, Term, key_of


@numba.njit(cache=True)
def dipole_energy_forces(pos, mu, idx, rc2, forces, torques):
    """All-pairs dipole energy (mJ) over atoms ``idx``; adds forces (N) and z-torques (N mm).

    A pair at distance 0 is skipped (its energy is singular); :class:`Dipoles`
    uses :func:`dipole_energy_forces_checked`, which reports it.
    """
    bad = np.full(2, -1, np.int64)
    return dipole_energy_forces_checked(pos, mu, idx, rc2, forces, torques, bad)


@numba.njit(cache=True, inline="always")  # numba-level inlining: the pair loops stay as fast as one body
def _pair(dx, dy, r2, mu, i, j):
    """One point-dipole pair (eqs. 2-4), j -> i = (dx, dy) at distance^2 r2 > 0: (energy mJ, force on i
    (fx, fy) N, z-torque on i, z-torque on j, N mm, unit vector (ux, uy))."""
    r = np.sqrt(r2)
    ux = dx / r
    uy = dy / r
    mix, miy, miz = mu[i, 0], mu[i, 1], mu[i, 2]
    mjx, mjy, mjz = mu[j, 0], mu[j, 1], mu[j, 2]
    mimj = mix * mjx + miy * mjy + miz * mjz
    miu = mix * ux + miy * uy
    mju = mjx * ux + mjy * uy
    c3 = MU0_4PI / (r2 * r)
    u = c3 * (mimj - 3.0 * miu * mju)
    c4 = 3.0 * c3 / r
    fx = c4 * (mimj * ux + miu * mjx + mju * mix - 5.0 * miu * mju * ux)
    fy = c4 * (mimj * uy + miu * mjy + mju * miy - 5.0 * miu * mju * uy)
    # field of j at i and of i at j (rhat flips sign, enters twice)
    bjx = c3 * (3.0 * mju * ux - mjx)
    bjy = c3 * (3.0 * mju * uy - mjy)
    bix = c3 * (3.0 * miu * ux - mix)
    biy = c3 * (3.0 * miu * uy - miy)
    return u, fx, fy, mix * bjy - miy * bjx, mjx * biy - mjy * bix, ux, uy


@numba.njit(cache=True)
def dipole_energy_forces_checked(pos, mu, idx, rc2, forces, torques, bad):
    """As :func:`dipole_energy_forces`; the first pair of coincident magnets goes into ``bad`` (2,)."""
    e = 0.0
    n = idx.shape[0]
    for a in range(n):
        i = idx[a]
        for b in range(a + 1, n):
            j = idx[b]
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            r2 = dx * dx + dy * dy
            if r2 == 0.0:
                if bad[0] < 0:
                    bad[0] = i
                    bad[1] = j
                continue
            if r2 > rc2:
                continue
            u, fx, fy, ti, tj, _, _ = _pair(dx, dy, r2, mu, i, j)
            e += u
            forces[i, 0] += fx
            forces[i, 1] += fy
            forces[j, 0] -= fx
            forces[j, 1] -= fy
            torques[i] += ti
            torques[j] += tj
    return e


@numba.njit(cache=True)
def dipole_energy_forces_tapered(pos, mu, idx, r_on, rc, forces, torques, bad):
    """As :func:`dipole_energy_forces_checked` with every pair scaled by the smooth switch S(r)
    (module docstring) between r_on and rc (mm); returns the energy (mJ)."""
    e = 0.0
    n = idx.shape[0]
    w = rc - r_on
    rc2 = rc * rc
    for a in range(n):
        i = idx[a]
        for b in range(a + 1, n):
            j = idx[b]
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            r2 = dx * dx + dy * dy
            if r2 == 0.0:
                if bad[0] < 0:
                    bad[0] = i
                    bad[1] = j
                continue
            if r2 >= rc2:
                continue
            sw, dsw = 1.0, 0.0
            r = np.sqrt(r2)
            if r > r_on:
                x = (r - r_on) / w
                sw = 1.0 - x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)
                dsw = -30.0 * x * x * (1.0 - x) * (1.0 - x) / w
            u, fx, fy, ti, tj, ux, uy = _pair(dx, dy, r2, mu, i, j)
            e += sw * u
            fx = sw * fx - u * dsw * ux
            fy = sw * fy - u * dsw * uy
            forces[i, 0] += fx
            forces[i, 1] += fy
            forces[j, 0] -= fx
            forces[j, 1] -= fy
            torques[i] += sw * ti
            torques[j] += sw * tj
    return e


class Dipoles(Term):
    """Point-dipole interaction between all magnets.

    cutoff: mm, or None for all pairs (the default: magnets are few).
    taper: mm, or None (a hard cutoff, as LAMMPS): width of the smooth switch that takes each
        pair's energy to zero between cutoff - taper and cutoff (module docstring).
    skin: mm (default cutoff / 10): with a hard cutoff and at least ``dipole_list.LIST_MIN``
        magnets, pairs come from a Verlet list of reach cutoff + skin, rebuilt once a magnet has
        moved skin / 2 (:mod:`magase.calculators.dipole_list`; the same result bit for bit).
    """

    name = "dipoles"

    def __init__(self, cutoff=None, taper=None, skin=None):
        if cutoff is not None and not (np.isfinite(cutoff) and cutoff > 0):
            raise ParameterError(f"dipole cutoff must be a positive distance in mm or None, got {cutoff!r}")
        if taper is not None:
            if cutoff is None:
                raise ParameterError(f"dipoles: taper {taper!r} mm needs a cutoff (mm); got cutoff=None")
            if not (np.isfinite(taper) and 0 < taper < cutoff):
                raise ParameterError(f"dipoles: taper must be a width in mm with 0 < taper < cutoff "
                                     f"({cutoff} mm), got {taper!r}")
            taper = float(taper)
        self.cutoff = cutoff
        self.taper = taper
        if skin is not None and not (np.isfinite(skin) and skin > 0):
            raise ParameterError(f"dipoles: skin must be a positive distance in mm or None, got {skin!r}")
        # the Verlet list's skin (mm; from LIST_MIN magnets on, hard cutoff only): it changes no result
        self.skin = None if cutoff is None else float(skin if skin is not None else 0.1 * cutoff)
        self._list = None

    def compute(self, state: State) -> float:
        rc2 = np.inf if self.cutoff is None else float(self.cutoff) ** 2
        bad = np.full(2, -1, np.int64)
        pairs = None
        if self.taper is None and self.cutoff is not None and len(state.magnets) >= LIST_MIN:
            if self._list is None or self._list.skin != self.skin:
                self._list = DipoleVerletList(self.skin)
            pairs = self._list.pairs_for(state.positions, np.asarray(state.magnets, np.int64), float(self.cutoff))
        if pairs is not None:  # the same pairs in the same order as below, beyond-range ones skipped
            e = listed_energy_forces(state.positions, state.dipoles, np.asarray(state.magnets, np.int64), pairs,
                                     rc2, state.forces, state.torques, bad)
        elif self.taper is None:
            e = dipole_energy_forces_checked(state.positions, state.dipoles, state.magnets, rc2,
                                             state.forces, state.torques, bad)
        else:
            rc = float(self.cutoff)
            e = dipole_energy_forces_tapered(state.positions, state.dipoles, state.magnets, rc - self.taper, rc,
                                             state.forces, state.torques, bad)
        if bad[0] >= 0:
            i, j = sorted(bad.tolist())
            x, y = state.positions[i]
            raise CoincidentMagnetsError(f"{self.name}: magnets at atoms {i} and {j} coincide at "
                                         f"({x:g}, {y:g}) mm, where their interaction is singular")
        return e

    def parameters(self):
        return {"cutoff": self.cutoff} if self.taper is None else {"cutoff": self.cutoff, "taper": self.taper}

    def state_key(self):  # key_of(parameters()) in short (scalars): it is compared on every evaluation
        return ("dipoles", key_of(self.cutoff), key_of(self.taper))

    hessian_kind = "magnets"

    @property
    def body_hessian_form(self):
        """The closed form the bodies' Hessian has (:mod:`magase.solvers.magnet_hessian`):
        "point-dipole", or None with a taper (finite differences then)."""
        return "point-dipole" if self.taper is None else None

    def describe(self):
        if self.cutoff is None:
            return self.name
        smooth = "" if self.taper is None else f", smooth over the last {self.taper:g} mm"
        return f"{self.name} (cutoff {self.cutoff:g} mm{smooth})"

    def stiffness(self, state):
        """Per magnet: sum over the others of 12 mu0/4pi |m_i| |m_j| / r^5 x 2 (the curvature of a
        dipole pair's energy along r is at most 12 mu0/4pi m^2 / r^5; doubled for the torque coupling)."""
        out = np.zeros(len(state.positions))
        idx = np.asarray(state.magnets)
        if idx.size < 2:
            return out
        p = state.positions[idx]
        m = np.linalg.norm(state.dipoles[idx], axis=1)
        r = np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1))
        np.fill_diagonal(r, np.inf)
        out[idx] = (24.0 * MU0_4PI * m[:, None] * m[None, :] / np.maximum(r, 1e-12) ** 5).sum(1)
        return out

    def __repr__(self):
        return f"Dipoles(cutoff={self.cutoff})" if self.taper is None else \
            f"Dipoles(cutoff={self.cutoff}, taper={self.taper})"


from .dipole_list import LIST_MIN, DipoleVerletList, listed_energy_forces  # noqa: E402  (uses _pair above)
