"""Shared machinery of the structure builders: a safe gmsh session, checks, groups.

Every builder validates its parameters *before* gmsh runs (so bad geometry
raises :class:`magase.errors.GeometryError`, never a gmsh crash), then builds
its geometry in a fresh gmsh model inside :func:`session`, meshes it with
:func:`mesh_and_read` and turns it into a :class:`magase.model.Model` with
:func:`to_model`.
"""
from __future__ import annotations

import contextlib
import itertools
import math
import os

import numpy as np

from ..errors import GeometryError, ParameterError

_counter = itertools.count()

# Options fixed for every build: the same parameters must give the same mesh.
# Frontal-Delaunay (6) gives the near-equilateral triangles a lattice spring
# model wants; one thread because gmsh's parallel meshing is not reproducible.
DETERMINISTIC = {
    "General.Terminal": 0,
    "General.NumThreads": 1,
    "Mesh.Algorithm": 5,
    "Mesh.RandomSeed": 1,
    "Mesh.RandomFactor": 1e-9,
    "Mesh.MeshSizeFromPoints": 0,
    "Mesh.MeshSizeExtendFromBoundary": 0,
    "Mesh.MeshSizeFromCurvature": 0,
    "Mesh.ElementOrder": 1,
    "Mesh.RecombineAll": 0,
    "Mesh.Smoothing": 1,
}


# --------------------------------------------------------------- checks
#: parameters that are not geometry (a bad value is a ParameterError, not a GeometryError), with units
MATERIAL_UNITS = {"E": "MPa", "thickness": "mm", "density": "g/mm^3", "rigid_density": "g/mm^3",
                  "magnet_density": "g/mm^3", "moment": "A m^2", "magnetization": "A/m",
                  "magnet_volume": "mm^3", "Br": "T"}
#: geometry parameters without a length unit
RATIOS = ("w_over_L", "a_over_b")


def unit_of(name):
    """The unit of a builder parameter ("" for ratios; lengths are mm)."""
    return MATERIAL_UNITS.get(name, "" if name in RATIOS else "mm")


def check_positive(**kw):
    """Each keyword value must be a finite number > 0; the error names the parameter and its unit.

    Material parameters (E, densities, moments, thickness) raise ParameterError, geometry GeometryError.
    """
    for name, v in kw.items():
        try:
            ok = not isinstance(v, bool) and math.isfinite(float(v)) and float(v) > 0
        except (TypeError, ValueError):
            ok = False
        if not ok:
            unit = unit_of(name)
            cls = ParameterError if name in MATERIAL_UNITS else GeometryError
            raise cls(f"{name}{f' ({unit})' if unit else ''}: expected a finite number > 0, got {v!r}")


def check_count(**kw):
    for name, v in kw.items():
        if not (isinstance(v, (int, np.integer)) and v >= 1):
            raise GeometryError(f"{name}: expected an integer >= 1, got {v!r}")


def require(cond, msg):
    if not cond:
        raise GeometryError(msg)


def unit_vector(d, name):
    """A direction as a normalized 3-vector (2-vectors get z = 0; angles in degrees are in-plane)."""
    if np.ndim(d) == 0:
        try:
            a = math.radians(float(d))
        except (TypeError, ValueError):
            a = math.nan
        if not math.isfinite(a):
            raise GeometryError(f"{name}: expected a finite angle (deg) or a nonzero 2- or 3-vector, got {d!r}")
        return (math.cos(a), math.sin(a), 0.0)
    v = np.asarray(d, float).reshape(-1)
    if v.shape == (2,):
        v = np.append(v, 0.0)
    if v.shape != (3,) or not np.isfinite(v).all() or np.linalg.norm(v) == 0:
        raise GeometryError(f"{name}: expected an angle (deg) or a nonzero 2- or 3-vector, got {d!r}")
    return tuple((v / np.linalg.norm(v)).tolist())


# --------------------------------------------------------------- session
def restore_signals():
    """Put back what gmsh's library changes in the process: it installs its own handlers for SIGPIPE,
    SIGSEGV and others and, when finalized, sets them to the default action. Python ignores SIGPIPE
    (a write to a closed pipe raises BrokenPipeError); with the default action the process was killed
    silently instead (`magase list | head` after meshing). (faulthandler's SIGSEGV handler is not
    re-armed: enabling it needs a real file, which a captured sys.stderr is not.)"""
    import signal
    import threading
    if threading.current_thread() is not threading.main_thread():
        return  # signal.signal works only there; gmsh in a worker thread leaves the main one alone
    if hasattr(signal, "SIGPIPE"):
        signal.signal(signal.SIGPIPE, signal.SIG_IGN)


