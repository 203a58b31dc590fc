"""Carry a deformed state from a coarse mesh to a fine mesh of the same structure (a start for Newton).

A relaxation that moves a structure far from its meshed shape (the S4 chain
settling around its pre-stretched magnets and rotating its squares) takes
Newton as many steps on a fine mesh as on a coarse one, each far dearer.
Relaxing the coarse model first and carrying its displacement over leaves the
fine relaxation a short correction (mesh continuation, as in multigrid's
prolongation):

* a fine elastic node takes the displacement of the coarse elastic triangle
  that contains its rest position, interpolated linearly (barycentric
  coordinates; a node just outside every triangle, on a curved boundary that
  the coarse mesh cuts, uses the nearest triangle's linear extension);
* a fine rigid body takes the pose (translation and rotation) of the coarse
  body of the same name.

Both models must be of the same structure in the same frame (bodies named
alike). The result is only a start: relax the fine atoms afterwards.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..errors import ParameterError


def _barycentric(p, a, b, c):
    """Barycentric coordinates (n, 3) of points p (n, 2) in triangles (a, b, c) (n, 2) each."""
    v0, v1, v2 = b - a, c - a, p - a
    d = v0[:, 0] * v1[:, 1] - v0[:, 1] * v1[:, 0]
    l1 = (v2[:, 0] * v1[:, 1] - v2[:, 1] * v1[:, 0]) / d
    l2 = (v0[:, 0] * v2[:, 1] - v0[:, 1] * v2[:, 0]) / d
    return np.stack([1.0 - l1 - l2, l1, l2], axis=1)


def interpolate_displacement(ref_coarse, disp_coarse, triangles, points, k=8):
    """Displacement (n, 2) at ``points`` (n, 2, rest frame, mm) from a coarse field.

    ref_coarse (M, 2) rest positions, disp_coarse (M, 2) displacements (mm), triangles (T, 3)
    atom indices of the coarse elastic triangles; k: candidate triangles per point (nearest
    centroids). Each point uses the candidate whose smallest barycentric coordinate is largest
    (the containing triangle, or the nearest one's linear extension).
    """
    tri = np.asarray(triangles, np.int64)
    if tri.size == 0:
        raise ParameterError("interpolate_displacement: the coarse model has no elastic triangles")
    cent = ref_coarse[tri].mean(1)
    k = min(int(k), len(tri))
    _, cand = cKDTree(cent).query(points, k=k)
    cand = cand.reshape(len(points), k)
    best = np.full(len(points), -np.inf)
    out = np.zeros((len(points), 2))
    for j in range(k):
        t = tri[cand[:, j]]
        lam = _barycentric(points, ref_coarse[t[:, 0]], ref_coarse[t[:, 1]], ref_coarse[t[:, 2]])
        score = lam.min(1)
        take = score > best
        best[take] = score[take]
        u = (lam[:, :, None] * disp_coarse[t]).sum(1)
        out[take] = u[take]
    return out


def prolong(coarse_model, coarse_atoms, fine_model, fine_atoms):
    """Set ``fine_atoms``' positions from the deformed ``coarse_atoms`` (module docstring).

    The rest frames are the models' ``positions``; bodies are matched by name. Constraints of
    the fine atoms are not applied (each body is placed rigidly from its pose). Returns the fine
    positions (N, 3).
    """
    from ..analysis import rigid_fix
    cfix, ffix = rigid_fix(coarse_atoms), rigid_fix(fine_atoms)
    missing = [n for n in ffix.names if n not in cfix.names]
    if missing:
        raise ParameterError(f"prolong: fine bodies {missing[:3]} have no coarse body of that name")
    ref_c = np.asarray(coarse_model.positions, float)
    disp_c = coarse_atoms.positions[:, :2] - ref_c
    ref_f = np.asarray(fine_model.positions, float)
    el_c = coarse_model.triangles
    el_c = el_c[(coarse_model.body[el_c] < 0).any(1)] if len(el_c) else el_c  # touching the elastomer
    pos = fine_atoms.get_positions()
    elastic = np.flatnonzero(fine_model.body < 0)
    pos[elastic, :2] = ref_f[elastic] + interpolate_displacement(ref_c, disp_c, el_c, ref_f[elastic])
    # bodies: rest-frame centroid and angle of the coarse body, applied to the fine reference shape
    c_now, th_now = cfix.poses(coarse_atoms)
    rest = coarse_atoms.copy()  # the poses at rest, as FixRigid measures them (same weights)
    rest.positions[:, :2] = ref_c
    c_rest, th_rest = cfix.poses(rest)
    fb = ffix.bodies
    for k, name in enumerate(ffix.names):
        kc = cfix.names.index(name)
        idx = fb.order[fb.starts[k]:fb.starts[k + 1]]
        c_ref = c_rest[kc]
        th = float(th_now[kc] - th_rest[kc])
        R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        pos[idx, :2] = c_now[kc] + (ref_f[idx] - c_ref) @ R.T
    fine_atoms.set_positions(pos, apply_constraint=False)  # each body placed rigidly already
    return fine_atoms.get_positions()
