"""magase: magneto-mechanical metamaterials on ASE.

Lattice spring networks from gmsh meshes, rigid permanent magnets, external
fields and contact, as an ASE calculator and constraints. Units: mm, g, ms
(N, mJ, MPa), moments in A m^2, fields in mT (see :mod:`magase.units`).
"""
from .errors import (CoincidentMagnetsError, MagaseError, MeshError, MissingGroupError, ModelError, NonFiniteError,
                     ParameterError, StaleCheckpointWarning)
from .grips import Grip
from .mesh import Mesh
from .model import Elastic, Magnet, Model, Rigid

__version__ = "0.1.0"
__all__ = ["Grip", "Mesh", "Model", "Elastic", "Rigid", "Magnet", "MagaseError", "MeshError",
           "MissingGroupError", "ModelError", "NonFiniteError", "ParameterError"]
