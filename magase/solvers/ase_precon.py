"""SpringPrecon: magase's spring Hessian as an ``ase.optimize.precon`` preconditioner.

ASE's :class:`~ase.optimize.precon.PreconLBFGS` and
:class:`~ase.optimize.precon.PreconFIRE` take a preconditioner P ~ Hessian and
step along P^-1 F. Their default (``Exp``) guesses P from interatomic
distances; here the springs' Hessian is known exactly (Gauss-Newton, in the
rigid-body coordinates of :class:`~magase.solvers.filter.RigidBodyFilter`), so
a slender beam's soft bending modes are as easy as its stiff stretching ones::

    from ase.optimize.precon import PreconLBFGS
    PreconLBFGS(RigidBodyFilter(atoms), precon=SpringPrecon(), maxstep=0.5).run(fmax=1e-6)  # mm

P is re-assembled and re-factored (sparse LU) when some atom has moved more
than ``refresh_mm`` since the last factorization, since the springs' stiffness
turns with the bonds; in between it is reused (ASE calls ``make_precon`` every
step).
"""
from __future__ import annotations

import numpy as np
from ase.optimize.precon.precon import Precon
from scipy.sparse.linalg import splu

from ..errors import ParameterError
from .filter import RigidBodyFilter
from .precon import filter_preconditioner


class SpringPrecon(Precon):
    """Spring-Hessian preconditioner for ASE's Precon optimizers (see module docstring).

    refresh_mm : mm, largest atom move since the last factorization before P is rebuilt (default 0.5).
    shift : relative diagonal shift that keeps P definite for a floating structure (default 1e-6).
    """

    def __init__(self, refresh_mm=0.5, shift=1e-6):
        if not refresh_mm > 0:
            raise ParameterError(f"SpringPrecon: refresh_mm must be > 0 (mm), got {refresh_mm!r}")
        if not shift > 0:
            raise ParameterError(f"SpringPrecon: shift must be > 0, got {shift!r}")
        self.refresh_mm, self.shift = float(refresh_mm), float(shift)
        self.P = self._lu = self._at = None
        self.n_factor = 0

    def make_precon(self, atoms, reinitialize=None):
        if not isinstance(atoms, RigidBodyFilter):
            raise ParameterError("SpringPrecon works in rigid-body coordinates: give the optimizer "
                                 f"RigidBodyFilter(atoms), not {type(atoms).__name__}")
        pos = atoms.atoms.positions
        stale = (self.P is None or reinitialize or self._at is None or self._at.shape != pos.shape
                 or np.sqrt(((pos - self._at) ** 2).sum(1)).max() > self.refresh_mm)
        if stale:
            self.P = filter_preconditioner(atoms, self.shift)
            self._lu = splu(self.P, permc_spec="MMD_AT_PLUS_A")
            self._at = pos.copy()
            self.n_factor += 1
        return self.P

    def Pdot(self, x):
        return self.P @ x

    def solve(self, x):
        return self._lu.solve(np.asarray(x, float).reshape(-1))

    def copy(self):
        return SpringPrecon(self.refresh_mm, self.shift)

    def asarray(self):
        return self.P.toarray()
