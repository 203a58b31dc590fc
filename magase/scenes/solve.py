"""Calculators and the exact-Newton solver for the scenes, plugged into magase.protocols.

:func:`make_calc` builds the ASE calculator for a list of numba terms:

* ``backend="numba"``: :class:`MagnetoMechanical` over the terms;
* ``backend="lammps"``: a :class:`LammpsCalculator` for the terms LAMMPS has
  (springs, dipoles, fields, conservative contact, harmonic walls, the
  indenter) plus, summed in, the numba calculator for terms marked
  ``lammps = False`` (contact on magnet sites, which LAMMPS keeps out).

:func:`relax` is :func:`magase.protocols.relax` with the scenes' defaults
(solver "exact": the full-Hessian Newton of :mod:`magase.solvers.exact`).
"""
from __future__ import annotations

from ase.calculators.calculator import Calculator, all_changes

from ..calculators import (Contact, CylindricalIndenter, Dipoles, ExternalField, HarmonicWall,
                           MagnetoMechanical, Springs)

__all__ = ["SumCalc", "make_calc", "relax"]
from ..protocols import relax as protocol_relax

LAMMPS_TERMS = (Springs, Contact, Dipoles, ExternalField, HarmonicWall, CylindricalIndenter)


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
        names = []
        for c in calcs:
            b = getattr(c, "backend", type(c).__name__)
            if b not in names:
                names.append(b)
        self.backend = "+".join(names)  # e.g. "lammps+numba"

    @property
    def terms(self):
        return [t for c in self.calcs for t in c.terms]

    def term_list(self):
        return [t for c in self.calcs for t in c.term_list()]

    def term(self, name):
        for c in self.calcs:
            if name in [t.name for t in c.term_list()]:
                return c.term(name)
        raise KeyError(f"no term {name!r}; terms: {[t.name for t in self.term_list()]}")

    def current_dipoles(self, atoms, check=True, pos2d=None):
        return self.calcs[0].current_dipoles(atoms, check=check, pos2d=pos2d)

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
    return SumCalc([lmp, MagnetoMechanical(model, terms=rest)]) if rest else lmp


def relax(atoms, solver="exact", fmax=1e-6, steps=500, max_step=0.5, callback=None, md=None):
    """:func:`magase.protocols.relax` with the scenes' defaults; returns a Relaxation."""
    return protocol_relax(atoms, solver or "exact", fmax=fmax, steps=steps, maxstep=max_step, md=md,
                          callback=callback)
