"""The exact Newton iteration with iterative linear algebra: for models too big to factorize.

:class:`IterativeNewton` is :class:`~magase.solvers.exact.ExactNewton` (same
Hessian, line search, statuses, escapes and convergence test on fmax) with
the sparse LU replaced by:

* **the step**: truncated conjugate gradients (Nocedal & Wright, Alg. 7.1) on
  (H + lam I) p = -g, preconditioned by one V-cycle of pyamg's smoothed
  aggregation built on the spring Hessian's positive semidefinite part
  (:func:`~magase.solvers.hessian.preconditioner`, shifted to be definite).
  H is indefinite away from minima: at the first direction of non-positive
  curvature CG stops and returns its last iterate (a descent direction), or
  the preconditioned steepest descent at the first iteration. It never
  solves *for* a saddle; the line search only accepts lower energies. CG
  stops at a relative residual min(0.5, sqrt(|g| / |g_0|)) (superlinear
  Newton) or after ``cg_maxiter``: an inexact step is only a step, the fmax
  test decides convergence;
* **the certificate**: without a factorization there is no inertia. At fmax
  below tolerance the lowest ``modes`` (default 1) eigenvalues of H are
  computed by LOBPCG with the same AMG preconditioner from a fixed (seeded)
  start block, to a residual of ``eig_tol`` x (mean |diagonal| of H). The
  state is a minimum when the lowest Ritz value is above -1e-8 x that scale
  (the tolerance of :func:`~magase.solvers.stability.analyse`); a negative
  one is a saddle (stepped off along its mode, as ExactNewton does). A Ritz
  value is never below the lowest eigenvalue, so a negative one proves a
  saddle; a positive one certifies only the eigenvalue LOBPCG converged to
  (one lies within the residual of it), not an inertia count -- a block
  iteration from one start can in principle miss a lower, nearly orthogonal
  mode. If LOBPCG does not reach its tolerance the status is "uncertified",
  never "minimum". Stability then lists ``modes`` eigenvalues, not 4.

Memory is O(nnz(H)): no fill-in, which is what lets it reach 1e6 nodes.
"""
from __future__ import annotations

import contextlib

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import lobpcg

from ..errors import ParameterError
from .exact import ExactNewton
from .hessian import preconditioner

