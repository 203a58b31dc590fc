"""The linear predictor: one Newton step from a state whose load has just moved.

A protocol that moves a grip by a whole increment moves only the grip's atoms:
what they hold is stretched locally (the S4 chain's end block stores ~40 mJ per
mm of pin travel), contacts may be crushed, and Newton, started there, spends
tens of damped steps undoing a distortion a single linear solve predicts. Where
no secant through earlier states exists (a protocol's first increments, the
first after an event), :func:`linear_step` takes that solve: p = -H^-1 g with
the exact reduced Hessian at the moved state, accepted only where H is positive
definite (the inertia of its symmetric-mode factorization), the energy falls and
no elastic triangle turns inside out (a start with an inverted triangle would be
counted as already inverted by :func:`~magase.solvers.relax`, never flagged).
It is a start, not a solution: the solver relaxes from it.
"""
from __future__ import annotations

import numpy as np

from ..errors import CoincidentMagnetsError, NonFiniteError
from .coordinates import Coordinates
from .exact import ExactNewton
from .hessian import HessianAssembler, missing_hessians
from .inversion import inverted_triangles, model_of


def linear_step(atoms, energy_mJ=None, max_step=0.5):
    """Move ``atoms`` by one Newton step in the generalized coordinates; returns the new energy (mJ),
    or None (atoms left as they were) where a term has no Hessian, H is not positive definite, or
    the step raises the energy or inverts a triangle. energy_mJ: the current energy, if known.
    max_step: mm, the largest row move (the step is scaled down to it, as the exact solver's own:
    near a bifurcation H^-1 g is long along the soft mode and could carry the state onto another
    branch unseen)."""
    if missing_hessians(atoms.calc):
        return None
    co = Coordinates(atoms)
    if co.m == 0:
        return None
    pos = co.positions()
    model = model_of(atoms)
    inverted = inverted_triangles(model, pos).size if model is not None else 0
    e0 = float(atoms.get_potential_energy()) if energy_mJ is None else float(energy_mJ)
    g = -co.forces()
    H = HessianAssembler(co, atoms.calc).reduced(pos)
    lu, neg = ExactNewton.factor(H, 1e-12 * (float(np.abs(H.diagonal()).mean()) or 1.0))
    if lu is None or neg:
        return None
    p = -lu.solve(g)
    big = co.fmax(p)
    if big > max_step:
        p *= max_step / big
    try:
        co.set(co.move(pos, p))
        e1 = float(atoms.get_potential_energy())
    except (NonFiniteError, CoincidentMagnetsError):
        e1 = np.inf
    if not e1 < e0 or (model is not None and inverted_triangles(model, atoms.positions).size > inverted):
        co.restore(pos)
        return None
    return e1
