"""Warnings where methods are measured to fail (issue 17, item 6; docs/stability.md).

Each check costs less than one force evaluation (the 20 % distance of a
magnet shape is computed once per process) and warns through Python's
:mod:`warnings` with a :class:`~magase.errors.MagaseWarning` subclass. The
message of a given situation is always the same text (it names the solver,
the structure's slenderness or the magnet pair, never a changing distance), so
the default warnings filter shows it once per run, however many relaxations
hit it.

* :func:`warn_slender` -- FIRE / BFGS / plain L-BFGS on a slender structure.
  Slenderness: the elastic part's longest rest extent over its mean width
  2 A / P (area over half the perimeter of the elastic triangles, holes
  included). Calibrated on the S1 beam (docs/stability.md): at slenderness
  51 plain L-BFGS needs 2532 steps with 328 atoms and does not converge in
  5000 from 1092 atoms on, FIRE never converges; the preconditioned solvers
  converge in 200-900 steps. Warned from ``SLENDER`` = 20 up (the 40 x 1.7 mm
  strip of docs/stability.md, where L-BFGS found a spurious minimum, is 25).
* :func:`warn_close_dipoles` -- point dipoles closer than the distance where
  their force error passes 20 %. That distance depends strongly on the
  cylinders' h / d (measured against the Maxwell-stress reference, worst of head
  to tail and side by side): 1.22 d for d = h (A1), 1.30 d for S4's 3.10 x 3.18 mm,
  1.91 d for h / d = 1.25, none for h / d = 0.8 (near d / h = sqrt(4/3), no
  quadrupole). So it is computed for the model's own cylinders
  (:func:`point_dipole_limit`: bisection on the reference, about a second,
  once per shape and process), where the model records the magnets' diameter
  and thickness, 0.5 <= h / d <= 2 and the moments lie in the plane; other
  shapes are not checked.
* :func:`warn_unstable_start` -- a descent solver started at a state whose
  reduced Hessian has a negative eigenvalue (one sparse eigensolve, done only
  for the descent solvers, which take hundreds of steps). In the stability map
  (docs/stability.md) precon-lbfgs, started one increment past S2's buckling,
  reached a buckled pattern other than the exact solver's (which follows the
  lowest mode) and called it converged.
"""
from __future__ import annotations

import warnings
from functools import lru_cache

import numpy as np

from .errors import PointDipoleRangeWarning, SlenderStructureWarning, UnstableStartWarning

SLENDER = 20.0  # slenderness from which FIRE / BFGS / plain L-BFGS are warned of
SLOW_ON_SLENDER = ("fire", "fire2", "bfgs", "lbfgs")
POINT_ERROR = 0.2  # the point-dipole force error (relative) warned of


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
                  "converge (on the S1 beam, slenderness 51, FIRE never and plain L-BFGS not beyond ~1000 "
                  "atoms); use solver='exact' (the default) or 'precon-lbfgs'", SlenderStructureWarning,
                  stacklevel=stacklevel)
    return True


def magnet_cylinder(model, mags=None):
    """(d, h) mm of the model's magnets (atoms ``mags``, default all) where they are recorded cylinders
    (info) in the checked range, else None."""
    shape = magnet_shape(model, mags)
    return None if shape is None or shape[0] != "cylinder" else shape[1:]


def _magnet_thickness(model):
    for m in (getattr(model, "materials", None) or {}).values():
        if getattr(m, "kind", "") == "magnet" and getattr(m, "thickness", None):
            return float(m.thickness)
    return None


def magnet_shape(model, mags=None):
    """("cylinder", d, h) or ("cuboid", a, h) (mm; a square a x a in the plane: the S2 lattices'
    ``magnet_size_mm``, h the magnets' thickness) where the model records its magnets' shape, the aspect
    is in the checked range 0.5 <= h / size <= 2 and the moments lie in the plane; else None."""
    info = getattr(model, "info", {}) or {}
    if info.get("magnet_diameter_mm") is not None and info.get("thickness_mm") is not None:
        kind, size, h = "cylinder", float(info["magnet_diameter_mm"]), float(info["thickness_mm"])
    elif info.get("magnet_size_mm") is not None and _magnet_thickness(model) is not None:
        kind, size, h = "cuboid", float(info["magnet_size_mm"]), _magnet_thickness(model)
    else:
        return None
    mu = np.asarray(model.dipole)[np.asarray(model.magnets if mags is None else mags, np.int64)]
    if mu.size and np.abs(mu[:, 2]).max() > 1e-9 * np.abs(mu).max():
        if kind == "cylinder" and np.abs(mu[:, :2]).max() <= 1e-9 * np.abs(mu).max():
            return "axial", size, h  # moments along the cylinders' axes (S3): any h / d, see axial_limit
        return None  # tilted out-of-plane moments: not calibrated
    if not (0.5 <= h / size <= 2.0):
        return None
    return kind, size, h


