"""A relaxation whose one big move crossed an instability (issue 17, item 6; docs/stability.md).

A relaxation from a *stable* start cannot see the bifurcation its jump
crosses: the start's Hessian is positive definite, the end's too, yet in
between the energy curved downward and the solver chose a branch by the way it
happened to travel. On the stability map's S2 step (the compact lattice's
wall moved from 0.5 to 2.5 x the buckling displacement in one increment) the
exact solver's jump lands on a buckled minimum 0.235 mJ above the state that
20 small increments reach, and says "minimum".

The check (:func:`check_jump`, run by ``relax()`` after a converged relaxation
with ``escape=True``, from a start away from equilibrium): where some atom moved
more than ``JUMP_BONDS`` mean rest bond lengths, the reduced Hessian of the end load is factorized at the
fractions ``JUMP_POINTS`` of the straight segment from start to end (rigid
bodies by their poses). A negative pivot (Sylvester: a negative eigenvalue) at
any of them means the jump crossed an
instability: :class:`~magase.errors.BranchJumpWarning`, naming the lowest
eigenvalue found there. Measured (docs/stability.md): S2's jump dips to
-0.0036 N/mm at its middle (start +0.048, end +0.042); the 20 small increments
of the same path never go below +0.0012 and move no node by more than 0.96 mm
(< 2 bonds of 1.5 mm): not checked, silent.

What it does not see: a jump whose straight segment stays convex although the
solver's actual path did not (the check samples the segment, not the path);
relaxations with ``escape=False`` (the protocols' trial increments, which
detect snaps and bifurcations themselves and bisect to them) and starts at
equilibrium (a saddle the solver leaves along its lowest mode: the protocols'
branch choice at a bifurcation); terms without a Hessian.
"""
from __future__ import annotations

import warnings

import numpy as np

from .errors import BranchJumpWarning

JUMP_BONDS = 2.0  # a move larger than this many mean rest bond lengths is checked
JUMP_POINTS = (0.5, 0.25, 0.75)  # fractions of the segment sampled (the middle first: it stops there if negative)


def jump_start(atoms):
    """The start as relax() sees it (grips put in place): (planar positions (N, 2), a copy; its largest
    generalized force N). The forces are the solver's first evaluation (the calculator caches them)."""
    from .solvers.coordinates import Coordinates
    atoms.set_positions(atoms.get_positions(), apply_constraint=True)
    co = Coordinates(atoms)
    return np.array(atoms.positions[:, :2]), float(co.fmax(co.forces())) if co.m else 0.0


def segment_points(coords, start, end, ts):
    """Planar positions (N, 2) at fractions ``ts`` of the straight segment from ``start`` to ``end`` (N, 2):
    free atoms linearly, rigid bodies by their poses (centroid and angle linearly), so bodies stay rigid."""
    start, end = np.asarray(start, float)[:, :2], np.asarray(end, float)[:, :2]
    out = []
    for t in ts:
        p = np.ascontiguousarray((1.0 - t) * start + t * end)
        if coords.fix is not None and coords.K:
            b = coords.fix.bodies
            (c0, a0), (c1, a1) = b.poses(start), b.poses(end)
            da = (a1 - a0 + np.pi) % (2.0 * np.pi) - np.pi
            b.place(p, (1.0 - t) * c0 + t * c1, a0 + t * da)
        out.append(p)
    return out


def largest_move(model, start, end):
    """(largest atom move mm, mean rest bond length mm) between ``start`` and ``end``."""
    d = float(np.sqrt(((np.asarray(end)[:, :2] - np.asarray(start)[:, :2]) ** 2).sum(1)).max())
    r0 = np.asarray(getattr(model, "bond_r0", ()), float)
    return d, float(r0.mean()) if r0.size else 0.0


def check_jump(atoms, start, fmax, solver="exact", ts=JUMP_POINTS, stacklevel=3):
    """Warn :class:`BranchJumpWarning` if the relaxation of ``atoms`` from ``start`` (:func:`jump_start`) to
    its current state moved an atom by more than JUMP_BONDS mean bond lengths and the reduced Hessian (the
    end's load) has a negative eigenvalue somewhere on the straight segment between them. Not checked: a
    start already at equilibrium (generalized force below 10 x ``fmax``: a saddle the solver steps off along
    its lowest mode, as the protocols do at a bifurcation). Returns (t, lowest eigenvalue N/mm) where it
    warned, else None."""
    from .solvers.coordinates import Coordinates
    from .solvers.factor import factor
    from .solvers.hessian import HessianAssembler, missing_hessians
    from .solvers.stability import lowest_modes
    start, f_start = start
    model = getattr(atoms.calc, "model", None)
    if model is None or f_start < 10.0 * fmax or missing_hessians(atoms.calc):
        return None
    move, bond = largest_move(model, start, atoms.positions)
    if not bond or move <= JUMP_BONDS * bond:
        return None
    co = Coordinates(atoms)
    if co.m == 0:
        return None
    end = co.positions()
    asm = HessianAssembler(co, atoms.calc)
    hit = None
    try:
        for t, p in zip(ts, segment_points(co, start, end, ts)):
            H = asm.reduced(p)
            if factor(H, 0.0)[1] > 0:  # a negative pivot: a negative eigenvalue (Sylvester)
                hit = (float(t), H)
                break
    finally:
        asm.reduced(end)  # the terms' tables back at the end state
    if hit is None:
        return None
    w, _ = lowest_modes(hit[1], k=1)
    lam = float(w[0]) if len(w) else float("nan")
    warnings.warn(f"relax(solver={solver!r}): one relaxation moved atoms by {move / bond:.0f} bond lengths across "
                  f"an instability (the Hessian along the way from start to end has a negative eigenvalue, "
                  f"{lam:.2g} N/mm at {hit[0]:g} of the way): the branch reached may not be the one a loading "
                  "path takes; apply the load in smaller increments or run a protocol (PathFollower)",
                  BranchJumpWarning, stacklevel=stacklevel)
    return hit[0], lam
