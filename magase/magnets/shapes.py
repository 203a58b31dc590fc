"""Magnet shapes: uniformly magnetized cylinders and cuboids in the plane, and their discretizations.

A shape lives in its own frame: centre at the origin, the mid-plane z = 0 is
the model's plane. A :class:`Cylinder` (diameter ``d``, height ``h``, mm) has
its axis along z; a :class:`Cuboid` (sides ``a`` along x, ``b`` along y, ``h``
along z, mm) has its sides along the frame's axes. The magnetization is
uniform, M = m / V (A m^2 / mm^3, i.e. 1e9 A/m per unit), along the magnet's
moment.

Discretizations (all in the shape frame, all exact for uniform M as the
number of points grows):

* :func:`surface_charges`: quadrature nodes of the surface charge density
  sigma = M . n (Gauss-Legendre across, trapezoidal around a cylinder, which is
  spectrally accurate for periodic integrands); charge q = sigma dS in
  A m^2 / mm, so that q B (mT) is a force in N and MU0_4PI q q' / r an energy
  in mJ;
* :func:`volume_points`: nodes and weights (mm^3) of the volume, for the
  energy -M . int B dV of the exact model;
* :func:`cross_section`: a triangulation of the cross-section (the paper's
  A2 distributed dipoles): ``"polar"`` (structured rings) or ``"gmsh"``
  (unstructured, Frontal-Delaunay).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError


def _positive(owner, name, v):
    v = float(v)
    if not (math.isfinite(v) and v > 0):
        raise ParameterError(f"{owner}: {name} must be a positive length in mm, got {v!r}")
    return v


@dataclass(frozen=True)
class Cylinder:
    """Cylinder with its axis along z. d: diameter (mm); h: height (mm)."""
    d: float
    h: float
    kind = "cylinder"

    def __post_init__(self):
        object.__setattr__(self, "d", _positive("Cylinder", "d", self.d))
        object.__setattr__(self, "h", _positive("Cylinder", "h", self.h))

    @property
    def volume(self):
        """mm^3"""
        return math.pi * self.d ** 2 / 4.0 * self.h

    @property
    def area(self):
        """Cross-section area (mm^2)."""
        return math.pi * self.d ** 2 / 4.0

    @property
    def reach(self):
        """Largest in-plane distance (mm) of a point of the shape from its centre."""
        return self.d / 2.0

    def spec(self):
        return {"kind": "cylinder", "d": self.d, "h": self.h}

    def __str__(self):
        return f"cylinder d {self.d:g} x h {self.h:g} mm"


@dataclass(frozen=True)
class Cuboid:
    """Cuboid: sides a along the body's x axis at rest, b along y, h along z (all mm)."""
    a: float
    b: float
    h: float
    kind = "cuboid"

    def __post_init__(self):
        for k in ("a", "b", "h"):
            object.__setattr__(self, k, _positive("Cuboid", k, getattr(self, k)))

    @property
    def volume(self):
        return self.a * self.b * self.h

    @property
    def area(self):
        return self.a * self.b

    @property
    def reach(self):
        return 0.5 * math.hypot(self.a, self.b)

    def spec(self):
        return {"kind": "cuboid", "a": self.a, "b": self.b, "h": self.h}

    def __str__(self):
        return f"cuboid {self.a:g} x {self.b:g} x {self.h:g} mm"


def as_shape(spec, owner="magnet"):
    """A shape from a Shape, or a dict {"kind": "cylinder", "d", "h"} / {"kind": "cuboid", "a", "b", "h"} (mm)."""
    if isinstance(spec, (Cylinder, Cuboid)):
        return spec
    if isinstance(spec, dict):
        s = dict(spec)
        kind = s.pop("kind", None)
        try:
            if kind == "cylinder":
                return Cylinder(**s)
            if kind == "cuboid":
                return Cuboid(**s)
        except TypeError as exc:
            raise ParameterError(f"{owner}: shape {spec!r}: {exc}") from exc
    raise ParameterError(f"{owner}: expected a shape (Cylinder(d, h), Cuboid(a, b, h) or a dict with "
                         f"kind 'cylinder' or 'cuboid'), got {spec!r}")


