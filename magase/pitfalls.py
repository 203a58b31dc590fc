"""Warnings where methods are measured to fail (issue 17, item 6; docs/stability.md).

Each check is cheap (no force evaluation) and warns through Python's
:mod:`warnings` with a :class:`~magase.errors.MagaseWarning` subclass. The
message of a given situation is always the same text (it names the solver,
the structure's slenderness or the magnet pair, never a changing distance), so
the default warnings filter shows it once per run, however many relaxations
hit it.

* :func:`warn_slender` -- FIRE / BFGS / plain L-BFGS on a slender structure.
  Slenderness: the elastic part's longest rest extent over its mean width
  2 A / P (area over half the perimeter of the elastic triangles, holes
  included). Calibrated on the S1 beam (docs/stability.md): at slenderness
  ~50 plain L-BFGS needs 2532 steps with 328 atoms and does not converge in
  5000 from 1092 atoms on, FIRE never converges; the preconditioned solvers
  converge in 200-900 steps. Warned from ``SLENDER`` = 20 up (the 40 x 1.7 mm
  strip of docs/stability.md is 23).
* :func:`warn_close_dipoles` -- point dipoles closer than the distance where
  their force error passes 20 %: for cylinders with d ~ h magnetized across
  their axis (S1, S4), ``POINT_20PCT_D`` = 1.22 d head to tail (the worst
  bearing; side by side the error is half), measured against the exact model
  (``magase run magnet-pair-accuracy``: +20.7 % at 1.2 d, +13.1 % at 1.5 d).
  Only where the model records the magnets' diameter and thickness with
  0.8 < h / d < 1.25 (the measured case); other shapes are not calibrated.
"""
from __future__ import annotations

import warnings

import numpy as np

from .errors import PointDipoleRangeWarning, SlenderStructureWarning

SLENDER = 20.0  # slenderness from which FIRE / BFGS / plain L-BFGS are warned of
SLOW_ON_SLENDER = ("fire", "fire2", "bfgs", "lbfgs")
POINT_20PCT_D = 1.22  # centre distance / d below which point dipoles' force error passes 20 % (d ~ h cylinders)


def slenderness(model):
    """Longest rest extent (mm) of the elastic part over its mean width 2 A / P (mm); 0 without triangles."""
    tri = np.asarray(getattr(model, "triangles", np.zeros((0, 3))), np.int64)
    if len(tri) == 0:
        return 0.0
    p = np.asarray(model.positions)[:, :2]
    a, b, c = p[tri[:, 0]], p[tri[:, 1]], p[tri[:, 2]]
    area = 0.5 * np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])).sum()
    edges = np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]]), axis=1)
    uniq, count = np.unique(edges, axis=0, return_counts=True)
    outer = uniq[count == 1]  # edges of one elastic triangle: the elastic part's outline, holes and interfaces
    perimeter = np.linalg.norm(p[outer[:, 0]] - p[outer[:, 1]], axis=1).sum()
    nodes = np.unique(tri)
    extent = float(np.ptp(p[nodes], axis=0).max())
    return 0.0 if perimeter == 0 else extent / (2.0 * area / perimeter)


def warn_slender(model, solver, stacklevel=3):
    """Warn (SlenderStructureWarning) if ``solver`` is one of SLOW_ON_SLENDER and the model is slender."""
    if solver not in SLOW_ON_SLENDER or model is None:
        return False
    s = slenderness(model)
    if s < SLENDER:
        return False
    warnings.warn(f"solver {solver!r} on a slender structure (slenderness {s:.0f} = length / width of the "
                  f"elastic part, warned from {SLENDER:g}): it creeps along the soft bending modes and may not "
                  "converge (on the S1 beam, slenderness 50, FIRE never and plain L-BFGS not beyond ~1000 "
                  "atoms); use solver='exact' (the default) or 'precon-lbfgs'", SlenderStructureWarning,
                  stacklevel=stacklevel)
    return True


def magnet_diameter(model):
    """Diameter (mm) of the model's magnets if they are recorded cylinders with d ~ h (the calibrated case)."""
    info = getattr(model, "info", {}) or {}
    d, h = info.get("magnet_diameter_mm"), info.get("thickness_mm")
    if d is None or h is None or not (0.8 < float(h) / float(d) < 1.25):
        return None
    return float(d)


def close_point_dipoles(model, positions, terms):
    """(atom i, atom j, distance mm, d mm) of the closest pair of point dipoles of different bodies nearer
    than POINT_20PCT_D x d, or None. terms: the calculator's terms (point dipoles: ``Dipoles`` or
    ``FiniteMagnets(model='point')``)."""
    if model is None or not any(_point_model(t) for t in terms):
        return None
    d = magnet_diameter(model)
    mags = np.asarray(model.magnets, np.int64)
    if d is None or mags.size < 2:
        return None
    p = np.asarray(positions)[mags, :2]
    r = np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1))
    body = np.asarray(model.body)[mags]
    r[(body[:, None] == body[None, :]) & (body[:, None] >= 0)] = np.inf  # one body: no relative motion
    np.fill_diagonal(r, np.inf)
    i, j = np.unravel_index(np.argmin(r), r.shape)
    if not r[i, j] < POINT_20PCT_D * d:
        return None
    i, j = sorted((int(mags[i]), int(mags[j])))
    return i, j, float(r.min()), d


def _point_model(term):
    from .calculators.dipoles import Dipoles
    return isinstance(term, Dipoles) or (getattr(term, "model", None) == "point" and hasattr(term, "pair_models")
                                         and not term.pair_models)


def warn_close_dipoles(atoms, stacklevel=3):
    """Warn (PointDipoleRangeWarning) if two point-dipole magnets of ``atoms`` are closer than the 20 % distance."""
    from .solvers.hessian import calculator_terms
    model = getattr(atoms.calc, "model", None)
    hit = close_point_dipoles(model, atoms.positions, calculator_terms(atoms.calc))
    if hit is None:
        return None
    i, j, _, d = hit
    warnings.warn(f"point dipoles at atoms {i} and {j} come closer than {POINT_20PCT_D:g} d = "
                  f"{POINT_20PCT_D * d:.3g} mm (magnet diameter d = {d:g} mm), where the point-dipole force "
                  "error passes 20 % (A1: +23.7 % at 1.1 d); use magnets='tabulated' (exact at near point cost) "
                  "or 'exact'", PointDipoleRangeWarning, stacklevel=stacklevel)
    return hit
