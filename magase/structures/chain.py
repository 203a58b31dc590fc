"""S4: the phase-transforming chain of Liang et al. (2022), with magnets and end pins.

The chain is two squares (side ``L``) wide and ``2 cells`` squares long, with
an elliptical hole (semi-axes b along, a across) centred at every square
corner, alternately upright and lying, so that neighbouring squares are
joined by hinges of width w = L - a - b; holes on the chain's sides are cut
in half or quarters. b = (L - w) / (1 + a/b). Each square holds a magnet in a
circular hole of radius ``magnet_hole_radius`` at its centre (the magnet,
slightly larger, pre-stretches the elastomer; the meshed magnet fills the
hole). Below and above, an elastic end block of length 2L - b carries a
rigid pin. Cell k spans y in [(2k - 1) L, (2k + 1) L], x in [-L, L].

Physical groups (the published names of ``meta-chain-w13-r17-lc02.msh``):

* ``Elastic``: the elastomer, end blocks included;
* ``Magnet 1`` ... ``Magnet 4``: the magnets of the upper-right, upper-left,
  lower-left and lower-right square of every unit cell;
* ``Pins``: the two pins (bottom, top);
* ``elastic boundary`` (1D): every boundary curve of the elastomer.

In the model each magnet and pin is its own rigid body: ``Magnet 1#k``
(k = 1 ... cells, from the bottom), ..., ``Pins#1`` (bottom), ``Pins#2`` (top).

Magnet arrangement and the orientation parameter Q = cos(theta_up) cos(theta_down):
the magnets form two checkerboard sublattices. "Up" magnets (groups
``Magnet 1`` and ``Magnet 3``) point along +y turned by theta_up, "down"
magnets (``Magnet 2``, ``Magnet 4``) along -y turned by theta_down
(counter-clockwise, in the plane). Each Q label uses theta_up = 0 and
theta_down = arccos(Q):

=====  ========  ==========  =====================================
Q      theta_up  theta_down  moments (up / down sublattice)
=====  ========  ==========  =====================================
 1      0         0          +y / -y (antiparallel checkerboard)
 0.5    0         60         +y / 60 deg from -y
 0      0         90         +y / +x
-0.5    0         120        +y / 120 deg from -y
-1      0         180        +y / +y (all parallel)
=====  ========  ==========  =====================================

Q is not unique (Q is invariant under theta -> -theta and up <-> down); any
other pair can be given as ``angles=(theta_up, theta_down)``.
"""
from __future__ import annotations

import math

import numpy as np

from .. import units
from ..model import Elastic, Magnet, Rigid
from . import _gmsh
from ._gmsh import check_count, check_positive, require

Q_ARRANGEMENTS = {1.0: (0.0, 0.0), 0.5: (0.0, 60.0), 0.0: (0.0, 90.0), -0.5: (0.0, 120.0),
                  -1.0: (0.0, 180.0)}


def chain_directions(theta_up, theta_down):
    """Unit moments (3-vectors) of the up and down sublattices for angles in degrees."""
    tu, td = math.radians(theta_up), math.radians(theta_down)
    return (-math.sin(tu), math.cos(tu), 0.0), (math.sin(td), -math.cos(td), 0.0)


def _ellipse_gap(cx, cy, r, centres, semi):
    """Smallest distance from circle (cx, cy, r) to the ellipses (centre, (sx, sy)) (sampled)."""
    t = np.linspace(0.0, 2 * math.pi, 721)
    best = np.inf
    for (ex, ey), (sx, sy) in zip(centres, semi):
        d = np.hypot(ex + sx * np.cos(t) - cx, ey + sy * np.sin(t) - cy).min()
        best = min(best, d - r)
    return best


