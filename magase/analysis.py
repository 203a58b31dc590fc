"""Observables of a configuration: magnet angles, energies by term, gaps, stress-strain, order parameter Q.

Pure functions of ``ase.Atoms`` built by :meth:`magase.model.Model.to_atoms`
(arrays ``body``, ``dipole``; the FixRigid constraint) and of recorded
numbers. Units: mm, N, mJ, MPa, degrees.
"""
from __future__ import annotations

import csv
import io

import numpy as np

from .constraints import FixRigid


def rigid_fix(atoms):
    """The FixRigid constraint of ``atoms`` (None if it has no rigid bodies)."""
    return next((c for c in atoms.constraints if isinstance(c, FixRigid)), None)


def magnet_angles(atoms):
    """In-plane direction (deg, in (-180, 180]) of every magnet's moment, in atom order of the magnets."""
    mu = np.asarray(atoms.arrays["dipole"])
    sel = np.flatnonzero(np.abs(mu).sum(1) > 0)
    return np.degrees(np.arctan2(mu[sel, 1], mu[sel, 0]))


def body_rotations(atoms):
    """Rotation (deg) of every rigid body from its reference (rest) orientation, wrapped to (-180, 180]."""
    fix = rigid_fix(atoms)
    if fix is None:
        return np.zeros(0)
    _, th = fix.poses(atoms)
    return np.degrees(np.angle(np.exp(1j * th)))


def body_centroids(atoms):
    """(K, 2) mm centroids of the rigid bodies."""
    fix = rigid_fix(atoms)
    return np.zeros((0, 2)) if fix is None else fix.poses(atoms)[0]


def body_gap(atoms, a, b):
    """Smallest distance (mm) between the atoms of bodies ``a`` and ``b`` (names or indices)."""
    from scipy.spatial import cKDTree
    fix = rigid_fix(atoms)
    ia, ib = fix.index_of(a), fix.index_of(b)
    body = np.asarray(atoms.arrays["body"])
    pa = atoms.positions[body == ia, :2]
    pb = atoms.positions[body == ib, :2]
    return float(cKDTree(pb).query(pa)[0].min())


def energies_by_term(atoms):
    """{term name: energy (mJ)} of the attached calculator."""
    atoms.get_potential_energy()
    return dict(atoms.calc.results.get("term_energies", {}))


def nominal_stress(force_N, width_mm, thickness_mm):
    """Nominal stress (MPa) = force / (width x thickness)."""
    return np.asarray(force_N, float) / (float(width_mm) * float(thickness_mm))


def engineering_strain(length_mm, length0_mm):
    """(L - L0) / L0."""
    return (np.asarray(length_mm, float) - float(length0_mm)) / float(length0_mm)


def secant_stiffness(displacement_mm, force_N):
    """Least-squares slope (N/mm) of force against displacement through the origin."""
    u = np.asarray(displacement_mm, float)
    f = np.asarray(force_N, float)
    return float((u * f).sum() / (u * u).sum())


def order_parameter(theta_up_deg, theta_down_deg):
    """Q = mean of cos(theta_up) cos(theta_down) over unit cells (S4; Q = 1 all aligned)."""
    up = np.radians(np.asarray(theta_up_deg, float))
    down = np.radians(np.asarray(theta_down_deg, float))
    return float(np.mean(np.cos(up) * np.cos(down)))


def rows_to_csv(rows):
    """CSV text of a list of dict rows (columns: union of keys, first-seen order)."""
    keys = []
    for r in rows:
        for k in r:
            if k not in keys:
                keys.append(k)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: repr(v) if isinstance(v, float) else v for k, v in r.items()})
    return buf.getvalue()


def read_csv(path):
    """Columns of an observables CSV: {name: array (float where possible)}."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    out = {}
    for k in (rows[0].keys() if rows else []):
        vals = [r[k] for r in rows]
        try:
            out[k] = np.array([float(v) if v != "" else np.nan for v in vals])
        except ValueError:
            out[k] = np.array(vals, dtype=object)
    return out
