"""RigidBodyFilter: ASE's optimizers in the generalized coordinates.

ASE optimizers move an (R, 3) array and read back (R, 3) forces. This filter
(the pattern of ASE's cell filters) lays the coordinates of
:class:`~magase.solvers.coordinates.Coordinates` out one row per free atom
(x, y, 0), per roller or sliding grip (s, 0, 0) and per rigid body
(cx, cy, L theta), unused slots held at zero, so ``fmax`` and ``maxstep`` mean
the same thing (N, mm) for atoms, grips and bodies. Held and prescribed atoms
have no row.

    opt = FIRE(RigidBodyFilter(atoms), ...)

Steps are applied as increments from the current positions
(:meth:`Coordinates.move`), so bodies stay rigid to round-off and grips are
honoured exactly. A grip's prescribed place acts when the filter is made (a
grip moved later needs a new filter, as every protocol increment makes).
"""
from __future__ import annotations

import numpy as np
from ase.filters import OptimizableFilter

from .coordinates import Coordinates


class RigidBodyFilter:
    def __init__(self, atoms, coords=None):
        self.atoms = atoms
        if coords is None:  # a grip moved since the last step acts only when positions are set
            atoms.set_positions(atoms.get_positions(), apply_constraint=True)
        self.coords = Coordinates(atoms) if coords is None else coords
        co = self.coords
        self.fix, self.K, self.L = co.fix, co.K, co.L
        self.free = co.free
        self._flat = 3 * co.rows + co.slots  # place of each coordinate in the (R, 3) layout
        self._q = self._start()

    def _start(self):
        co = self.coords
        q = np.zeros(co.m)
        nf = co.free.size
        q[:2 * nf] = self.atoms.positions[co.free, :2].reshape(-1)
        if co.body_k.size:
            c, th = co.fix.bodies.poses(self.atoms.positions)
            pose = np.c_[c, th * co.L]
            q[co.n_linear:] = (pose[co.body_k] * co.body_v).sum(1)
        return q

    def __len__(self):
        return self.coords.n_rows

    def __ase_optimizable__(self):
        return OptimizableFilter(self)

    def iterimages(self):
        yield self.atoms

    def _rows(self, v):
        out = np.zeros((len(self), 3))
        out.reshape(-1)[self._flat] = v
        return out

    def get_positions(self):
        return self._rows(self._q)

    def set_positions(self, new, **kwargs):
        q = np.asarray(new, float).reshape(-1)[self._flat]
        co = self.coords
        co.set(co.move(co.positions(), q - self._q))
        self._q = q

    def get_forces(self, **kwargs):
        return self._rows(self.coords.forces())

    def get_potential_energy(self, force_consistent=False):
        return self.atoms.get_potential_energy(force_consistent=force_consistent)