# ---------------------------------------------------------------- quadratures
def _gauss(n, lo, hi):
    x, w = np.polynomial.legendre.leggauss(int(n))
    return 0.5 * (hi - lo) * x + 0.5 * (hi + lo), 0.5 * (hi - lo) * w


def surface_charges(shape, M, n_phi=96, n_z=12, n_r=12):
    """Charge nodes (K, 3) mm and charges (K,) A m^2/mm of ``shape`` with magnetization M (3,) A m^2/mm^3.

    Cylinder: n_phi trapezoidal nodes around, n_z Gauss nodes along z on the
    mantle (sigma = M_xy . n), n_r x n_phi on each cap (sigma = +-M_z).
    Cuboid: n_z x n_z Gauss nodes on each face whose normal M has a component along.
    """
    M = np.asarray(M, float)
    pts, qs = [], []
    if shape.kind == "cylinder":
        R, h = shape.d / 2.0, shape.h
        phi = 2.0 * math.pi * (np.arange(n_phi) + 0.5) / n_phi
        dphi = 2.0 * math.pi / n_phi
        if M[0] != 0.0 or M[1] != 0.0:
            z, wz = _gauss(n_z, -h / 2, h / 2)
            P, Z = np.meshgrid(phi, z, indexing="ij")
            W = np.outer(np.ones(n_phi), wz) * R * dphi
            sig = M[0] * np.cos(P) + M[1] * np.sin(P)
            pts.append(np.stack([R * np.cos(P), R * np.sin(P), Z], -1).reshape(-1, 3))
            qs.append((sig * W).ravel())
        if M[2] != 0.0:
            r, wr = _gauss(n_r, 0.0, R)
            Rr, P = np.meshgrid(r, phi, indexing="ij")
            W = (np.outer(r * wr, np.ones(n_phi)) * dphi).ravel()
            for s in (1.0, -1.0):
                pts.append(np.stack([Rr * np.cos(P), Rr * np.sin(P), np.full_like(Rr, s * h / 2)], -1).reshape(-1, 3))
                qs.append(s * M[2] * W)
    else:
        half = np.array([shape.a, shape.b, shape.h]) / 2.0
        for ax in range(3):
            if M[ax] == 0.0:
                continue
            o1, o2 = [k for k in range(3) if k != ax]
            u, wu = _gauss(n_z, -half[o1], half[o1])
            v, wv = _gauss(n_z, -half[o2], half[o2])
            U, V = np.meshgrid(u, v, indexing="ij")
            W = np.outer(wu, wv).ravel()
            for s in (1.0, -1.0):
                p = np.zeros((U.size, 3))
                p[:, o1], p[:, o2], p[:, ax] = U.ravel(), V.ravel(), s * half[ax]
                pts.append(p)
                qs.append(s * M[ax] * W)
    if not pts:
        return np.zeros((0, 3)), np.zeros(0)
    return np.ascontiguousarray(np.concatenate(pts)), np.ascontiguousarray(np.concatenate(qs))


def volume_points(shape, n_phi=96, n_z=12, n_r=12):
    """Quadrature nodes (K, 3) mm and weights (K,) mm^3 of the shape's volume (weights sum to V)."""
    if shape.kind == "cylinder":
        R, h = shape.d / 2.0, shape.h
        r, wr = _gauss(n_r, 0.0, R)
        z, wz = _gauss(n_z, -h / 2, h / 2)
        phi = 2.0 * math.pi * (np.arange(n_phi) + 0.5) / n_phi
        Rr, P, Z = np.meshgrid(r, phi, z, indexing="ij")
        W = (r * wr)[:, None, None] * (2.0 * math.pi / n_phi) * wz[None, None, :] * np.ones_like(P)
        pts = np.stack([Rr * np.cos(P), Rr * np.sin(P), Z], -1).reshape(-1, 3)
        return np.ascontiguousarray(pts), np.ascontiguousarray(W.ravel())
    half = np.array([shape.a, shape.b, shape.h]) / 2.0
    g = [_gauss(n_z, -hh, hh) for hh in half]
    X, Y, Z = np.meshgrid(g[0][0], g[1][0], g[2][0], indexing="ij")
    W = g[0][1][:, None, None] * g[1][1][None, :, None] * g[2][1][None, None, :]
    return (np.ascontiguousarray(np.stack([X, Y, Z], -1).reshape(-1, 3)), np.ascontiguousarray(W.ravel()))


