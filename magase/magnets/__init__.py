"""Finite magnets: shapes (cylinders, cuboids) and the point / distributed / charges / exact /
tabulated models of their interaction (:class:`FiniteMagnets`, an energy term)."""
from .shapes import Cuboid, Cylinder, as_shape, cross_section, distributed_dipoles
from .term import MODELS, FiniteMagnets, OverlappingMagnetsError
from .pair import evaluate, pair, pair_term

__all__ = ["Cuboid", "Cylinder", "as_shape", "cross_section", "distributed_dipoles", "MODELS",
           "FiniteMagnets", "OverlappingMagnetsError", "evaluate", "pair", "pair_term"]
