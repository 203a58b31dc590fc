"""A relaxation whose one big move crossed an instability (issue 17, item 6; docs/stability.md).

A relaxation from a *stable* start cannot see the bifurcation its jump
crosses: the start's Hessian is positive definite, the end's too, yet in
between the energy curved downward and the solver chose a branch by the way it
happened to travel. On the stability map's S2 step (the compact lattice's
wall moved from 0.5 to 2.5 x the buckling displacement in one increment) the
exact solver's jump lands on a buckled minimum 0.235 mJ above the state that
20 small increments reach, and says "minimum".

The check (:func:`check_jump`, run by ``relax()`` after a converged
relaxation with ``escape=True``): where some atom moved more than
``JUMP_BONDS`` mean rest bond lengths, the reduced Hessian of the end load is
factorized at the fractions ``JUMP_POINTS`` of the straight segment from start
to end (rigid bodies by their poses). A negative pivot (Sylvester: an
eigenvalue below -JUMP_TOL x the mean diagonal) at any of them means the jump
crossed an instability: :class:`~magase.errors.BranchJumpWarning`, naming the
lowest eigenvalue there. Measured (docs/stability.md): S2's jump dips to
-0.0036 N/mm at its middle (start +0.048, end +0.042; 0.03 s CPU against the
0.3 s relaxation); the 20 small increments of the same path never go below
+0.0012 and move no node by more than 0.96 mm (< 2 bonds): silent.

It checks load steps only: a start out of balance where the load moved and in
equilibrium elsewhere. Not checked: a start at equilibrium (a saddle the
solver leaves along its lowest mode: the protocols' branch choice at a
bifurcation); a start at the rest shape (springs unstressed: the built
structure with its magnets switched on, the scenes' built lattices); a start
out of balance almost everywhere (more than LOAD_STEP_SHARE of the rows: a
shape made by hand, the README's U-bent beam 99.5 %, S1's releases, S4's
affinely stretched settle; S2's wall step and the strut's grip step: 3 %).
Those move by tens of bond lengths across negative curvature of the straight
segment with no loading path implied, and would warn on every run. Nor:
relaxations with ``escape=False`` and the protocols' increments (inside
:func:`expected`: the PathFollower detects snaps and bifurcations itself and
bisects to them); terms without a Hessian; a jump whose straight segment stays
convex although the solver's own path did not (the segment is sampled, not
the path).
"""
from __future__ import annotations

import warnings
from contextlib import contextmanager

import numpy as np

from .errors import BranchJumpWarning

JUMP_BONDS = 2.0  # a move larger than this many mean rest bond lengths is checked
JUMP_POINTS = (0.5, 0.25, 0.75)  # fractions of the segment sampled (the middle first: it stops there if negative)
JUMP_TOL = 1e-8  # eigenvalues below -JUMP_TOL x mean |diagonal| count as negative (as solvers.stability.analyse)
_expected = [0]  # depth of expected() blocks


@contextmanager
def expected():
    """Relaxations inside this block jump on purpose (a scene's settle or release from a built shape, where
    the state reached *is* the question): not checked, not warned."""
    _expected[0] += 1
    try:
        yield
    finally:
        _expected[0] -= 1


def checking():
    """False inside :func:`expected`."""
    return _expected[0] == 0


STRESS_FREE_MJ = 1e-12  # springs' energy (mJ) at or below which a start is the rest shape
LOAD_STEP_SHARE = 0.5  # a load step: at most this share of the rows out of balance (|f| > 10 fmax) at the start


def jump_start(atoms, fmax):
    """The start as relax() sees it (grips put in place): (planar positions (N, 2), a copy; its largest
    generalized force N; True if the springs are at rest there; the share of rows with a generalized force
    above 10 x ``fmax``). The forces are the solver's first
    evaluation (the calculator caches them)."""
    from .solvers.coordinates import Coordinates
    atoms.set_positions(atoms.get_positions(), apply_constraint=True)
    co = Coordinates(atoms)
    g = co.row_norms(co.forces()) if co.m else np.zeros(1)
    springs = (getattr(atoms.calc, "results", None) or {}).get("term_energies", {}).get("springs")
    at_rest = springs is not None and abs(float(springs)) <= STRESS_FREE_MJ
    return np.array(atoms.positions[:, :2]), float(g.max()), at_rest, float((g > 10.0 * fmax).mean())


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


def lowest_eigenvalue(H, tol):
    """Lowest eigenvalue (N/mm) of H, known to be below -tol: shift-invert from a shift below the whole
    spectrum (found by the inertia of H - s I, s = -tol x 10^k), where the nearest eigenvalue is the lowest."""
    from .solvers.factor import factor
    from .solvers.stability import lowest_modes
    lam = tol
    for _ in range(16):
        lam *= 10.0
        f, neg = factor(H, lam)
        if neg == 0 and f is not None:
            w, _ = lowest_modes(H, k=1, lu=f, shift=-lam)
            return float(w[0]) if len(w) else float("nan")
    return float("nan")


def check_jump(atoms, start, fmax, solver="exact", ts=JUMP_POINTS, stacklevel=3):
    """Warn :class:`BranchJumpWarning` if the relaxation of ``atoms`` from ``start`` (:func:`jump_start`) to
    its current state moved an atom by more than JUMP_BONDS mean bond lengths and the reduced Hessian (the
    end's load) has a negative eigenvalue somewhere on the straight segment between them. Not checked: a
    start already at equilibrium (generalized force below 10 x ``fmax``: a saddle the solver steps off along
    its lowest mode, as the protocols do at a bifurcation) and a start at the rest shape (springs unstressed:
    the loads switched on at once on the built structure, relax()'s question "where does it go", not a load
    step from a loaded state), and a start out of balance almost everywhere (more than LOAD_STEP_SHARE of the
    rows: a shape made by hand, e.g. the README's U-bent beam, 99.5 %; a load step from an equilibrium is
    out of balance only where the load moved: S2's wall step 3 %, the strut's grip step 3 %).
    Returns (t, lowest eigenvalue N/mm) where it warned, else None."""
    from .solvers.coordinates import Coordinates
    from .solvers.factor import factor
    from .solvers.hessian import HessianAssembler, missing_hessians
    start, f_start, at_rest, share = start
    model = getattr(atoms.calc, "model", None)
    if model is None or at_rest or f_start < 10.0 * fmax or share > LOAD_STEP_SHARE or \
            missing_hessians(atoms.calc):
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
            tol = JUMP_TOL * (float(np.abs(H.diagonal()).mean()) or 1.0)
            if factor(H, tol)[1] > 0:  # a negative pivot of H + tol I: an eigenvalue below -tol (Sylvester)
                hit = (float(t), H, tol)
                break
    finally:
        asm.reduced(end)  # the terms' tables back at the end state
    if hit is None:
        return None
    lam = lowest_eigenvalue(hit[1], hit[2])
    warnings.warn(f"relax(solver={solver!r}): one relaxation moved atoms by {move / bond:.0f} bond lengths across "
                  f"an instability (the Hessian along the way from start to end has a negative eigenvalue, "
                  f"{lam:.2g} N/mm at {hit[0]:g} of the way): the branch reached may not be the one a loading "
                  "path takes; apply the load in smaller increments or run a protocol (PathFollower)",
                  BranchJumpWarning, stacklevel=stacklevel)
    return hit[0], lam
