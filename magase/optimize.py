"""RigidBodyFilter for ASE's optimizers, with the warnings of :mod:`magase.pitfalls`.

``FIRE(RigidBodyFilter(atoms))`` run by hand bypasses :func:`magase.solvers.relax`,
which warns of FIRE / BFGS / plain L-BFGS on a slender structure. ASE's
``Optimizer.__init__`` calls the filter's ``__ase_optimizable__`` once, with the
optimizer as its caller's ``self``: that is where this subclass looks at which
optimizer it is handed to and warns (:class:`~magase.errors.SlenderStructureWarning`)
as ``relax`` would (docs/stability.md), once per optimizer, at no cost per step.
The filter itself lives in :mod:`magase.solvers.filter` (used by ``relax``, no warning
there: ``relax`` warns itself).
"""
from __future__ import annotations

import sys

from .pitfalls import warn_slender
from .solvers.filter import RigidBodyFilter as _Filter

__all__ = ["RigidBodyFilter", "optimizer_solver_name"]

# ASE's optimizer classes (exact types: PreconLBFGS, PreconFIRE and magase's SparseNewton are not these)
_NAMES = {"FIRE": "fire", "FIRE2": "fire2", "BFGS": "bfgs", "LBFGS": "lbfgs"}


def optimizer_solver_name(opt):
    """relax()'s name of an ASE optimizer instance of one of the slow classes (ase.optimize), else None."""
    cls = type(opt)
    if not cls.__module__.startswith("ase.optimize"):
        return None
    return _NAMES.get(cls.__name__)


class RigidBodyFilter(_Filter):
    __doc__ = _Filter.__doc__

    def __ase_optimizable__(self):
        from ase.optimize.optimize import Optimizer
        frame = sys._getframe(1)
        for _ in range(4):  # Optimizer.__init__ (the optimizer is its self); a subclass's __init__ above it
            if frame is None:
                break
            opt = frame.f_locals.get("self")
            if isinstance(opt, Optimizer):
                name = optimizer_solver_name(opt)
                if name is not None:
                    warn_slender(getattr(self.atoms.calc, "model", None), name, stacklevel=5)
                break
            frame = frame.f_back
        return super().__ase_optimizable__()
