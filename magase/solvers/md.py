"""Damped molecular dynamics at T = 0 (ViscousVerlet) with a stability guard and blow-up detection.

Velocity Verlet (and Langevin, which is Verlet with friction) is stable for
dt < 2 / omega_max. We bound omega_max^2 from above with Gershgorin's
theorem on the mass-weighted stiffness matrix: for atom i,

    omega_i^2 <= sum_bonds 2k (1/m_i + 1/sqrt(m_i m_j))  (+ contact / wall stiffness / m_i)

(U = k (r - r0)^2 has stiffness 2k), evaluated in the generalized
coordinates (:mod:`magase.solvers.coordinates`) so a rigid body counts with its mass and
moment of inertia. The magnets' terms (pairs, external fields) add their Hessian in the
bodies' coordinates at the current state (central differences, :meth:`HessianAssembler.magnet_hessian`):
a magnet sits at its body's centre, so a per-atom bound sees its pull but not the torques' stiffness
on the body's rotation (|m| |B| in a field), which sets the limit where the springs are soft
(benchmarks/bench_timestep.py, docs/stability.md). :func:`stable_timestep` returns 2 / max omega_i;
:func:`run_md` refuses a timestep above ``safety`` times it, and stops with
:class:`BlowUpError` when an atom moves more than a fraction of the shortest
bond in one step or the total energy jumps.
"""
from __future__ import annotations

import time

import numpy as np

from .damped import ViscousVerlet
from ..errors import MagaseError, NonFiniteError, ParameterError
from .coordinates import Coordinates
from .hessian import HessianAssembler, calculator_terms, preconditioner


class UnstableTimestepError(ParameterError):
    """An MD timestep above the stability limit."""


class BlowUpError(MagaseError, FloatingPointError):
    """MD diverged (displacement or energy jump, non-finite values)."""


def term_stiffness(calc, atoms):
    """Per-atom stiffness bound (N/mm) that the terms other than the springs declare
    (``term.stiffness``: contact, walls, indenter, magnet pairs)."""
    from ..calculators.base import State
    n = len(atoms)
    pos = np.ascontiguousarray(atoms.positions[:, :2])
    mu = atoms.arrays.get("dipole", np.zeros((n, 3)))
    st = State(positions=pos, dipoles=mu, velocities=None, forces=np.zeros((n, 2)), torques=np.zeros(n),
               magnets=np.flatnonzero(np.abs(mu).sum(1) > 0))
    extra = np.zeros(n)
    for t in calculator_terms(calc):
        if not getattr(t, "preconditions", False):
            extra += t.stiffness(st)
    return extra


SLOW_MAGNET_MODELS = ("distributed", "charges", "exact")  # finite-magnet models too slow for the estimate


class _MagnetTermsOnly:
    """The magnet terms of a calculator, as HessianAssembler asks for them (the others may declare none)."""

    def __init__(self, calc, terms):
        self.terms, self.current_dipoles = terms, calc.current_dipoles


def magnet_stiffness(co, calc):
    """Reduced Hessian (m, m) N/mm of the magnet terms (pairs, fields) at the current state, or None."""
    terms = [t for t in calculator_terms(calc) if getattr(t, "hessian_kind", None) == "magnets"]
    if not terms or not co.K or not co.magnets.size or not hasattr(calc, "current_dipoles"):
        return None
    if any(getattr(t, "model", None) in SLOW_MAGNET_MODELS for t in terms):
        return None  # 6 evaluations per magnet body of a model at 1-150 ms per pair: left to the per-atom bound
    asm = HessianAssembler(co, _MagnetTermsOnly(calc, terms))
    J = co.body_jacobian()
    import scipy.sparse as sp
    return (J.T @ sp.csr_matrix(asm.magnet_hessian(co.positions())) @ J).tocsr()


def stable_timestep(atoms, calc=None):
    """Upper stability limit (ms) of explicit MD on ``atoms``: 2 / omega_max (see module docstring).

    Gershgorin on the mass-weighted spring Hessian in the generalized coordinates (free
    atoms; grips' lines; a body's x, y and L theta, all with the body's mass, L its radius
    of gyration), which is how a rigid body actually moves; held coordinates drop out.
    """
    calc = atoms.calc if calc is None else calc
    co = Coordinates(atoms)
    if co.m == 0:
        return np.inf
    H = preconditioner(co, calc).tocoo()
    T = co.tangent(co.positions())
    m = np.repeat(atoms.get_masses().astype(float), 2)
    extra = np.repeat(term_stiffness(calc, atoms), 2)
    T2 = T.multiply(T)
    mass = np.asarray(T2.T @ m).ravel()
    kdiag = np.asarray(T2.T @ extra).ravel()
    w2 = np.bincount(H.row, weights=np.abs(H.data) / np.sqrt(mass[H.row] * mass[H.col]), minlength=co.m)
    w2 = w2 + kdiag / mass
    Hm = magnet_stiffness(co, calc)
    if Hm is not None:
        Hm = abs(Hm).tocoo()
        w2 = w2 + np.bincount(Hm.row, weights=Hm.data / np.sqrt(mass[Hm.row] * mass[Hm.col]), minlength=co.m)
    wmax = float(np.sqrt(w2.max()))
    return np.inf if wmax == 0 else 2.0 / wmax


