"""Lattice springs: U = sum_b k_b (r_b - r0_b)^2 (paper eq. 1; LAMMPS bond_style harmonic)."""
from __future__ import annotations

import numba
import numpy as np

from .base import State, Term, _Identity, frozen, key_of
from .blocks import pair_triplets, radial_blocks


@numba.njit(cache=True)
def spring_energy_forces(pos, bi, bj, k, r0, forces):
    """Energy (mJ) of harmonic bonds (bi[b], bj[b]); adds forces (N) into ``forces`` (N, 2).

    U = sum k (r - r0)^2, f_i = -2 k (r - r0) (x_i - x_j) / r. A bond of zero
    length has no direction: it contributes its energy but no force. Separate
    int32 index arrays stream faster than an (B, 2) int64 table (4.5 against
    5.6 ns per bond at 3e6 bonds).
    """
    e = 0.0
    for b in range(bi.shape[0]):
        i = bi[b]
        j = bj[b]
        dx = pos[i, 0] - pos[j, 0]
        dy = pos[i, 1] - pos[j, 1]
        r = np.sqrt(dx * dx + dy * dy)
        dr = r - r0[b]
        e += k[b] * dr * dr
        if r > 0.0:
            s = -2.0 * k[b] * dr / r
            forces[i, 0] += s * dx
            forces[i, 1] += s * dy
            forces[j, 0] -= s * dx
            forces[j, 1] -= s * dy
    return e


@numba.njit(cache=True)
def bond_strains(pos, bonds, r0):
    """Engineering strain (r - r0) / r0 of every bond."""
    out = np.empty(bonds.shape[0])
    for b in range(bonds.shape[0]):
        dx = pos[bonds[b, 0], 0] - pos[bonds[b, 1], 0]
        dy = pos[bonds[b, 0], 1] - pos[bonds[b, 1], 1]
        out[b] = np.sqrt(dx * dx + dy * dy) / r0[b] - 1.0
    return out


class Springs(Term):
    """The model's bonds as harmonic springs (k in N/mm, r0 in mm)."""

    name = "springs"

    def bind(self, model):
        if len(model.positions) >= 2**31:
            raise ValueError("more than 2^31 atoms: int32 bond indices would overflow")
        # frozen copies: an in-place edit raises (it would not reach the cache key); assign
        # new arrays to change k or r0 (shape locking), which the key sees
        self.bonds = frozen(model.bonds, np.int64)  # (B, 2), for Hessians and tools
        self.bi = frozen(model.bonds[:, 0], np.int32)
        self.bj = frozen(model.bonds[:, 1], np.int32)
        self.k = frozen(model.bond_k)
        self.r0 = frozen(model.bond_r0)

    def compute(self, state: State) -> float:
        return spring_energy_forces(state.positions, self.bi, self.bj, self.k, self.r0, state.forces)

    hessian_kind = "atoms"
    preconditions = True

    def hessian(self, state: State, gauss_newton=False):
        """Bond blocks 2k [u u^T + (1 - r0/r)(I - u u^T)]; ``gauss_newton`` clamps the second
        (geometric) part of compressed bonds at 0, which keeps the matrix positive semidefinite."""
        d = state.positions[self.bonds[:, 0]] - state.positions[self.bonds[:, 1]]
        r = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-300)
        dU = 2 * self.k * (r - self.r0)
        if gauss_newton:
            dU = np.clip(dU, 0.0, None)
        return pair_triplets(self.bonds[:, 0], self.bonds[:, 1], radial_blocks(d, r, dU, 2 * self.k))


    def parameters(self):
        return {"bonds": getattr(self, "bonds", None), "k": getattr(self, "k", None),
                "r0": getattr(self, "r0", None)}

    def state_key(self):
        # key_of(parameters()) in short, on every evaluation: the bound arrays are frozen, so the
        # same objects are the same values; anything else (a new writeable array) goes the long way
        # the same key object while the same frozen arrays are bound: the calculator's comparison
        # then stops at `is` (a fresh key per call cost three Python-level __eq__ calls)
        a = (getattr(self, "bonds", None), getattr(self, "k", None), getattr(self, "r0", None))
        if (type(a[0]) is np.ndarray and type(a[1]) is np.ndarray and type(a[2]) is np.ndarray
                and not (a[0].flags.writeable or a[1].flags.writeable or a[2].flags.writeable)):
            key = getattr(self, "_key", None)
            if key is None or key[0].obj is not a[0] or key[1].obj is not a[1] or key[2].obj is not a[2]:
                key = self._key = (_Identity(a[0]), _Identity(a[1]), _Identity(a[2]))
            return key
        return key_of(self.parameters())
