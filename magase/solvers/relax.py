"""relax(): one relaxation by any solver, ending converged only at a checked minimum.

Solvers (``solver=``):

* ``"exact"`` -- :class:`~magase.solvers.exact.ExactNewton`: Newton with the exact
  sparse Hessian; steps off saddles; needs every term to declare a Hessian;
* ``"newton"`` -- :class:`~magase.solvers.precon.SparseNewton`, spring-preconditioned L-BFGS;
* ``"lbfgs"``, ``"bfgs"``, ``"fire"``, ``"fire2"`` -- ASE's optimizers with step sizes
  scaled to the model (mm, N/mm); BFGS keeps a dense Hessian and is refused above
  ``BFGS_MAX_DOF``;
* ``"precon-lbfgs"``, ``"precon-fire"`` -- ASE's PreconLBFGS / PreconFIRE with
  :class:`~magase.solvers.ase_precon.SpringPrecon` (the spring Hessian as preconditioner);
* ``"md"`` -- damped MD (:class:`magase.damped.ViscousVerlet`, T = 0) until the force
  tolerance, with ``md=MDSettings(...)``;
* ``"auto"`` -- ``"exact"``; ``"newton"`` where a term declares no Hessian (the fallback is
  recorded in ``Relaxation.fallback`` and logged); then ``"lbfgs"`` from where it stopped if
  that failed short of diverging (every attempt recorded).

The exact Newton iteration's linear algebra (``linear=``): ``"direct"`` (sparse LU, the
inertia certifies a minimum), ``"iterative"`` (:mod:`~magase.solvers.iterative`: AMG-
preconditioned truncated CG, a LOBPCG certificate; O(nnz) memory) or ``"auto"``: iterative
from ``ITERATIVE_MIN_COORDS`` generalized coordinates (docs/scale.md) when pyamg is installed
and ``escape`` is True (branch following keeps the direct step: :func:`choose_linear`), else direct. ``Relaxation.linear`` records which ran.

Every solver works in the generalized coordinates of
:class:`~magase.solvers.coordinates.Coordinates` (grips and held bodies
eliminated), so ``fmax`` (N) means the same for atoms, grips and bodies. The
result is a :class:`Relaxation`: ``converged`` is True only when the largest
generalized force is below ``fmax`` *and* the Hessian there has no negative
eigenvalue (checked wherever every term declares a Hessian; otherwise
``stability`` says "unchecked" and why). ``status`` names what happened:
minimum, saddle, stall, diverged, budget.
"""
from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass, field

import numpy as np
from ase.optimize import BFGS, FIRE, LBFGS

from ..errors import CoincidentMagnetsError, NonFiniteError, ParameterError
from .coordinates import Coordinates
from .exact import ExactNewton
from .filter import RigidBodyFilter
from .hessian import max_stiffness, missing_hessians, preconditioner
from .inversion import boundary_crossings, crossing_message, inverted_triangles, model_of
from .iterative import IterativeNewton, have_pyamg
from .md import run_md
from .ase_precon import SpringPrecon
from .precon import SparseNewton
from .stability import Stability, analyse, state_stability, step_off
from ..jumps import check_jump, checking as jump_checking, jump_start
from ..pitfalls import warn_close_dipoles, warn_slender, warn_unstable_start

log = logging.getLogger("magase.solvers")

SOLVERS = ("auto", "exact", "newton", "lbfgs", "bfgs", "fire", "fire2", "precon-lbfgs", "precon-fire", "md")
BFGS_MAX_DOF = 3000
LINEAR = ("auto", "direct", "iterative")
# linear="auto": iterative from this many coordinates. On the generated sheet (benchmarks/bench_scale.py,
# docs/scale.md) it was as fast as the direct solve at 18,700 and faster from 53,805 on; 1e5 keeps every
# published scene (the largest, the S4 chain, has 61,546) on the direct solve it was validated with
ITERATIVE_MIN_COORDS = 100_000
LOG_EVERY_S = 5.0


