"""make_calculator: one calculator factory for both backends."""
from __future__ import annotations

from ..errors import ParameterError

BACKENDS = ("numba", "lammps")


def make_calculator(model, backend="numba", **kw):
    """MagnetoMechanical (numba) or LammpsCalculator (lammps) of ``model`` with the same arguments."""
    if backend == "numba":
        from ..calculators import MagnetoMechanical
        return MagnetoMechanical(model, **kw)
    if backend == "lammps":
        from ..calculators.lammps import LammpsCalculator, lammps_available
        if not lammps_available():
            raise ParameterError("backend 'lammps' needs the lammps and mpich wheels: pip install 'magase[lammps]'")
        return LammpsCalculator(model, **kw)
    raise ParameterError(f"unknown backend {backend!r}; expected one of {BACKENDS}")
