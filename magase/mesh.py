"""Planar triangle meshes: gmsh ``.msh`` files or the in-memory gmsh model -> arrays.

A :class:`Mesh` holds what the lattice model needs and nothing more: node
coordinates (mm), triangles, the physical group of each triangle, unique
edges with their triangle counts, the boundary edges and the closed boundary
loops (outer boundary and every hole), and triangle areas. It is validated on
construction; every error names the offending node, edge, triangle or file.
"""
from __future__ import annotations

import contextlib
import io
import os
from dataclasses import dataclass, field

import numpy as np

from . import units
from .errors import MeshError, MissingGroupError, ParameterError


@dataclass
class Mesh:
    points: np.ndarray  # (P, 2) mm
    triangles: np.ndarray  # (T, 3) int, counter-clockwise
    tri_group: np.ndarray  # (T,) physical id of each triangle (geometrical id if the file has none)
    groups: dict = field(default_factory=dict)  # 2D group name -> id
    node_groups: dict = field(default_factory=dict)  # 0D/1D group name -> node indices
    source: str = "<arrays>"
    tri_entity: np.ndarray | None = None  # (T,) gmsh surface of each triangle (orientation unit)

    def __post_init__(self):
        self.points = np.ascontiguousarray(self.points, dtype=float)
        self.triangles = np.ascontiguousarray(self.triangles, dtype=np.int64)
        self.tri_group = np.ascontiguousarray(self.tri_group, dtype=np.int64)
        if self.tri_entity is None:
            self.tri_entity = self.tri_group
        self._validate()
        self._topology()

    # ------------------------------------------------------------ builders
    @classmethod
    def from_arrays(cls, points, triangles, tri_group=None, groups=None, node_groups=None,
                    source="<arrays>"):
        """Build from arrays. ``points`` (P, 2) or (P, 3) in mm; ``triangles`` (T, 3)."""
        points = np.asarray(points, dtype=float)
        triangles = np.asarray(triangles)
        if triangles.ndim != 2 or triangles.shape[1] != 3:
            raise MeshError(f"{source}: triangles must have shape (T, 3), got {triangles.shape}")
        if tri_group is None:
            tri_group = np.ones(len(triangles), dtype=np.int64)
        if groups is None:
            groups = {f"group{g}": int(g) for g in np.unique(tri_group)}
        points = _planar(points, source)
        return cls(points, triangles, tri_group, dict(groups), dict(node_groups or {}), source)

    @classmethod
    def from_file(cls, path, length_unit="mm"):
        """Read a gmsh ``.msh`` (v2 or v4, ASCII or binary) through meshio.

        ``length_unit``: unit of the file's coordinates ("mm", "cm", "m"); they
        are scaled to mm.
        """
        import meshio

        path = os.fspath(path)
        try:
            scale = units.factor(length_unit, "length")
        except ParameterError as exc:
            raise ParameterError(f"{path}: length_unit: {exc}") from None
        if not os.path.exists(path):
            raise MeshError(f"{path}: no such mesh file")
        if os.path.isdir(path):
            raise MeshError(f"{path}: is a folder, not a mesh file")
        if os.path.getsize(path) == 0:
            raise MeshError(f"{path}: the file is empty; expected a gmsh .msh mesh")
        fmt = "gmsh" if path.lower().endswith(".msh") else None
        said = io.StringIO()
        try:  # meshio prints its complaints to the console: keep them for the message instead
            with contextlib.redirect_stdout(said), contextlib.redirect_stderr(said):
                m = meshio.read(path, file_format=fmt)
        except (Exception, SystemExit) as exc:  # meshio raises many types (even SystemExit); name the file
            why = " ".join(said.getvalue().split()) or f"{type(exc).__name__}: {exc}"
            raise MeshError(f"{path}: unreadable mesh ({why})") from None
        points = _planar(np.asarray(m.points, float), path) * scale
        phys = m.cell_data.get("gmsh:physical")
        geom = m.cell_data.get("gmsh:geometrical")
        ids = phys if phys is not None else geom
        tris, tgroup, tent, node_groups = [], [], [], {}
        names_by_dim = {}
        for name, (gid, dim) in (m.field_data or {}).items():
            names_by_dim.setdefault(int(dim), {})[int(gid)] = name
        for k, block in enumerate(m.cells):
            gids = ids[k] if ids is not None else np.zeros(len(block.data), int)
            if block.type == "triangle":
                tris.append(block.data)
                tgroup.append(gids)
                tent.append(geom[k] if geom is not None else gids)
            elif block.type in ("line", "vertex") and phys is not None:
                dim = 1 if block.type == "line" else 0
                for gid in np.unique(gids):
                    name = names_by_dim.get(dim, {}).get(int(gid))
                    if name is not None:
                        nodes = np.unique(block.data[gids == gid])
                        prev = node_groups.get(name)
                        node_groups[name] = nodes if prev is None else np.union1d(prev, nodes)
            elif block.type not in ("line", "vertex"):
                raise MeshError(f"{path}: element type {block.type!r} is not supported "
                                "(a planar triangle mesh is expected)")
        if not tris:
            raise MeshError(f"{path}: the mesh has no triangles")
        tri_group = np.concatenate(tgroup).astype(np.int64)
        if phys is not None and 2 in names_by_dim:
            groups = {name: gid for gid, name in names_by_dim[2].items()}
        else:  # no physical names: expose geometrical surfaces as "surface<k>"
            groups = {f"surface{g}": int(g) for g in np.unique(tri_group)}
        return cls(points, np.concatenate(tris), tri_group, groups, node_groups, path,
                   np.concatenate(tent).astype(np.int64))

    @classmethod
    def from_gmsh(cls, length_unit="mm"):
        """Read the current in-memory gmsh model (initialized and meshed in 2D)."""
        import gmsh

        scale = units.factor(length_unit, "length")
        tags, coords, _ = gmsh.model.mesh.getNodes(dim=2, tag=-1, includeBoundary=True,
                                                   returnParametricCoord=False)
        if len(tags) == 0:
            raise MeshError("gmsh model has no 2D mesh nodes (did you call gmsh.model.mesh.generate(2)?)")
        coords = coords.reshape(-1, 3)
        lookup = np.full(int(tags.max()) + 1, -1, dtype=np.int64)
        uniq, first = np.unique(tags, return_index=True)
        lookup[uniq] = np.arange(len(uniq))
        points = _planar(coords[first], "gmsh model") * scale
        tris, tgroup, tent, groups, node_groups = [], [], [], {}, {}
        surface_group = {}
        for dim, ptag in gmsh.model.getPhysicalGroups():
            name = gmsh.model.getPhysicalName(dim, ptag) or f"group{ptag}"
            ents = gmsh.model.getEntitiesForPhysicalGroup(dim, ptag)
            if dim == 2:
                groups[name] = int(ptag)
                for e in ents:
                    surface_group[int(e)] = int(ptag)
            elif dim in (0, 1):
                nodes = [gmsh.model.mesh.getNodes(dim, int(e), includeBoundary=True)[0] for e in ents]
                if nodes:
                    node_groups[name] = np.unique(lookup[np.concatenate(nodes).astype(np.int64)])
        for _, stag in gmsh.model.getEntities(2):
            etypes, _, enodes = gmsh.model.mesh.getElements(2, stag)
            for et, en in zip(etypes, enodes):
                if et != 2:  # 2 = 3-node triangle
                    raise MeshError(f"gmsh surface {stag}: element type {et} is not a 3-node triangle")
                t = lookup[en.astype(np.int64)].reshape(-1, 3)
                tris.append(t)
                tgroup.append(np.full(len(t), surface_group.get(int(stag), int(stag)), np.int64))
                tent.append(np.full(len(t), int(stag), np.int64))
        if not tris:
            raise MeshError("gmsh model has no triangles")
        if not groups:
            groups = {f"surface{g}": int(g) for g in np.unique(np.concatenate(tgroup))}
        return cls(points, np.concatenate(tris), np.concatenate(tgroup), groups, node_groups,
                   "gmsh model", np.concatenate(tent))

    # ------------------------------------------------------------ queries
    def group_id(self, name) -> int:
        """Physical id of a 2D group given by name or id."""
        if isinstance(name, (int, np.integer)):
            if int(name) in self.groups.values():
                return int(name)
        elif name in self.groups:
            return self.groups[name]
        raise MissingGroupError(
            f"{self.source}: no physical group {name!r}; groups present: "
            + ", ".join(f"{n!r} (id {i})" for n, i in sorted(self.groups.items(), key=lambda x: x[1])))

    def triangles_of(self, name) -> np.ndarray:
        """Indices of the triangles in a 2D physical group (name or id)."""
        return np.flatnonzero(self.tri_group == self.group_id(name))

    def nodes_of(self, name) -> np.ndarray:
        """Node indices of a physical group of any dimension."""
        if name in self.node_groups:
            return np.asarray(self.node_groups[name])
        return np.unique(self.triangles[self.triangles_of(name)])

    def group_area(self, name) -> float:
        return float(self.areas[self.triangles_of(name)].sum())

    # ------------------------------------------------------------ internals
    def _validate(self):
        src, p, t = self.source, self.points, self.triangles
        if len(t) and (t.min() < 0 or t.max() >= len(p)):
            bad = int(np.flatnonzero((t < 0).any(1) | (t >= len(p)).any(1))[0])
            raise MeshError(f"{src}: triangle {bad} refers to node(s) {t[bad].tolist()} "
                            f"outside 0..{len(p) - 1}")
        if len(self.tri_group) != len(t):
            raise MeshError(f"{src}: tri_group has {len(self.tri_group)} entries for {len(t)} triangles")
        if not np.isfinite(p).all():
            bad = int(np.flatnonzero(~np.isfinite(p).all(1))[0])
            raise MeshError(f"{src}: node {bad} has non-finite coordinates {p[bad].tolist()}")
        used = np.zeros(len(p), bool)
        used[t.ravel()] = True
        if not used.all():
            bad = np.flatnonzero(~used)
            raise MeshError(f"{src}: {len(bad)} node(s) are used by no triangle, first node {bad[0]} "
                            f"at {p[bad[0]].tolist()} mm; remove them from the mesh")
        scale = max(np.ptp(p, axis=0).max(), 1e-300)
        e = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
        elen = np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1)
        if (elen <= 1e-12 * scale).any():
            k = int(np.argmin(elen))
            raise MeshError(f"{src}: zero-length edge between nodes {e[k, 0]} and {e[k, 1]} "
                            f"(triangle {k % len(t)}) at {p[e[k, 0]].tolist()} mm")
        a = _signed_areas(p, t)
        tiny = np.abs(a) <= 1e-12 * scale**2
        if tiny.any():
            k = int(np.flatnonzero(tiny)[0])
            raise MeshError(f"{src}: degenerate triangle {k} (nodes {t[k].tolist()}, area {a[k]:.3g} mm^2)")
        # gmsh may orient a whole surface clockwise; that is a convention, not a fault.
        # A triangle whose orientation disagrees with the rest of its group is folded over.
        for gid in np.unique(self.tri_entity):
            sel = self.tri_entity == gid
            neg = sel & (a < 0)
            minority = (sel & (a > 0)) if neg.sum() * 2 > sel.sum() else neg
            if minority.any():
                k = int(np.flatnonzero(minority)[0])
                raise MeshError(f"{src}: inverted triangle {k} (nodes {t[k].tolist()}) in surface {gid}: "
                                "its orientation is opposite to the rest of its surface")
            if neg.any():
                self.triangles[neg] = self.triangles[neg][:, ::-1]
        self.areas = np.abs(a)

    def _topology(self):
        t = self.triangles
        e = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
        e.sort(axis=1)
        self.edges, inverse, self.edge_tri_count = np.unique(
            e, axis=0, return_inverse=True, return_counts=True)
        self.edge_of_tri = inverse.reshape(3, -1).T  # (T, 3): edge index of each triangle side
        if (self.edge_tri_count > 2).any():
            k = int(np.flatnonzero(self.edge_tri_count > 2)[0])
            raise MeshError(f"{self.source}: edge {self.edges[k].tolist()} is shared by "
                            f"{self.edge_tri_count[k]} triangles (overlapping mesh)")
        self.boundary_edges = self.edges[self.edge_tri_count == 1]
        self.loops = _boundary_loops(self.boundary_edges, self.source)

    def __repr__(self):
        return (f"Mesh({self.source!r}: {len(self.points)} nodes, {len(self.triangles)} triangles, "
                f"groups={self.groups}, {len(self.loops)} boundary loops)")


