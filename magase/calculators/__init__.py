"""Energy terms and the ASE calculators that combine them."""
from .base import State, Term
from .dipoles import Dipoles
from .fields import CallableField, DipoleSource, ExternalField, FieldSum, UniformField
from .magneto import MagnetoMechanical
from .springs import Springs

__all__ = ["State", "Term", "Springs", "Dipoles", "ExternalField", "UniformField", "DipoleSource",
           "FieldSum", "CallableField", "MagnetoMechanical"]
