"""Model: a mesh with materials, turned into a lattice spring network with rigid magnets.

Every kept mesh node is an atom. Elastic triangles give springs; rigid parts
(cases, pins, magnets) group into rigid bodies. Interior nodes of rigid
bodies carry no physics and are dropped unless ``keep_interior=True``: only
the skin of a body (nodes touching elastic material or the mesh boundary)
is kept, plus one *magnet site* atom at the area centroid of every magnet
part, which carries its moment. The body keeps its total mass and moment of
inertia (the masses of the kept atoms are rescaled, see ``_rigid_masses``).

Springs (paper eq. 1, U = k (r - r0)^2): every elastic triangle adds to each
of its three edges

* ``springs="regular"``: sqrt(3)/8 E h, so an interior bond of a regular
  lattice gets sqrt(3)/4 E h and a boundary bond (one triangle) half that,
  on every boundary loop, holes included;
* ``springs="area"``: E h A / (2 l^2), which equals the regular value on an
  equilateral triangle and gives every triangle, whatever its shape, the
  continuum energy (3/2) E h A eps^2 under a uniform dilation eps (plane
  stress, Poisson ratio 1/3).
"""
from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from . import units
from .errors import CoincidentMagnetsError, MissingGroupError, ModelError


@dataclass
class Elastic:
    """Elastic material. E: Young's modulus (MPa); thickness (mm); density (g/mm^3)."""
    E: float
    thickness: float
    density: float = 1.25e-3
    kind: str = field(default="elastic", init=False)


@dataclass
class Rigid:
    """Rigid part of body ``body``. thickness (mm); density (g/mm^3)."""
    body: str
    thickness: float
    density: float = 7.5e-3
    kind: str = field(default="rigid", init=False)


@dataclass
class Magnet:
    """Rigid permanent magnet in body ``body``.

    moment: A m^2; or magnetization (A/m) times volume (mm^3, default part
    area x thickness). direction: 3-vector (normalized), in the rest state.
    shape: the magnet's own shape for the finite-magnet models (:mod:`magase.magnets`):
    {"kind": "cylinder", "d": mm, "h": mm} or {"kind": "cuboid", "a": mm, "b": mm, "h": mm}
    (a along the body's x at rest); None: point dipole only.
    """
    body: str
    thickness: float
    moment: float | None = None
    magnetization: float | None = None
    direction: tuple = (1.0, 0.0, 0.0)
    density: float = 7.5e-3
    volume: float | None = None
    shape: dict | None = None
    kind: str = field(default="magnet", init=False)


_KINDS = {"elastic": Elastic, "rigid": Rigid, "magnet": Magnet}
_ARRAYS = ("positions", "masses", "body", "part", "boundary", "radius", "dipole",
           "bonds", "bond_k", "bond_r0", "triangles", "boundary_edges", "mesh_node")


