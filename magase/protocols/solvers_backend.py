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
        from ..calculators.lammps import LammpsCalculator, lammps_status
        ok, why = lammps_status()
        if not ok:
            raise ParameterError(f"backend 'lammps' needs the lammps and mpich wheels: "
                                 f"pip install 'magase[lammps]' ({why})")
        return LammpsCalculator(model, **kw)
    raise ParameterError(f"unknown backend {backend!r}; expected one of {BACKENDS}")