@contextlib.contextmanager
def session(name, options=None):
    """A fresh gmsh model with deterministic options; gmsh left as it was found.

    If gmsh was not initialized, it is initialized here and finalized on exit;
    otherwise only the model made here is removed (a user's own models stay).
    """
    import gmsh

    own = not gmsh.isInitialized()
    if own:
        gmsh.initialize(readConfigFiles=False)
        restore_signals()
    previous = gmsh.model.getCurrent() if not own else None
    model = f"magase-{name}-{next(_counter)}"
    saved = {k: gmsh.option.getNumber(k) for k in DETERMINISTIC} if not own else {}
    try:
        gmsh.model.add(model)
        for k, v in {**DETERMINISTIC, **(options or {})}.items():
            gmsh.option.setNumber(k, v)
        yield gmsh
    finally:
        try:
            if own:
                gmsh.finalize()
                restore_signals()
            else:
                gmsh.model.setCurrent(model)
                gmsh.model.remove()
                for k, v in saved.items():
                    gmsh.option.setNumber(k, v)
                if previous:
                    with contextlib.suppress(Exception):
                        gmsh.model.setCurrent(previous)
        except Exception:  # never mask the builder's own error
            pass


def add_group(gmsh, dim, tags, name):
    """A physical group named ``name`` over the entities ``tags`` of dimension ``dim``."""
    tags = sorted(int(t) for t in tags)
    if not tags:
        raise GeometryError(f"physical group {name!r} would be empty: the geometry has no such part")
    return gmsh.model.addPhysicalGroup(dim, tags, name=name)


def surfaces_by_centre(gmsh):
    """[(tag, (x, y), area)] of every surface of the OCC model, in tag order."""
    out = []
    for _, tag in gmsh.model.getEntities(2):
        x, y, _ = gmsh.model.occ.getCenterOfMass(2, tag)
        out.append((tag, (x, y), gmsh.model.occ.getMass(2, tag)))
    return out


def boundary_curves(gmsh, surfaces):
    """Curves bounding the union of ``surfaces`` (curves shared by two of them are interior)."""
    count = {}
    for s in surfaces:
        for _, c in gmsh.model.getBoundary([(2, s)], combined=False, oriented=False):
            count[abs(c)] = count.get(abs(c), 0) + 1
    return sorted(c for c, n in count.items() if n == 1)


def mesh_and_read(gmsh, msh_path=None):
    """Mesh in 2D, optionally write ``msh_path`` (gmsh 4.1, lengths in mm) and read it back."""
    from ..mesh import Mesh

    gmsh.model.mesh.generate(2)
    if msh_path is not None:
        gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
        gmsh.option.setNumber("Mesh.Binary", 0)
        gmsh.write(os.fspath(msh_path))
    return Mesh.from_gmsh(length_unit="mm")


# --------------------------------------------------------------- model
def split_bodies(mesh, names):
    """A mesh whose groups ``names`` are split into one group per gmsh surface.

    A published group such as ``Magnetic`` (S3) or ``Magnet 1`` (S4) holds many
    disjoint magnets; each must be its own rigid body with its own dipole, so
    the model sees ``Magnetic#1`` ... ``Magnetic#9``. The .msh keeps the
    published grouping. Other groups keep their names and ids.
    """
    from ..mesh import Mesh

    groups = {n: g for n, g in mesh.groups.items() if n not in names}
    tri_group = mesh.tri_group.copy()
    nxt = max(mesh.groups.values()) + 1
    split = {}
    for name in names:
        gid = mesh.groups[name]
        sel = mesh.tri_group == gid
        ents = np.unique(mesh.tri_entity[sel])
        order = _order_by_position(mesh, sel, ents)
        split[name] = []
        for k, ent in enumerate(order, start=1):
            sub = f"{name}#{k}"
            groups[sub] = nxt
            tri_group[sel & (mesh.tri_entity == ent)] = nxt
            split[name].append(sub)
            nxt += 1
    out = Mesh(mesh.points, mesh.triangles, tri_group, groups, dict(mesh.node_groups),
               mesh.source, mesh.tri_entity.copy())
    return out, split


def _order_by_position(mesh, sel, ents):
    """Entities sorted by centroid (y, then x, rounded): a numbering independent of gmsh tags."""
    cents = []
    for ent in ents:
        t = np.flatnonzero(sel & (mesh.tri_entity == ent))
        a = mesh.areas[t]
        c = (a[:, None] * mesh.points[mesh.triangles[t]].mean(1)).sum(0) / a.sum()
        cents.append((round(c[1], 6), round(c[0], 6), ent))
    return [e for _, _, e in sorted(cents)]


def group_centroid(mesh, name):
    t = mesh.triangles_of(name)
    a = mesh.areas[t]
    return (a[:, None] * mesh.points[mesh.triangles[t]].mean(1)).sum(0) / a.sum()


def to_model(mesh, materials, info):
    from ..model import Model

    model = Model.from_mesh(mesh, materials)
    model.info.update(info)
    return model
