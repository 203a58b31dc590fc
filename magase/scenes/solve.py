"""Calculators and the exact-Newton solver for the scenes, plugged into magase.protocols.

:func:`make_calc` builds the ASE calculator for a list of numba terms:

* ``backend="numba"``: :class:`MagnetoMechanical` over the terms;
* ``backend="lammps"``: a :class:`LammpsCalculator` for the terms LAMMPS has
  (springs, dipoles, uniform fields, conservative contact) plus, summed in,
  the numba calculator for walls, indenters and terms marked ``lammps = False``
  (contact on magnet sites), which the in-process LAMMPS backend does not take.

:func:`relax` with ``solver="exact"`` runs :class:`.newton.Newton` (full
Hessian, saddle escape); any other name goes to :func:`magase.protocols.relax`
("newton" = their spring-preconditioned L-BFGS, "lbfgs", "fire", "md", ...).
:class:`ExactMixin` gives a :class:`magase.protocols.Protocol` the exact
solver while keeping its increment loop, outputs and resume.
"""
from __future__ import annotations

import copy
import time

from ase.calculators.calculator import Calculator, all_changes

from ..calculators import (Contact, CylindricalIndenter, Dipoles, ExternalField, HarmonicWall,
                           MagnetoMechanical, Springs)
from ..protocols import Relaxation, generalized_fmax
from ..protocols import relax as protocol_relax
from .newton import Newton

ATOM_TERMS = (Springs, Contact, HarmonicWall, CylindricalIndenter)
MAGNET_TERMS = (Dipoles, ExternalField)
LAMMPS_TERMS = (Springs, Contact, Dipoles, ExternalField)


class SumCalc(Calculator):
    """Sum of calculators (energy, forces, term_energies merged); ``model`` of the first.

    ``terms`` lists every calculator's terms, so the protocols find walls and indenters.
    """

    implemented_properties = ["energy", "free_energy", "forces"]
    nolabel = True

    def __init__(self, calcs):
        super().__init__()
        self.calcs = calcs
        self.model = calcs[0].model

    @property
    def terms(self):
        return [t for c in self.calcs for t in c.terms]

    def check_state(self, atoms, tol=1e-15):
        return ["positions"] if any(c.check_state(atoms) for c in self.calcs) else []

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
    """ASE calculator of ``terms`` (numba Term instances) on ``backend`` ("numba" or "lammps")."""
    terms = list(terms)
    if backend == "numba":
        return MagnetoMechanical(model, terms=terms)
    if backend != "lammps":
        raise ValueError(f"backend: expected 'numba' or 'lammps', got {backend!r}")
    from ..calculators.lammps import LammpsCalculator
    in_lmp = [isinstance(t, LAMMPS_TERMS) and getattr(t, "lammps", True) for t in terms]
    lmp = LammpsCalculator(model, terms=[t for t, k in zip(terms, in_lmp) if k])
    rest = [t for t, k in zip(terms, in_lmp) if not k]
    calc = SumCalc([lmp, MagnetoMechanical(model, terms=rest)]) if rest else lmp
    # numba twins of the LAMMPS terms, for the Hessian (same parameters, bound to the model)
    calc.hessian_terms = [copy.copy(t) for t in terms]
    for t in calc.hessian_terms:
        t.bind(model)
    return calc


def hessian_terms(calc):
    """(atom terms, magnet terms): numba terms equal to the calculator's, for :class:`Newton`."""
    terms = getattr(calc, "hessian_terms", None)
    if terms is None:
        terms = [getattr(t, "term", t) for t in calc.terms]
    else:  # keep the twins' parameters in step with the live terms (moved walls, ramped fields)
        live = {getattr(t, "term", t).name: getattr(t, "term", t) for t in calc.terms}
        for t in terms:
            src = live.get(t.name)
            for attr in ("position", "center", "field"):
                if src is not None and hasattr(src, attr):
                    setattr(t, attr, getattr(src, attr))
    return ([t for t in terms if isinstance(t, ATOM_TERMS)],
            [t for t in terms if isinstance(t, MAGNET_TERMS)])


def relax(atoms, solver="exact", fmax=1e-6, steps=500, max_step=0.5, callback=None, md=None):
    """Relax ``atoms``; returns a :class:`magase.protocols.Relaxation`."""
    if solver not in (None, "exact"):
        return protocol_relax(atoms, solver, fmax=fmax, steps=steps, md=md)
    t0 = time.perf_counter()
    aterms, mterms = hessian_terms(atoms.calc)
    nw = Newton(atoms, aterms, mterms, fmax=fmax, max_step=max_step)
    ok = nw.run(steps, callback=callback)
    fm = generalized_fmax(atoms)
    return Relaxation(bool(ok), "exact", nw.nsteps, fm, float(atoms.get_potential_energy()),
                      time.perf_counter() - t0, "" if ok else f"exact: fmax {fm:.3g} N after {nw.nsteps} steps")


class ExactMixin:
    """Protocol mixin: ``solver="exact"`` relaxes each increment with :func:`relax`."""

    max_step = 0.5

    def _relax(self, i):
        if self.solver != "exact":
            return super()._relax(i)
        self.apply(i)
        return relax(self.atoms, "exact", self.fmax, self.steps, self.max_step)