@lru_cache(maxsize=None)
def point_dipole_limit(d, h, error=POINT_ERROR, kind="cylinder"):
    """Centre distance (mm) below which the point-dipole force between two magnets errs by more than
    ``error`` (relative) at the worse of head to tail and side by side (moments across the axis), against
    the Maxwell-stress reference; 0 when it never does beyond 1.02 d. kind "cylinder": d x h cylinders;
    "cuboid": a = b = d square in the plane, h thick (the S2 lattices' magnets), placed along a side."""
    from scipy.optimize import brentq
    from .magnets import Cuboid, Cylinder, evaluate, pair_term
    from .magnets.reference import mst_force
    shape = Cylinder(d, h) if kind == "cylinder" else Cuboid(d, d, h)
    Mi = 1e-3  # A m^2 / mm^3 (1e6 A/m): the relative error does not depend on it

    def excess(q):
        worst = 0.0
        for u in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)):
            mom = np.array(u) * Mi * shape.volume
            f = evaluate(pair_term(shape, shape, mom, mom, "point"), [[0, 0], [q * d, 0]], [mom, mom])[1][1, 0]
            worst = max(worst, abs(f / mst_force(shape, np.array(u) * Mi, q * d, n=6, fine=0.1) - 1.0))
        return worst - error
    lo, hi = 1.02, 1.5
    if excess(lo) <= 0:
        return 0.0
    while excess(hi) > 0:
        lo, hi = hi, 2.0 * hi
    return float(brentq(excess, lo, hi, xtol=2e-3)) * d


def stack_force(d, h, n, L, m=1.0):
    """Side-by-side force (N, repulsive > 0) between two cylinders d x h (mm) magnetized along their
    (parallel, z) axes with moment m (A m^2) each, as ``n`` point sub-magnets at the centres of n equal
    slices (n = 1: the planar point dipole; :class:`~magase.calculators.stacks.StackedDipoles`), axes L mm apart."""
    from .units import MU0_4PI
    z = (np.arange(n) + 0.5) * h / n
    dz2 = (z[:, None] - z[None, :]) ** 2
    mu = m / n
    R2 = L * L + dz2
    # U = mu0/4pi mu^2 (R^2 - 3 dz^2) / R^5 per pair; F_x = -dU/dL
    return float((MU0_4PI * mu * mu * (3.0 * L / R2 ** 2.5 - 15.0 * L * dz2 / R2 ** 3.5)).sum())


@lru_cache(maxsize=None)
def axial_limit(d, h, n=1, error=POINT_ERROR):
    """Axis distance (mm) below which ``n`` point sub-magnets per magnet (:func:`stack_force`) err by more
    than ``error`` in the side-by-side force of two d x h cylinders magnetized along their axes, against the
    Maxwell-stress reference; 0 when they never do beyond 1.02 d. S3's d 2.5 x h 15 mm magnets: one point
    dipole each (n = 1) errs by +300 % at their rest spacing of 4 d and still +45 % at 10 d; five
    sub-magnets by +1.6 % at 4 d and +15 % at 2 d (docs/stability.md)."""
    from scipy.optimize import brentq
    from .magnets import Cylinder
    from .magnets.reference import mst_force
    shape = Cylinder(d, h)
    Mi = 1e-3  # A m^2 / mm^3: the relative error does not depend on it

    def excess(q):
        ref = mst_force(shape, np.array([0.0, 0.0, Mi]), q * d, n=6, fine=0.1)
        return abs(stack_force(d, h, int(n), q * d, Mi * shape.volume) / ref - 1.0) - error
    lo, hi = 1.02, 1.5
    if excess(lo) <= 0:
        return 0.0
    while excess(hi) > 0:
        lo, hi = hi, 2.0 * hi
        if hi > 1e3:
            return float("inf")
    return float(brentq(excess, lo, hi, xtol=2e-3)) * d


def _sub_magnets(terms):
    """Point sub-magnets per magnet of the calculator's point-dipole term (1, or a stack's count)."""
    from .calculators.stacks import StackedDipoles
    for t in terms:
        if isinstance(t, StackedDipoles):
            return len(t.heights)
    return 1


