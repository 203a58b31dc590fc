"""FixRigid: planar rigid bodies as an ASE constraint.

Each body may translate in the plane and rotate about z. Positions are
rebuilt from the body's reference shape at every step (``adjust_positions``),
so bodies stay rigid to round-off however long the run; forces and momenta
are projected mass-weighted onto rigid motion (``adjust_forces``,
``adjust_momenta``), as ASE's FixCom does for the centre of mass. Magnet
moments (the ``dipole`` array) rotate with their body.

A body's motion can be restricted with ``dof``:

* ``"free"`` (default): x, y and rotation;
* ``"fixed"``: no motion at all;
* ``"translate"``: x and y, no rotation; ``"rotate"``: rotation only;
* ``"x"`` / ``"y"`` or a 2-vector: translation along that line only, no rotation;
* a tuple ``(line, rotate)`` with line one of None (no translation), "xy",
  "x", "y" or a 2-vector, and rotate a bool.

Files: :class:`FixRigid`, :class:`FixPlanar` and :class:`magase.Grip` go
through ``todict()`` and ASE's ``dict2constraint``, so ``.traj`` files (an
optimizer's ``trajectory=``) keep them and ``ase.io.read`` rebuilds them.
ASE looks constraint classes up by name in ``ase.constraints``; importing
magase registers its classes there (:func:`register_with_ase`), so a script
reading such a file must ``import magase`` first.
"""
from __future__ import annotations

import numba
import numpy as np
from ase.constraints import FixConstraint

from .rigid import RigidBodies


def _parse_dof(dof, name):
    """dof spec -> (tmask 0/1/2, direction (2,), rotate 0/1)."""
    table = {"free": ("xy", True), "fixed": (None, False), "translate": ("xy", False),
             "rotate": (None, True), "x": ("x", False), "y": ("y", False)}
    if isinstance(dof, str):
        if dof not in table:
            raise ValueError(f"body {name!r}: dof {dof!r} is not one of {sorted(table)} "
                             "or a (line, rotate) tuple")
        line, rot = table[dof]
    elif isinstance(dof, tuple) and len(dof) == 2 and isinstance(dof[1], (bool, np.bool_)):
        line, rot = dof
    else:
        line, rot = dof, False
    if line is None:
        return 0, np.zeros(2), int(rot)
    if isinstance(line, str):
        if line == "xy":
            return 2, np.zeros(2), int(rot)
        line = {"x": (1.0, 0.0), "y": (0.0, 1.0)}.get(line)
        if line is None:
            raise ValueError(f"body {name!r}: translation line must be 'x', 'y', 'xy' or a 2-vector")
    d = np.asarray(line, float).reshape(-1)[:2]
    n = np.linalg.norm(d)
    if not np.isfinite(n) or n == 0:
        raise ValueError(f"body {name!r}: translation direction {line!r} has no length")
    return 1, d / n, int(rot)


def _dof_to_dict(dof):
    """A dof spec in a form JSON keeps apart (a tuple would come back as a list)."""
    if isinstance(dof, str):
        return dof
    if isinstance(dof, tuple) and len(dof) == 2 and isinstance(dof[1], (bool, np.bool_)):
        line = dof[0]
        return {"line": line if line is None or isinstance(line, str) else np.asarray(line, float).tolist(),
                "rotate": bool(dof[1])}
    return {"line": np.asarray(dof, float).tolist()}


def _dof_from_dict(dof):
    if isinstance(dof, dict) and "line" in dof:
        line = dof["line"]
        line = line if line is None or isinstance(line, str) else tuple(float(x) for x in line)
        return (line, bool(dof["rotate"])) if "rotate" in dof else line
    return dof


def register_with_ase(*classes):
    """Make ASE's ``dict2constraint`` find these constraint classes (``.traj`` reading, default copy).

    ASE 3.30 accepts a name only if it is in ``ase.constraints.__all__`` and
    takes the class from that module's namespace; both get the class. Called
    when magase.constraints and magase.grips are imported. A name ASE itself
    uses is left alone.
    """
    import ase.constraints as ac
    for cls in classes:
        name = cls.__name__
        have = getattr(ac, name, None)
        if have is not None and have is not cls and not getattr(have, "__module__", "").startswith("magase"):
            continue  # an ASE class of that name: never shadow it
        setattr(ac, name, cls)
        if name not in ac.__all__:
            ac.__all__.append(name)


