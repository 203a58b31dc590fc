"""S2: beam lattices with box magnets in square cases (Zou et al. 2023 shapes).

A lattice is a set of *nodes* joined by straight elastic beams. Every node is
a square elastic case (side ``case``, axis-aligned) whose centre holds a
square magnet pocket (side ``magnet_size``). With ``mid_cases=True`` every
beam also carries a case at its middle. A case holds a magnet or, where the
lattice has none, is left empty (a square hole of the pocket's size).

* achiral (published ``square-achiral``, ``triangular-achiral``): magnets at
  the lattice corners only, mid cases empty;
* chiral (``square-chiral``, ``triangular-chiral``): magnets in every case;
* compact (``square-achiral-compact-3x3``): 3 x 3 cells, no mid cases,
  16 magnets.

All four Fig. 4 lattices and the compact one default to ``pattern="published"``:
the authors' own +x / -x moment of every magnet (:data:`PUBLISHED_PATTERNS`).

Magnet patterns (rest directions, in-plane):

* ``"uniform"``: every moment along ``direction``;
* ``"checkerboard"``: moment ``(-1)^floor(u + v + 1/4) direction``, where
  (u, v) are the node's coordinates in lattice vectors (corners integers, mid
  cases half-integers): corners alternate like a checkerboard, and a mid-case
  magnet takes the sign of the corner sum below it;
* ``"published"``: the authors' sign (+direction / -direction) of every
  magnet of the published lattice (:data:`PUBLISHED_PATTERNS`; only for the
  published cell counts, where the table has one sign per magnet);
* a sequence with one entry per magnet (angle in degrees or vector), in the
  order of the model's ``Magnet#k`` groups (sorted by y, then x).

The published lattice meshes carry no physical groups; these are named
``Elastic`` (beams and cases), ``Magnet`` (every magnet; in the model split into
``Magnet#1`` ... so that each is its own rigid body) and, in 1D,
``elastic boundary``.
"""
from __future__ import annotations

import math

import numpy as np

from ..model import Elastic, Magnet
from . import _gmsh
from ._gmsh import check_count, check_positive, require

ZOU_MAGNETIZATION = 945e3  # A/m

# The authors' magnet patterns: one sign per magnet ("+": along ``direction``,
# default +x; "-": against it), magnets in the builders' order (Magnet#1, #2, ...:
# case centres sorted by y, then x, in rows from the bottom). Source: the moments
# (every one +x or -x) of the published LAMMPS data files
# lammps-data/{square-achiral, square-chiral, triangular-achiral, triangular-chiral,
# square-achiral-compact-3x3}.lam of Alkuino & Zhang 2024 (written by their
# python-examples/*.py, which set them per mesh block), each magnet matched to the
# nearest builder case (tests/test_s2_patterns.py re-derives this table from those
# files when they are present). Rows of the chiral lattices are written apart:
# in both, every corner magnet points +x and every mid-beam magnet -x; the
# achiral ones alternate over the corners (square: a checkerboard; triangular:
# the opposite sign of this module's "checkerboard").
PUBLISHED_PATTERNS = {
    "square-achiral": "+-+" "-+-" "+-+",
    "square-chiral": "+-+-+" "---" "+-+-+" "---" "+-+-+",
    "triangular-achiral": "+-" "+-+" "-+",
    "triangular-chiral": "+-+" "----" "+-+-+" "----" "+-+",
    "square-achiral-compact-3x3": "+-+-" "-+-+" "+-+-" "-+-+",
}
ZOU_VOLUME = 3.0 * 2.0 * 1.0  # mm^3, the 3 x 2 x 1 mm box magnet


def _square_nodes(nx, ny):
    """Corner coordinates (u, v) and nearest-neighbour edges of an nx x ny cell grid."""
    uv = [(i, j) for j in range(ny + 1) for i in range(nx + 1)]
    idx = {p: k for k, p in enumerate(uv)}
    edges = [(idx[(i, j)], idx[(i + 1, j)]) for j in range(ny + 1) for i in range(nx)]
    edges += [(idx[(i, j)], idx[(i, j + 1)]) for j in range(ny) for i in range(nx + 1)]
    return np.array(uv, float), edges, np.array([[1.0, 0.0], [0.0, 1.0]])


