"""Inverted triangles: the spurious minima of a spring network.

A lattice spring network stores no energy in a triangle's orientation, so a
triangle turned inside out (its signed area of the opposite sign to the rest
state's) can sit at a minimum of the spring energy -- a state no elastomer
reaches (its strain energy grows without bound as an element's area goes to
zero). Measured: a 40 x 1.7 mm strip whose end is moved 8 mm across in one
increment relaxes to 3.30 mJ with 3 inverted triangles (exact Newton,
PreconLBFGS, PreconFIRE) or 2.60 mJ with 4 (L-BFGS), where 16 increments
reach the true 0.21 mJ with none. :func:`relax` reports such an end as
status "inverted", never as converged.

A second spurious state needs no triangle inside out: the elastomer's boundary
passing through itself (:func:`boundary_crossings`, status "crossed"). Contact
between boundary nodes is a thin penalty layer (disks of 0.1 mm at the published
S4 mesh); a move of a few radii at once carries one face through another to a
lower energy. Measured on the S4 chain: a path-follower's predicted start did it (a
slot's two faces carried through each other), and 6-14 rows a leg were reported
as minima before this check (:mod:`magase.protocols.branches` now drops such a start).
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


def _rest_crossings(model):
    """The boundary-edge pairs that already cross in the rest state (a mesh drawn that way), cached."""
    got = getattr(model, "_crossing_rest", None)
    if got is None:
        got = {tuple(x) for x in _crossing_pairs(model.boundary_edges, model.positions)}
        model._crossing_rest = got
    return got


def _crossing_pairs(edges, positions):
    """(K, 2) indices into ``edges`` (E, 2) of the pairs of segments that cross properly at
    ``positions`` (each passes strictly through the other's line); edges sharing a node left out."""
    from scipy.spatial import cKDTree
    edges = np.asarray(edges, np.int64).reshape(-1, 2)
    if len(edges) < 2:
        return np.zeros((0, 2), np.int64)
    p = np.asarray(positions)[:, :2]
    a, b = p[edges[:, 0]], p[edges[:, 1]]
    # two crossing segments have midpoints closer than the longer one's length
    reach = float(np.linalg.norm(b - a, axis=1).max())
    pairs = cKDTree(0.5 * (a + b)).query_pairs(reach, output_type="ndarray")
    if not len(pairs):
        return np.zeros((0, 2), np.int64)
    e1, e2 = edges[pairs[:, 0]], edges[pairs[:, 1]]
    pairs = pairs[~(e1[:, :, None] == e2[:, None, :]).any((1, 2))]
    P, Q, R, S = a[pairs[:, 0]], b[pairs[:, 0]], a[pairs[:, 1]], b[pairs[:, 1]]

    def side(u, v, w):  # sign of w relative to the line u -> v
        return (v[:, 0] - u[:, 0]) * (w[:, 1] - u[:, 1]) - (v[:, 1] - u[:, 1]) * (w[:, 0] - u[:, 0])

    x = (side(P, Q, R) * side(P, Q, S) < 0) & (side(R, S, P) * side(R, S, Q) < 0)
    return np.sort(pairs[x], axis=1)


def boundary_crossings(model, positions, since=None):
    """(K, 2) indices into ``model.boundary_edges`` of the pairs of boundary edges that cross at
    ``positions`` but not in the rest state (nor at ``since``, other positions, where given): the
    elastomer passing through itself (or into a rigid part), whether or not a triangle turned inside out."""
    if model is None or len(getattr(model, "boundary_edges", ())) < 2 or len(positions) != len(model.positions):
        return np.zeros((0, 2), np.int64)
    pairs = _crossing_pairs(model.boundary_edges, positions)
    if not len(pairs):
        return pairs
    old = _rest_crossings(model)
    if since is not None:  # only now that something crosses: the reference's own crossings
        old = old | {tuple(x) for x in _crossing_pairs(model.boundary_edges, since)}
    return pairs[[tuple(x) not in old for x in pairs]].reshape(-1, 2) if old else pairs


def crossing_message(model, positions, pairs):
    """One line naming the first crossing pair of boundary edges (atoms, where) and how many there are."""
    e = model.boundary_edges[pairs[0]]
    at = np.asarray(positions)[e.ravel(), :2].mean(0)
    return (f"{len(pairs)} pair(s) of boundary edges cross (first: atoms {e[0, 0]}-{e[0, 1]} and "
            f"{e[1, 0]}-{e[1, 1]} near ({at[0]:.3f}, {at[1]:.3f}) mm): the elastomer passes through itself")
