"""Stability as an output: the lowest eigenvalues and modes of the reduced Hessian.

After a relaxation, the few lowest eigenvalues (N/mm, in the generalized
coordinates, where every coordinate is in mm) say whether the state is a
minimum (all > 0), a saddle (one < 0) or near an instability (one -> 0: a
bifurcation or a limit point ahead). Small problems are solved densely; large
ones by shift-invert Lanczos (ARPACK) at a shift just below zero, reusing the
Newton solver's factorization when it was made at that shift, with a fixed
start vector so runs are deterministic.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import ArpackNoConvergence, LinearOperator, eigsh, splu

DENSE_MAX = 600  # coordinates up to which a dense eigensolver is cheaper and exact


def lowest_modes(H, k=4, lu=None, shift=None):
    """(eigenvalues (<= k,), vectors (m, <= k)), ascending, of the symmetric sparse H.

    lu : a factorization of H - shift I (``shift`` given with it), reused for shift-invert.
    Returns empty arrays when ARPACK does not converge (the caller says "not checked").
    """
    m = H.shape[0]
    if m == 0:
        return np.zeros(0), np.zeros((0, 0))
    if m <= DENSE_MAX:
        w, v = np.linalg.eigh(H.toarray() if sp.issparse(H) else H)
        return w[:k], v[:, :k]
    scale = float(np.abs(H.diagonal()).mean()) or 1.0
    k = min(k, m - 2)
    if lu is None or shift is None:
        shift = -1e-6 * scale
        lu = splu((H - shift * sp.identity(m, format="csc")).tocsc(), permc_spec="MMD_AT_PLUS_A")
    op = LinearOperator((m, m), matvec=lu.solve, dtype=float)
    v0 = np.linspace(1.0, 2.0, m)  # fixed start vector: ARPACK's random one would make runs differ
    try:
        w, v = eigsh(H, k=k, sigma=shift, which="LM", OPinv=op, v0=v0, tol=1e-10, maxiter=20 * m)
    except ArpackNoConvergence as err:
        w, v = err.eigenvalues, err.eigenvectors
    order = np.argsort(w)
    return w[order], v[:, order]


@dataclass
class Stability:
    """Lowest eigenvalues (N/mm) of the reduced Hessian at a state, and the lowest mode.

    verdict : "minimum", "saddle", or "unchecked: <reason>".
    mode : (N, 2) atom displacements of the lowest mode (largest entry 1 mm), or None.
    """
    verdict: str
    eigenvalues: list = field(default_factory=list)
    negative: int = 0
    mode: np.ndarray | None = None
    vector: np.ndarray | None = None

    def todict(self):
        return {"verdict": self.verdict, "eigenvalues_N_per_mm": [float(x) for x in self.eigenvalues],
                "negative": int(self.negative)}


def step_off(coords, v, step, e0=None):
    """Leave a saddle along the mode v (m,): move to the lowest energy among both signs and growing
    amplitudes (0.01 to 3 x ``step`` mm for the largest row); True if the energy fell.

    The lowest, not the first lower energy: on a flat saddle a tiny push leaves a gradient below
    fmax, and the next convergence check would stop at the same saddle again.
    """
    atoms = coords.atoms
    pos = coords.positions()
    e0 = atoms.get_potential_energy() if e0 is None else e0
    v = v / coords.fmax(v)
    best, where = e0 - 1e-12 * max(abs(e0), 1.0), None
    for s in (1.0, -1.0):
        for amp in (0.01, 0.03, 0.1, 0.3, 1.0, 3.0):
            coords.set(coords.move(pos, s * amp * step * v))
            e1 = atoms.get_potential_energy()
            if e1 < best:
                best, where = e1, s * amp
            elif where is not None and np.sign(where) == s:
                break  # past the lowest point on this side
    if where is None:
        coords.restore(pos)
        return False
    coords.set(coords.move(pos, where * step * v))
    return True


def analyse(coords, H, k=4, lu=None, shift=None, tol=1e-8, modes=None):
    """:class:`Stability` of the reduced Hessian H at the coordinates' current state.

    An eigenvalue below -tol x (mean |diagonal|) counts as negative (round-off and the
    finite-difference magnet Hessian leave noise far below that). modes: (eigenvalues,
    vectors) already computed (an iterative eigensolver's), instead of :func:`lowest_modes`.
    """
    scale = float(np.abs(H.diagonal()).mean()) or 1.0 if H.shape[0] else 1.0
    w, v = lowest_modes(H, k=k, lu=lu, shift=shift) if modes is None else modes
    if not len(w):
        return Stability("unchecked: the eigensolver did not converge")
    neg = int((w < -tol * scale).sum())
    vec = v[:, 0]
    mode = coords.field(vec)
    big = np.abs(mode).max()
    if big > 0:
        mode, vec = mode / big, vec / big
    return Stability("saddle" if neg else "minimum", list(map(float, w)), neg, mode, vec)
