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

The authors' arrangements (``arrangement="published"``, :data:`PUBLISHED_ARRANGEMENTS`)
differ from these: they are the moments of
``published-inputs/python-examples/phase_transforming_chain.py``
(``m_dip_per_block[1..4]``), whose blocks are the mesh's element blocks of a
unit cell in the order of ``meta-chain-w13-r17-lc02.msh``: upper-left,
lower-left, lower-right, upper-right square (``Magnet 2, 3, 4, 1``; checked
against the mesh by tests/test_s4_chain.py). Their theta_up / theta_down are the
angles from +y of the magnets in the upper / lower *row* of squares of a
cell, Q = cos(theta_up) cos(theta_down) (:func:`arrangement_Q`):

=====  ==================================================================
Q      moments (angle from +x, deg): UR, UL, LL, LR
=====  ==================================================================
 1      90, 90, 90, 90 (all along +y)
 0.5    45, 135, 45, 135
 0      no moments at all (magnets of zero moment)
-0.5    45, 135, 225, 315 (each along the diagonal away from the cell centre)
-1      90, 90, 270, 270 (upper row +y, lower row -y)
=====  ==================================================================

:func:`prestretch` enlarges the magnets to their true diameter, stretching
the elastomer around them (the published deck does it with a soft potential).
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


# group -> in-plane angle (deg from +x) of its moment, or None for no moment (published Q = 0);
# source: published-inputs/python-examples/phase_transforming_chain.py, blocks 1..4 = Magnet 2, 3, 4, 1
PUBLISHED_ARRANGEMENTS = {
    1.0: {"Magnet 1": 90.0, "Magnet 2": 90.0, "Magnet 3": 90.0, "Magnet 4": 90.0},
    0.5: {"Magnet 1": 45.0, "Magnet 2": 135.0, "Magnet 3": 45.0, "Magnet 4": 135.0},
    0.0: {"Magnet 1": None, "Magnet 2": None, "Magnet 3": None, "Magnet 4": None},
    -0.5: {"Magnet 1": 45.0, "Magnet 2": 135.0, "Magnet 3": 225.0, "Magnet 4": 315.0},
    -1.0: {"Magnet 1": 90.0, "Magnet 2": 90.0, "Magnet 3": 270.0, "Magnet 4": 270.0},
}
ROWS = {"upper": ("Magnet 1", "Magnet 2"), "lower": ("Magnet 3", "Magnet 4")}


def arrangement_Q(angles):
    """Q = cos(theta_up) cos(theta_down) of a per-group arrangement (deg from +x, None = no moment),
    theta measured from +y, one angle per row (ValueError if a row's two cosines differ)."""
    cos = {}
    for row, groups in ROWS.items():
        c = [0.0 if angles[g] is None else math.cos(math.radians(angles[g] - 90.0)) for g in groups]
        if abs(c[0] - c[1]) > 1e-9:
            raise ValueError(f"the {row} row's magnets have different cos(theta): {c}")
        cos[row] = c[0]
    return cos["upper"] * cos["lower"]


def published_arrangement(Q):
    """The authors' arrangement for Q (one of 1, 0.5, 0, -0.5, -1), as {group: angle or None}."""
    key = _q_key(Q, PUBLISHED_ARRANGEMENTS, "arrangement='published'")
    return dict(PUBLISHED_ARRANGEMENTS[key])


def _q_key(Q, table, what):
    try:
        q = float(Q)
    except (TypeError, ValueError):
        q = math.nan
    key = min(table, key=lambda k: abs(k - q)) if math.isfinite(q) else None
    require(key is not None and abs(key - q) < 1e-9,
            f"Q: expected one of {sorted(table)} ({what}), got {Q!r}")
    return key


def prestretch(model, diameter=None):
    """A copy of the chain ``model`` whose magnets are enlarged to ``diameter`` (mm; default the
    model's ``magnet_diameter_mm``): every magnet body's nodes move radially away from its
    centre (its magnet site) by diameter / hole diameter, rest lengths unchanged, so the bonds from the hole's
    rim into the elastomer are stretched. Relaxing the result is the pre-stretch."""
    info = model.info
    d = float(info["magnet_diameter_mm"] if diameter is None else diameter)
    hole = 2.0 * float(info["magnet_hole_radius_mm"])
    check_positive(diameter=d)
    require(d >= hole, f"prestretch: diameter {d} mm is smaller than the hole ({hole} mm)")
    new = model.copy()
    s = d / hole
    groups = info["up_groups"] + info["down_groups"]
    for k, name in enumerate(model.body_names):
        if name.split("#")[0] not in groups:
            continue
        idx = np.flatnonzero(model.body == k)
        site = idx[model.mesh_node[idx] < 0]  # the magnet site, at the hole's centre
        w = model.masses[idx]
        c = model.positions[site[0]] if len(site) else (w[:, None] * model.positions[idx]).sum(0) / w.sum()
        new.positions[idx] = c + s * (model.positions[idx] - c)
    new.info = dict(info, prestretched_diameter_mm=d, prestretch_scale=s)
    return new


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
                lc=0.2, msh=None, arrangement="builder"):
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
    arrangement: "builder" (Q_ARRANGEMENTS or ``angles``) or "published" (the authors'
        moments for Q, :data:`PUBLISHED_ARRANGEMENTS`; ``angles`` must then be None).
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
    require(arrangement in ("builder", "published"),
            f"arrangement: expected 'builder' or 'published', got {arrangement!r}")
    per_group = None
    if arrangement == "published":
        require(angles is None, "angles: give either angles or arrangement='published', not both")
        per_group = published_arrangement(Q)
        q_value = arrangement_Q(per_group)
    elif angles is None:
        angles = Q_ARRANGEMENTS[_q_key(Q, Q_ARRANGEMENTS, "or angles=(theta_up, theta_down)")]
    if per_group is None:
        up, down = chain_directions(*angles)
        q_value = math.cos(math.radians(angles[0])) * math.cos(math.radians(angles[1]))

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
        if per_group is None:
            d, Mg = (up if g in ("Magnet 1", "Magnet 3") else down), M
        else:
            t = per_group[g]
            d = (0.0, 1.0, 0.0) if t is None else (math.cos(math.radians(t)), math.sin(math.radians(t)), 0.0)
            Mg = 0.0 if t is None else M
        for name in split[g]:
            materials[name] = Magnet(body=name, thickness=float(thickness), magnetization=Mg,
                                     volume=vol, direction=d, density=float(magnet_density))
    for name in split["Pins"]:
        materials[name] = Rigid(body=name, thickness=float(thickness), density=float(rigid_density))
    info = {"structure": "phase_chain", "Q": q_value, "arrangement": arrangement,
            "moment_angles_deg": per_group if per_group is not None else None,
            "theta_up_deg": None if angles is None else angles[0],
            "theta_down_deg": None if angles is None else angles[1], "cells": cells, "L_mm": L,
            "w_mm": w, "a_mm": a, "b_mm": b, "end_length_mm": end, "prestretch": stretch,
            "magnet_diameter_mm": magnet_diameter, "magnet_hole_radius_mm": magnet_hole_radius,
            "thickness_mm": thickness, "E_MPa": E, "lc_mm": lc,
            "up_groups": ["Magnet 1", "Magnet 3"], "down_groups": ["Magnet 2", "Magnet 4"],
            "pins": split["Pins"]}
    return _gmsh.to_model(mesh, materials, info)
