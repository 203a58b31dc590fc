"""Starting shapes for the S1 beam: the 180-degree fold (hairpin) with the cases side by side.

:func:`magase.deform.bend` gives a semicircle whose rigid ends point the
same way, 2 L / pi apart. The hairpin is reached from it by continuation:
hold both bodies at angles -/+ 90 deg, step their centres towards each other
along x, and relax the beam (springs only: the bodies are held) after each
step. The held bodies fix the beam's shape whatever the modulus (the springs
scale with E), so one construction serves every modulus.

The side-by-side moments: with both rest moments along +x (SCENES.md), the
left body turned by -90 deg points along -y and the right one along +y,
anti-parallel, so they attract (paper Fig. 2a).
"""
from __future__ import annotations

import numpy as np

from ..deform import bend
from .solve import relax


def body_poses(atoms):
    """(centroids (K, 2) mm, angles (K,) deg) of the rigid bodies."""
    fix = rigid_fix(atoms)
    c, th = fix.poses(atoms)
    return c, np.rad2deg(th)


def rigid_fix(atoms):
    from ..constraints import FixRigid
    return next(c for c in atoms.constraints if isinstance(c, FixRigid))


def centre_distance(atoms):
    c, _ = body_poses(atoms)
    return float(np.linalg.norm(c[1] - c[0]))


def place_bodies(atoms, centres, angles_deg):
    """Put the two bodies at ``centres`` (2, 2) mm and angles (deg), dipoles turning with them."""
    fix = rigid_fix(atoms)
    c, th = fix.poses(atoms)
    for k in range(2):
        fix.move_body(atoms, k, np.asarray(centres[k]) - c[k], np.deg2rad(angles_deg[k]) - th[k])


def set_separation(atoms, distance):
    """Move both bodies symmetrically along x to centre distance ``distance`` (mm), keeping y and angles."""
    c, th = body_poses(atoms)
    mid = 0.5 * (c[0, 0] + c[1, 0])
    new = c.copy()
    new[0, 0], new[1, 0] = mid - distance / 2, mid + distance / 2
    place_bodies(atoms, new, th)


def hairpin(atoms, distances, step=2.0, solver_kw=None, on_state=None):
    """Fold the straight beam in ``atoms`` into a hairpin and walk its bodies through ``distances``.

    atoms: straight rest configuration with a calculator (springs at least).
    distances: centre distances (mm) to visit in order; the walk starts from
        the semicircle of :func:`magase.deform.bend` and moves by at most
        ``step`` mm between relaxations. The bodies are held (dof "fixed")
        while the beam relaxes. ``on_state(atoms, distance)`` is called at
        each requested distance (for recording energies).
    Returns the relaxed positions (N, 3) at the last distance.
    """
    model = atoms.calc.model
    fix = rigid_fix(atoms)
    atoms.set_positions(bend(model, 180.0), apply_constraint=False)
    old = {k: fix._dof.get(k, "free") for k in range(2)}
    for k in range(2):
        fix.set_dof(k, "fixed")
    c, _ = body_poses(atoms)
    mid_y = 0.5 * (c[0, 1] + c[1, 1])
    place_bodies(atoms, [(c[0, 0], mid_y), (c[1, 0], mid_y)], (-90.0, 90.0))
    d = centre_distance(atoms)
    relax(atoms, **(solver_kw or {}))
    for target in distances:
        n = max(1, int(np.ceil(abs(target - d) / step)))
        for s in np.linspace(d, target, n + 1)[1:]:
            set_separation(atoms, s)
            relax(atoms, **(solver_kw or {}))
        d = target
        if on_state is not None:
            on_state(atoms, target)
    for k, v in old.items():
        fix.set_dof(k, v)
    return atoms.positions.copy()