def _hex_nodes(rings):
    """Triangular-lattice corners within a hexagon of ``rings`` cells, and their edges."""
    uv = [(i, j) for j in range(-rings, rings + 1) for i in range(-rings, rings + 1)
          if abs(i + j) <= rings]
    idx = {p: k for k, p in enumerate(uv)}
    edges = []
    for (i, j), k in idx.items():
        for di, dj in ((1, 0), (0, 1), (-1, 1)):
            q = idx.get((i + di, j + dj))
            if q is not None:
                edges.append((k, q))
    return np.array(uv, float), edges, np.array([[1.0, 0.0], [0.5, math.sqrt(3) / 2]])


def _hex_ring(u):
    return max(abs(u[0]), abs(u[1]), abs(u[0] + u[1]))


def _on_perimeter(ua, ub, rings):
    return rings is not None and _hex_ring(ua) == rings and _hex_ring(ub) == rings


def _directions(pattern, direction, uv_magnets, published=None):
    d = np.asarray(_gmsh.unit_vector(direction, "direction"))
    n = len(uv_magnets)
    if isinstance(pattern, str):
        if pattern == "published":
            signs = PUBLISHED_PATTERNS.get(published, "")
            require(published in PUBLISHED_PATTERNS,
                    f"pattern='published': no published pattern for this lattice (published lattices: "
                    f"{', '.join(PUBLISHED_PATTERNS)})")
            require(len(signs) == n, f"pattern='published': the published {published} has {len(signs)} "
                                     f"magnets, this lattice {n}; give one direction per magnet instead")
            return [tuple(d if c == "+" else -d) for c in signs]
        if pattern == "uniform":
            return [tuple(d)] * n
        if pattern == "checkerboard":
            s = (-1.0) ** np.floor(uv_magnets.sum(1) + 0.25)
            return [tuple(si * d) for si in s]
        raise _gmsh.GeometryError(f"pattern: expected 'published', 'uniform', 'checkerboard' or one direction per "
                                  f"magnet, got {pattern!r}")
    pattern = list(pattern)
    require(len(pattern) == n, f"pattern: expected {n} directions (one per magnet), got {len(pattern)}")
    return [_gmsh.unit_vector(p, f"pattern[{k}]") for k, p in enumerate(pattern)]


