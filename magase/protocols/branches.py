"""Load paths through instabilities: bifurcations and limit points bracketed, branches chosen.

A quasi-static protocol relaxes after each load increment. Where the
equilibrium path turns unstable, a Newton solver started from the last state
either sits on the now-unstable branch (a symmetric structure: a saddle) or
jumps to another branch (a limit point: a snap). :class:`PathFollower` runs
each increment so that both are found, not stumbled on:

1. relax from the previous state *without* saddle escape, so the solver stays
   on the branch it was on;
2. a saddle (lowest eigenvalue < 0) means a **bifurcation** was crossed: the
   load is bisected between the last stable value and this one, each trial
   relaxed from the last stable state, until the bracket is narrower than
   ``bracket_tol``; the critical load is the bracket's middle and the mode is
   the lowest eigenvector at the unstable end. The path then continues on the
   branch asked for (``branch``): the saddle state is perturbed along the mode
   by ``perturbation_mm`` (largest atom displacement), both signs are relaxed
   (with escape), and the lower energy is kept ("lower"), or the sign "+" / "-";
3. a **snap** is an increment whose energy release (energy of the start the
   solver is given, minus the relaxed energy) is ``snap_ratio`` times that of a
   smooth increment. The start is the previous state carried to the new load by
   the secant through the last two states of the branch (``predictor``): on a
   smooth path it misses the relaxed state by O(step^2), so a smooth release
   scales as [(v - v1)(v - v0)]^2 and a small jump stands out. (Measured from the
   previous state with only the load moved, the release would include the
   load's own local distortion -- a grip moving its atoms alone stretches what
   it holds -- which can hide a snap many times smaller.) Where no secant exists
   (the first increments, right after an event) the start is the tangent
   predictor where the protocol has one (a grip: the first-order solution at
   the new load from the Hessian where the structure stood,
   :func:`~magase.solvers.linear_predictor.tangent_step`), else the previous
   state with the load moved and carried by one Newton step with the Hessian
   there where it is positive definite (the linear predictor); both miss by
   O(step^2) (release scaled as (v - v1)^4, one baseline); else the moved state
   (scaled as (v - v1)^2), each against releases of the same kind. Its limit point is bracketed by bisection: each
   trial is carried from the old branch by the same secant and has snapped when
   it lands on the branch the increment snapped to (followed back to the trial's
   load); the snap is recorded, with its energy release (the old branch carried
   to the top of the bracket, minus the new branch there), only where the new
   branch, followed back to the bracket's stable end, ends apart from the old
   one there (two branches: a jump, not a sharp bend of one branch). The bisection
   ends early at a trial that lands with a release fallen at least in proportion
   to its step: a jump does not shrink with the step, a bend's predictor miss does.

A predicted start (secant, tangent, linear) whose boundary crosses itself where the state it
came from did not is dropped for the plain move (``starts_dropped`` counts them): penalty contact
is a thin layer, and an extrapolation that moves faces by millimetres carries one through the
other to a lower energy, where the relaxation then converges (measured on the S4 chain at lc 0.2:
a slot's faces through each other, 6-14 rows a leg reported as minima).

An increment whose relaxation turns elastic triangles inside out (status "inverted": a
spring network's spurious minimum, reached by too large a step) is retried from the last good
state in halved sub-increments, each through the tests above (:mod:`.refine`).

Events are returned as dicts (kind, bracket, critical value, eigenvalues,
energy release); the mode is kept as an (N, 2) array in ``event["mode"]``.
"""
from __future__ import annotations

import numpy as np

from ..solvers import relax
from ..solvers.linear_predictor import linear_step, tangent_step


def _snapshot(atoms):
    return {k: atoms.arrays[k].copy() for k in ("positions", "dipole", "dipole_angle") if k in atoms.arrays}


