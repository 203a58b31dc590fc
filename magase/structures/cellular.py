"""S3: a square elastomer with circular holes and embedded disk magnets (Tipton et al. 2012).

An ``n x n`` array of cells of side ``spacing``; a disk magnet sits at every
cell centre and a circular hole at every cell corner, so holes on the outer
edges are halves and those at the corners quarters (published
``cell-lc025.msh``: n = 3, spacing 10 mm, holes 9.5 mm, magnets 2.5 mm,
centred here at the origin). The magnets are magnetized out of plane.

Physical groups (the published names):

* ``Elastic``: the elastomer;
* ``Magnetic``: the magnets (in the model split into ``Magnetic#1`` ...
  ``Magnetic#n^2``, sorted by y then x, each its own rigid body; the central
  one of an odd n is named in ``model.info["centre_magnet"]``);
* ``elastic boundary`` (1D): every boundary curve of the elastomer.

The geometry is the published one (``published-inputs/gmsh/gmsh_cellular_structure.py``:
cell L = 10 mm, ligament w = 0.5 mm, hole radius (L - w)/2, magnet radius
1.25 mm, the 30 mm square cut from a 40 mm one with 16 holes): at lc 0.25
every node of the published mesh is within 0.03 mm of a node of this one and
the bonds are the same. What differs in the authors' *data file*
(``cell-lc025.lam``) is the stiffness of the 480 rim bonds of the four holes
inside the square: there they keep the full sqrt(3)/4 E h of an interior
bond, while the rims of the edge and corner holes and the straight edges get
half (a boundary bond has one triangle). ``hole_rims="published"`` reproduces
that file; the default ``"halved"`` halves every boundary bond alike.
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError
from ..model import Elastic, Magnet
from . import _gmsh
from ._gmsh import check_count, check_positive, require


def cellular_solid(*, n=3, spacing=10.0, hole_diameter=9.5, magnet_diameter=2.5, thickness=15.0,
                   E=1.4, density=1.25e-3, magnet_density=7.5e-3, moment=0.07,
                   direction=(0.0, 0.0, 1.0), lc=0.25, msh=None, hole_rims="halved"):
    """Build the S3 cellular solid and return its :class:`magase.model.Model`.

    n: magnets per side (default 3: nine magnets, nine holes' worth of area).
    spacing: centre-to-centre distance of neighbouring magnets and of holes (mm, default 10).
    hole_diameter: of the circular holes (mm, default 9.5); must be < spacing.
    magnet_diameter: of the embedded disk magnets (mm, default 2.5).
    thickness: of the elastomer and magnets (mm, default 15).
    E: Young's modulus (MPa, default 1.4); density, magnet_density (g/mm^3).
    moment: of each magnet (A m^2, default 0.07 = a stack of five 0.014 A m^2 disks).
    direction: rest direction of the moments (default +z, out of plane).
    lc: mesh size (mm, default 0.25, the published size).
    msh: path to write the .msh (gmsh 4.1, mm), or None.
    hole_rims: "halved" (default: every boundary bond at half the interior stiffness) or
        "published" (the rims of the holes inside the square at full stiffness, as the
        authors' data file; see the module docstring).
    """
    if hole_rims not in ("halved", "published"):
        raise ParameterError(f"hole_rims: expected 'halved' or 'published', got {hole_rims!r}")
    check_count(n=n)
    check_positive(spacing=spacing, hole_diameter=hole_diameter, magnet_diameter=magnet_diameter,
                   thickness=thickness, E=E, density=density, magnet_density=magnet_density,
                   moment=moment, lc=lc)
    require(hole_diameter < spacing,
            f"hole_diameter ({hole_diameter} mm) must be smaller than the spacing ({spacing} mm): "
            f"the ligament between holes would have width {spacing - hole_diameter:.3g} mm <= 0")
    gap = spacing / math.sqrt(2) - (hole_diameter + magnet_diameter) / 2
    require(gap > 0, f"magnet_diameter ({magnet_diameter} mm) and hole_diameter ({hole_diameter} mm) "
                     f"overlap: a magnet at a cell centre is {spacing / math.sqrt(2):.3g} mm from the "
                     "nearest holes")
    d = _gmsh.unit_vector(direction, "direction")
    half = n * spacing / 2

    with _gmsh.session("cellular", {"Mesh.MeshSizeMin": lc, "Mesh.MeshSizeMax": lc}) as gmsh:
        occ = gmsh.model.occ
        square = occ.addRectangle(-half, -half, 0, 2 * half, 2 * half)
        holes = [(2, occ.addDisk(-half + i * spacing, -half + j * spacing, 0,
                                 hole_diameter / 2, hole_diameter / 2))
                 for j in range(n + 1) for i in range(n + 1)]
        body, _ = occ.cut([(2, square)], holes)
        mags = [(2, occ.addDisk(-half + (i + 0.5) * spacing, -half + (j + 0.5) * spacing, 0,
                                magnet_diameter / 2, magnet_diameter / 2))
                for j in range(n) for i in range(n)]
        occ.fragment(body, mags)
        occ.synchronize()
        a_mag = math.pi * magnet_diameter**2 / 4
        magnet_tags, elastic_tags = [], []
        for tag, _, area in _gmsh.surfaces_by_centre(gmsh):
            (magnet_tags if abs(area - a_mag) < 1e-6 * a_mag else elastic_tags).append(tag)
        require(len(magnet_tags) == n * n, f"expected {n * n} magnets, gmsh made {len(magnet_tags)}")
        _gmsh.add_group(gmsh, 2, elastic_tags, "Elastic")
        _gmsh.add_group(gmsh, 2, magnet_tags, "Magnetic")
        _gmsh.add_group(gmsh, 1, _gmsh.boundary_curves(gmsh, elastic_tags), "elastic boundary")
        mesh = _gmsh.mesh_and_read(gmsh, msh)

    mesh, split = _gmsh.split_bodies(mesh, ["Magnetic"])
    materials = {"Elastic": Elastic(E=float(E), thickness=float(thickness), density=float(density))}
    for name in split["Magnetic"]:
        materials[name] = Magnet(body=name, thickness=float(thickness), moment=float(moment),
                                 direction=d, density=float(magnet_density))
    info = {"structure": "cellular_solid", "n": n, "spacing_mm": spacing,
            "hole_diameter_mm": hole_diameter, "magnet_diameter_mm": magnet_diameter,
            "thickness_mm": thickness, "E_MPa": E, "lc_mm": lc,
            "centre_magnet": split["Magnetic"][(n * n) // 2] if n % 2 else None, "hole_rims": hole_rims}
    model = _gmsh.to_model(mesh, materials, info)
    if hole_rims == "published":
        inner = [(-half + i * spacing, -half + j * spacing) for j in range(1, n) for i in range(1, n)]
        model.bond_k[inner_rim_bonds(model, inner, hole_diameter / 2)] *= 2.0
    return model


def inner_rim_bonds(model, centres, radius, tol=1e-3):
    """Indices of the bonds whose two nodes lie on the rim of one of the holes ``centres`` (mm)
    of ``radius`` (mm), to within ``tol`` x radius."""
    p = model.positions[model.bonds]  # (B, 2, 2)
    on = np.zeros(len(model.bonds), bool)
    for c in centres:
        r = np.linalg.norm(p - np.asarray(c, float), axis=2)
        on |= (np.abs(r - radius) < tol * radius).all(1)
    return np.flatnonzero(on)