@dataclass
class Model:
    """Lattice spring model (arrays over N atoms, B bonds; units mm, g, N/mm, A m^2)."""
    positions: np.ndarray  # (N, 2) rest positions, mm
    masses: np.ndarray  # (N,) g
    body: np.ndarray  # (N,) int, -1 elastic
    bonds: np.ndarray  # (B, 2) int
    bond_k: np.ndarray  # (B,) N/mm
    bond_r0: np.ndarray  # (B,) mm
    dipole: np.ndarray | None = None  # (N, 3) A m^2 at rest
    part: np.ndarray | None = None  # (N,) physical group id
    boundary: np.ndarray | None = None  # (N,) bool
    radius: np.ndarray | None = None  # (N,) contact radius, mm
    triangles: np.ndarray | None = None  # (T, 3) atom indices
    boundary_edges: np.ndarray | None = None  # (Eb, 2) atom indices
    mesh_node: np.ndarray | None = None  # (N,) source mesh node, -1 for added sites
    body_names: list = field(default_factory=list)
    part_names: dict = field(default_factory=dict)  # id -> name
    body_dof: dict = field(default_factory=dict)  # body name -> dof spec (see FixRigid)
    materials: dict = field(default_factory=dict)  # group name -> material
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        n = len(self.positions)
        self.positions = np.ascontiguousarray(np.asarray(self.positions, float)[:, :2])
        self.masses = np.asarray(self.masses, float)
        self.body = np.asarray(self.body, np.int64)
        self.bonds = np.asarray(self.bonds, np.int64).reshape(-1, 2)
        self.bond_k = np.asarray(self.bond_k, float)
        self.bond_r0 = np.asarray(self.bond_r0, float)
        self.dipole = np.zeros((n, 3)) if self.dipole is None else np.asarray(self.dipole, float)
        self.part = np.zeros(n, np.int64) if self.part is None else np.asarray(self.part, np.int64)
        self.boundary = np.zeros(n, bool) if self.boundary is None else np.asarray(self.boundary, bool)
        self.radius = np.zeros(n) if self.radius is None else np.asarray(self.radius, float)
        self.triangles = np.zeros((0, 3), np.int64) if self.triangles is None else np.asarray(self.triangles, np.int64)
        self.boundary_edges = (np.zeros((0, 2), np.int64) if self.boundary_edges is None
                               else np.asarray(self.boundary_edges, np.int64))
        self.mesh_node = np.full(n, -1, np.int64) if self.mesh_node is None else np.asarray(self.mesh_node, np.int64)
        nb = int(self.body.max()) + 1 if n and self.body.max() >= 0 else 0
        if not self.body_names:
            self.body_names = [f"body{k}" for k in range(nb)]
        self.validate()

    # ------------------------------------------------------------ checks
    def validate(self):
        """Raise ModelError naming the first bad atom, bond or magnet."""
        n = len(self.positions)
        for name in ("masses", "body", "part", "boundary", "radius", "mesh_node"):
            if len(getattr(self, name)) != n:
                raise ModelError(f"{name} has {len(getattr(self, name))} entries for {n} atoms")
        if self.dipole.shape != (n, 3):
            raise ModelError(f"dipole must have shape ({n}, 3), got {self.dipole.shape}")
        bad = np.flatnonzero(~np.isfinite(self.positions).all(1))
        if len(bad):
            raise ModelError(f"atom {bad[0]} has non-finite position {self.positions[bad[0]].tolist()}")
        bad = np.flatnonzero(~(self.masses > 0))
        if len(bad):
            raise ModelError(f"atom {bad[0]} has mass {self.masses[bad[0]]} g; masses must be > 0")
        B = len(self.bonds)
        if len(self.bond_k) != B or len(self.bond_r0) != B:
            raise ModelError(f"{B} bonds but {len(self.bond_k)} stiffnesses and {len(self.bond_r0)} rest lengths")
        if B:
            out = np.flatnonzero((self.bonds < 0).any(1) | (self.bonds >= n).any(1))
            if len(out):
                raise ModelError(f"bond {out[0]} joins atoms {self.bonds[out[0]].tolist()}, outside 0..{n - 1}")
            same = np.flatnonzero(self.bonds[:, 0] == self.bonds[:, 1])
            if len(same):
                raise ModelError(f"bond {same[0]} joins atom {self.bonds[same[0], 0]} to itself")
            badk = np.flatnonzero(~(np.isfinite(self.bond_k) & (self.bond_k >= 0)))
            if len(badk):
                raise ModelError(f"bond {badk[0]} {self.bonds[badk[0]].tolist()} has stiffness "
                                 f"{self.bond_k[badk[0]]} N/mm; expected a finite value >= 0")
            badr = np.flatnonzero(~(np.isfinite(self.bond_r0) & (self.bond_r0 >= 0)))
            if len(badr):
                raise ModelError(f"bond {badr[0]} {self.bonds[badr[0]].tolist()} has rest length "
                                 f"{self.bond_r0[badr[0]]} mm; expected a finite value >= 0")
        loose = np.flatnonzero((np.abs(self.dipole).sum(1) > 0) & (self.body < 0))
        if len(loose):
            raise ModelError(f"atom {loose[0]} carries a dipole {self.dipole[loose[0]].tolist()} A m^2 but "
                             "belongs to no rigid body; a magnet must be a rigid body")
        same = coincident_magnets(self.positions, self.magnets)
        if same is not None:
            i, j = same
            x, y = self.positions[i]
            raise CoincidentMagnetsError(f"magnets at atoms {i} and {j} coincide at ({x:g}, {y:g}) mm; "
                                         "two point dipoles cannot share a position")
        nb = int(self.body.max()) + 1 if n and self.body.max() >= 0 else 0
        if len(self.body_names) != nb:
            raise ModelError(f"{nb} rigid bodies but {len(self.body_names)} body names")
        for k, idx in enumerate(members(self.body, nb)):
            if len(idx) == 0:
                raise ModelError(f"rigid body {k} ({self.body_names[k]!r}) has no atoms")
            inplane = np.abs(self.dipole[idx, :2]).sum() > 0
            if inplane and (len(idx) < 2 or np.ptp(self.positions[idx], axis=0).max() == 0):
                raise ModelError(f"magnet body {self.body_names[k]!r} has a single point; "
                                 "its orientation is undefined (keep its skin nodes)")

    # ------------------------------------------------------------ derived
    @property
    def n_atoms(self):
        return len(self.positions)

    @property
    def magnets(self):
        """Indices of the atoms carrying a moment."""
        return np.flatnonzero(np.abs(self.dipole).sum(1) > 0)

    def body_index(self, name) -> int:
        if name not in self.body_names:
            raise ModelError(f"no rigid body {name!r}; bodies: {self.body_names}")
        return self.body_names.index(name)

    def set_body_dof(self, name, dof):
        """Restrict a body's motion (see :mod:`magase.constraints`) in atoms made later."""
        self.body_index(name)
        self.body_dof[name] = dof

    def atoms_of(self, part_or_body) -> np.ndarray:
        """Atom indices of a part (group name) or a rigid body (body name)."""
        if part_or_body in self.body_names:
            return np.flatnonzero(self.body == self.body_names.index(part_or_body))
        ids = [i for i, n in self.part_names.items() if n == part_or_body]
        if not ids:
            raise MissingGroupError(f"no part or body {part_or_body!r}; parts: "
                                    f"{sorted(self.part_names.values())}, bodies: {self.body_names}")
        return np.flatnonzero(np.isin(self.part, ids))

    # ------------------------------------------------------------ conversion
    def to_atoms(self):
        """An ``ase.Atoms`` (z = 0) with the model's arrays and the FixRigid constraint.

        Symbols only help viewers: H elastic, C rigid, Fe magnet sites.
        """
        from ase import Atoms

        from .constraints import FixPlanar, FixRigid

        n = self.n_atoms
        numbers = np.where(self.body < 0, 1, 6)
        numbers[self.magnets] = 26
        pos = np.zeros((n, 3))
        pos[:, :2] = self.positions
        atoms = Atoms(numbers=numbers, positions=pos, pbc=False)
        atoms.set_masses(self.masses)
        atoms.new_array("body", self.body.astype(np.int64))
        atoms.new_array("dipole", self.dipole.copy())
        atoms.new_array("dipole_angle", np.zeros(n))  # body angle (rad) at which `dipole` holds
        atoms.new_array("boundary", self.boundary.astype(np.int64))
        atoms.new_array("radius", self.radius.copy())
        atoms.new_array("part", self.part.astype(np.int64))
        cons = [FixPlanar()]
        if self.body.max(initial=-1) >= 0:
            dof = {self.body_index(k): v for k, v in self.body_dof.items()}
            cons.append(FixRigid(self.body, self.positions, self.masses, dof=dof, names=self.body_names))
        atoms.set_constraint(cons)
        return atoms

    def with_rest_state(self, positions, E_scale=1.0):
        """A copy whose rest lengths are taken from ``positions`` (N, 2+) mm (shape locking).

        E_scale multiplies every bond stiffness (e.g. 2400 / 3 to go from 3 MPa to 2.4 GPa),
        and with them the elastic materials' E and ``info["E_MPa"]``, which stay in step.
        """
        new = self._scaled_modulus(float(E_scale))
        p = np.asarray(positions, float)[:, :2]
        new.bond_r0 = np.linalg.norm(p[self.bonds[:, 0]] - p[self.bonds[:, 1]], axis=1)
        return new

    # ------------------------------------------------------------ the modulus: one source of truth
    def modulus(self) -> float:
        """Young's modulus (MPa) of the elastic material(s), as the materials and ``info["E_MPa"]`` agree.

        Raises ModelError naming the material or entry that disagrees, or when
        the model carries neither (e.g. read from a LAMMPS data file: only
        its bond constants are known).
        """
        Es = {k: float(_mat(m, "E")) for k, m in self.materials.items() if _mat(m, "kind") == "elastic"}
        info = self.info.get("E_MPa")
        if len(set(Es.values())) > 1:
            raise ModelError(f"elastic materials have different moduli {Es} MPa; the model has no single E")
        if Es:
            name, E = next(iter(Es.items()))
            if info is not None and float(info) != E:
                raise ModelError(f"info['E_MPa'] = {info} MPa but material {name!r} has E = {E} MPa")
            return E
        if info is not None:
            return float(info)
        raise ModelError("model has no elastic material and no info['E_MPa']: its modulus is unknown")

    def with_modulus(self, E):
        """A copy with Young's modulus ``E`` (MPa): bond stiffnesses, elastic materials and info together.

        Every bond scales by E / :meth:`modulus` (bonds are linear in E); the
        elastic materials and ``info["E_MPa"]`` are set to E.
        """
        E = float(E)
        if not (math.isfinite(E) and E > 0):
            raise ModelError(f"modulus E = {E} MPa: expected a finite value > 0")
        new = self._scaled_modulus(E / self.modulus())
        for k, m in new.materials.items():
            if _mat(m, "kind") == "elastic":
                new.materials[k] = _mat_with(m, E=E)
        if "E_MPa" in new.info or not new.materials:
            new.info["E_MPa"] = E
        return new

    def _scaled_modulus(self, factor):
        """A copy with every bond stiffness, elastic material E and info['E_MPa'] times ``factor``."""
        new = self.copy()
        new.bond_k = self.bond_k * factor
        for k, m in self.materials.items():
            if _mat(m, "kind") == "elastic":
                new.materials[k] = _mat_with(m, E=float(_mat(m, "E")) * factor)
        if self.info.get("E_MPa") is not None:
            new.info["E_MPa"] = float(self.info["E_MPa"]) * factor
        return new

    def describe(self) -> dict:
        """The model's physical parameters, read from it (for results files): E, thickness, moments."""
        out = {"atoms": self.n_atoms, "bonds": int(len(self.bonds)), "magnets": int(len(self.magnets))}
        try:
            out["E_MPa"] = self.modulus()
        except ModelError as exc:  # say so, never guess
            out["E_MPa"] = None
            out["E_note"] = str(exc)
        hs = sorted({float(_mat(m, "thickness")) for m in self.materials.values()
                     if _mat(m, "kind") == "elastic"})
        if not hs and "thickness_mm" in self.info:
            hs = [float(self.info["thickness_mm"])]
        out["thickness_mm"] = hs[0] if len(hs) == 1 else (hs or None)
        moments = sorted({float(v) for v in np.round(np.linalg.norm(self.dipole[self.magnets], axis=1), 15)})
        out["moment_Am2"] = moments[0] if len(moments) == 1 else moments
        if len(self.bond_k):
            out["bond_k_N_per_mm"] = [float(self.bond_k.min()), float(self.bond_k.max())]
        return out

    def fingerprint(self) -> str:
        """sha1 of everything physical in the model, for checkpoints: every array (positions,
        bonds with their k and r0, masses, bodies, dipoles, parts, radii, ...), body names and
        dof, part names and materials (not ``info``, which only describes)."""
        h = hashlib.sha1()
        for k in _ARRAYS:
            a = np.ascontiguousarray(getattr(self, k))
            h.update(f"{k}:{a.dtype.str}:{a.shape};".encode())
            h.update(a.tobytes())
        meta = {"body_names": list(self.body_names),
                "part_names": {str(k): v for k, v in self.part_names.items()},
                "body_dof": {k: _jsonable(v) for k, v in self.body_dof.items()},
                "materials": {k: asdict(m) if not isinstance(m, dict) else m for k, m in self.materials.items()}}
        h.update(json.dumps(meta, sort_keys=True, default=repr).encode())
        return h.hexdigest()

    def copy(self):
        kw = {k: getattr(self, k).copy() for k in _ARRAYS}
        return Model(**kw, body_names=list(self.body_names), part_names=dict(self.part_names),
                     body_dof=dict(self.body_dof), materials=dict(self.materials), info=dict(self.info))

    # ------------------------------------------------------------ save / load
    def save(self, path):
        """Write the whole model to ``path`` (.npz: arrays + a JSON header; no pickle)."""
        meta = {"body_names": self.body_names,
                "part_names": {str(k): v for k, v in self.part_names.items()},
                "body_dof": {k: _jsonable(v) for k, v in self.body_dof.items()},
                "materials": {k: asdict(m) if not isinstance(m, dict) else m for k, m in self.materials.items()},
                "info": self.info, "format": "magase-model-1"}
        np.savez_compressed(os.fspath(path), meta=np.array(json.dumps(meta)),
                            **{k: getattr(self, k) for k in _ARRAYS})

    @classmethod
    def load(cls, path):
        path = os.fspath(path)
        try:
            data = np.load(path, allow_pickle=False)
            meta = json.loads(str(data["meta"]))
        except Exception as exc:
            raise ModelError(f"{path}: not a magase model file ({type(exc).__name__}: {exc})") from exc
        if meta.get("format") != "magase-model-1":
            raise ModelError(f"{path}: unknown model format {meta.get('format')!r}")
        mats = {}
        for k, m in meta["materials"].items():
            m = dict(m)
            kind = m.pop("kind")
            if "direction" in m:
                m["direction"] = tuple(m["direction"])
            mats[k] = _KINDS[kind](**m)
        return cls(**{k: data[k] for k in _ARRAYS}, body_names=meta["body_names"],
                   part_names={int(k): v for k, v in meta["part_names"].items()},
                   body_dof={k: _from_json(v) for k, v in meta["body_dof"].items()},
                   materials=mats, info=meta["info"])

    # ------------------------------------------------------------ from a mesh
    @classmethod
    def from_mesh(cls, mesh, materials, springs="regular", keep_interior=False):
        """Build the model from a :class:`magase.mesh.Mesh` and a material per 2D group name."""
        from ._build import build_model
        return build_model(cls, mesh, materials, springs, keep_interior)

    def __repr__(self):
        return (f"Model({self.n_atoms} atoms, {len(self.bonds)} bonds, {len(self.body_names)} bodies "
                f"{self.body_names}, {len(self.magnets)} magnets)")