def _tunnelled(atoms, before):
    """Does the atoms' boundary cross itself where it did not at ``before`` (a snapshot)? A predictor's
    extrapolation (a secant, a tangent) moves faces by millimetres at once, through the thin layer of
    penalty contact between them."""
    from ..solvers.inversion import boundary_crossings, model_of
    return bool(len(boundary_crossings(model_of(atoms), atoms.positions, since=before["positions"])))


def _restore(atoms, snap):
    for k, v in snap.items():  # in place: the calculator's cache sees the arrays change
        atoms.arrays[k][...] = v


class _Bend(Exception):
    """Raised in a snap's bisection by a trial that landed on the new branch without a jump: a bend."""


class PathFollower:
    """Runs a protocol's quasi-static increments with stability (module docstring).

    protocol : the :class:`~magase.protocols.base.Protocol` (its ``set_value``, solver settings).
    branch : "lower" (default), "+", "-" or "none" (let the solver escape saddles as it will).
    bracket_tol : load units; default 1e-3 of the first load step.
    perturbation_mm : size of the push along a critical mode (largest atom displacement, mm).
    snap_ratio : a release this many times a smooth increment's counts as a snap.
    predictor : start each relaxation from the secant extrapolation of the last two states on
        the branch (constraints re-applied: bodies stay rigid, grips in place), which leaves
        Newton a short correction instead of the whole response to the load step.
    refine_depth : an increment whose relaxation turns triangles inside out is retried in halves,
        down to 1 / 2**refine_depth of the step (:mod:`.refine`); 0: never.
    """

    def __init__(self, protocol, branch="lower", bracket_tol=None, perturbation_mm=1e-3, snap_ratio=20.0,
                 predictor=True, refine_depth=4):
        if branch not in ("lower", "+", "-", "none"):
            raise ValueError(f"branch: expected 'lower', '+', '-' or 'none', got {branch!r}")
        self.p = protocol
        self.branch, self.perturbation, self.snap_ratio = branch, float(perturbation_mm), float(snap_ratio)
        v = [x for x in protocol.values if isinstance(x, (int, float, np.number))]
        step = float(np.min(np.abs(np.diff(v)))) if len(v) > 1 and np.any(np.diff(v)) else 1.0
        self.bracket_tol = float(bracket_tol) if bracket_tol is not None else 1e-3 * step
        self.events = []
        self.smooth = []  # release / (load step)^2 of smooth increments started from the previous state
        self.smooth_secant = []  # release / [(v - v1)(v - v0)]^2 of smooth increments started by the secant
        self.smooth_linear = []  # release / (v - v1)^4 of those started by the linear predictor
        self.smooth_stretch = []  # release / (v - v1)^2 of those started by the protocol's stretch
        self.predictor = bool(predictor)
        self.refine_depth = int(refine_depth)
        self.level = 0  # sub-steps of 1/2**level the next increment starts with (protocols.refine)
        self.hold, self.clean, self.coarsened_from = 1, 0, 0  # when to try a coarser level (refine)
        self.inside_out = False  # the last refinement inverted at its finest level (refine)
        if self.refine_depth < 0:
            raise ValueError(f"refine_depth: expected an integer >= 0, got {refine_depth!r}")
        self.prev = None  # (value, snapshot, energy) of the last stable state
        self.prev2 = None  # the one before, for the secant predictor (None after an event)
        self.prev_eigs = None
        self.tangents = 0  # starts carried by the tangent predictor
        self.start_crossed = False  # the last start's predictor crossed the boundary (dropped: _start)
        self.starts_dropped = 0  # predicted starts dropped for it, trials and follow-backs included
        self.spent = [0, 0.0]  # Newton steps and wall s of the relaxations since the increment began
        self.suspects = 0  # increments suspected of a snap (each bracketed by bisection: _snap)
        self.lo_state = None  # (load, snapshot) of the bisection's last stable trial (_bisect)
        self.followed_back = {}  # load -> energy of the new branch followed back there (_landed_on)

    # ------------------------------------------------------------ pieces
    def _relax(self, escape, watch=None):
        """watch: the inverted-triangle count before the increment: a try that stays inside out
        stops early (:func:`.refine.inversion_watch`) where refinement would follow."""
        p = self.p
        cb = None
        if watch is not None and getattr(self, "watching", False) and self.refine_depth > 0 and not self.inside_out \
                and p.solver in ("exact", "auto"):
            from .refine import inversion_watch
            cb = inversion_watch(p.atoms, watch)
        rel = relax(p.atoms, p.solver, p.fmax, p.steps, p.maxstep, p.md, escape=escape,
                    progress=getattr(p, "on_step", None), callback=cb)
        self.spent[0] += int(rel.steps)
        self.spent[1] += float(rel.wall_s)
        return rel

    def _release(self, value, snap=None, increment=None):
        """Energy (mJ) at ``value`` of the previous state, the load applied, before relaxing.

        increment : apply the protocol's increment (``apply(i)``, which may do more than set the
        value) instead of ``set_value(value)`` for a load between increments."""
        a = self.p.atoms
        if snap is not None:
            _restore(a, snap)
        if increment is None:
            self.p.set_value(value)
        else:  # the increment's loads, at a sub-increment's value where it differs
            self.p.apply(increment)
            if value != self.p.values[increment]:
                self.p.set_value(value)
        a.set_positions(a.get_positions(), apply_constraint=True)
        return float(a.get_potential_energy())

    def _trial(self, value):
        """Relax at ``value`` from the last stable state (carried by the secant where there is one)
        without escape: (relaxation, release, scale) -- :meth:`_start`."""
        v1, snap, _ = self.prev
        e_start, scale = self._start(value, self._release(value, snap), base=(v1, snap))
        rel = self._relax(escape=False)
        return rel, e_start - rel.energy_mJ, scale

    def _start(self, value, e_moved, base=None):
        """Carry the state (the load already at ``value``, energy ``e_moved``) by the secant predictor,
        else the tangent from ``base`` = (load, snapshot) where the atoms stood before the load moved
        (protocols with ``tangent_predictor``), else the linear predictor, else the protocol's stretch;
        returns (energy of the start, scale): scale ("secant", (v - v1)(v - v0)), ("linear", (v - v1)^2),
        ("stretch", v - v1) or ("plain", v - v1). (The tangent and the linear predictor both miss by
        O(dv^2) and share a baseline.) A start whose boundary crosses itself where the moved state's did
        not is dropped for the next (:meth:`_kept`)."""
        moved = _snapshot(self.p.atoms)
        self.start_crossed = False
        dv = 0.0 if self.prev is None else float(value - self.prev[0])
        if self._predict(value):
            if self._kept(moved, moved):
                v1, v0 = self.prev[0], self.prev2[0]
                return float(self.p.atoms.get_potential_energy()), ("secant", (value - v1) * (value - v0))
        return self._first_order(value, e_moved, base, dv, moved)

    def _kept(self, moved, back):
        """Is the start the atoms stand at free of new crossings of the boundary (against ``moved``, the
        state the load's own move made)? If not, the atoms go back to the snapshot ``back`` and the start
        is counted as dropped. (A predictor's extrapolation moves faces by millimetres at once, through
        the thin layer of penalty contact between them: a secant carried a slot's faces 0.6 mm through
        each other on the quick chain.)"""
        if not _tunnelled(self.p.atoms, moved):
            return True
        _restore(self.p.atoms, back)
        self.start_crossed = True
        self.starts_dropped += 1
        return False

    def _first_order(self, value, e_moved, base, dv, moved):
        """The tangent from ``base`` (protocols with ``tangent_predictor``), else the linear predictor,
        else the protocol's stretch (``stretch(du)``, du the load's move from ``base``: a grip's move spread
        between it and an anchor) and
        the linear predictor from there, else the moved state as it is (atoms there, load at ``value``,
        energy ``e_moved``, snapshot ``moved``); returns (energy of the start, scale) as :meth:`_start`.
        Each start is kept only without new crossings (:meth:`_kept`). (The plain move of a grip crushes
        what it holds: on the S4 chain's unload at lc 0.2, 15,400 mJ above the relaxed state and 87-117
        Newton steps.)"""
        a = self.p.atoms
        plain = (e_moved, ("plain", dv))
        if not self.predictor or self.p.solver not in ("exact", "auto"):
            return plain
        if base is not None and getattr(self.p, "tangent_predictor", False):
            _restore(a, base[1])
            e_tan = tangent_step(a, self.p.set_value, base[0], value, self.p.maxstep or 0.5)
            if e_tan is not None and self._kept(moved, moved):
                self.tangents += 1
                return e_tan, ("linear", dv * dv)
            if e_tan is None:  # (tangent_step leaves the atoms at the moved state)
                _restore(a, moved)
        e_lin = linear_step(a, e_moved, self.p.maxstep or 0.5)
        if e_lin is not None and self._kept(moved, moved):  # misses the relaxed state by O(dv^2), as the secant
            return e_lin, ("linear", dv * dv)
        stretch = getattr(self.p, "stretch", None)
        du = dv if base is None else float(value - base[0])  # the load's move from where the atoms stood
        if stretch is not None and stretch(du):
            e_st = float(a.get_potential_energy())
            if e_st < e_moved and self._kept(moved, moved):
                stretched = _snapshot(a)
                e_lin = linear_step(a, e_st, self.p.maxstep or 0.5)
                if e_lin is not None and self._kept(moved, stretched):
                    return e_lin, ("linear", dv * dv)
                return float(a.get_potential_energy()), ("stretch", dv)
            _restore(a, moved)
        return plain  # (every way here leaves the atoms at the moved state)

    def _carried(self, value, snap, v_snap):
        """Energy (mJ) at load ``value`` of ``snap``, a minimum at load ``v_snap`` (another branch's
        state), carried there as :meth:`_start` carries the last stable state (:meth:`_first_order`).
        (Following a branch back from a plain move of a grip cost 70-130 Newton steps on the S4 chain
        at lc 0.2: the pin, moved 0.5-1 mm past the elastomer, crushes it, 324 N at the start.)"""
        e_moved = self._release(value, snap)
        return self._first_order(value, e_moved, (v_snap, snap), value - v_snap, _snapshot(self.p.atoms))[0]

    def _baseline(self, kind):
        return {"secant": self.smooth_secant, "linear": self.smooth_linear, "stretch": self.smooth_stretch}.get(
            kind, self.smooth)

    def _snapped(self, release, scale):
        kind, s = scale
        base = self._baseline(kind)
        # a baseline needs smooth increments that released something: an indenter that has not
        # touched yet releases exactly 0 and says nothing about what a smooth step releases
        if len(base) < 2 or s == 0:
            return False
        typical = float(np.median(base)) * s * s
        floor = 1e-8 * max(abs(self.prev[2]), abs(release))  # round-off of the energies compared
        return release > max(self.snap_ratio * typical, floor)

    def _bisect(self, lo, hi, unstable, lam=None):
        """Narrow [lo, hi] (lo stable, hi not) to bracket_tol; returns (lo, hi, relaxation at hi,
        relaxation at lo), the relaxations None where an end was not narrowed.

        lam : (lowest eigenvalue at lo, at hi) where the instability is the lowest eigenvalue
            crossing zero: the first two trials go 0.45 tolerance either side of where it
            interpolates linearly to zero (as it runs near a pitchfork), which brackets the crossing
            in two trials where the bisection takes five (1 mm to 0.05); every end is still a trial
            judged by ``unstable``, and the bisection goes on from whatever the two leave."""
        rel_hi = rel_lo = None
        tries = []
        if lam is not None and lam[0] is not None and lam[1] is not None and lam[0] > 0 > lam[1] \
                and abs(hi - lo) > self.bracket_tol:
            v = lo + (hi - lo) * lam[0] / (lam[0] - lam[1])
            h = 0.45 * self.bracket_tol * np.sign(hi - lo)  # inside the tolerance: two trials end it
            tries = [m for m in (v - h, v + h) if min(lo, hi) < m < max(lo, hi)]
        for _ in range(60):
            if abs(hi - lo) <= self.bracket_tol:
                break
            mid = tries.pop(0) if tries else 0.5 * (lo + hi)
            if not min(lo, hi) < mid < max(lo, hi):  # a guess the bracket has passed
                continue
            rel, release, scale = self._trial(mid)
            if unstable(rel, release, scale, mid):
                hi, rel_hi = mid, rel
                tries = []  # the crossing lies below the guess: bisect from here
            else:
                lo, rel_lo = mid, rel
                self.lo_state = (mid, _snapshot(self.p.atoms))  # (unstable() leaves the atoms at the trial)
        return lo, hi, rel_hi, rel_lo

    # ------------------------------------------------------------ one increment
    def increment(self, i):
        """Relax increment i; returns its :class:`~magase.solvers.Relaxation` (events appended).

        An increment whose relaxation ends "inverted" is retried from the last good state in
        halved sub-increments (:mod:`.refine`); ``rel.refinement`` says how, when it was.
        ``rel.spent`` = (Newton steps, wall s) of every relaxation the increment ran: its own, and
        the snap, bifurcation and refinement checks' (measured on the S4 chain, the checks took 176
        of a run's 480 s of increments, which the relaxation's own steps and time do not show)."""
        self.spent = [0, 0.0]
        rel = self._increment(i)
        rel.spent = (self.spent[0], self.spent[1])
        return rel

    def _increment(self, i):
        p = self.p
        value = p.values[i]
        if not isinstance(value, (int, float, np.number)):
            p.apply(i)
            rel = self._relax(escape=True)
            self._remember(value, rel, False)
            return rel
        from .refine import refine_increment
        base = self._base(i)
        self.cost = [0, 0.0]
        self.watching = base is not None  # a try stopped early is refined from base (_relax)
        if self.level > 0 and base is not None:  # the last increments needed sub-steps: start with them
            return refine_increment(self, i, float(value), base, self.level)
        rel = self._step(i, value)
        if rel.status == "inverted" and self.refine_depth > 0 and base is not None and not self.inside_out:
            rel = refine_increment(self, i, float(value), base, 0)
        elif rel.converged:
            self.inside_out = False
        return rel

    def _standing(self, i):
        """(load, snapshot) of the atoms as they stand, where that load is known: the last stable
        state (the atoms still there), or the protocol's start before its first increment; else None."""
        a = self.p.atoms
        if self.prev is not None:
            return self.prev[:2] if np.array_equal(a.positions, self.prev[1]["positions"]) else None
        if i == 0 and getattr(self.p, "start_value", None) is not None:
            return float(self.p.start_value), _snapshot(a)
        return None

    def _base(self, i):
        """(load, snapshot) of the last good state before increment i: the last stable state, or at
        the first increment the protocol's start (``start_value``, e.g. a grip not yet moved); else None."""
        if self.prev is not None:
            return self.prev[0], self.prev[1]
        if i == 0 and getattr(self.p, "start_value", None) is not None:
            return float(self.p.start_value), _snapshot(self.p.atoms)
        return None

    def _step(self, i, value):
        """One relaxation of increment i's loads at ``value`` (a sub-increment's load where it is not
        the increment's own) from the atoms as they are, with the bifurcation and snap tests."""
        from .refine import inverted_count, mark_inverted
        p = self.p
        before = inverted_count(p.atoms)  # before the load and the predictor move anything
        if self.branch == "none":
            if value != p.values[i]:
                self._release(value, increment=i)
            else:
                p.apply(i)
            rel = mark_inverted(self._relax(escape=True, watch=before), p.atoms, before)
            self._remember(value, rel, True)
            return self._count(rel)
        base = self._standing(i)
        e_start, scale = self._start(value, self._release(value, increment=i), base=base)
        rel = mark_inverted(self._relax(escape=False, watch=before), p.atoms, before)
        rel.start_crossed = self.start_crossed
        self._count(rel)
        release = e_start - rel.energy_mJ
        rel.release_mJ = float(release)  # recorded in the protocol's row (release_mJ)
        smooth = True
        if rel.status == "saddle" and self.prev is not None:
            rel, smooth = self._bifurcation(i, value, rel, _snapshot(p.atoms)), False
        elif rel.status == "saddle":  # unstable from the start: leave it as the solver would
            rel, smooth = self._count(self._relax(escape=True)), False
        elif rel.converged and self.prev is not None and self._snapped(release, scale):
            self._snap(i, value, rel, release, scale)
            smooth = False
        elif rel.converged and scale[1] and release > 0:
            self._baseline(scale[0]).append(release / scale[1] ** 2)
        self._remember(value, rel, True, smooth)
        return rel

    def _count(self, rel):
        """Add a relaxation's Newton steps and time to the increment's cost (``self.cost``)."""
        cost = getattr(self, "cost", None)
        if cost is not None:
            cost[0] += int(rel.steps)
            cost[1] += float(rel.wall_s)
        return rel

    # ------------------------------------------------------------ checkpoints
    def state_arrays(self):
        """The follower's memory as arrays for a checkpoint (states, smooth releases, events)."""
        import json
        out = {"path_smooth": np.array(self.smooth, float), "path_smooth_secant": np.array(self.smooth_secant, float),
               "path_smooth_linear": np.array(self.smooth_linear, float),
               "path_smooth_stretch": np.array(self.smooth_stretch, float),
               "path_level": np.array([self.level, self.hold, self.clean, self.coarsened_from, int(self.inside_out)]),
               "path_suspects": np.array([self.suspects]),
               "path_events": np.array(json.dumps([{k: v for k, v in e.items() if k != "mode"}
                                                   for e in self.events], default=float))}
        for tag, st in (("prev", self.prev), ("prev2", self.prev2)):
            if st is not None:
                out[f"path_{tag}_value"] = np.array([st[0], st[2]])
                for k, v in st[1].items():
                    out[f"path_{tag}_{k}"] = v
        if self.prev_eigs is not None:
            out["path_prev_eigs"] = np.array(self.prev_eigs, float)
        return out

    def load_state(self, d):
        """Restore what :meth:`state_arrays` saved (a checkpoint's npz mapping)."""
        import json
        if "path_smooth" not in d:
            return
        self.smooth = list(d["path_smooth"])
        self.smooth_secant = list(d["path_smooth_secant"]) if "path_smooth_secant" in d else []
        self.smooth_linear = list(d["path_smooth_linear"]) if "path_smooth_linear" in d else []
        self.smooth_stretch = list(d["path_smooth_stretch"]) if "path_smooth_stretch" in d else []
        self.events = json.loads(str(d["path_events"]))
        if "path_level" in d:
            lv = [int(x) for x in d["path_level"]] + [0] * 5
            self.level, self.hold, self.clean, self.coarsened_from, inside = lv[:5]
            self.inside_out = bool(inside)
        if "path_suspects" in d:
            self.suspects = int(d["path_suspects"][0])
        for tag in ("prev", "prev2"):
            if f"path_{tag}_value" in d:
                v, e = d[f"path_{tag}_value"]
                snap = {k: d[f"path_{tag}_{k}"].copy() for k in ("positions", "dipole", "dipole_angle")
                        if f"path_{tag}_{k}" in d}
                setattr(self, tag, (float(v), snap, float(e)))
        if "path_prev_eigs" in d:
            self.prev_eigs = list(d["path_prev_eigs"])

    def _predict(self, value, last=None):
        """Secant predictor from the last two states of this branch (see the class docstring), or from
        ``last`` (value, snapshot) and the last stable state; True if the atoms were moved."""
        if not self.predictor or self.prev is None or (self.prev2 is None and last is None):
            return False
        (v1, s1, _), (v0, s0, _) = (self.prev, self.prev2) if last is None else ((last[0], last[1], None), self.prev)
        if v1 == v0:
            return False
        f = (float(value) - v1) / (v1 - v0)
        if not 0 < f <= 2:
            return False
        a = self.p.atoms
        a.set_positions(s1["positions"] + f * (s1["positions"] - s0["positions"]), apply_constraint=True)
        return True

    def _remember(self, value, rel, numeric, smooth=True):
        if rel.converged and numeric:
            self.prev2 = self.prev if smooth else None
            self.prev = (float(value), _snapshot(self.p.atoms), float(rel.energy_mJ))
            self.prev_eigs = rel.eigenvalues

    def _bifurcation(self, i, value, rel, saddle):
        """rel, saddle: the relaxation that ended at a saddle at ``value`` and its state."""
        a = self.p.atoms
        v0 = self.prev[0]
        # past the bifurcation: the trial is a saddle, or it left the branch (a jump of its own, which
        # ends at a minimum of another branch: counting it as stable would push the bracket past it)
        lam = (self.prev_eigs[0] if self.prev_eigs else None, rel.eigenvalues[0] if rel.eigenvalues else None)
        lo, hi, rel_hi, rel_lo = self._bisect(v0, float(value),
                                              lambda r, rl, sc, m: r.status == "saddle" or self._snapped(rl, sc),
                                              lam=lam)
        stab_hi = (rel_hi or rel).stability
        stab_lo = None
        if rel_lo is not None:  # the bracket's stable end, relaxed by the bisection
            stab_lo = rel_lo.stability
        elif rel_hi is not None or lo != v0:
            rlo, _, _ = self._trial(lo)
            stab_lo = rlo.stability
        # back on the unstable branch at this increment's load, then take the branch asked for
        self._release(value, saddle, increment=i)
        mode = rel.stability.mode if rel.stability is not None else None
        crit_mode = stab_hi.mode if stab_hi is not None and stab_hi.mode is not None else mode
        event = {"kind": "bifurcation", "increment": i, "bracket": [lo, hi], "critical": 0.5 * (lo + hi),
                 "eigenvalues_stable_end_N_per_mm": None if stab_lo is None else stab_lo.eigenvalues,
                 "eigenvalues_unstable_end_N_per_mm": None if stab_hi is None else stab_hi.eigenvalues,
                 "mode": crit_mode, "perturbation_mm": self.perturbation, "branch": self.branch}
        if mode is None:
            event["branches"] = {}
            self.events.append(event)
            return self._relax(escape=True)
        out = {}
        signs = {"lower": (1.0, -1.0), "+": (1.0,), "-": (-1.0,)}[self.branch]
        for s in signs:
            _restore(a, saddle)
            pos = a.get_positions()
            pos[:, :2] += s * self.perturbation * mode
            a.set_positions(pos, apply_constraint=True)
            r = self._relax(escape=True)
            out["+" if s > 0 else "-"] = (r, _snapshot(a))
        pick = min(out, key=lambda k: (not out[k][0].converged, out[k][0].energy_mJ))
        event["branches"] = {k: {"energy_mJ": v[0].energy_mJ, "converged": v[0].converged} for k, v in out.items()}
        event["taken"] = pick
        _restore(a, out[pick][1])
        a.get_potential_energy()
        self.events.append(event)
        return out[pick][0]

    def _landed_on(self, after, rel, release, value, v_after):
        """Did the trial at ``value`` (relaxed from the old branch, ``release`` below its start) land on
        the branch the increment snapped to? That branch is followed back to ``value`` from ``after``
        (its state at load ``v_after``, carried by :meth:`_carried`); it landed there when it released
        more than half the gap from its start to that branch.
        (On the old branch near its limit point the secant's own miss grows: a fixed multiple of a
        smooth release would call the last stable loads snapped and place the bracket early.)"""
        a = self.p.atoms
        trial = _snapshot(a)
        e_trial = rel.energy_mJ
        e_start = e_trial + release
        self._carried(value, after, v_after)
        e_new = self._relax(escape=False).energy_mJ
        self.followed_back[value] = e_new  # the new branch at ``value``: _snap's own test at lo reuses it
        _restore(a, trial)
        gap = e_start - e_new
        return bool(gap > 1e-8 * max(abs(e_start), 1.0) and e_trial < e_new + 0.5 * gap)

    def _landing(self, after, rel, release, value, increment):
        """:meth:`_landed_on`, and a landing trial whose release fell at least in proportion to its
        step raises :class:`_Bend`. ``increment``: (v0, v, release) of the suspected increment. Across a
        snap every trial that lands releases the jump, whatever its step; on a branch that only bends
        sharply the release falls with the step, as the predictors' misses do (as dv^2): the S2
        lattices' buckling bends cost a dozen bisection trials each before the two-branch test found
        a single branch."""
        v0, v, full = increment
        landed = self._landed_on(after, rel, release, value, v)
        if landed and full > 0 and release < full * abs(value - v0) / abs(v - v0):
            raise _Bend
        return landed

    def _snap(self, i, value, rel, release, scale):
        a = self.p.atoms
        after = _snapshot(a)
        v0 = self.prev[0]
        self.suspects += 1
        self.lo_state, self.followed_back = None, {}
        try:
            lo, hi, rel_hi, rel_lo = self._bisect(v0, float(value),
                                                  lambda r, rl, sc, m: self._landing(after, r, rl, m, (v0, value, release)))
        except _Bend:  # the jump shrinks with the step: one branch bending sharply, nothing to record
            self._release(value, after, increment=i)
            return
        # energy release at the top of the bracket: the old branch (relaxed at lo, carried to hi by the
        # same secant, through the last stable state where lo moved up from it) against the new one
        if lo != v0:
            # the bisection relaxed lo from the last stable state already (the same trial): its state
            # and energy, not a second relaxation
            e_old_lo = rel_lo.energy_mJ
            _restore(a, self.lo_state[1])
            at_lo = (lo, self.lo_state[1])
            old = self._release(hi, None)
            if self._predict(hi, last=at_lo):
                old, scale_hi = float(a.get_potential_energy()), ("secant", (hi - lo) * (hi - v0))
            else:
                scale_hi = ("plain", hi - lo)
        else:
            e_old_lo = self.prev[2]
            old, scale_hi = self._start(hi, self._release(hi, self.prev[1]), base=self.prev[:2])
        new = (rel if rel_hi is None else rel_hi).energy_mJ  # hi is this increment's load unless narrowed
        # a snap leaves two branches at lo: the new one, followed back there from after the jump, ends
        # apart from the old. On one smooth branch that only bends sharply (a cell closing over the
        # increment) both end alike, and the bisection, every trial "landing", ran down to lo.
        if lo in self.followed_back:  # the landing test at lo followed the new branch back there already
            e_new_lo = self.followed_back[lo]
        else:
            self._carried(lo, after, float(value))
            e_new_lo = self._relax(escape=False).energy_mJ
        two = abs(e_old_lo - e_new_lo) > 1e-6 * max(abs(e_old_lo), 1.0)
        if two and self._snapped(old - new, scale_hi):  # still a jump at the narrowed bracket: a snap
            self.events.append({"kind": "snap", "increment": i, "bracket": [lo, hi], "critical": 0.5 * (lo + hi),
                                "energy_release_mJ": float(old - new), "increment_release_mJ": float(release),
                                "eigenvalues_before_N_per_mm": self.prev_eigs})
        self._release(value, after, increment=i)
