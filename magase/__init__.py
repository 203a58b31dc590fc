"""magase: magneto-mechanical metamaterials on ASE.

Lattice spring networks from gmsh meshes, rigid permanent magnets, external
fields and contact, as an ASE calculator and constraints. Units: mm, g, ms
(N, mJ, MPa), moments in A m^2, fields in mT (see :mod:`magase.units`).

numba's compiled-function cache goes to a user folder, never into the
installed package (where leftover ``__pycache__/*.nbi`` files would outlive
``pip uninstall`` and shadow a later editable install): ``$NUMBA_CACHE_DIR``
if set, else ``$MAGASE_CACHE_DIR/numba``, else
``$XDG_CACHE_HOME/magase/numba`` (``~/.cache/magase/numba``).
"""
import os as _os


def _numba_cache_dir():
    """The folder for numba's cache: MAGASE_CACHE_DIR/numba, XDG_CACHE_HOME/magase/numba or ~/.cache/..."""
    root = _os.environ.get("MAGASE_CACHE_DIR")
    if not root:
        base = _os.environ.get("XDG_CACHE_HOME") or (
            _os.environ.get("LOCALAPPDATA") if _os.name == "nt" else None) or _os.path.join(
            _os.path.expanduser("~"), ".cache")
        root = _os.path.join(base, "magase")
    return _os.path.join(_os.path.abspath(_os.path.expanduser(root)), "numba")


def _set_numba_cache_dir():
    """Point NUMBA_CACHE_DIR at the user cache (only if the user has not set it). Before numba loads."""
    if _os.environ.get("NUMBA_CACHE_DIR"):
        return
    _os.environ["NUMBA_CACHE_DIR"] = _numba_cache_dir()
    import sys
    config = sys.modules.get("numba.core.config")
    if config is not None and not getattr(config, "CACHE_DIR", ""):  # numba was imported first
        config.CACHE_DIR = _os.environ["NUMBA_CACHE_DIR"]


_set_numba_cache_dir()

from .errors import (CoincidentMagnetsError, MagaseError, MeshError, MissingGroupError, ModelError, NonFiniteError,
                     ParameterError, StaleCheckpointWarning)
from .grips import Grip
from .mesh import Mesh
from .model import Elastic, Magnet, Model, Rigid

__version__ = "0.1.0"
__all__ = ["Grip", "Mesh", "Model", "Elastic", "Rigid", "Magnet", "MagaseError", "MeshError",
           "MissingGroupError", "ModelError", "NonFiniteError", "ParameterError"]