def close_point_dipoles(model, positions, terms):
    """(atom i, atom j, distance mm, limit mm) of the closest pair of point dipoles of different bodies nearer
    than :func:`point_dipole_limit` of the model's cylinders, or None. terms: the calculator's terms
    (point dipoles: ``Dipoles`` or ``FiniteMagnets(model='point')``)."""
    if model is None or not any(_point_model(t) for t in terms):
        return None
    info = getattr(model, "info", None) or {}
    if not (info.get("magnet_diameter_mm") or info.get("magnet_size_mm")):
        return None
    mags = np.asarray(model.magnets, np.int64)
    shape = magnet_shape(model, mags)
    if shape is None or mags.size < 2:
        return None
    kind, size, h = shape
    p = np.asarray(positions)[mags, :2]
    r = np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1))
    body = np.asarray(model.body)[mags]
    r[(body[:, None] == body[None, :]) & (body[:, None] >= 0)] = np.inf  # one body: no relative motion
    np.fill_diagonal(r, np.inf)
    i, j = np.unravel_index(np.argmin(r), r.shape)
    if kind == "axial":
        limit = axial_limit(size, h, _sub_magnets(terms))
    elif r[i, j] > 4.0 * size:  # far beyond any measured limit (1.9 d at h / d = 1.25): skip the bisection
        return None
    else:
        limit = point_dipole_limit(size, h, kind=kind)
    if not r[i, j] < limit:
        return None
    i, j = sorted((int(mags[i]), int(mags[j])))
    return i, j, float(r.min()), limit


def _point_model(term):
    from .calculators.dipoles import Dipoles
    from .calculators.stacks import StackedDipoles
    return isinstance(term, (Dipoles, StackedDipoles)) or (getattr(term, "model", None) == "point" and hasattr(term, "pair_models")
                                         and not term.pair_models)


def warn_close_dipoles(atoms, stacklevel=3):
    """Warn (PointDipoleRangeWarning) if two point-dipole magnets of ``atoms`` are closer than the 20 % distance."""
    from .solvers.hessian import calculator_terms
    model = getattr(atoms.calc, "model", None)
    hit = close_point_dipoles(model, atoms.positions, calculator_terms(atoms.calc))
    if hit is None:
        return None
    i, j, _, limit = hit
    kind, d, h = magnet_shape(model)
    if kind == "axial":
        n = _sub_magnets(calculator_terms(atoms.calc))
        warnings.warn(f"point dipoles ({n} per magnet) at atoms {i} and {j} come closer than {limit:.3g} mm = "
                      f"{limit / d:.2f} d (cylinders {d:g} x {h:g} mm magnetized along their axes), where their "
                      f"side-by-side force errs by more than {100 * POINT_ERROR:g} %; use more sub-magnets "
                      "(stack) or a finite model (magnets='tabulated' or 'exact')", PointDipoleRangeWarning,
                      stacklevel=stacklevel)
        return hit
    what = f"cylinders {d:g} x {h:g} mm" if kind == "cylinder" else f"cuboids {d:g} x {d:g} x {h:g} mm"
    warnings.warn(f"point dipoles at atoms {i} and {j} come closer than {limit:.3g} mm = {limit / d:.2f} "
                  f"{'d' if kind == 'cylinder' else 'a'} ({what}), where the point-dipole force error passes "
                  f"{100 * POINT_ERROR:g} %; use magnets='tabulated' (exact at near point cost) or 'exact'",
                  PointDipoleRangeWarning, stacklevel=stacklevel)
    return hit


def warn_unstable_start(atoms, coords, solver, stacklevel=4):
    """Warn :class:`UnstableStartWarning` if ``atoms`` is where the energy curves downward (the reduced
    Hessian's lowest eigenvalue negative) before descent solver ``solver`` starts. Terms without a
    Hessian are not checked (the probe costs tens of force evaluations)."""
    from .solvers.hessian import HessianAssembler, missing_hessians
    from .solvers.stability import analyse
    if missing_hessians(atoms.calc) or coords.m == 0 or coords.m > 200_000:  # big: one LU costs minutes
        return None
    stab = analyse(coords, HessianAssembler(coords, atoms.calc).reduced(), k=1)
    if stab.verdict == "saddle":
        warnings.warn(f"solver {solver!r} starts where the energy curves downward (a negative eigenvalue of "
                      "the Hessian: past a bifurcation or a limit point): a descent solver lands on whichever "
                      "branch its first steps take, not necessarily the path's; use solver='exact', which "
                      "follows the lowest mode, or smaller load increments", UnstableStartWarning,
                      stacklevel=stacklevel)
    return stab