@dataclass
class MDSettings:
    """Damped-MD settings. timestep: ms; friction: 1/ms (1 / damping time); steps per
    relaxation or per dynamic increment; check_every: steps between blow-up/force checks;
    settle_steps: a dynamic increment's budget of further MD steps at its final load, run only
    while the state is still moving (stops as soon as fmax is met; 0: none, the increment ends
    with its ramp)."""
    timestep: float = 1e-4
    friction: float = 1.0
    steps: int = 20000
    check_every: int = 20
    safety: float = 0.9
    settle_steps: int = 0


@dataclass
class Relaxation:
    """Outcome of one relaxation.

    converged : at a checked minimum below fmax. status : minimum | saddle | stall | diverged |
    budget | stopped | inverted (triangles turned inside out: :mod:`~magase.solvers.inversion`) |
    crossed (boundary edges through each other, no triangle inside out: the same module) |
    uncertified (iterative linear algebra: fmax met, the eigensolver did not converge).
    inverted_triangles : how many the relaxation turned inside out. crossed_edges : pairs of boundary
    edges it put through each other. fmax_N : largest generalized force reached (N). fallback : which solver
    stood in for which and why, or "". stability : :class:`~magase.solvers.stability.Stability`.
    linear : the exact Newton's linear algebra, "direct" or "iterative" ("" for other solvers);
    linear_iterations : CG iterations in all (iterative only).
    """
    converged: bool
    solver: str
    steps: int
    fmax_N: float
    energy_mJ: float
    wall_s: float
    message: str = ""
    attempts: list = field(default_factory=list)
    status: str = "minimum"
    fallback: str = ""
    stability: Stability | None = None
    inverted_triangles: int = 0
    crossed_edges: int = 0
    linear: str = ""
    linear_iterations: int = 0

    def todict(self):
        d = asdict(self)
        d["stability"] = None if self.stability is None else self.stability.todict()
        return d

    @property
    def eigenvalues(self):
        return [] if self.stability is None else list(self.stability.eigenvalues)


def generalized_fmax(atoms):
    """Largest generalized force (N) of ``atoms`` (atoms, grips, bodies)."""
    co = Coordinates(atoms)
    return co.fmax(co.forces())


ADVICE = {
    "budget": "raise steps (was {steps}){hint}",
    "stall": "the line search finds no lower energy: the forces disagree with the energy, or fmax is "
             "below their round-off (try a larger fmax)",
    "diverged": "the structure runs away: magnets collapsing onto each other without contact (add a "
                "Contact term), or a load increment beyond what it carries (use smaller increments)",
    "saddle": "a symmetric structure at a bifurcation: perturb it along the unstable mode (the protocols' "
              "branch following does) or use solver='exact', which steps off saddles",
    "stopped": "stopped by the caller",
    "uncertified": "the iterative eigensolver did not converge at the end: use linear='direct' (the "
                   "factorization's inertia certifies) if memory allows, or a tighter fmax",
    "crossed": "the state is no elastomer's: without Contact between the parts that met nothing keeps "
               "them apart; with it, a start or a step moved one face through the other's thin contact "
               "layer at once (load in smaller increments, or use a smaller maxstep)",
    "inverted": "elastic triangles turned inside out: a spring network's spurious minimum, not an "
                "elastomer's state; load in smaller increments (or use a smaller maxstep)",
}
HINTS = {"exact": ", or try solver='newton'", "newton": ", or try solver='exact' (a wall or contact much "
         "stiffer than the springs slows it)", "lbfgs": ", or try solver='exact'", "bfgs": ", or try 'exact'",
         "fire": "; FIRE creeps along soft bending modes, try 'exact'", "fire2": "; try 'exact'",
         "precon-lbfgs": ", or try solver='exact'", "precon-fire": ", or try solver='exact'",
         "md": " (md.steps) or the friction; or use a quasi-static solver"}


