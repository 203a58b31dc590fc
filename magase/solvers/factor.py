"""The shifted symmetric factorization behind the exact Newton step: H + lam I = P^T L D L^T P.

Newton needs two things from one factorization: the step (a solve) and the
inertia of H + lam I (Sylvester: the number of negative pivots of an LDL^T
without pivoting), which certifies a minimum and drives the Levenberg shift.

* ``"cholmod"`` (scikit-sparse, ``pip install ".[fast]"``, needs SuiteSparse:
  ``apt-get install libsuitesparse-dev``): CHOLMOD's simplicial LDL^T with an
  AMD ordering. The symbolic analysis (ordering, elimination tree) depends only
  on the sparsity pattern, which changes only where a contact switches: the
  analyses of the last four patterns are kept and reused (contacts switching on
  and off make a run alternate between a few). On the S4 chain at the
  published mesh (61,541 coordinates) one factorization takes 0.05 s CPU
  against SuperLU's 0.41 s (benchmarks/bench_factor.py).
* ``"superlu"`` (scipy, always there): SuperLU in symmetric mode with diagonal
  pivots only (``diag_pivot_thresh=0``), the same factorization, so the signs of
  U's diagonal are the pivots' and count the negative eigenvalues.

``MAGASE_FACTOR`` (environment) or :func:`set_backend` chooses; :func:`backend` says which runs.
Both refuse an exactly singular matrix (a zero pivot): :func:`factor` returns
(None, -1) then, as before.
"""
from __future__ import annotations

import os

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

try:  # optional: a well-kept wrapper of SuiteSparse's CHOLMOD
    from sksparse.cholmod import CholmodError, analyze as _cholmod_analyze
except ImportError:  # pragma: no cover - depends on the installation
    _cholmod_analyze = None

BACKENDS = ("auto", "cholmod", "superlu")
# MAGASE_FACTOR=superlu runs as a machine without scikit-sparse would (CI's); "auto" by default
_backend = os.environ.get("MAGASE_FACTOR", "auto")
if _backend not in BACKENDS:
    raise ValueError(f"MAGASE_FACTOR: expected one of {BACKENDS}, got {_backend!r}")


def have_cholmod():
    return _cholmod_analyze is not None


def set_backend(name):
    """Choose the factorization for every later :func:`factor` call: "auto" (CHOLMOD if installed,
    else SuperLU), "cholmod" or "superlu"; returns the previous choice (for side-by-side runs)."""
    global _backend
    if name not in BACKENDS:
        raise ValueError(f"factorization backend: expected one of {BACKENDS}, got {name!r}")
    if name == "cholmod" and not have_cholmod():
        raise ValueError("factorization backend 'cholmod' needs scikit-sparse: pip install 'scikit-sparse<0.5' "
                         "(with SuiteSparse: apt-get install libsuitesparse-dev)")
    old, _backend = _backend, name
    return old


def backend():
    """The backend :func:`factor` uses now: "cholmod" or "superlu"."""
    return "cholmod" if _backend == "cholmod" or (_backend == "auto" and have_cholmod()) else "superlu"


class LDLFactor:
    """A CHOLMOD LDL^T of a shifted matrix: ``solve(b)`` and ``negative`` (pivots <= 0)."""

    def __init__(self, F):
        self.F = F
        d = F.D()
        self.negative = int((d <= 0).sum())
        self.singular = bool((d == 0).any() or not np.isfinite(d).all())

    def solve(self, b):
        return self.F(np.asarray(b, float))


class _Symbolic:
    """The last few symbolic analyses and the patterns they were made for (reused while one
    matches: contacts switching on and off make a Newton run alternate between a few patterns)."""

    KEEP = 4

    def __init__(self):
        self.kept = []  # (indptr, indices, analysis), most recent first
        self.analyses = 0

    def get(self, A):
        for k, (indptr, indices, F) in enumerate(self.kept):
            if indptr.shape == A.indptr.shape and indices.shape == A.indices.shape \
                    and np.array_equal(indptr, A.indptr) and np.array_equal(indices, A.indices):
                if k:
                    self.kept.insert(0, self.kept.pop(k))
                return F
        # simplicial: an LDL^T (CHOLMOD's supernodal factor is LL^T only and gives no inertia)
        F = _cholmod_analyze(A, mode="simplicial", ordering_method="amd")
        self.kept = [(A.indptr.copy(), A.indices.copy(), F)] + self.kept[:self.KEEP - 1]
        self.analyses += 1
        return F


SYMBOLIC = _Symbolic()


def shifted(H, lam):
    """H + lam I as CSC with sorted indices and the whole diagonal in the pattern."""
    A = (H + lam * sp.identity(H.shape[0], format="csc")).tocsc()
    A.sort_indices()
    return A


def factor(H, lam):
    """(factorization of H + lam I with ``.solve``, number of negative pivots) or (None, -1) if singular."""
    A = shifted(H, lam)
    if backend() == "cholmod":
        try:
            f = LDLFactor(SYMBOLIC.get(A).cholesky(A))  # a new factor: one handed out earlier stays valid
        except CholmodError:  # exactly singular or not finite
            return None, -1
        if f.singular:
            return None, -1
        return f, f.negative
    try:
        lu = splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    except RuntimeError:  # exactly singular
        return None, -1
    return lu, int((lu.U.diagonal() <= 0).sum())
