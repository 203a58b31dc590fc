"""The compact 3 x 3 lattice of S2 as a continuum: the mesh-free answer its spring model approaches.

The same gmsh geometry and mesh as :func:`magase.structures.compact_square_lattice` (its .msh),
the "Elastic" triangles as plane-stress P2 (or P1) elements, each "Magnet#k" a rigid inclusion
whose boundary dofs follow its pose, loaded by the field torque m x B of the lattice model's own
moment (the moments at the model's magnet sites, turning with their inclusions). The terms match
the lattice study's (springs + field torque; no magnet-magnet forces, which change this rotation by
0.5 %, docs/results.md). E, thickness: the model's; Poisson ratio 1/3, the value a triangular
spring network of either rule has (plane stress). Optional uniform refinement (each triangle into
four, the geometry unchanged: the magnets and beams are polygons) gives a nested sequence for
Richardson extrapolation.
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from ..errors import ParameterError

NU_LATTICE = 1.0 / 3.0  # Poisson ratio of a triangular central-force spring network (plane stress)


def compact_mesh(lc):
    """(lattice model, magase Mesh) of the compact 3 x 3 lattice at mesh size lc (mm), from one gmsh run."""
    from ..mesh import Mesh
    from ..structures import compact_square_lattice
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "compact.msh"
        model = compact_square_lattice(lc=float(lc), msh=str(path))
        mesh = Mesh.from_file(path)
    return model, mesh


def lattice_model(model, mesh, springs):
    """The lattice model of ``mesh`` with the spring rule ``springs`` ("regular" or "area")."""
    if springs == model.info.get("springs", "regular"):
        return model
    from ..model import Model
    from ..structures._gmsh import split_bodies
    split, _ = split_bodies(mesh, ["Magnet"])
    out = Model.from_mesh(split, model.materials, springs=springs)
    out.info.update({k: v for k, v in model.info.items() if k not in ("springs", "mesh")})
    return out


def _magnet_bodies(mesh, model):
    """Per magnet: (boundary segments (s, 2, 2) mm, centre (2,) mm, moment (3,) A m^2 from the model)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    tri = mesh.triangles[mesh.triangles_of("Magnet")]
    n = len(mesh.points)
    ij = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    g = coo_matrix((np.ones(len(ij)), (ij[:, 0], ij[:, 1])), shape=(n, n))
    _, lab = connected_components(g, directed=False)
    sites = np.flatnonzero(np.linalg.norm(model.dipole, axis=1) > 0)
    out = []
    for comp in np.unique(lab[tri[:, 0]]):
        t = tri[lab[tri[:, 0]] == comp]
        p = mesh.points[t]
        d1, d2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
        area = 0.5 * np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
        centre = (area[:, None] * p.mean(1)).sum(0) / area.sum()
        e = np.sort(np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]]), axis=1)
        u, cnt = np.unique(e, axis=0, return_counts=True)
        seg = mesh.points[u[cnt == 1]]  # edges of one magnet triangle only: the magnet's outline
        k = sites[np.argmin(np.hypot(*(model.positions[sites] - centre).T))]
        if np.hypot(*(model.positions[k] - centre)) > 1e-6 * max(1.0, np.abs(centre).max()):
            raise ParameterError(f"continuum lattice: no magnet site of the model at the magnet centred "
                                 f"at {centre.round(4).tolist()} mm")
        out.append((seg, centre, model.dipole[k]))
    return out


def _on_segments(xy, seg, tol):
    """Mask of points xy (n, 2) within tol of any segment (s, 2, 2)."""
    a, b = seg[:, 0], seg[:, 1]
    ab = b - a
    t = np.clip(((xy[:, None, :] - a) * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
    d = np.hypot(*(xy[:, None, :] - (a + t[..., None] * ab)).transpose(2, 0, 1))
    return (d < tol).any(1)


def compact_problem(lc=0.25, B_mT=80.0, angle_deg=90.0, order=2, refine=0, model="svk", lattice=None,
                    nu=NU_LATTICE):
    """A :class:`PlaneProblem` of the compact lattice (mesh size lc mm, ``refine`` uniform
    refinements), the field B_mT (mT) at angle_deg reached at load factor 1; also returns the
    indices of the inner magnets (the four nearest the lattice's centre)."""
    from skfem import MeshTri
    from .material import Material
    from .rigid import Body, field_potential
    from .solve import PlaneProblem
    lat, mesh = lattice if lattice is not None else compact_mesh(lc)
    el = mesh.triangles[mesh.triangles_of("Elastic")]
    used = np.unique(el)
    new = np.full(len(mesh.points), -1)
    new[used] = np.arange(len(used))
    m = MeshTri(mesh.points[used].T.copy(), new[el].T.copy())
    if refine:
        m = m.refined(int(refine))
    mat = Material(E=lat.modulus(), nu=nu, thickness=float(lat.materials["Elastic"].thickness), model=model)
    P = PlaneProblem(m.p.T, m.t.T, mat, order=order)
    B = float(B_mT) * np.array([np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))])
    xy = P.doflocs.T
    tol = 1e-6 * float(lc)
    centres = []
    for k, (seg, centre, mom) in enumerate(_magnet_bodies(mesh, lat)):
        lo, hi = seg.reshape(-1, 2).min(0) - tol, seg.reshape(-1, 2).max(0) + tol
        near = np.flatnonzero(((xy >= lo) & (xy <= hi)).all(1))
        dofs = near[_on_segments(xy[near], seg, tol)]
        if not len(dofs):
            raise ParameterError(f"continuum lattice: magnet {k + 1} touches no elastic element")
        P.add_body(Body(f"Magnet#{k + 1}", dofs, centre, field_potential(mom, B)))
        centres.append(centre)
    centres = np.array(centres)
    inner = np.argsort(np.hypot(*(centres - centres.mean(0)).T))[:4]
    return P, inner


def compact_rotation(lc=0.25, B_mT=80.0, order=2, refine=0, model="svk", steps=8, lattice=None, nu=NU_LATTICE):
    """Inner-magnet rotation (deg, mean |theta| of the four inner magnets) of the continuum compact
    lattice at B_mT (90 deg) (nu: Poisson ratio, default the spring network's 1/3), and a record (dofs, Newton iterations, CPU and wall time in s)."""
    cpu, t0 = time.process_time(), time.perf_counter()
    P, inner = compact_problem(lc, B_mT, 90.0, order, refine, model, lattice, nu)
    rec = P.solve(steps=steps)
    th = np.degrees(P.poses[:, 2])
    return float(np.abs(th[inner]).mean()), {
        "dofs": rec["dofs"], "newton_iterations": rec["newton_iterations"], "elements": int(P.mesh.t.shape[1]),
        "rotations_deg": th.tolist(), "inner": inner.tolist(), "cpu_s": time.process_time() - cpu,
        "wall_s": time.perf_counter() - t0}
