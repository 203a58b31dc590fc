"""A generated sheet with a grid of embedded magnets, meshed directly with numpy (for scale studies).

gmsh takes minutes for 1e6 nodes; a structured triangulation of a rectangle
is built in well under a second and has the same kind of network: an
elastic sheet of ``cells = (cx, cy)`` square cells of ``cell_nodes`` node
spacings, each holding a rigid square magnet of ``magnet_nodes`` spacings at
its centre (one rigid body per magnet). Quads are split along alternating
diagonals so the network has no preferred shear direction. Magnets point
along ``direction`` in a checkerboard of signs (group ``Magnet`` +, ``MagnetB`` -),
so a uniform field turns neighbours oppositely: the deformation stays local
and the Newton iteration's work does not grow with the sheet's size (with
all moments alike the sheet bends as a whole and its far edge moves tens of mm
at 1e6 nodes: many length-capped steps).
"""
from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from ..mesh import Mesh
from ..model import Elastic, Magnet, Model


def _positive_int(v, name, least=1):
    if not (isinstance(v, (int, np.integer)) and v >= least):
        raise ParameterError(f"{name}: expected an integer >= {least}, got {v!r}")
    return int(v)


def grid_mesh(cells=(4, 4), cell_nodes=10, magnet_nodes=2, spacing=1.0):
    """Mesh with groups ``Elastic``, ``Magnet`` and ``MagnetB`` (module docstring). spacing: mm between nodes."""
    cx, cy = (_positive_int(c, "cells") for c in cells)
    c = _positive_int(cell_nodes, "cell_nodes", 3)
    a = _positive_int(magnet_nodes, "magnet_nodes")
    if a > c - 2:
        raise ParameterError(f"magnet_nodes: expected at most cell_nodes - 2 = {c - 2} (magnets must not "
                             f"touch), got {a}")
    if not spacing > 0:
        raise ParameterError(f"spacing: expected a length > 0 mm, got {spacing!r}")
    nx, ny = cx * c + 1, cy * c + 1
    x, y = np.meshgrid(np.arange(nx) * float(spacing), np.arange(ny) * float(spacing))
    pts = np.c_[x.ravel(), y.ravel()]
    i, j = np.meshgrid(np.arange(nx - 1), np.arange(ny - 1))
    i, j = i.ravel(), j.ravel()
    p00, p10, p01, p11 = j * nx + i, j * nx + i + 1, (j + 1) * nx + i, (j + 1) * nx + i + 1
    flip = (i + j) % 2 == 1
    t1 = np.where(flip[:, None], np.c_[p00, p10, p01], np.c_[p00, p10, p11])
    t2 = np.where(flip[:, None], np.c_[p10, p11, p01], np.c_[p00, p11, p01])
    tri = np.vstack([t1, t2])
    lo = (c - a) // 2  # the magnet's quads within its cell
    quad_magnet = ((i % c) >= lo) & ((i % c) < lo + a) & ((j % c) >= lo) & ((j % c) < lo + a)
    sign_b = (i // c + j // c) % 2 == 1
    group = np.where(quad_magnet, np.where(sign_b, 3, 2), 1)
    return Mesh.from_arrays(pts, tri, np.r_[group, group], groups={"Elastic": 1, "Magnet": 2, "MagnetB": 3},
                            source="<grid>")


def magnet_grid(cells=(4, 4), cell_nodes=10, magnet_nodes=2, spacing=1.0, E=1.0, thickness=1.0,
                magnetization=1e6, direction=(1.0, 0.0, 0.0)):
    """Model of the sheet (module docstring).

    cells : (cx, cy) magnets along x and y. cell_nodes : node spacings per cell side (>= 3).
    magnet_nodes : node spacings per magnet side. spacing : mm. E : MPa. thickness : mm.
    magnetization : A/m (moment = magnetization x magnet area x thickness). direction : the rest
    moment of group ``Magnet``; ``MagnetB`` points the other way.
    """
    mesh = grid_mesh(cells, cell_nodes, magnet_nodes, spacing)
    d = np.asarray(direction, float)
    mag = {"thickness": float(thickness), "magnetization": float(magnetization)}
    materials = {"Elastic": Elastic(E=float(E), thickness=float(thickness)),
                 "Magnet": Magnet(body="Magnet", direction=tuple(d), **mag)}
    if (mesh.tri_group == 3).any():
        materials["MagnetB"] = Magnet(body="MagnetB", direction=tuple(-d), **mag)
    return Model.from_mesh(mesh, materials)


def cells_for_nodes(nodes, cell_nodes=10):
    """(cx, cy): a square grid of cells with about ``nodes`` mesh nodes."""
    n = max(1, int(round((np.sqrt(nodes) - 1) / cell_nodes)))
    return n, n