# ---------------------------------------------------------------- cross-sections (A2)
def cross_section(shape, mesh="polar", size=None, algorithm=6):
    """Triangulated cross-section: (points (P, 2) mm, triangles (T, 3)).

    mesh: ``"polar"`` -- a disk of n = ceil(R / size) rings, ring k with 6k
    nodes (all triangles near-equilateral); a cuboid's rectangle as a grid of
    ceil(a / size) x ceil(b / size) cells, each split in two; ``"gmsh"`` -- an
    unstructured mesh of element size ``size`` (mm), gmsh algorithm
    ``algorithm`` (6 Frontal-Delaunay, 5 Delaunay, 1 MeshAdapt).
    size: mm; default: the whole section as one ring / one cell.
    """
    if mesh not in ("polar", "gmsh"):
        raise ParameterError(f"distributed magnets: mesh must be 'polar' or 'gmsh', got {mesh!r}")
    if size is not None:
        size = _positive("distributed magnets", "mesh size", size)
    if mesh == "gmsh":
        return _gmsh_section(shape, size if size is not None else shape.reach, algorithm)
    if shape.kind == "cylinder":
        R = shape.d / 2.0
        n = 1 if size is None else max(1, math.ceil(R / size - 1e-9))
        pts = [np.zeros((1, 2))]
        for k in range(1, n + 1):
            t = 2.0 * math.pi * np.arange(6 * k) / (6 * k)
            pts.append(R * k / n * np.stack([np.cos(t), np.sin(t)], 1))
        P = np.concatenate(pts)
        from scipy.spatial import Delaunay
        return P, Delaunay(P).simplices.astype(np.int64)
    nx = 1 if size is None else max(1, math.ceil(shape.a / size - 1e-9))
    ny = 1 if size is None else max(1, math.ceil(shape.b / size - 1e-9))
    x = np.linspace(-shape.a / 2, shape.a / 2, nx + 1)
    y = np.linspace(-shape.b / 2, shape.b / 2, ny + 1)
    X, Y = np.meshgrid(x, y, indexing="ij")
    P = np.stack([X.ravel(), Y.ravel()], 1)
    idx = np.arange(P.shape[0]).reshape(nx + 1, ny + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    T = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return P, T


def _gmsh_section(shape, size, algorithm):
    import gmsh
    from ..structures._gmsh import restore_signals
    started = gmsh.isInitialized()
    if not started:
        gmsh.initialize(readConfigFiles=False)
        restore_signals()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("magnet-section")
        if shape.kind == "cylinder":
            gmsh.model.occ.addDisk(0, 0, 0, shape.d / 2, shape.d / 2)
        else:
            gmsh.model.occ.addRectangle(-shape.a / 2, -shape.b / 2, 0, shape.a, shape.b)
        gmsh.model.occ.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMin", size)
        gmsh.option.setNumber("Mesh.MeshSizeMax", size)
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
        gmsh.option.setNumber("Mesh.Algorithm", int(algorithm))
        gmsh.model.mesh.generate(2)
        tags, coords, _ = gmsh.model.mesh.getNodes()
        _, _, conn = gmsh.model.mesh.getElements(2)
        P = coords.reshape(-1, 3)[:, :2]
        where = {int(t): k for k, t in enumerate(tags)}
        T = np.array([where[int(t)] for t in conn[0]], np.int64).reshape(-1, 3)
        gmsh.model.remove()
    finally:
        if not started:
            gmsh.finalize()
            restore_signals()
    return P, T


def distributed_dipoles(shape, M, mesh="polar", size=None, layers=1, algorithm=6):
    """Sub-dipoles of the A2 model: positions (K, 3) mm, moments (K, 3) A m^2, and the mean element
    aspect ratio sqrt(area) / (h / layers).

    Each triangular prism carries m a / A (a its area, A the total area of the
    triangulation, so the moments add up to m exactly), at the triangle's
    centroid; ``layers`` > 1 splits it through the thickness into prisms at the
    layers' mid-heights, each with 1 / layers of it (layers = 1: the paper's
    moments lumped onto the mid-plane).
    """
    layers = int(layers)
    if layers < 1:
        raise ParameterError(f"distributed magnets: layers must be an integer >= 1, got {layers!r}")
    P, T = cross_section(shape, mesh, size, algorithm)
    tri = P[T]
    area = 0.5 * np.abs((tri[:, 1, 0] - tri[:, 0, 0]) * (tri[:, 2, 1] - tri[:, 0, 1])
                        - (tri[:, 2, 0] - tri[:, 0, 0]) * (tri[:, 1, 1] - tri[:, 0, 1]))
    keep = area > 1e-14 * area.max()
    tri, area = tri[keep], area[keep]
    cent = tri.mean(1)
    m = np.asarray(M, float) * shape.volume  # total moment, A m^2
    hz = shape.h / layers
    z = -shape.h / 2 + hz * (np.arange(layers) + 0.5)
    pos = np.concatenate([np.column_stack([cent, np.full(len(cent), zl)]) for zl in z])
    mom = np.concatenate([np.outer(area / area.sum() / layers, m)] * layers)
    aspect = float(np.mean(np.sqrt(area)) / hz)
    return np.ascontiguousarray(pos), np.ascontiguousarray(mom), aspect


# ---------------------------------------------------------------- overlap
def overlap(shape_i, ci, bi, shape_j, cj, bj):
    """True when the two shapes (centres ci, cj mm; frame angles bi, bj rad) overlap or touch in the plane."""
    if shape_i.kind == "cylinder" and shape_j.kind == "cylinder":
        return math.hypot(cj[0] - ci[0], cj[1] - ci[1]) <= 0.5 * (shape_i.d + shape_j.d)
    if shape_i.kind == "cylinder" or shape_j.kind == "cylinder":
        if shape_i.kind == "cylinder":
            shape_i, ci, bi, shape_j, cj, bj = shape_j, cj, bj, shape_i, ci, bi
        c, s = math.cos(bi), math.sin(bi)
        dx, dy = cj[0] - ci[0], cj[1] - ci[1]
        lx, ly = c * dx + s * dy, -s * dx + c * dy
        qx = max(abs(lx) - shape_i.a / 2, 0.0)
        qy = max(abs(ly) - shape_i.b / 2, 0.0)
        return math.hypot(qx, qy) <= shape_j.d / 2
    # two rectangles: separating axis test on the four edge normals
    ci, cj = np.asarray(ci, float)[:2], np.asarray(cj, float)[:2]
    axes_i = np.array([[math.cos(bi), math.sin(bi)], [-math.sin(bi), math.cos(bi)]])
    axes_j = np.array([[math.cos(bj), math.sin(bj)], [-math.sin(bj), math.cos(bj)]])
    hi, hj = np.array([shape_i.a, shape_i.b]) / 2, np.array([shape_j.a, shape_j.b]) / 2
    d = cj - ci
    for ax in np.concatenate([axes_i, axes_j]):
        ri = np.abs(axes_i @ ax) @ hi
        rj = np.abs(axes_j @ ax) @ hj
        if abs(d @ ax) > ri + rj:
            return False
    return True
