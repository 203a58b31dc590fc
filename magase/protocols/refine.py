"""Sub-increments for a load increment whose relaxation turned triangles inside out.

A spring network stores no energy in a triangle's orientation, so one large
load step can carry Newton into a spurious minimum with elastic triangles
inside out (:mod:`magase.solvers.inversion`: status "inverted") where smaller
steps follow the elastomer's own path (measured on the S4 chain at lc 0.2 mm:
one 1 mm pull of the pin inverts 53 triangles of the end block, four 0.25 mm
pulls none). :func:`refine_increment` retries such an increment from the last
good state in two halves, halving again where a half inverts, down to
1 / 2**depth of the step; every sub-increment is an increment of the
:class:`~magase.protocols.branches.PathFollower` (bifurcation and snap tests,
events, its memory of the branch), so refining hides no snap. Only when even
the smallest sub-step inverts is the increment recorded as inverted: then the
load is carried on to the increment's value from the inverted state, and the
row says "inverted" if the chain has more triangles inside out than at the
last good state (a genuine self-penetration stays a recorded failure). The
increments after such a failure are not refined (each would redo the whole
descent from the last good state: 921 Newton steps measured at lc 0.2) until one
ends at a checked minimum again.

The step size adapts: the increment after one that needed sub-steps of 1/2**d
starts with them (no inverted first try); after ``hold`` clean increments in a row
it starts one level coarser, so a path leaves the refinement where it is no
longer needed; each coarser level that inverts again doubles ``hold`` (measured at
lc 0.2: a failed coarser try costs 77-155 Newton steps, an increment at the level
that holds 4).

What the row records (``rel.refinement``, :meth:`Protocol._row`): ``substeps``
(sub-relaxations that reached their load), ``refine_depth`` (the finest level
used: the step / 2**depth), ``inverted_tries`` (relaxations that inverted and
were discarded); ``steps`` and ``relax_s`` then count every relaxation of the
increment, discarded ones included.
"""
from __future__ import annotations

from .branches import _restore, _snapshot


def inverted_count(atoms):
    """How many of the model's triangles are inside out at the atoms' positions (0 without a model)."""
    from ..solvers.inversion import inverted_triangles, model_of
    model = model_of(atoms)
    return 0 if model is None else int(inverted_triangles(model, atoms.positions).size)


WATCH_EVERY, WATCH_PERSIST = 10, 4  # Newton steps between counts; counts in a row that end a try


def inversion_watch(atoms, before, every=WATCH_EVERY, persist=WATCH_PERSIST):
    """A relax() callback that stops a Newton relaxation once more triangles than ``before`` have
    been inside out at ``persist`` counts in a row, ``every`` steps apart: a try that ends inverted
    is refined anyway, and at lc 0.2 such tries ran 100-500 steps each. Stopped early, the try is
    marked "inverted" by :func:`mark_inverted`; a try that is inside out for fewer steps and
    recovers runs on (a wrongly stopped try costs sub-steps, never a wrong state)."""
    seen = [0]

    def check(newton):
        if newton.nsteps == 0 or newton.nsteps % every:
            return False
        seen[0] = seen[0] + 1 if inverted_count(atoms) > before else 0
        return seen[0] >= persist
    return check


def mark_inverted(rel, atoms, before):
    """``rel`` marked "inverted" (not converged) if the atoms have more triangles inside out than
    ``before``, the count before the increment's load and predictor moved them. (relax() counts from
    the start it is given: a secant start already inside out would pass as a minimum.)"""
    n = inverted_count(atoms) - int(before)
    if n > 0 and rel.status in ("minimum", "saddle", "budget", "stall", "stopped"):
        rel.converged, rel.status = False, "inverted"
        rel.inverted_triangles = n
        if "inverted" not in rel.message:
            rel.message = (f"{rel.solver}: inverted; {n} elastic triangle(s) turned inside out by the increment "
                           "(load and predictor included): a spring network's spurious minimum, not an "
                           "elastomer's state")
    return rel


def refine_increment(follower, i, target, base, level):
    """Run increment ``i`` (load ``target``) from ``base`` = (load, snapshot) of the last good state
    in 2**max(level, 1) sub-steps, halving again where one inverts. level 0: the whole increment
    was just tried and ended "inverted"; level > 0: the last increment needed sub-steps of
    1/2**level (``follower.level``), so this one starts with them instead of inverting first.
    Returns the relaxation at ``target`` with ``refinement`` (dict) set; sets ``follower.level``
    for the next increment (the finest level that held, one coarser after a clean increment)."""
    from ..solvers.inversion import inverted_triangles, model_of
    a = follower.p.atoms
    model = model_of(a)
    lo, snap = base
    n_base = 0 if model is None else int(inverted_triangles(model, snap["positions"]).size)
    start = max(int(level), 1)
    info = {"substeps": 0, "refine_depth": start, "inverted_tries": 0 if level else 1}
    got = _reach(follower, i, lo, snap, target, start, 2 ** start, info)
    if got.status == "inverted":  # the smallest sub-step inverts too: not a step-size artefact
        follower._release(target, None, increment=i)  # the load carried on from the inverted state
        got = follower._count(follower._relax(escape=follower.branch == "none"))
        n = 0 if model is None else int(inverted_triangles(model, a.positions).size)
        if n > n_base:
            got.converged, got.status = False, "inverted"
            got.inverted_triangles = n - n_base
            got.message = (f"{got.solver}: inverted; {n - n_base} elastic triangle(s) inside out at load "
                           f"{target:g} even in sub-increments of 1/{2 ** info['refine_depth']:d} of the step: "
                           "not a step-size artefact (the structure passes through itself, or the load is "
                           "beyond what it holds)")
        else:  # back to no more inverted than the last good state: an equilibrium, remembered as one
            follower._remember(target, got, True, smooth=False)
            follower.inside_out = True  # the next increments are not refined from the old good state
        follower.level, follower.clean = 0, 0  # nothing to gain from sub-steps that did not help
    elif level == 0 or info["inverted_tries"] > 0:  # keep the level that held
        if level and level < follower.coarsened_from:
            follower.hold *= 2  # a coarser level tried and failed: wait longer before the next try
        follower.level, follower.clean = info["refine_depth"], 0
    else:  # clean at its level: one level coarser after ``hold`` clean increments in a row
        follower.clean += 1
        if follower.clean >= follower.hold:
            follower.coarsened_from, follower.level, follower.clean = level, level - 1, 0
    got.steps, got.wall_s = follower.cost
    got.refinement = info
    return got


def _reach(follower, i, lo, snap, target, depth, parts, info):
    """From the good state ``snap`` at load ``lo``, reach ``target`` in ``parts`` equal sub-steps
    (1/2**depth of the increment), each halved again where it inverts; returns the last relaxation."""
    a = follower.p.atoms
    info["refine_depth"] = max(info["refine_depth"], depth)
    rel = None
    loads = [lo + (target - lo) * k / parts for k in range(1, parts)] + [target]
    for v in loads:
        _restore(a, snap)
        rel = follower._step(i, v)
        if rel.status == "inverted":
            info["inverted_tries"] += 1
            if depth < follower.refine_depth:
                rel = _reach(follower, i, lo, snap, v, depth + 1, 2, info)
        elif rel.converged:
            info["substeps"] += 1
        if not rel.converged:
            return rel
        lo, snap = v, _snapshot(a)
    return rel
