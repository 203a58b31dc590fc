"""The linear and tangent predictors: a start for a relaxation whose load has just moved.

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

:func:`tangent_step` is the same first-order prediction taken where the structure
stood before the load moved (the Hessian there, positive definite at a stable
state, and the load derivative of the forces): a pin moved 1 mm past elastomer
0.2 mm across crushes it, the Hessian at the moved state is indefinite and the
linear step is refused. Measured on the S4 chain (lc 0.5, first six 1 mm
increments): 115 Newton steps and 184 factorizations against 274 and 482 from
the moved state; the first increment's start releases 0.04 mJ against 421 mJ.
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
    try:
        g = -co.forces()
        H = HessianAssembler(co, atoms.calc).reduced(pos)
    except (NonFiniteError, CoincidentMagnetsError):  # magnets touching: no Hessian, no prediction
        return None
    lu, neg = ExactNewton.factor(H, 1e-12 * (float(np.abs(H.diagonal()).mean()) or 1.0))
    if lu is None or neg:
        return None
    p = -lu.solve(g)
    big = co.fmax(p)
    if big > max_step:
        p *= max_step / big
    return _moved_if_lower(atoms, co, pos, p, e0, model, inverted)


def _moved_if_lower(atoms, co, pos, p, e_ref, model, inverted):
    """Move by the step p from ``pos``; its energy if below ``e_ref`` with no more than ``inverted``
    triangles inside out, else None with the atoms back at ``pos``."""
    try:
        co.set(co.move(pos, p))
        e1 = float(atoms.get_potential_energy())
    except (NonFiniteError, CoincidentMagnetsError):
        e1 = np.inf
    if not e1 < e_ref or (model is not None and inverted_triangles(model, atoms.positions).size > inverted):
        co.restore(pos)
        return None
    return e1


def tangent_step(atoms, set_value, v_from, v_to, max_step=0.5):
    """The tangent predictor of a load step: ``atoms`` at (or near) an equilibrium at load ``v_from``
    are carried to the first-order solution at ``v_to``,

        p = -H^-1 (g + (v_to - v_from) dg/dv),

    with H the exact reduced Hessian at the start (positive definite there, so no crushed state's
    indefiniteness) and dg/dv the load derivative of the gradient at fixed coordinates (central
    differences of ``set_value`` over 1e-3 of the step: forces only). Where :func:`linear_step`
    solves at the moved state -- a pin moved 1 mm past elastomer 0.2 mm across crushes it, H there
    is indefinite and the start is refused -- this solves where the structure is. Returns the
    energy (mJ) at the prediction, or None with the atoms at the plain moved state (the start, load
    at ``v_to``) where a term has no Hessian, H is not positive definite, a row would move more than
    twice the load's own travel plus ``max_step`` mm (a soft mode: near a bifurcation the tangent is
    long along it and could carry the state onto another branch unseen), or the prediction does not
    lower the energy of the plain move or turns a triangle inside out."""
    def load(v):
        set_value(v)
        atoms.set_positions(atoms.get_positions(), apply_constraint=True)

    dv = float(v_to) - float(v_from)
    if missing_hessians(atoms.calc) or dv == 0.0:
        load(v_to)
        return None
    co = Coordinates(atoms)
    if co.m == 0:
        load(v_to)
        return None
    model = model_of(atoms)
    pos0 = co.positions()
    inverted = inverted_triangles(model, pos0).size if model is not None else 0
    h = 1e-3 * abs(dv)
    try:
        load(v_from)
        g0 = -co.forces()
        H = HessianAssembler(co, atoms.calc).reduced(pos0)
        load(v_from + h)
        gp = -co.forces()
        load(v_from - h)
        gm = -co.forces()
        load(v_to)
        pos1 = co.positions()
        e_moved = float(atoms.get_potential_energy())
    except (NonFiniteError, CoincidentMagnetsError):
        load(v_to)
        return None
    travel = float(np.sqrt(((pos1 - pos0) ** 2).sum(1)).max())  # how far the load itself moved atoms (a grip)
    lu, neg = ExactNewton.factor(H, 1e-12 * (float(np.abs(H.diagonal()).mean()) or 1.0))
    if lu is None or neg:
        return None
    p = -lu.solve(g0 + dv * (gp - gm) / (2.0 * h))
    if co.fmax(p) > 2.0 * travel + max_step:
        return None
    return _moved_if_lower(atoms, co, pos1, p, e_moved, model, inverted)