def members(labels, K):
    """[indices i (ascending, as a mask selects them) with labels[i] == k, for k in range(K)]: one sort,
    where a mask per label is O(K x N) (an hour for 1e4 bodies in 1e6 atoms)."""
    labels = np.asarray(labels)
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(K + 1))
    return [order[bounds[k]:bounds[k + 1]] for k in range(K)]


def coincident_magnets(positions, magnets):
    """(i, j), i < j, of the first two magnets at exactly the same position, or None."""
    mags = np.asarray(magnets, np.int64)
    if len(mags) < 2:
        return None
    p = np.asarray(positions, float)[mags, :2]
    order = np.lexsort((p[:, 1], p[:, 0]))
    ps = p[order]
    dup = np.flatnonzero((ps[1:] == ps[:-1]).all(1))
    if not len(dup):
        return None
    a, b = sorted((int(mags[order[dup[0]]]), int(mags[order[dup[0] + 1]])))
    return a, b


def _mat(m, key):
    return m.get(key) if isinstance(m, dict) else getattr(m, key, None)


def _mat_with(m, **kw):
    return {**m, **kw} if isinstance(m, dict) else replace(m, **kw)


def _jsonable(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, tuple):
        return {"tuple": [_jsonable(x) for x in v]}
    return v


def _from_json(v):
    if isinstance(v, dict) and "tuple" in v:
        return tuple(_from_json(x) for x in v["tuple"])
    return v


def magnet_moment(mat: Magnet, area_mm2: float, name: str) -> float:
    """Moment (A m^2) of a magnet material on a part of the given area."""
    if (mat.moment is None) == (mat.magnetization is None):
        raise ModelError(f"magnet {name!r}: give exactly one of moment (A m^2) or magnetization (A/m)")
    if mat.moment is not None:
        m = float(mat.moment)
    else:
        vol = mat.volume if mat.volume is not None else area_mm2 * mat.thickness
        m = units.moment_from_magnetization(mat.magnetization, vol)
    if not math.isfinite(m) or m < 0:
        raise ModelError(f"magnet {name!r}: moment {m} A m^2 must be finite and >= 0 "
                         "(flip the direction for the opposite pole)")
    return m
