"""relax(): one load increment's relaxation, by any solver, never silently unconverged.

Solvers (``solver=``):

* ``"exact"`` -- :class:`~magase.protocols.exact.Newton`: Newton steps with the
  exact sparse Hessian (closed form for springs, contact, walls, indenter;
  finite differences in the body coordinates for magnets), Levenberg shift
  from the factorization's inertia, saddle escape: stops only at minima;
* ``"newton"`` -- :class:`~magase.protocols.newton.SparseNewton`, spring-Hessian
  preconditioned L-BFGS (the default: fastest in ``benchmarks/bench_solvers.py``);
* ``"lbfgs"``, ``"bfgs"``, ``"fire"``, ``"fire2"`` -- ASE's optimizers with
  step sizes scaled to the model (mm, N/mm), not ASE's Angstrom/eV defaults;
  BFGS keeps a dense Hessian and is refused above ``BFGS_MAX_DOF``;
* ``"md"`` -- damped MD (:class:`magase.damped.ViscousVerlet`, T = 0) until the force tolerance,
  with ``md=MDSettings(...)``;
* ``"auto"`` -- ``"exact"`` (``"newton"`` where a term has no Hessian), then
  ``"lbfgs"`` from where it stopped if it failed (both attempts are recorded).

Every minimization runs through :class:`magase.optimize.RigidBodyFilter`, so
``fmax`` (N) means the same for atoms and rigid bodies (a body's torque
counts as tau / L, L its radius of gyration). :func:`relax` returns a
:class:`Relaxation`; ``converged`` is True only when the largest generalized
force is below ``fmax`` -- a budget that runs out is a failure with advice.
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np
from ase.optimize import BFGS, FIRE, LBFGS

from ..errors import ParameterError
from ..optimize import RigidBodyFilter
from .hessian import generalized_hessian, max_stiffness, spring_terms, unstable_direction
from .md import run_md
from .exact import Newton, hessian_terms
from .newton import SparseNewton

SOLVERS = ("auto", "exact", "newton", "lbfgs", "bfgs", "fire", "fire2", "md")
BFGS_MAX_DOF = 3000


@dataclass
class MDSettings:
    """Damped-MD settings. timestep: ms; friction: 1/ms (1 / damping time); steps per
    relaxation or per dynamic increment; check_every: steps between blow-up/force checks."""
    timestep: float = 1e-4
    friction: float = 1.0
    steps: int = 20000
    check_every: int = 20
    safety: float = 0.9


@dataclass
class Relaxation:
    """Outcome of one relaxation. fmax_N: largest generalized force reached (N)."""
    converged: bool
    solver: str
    steps: int
    fmax_N: float
    energy_mJ: float
    wall_s: float
    message: str = ""
    attempts: list = field(default_factory=list)

    def todict(self):
        return asdict(self)


def generalized_fmax(atoms):
    """Largest generalized force (N) of ``atoms`` through RigidBodyFilter."""
    f = RigidBodyFilter(atoms).get_forces()
    return float(np.sqrt((f**2).sum(1)).max()) if len(f) else 0.0


def _scales(filt):
    """(largest stiffness bound, median diagonal stiffness) of the springs, N/mm."""
    H, held = generalized_hessian(filt)
    d = H.diagonal()[~held]
    return max(max_stiffness(H), 1e-12), float(np.median(d)) if d.size else 1.0


def _advice(solver, steps):
    return {"exact": f"raise steps (was {steps}) or try solver='newton' or 'lbfgs'",
            "newton": f"raise steps (was {steps}), or try solver='lbfgs'; a wall or contact much "
                      "stiffer than the springs slows it",
            "lbfgs": f"raise steps (was {steps}) or try solver='newton'",
            "bfgs": f"raise steps (was {steps}) or try solver='newton'",
            "fire": f"raise steps (was {steps}); FIRE creeps along soft bending modes, try 'newton'",
            "fire2": f"raise steps (was {steps}); try 'newton'",
            "md": f"raise md.steps (was {steps}) or the friction; try a quasi-static solver"}[solver]


def _make(solver, filt, maxstep, logfile):
    kmax, kmed = _scales(filt) if solver in ("fire", "fire2", "lbfgs", "bfgs") else (None, None)
    if solver == "newton":
        return SparseNewton(filt, logfile=logfile, maxstep=maxstep or 5.0)
    if solver == "lbfgs":
        # ASE's LBFGS uses H0 = 1/alpha at every step: alpha ~ a typical stiffness (N/mm)
        return LBFGS(filt, logfile=logfile, maxstep=maxstep or 0.5, alpha=kmed)
    if solver == "bfgs":
        if 3 * len(filt) > BFGS_MAX_DOF:
            raise ParameterError(f"solver 'bfgs' keeps a dense {3 * len(filt)}^2 Hessian; expected at most "
                                 f"{BFGS_MAX_DOF} coordinates, use 'newton' or 'lbfgs'")
        return BFGS(filt, logfile=logfile, maxstep=maxstep or 0.5, alpha=kmed)
    if solver in ("fire", "fire2"):
        # FIRE moves x += dt v, v += dt F with unit mass: stable for dt < 2 / sqrt(k_max)
        dt = 0.5 / np.sqrt(kmax)
        if solver == "fire2":
            from ase.optimize import FIRE2
            return FIRE2(filt, logfile=logfile, maxstep=maxstep or 0.5, dt=dt, dtmax=10 * dt)
        return FIRE(filt, logfile=logfile, maxstep=maxstep or 0.5, dt=dt, dtmax=10 * dt)
    raise ParameterError(f"unknown solver {solver!r}; expected one of {SOLVERS}")


def _minimize(atoms, solver, fmax, steps, maxstep, logfile, escapes=3, observer=None):
    t0 = time.perf_counter()
    filt = RigidBodyFilter(atoms)
    opt = _make(solver, filt, maxstep, logfile)
    if observer is not None:
        opt.attach(observer[0], interval=observer[1])
    opt.run(fmax=fmax, steps=steps)
    # a converged Newton run may sit on a saddle (symmetric buckling): push along the
    # unstable mode and minimize again, so only minima are reported
    while solver == "newton" and escapes > 0 and opt.nsteps < steps and generalized_fmax(atoms) < fmax:
        v = unstable_direction(filt, atoms.get_forces(apply_constraint=False))
        if v is None:
            break
        escapes -= 1
        x = filt.get_positions()
        e = atoms.get_potential_energy()
        amp = 0.1 * float(np.median(np.concatenate([t.r0 for t in spring_terms(atoms.calc)])))
        filt.set_positions(x + (amp * v / np.abs(v).max()).reshape(-1, 3))
        opt.run(fmax=fmax, steps=steps - opt.nsteps)
        if atoms.get_potential_energy() >= e - 1e-12 * max(1.0, abs(e)):
            # the other terms (fields, magnets) held it: it was a minimum after all
            filt.set_positions(x)
            break
    fm = generalized_fmax(atoms)
    ok = fm < fmax
    return Relaxation(ok, solver, int(opt.nsteps), fm, float(atoms.get_potential_energy()),
                      time.perf_counter() - t0, "" if ok else
                      f"{solver}: fmax {fm:.3g} N > {fmax:.3g} N after {opt.nsteps} steps; {_advice(solver, steps)}")


def _exact(atoms, fmax, steps, maxstep, observer=None, callback=None):
    t0 = time.perf_counter()
    from ..constraints import FixPlanar, FixRigid
    other = [c for c in atoms.constraints if not isinstance(c, (FixPlanar, FixRigid))]
    if other:  # its coordinates know bodies, not grips or other holds
        raise TypeError(f"solver 'exact' handles FixRigid bodies only, not {type(other[0]).__name__}; "
                        "use solver='newton' (or hold the part as a rigid body with a dof)")
    aterms, mterms = hessian_terms(atoms.calc)
    nw = Newton(atoms, aterms, mterms, fmax=fmax, max_step=maxstep or 0.5)

    def each(n):
        if observer is not None and n.nsteps % observer[1] == 0:
            observer[0]()
        return bool(callback(n)) if callback is not None else False

    ok = nw.run(steps, callback=each)
    fm = generalized_fmax(atoms)
    ok = bool(ok) and fm < fmax
    return Relaxation(ok, "exact", int(nw.nsteps), fm, float(atoms.get_potential_energy()),
                      time.perf_counter() - t0, "" if ok else
                      f"exact: fmax {fm:.3g} N > {fmax:.3g} N after {nw.nsteps} steps; {_advice('exact', steps)}")


def relax(atoms, solver="auto", fmax=1e-5, steps=2000, maxstep=None, md=None, logfile=None, observer=None,
          callback=None):
    """Relax ``atoms`` (with calculator and constraints) to generalized fmax < ``fmax`` N.

    observer : (function, interval): called every ``interval`` optimizer steps (e.g. to
    write trajectory frames); minimizers only.
    callback : solver "exact" only: ``callback(newton)`` each iteration; True stops it.
    solver : one of SOLVERS (module docstring). steps : step budget (MD: md.steps).
    maxstep : mm, largest move of a coordinate row per step (solver default if None).
    md : MDSettings for solver="md". Returns a :class:`Relaxation`; never raises on
    non-convergence (check ``.converged``), raises on bad input or MD blow-up.
    """
    if solver not in SOLVERS:
        raise ParameterError(f"unknown solver {solver!r}; expected one of {SOLVERS}")
    if not (fmax > 0):
        raise ParameterError(f"fmax: expected a force tolerance > 0 N, got {fmax!r}")
    # a grip moved since the last step acts only when positions are set: put its atoms in place
    atoms.set_positions(atoms.get_positions(), apply_constraint=True)
    if solver == "md":
        md = md or MDSettings()
        atoms.set_momenta(np.zeros((len(atoms), 3)), apply_constraint=False)
        out = run_md(atoms, md.timestep, md.steps, md.friction, fmax=fmax, check_every=md.check_every,
                     safety=md.safety)
        ok = out["converged"]
        return Relaxation(ok, "md", out["steps"], out["fmax_N"], out["energy_mJ"], out["wall_s"],
                          "" if ok else f"md: fmax {out['fmax_N']:.3g} N > {fmax:.3g} N after {out['steps']} "
                          f"steps; {_advice('md', md.steps)}")
    if solver == "exact":
        try:
            return _exact(atoms, fmax, steps, maxstep, observer, callback)
        except TypeError as exc:  # a term or constraint it cannot take: the user's choice, say why
            raise ParameterError(str(exc)) from exc
    if solver != "auto":
        return _minimize(atoms, solver, fmax, steps, maxstep, logfile, observer=observer)
    try:
        first = _exact(atoms, fmax, steps, maxstep, observer)
    except TypeError:  # a term without a Hessian here: the spring-preconditioned L-BFGS
        first = _minimize(atoms, "newton", fmax, steps, maxstep, logfile, observer=observer)
    if first.converged:
        return first
    second = _minimize(atoms, "lbfgs", fmax, steps, None, logfile, observer=observer)
    second.attempts = [first.todict()]
    second.solver = f"{first.solver}>lbfgs"
    second.steps += first.steps
    second.wall_s += first.wall_s
    if not second.converged:
        second.message = first.message + " | " + second.message
    return second
