"""magase: magneto-mechanical metamaterials on ASE.

Lattice spring networks from gmsh meshes, rigid permanent magnets, external
fields and contact, as an ASE calculator and constraints. Units: mm, g, ms
(N, mJ, MPa), moments in A m^2, fields in mT (see :mod:`magase.units`).

numba's compiled-function cache goes to a user folder, never into the
installed package (where leftover ``__pycache__/*.nbi`` files would outlive
``pip uninstall`` and shadow a later editable install): ``$NUMBA_CACHE_DIR``
if set, else ``$MAGASE_CACHE_DIR/numba``, else
``$XDG_CACHE_HOME/magase/numba`` (``~/.cache/magase/numba``), and inside it a
folder named by a hash of magase's kernel sources (the files that use numba),
``magase-src-<hash>``. numba
checks a cached kernel against its own file only: a kernel that calls a
kernel of another module keeps the callee's old code after that module
changes (a silently stale result; seen here as a crash after an update), so
each version of the sources gets its own cache.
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


def _sources_hash(marker=b"numba"):
    """16 hex digits hashing the package's .py files that contain ``marker`` (all of them for None;
    names and bytes; about 10 ms): by default those that use numba, so an edit elsewhere keeps the
    compiled kernels."""
    import hashlib
    root = _os.path.dirname(_os.path.abspath(__file__))
    h = hashlib.blake2b(digest_size=8)
    for d, _, files in sorted(_os.walk(root)):
        for f in sorted(x for x in files if x.endswith(".py")):
            path = _os.path.join(d, f)
            with open(path, "rb") as fh:
                text = fh.read()
            if marker is None or marker in text:
                h.update(_os.path.relpath(path, root).encode())
                h.update(text)
    return h.hexdigest()


def _set_numba_cache_dir():
    """Point NUMBA_CACHE_DIR at <the user's NUMBA_CACHE_DIR or the user cache>/magase-src-<hash of
    the sources> (idempotent: worker processes inherit it unchanged). Before numba loads."""
    leaf = "magase-src-" + _sources_hash()
    base = _os.environ.get("NUMBA_CACHE_DIR") or _numba_cache_dir()
    if _os.path.basename(_os.path.normpath(base)) != leaf:
        base = _os.path.join(base, leaf)
    _os.environ["NUMBA_CACHE_DIR"] = base
    import sys
    config = sys.modules.get("numba.core.config")
    if config is not None:  # numba was imported first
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