def phase_chain(*, Q=1.0, angles=None, cells=10, L=6.0, w_over_L=0.13, a_over_b=0.17,
                magnet_hole_radius=1.45, magnet_diameter=3.10, max_prestretch=0.15,
                thickness=3.18, E=1.68, density=1.25e-3, Br=1.25, magnet_density=7.5e-3,
                pin_radius=1.0875, pin_offset=4.44, end_length=None, rigid_density=7.5e-3,
                lc=0.2, msh=None):
    """Build the S4 chain and return its :class:`magase.model.Model`.

    Q: orientation parameter, one of 1, 0.5, 0, -0.5, -1 (module docstring);
        ignored when ``angles`` = (theta_up, theta_down) in degrees is given.
    cells: number of unit cells (2 x 2 squares, 4 magnets each; default 10).
    L: side of a square (mm, default 6). w_over_L: hinge width w / L (default 0.13).
    a_over_b: ratio of the ellipses' semi-axes (default 0.17).
    magnet_hole_radius: radius of the hole that holds each magnet (mm, default 1.45).
    magnet_diameter: of the magnets (mm, default 3.10); it may exceed the hole's
        diameter by at most ``max_prestretch`` (relative, default 0.15).
    thickness: of elastomer and magnets (mm, default 3.18).
    E: Young's modulus (MPa, default 1.68); density, magnet_density, rigid_density (g/mm^3).
    Br: remanence of the magnets (T, default 1.25); M = Br / mu0 and each
        moment is M pi d^2 t / 4 (A m^2) with d = magnet_diameter, t = thickness.
    pin_radius: of the two rigid pins (mm, default 1.0875, published).
    pin_offset: distance from the chain's last hinge line (y = -L, top alike) to
        a pin's centre (mm, default 4.44, published).
    end_length: length of each end block beyond y = -L (mm, default 2L - b, published).
    lc: mesh size (mm, default 0.2, the published size).
    msh: path to write the .msh (gmsh 4.1, mm), or None.
    """
    check_count(cells=cells)
    check_positive(L=L, a_over_b=a_over_b, magnet_hole_radius=magnet_hole_radius,
                   magnet_diameter=magnet_diameter, thickness=thickness, E=E, density=density,
                   Br=Br, magnet_density=magnet_density, pin_radius=pin_radius,
                   pin_offset=pin_offset, rigid_density=rigid_density, lc=lc)
    require(math.isfinite(w_over_L) and w_over_L > 0,
            f"w_over_L: the hinge width must be > 0, got w/L = {w_over_L!r}")
    require(w_over_L < 1, f"w_over_L: the hinge width must be smaller than L, got w/L = {w_over_L}")
    require(a_over_b <= 1, f"a_over_b: expected a <= b (a across, b along the ellipse), got {a_over_b}")
    require(max_prestretch >= 0, f"max_prestretch: expected >= 0, got {max_prestretch!r}")
    stretch = magnet_diameter / (2 * magnet_hole_radius) - 1
    require(stretch >= 0, f"magnet_diameter {magnet_diameter} mm is smaller than its hole "
                          f"(2 x {magnet_hole_radius} mm); the model bonds each magnet to its hole")
    require(stretch <= max_prestretch,
            f"magnet_diameter {magnet_diameter} mm stretches its hole of radius {magnet_hole_radius} mm "
            f"by {stretch:.1%}, more than max_prestretch = {max_prestretch:.1%}")
    if angles is None:
        key = min(Q_ARRANGEMENTS, key=lambda q: abs(q - float(Q)))
        require(abs(key - float(Q)) < 1e-9,
                f"Q: expected one of {sorted(Q_ARRANGEMENTS)} or angles=(theta_up, theta_down), got {Q!r}")
        angles = Q_ARRANGEMENTS[key]
    up, down = chain_directions(*angles)

    w = w_over_L * L
    b = (L - w) / (1 + a_over_b)
    a = a_over_b * b
    end = 2 * L - b if end_length is None else float(end_length)
    check_positive(end_length=end)
    n_rows = 2 * cells  # rows of squares
    # holes at every square corner (i L, j L); upright where i + j is even
    corners = [(i * L, j * L) for j in range(-1, n_rows) for i in (-1, 0, 1)]
    semi = [(a, b) if (round(x / L) + round(y / L)) % 2 == 0 else (b, a) for x, y in corners]
    centres = [(sx * L / 2, (r + 0.5) * L - L) for r in range(n_rows) for sx in (-1, 1)]
    gap = _ellipse_gap(L / 2, L / 2, magnet_hole_radius, [(0, 0), (L, 0), (0, L), (L, L)],
                       [(a, b), (b, a), (b, a), (a, b)])
    require(gap > 0, f"magnet_hole_radius {magnet_hole_radius} mm: the magnet hole overlaps the "
                     f"elliptical holes of its square (clearance {gap:.3g} mm)")
    y_lo, y_hi = -L - end, (n_rows - 1) * L + end
    pins = [(0.0, -L - pin_offset), (0.0, (n_rows - 1) * L + pin_offset)]
    require(pin_offset - pin_radius > a,
            f"pin (radius {pin_radius} mm at {pin_offset} mm from the last hinge) cuts the last ellipse")
    require(pin_offset + pin_radius < end,
            f"pin (radius {pin_radius} mm at {pin_offset} mm) does not fit in the end block ({end:.4g} mm)")

    with _gmsh.session("chain", {"Mesh.MeshSizeMin": lc, "Mesh.MeshSizeMax": lc}) as gmsh:
        occ = gmsh.model.occ
        strip = occ.addRectangle(-L, y_lo, 0, 2 * L, y_hi - y_lo)
        holes = []
        for (x, y), (sx, sy) in zip(corners, semi):
            e = occ.addDisk(x, y, 0, max(sx, sy), min(sx, sy))
            if sy > sx:  # gmsh wants rx >= ry: turn an upright ellipse by 90 deg
                occ.rotate([(2, e)], x, y, 0, 0, 0, 1, math.pi / 2)
            holes.append((2, e))
        body, _ = occ.cut([(2, strip)], holes)
        tools = [(2, occ.addDisk(x, y, 0, magnet_hole_radius, magnet_hole_radius)) for x, y in centres]
        tools += [(2, occ.addDisk(x, y, 0, pin_radius, pin_radius)) for x, y in pins]
        occ.fragment(body, tools)
        occ.synchronize()
        groups = {"Elastic": [], "Magnet 1": [], "Magnet 2": [], "Magnet 3": [], "Magnet 4": [], "Pins": []}
        for tag, (x, y), area in _gmsh.surfaces_by_centre(gmsh):
            if abs(area - math.pi * pin_radius**2) < 1e-6 * L**2 and abs(x) < 1e-6 * L:
                groups["Pins"].append(tag)
            elif abs(area - math.pi * magnet_hole_radius**2) < 1e-6 * L**2:
                upper = int(round((y + L) / L - 0.5)) % 2 == 1  # upper square row of its cell
                groups["Magnet " + ("12" if upper else "43")[x < 0]].append(tag)
            else:
                groups["Elastic"].append(tag)
        for name, tags in groups.items():
            _gmsh.add_group(gmsh, 2, tags, name)
        _gmsh.add_group(gmsh, 1, _gmsh.boundary_curves(gmsh, groups["Elastic"]), "elastic boundary")
        mesh = _gmsh.mesh_and_read(gmsh, msh)

    magnet_groups = ["Magnet 1", "Magnet 2", "Magnet 3", "Magnet 4"]
    mesh, split = _gmsh.split_bodies(mesh, magnet_groups + ["Pins"])
    M = units.magnetization_from_remanence(Br)
    vol = math.pi * magnet_diameter**2 * thickness / 4
    materials = {"Elastic": Elastic(E=float(E), thickness=float(thickness), density=float(density))}
    for g in magnet_groups:
        d = up if g in ("Magnet 1", "Magnet 3") else down
        for name in split[g]:
            materials[name] = Magnet(body=name, thickness=float(thickness), magnetization=M,
                                     volume=vol, direction=d, density=float(magnet_density))
    for name in split["Pins"]:
        materials[name] = Rigid(body=name, thickness=float(thickness), density=float(rigid_density))
    info = {"structure": "phase_chain", "Q": math.cos(math.radians(angles[0])) * math.cos(math.radians(angles[1])),
            "theta_up_deg": angles[0], "theta_down_deg": angles[1], "cells": cells, "L_mm": L,
            "w_mm": w, "a_mm": a, "b_mm": b, "end_length_mm": end, "prestretch": stretch,
            "magnet_diameter_mm": magnet_diameter, "thickness_mm": thickness, "E_MPa": E, "lc_mm": lc,
            "up_groups": ["Magnet 1", "Magnet 3"], "down_groups": ["Magnet 2", "Magnet 4"],
            "pins": split["Pins"]}
    return _gmsh.to_model(mesh, materials, info)
