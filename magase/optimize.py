"""RigidBodyFilter: minimize in generalized coordinates (free atoms + x, y, theta per body).

With FixRigid alone an optimizer sees a body's force spread over its atoms
(mass-weighted), so a body with many atoms looks converged long before its
net force is small, and it moves slowly. This filter, in the pattern of
ASE's cell filters, hands the optimizer one row per free atom and one row per
rigid body: (cx, cy, L theta) with generalized force (Fx, Fy, tau / L), where
L is the body's radius of gyration, so every row is in mm and N and ``fmax``
means the same thing for atoms and bodies. Restricted bodies (FixRigid dof)
have the forbidden components zeroed; other constraints (FixPlanar, grips)
still act on the free atoms.

    opt = FIRE(RigidBodyFilter(atoms), ...)
"""
from __future__ import annotations

import numpy as np
from ase.filters import OptimizableFilter

from .constraints import FixRigid


class RigidBodyFilter:
    def __init__(self, atoms):
        self.atoms = atoms
        fixes = [c for c in atoms.constraints if isinstance(c, FixRigid)]
        if len(fixes) > 1:
            raise ValueError("RigidBodyFilter supports one FixRigid constraint per Atoms")
        self.fix = fixes[0] if fixes else None
        self.others = [c for c in atoms.constraints if not isinstance(c, FixRigid)]
        n = len(atoms)
        if self.fix is None:
            self.free = np.arange(n)
            self.K = 0
        else:
            b = self.fix.bodies
            inbody = np.zeros(n, bool)
            inbody[b.order] = True
            self.free = np.flatnonzero(~inbody)
            self.K = b.n_bodies
            W = np.bincount(b.body_of, weights=b.w, minlength=self.K)
            I = np.bincount(b.body_of, weights=b.w * (b.ref**2).sum(1), minlength=self.K)
            self.L = np.sqrt(np.where(I > 0, I / W, 1.0))
            # allowed components of each body's generalized force
            mask = np.ones((self.K, 3))
            mask[self.fix.tmask == 0, :2] = 0.0
            mask[self.fix.rmask == 0, 2] = 0.0
            self.mask = mask

    def __len__(self):
        return len(self.free) + self.K

    def __ase_optimizable__(self):
        return OptimizableFilter(self)

    def iterimages(self):
        yield self.atoms

    def get_positions(self):
        out = np.zeros((len(self), 3))
        out[: len(self.free)] = self.atoms.positions[self.free]
        if self.K:
            c, th = self.fix.poses(self.atoms)
            prev = getattr(self, "_th_prev", None)
            if prev is not None:  # unwrap: theta is a coordinate, not an angle modulo 2 pi
                th = prev + np.angle(np.exp(1j * (th - prev)))
            self._th_prev = th
            out[len(self.free):, :2] = c
            out[len(self.free):, 2] = th * self.L
        return out

    def set_positions(self, new, **kwargs):
        new = np.asarray(new, float)
        pos = self.atoms.positions.copy()
        pos[self.free] = new[: len(self.free)]
        if self.K:
            c0, th0 = self.fix.poses(self.atoms)
            g = new[len(self.free):]
            c = c0 + (g[:, :2] - c0) * self.mask[:, :2]
            if (self.fix.tmask == 1).any():
                one = self.fix.tmask == 1
                d = (c[one] - c0[one])
                c[one] = c0[one] + (d * self.fix.tdir[one]).sum(1)[:, None] * self.fix.tdir[one]
            th = th0 + (g[:, 2] / self.L - th0) * self.mask[:, 2]
            self.fix.bodies.place(pos, c, th)
            self.fix._rotate_dipoles(self.atoms, np.angle(np.exp(1j * (th - th0))))
        for con in self.others:
            con.adjust_positions(self.atoms, pos)
        self.atoms.set_positions(pos, apply_constraint=False)

    def get_forces(self, **kwargs):
        f = self.atoms.get_forces(apply_constraint=False)
        for con in self.others:
            con.adjust_forces(self.atoms, f)
        out = np.zeros((len(self), 3))
        out[: len(self.free)] = f[self.free]
        if self.K:
            b = self.fix.bodies
            c, _ = self.fix.poses(self.atoms)
            fo = f[b.order, :2]
            r = self.atoms.positions[b.order, :2] - c[b.body_of]
            F = np.zeros((self.K, 2))
            np.add.at(F, b.body_of, fo)
            tau = np.bincount(b.body_of, weights=r[:, 0] * fo[:, 1] - r[:, 1] * fo[:, 0], minlength=self.K)
            gen = np.c_[F, tau / self.L] * self.mask
            one = self.fix.tmask == 1
            if one.any():
                gen[one, :2] = (gen[one, :2] * self.fix.tdir[one]).sum(1)[:, None] * self.fix.tdir[one]
            out[len(self.free):] = gen
        return out

    def get_potential_energy(self, force_consistent=False):
        return self.atoms.get_potential_energy(force_consistent=force_consistent)
