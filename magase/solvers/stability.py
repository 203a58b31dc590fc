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
    method : how the eigenvalues were found: "hessian" (closed form) or "finite-difference probe: <why>".
    """
    verdict: str
    eigenvalues: list = field(default_factory=list)
    negative: int = 0
    mode: np.ndarray | None = None
    vector: np.ndarray | None = None
    method: str = "hessian"

    def todict(self):
        return {"verdict": self.verdict, "eigenvalues_N_per_mm": [float(x) for x in self.eigenvalues],
                "negative": int(self.negative), "method": self.method}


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


def probe(coords, precon, reason, tol=1e-6, maxiter=80, eps=1e-5):
    """:class:`Stability` from the lowest eigenvalue of the Hessian seen through the forces alone, for
    states whose terms declare no Hessian (``reason`` names them): LOBPCG on central differences of
    the generalized forces (H v ~ -(g(x + e v) - g(x - e v)) / 2e, e = ``eps`` mm on the largest
    row), preconditioned by ``precon`` (the spring Hessian, m x m), from a seeded start.

    Two force evaluations per product, tens of products: far cheaper than the relaxation it
    checks. An eigenvalue below -tol x (mean |diagonal of precon|) counts as negative (the
    differences' noise is far below). Warns :class:`~magase.errors.UncheckedSaddleWarning` on a saddle.
    """
    import warnings
    from scipy.sparse.linalg import lobpcg
    from ..errors import UncheckedSaddleWarning
    m = coords.m
    if m == 0:
        return Stability(f"unchecked: {reason} (no free coordinates)")
    pos = coords.positions()
    scale = float(np.abs(precon.diagonal()).mean()) or 1.0

    def hv(v):
        v = np.asarray(v).reshape(m, -1)
        out = np.empty_like(v)
        for c in range(v.shape[1]):
            n = coords.fmax(v[:, c]) or 1.0
            g = []
            for s in (1.0, -1.0):
                coords.set(coords.move(pos, s * eps / n * v[:, c]))
                g.append(coords.forces())
            out[:, c] = -(g[0] - g[1]) / (2 * eps / n)
        coords.restore(pos)
        return out
    lu = splu((precon + 1e-6 * scale * sp.identity(m, format="csc")).tocsc(), permc_spec="MMD_AT_PLUS_A")
    X = np.random.default_rng(0).standard_normal((m, 1))
    w, v = lobpcg(LinearOperator((m, m), matvec=hv, matmat=hv, dtype=float), X,
                  M=LinearOperator((m, m), matvec=lu.solve, dtype=float), largest=False, tol=1e-6,
                  maxiter=maxiter)
    coords.restore(pos)
    neg = int(w[0] < -tol * scale)
    vec = v[:, 0]
    mode = coords.field(vec)
    big = np.abs(mode).max()
    if big > 0:
        mode, vec = mode / big, vec / big
    if neg:
        warnings.warn(f"a state at zero force is a saddle (a finite-difference probe of the lowest eigenvalue: "
                      f"{reason}, so the closed-form check cannot run): a symmetric bifurcation or a limit point "
                      "passed; reported as status 'saddle', not converged", UncheckedSaddleWarning, stacklevel=4)
    return Stability("saddle" if neg else "minimum", [float(w[0])], neg, mode, vec,
                     method=f"finite-difference probe: {reason}")


def state_stability(atoms, modes=4, coords=None):
    """:class:`Stability` of ``atoms`` at its current state: the closed-form reduced Hessian's lowest
    ``modes`` eigenvalues, or :func:`probe` (the forces alone) where a term declares no Hessian."""
    from .coordinates import Coordinates
    from .hessian import HessianAssembler, missing_hessians, preconditioner
    co = Coordinates(atoms) if coords is None else coords
    missing = missing_hessians(atoms.calc)
    if missing:  # the forces alone still show a saddle
        return probe(co, preconditioner(co, atoms.calc), f"term(s) {missing} declare no Hessian")
    return analyse(co, HessianAssembler(co, atoms.calc).reduced(), k=modes)


def dynamic_equilibrium_check(atoms, who="md-dynamic"):
    """:class:`Stability` (one mode) at the end of an MD increment that reached zero force: damped MD at
    T = 0 keeps a symmetric state symmetric, so it passes a symmetric bifurcation unseen; on a saddle
    this warns :class:`~magase.errors.UncheckedSaddleWarning` (the caller reports the increment as a saddle)."""
    import warnings
    from ..errors import UncheckedSaddleWarning
    stab = state_stability(atoms, modes=1)
    if stab.verdict == "saddle" and stab.method == "hessian":  # the probe has warned already
        warnings.warn(f"{who}: the MD increment ended at zero force on a saddle (a symmetric bifurcation or a "
                      "limit point passed: MD at T = 0 cannot leave it); reported as status 'saddle', not "
                      "converged; use a quasi-static solver (exact) with branch following, or perturb the state",
                      UncheckedSaddleWarning, stacklevel=3)
    return stab
