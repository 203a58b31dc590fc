"""Inverted triangles: the spurious minima of a spring network.

A lattice spring network stores no energy in a triangle's orientation, so a
triangle turned inside out (its signed area of the opposite sign to the rest
state's) can sit at a minimum of the spring energy -- a state no elastomer
reaches (its strain energy grows without bound as an element's area goes to
zero). Measured: a 40 x 1.7 mm strip whose end is moved 8 mm across in one
increment relaxes to 3.30 mJ with 3 inverted triangles (exact Newton,
PreconLBFGS, PreconFIRE) or 2.60 mJ with 4 (L-BFGS), where 16 increments
reach the true 0.21 mJ with none. :func:`relax` reports such an end as
status "inverted", never as converged. A model can add the elastomer's missing
resistance where an element collapses (:class:`~magase.calculators.area_guard.AreaGuard`,
zero above half the rest area): the same one jump then reaches the 0.21 mJ bend.
"""
from __future__ import annotations

import numpy as np


def signed_areas(triangles, positions):
    """Signed area (mm^2) of each triangle (T, 3) at positions (N, >=2); > 0 counter-clockwise."""
    p = np.asarray(positions)
    a, b, c = p[triangles[:, 0]], p[triangles[:, 1]], p[triangles[:, 2]]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def elastic_triangles(model):
    """(triangles (T, 3), signed rest areas (T,)) of the model's triangles that can deform: all but those
    whose three nodes belong to one rigid body, and those of zero rest area."""
    tri = np.asarray(getattr(model, "triangles", np.zeros((0, 3))), np.int64).reshape(-1, 3)
    if not len(tri):
        return tri, np.zeros(0)
    body = np.asarray(model.body)[tri]
    rigid = (body[:, 0] >= 0) & (body[:, 0] == body[:, 1]) & (body[:, 1] == body[:, 2])
    rest = signed_areas(tri, model.positions)
    keep = ~rigid & (rest != 0)
    return tri[keep], rest[keep]


def inverted_triangles(model, positions):
    """Indices of the model's triangles whose orientation is opposite to the rest state's."""
    tri = getattr(model, "triangles", None)
    if tri is None or len(tri) == 0 or len(positions) != len(model.positions):
        return np.zeros(0, np.int64)
    rest = signed_areas(tri, model.positions)
    now = signed_areas(tri, positions)
    return np.flatnonzero((rest != 0) & (np.sign(now) == -np.sign(rest)))


def model_of(atoms):
    """The Model behind the atoms' calculator, or None."""
    return getattr(atoms.calc, "model", None)