def _advice(status, solver, steps):
    return ADVICE.get(status, "").format(steps=steps, hint=HINTS.get(solver, ""))


def _fail_message(solver, status, fm, fmax, steps, detail, budget):
    head = f"{solver}: {status}"
    if detail:
        head += f" ({detail})"
    return f"{head}; fmax {fm:.3g} N (tolerance {fmax:.3g} N) after {steps} steps; {_advice(status, solver, budget)}"


class _Progress:
    """Calls ``progress(info)`` every step and logs every LOG_EVERY_S seconds."""

    def __init__(self, solver, progress):
        self.solver, self.progress = solver, progress
        self.t0 = self.last = time.perf_counter()

    def __call__(self, steps, fmax, energy):
        if self.progress is not None:
            self.progress({"solver": self.solver, "steps": steps, "fmax_N": fmax, "energy_mJ": energy})
        now = time.perf_counter()
        if now - self.last > LOG_EVERY_S:
            self.last = now
            log.info("%s: step %d, fmax %.3g N, energy %.8g mJ, %.0f s", self.solver, steps, fmax, energy,
                     now - self.t0)


def _check(atoms, co, modes):
    """Stability at the current state (closed-form Hessian, or the forces alone where a term declares none)."""
    return state_stability(atoms, modes, co)


def _make(solver, filt, maxstep, logfile):
    if solver == "newton":
        return SparseNewton(filt, logfile=logfile, maxstep=maxstep or 5.0)
    if solver == "precon-lbfgs":
        from ase.optimize.precon import PreconLBFGS
        return PreconLBFGS(filt, logfile=logfile, maxstep=maxstep or 0.5, precon=SpringPrecon())  # ASE caps maxstep at 1
    if solver == "precon-fire":
        # the step is P^-1 F (Newton-like, mm): dt ~ 1 is natural, maxmove caps it
        from ase.optimize.precon import PreconFIRE
        return PreconFIRE(filt, logfile=logfile, maxmove=maxstep or 0.5, dt=0.1, dtmax=1.0, precon=SpringPrecon())
    H = preconditioner(filt.coords, filt.atoms.calc)
    d = H.diagonal()
    kmax = max_stiffness(H)
    kmed = float(np.median(d)) if d.size else 0.0
    if not kmed > 0:  # no springs on the free coordinates: a stiffness scale from the forces' magnitude
        kmed = kmax if kmax > 0 else 1.0
    kmax = kmax if kmax > 0 else kmed
    if solver == "lbfgs":
        # ASE's LBFGS uses H0 = 1/alpha at every step: alpha ~ a typical stiffness (N/mm)
        return LBFGS(filt, logfile=logfile, maxstep=maxstep or 0.5, alpha=kmed)
    if solver == "bfgs":
        if 3 * len(filt) > BFGS_MAX_DOF:
            raise ParameterError(f"solver 'bfgs' keeps a dense {3 * len(filt)}^2 Hessian; expected at most "
                                 f"{BFGS_MAX_DOF} coordinates, use 'exact', 'newton' or 'lbfgs'")
        return BFGS(filt, logfile=logfile, maxstep=maxstep or 0.5, alpha=kmed)
    # FIRE moves x += dt v, v += dt F with unit mass: stable for dt < 2 / sqrt(k_max)
    dt = 0.5 / np.sqrt(kmax)
    if solver == "fire2":
        from ase.optimize import FIRE2
        return FIRE2(filt, logfile=logfile, maxstep=maxstep or 0.5, dt=dt, dtmax=10 * dt)
    return FIRE(filt, logfile=logfile, maxstep=maxstep or 0.5, dt=dt, dtmax=10 * dt)


def _runaway(atoms, start, limit):
    moved = float(np.sqrt(((atoms.positions[:, :2] - start) ** 2).sum(1)).max()) if len(start) else 0.0
    return moved > limit, moved