def _lattice(kind, name, uv, edges, basis, *, beam_length, beam_width, thickness, case,
             magnet_size, mid_cases, mid_magnets, E, density, magnetization, magnet_volume,
             magnet_density, pattern, direction, lc, msh, perimeter_offset=0.0, rings=None, published=None):
    check_positive(beam_length=beam_length, beam_width=beam_width, thickness=thickness, case=case,
                   magnet_size=magnet_size, E=E, density=density, magnetization=magnetization,
                   magnet_volume=magnet_volume, magnet_density=magnet_density, lc=lc)
    require(beam_width < case, f"beam_width ({beam_width} mm) must be smaller than the case side ({case} mm)")
    require(abs(perimeter_offset) < (case - beam_width) / 2,
            f"perimeter_offset ({perimeter_offset} mm) would move the outer beams off their cases")
    require(magnet_size < case, f"magnet_size ({magnet_size} mm) must be smaller than the case side "
                                f"({case} mm): the case needs a wall around its magnet")
    pitch = beam_length + case  # centre-to-centre distance of neighbouring cases
    step = 2.0 * pitch if mid_cases else pitch  # corner-to-corner distance
    xy = uv @ basis * step
    # every case: (centre, lattice coordinates, has magnet)
    cases = [(xy[k], uv[k], True) for k in range(len(uv))]
    if mid_cases:
        cases += [((xy[a] + xy[b]) / 2, (uv[a] + uv[b]) / 2, mid_magnets) for a, b in edges]

    with _gmsh.session(name, {"Mesh.MeshSizeMin": lc, "Mesh.MeshSizeMax": lc}) as gmsh:
        occ = gmsh.model.occ
        shapes = [(2, occ.addRectangle(c[0] - case / 2, c[1] - case / 2, 0, case, case)) for c, _, _ in cases]
        for a, b in edges:
            d = xy[b] - xy[a]
            length = float(np.hypot(*d))
            r = occ.addRectangle(0, -beam_width / 2, 0, length, beam_width)
            occ.rotate([(2, r)], 0, 0, 0, 0, 0, 1, math.atan2(d[1], d[0]))
            shift = np.zeros(2)
            if perimeter_offset and _on_perimeter(uv[a], uv[b], rings):
                normal = np.array([-d[1], d[0]]) / length
                if normal @ (xy[a] + xy[b]) < 0:  # the lattice is centred: outward is away from 0
                    normal = -normal
                shift = perimeter_offset * normal
            occ.translate([(2, r)], xy[a][0] + shift[0], xy[a][1] + shift[1], 0)
            shapes.append((2, r))
        body, _ = occ.fuse(shapes[:1], shapes[1:])
        holes = [(2, occ.addRectangle(c[0] - magnet_size / 2, c[1] - magnet_size / 2, 0,
                                      magnet_size, magnet_size)) for c, _, m in cases if not m]
        if holes:
            body, _ = occ.cut(body, holes)
        mags = [(2, occ.addRectangle(c[0] - magnet_size / 2, c[1] - magnet_size / 2, 0,
                                     magnet_size, magnet_size)) for c, _, m in cases if m]
        occ.fragment(body, mags)
        occ.synchronize()
        centres = np.array([c for c, _, m in cases if m])
        magnet_tags, elastic_tags = [], []
        for tag, (x, y), area in _gmsh.surfaces_by_centre(gmsh):
            near = np.hypot(*(centres - (x, y)).T).min()
            is_mag = near < 1e-6 * pitch and abs(area - magnet_size**2) < 1e-6 * magnet_size**2
            (magnet_tags if is_mag else elastic_tags).append(tag)
        _gmsh.add_group(gmsh, 2, elastic_tags, "Elastic")
        _gmsh.add_group(gmsh, 2, magnet_tags, "Magnet")
        _gmsh.add_group(gmsh, 1, _gmsh.boundary_curves(gmsh, elastic_tags), "elastic boundary")
        mesh = _gmsh.mesh_and_read(gmsh, msh)

    mesh, split = _gmsh.split_bodies(mesh, ["Magnet"])
    names = split["Magnet"]
    # lattice coordinates of each magnet, in the order of Magnet#k
    muv = np.array([c[1] for c in cases if c[2]])
    order = [int(np.argmin(np.hypot(*(centres - _gmsh.group_centroid(mesh, n)).T))) for n in names]
    dirs = _directions(pattern, direction, muv[order], published)
    materials = {"Elastic": Elastic(E=float(E), thickness=float(thickness), density=float(density))}
    for n, d in zip(names, dirs):
        materials[n] = Magnet(body=n, thickness=float(thickness), magnetization=float(magnetization),
                              volume=float(magnet_volume), direction=d, density=float(magnet_density))
    info = {"structure": kind, "beam_length_mm": beam_length, "beam_width_mm": beam_width,
            "case_mm": case, "magnet_size_mm": magnet_size, "pitch_mm": pitch, "lc_mm": lc,
            "pattern": pattern if isinstance(pattern, str) else "explicit",
            "pattern_signs": "".join("+" if np.dot(dd, _gmsh.unit_vector(direction, "direction")) > 0 else "-"
                                     for dd in dirs),
            "magnet_centres_mm": centres[order].tolist()}
    return _gmsh.to_model(mesh, materials, info)


_DOC_COMMON = """
    beam_length: length of a beam between two cases (mm; along a lattice vector the
        centre-to-centre distance of neighbouring cases is beam_length + case).
    beam_width: in-plane width of the beams (mm, default 1.5).
    thickness: out-of-plane thickness of beams and magnets (mm, default 1.5).
    case: side of the square case around each node (mm).
    magnet_size: side of the square magnet pocket (mm); a magnet fills it.
    E: Young's modulus (MPa, default 3); density (g/mm^3, default 1.25e-3).
    magnetization: of each magnet (A/m, default 945e3); magnet_volume (mm^3,
        default 6 = the 3 x 2 x 1 mm box), so each moment is 5.67e-3 A m^2.
    magnet_density: g/mm^3 (default 7.5e-3).
    pattern, direction: rest moments (see the module docstring); direction is
        an in-plane angle (deg) or vector, default +x.
    lc: mesh size (mm, default 0.25, the published size).
    msh: path to write the .msh (gmsh 4.1, mm), or None.
"""


