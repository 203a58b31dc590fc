"""Energy terms and the ASE calculators that combine them."""
from .base import State, Term
from .contact import Contact
from .dipoles import Dipoles
from .fields import CallableField, DipoleSource, ExternalField, FieldSum, UniformField
from .indenter import CylindricalIndenter
from .lammps import LammpsCalculator, write_lammps_input  # imports lammps only when used
from .magneto import MagnetoMechanical
from .neighbors import VerletList
from .springs import Springs
from .walls import HarmonicWall, SoftWall

__all__ = ["State", "Term", "Springs", "Dipoles", "ExternalField", "UniformField", "DipoleSource",
           "FieldSum", "CallableField", "MagnetoMechanical", "Contact", "HarmonicWall", "SoftWall",
           "CylindricalIndenter", "VerletList", "LammpsCalculator", "write_lammps_input"]