def _minimize(atoms, co, solver, fmax, steps, maxstep, logfile, observer, prog, modes, escape=True):
    t0 = time.perf_counter()
    start = atoms.positions[:, :2].copy()
    limit = 10.0 * max(float(np.ptp(start, axis=0).max()) if len(start) else 1.0, 1e-9)
    filt = RigidBodyFilter(atoms, coords=co)
    done = 0  # steps of the optimizers before the last saddle escape

    def fresh():
        o = _make(solver, filt, maxstep, logfile)
        if observer is not None:
            o.attach(observer[0], interval=observer[1])
        o.attach(lambda: prog(done + o.nsteps, co.fmax(co.forces()), atoms.get_potential_energy()), interval=1)
        return o

    opt = fresh()
    status, detail, escapes = None, "", 0
    while True:
        try:
            opt.run(fmax=fmax, steps=steps - done)
        except (NonFiniteError, CoincidentMagnetsError) as err:
            status, detail = "diverged", f"non-finite result: {err}"
        except RuntimeError as err:  # ASE's PreconLBFGS gives up with a RuntimeError: a stall, not a crash
            if "linesearch" not in str(err).lower().replace(" ", ""):
                raise
            status, detail = "stall", f"its line search gave up ({err})"
        fm = co.fmax(co.forces()) if status in (None, "stall") else np.inf
        far, moved = _runaway(atoms, start, limit)
        hit = co.overlapping_magnets() if status is None else None
        if status is None and far:
            status, detail = "diverged", f"an atom moved {moved:.3g} mm"
        elif status is None and hit is not None:
            status, detail = "diverged", f"magnets at atoms {hit[0]} and {hit[1]} are {hit[2]:.3g} mm apart: " \
                                         "their bodies overlap"
        stab = None
        if status is None and fm < fmax:
            stab = _check(atoms, co, modes)
            status = "saddle" if stab.verdict == "saddle" else "minimum"
            if status == "saddle":
                detail = f"lowest eigenvalue {stab.eigenvalues[0]:.3g} N/mm"
                if escape and escapes < 3 and done + opt.nsteps < steps and step_off(co, stab.vector, 1.0):
                    escapes += 1  # a fresh optimizer (and filter): the old memory knows only the saddle's basin
                    status, detail, done = None, "", done + opt.nsteps
                    filt = RigidBodyFilter(atoms, coords=co)
                    opt = fresh()
                    continue
        elif status is None:
            status = "stall" if getattr(opt, "stalls", 0) >= 3 else "budget"
        break
    ok = status == "minimum"
    e = float(atoms.get_potential_energy()) if status != "diverged" or np.isfinite(fm) else float("nan")
    nsteps = done + int(opt.nsteps)
    return Relaxation(ok, solver, nsteps, fm, e, time.perf_counter() - t0,
                      "" if ok else _fail_message(solver, status, fm, fmax, nsteps, detail, steps),
                      status=status, stability=stab)


def choose_linear(linear, m, escape=True):
    """The linear algebra for ``m`` generalized coordinates: "direct" or "iterative".

    "auto" stays direct when ``escape`` is False: a protocol then follows a branch and needs the
    step to keep its symmetry, which the AMG aggregates do not (an iterative run can leave a
    symmetric saddle branch by itself and so step over the bifurcation the protocol brackets)."""
    if linear not in LINEAR:
        raise ParameterError(f"linear: expected one of {LINEAR}, got {linear!r}")
    if linear == "auto":
        return "iterative" if escape and m >= ITERATIVE_MIN_COORDS and have_pyamg() else "direct"
    return linear


