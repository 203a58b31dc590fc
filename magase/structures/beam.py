"""S1: an elastic beam between two rigid square cases, each holding a disk magnet.

Geometry (mm, centred at the origin, beam along x)::

      +------+                                  +------+
      | C1   |==============ela=================|   C2 |
      | (M1) |  beam L x w                      | (M2) |
      +------+                                  +------+
       case c x c, magnet disk of diameter d at the case centre

Physical groups (the published names of ``beam-w2dip.msh``):

* ``ela``: the elastic beam;
* ``M1``, ``M2``: the left and right disk magnets;
* ``C1``, ``C2``: the left and right cases (without their magnet).

Case and magnet of one end form one rigid body, ``left`` or ``right``.
"""
from __future__ import annotations

import math

from ..model import Elastic, Magnet, Rigid
from . import _gmsh
from ._gmsh import check_positive, require

# the published construction: w fills the case side with w/L = 0.02 (SCENES.md S1)
PUBLISHED_CASE = 15.0  # mm
PUBLISHED_MOMENT = 0.784855  # A m^2 (784.855 erg/G)


def published_width(case=PUBLISHED_CASE, w_over_L=0.02):
    """Beam width (mm) of the published beam: w = c / (1 + 1 / ((w/L) (pi + 1)))."""
    return case / (1.0 + 1.0 / (w_over_L * (math.pi + 1.0)))