@numba.njit(cache=True)
def _copy_z(new, old):
    for i in range(new.shape[0]):
        new[i, 2] = old[i, 2]


@numba.njit(cache=True)
def _zero_z(vec):
    for i in range(vec.shape[0]):
        vec[i, 2] = 0.0


def _xyz(a, n=None):
    """True for a writeable float64 (N, 3) ndarray (what the column kernels take)."""
    return (type(a) is np.ndarray and a.dtype == np.float64 and a.ndim == 2 and a.shape[1] == 3
            and (n is None or a.shape[0] == n) and a.flags.writeable)


class FixPlanar(FixConstraint):
    """Keep every atom in its plane z = const: no z motion, no z force or momentum.

    ASE's FixedPlane does the same for listed atoms, but its copy() round-trips
    the index list through todict, which dominates a step for 1e4+ atoms;
    this one holds no per-atom data.
    """

    # the column writes compiled: a strided numpy slice assignment cost 5-20 us at 1e4 atoms
    def adjust_positions(self, atoms, new):
        old = atoms.positions
        if _xyz(new) and type(old) is np.ndarray and old.dtype == np.float64 and old.shape == new.shape:
            _copy_z(new, old)
        else:
            new[:, 2] = old[:, 2]

    def adjust_forces(self, atoms, forces):
        if _xyz(forces):
            _zero_z(forces)
        else:
            forces[:, 2] = 0.0

    def adjust_momenta(self, atoms, momenta):
        self.adjust_forces(atoms, momenta)

    def get_removed_dof(self, atoms):
        return len(atoms)

    def index_shuffle(self, atoms, ind):
        pass

    def copy(self):
        return FixPlanar()

    def todict(self):
        return {"name": "FixPlanar", "kwargs": {}}

    def __repr__(self):
        return "FixPlanar()"