def check_timestep(atoms, timestep, safety=0.9):
    """Raise UnstableTimestepError if ``timestep`` (ms) exceeds ``safety`` x the stability limit."""
    limit = stable_timestep(atoms)
    if not (timestep > 0 and np.isfinite(timestep)):
        raise UnstableTimestepError(f"MD timestep: expected a finite value > 0 ms, got {timestep!r}")
    if timestep > safety * limit:
        raise UnstableTimestepError(
            f"MD timestep {timestep:.3g} ms exceeds {safety} x the stability limit {limit:.3g} ms "
            f"(2/omega_max from the stiffest bonds and lightest nodes); use timestep <= {safety * limit:.3g} ms")
    return limit


def _shortest_bond(calc):
    r0 = [t.r0[t.r0 > 0] for t in calculator_terms(calc) if getattr(t, "preconditions", False)]
    r0 = np.concatenate(r0) if r0 else np.zeros(0)
    return float(r0.min()) if r0.size else 1.0


def _driver(atoms, timestep, friction, fused):
    """FusedViscousVerlet where it can fuse the calculator and constraints (the same trajectory,
    compiled), else ViscousVerlet; fused=True insists (ParameterError naming what cannot fuse)."""
    if fused is not False:
        from ..errors import ParameterError
        from .fused import FusedViscousVerlet
        try:
            return FusedViscousVerlet(atoms, timestep, friction=friction, logfile=None)
        except ParameterError:
            if fused:
                raise
    return ViscousVerlet(atoms, timestep, friction=friction, logfile=None)


def run_md(atoms, timestep, steps, friction, fmax=None, check_every=10, load=None, safety=0.9,
           jump=0.2, observer=None, fused=None):
    """Damped MD at T = 0 (:class:`magase.damped.ViscousVerlet`: velocity Verlet with viscous
    damping, no random numbers) for ``steps`` steps of ``timestep`` ms.

    friction : 1/ms (the paper's damping time tau gives friction = 1/tau).
    fmax : N; stop early once the largest generalized force (RigidBodyFilter) is below it.
    load : callable(fraction in (0, 1]) applied every ``check_every`` steps (a ramp).
    jump : blow-up if any atom moves more than ``jump`` x the shortest bond in one step.
    fused : None (default) -- :class:`~.fused.FusedViscousVerlet` where the terms and constraints
        allow it, else ViscousVerlet (the same trajectory); True -- fused or ParameterError; False -- never.
    Returns a dict: converged, steps, fmax_N, energy_mJ, wall_s, stable_dt_ms, driver.
    """
    t0 = time.perf_counter()
    limit = check_timestep(atoms, timestep, safety)
    steps = int(steps)
    dyn = _driver(atoms, timestep, float(friction), fused)
    co = Coordinates(atoms)
    lmin = _shortest_bond(atoms.calc)
    state = {"pos": atoms.positions.copy(), "etot": None, "done": 0, "fmax": np.inf}

    def total_energy():
        return atoms.get_potential_energy() + atoms.get_kinetic_energy()

    state["etot"] = total_energy()
    done = 0
    converged = False
    while done < steps:
        chunk = min(check_every, steps - done)
        try:
            dyn.run(chunk)
        except NonFiniteError as err:
            raise BlowUpError(f"MD blew up after {done + chunk} steps of {timestep:.3g} ms: {err}") from err
        done += chunk
        pos = atoms.positions
        move = np.sqrt(((pos - state["pos"]) ** 2).sum(1)).max() / chunk
        e = total_energy()
        if not np.isfinite(e) or move > jump * lmin:
            raise BlowUpError(f"MD blew up after {done} steps of {timestep:.3g} ms: an atom moved "
                              f"{move:.3g} mm per step (limit {jump * lmin:.3g} mm), energy {e:.6g} mJ; "
                              f"reduce the timestep (stability limit {limit:.3g} ms) or the loading rate")
        if state["etot"] is not None and e - state["etot"] > 10.0 * (abs(state["etot"]) + 1e-9) and load is None:
            raise BlowUpError(f"MD blew up after {done} steps: total energy jumped from "
                              f"{state['etot']:.6g} to {e:.6g} mJ with a constant load")
        state["pos"] = pos.copy()
        state["etot"] = e
        if load is not None:
            load(min(1.0, done / steps))
        if observer is not None:
            observer()
        if fmax is not None:
            state["fmax"] = co.fmax(co.forces())
            if state["fmax"] < fmax and load is None:
                converged = True
                break
    if fmax is not None and not converged:
        state["fmax"] = co.fmax(co.forces())
        converged = state["fmax"] < fmax
    from ..pitfalls import warn_close_dipoles
    warn_close_dipoles(atoms)
    return {"converged": bool(converged), "steps": done, "fmax_N": state["fmax"],
            "energy_mJ": float(atoms.get_potential_energy()), "wall_s": time.perf_counter() - t0,
            "stable_dt_ms": limit, "driver": type(dyn).__name__}