def _planar(points, source):
    if points.ndim != 2 or points.shape[1] not in (2, 3):
        raise MeshError(f"{source}: points must have shape (P, 2) or (P, 3), got {points.shape}")
    if points.shape[1] == 3:
        z = points[:, 2]
        extent = max(np.ptp(points[:, :2], axis=0).max(), 1e-300)
        if np.ptp(z) > 1e-9 * extent:
            k = int(np.argmax(np.abs(z - z[0])))
            raise MeshError(f"{source}: the mesh is not planar: node {k} has z = {z[k]:.6g} "
                            f"while node 0 has z = {z[0]:.6g}")
        points = points[:, :2]
    return np.ascontiguousarray(points, dtype=float)


def _signed_areas(p, t):
    a, b, c = p[t[:, 0]], p[t[:, 1]], p[t[:, 2]]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def _boundary_loops(bedges, source):
    """Chain boundary edges into closed node loops (outer boundary and holes)."""
    if len(bedges) == 0:
        return []
    nbrs = {}
    for i, j in bedges.tolist():
        nbrs.setdefault(i, []).append(j)
        nbrs.setdefault(j, []).append(i)
    unused = {tuple(e) for e in bedges.tolist()}
    loops = []
    while unused:
        i, j = unused.pop()
        loop = [i, j]
        prev, cur = i, j
        while cur != i:
            nxt = None
            for n in nbrs[cur]:
                key = (min(cur, n), max(cur, n))
                if key in unused and n != prev:
                    nxt = n
                    unused.discard(key)
                    break
            if nxt is None:
                if (min(cur, i), max(cur, i)) in unused or i in nbrs[cur]:
                    break
                raise MeshError(f"{source}: boundary is not closed at node {cur}")
            loop.append(nxt)
            prev, cur = cur, nxt
        if loop[-1] == loop[0]:
            loop.pop()
        loops.append(np.array(loop, dtype=np.int64))
    return loops