def _exact(atoms, co, fmax, steps, maxstep, observer, callback, prog, modes, escape=True, linear="auto"):
    t0 = time.perf_counter()
    kind = choose_linear(linear, co.m, escape)
    if kind == "iterative":
        nw = IterativeNewton(atoms, fmax=fmax, max_step=maxstep or 0.5, coords=co, escape=escape)
    else:
        nw = ExactNewton(atoms, fmax=fmax, max_step=maxstep or 0.5, coords=co, escape=escape)

    def each(n):
        prog(n.nsteps, n.fmax_now, n.energy_now)
        if observer is not None and n.nsteps % observer[1] == 0:
            observer[0]()
        return bool(callback(n)) if callback is not None else False

    nw.run(steps, callback=each)
    ok = nw.status == "minimum"
    stab = None
    if nw.status in ("minimum", "saddle") and nw.H is not None:
        eig = getattr(nw, "eig", None)
        stab = analyse(co, nw.H, k=modes, lu=nw.lu, shift=-nw.lam) if kind == "direct" else \
            analyse(co, nw.H, k=modes, modes=eig[:2]) if eig is not None else None
    if ok and stab is not None and stab.verdict == "saddle":  # the inertia said otherwise: trust neither
        ok, nw.status, nw.message = False, "saddle", f"lowest eigenvalue {stab.eigenvalues[0]:.3g} N/mm"
    fm = nw.fmax_now
    return Relaxation(ok, "exact", int(nw.nsteps), fm, float(nw.energy_now), time.perf_counter() - t0,
                      "" if ok else _fail_message("exact", nw.status, fm, fmax, nw.nsteps, nw.message, steps),
                      status=nw.status, stability=stab, linear=kind,
                      linear_iterations=int(getattr(nw, "cg_iterations", 0)))


def relax(atoms, solver="auto", fmax=1e-5, steps=2000, maxstep=None, md=None, logfile=None, observer=None,
          callback=None, modes=4, progress=None, escape=True, linear="auto"):
    """Relax ``atoms`` (calculator and constraints) to a checked minimum with generalized fmax < ``fmax`` N.

    solver : one of SOLVERS (module docstring). steps : step budget (MD: md.steps).
    maxstep : mm, largest move of a coordinate row per step (solver default if None).
    md : MDSettings for solver="md". modes : lowest eigenvalues to report.
    observer : (function, interval), called every ``interval`` steps (e.g. to write frames).
    callback : solver "exact" only: ``callback(newton)`` each iteration; True stops it.
    progress : callable(dict with solver, steps, fmax_N, energy_mJ), every step.
    escape : step off saddles (default). False keeps a solver on the branch it started on and
        reports a saddle (status "saddle") -- how protocols find where a branch turns unstable.
    linear : the exact Newton's linear algebra: "auto" (by size), "direct" or "iterative" (module docstring).
    Returns a :class:`Relaxation`; never raises on non-convergence (check ``.converged`` and
    ``.status``); raises ParameterError on bad input, BlowUpError on MD blow-up. A relaxation
    that turns elastic triangles inside out ends with status "inverted", one that puts boundary
    edges through each other (and no triangle inside out) with status "crossed"; neither converged. A load step
    (escape on) whose big move crossed an instability warns BranchJumpWarning (:mod:`magase.jumps`).
    """
    model = model_of(atoms)
    before = inverted_triangles(model, atoms.positions).size if model is not None else 0
    start_positions = atoms.positions.copy()  # crossings there are not the relaxation's
    warn_slender(model, solver)
    start = jump_start(atoms, fmax) if escape and model is not None and jump_checking() else None
    r = _relax(atoms, solver, fmax, steps, maxstep, md, logfile, observer, callback, modes, progress, escape,
               linear)
    warn_close_dipoles(atoms)
    if model is None or r.status == "diverged":
        return r
    bad = inverted_triangles(model, atoms.positions)
    r.inverted_triangles = max(0, int(bad.size) - before)
    if r.inverted_triangles and r.status in ("minimum", "saddle", "budget", "stall"):
        t = model.triangles[bad[0]]
        r.converged, r.status = False, "inverted"
        r.message = (f"{r.solver}: inverted; {r.inverted_triangles} elastic triangle(s) turned inside out "
                     f"(first: atoms {t[0]}, {t[1]}, {t[2]}); {ADVICE['inverted']}")
    crossed = boundary_crossings(model, atoms.positions, since=start_positions)
    r.crossed_edges = int(len(crossed))
    if len(crossed) and r.status in ("minimum", "saddle", "budget", "stall"):
        r.converged, r.status = False, "crossed"
        r.message = f"{r.solver}: crossed; {crossing_message(model, atoms.positions, crossed)}; {ADVICE['crossed']}"
    if start is not None and r.status == "minimum":
        check_jump(atoms, start, fmax, r.solver)
    return r


