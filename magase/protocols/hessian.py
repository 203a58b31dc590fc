"""Sparse Hessian of the lattice springs, in the generalized coordinates of RigidBodyFilter.

For U = k (r - r0)^2 a bond's 2x2 block is 2k [u u^T + (1 - r0/r)(I - u u^T)].
The second part (geometric stiffness) is negative for a compressed bond; we
clamp it at zero (Gauss-Newton), so the matrix is positive semidefinite and
can precondition a descent method even past buckling, where the true
Hessian is indefinite. Magnetic, contact and wall terms are left out: the
quasi-Newton memory of :class:`magase.protocols.newton.SparseNewton` learns
them from the forces.

The filter's coordinates are rows of 3: (x, y, z) for free atoms and
(cx, cy, L theta) for rigid bodies; ``jacobian`` maps them to planar atom
coordinates, so H_q = J^T H_x J (plus the positive part of the rotational
term sum f.r / L^2).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..calculators.springs import Springs
from .exact import _blocks as pair_blocks


def spring_hessian(pos, bonds, k, r0, n, exact=False):
    """(2n, 2n) CSR Hessian (N/mm) of U = sum k (r - r0)^2 at planar positions ``pos``:
    Gauss-Newton (compressed bonds' negative geometric stiffness clamped to 0) or ``exact``."""
    i, j = bonds[:, 0], bonds[:, 1]
    d = pos[i] - pos[j]
    r = np.linalg.norm(d, axis=1)
    u = d / np.where(r > 0, r, 1.0)[:, None]
    c = 2.0 * k
    g = c * (1.0 - r0 / np.where(r > 0, r, np.inf))
    if not exact:
        g = np.clip(g, 0.0, None)
    # block = g I + (c - g) u u^T, entries (a, b) for a, b in {x, y}
    blk = (c - g)[:, None, None] * u[:, :, None] * u[:, None, :]
    blk[:, 0, 0] += g
    blk[:, 1, 1] += g
    rows, cols, vals = pair_blocks(i, j, blk)
    return sp.csr_matrix((vals, (rows, cols)), shape=(2 * n, 2 * n))


def jacobian(filt):
    """Sparse (2N, 3R) map from the filter's coordinates to planar atom coordinates."""
    atoms = filt.atoms
    n = len(atoms)
    nf = len(filt.free)
    rows = [2 * filt.free, 2 * filt.free + 1]
    cols = [3 * np.arange(nf), 3 * np.arange(nf) + 1]
    vals = [np.ones(nf), np.ones(nf)]
    if filt.K:
        b = filt.fix.bodies
        c, _ = filt.fix.poses(atoms)
        at = b.order
        k = b.body_of
        rel = atoms.positions[at, :2] - c[k]
        base = 3 * (nf + k)
        L = filt.L[k]
        rows += [2 * at, 2 * at + 1, 2 * at, 2 * at + 1]
        cols += [base, base + 1, base + 2, base + 2]
        vals += [np.ones(len(at)), np.ones(len(at)), -rel[:, 1] / L, rel[:, 0] / L]
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(2 * n, 3 * len(filt)))


def held_rows(filt, seed=0):
    """Boolean (3R,) mask of coordinates the constraints hold (zero force whatever the forces).

    Probed with a random force through every non-rigid constraint (FixPlanar,
    grips) and the filter's body masks; a constraint that mixes coordinates
    (an oblique line) is not detected and only weakens the preconditioner.
    """
    atoms = filt.atoms
    rng = np.random.default_rng(seed)
    probe = rng.normal(size=(len(atoms), 3)) + 1.0
    f = probe.copy()
    for con in filt.others:
        con.adjust_forces(atoms, f)
    held = np.zeros((len(filt), 3), bool)
    held[: len(filt.free)] = (f[filt.free] == 0.0)
    if filt.K:
        held[len(filt.free):] = filt.mask == 0.0
        held[len(filt.free):, :2] |= (filt.fix.tmask == 1)[:, None] & (filt.fix.tdir == 0.0)
    return held.reshape(-1)


def spring_terms(calc):
    """The Springs terms of a calculator (numba or LAMMPS wrapper)."""
    out = []
    for t in getattr(calc, "terms", []):
        t = getattr(t, "term", t)  # LAMMPS wraps terms
        if isinstance(t, Springs):
            out.append(t)
    return out


def generalized_hessian(filt, forces=None, exact=False):
    """(3R, 3R) CSR Hessian of the springs in the filter's coordinates, and the held-row mask.

    forces: (N, 3) raw forces, for the rotational term (optional).
    Held rows and columns are replaced by the identity.
    """
    atoms = filt.atoms
    n = len(atoms)
    pos = np.ascontiguousarray(atoms.positions[:, :2])
    Hx = sp.csr_matrix((2 * n, 2 * n))
    for t in spring_terms(atoms.calc):
        Hx = Hx + spring_hessian(pos, t.bonds, t.k, t.r0, n, exact)
    J = jacobian(filt)
    H = (J.T @ Hx @ J).tocsr()
    if filt.K and forces is not None:
        b = filt.fix.bodies
        c, _ = filt.fix.poses(atoms)
        rel = atoms.positions[b.order, :2] - c[b.body_of]
        fr = (forces[b.order, :2] * rel).sum(1)
        rot = np.bincount(b.body_of, weights=fr, minlength=filt.K) / filt.L**2
        idx = 3 * (len(filt.free) + np.arange(filt.K)) + 2
        H = H + sp.csr_matrix((rot if exact else np.clip(rot, 0, None), (idx, idx)), shape=H.shape)
    held = held_rows(filt)
    keep = sp.diags((~held).astype(float))
    H = (keep @ H @ keep + sp.diags(held.astype(float))).tocsr()
    return H, held


def max_stiffness(H):
    """Gershgorin bound (N/mm) on the largest eigenvalue of a symmetric matrix."""
    return float(np.abs(H).sum(axis=1).max()) if H.shape[0] else 0.0


def unstable_direction(filt, forces=None, tol=1e-8):
    """Unit direction (3R,) of negative curvature of the exact spring Hessian, or None.

    A Newton-type method stops wherever the gradient vanishes, saddles included
    (a compressed straight strip, a beam pressed by its magnets). The eigenvalues
    nearest zero (shift-invert) tell: a clearly negative one is a buckling mode.
    """
    from scipy.sparse.linalg import eigsh
    H, held = generalized_hessian(filt, forces, exact=True)
    n = H.shape[0]
    if n < 4:
        return None
    scale = float(np.abs(H.diagonal()).mean()) or 1.0
    try:
        v0 = np.linspace(1.0, 2.0, n)  # fixed start vector: ARPACK's random one would make runs differ
        vals, vecs = eigsh(H, k=min(4, n - 2), sigma=-1e-3 * scale, which="LM", tol=1e-8, v0=v0)
    except Exception:  # no convergence: no verdict
        return None
    k = int(np.argmin(vals))
    if vals[k] >= -tol * scale:
        return None
    v = vecs[:, k] * (~held)
    return v / np.linalg.norm(v)