EIG_SCALE_TOL = 1e-8  # relative (x mean |diagonal|) negative-eigenvalue tolerance, as stability.analyse
def one_blas_thread():
    """Context: BLAS on one thread (threadpoolctl, when installed). CG, pyamg and LOBPCG make many
    small level-1/2 BLAS calls; on a loaded 2-core machine OpenBLAS's threads made each AMG V-cycle
    7x slower (74 against 10 ms at 1e4 nodes) and a test 12x slower."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - depends on the install
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


REBUILD_CG = 20  # CG iterations per step below which a kept AMG hierarchy is good enough
FORCING = 1e-2  # largest relative CG residual of a Newton step (CG is cheap next to a Hessian and its AMG setup)


def have_pyamg():
    """True when pyamg (the optional extra ``magase[scale]``) is importable."""
    try:
        import pyamg  # noqa: F401
    except ImportError:
        return False
    return True


def rigid_modes(coords, pos):
    """(m, 3): the plane's rigid motions (x, y translation, rotation about the origin) in the reduced
    coordinates, projected column by column (T^T u / |T_j|^2): the near-null space that smoothed
    aggregation needs for elasticity (with the default constant vector CG takes ~10x more steps)."""
    T = coords.tangent(pos)
    x = pos[:, :2]
    u = np.zeros((2 * len(x), 3))
    u[0::2, 0] = 1.0
    u[1::2, 1] = 1.0
    u[0::2, 2], u[1::2, 2] = -x[:, 1], x[:, 0]
    norm2 = np.asarray(T.multiply(T).sum(axis=0)).ravel()
    return (T.T @ u) / np.where(norm2 > 0, norm2, 1.0)[:, None]


def amg_preconditioner(P, B=None):
    """One smoothed-aggregation V-cycle approximating P^-1 (P symmetric positive definite), a LinearOperator;
    B: (m, k) near-null space (:func:`rigid_modes`)."""
    try:
        import pyamg
    except ImportError as err:  # pragma: no cover - depends on the install
        raise ParameterError("linear='iterative' needs pyamg: pip install 'magase[scale]' (or pip install pyamg)") \
            from err
    # pyamg estimates spectral radii from numpy's global, unseeded random generator (two identical
    # runs differed at 1e-13 mm): seed it for the setup, then give the caller's state back.
    # (Its Gershgorin weighting, which needs no estimate, took 3x longer to set up.)
    state = np.random.get_state()
    np.random.seed(0)
    try:
        ml = pyamg.smoothed_aggregation_solver(sp.csr_matrix(P), B=B, symmetry="symmetric", max_coarse=500,
                                               coarse_solver="splu")  # P is definite: no dense pinv (SVD)
    finally:
        np.random.set_state(state)
    return ml.aspreconditioner(cycle="V")


def truncated_cg(A, g, M, rtol, maxiter):
    """(p, iterations, negative curvature met) for A p = -g by preconditioned CG, stopped at the first
    direction of non-positive curvature (the last iterate, or -M g at the first iteration)."""
    p = np.zeros_like(g)
    r = g.copy()  # residual A p + g
    z = M @ r
    d = -z
    rz = r @ z
    stop = rtol * np.linalg.norm(g)
    for it in range(1, maxiter + 1):
        Ad = A @ d
        curv = d @ Ad
        if not curv > 0:
            return (d if it == 1 else p), it, True
        alpha = rz / curv
        p += alpha * d
        r += alpha * Ad
        if np.linalg.norm(r) <= stop:
            return p, it, False
        z = M @ r
        rz_new = r @ z
        d = -z + (rz_new / rz) * d
        rz = rz_new
    return p, maxiter, False


def lowest_eigs(H, M, k, tol, maxiter, seed=0):
    """(eigenvalues (k,), vectors (m, k), largest residual norm) of the lowest k of H by LOBPCG."""
    m = H.shape[0]
    k = max(1, min(k, m // 5))
    X = np.random.default_rng(seed).standard_normal((m, k))
    w, v = lobpcg(H, X, M=M, tol=tol, maxiter=maxiter, largest=False)
    order = np.argsort(w)
    w, v = w[order], v[:, order]
    res = float(np.linalg.norm(H @ v - v * w, axis=0).max())
    return w, v, res


class IterativeNewton(ExactNewton):
    """ExactNewton with truncated CG steps and a LOBPCG certificate (module docstring).

    cg_maxiter : CG iterations per Newton step. modes : eigenvalues computed at convergence (LOBPCG's
        block: at 1e5 nodes 1 took 5 s, 2 took 13 s, 4 took 37 s).
    eig_tol : LOBPCG residual tolerance relative to the mean |diagonal| of H (N/mm).
    """

    linear = "iterative"

    def __init__(self, atoms, cg_maxiter=500, modes=1, eig_tol=1e-6, eig_maxiter=400, **kw):
        super().__init__(atoms, **kw)
        self.cg_maxiter, self.modes = int(cg_maxiter), int(modes)
        self.eig_tol, self.eig_maxiter = float(eig_tol), int(eig_maxiter)
        self.cg_iterations = 0
        self.eig = None  # (eigenvalues, vectors, residual) at the last certificate
        self._g0 = None
        self._M = None
        self.amg_builds = 0
        self._last_cg = self._fresh_cg = 0

    def _prepare(self, H, scale, converged, lam_rel):
        with one_blas_thread():
            out = self._prepare_amg(H, scale, converged, lam_rel)
        self.lam_memory = self.lam  # (no Gauss-Newton form here: the shift is the one taken)
        return out

    def _definite(self, H, scale):
        with one_blas_thread():
            return self._certify(scale)

    def _direction(self, H, g):
        with one_blas_thread():
            return self._cg_step(g)

    def _prepare_amg(self, H, scale, converged, lam_rel):
        self.H, self.lu = H.tocsr(), None
        self.lam = 0.0 if converged else lam_rel * scale
        # the spring Hessian changes little from step to step: keep its AMG hierarchy (the costliest
        # part of a step) until CG needs more than REBUILD_CG iterations and twice as many as it did
        # just after the last build
        if self._M is not None and self._last_cg <= max(REBUILD_CG, 2 * self._fresh_cg):
            return lam_rel
        self._fresh_cg = -1  # not measured yet
        self.amg_builds += 1
        P = preconditioner(self.coords, self.atoms.calc)
        d = P.diagonal()
        pscale = float(d.mean()) if d.size and d.mean() > 0 else scale
        shifted = P + sp.identity(P.shape[0], format="csr") * (self.lam + 1e-6 * pscale)
        self._M = amg_preconditioner(shifted, rigid_modes(self.coords, self.coords.positions()))
        return lam_rel

    def _certify(self, scale):
        self.eig = lowest_eigs(self.H, self._M, self.modes, self.eig_tol * scale, self.eig_maxiter)
        w, _, res = self.eig
        if not res <= self.eig_tol * scale:
            self.message = (f"fmax below tolerance, but LOBPCG reached a residual of {res:.3g} N/mm (tolerance "
                            f"{self.eig_tol * scale:.3g}) in {self.eig_maxiter} iterations: the lowest "
                            f"eigenvalue ({w[0]:.3g} N/mm) is not certified")
            return None
        return bool(w[0] >= -EIG_SCALE_TOL * scale)

    def _cg_step(self, g):
        gn = float(np.linalg.norm(g))
        if self._g0 is None:
            self._g0 = gn
        rtol = min(FORCING, np.sqrt(gn / self._g0)) if self._g0 > 0 else FORCING
        A = self.H
        if self.lam:
            A = self.H + sp.identity(self.H.shape[0], format="csr") * self.lam
        p, it, _ = truncated_cg(A, g, self._M, rtol, self.cg_maxiter)
        self.cg_iterations += it
        self._last_cg = it
        if self._fresh_cg < 0:
            self._fresh_cg = it
        return p

    def _lowest(self, H):
        if self.eig is None:
            self.eig = lowest_eigs(self.H, self._M, self.modes, self.eig_tol * float(np.abs(H.diagonal()).mean()),
                                   self.eig_maxiter)
        w, v, _ = self.eig
        return w[:1], v[:, :1]