def _relax(atoms, solver, fmax, steps, maxstep, md, logfile, observer, callback, modes, progress, escape,
           linear="auto"):
    if solver not in SOLVERS:
        raise ParameterError(f"unknown solver {solver!r}; expected one of {SOLVERS}")
    if linear not in LINEAR:
        raise ParameterError(f"linear: expected one of {LINEAR}, got {linear!r}")
    if not (fmax > 0):
        raise ParameterError(f"fmax: expected a force tolerance > 0 N, got {fmax!r}")
    # a grip moved since the last step acts only when positions are set: put its atoms in place
    atoms.set_positions(atoms.get_positions(), apply_constraint=True)
    co = Coordinates(atoms)
    missing = missing_hessians(atoms.calc)
    if solver == "exact" and missing:
        raise ParameterError(f"solver 'exact': term(s) {missing} declare no Hessian (e.g. contact with damping "
                             "or friction); use solver='newton' or 'lbfgs'")
    if solver not in ("exact", "auto", "md"):  # descent solvers choose a branch by their first steps
        warn_unstable_start(atoms, co, solver)
    prog = _Progress(solver, progress)
    if solver == "md":
        md = md or MDSettings()
        atoms.set_momenta(np.zeros((len(atoms), 3)), apply_constraint=False)
        out = run_md(atoms, md.timestep, md.steps, md.friction, fmax=fmax, check_every=md.check_every,
                     safety=md.safety, observer=None if observer is None else observer[0])
        stab = _check(atoms, co, modes) if out["converged"] else None
        status = "minimum" if out["converged"] else "budget"
        if stab is not None and stab.verdict == "saddle":
            status = "saddle"
        ok = status == "minimum"
        return Relaxation(ok, "md", out["steps"], out["fmax_N"], out["energy_mJ"], out["wall_s"],
                          "" if ok else _fail_message("md", status, out["fmax_N"], fmax, out["steps"], "", md.steps),
                          status=status, stability=stab)
    if solver == "exact" or (solver == "auto" and not missing):
        first = _exact(atoms, co, fmax, steps, maxstep, observer, callback, prog, modes, escape, linear)
    elif solver == "auto":
        first = _minimize(atoms, co, "newton", fmax, steps, maxstep, logfile, observer, prog, modes, escape)
        first.fallback = f"exact -> newton: term(s) {missing} declare no Hessian"
        log.warning("relax(solver='auto'): %s", first.fallback)
    else:
        return _minimize(atoms, co, solver, fmax, steps, maxstep, logfile, observer, prog, modes, escape)
    if solver != "auto" or first.converged or first.status in ("diverged", "stopped") or \
            (first.status == "saddle" and not escape):
        return first
    second = _minimize(atoms, co, "lbfgs", fmax, steps, None, logfile, observer, prog, modes, escape)
    second.attempts = [first.todict()]
    second.fallback = (first.fallback + "; " if first.fallback else "") + \
        f"{first.solver} -> lbfgs: {first.solver} ended with status {first.status!r}"
    log.warning("relax(solver='auto'): %s", second.fallback)
    second.solver = f"{first.solver}>lbfgs"
    second.steps += first.steps
    second.wall_s += first.wall_s
    if not second.converged:
        second.message = first.message + " | " + second.message
    return second