class FixRigid(FixConstraint):
    """Planar rigid bodies (see module docstring).

    Parameters
    ----------
    body : (N,) int
        Body index of each atom, -1 for atoms in no body.
    positions : (N, 2 or 3) mm
        Reference configuration that defines each body's shape.
    masses : (N,) g
        Weights of the rigid fit (the atoms' masses).
    dof : dict body index -> dof spec, optional
    names : list of str, optional
        Body names, for messages and ``dof`` keys.
    """

    def __init__(self, body, positions, masses, dof=None, names=None, _bodies=None):
        # from todict() (a file): arrays may come back as lists, and tuple dofs as dicts
        self.bodies = _bodies if _bodies is not None else RigidBodies(np.asarray(body, np.int64), positions, masses)
        K = self.bodies.n_bodies
        self.names = list(names) if names is not None else [f"body{k}" for k in range(K)]
        self.tmask = np.full(K, 2, np.int64)
        self.tdir = np.zeros((K, 2))
        self.rmask = np.ones(K, np.int64)
        self._dof = {}
        for key, spec in (dof or {}).items():
            self.set_dof(key, _dof_from_dict(spec))

    # ------------------------------------------------------------ API
    def index_of(self, key) -> int:
        if isinstance(key, str):
            if key not in self.names:
                raise KeyError(f"no rigid body {key!r}; bodies: {self.names}")
            return self.names.index(key)
        k = int(key)
        if not 0 <= k < self.bodies.n_bodies:
            raise KeyError(f"no rigid body {k}; there are {self.bodies.n_bodies}")
        return k

    def set_dof(self, key, dof):
        """Restrict body ``key`` (name or index) to ``dof`` (see module docstring)."""
        k = self.index_of(key)
        self.tmask[k], self.tdir[k], self.rmask[k] = _parse_dof(dof, self.names[k])
        self._dof[k] = dof

    def get_indices(self):
        return self.bodies.order.copy()

    def poses(self, atoms):
        """(centroids (K, 2) mm, angles (K,) rad) of the bodies in ``atoms``."""
        return self.bodies.poses(atoms.positions)

    def move_body(self, atoms, key, displacement=(0.0, 0.0), rotation=0.0):
        """Move body ``key`` rigidly by ``displacement`` (mm) and ``rotation`` (rad), ignoring dof.

        For grips and protocols that prescribe a body's motion; the dipoles rotate with it.
        """
        k = self.index_of(key)
        c, th = self.bodies.poses(atoms.positions)
        c[k] += np.asarray(displacement, float)[:2]
        th[k] += rotation
        pos = atoms.positions.copy()
        self.bodies.place(pos, c, th)
        self.bodies.sync_moments(atoms.arrays, pos)
        atoms.set_positions(pos, apply_constraint=False)

    # ------------------------------------------------------------ ASE constraint API
    def adjust_positions(self, atoms, new):
        b = self.bodies
        if b.n_bodies == 0:
            return
        old = atoms.positions
        if (type(new) is np.ndarray and new.dtype == np.float64 and new.shape == (b.n_atoms, 3)
                and old.dtype == np.float64 and old.shape == new.shape and new.flags.writeable):
            # one compiled pass (rigid.py): poses, increments reduced to the dofs, placement, z
            turned = b.adjust_positions(old, new, self.tmask, self.tdir, self.rmask)
        else:
            turned = self._adjust_positions_numpy(old, new)
        if turned:  # the moments follow their bodies (the same law as the calculator's)
            b.sync_moments(atoms.arrays, new)

    def _adjust_positions_numpy(self, old, new):
        """adjust_positions for arrays the kernel does not take (the same arithmetic, step by step)."""
        b = self.bodies
        c0, th0 = b.poses(old)
        dc, dth = b.increments(old, new)
        one = self.tmask == 1
        if one.any():
            dc[one] = (dc[one] * self.tdir[one]).sum(1)[:, None] * self.tdir[one]
        dc[self.tmask == 0] = 0.0
        dth[self.rmask == 0] = 0.0
        b.place(new, c0 + dc, th0 + dth)
        new[b.order, 2] = old[b.order, 2]
        return bool(np.any(dth))

    def adjust_forces(self, atoms, forces):
        if self.bodies.n_bodies:
            self.bodies.project(forces, atoms.positions, self.tmask, self.tdir, self.rmask)

    def adjust_momenta(self, atoms, momenta):
        self.adjust_forces(atoms, momenta)

    def get_removed_dof(self, atoms):
        # z of body atoms is counted by FixPlanar; here only the in-plane rigid links
        counts = np.diff(self.bodies.starts)
        kept = self.tmask + self.rmask
        return int((2 * counts - kept).sum())

    def index_shuffle(self, atoms, ind):
        new, alive = self.bodies.subset(ind)
        self.bodies = new
        self.names = [self.names[k] for k in alive]
        self.tmask, self.tdir, self.rmask = self.tmask[alive], self.tdir[alive], self.rmask[alive]
        self._dof = {}

    def copy(self):
        # ASE's default copy goes through todict and a lookup in ase.constraints,
        # which cannot find this class; the reference data is immutable, so share it.
        new = FixRigid(None, None, None, names=self.names, _bodies=self.bodies)
        new.tmask, new.tdir, new.rmask = self.tmask.copy(), self.tdir.copy(), self.rmask.copy()
        new._dof = dict(self._dof)
        return new

    def todict(self):
        """Enough to rebuild the bodies exactly: body per atom, reference shape (each body's atoms
        about its centroid; a pose is relative to it), fit weights (masses), names and dofs."""
        b = self.bodies
        pos = np.zeros((b.n_atoms, 2))
        pos[b.order] = b.ref
        masses = np.ones(b.n_atoms)
        masses[b.order] = b.w
        return {"name": "FixRigid",
                "kwargs": {"body": np.asarray(b.body, np.int64).copy(), "positions": pos, "masses": masses,
                           "names": list(self.names),
                           "dof": {self.names[k]: _dof_to_dict(v) for k, v in self._dof.items()}}}

    def __repr__(self):
        return f"FixRigid({self.bodies.n_bodies} bodies: {self.names})"


register_with_ase(FixPlanar, FixRigid)
