"""Calculators and solvers for the scenes: one call to relax, whatever the backend.

:func:`make_calc` builds the ASE calculator for a list of numba terms:

* ``backend="numba"``: :class:`MagnetoMechanical` over the terms;
* ``backend="lammps"``: a :class:`LammpsCalculator` for the terms LAMMPS has
  (springs, dipoles, uniform fields, conservative contact) plus, summed in,
  the numba calculator for the rest (walls, indenters), whose LAMMPS forms
  (``fix wall/harmonic``, ``fix indent``) the in-process backend lacks.

The calculator carries ``atom_terms`` and ``magnet_terms``: numba terms
equal to the backend's, from which :mod:`.newton` builds Hessians.

:func:`relax` minimizes: ``"newton"`` (default, :class:`.newton.Newton`),
``"fire"`` or ``"lbfgs"`` (ASE optimizers through RigidBodyFilter).
:func:`md_relax` is damped dynamics (ASE Langevin at T = 0 with the paper's
damping time) until the forces fall below fmax or the time runs out.
"""
from __future__ import annotations

import numpy as np
from ase.calculators.calculator import Calculator, all_changes

from ..calculators import (Contact, CylindricalIndenter, Dipoles, ExternalField, HarmonicWall,
                           MagnetoMechanical, Springs)
from ..optimize import RigidBodyFilter
from .newton import Newton

ATOM_TERMS = (Springs, Contact, HarmonicWall, CylindricalIndenter)
MAGNET_TERMS = (Dipoles, ExternalField)


class SumCalc(Calculator):
    """Sum of calculators (energy, forces, term_energies merged); ``model`` of the first."""

    implemented_properties = ["energy", "free_energy", "forces"]
    nolabel = True

    def __init__(self, calcs):
        super().__init__()
        self.calcs = calcs
        self.model = calcs[0].model

    def check_state(self, atoms, tol=1e-15):
        return ["positions"] if any(c.check_state(atoms) for c in self.calcs) or not self.results else []

    def calculate(self, atoms=None, properties=("energy",), system_changes=all_changes):
        super().calculate(atoms, properties, system_changes)
        e, f, terms, extra = 0.0, 0.0, {}, {}
        for c in self.calcs:
            e += c.get_potential_energy(atoms)
            f = f + c.get_forces(atoms)
            terms.update(c.results.get("term_energies", {}))
            extra.update({k: v for k, v in c.results.items() if k not in ("energy", "forces", "free_energy")})
        self.results = {**extra, "energy": e, "free_energy": e, "forces": f, "term_energies": terms}


def make_calc(model, terms, backend="numba"):
    """ASE calculator of ``terms`` (bound numba Term instances) on the chosen backend."""
    terms = list(terms)
    if backend == "numba":
        calc = MagnetoMechanical(model, terms=terms)
    elif backend == "lammps":
        from ..calculators import LammpsCalculator
        import copy
        in_lmp = [copy.deepcopy(t) for t in terms if isinstance(t, (Springs, Contact) + MAGNET_TERMS)]
        rest = [t for t in terms if not isinstance(t, (Springs, Contact) + MAGNET_TERMS)]
        lmp = LammpsCalculator(model, terms=in_lmp)
        calc = SumCalc([lmp, MagnetoMechanical(model, terms=rest)]) if rest else lmp
        for t in terms:  # the numba copies only serve the Hessian
            t.bind(model)
    else:
        raise ValueError(f"backend: expected 'numba' or 'lammps', got {backend!r}")
    calc.atom_terms = [t for t in terms if isinstance(t, ATOM_TERMS)]
    calc.magnet_terms = [t for t in terms if isinstance(t, MAGNET_TERMS)]
    return calc


def relax(atoms, solver="newton", fmax=1e-6, steps=500, callback=None, max_step=2.0):
    """Minimize ``atoms`` (calculator from :func:`make_calc`); returns (converged, steps)."""
    calc = atoms.calc
    if solver in (None, "newton"):
        nw = Newton(atoms, calc.atom_terms, calc.magnet_terms, fmax=fmax, max_step=max_step)
        ok = nw.run(steps, callback=callback)
        return ok, nw.nsteps
    from ase.optimize import FIRE, LBFGS
    opt = {"fire": lambda f: FIRE(f, logfile=None, dt=0.05, maxstep=0.2),
           "lbfgs": lambda f: LBFGS(f, logfile=None, maxstep=0.2)}[solver](RigidBodyFilter(atoms))
    ok = opt.run(fmax=fmax, steps=steps)
    return bool(ok), opt.nsteps


def md_relax(atoms, timestep, damping, duration, fmax=1e-4, check_every=200, callback=None):
    """Damped MD (Langevin, T = 0, friction 1/damping) for up to ``duration`` ms.

    timestep, damping, duration: ms. Stops early when the largest generalized
    force (RigidBodyFilter) is below fmax (N) and the atoms are nearly at rest.
    Returns (settled, steps, time_ms).
    """
    from ase.md.langevin import Langevin

    if not atoms.has("momenta"):
        atoms.set_momenta(np.zeros((len(atoms), 3)))
    dyn = Langevin(atoms, timestep=timestep, temperature_K=0.0, friction=1.0 / damping, fixcm=False)
    filt = RigidBodyFilter(atoms)
    n = int(round(duration / timestep))
    done = 0
    while done < n:
        k = min(check_every, n - done)
        dyn.run(k)
        done += k
        if callback is not None and callback(atoms, done * timestep):
            return False, done, done * timestep
        f = np.linalg.norm(filt.get_forces(), axis=1).max()
        v = np.abs(atoms.get_velocities()).max()
        if f < fmax and v < 1e-6:
            return True, done, done * timestep
    return False, done, done * timestep


def body_term_energy(atoms):
    """Energy of each term (mJ) of the last evaluation."""
    atoms.get_potential_energy()
    return {k: float(v) for k, v in atoms.calc.results["term_energies"].items()}