def square_lattice(*, cells=(2, 2), chiral=False, beam_length=9.75, beam_width=1.5, thickness=1.5,
                   case=4.5, magnet_size=3.0, mid_cases=True, E=3.0, density=1.25e-3,
                   magnetization=ZOU_MAGNETIZATION, magnet_volume=ZOU_VOLUME, magnet_density=7.5e-3,
                   pattern=None, direction=0.0, lc=0.25, msh=None, _published=None):
    """Square beam lattice of ``cells`` = (nx, ny) cells (published: 2 x 2).

    chiral: magnets in the mid cases too (default False: mid cases empty).
    mid_cases: a case at the middle of every beam (default True).
    pattern: default (None) "published" for the published 2 x 2 lattices with mid
        cases; other lattices have no published pattern and default to
        "checkerboard" (achiral) / "uniform" (chiral).
    """
    check_count(nx=cells[0], ny=cells[1])
    published = _published  # the compact builder names its own published lattice ("" for none)
    if published is None and tuple(cells) == (2, 2) and mid_cases:
        published = "square-chiral" if chiral else "square-achiral"
    uv, edges, basis = _square_nodes(*cells)
    return _lattice("square_lattice", "square", uv, edges, basis, beam_length=beam_length,
                    beam_width=beam_width, thickness=thickness, case=case, magnet_size=magnet_size,
                    mid_cases=mid_cases, mid_magnets=chiral, E=E, density=density,
                    magnetization=magnetization, magnet_volume=magnet_volume,
                    magnet_density=magnet_density, pattern=_default_pattern(pattern, published, chiral),
                    direction=direction, lc=lc, msh=msh, published=published or None)


def _default_pattern(pattern, published, chiral):
    if pattern is not None:
        return pattern
    return "published" if published else ("uniform" if chiral else "checkerboard")


def compact_square_lattice(*, cells=(3, 3), beam_length=9.0, **kw):
    """The compact square lattice (published ``square-achiral-compact-3x3``).

    3 x 3 cells, no mid cases, a magnet at each of the 16 nodes, the published
    moments (+x / -x alternating like a checkerboard); other parameters as
    :func:`square_lattice`.
    """
    published = "square-achiral-compact-3x3" if tuple(cells) == (3, 3) else None
    if published is None:
        kw.setdefault("pattern", "checkerboard")
    return square_lattice(cells=cells, beam_length=beam_length, mid_cases=False, chiral=True,
                          _published=published or "", **kw)


def triangular_lattice(*, rings=1, chiral=False, beam_length=10.5, beam_width=1.5, thickness=1.5,
                       case=3.75, magnet_size=2.0, mid_cases=True, E=3.0, density=1.25e-3,
                       magnetization=ZOU_MAGNETIZATION, magnet_volume=ZOU_VOLUME,
                       magnet_density=7.5e-3, pattern=None, direction=0.0, lc=0.25,
                       perimeter_offset=None, msh=None):
    """Triangular beam lattice filling a hexagon of ``rings`` cells (published: 1, six triangles).

    chiral: magnets in the mid cases too (default False).
    pattern: default (None) "published" for the published lattices (rings=1, mid
        cases), else "checkerboard" (achiral) / "uniform" (chiral).
    Beams along the lattice vectors at 60 and 120 deg meet the axis-aligned
    cases obliquely, as in the published meshes.
    perimeter_offset: outward shift of the beams on the hexagon's perimeter
        (mm). Default: as the published meshes, w (sqrt(3) - 1) / 2 = 0.549 mm
        for w = 1.5 (their outer edges lie on a hexagon of circumradius R + w,
        R the corner distance); 0 puts them on the corner-to-corner lines.
    """
    if perimeter_offset is None:
        perimeter_offset = beam_width * (math.sqrt(3) - 1) / 2
    check_count(rings=rings)
    published = (("triangular-chiral" if chiral else "triangular-achiral") if rings == 1 and mid_cases
                 else None)
    uv, edges, basis = _hex_nodes(rings)
    return _lattice("triangular_lattice", "triangular", uv, edges, basis, beam_length=beam_length,
                    beam_width=beam_width, thickness=thickness, case=case, magnet_size=magnet_size,
                    mid_cases=mid_cases, mid_magnets=chiral, E=E, density=density,
                    magnetization=magnetization, magnet_volume=magnet_volume,
                    magnet_density=magnet_density, pattern=_default_pattern(pattern, published, chiral),
                    direction=direction, lc=lc, msh=msh, perimeter_offset=perimeter_offset, rings=rings,
                    published=published)


square_lattice.__doc__ += _DOC_COMMON
triangular_lattice.__doc__ += _DOC_COMMON