def beam_with_magnets(*, w_over_L=0.02, L=None, case=PUBLISHED_CASE, magnet_diameter=10.0,
                      thickness=10.0, E=100.0, density=1.25e-3, rigid_density=7.5e-3,
                      moment=PUBLISHED_MOMENT, magnetization=None, magnet_volume=None,
                      directions=((1, 0, 0), (1, 0, 0)), lc=4.0, lc_beam=0.2, grading=3.0,
                      circle_points=20, msh=None):
    """Build the S1 beam with two magnets and return its :class:`magase.model.Model`.

    Parameters (lengths in mm, moduli in MPa, densities in g/mm^3):

    w_over_L: slenderness w/L of the beam (default 0.02).
    L: beam length between the cases (mm). Default: the published construction
        w = case / (1 + 1/((w/L)(pi+1))) = 1.147 mm, L = w / (w/L) = 57.37 mm.
        Given L, the width is w = (w/L) L.
    case: side of each square rigid case (mm, default 15).
    magnet_diameter: diameter of each disk magnet (mm, default 10).
    thickness: depth h of beam, cases and magnets (mm). Default 10 mm, as the
        published data files (bond constant sqrt(3)/4 E 1 cm); the text says 15 mm.
    E: Young's modulus of the beam (MPa, default 100; the paper studies 1, 10,
        100, 1000).
    density, rigid_density: of the elastomer and of the cases and magnets
        (g/mm^3, defaults 1.25e-3 and 7.5e-3).
    moment: moment of each magnet (A m^2, default 0.784855); or give
        ``magnetization`` (A/m) instead, with ``magnet_volume`` (mm^3, default
        pi d^2 h / 4: a cylinder of the magnet's diameter and the depth).
    directions: rest direction of the left and right moments (3-vectors or
        in-plane angles in degrees; default both +x, along the beam). Note: the
        published data file ``beam-w2dip-100.0MPa.lam`` has +x and -x.
    lc: mesh size away from the beam (mm, default 4 = the published 0.4 cm).
    lc_beam: mesh size on the beam (mm, default 0.2; the published mesh has a
        median edge of 0.192 mm on the beam, although SCENES.md quotes 0.05 cm).
    grading: distance (mm) over which the size grows from lc_beam to lc.
    circle_points: minimum number of mesh edges around a full circle (default
        20, which gives the published magnet polygons).
    msh: path to write the .msh (gmsh 4.1, mm), or None.
    """
    check_positive(w_over_L=w_over_L, case=case, magnet_diameter=magnet_diameter,
                   thickness=thickness, E=E, density=density, rigid_density=rigid_density,
                   lc=lc, lc_beam=lc_beam, grading=grading)
    if L is None:
        w = published_width(case, w_over_L)
        L = w / w_over_L
    else:
        check_positive(L=L)
        w = w_over_L * L
    require(w < case, f"beam width w = {w:.4g} mm must be smaller than the case side {case:.4g} mm")
    require(magnet_diameter < case,
            f"magnet_diameter {magnet_diameter:.4g} mm must be smaller than the case side {case:.4g} mm")
    require(lc_beam <= lc, f"lc_beam ({lc_beam} mm) must not exceed lc ({lc} mm)")
    require(isinstance(circle_points, int) and circle_points >= 0,
            f"circle_points: expected an integer >= 0, got {circle_points!r}")
    dirs = [_gmsh.unit_vector(d, f"directions[{i}]") for i, d in enumerate(directions)]
    require(len(dirs) == 2, f"directions: expected two directions, got {len(dirs)}")
    if magnetization is not None:
        check_positive(magnetization=magnetization)
        vol = magnet_volume if magnet_volume is not None else math.pi * magnet_diameter**2 * thickness / 4
        check_positive(magnet_volume=vol)
        mag_kw = {"magnetization": float(magnetization), "volume": float(vol)}
    else:
        check_positive(moment=moment)
        mag_kw = {"moment": float(moment)}

    xc = L / 2 + case / 2  # case centres at +-xc
    opts = {"Mesh.MeshSizeFromCurvature": circle_points}
    with _gmsh.session("beam", opts) as gmsh:
        occ = gmsh.model.occ
        beam = occ.addRectangle(-L / 2, -w / 2, 0, L, w)
        cases = [occ.addRectangle(s * xc - case / 2, -case / 2, 0, case, case) for s in (-1, 1)]
        disks = [occ.addDisk(s * xc, 0, 0, magnet_diameter / 2, magnet_diameter / 2) for s in (-1, 1)]
        occ.fragment([(2, beam)], [(2, t) for t in cases + disks])
        occ.synchronize()
        parts = {"ela": [], "M1": [], "M2": [], "C1": [], "C2": []}
        for tag, (x, _), area in _gmsh.surfaces_by_centre(gmsh):
            side = "1" if x < 0 else "2"
            if abs(x) < L / 2:
                parts["ela"].append(tag)
            elif abs(area - math.pi * magnet_diameter**2 / 4) < 1e-6 * case**2:
                parts["M" + side].append(tag)
            else:
                parts["C" + side].append(tag)
        for name, tags in parts.items():
            _gmsh.add_group(gmsh, 2, tags, name)
        # lc_beam on the whole beam, graded to lc over `grading` mm away from it
        fld = gmsh.model.mesh.field
        f_in = fld.add("Constant")
        fld.setNumber(f_in, "VIn", lc_beam)
        fld.setNumber(f_in, "VOut", lc)
        fld.setNumbers(f_in, "SurfacesList", parts["ela"])
        fld.setNumber(f_in, "IncludeBoundary", 1)
        f_dist = fld.add("Distance")
        fld.setNumbers(f_dist, "CurvesList", _gmsh.boundary_curves(gmsh, parts["ela"]))
        fld.setNumber(f_dist, "Sampling", int(max(L, w) / lc_beam) + 2)
        f_thr = fld.add("Threshold")
        fld.setNumber(f_thr, "InField", f_dist)
        fld.setNumber(f_thr, "SizeMin", lc_beam)
        fld.setNumber(f_thr, "SizeMax", lc)
        fld.setNumber(f_thr, "DistMin", 0.0)
        fld.setNumber(f_thr, "DistMax", grading)
        f_min = fld.add("Min")
        fld.setNumbers(f_min, "FieldsList", [f_in, f_thr])
        fld.setAsBackgroundMesh(f_min)
        mesh = _gmsh.mesh_and_read(gmsh, msh)

    materials = {"ela": Elastic(E=float(E), thickness=float(thickness), density=float(density))}
    for k, side in enumerate(("left", "right"), start=1):
        materials[f"C{k}"] = Rigid(body=side, thickness=float(thickness), density=float(rigid_density))
        materials[f"M{k}"] = Magnet(body=side, thickness=float(thickness), direction=dirs[k - 1],
                                    density=float(rigid_density), **mag_kw)
    info = {"structure": "beam_with_magnets", "L_mm": L, "w_mm": w, "case_mm": case,
            "magnet_diameter_mm": magnet_diameter, "thickness_mm": thickness, "E_MPa": E,
            "lc_mm": lc, "lc_beam_mm": lc_beam}
    return _gmsh.to_model(mesh, materials, info)
