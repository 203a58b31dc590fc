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
* ``"qdldl"`` (the PyPI wheel ``qdldl``, a core dependency: no system library):
  QDLDL's LDL^T (OSQP's) with its AMD ordering, the same factorization again; D
  gives the inertia. A solver is kept per sparsity pattern (the last four) and
  refactored in place for new values, unless the factor it last handed out is still
  in use (then another is made): one handed out stays the factor of its matrix. On
  the S4 chain at the published mesh it takes 0.11 s CPU (0.15-0.17 s for a new
  pattern) against SuperLU's 0.42 s and CHOLMOD's 0.07 s (``benchmarks/bench_factor.py``);
  one relaxation of the chain's pull (70 Newton steps, 116 factorizations) took 26.6 s
  CPU against 65.9 s (SuperLU) and 19.8 s (CHOLMOD).
* ``"superlu"`` (scipy, always there): SuperLU in symmetric mode with diagonal
  pivots only (``diag_pivot_thresh=0``), the same factorization, so the signs of
  U's diagonal are the pivots' and count the negative eigenvalues.

A new pattern is first placed in a kept one that holds it (explicit zeros where the new matrix
has no entry: the same matrix, so the same inertia) and reuses that pattern's analysis; a pattern
no kept one holds is analysed as its union with the most recent kept pattern where that adds at
most ``UNION_SLACK`` entries, so that a contact pair touching, letting go and touching again
(Newton's iterates on the S4 chain do this) meets an analysis it already has. Measured on the S4
chain at the published mesh, a third of the factorizations met a new pattern before; Q = 1 there
now makes 218 analyses where it made 1,000 (docs/results.md, stop 33).

``"auto"``: CHOLMOD where installed, else QDLDL, else SuperLU.
``MAGASE_FACTOR`` (environment) or :func:`set_backend` chooses; :func:`backend` says which runs.
All three refuse an exactly singular matrix (a zero pivot): :func:`factor` returns
(None, -1) then, as before.
"""
from __future__ import annotations

import os
import weakref

import numba
import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

try:  # optional: a well-kept wrapper of SuiteSparse's CHOLMOD
    from sksparse.cholmod import CholmodError, analyze as _cholmod_analyze
except ImportError:  # pragma: no cover - depends on the installation
    _cholmod_analyze = None
try:  # a core dependency; guarded so that an installation without it still runs (SuperLU)
    import qdldl as _qdldl
except ImportError:  # pragma: no cover - depends on the installation
    _qdldl = None

BACKENDS = ("auto", "cholmod", "qdldl", "superlu")
# MAGASE_FACTOR=qdldl runs as a machine without scikit-sparse would (CI's, the README install's), superlu as one
# without qdldl either; "auto" by default
_backend = os.environ.get("MAGASE_FACTOR", "auto")
if _backend not in BACKENDS:
    raise ValueError(f"MAGASE_FACTOR: expected one of {BACKENDS}, got {_backend!r}")


def have_cholmod():
    return _cholmod_analyze is not None


def have_qdldl():
    return _qdldl is not None


def set_backend(name):
    """Choose the factorization for every later :func:`factor` call: "auto" (CHOLMOD if installed,
    else QDLDL, else SuperLU), "cholmod", "qdldl" or "superlu"; returns the previous choice (for
    side-by-side runs)."""
    global _backend
    if name not in BACKENDS:
        raise ValueError(f"factorization backend: expected one of {BACKENDS}, got {name!r}")
    if name == "cholmod" and not have_cholmod():
        raise ValueError("factorization backend 'cholmod' needs scikit-sparse: pip install 'scikit-sparse<0.5' "
                         "(with SuiteSparse: apt-get install libsuitesparse-dev)")
    if name == "qdldl" and not have_qdldl():
        raise ValueError("factorization backend 'qdldl' needs the qdldl package: pip install qdldl")
    old, _backend = _backend, name
    return old


def backend():
    """The backend :func:`factor` uses now: "cholmod", "qdldl" or "superlu"."""
    if _backend != "auto":
        return _backend
    return "cholmod" if have_cholmod() else "qdldl" if have_qdldl() else "superlu"


class LDLFactor:
    """A CHOLMOD LDL^T of a shifted matrix: ``solve(b)`` and ``negative`` (pivots <= 0)."""

    def __init__(self, F):
        self.F = F
        d = F.D()
        self.negative = int((d <= 0).sum())
        self.singular = bool((d == 0).any() or not np.isfinite(d).all())

    def solve(self, b):
        return self.F(np.asarray(b, float))


# entries a pattern may hold beyond those of a matrix placed in it: about 50 contact pairs' worth on the
# S4 chain (8 entries a pair of free nodes: their two 2 x 2 coupling blocks), 0.05 % of its 850,000;
# each pair adds fill to the factor
UNION_SLACK = 400
SUPERSETS = True  # False: every new pattern analysed as it is (as before stop 33, for side-by-side runs)


@numba.njit(cache=True)
def _place(Ap, Ai, Ax, Pp, Pi):
    """(True, A's values in the pattern P) where every entry of A (CSC, sorted rows) is in P (CSC,
    sorted rows, as many columns), the rest explicit zeros; (False, empty) where one is not."""
    out = np.zeros(Pi.shape[0])
    for j in range(Ap.shape[0] - 1):
        q, qe = Pp[j], Pp[j + 1]
        for k in range(Ap[j], Ap[j + 1]):
            r = Ai[k]
            while q < qe and Pi[q] < r:
                q += 1
            if q == qe or Pi[q] != r:
                return False, out[:0]
            out[q] = Ax[k]
            q += 1
    return True, out


@numba.njit(cache=True)
def _union(Ap, Ai, Pp, Pi):
    """(indptr, indices) of the union of two CSC patterns with sorted rows and as many columns."""
    n = Ap.shape[0] - 1
    indptr = np.zeros(n + 1, np.int64)
    indices = np.empty(Ai.shape[0] + Pi.shape[0], np.int64)
    c = 0
    for j in range(n):
        a, ae, q, qe = Ap[j], Ap[j + 1], Pp[j], Pp[j + 1]
        while a < ae or q < qe:
            if q == qe or (a < ae and Ai[a] < Pi[q]):
                indices[c] = Ai[a]
                a += 1
            elif a == ae or Pi[q] < Ai[a]:
                indices[c] = Pi[q]
                q += 1
            else:
                indices[c] = Ai[a]
                a += 1
                q += 1
            c += 1
        indptr[j + 1] = c
    return indptr, indices[:c]


def _in_pattern(A, indptr, indices, data):
    return sp.csc_matrix((data, indices, indptr), shape=A.shape)


class _ByPattern:
    """Something kept for each of the last few sparsity patterns (``KEEP``), most recent first: contacts
    switching on and off make a Newton run alternate between a few patterns (module docstring)."""

    KEEP = 4

    def __init__(self):
        self.kept = []  # (indptr, indices, what is kept for that pattern), most recent first
        self.analyses = 0

    def lookup(self, A, make):
        """(what is kept for a pattern that holds A's, A in that pattern): the kept one moved to the
        front, or ``make(A in its pattern)`` kept for a new pattern (A's own, or its union with the
        most recent kept pattern, explicit zeros where A has no entry). A: CSC with sorted rows."""
        for k, (indptr, indices, v) in enumerate(self.kept):
            if indptr.shape == A.indptr.shape and indices.shape == A.indices.shape \
                    and np.array_equal(indptr, A.indptr) and np.array_equal(indices, A.indices):
                return self._front(k), A
        if SUPERSETS:
            for k, (indptr, indices, v) in enumerate(self.kept):
                if indptr.shape == A.indptr.shape and A.nnz <= indices.size <= A.nnz + UNION_SLACK:
                    ok, data = _place(A.indptr, A.indices, A.data, indptr, indices)
                    if ok:
                        return self._front(k), _in_pattern(A, indptr, indices, data)
        B = A
        if SUPERSETS and self.kept and self.kept[0][0].shape == A.indptr.shape:
            indptr, indices = _union(A.indptr, A.indices, self.kept[0][0], self.kept[0][1])
            if indices.size <= A.nnz + UNION_SLACK:
                indptr, indices = indptr.astype(A.indptr.dtype), indices.astype(A.indices.dtype)
                B = _in_pattern(A, indptr, indices, _place(A.indptr, A.indices, A.data, indptr, indices)[1])
        v = make(B)
        self.kept = [(B.indptr.copy(), B.indices.copy(), v)] + self.kept[:self.KEEP - 1]
        return v, B

    def _front(self, k):
        if k:
            self.kept.insert(0, self.kept.pop(k))
        return self.kept[0][2]


class _Symbolic(_ByPattern):
    """CHOLMOD's symbolic analyses of the last few patterns, reused while one matches."""

    def get(self, A):
        """(analysis, A in the analysed pattern)."""
        def analyse(B):
            self.analyses += 1
            # simplicial: an LDL^T (CHOLMOD's supernodal factor is LL^T only and gives no inertia)
            return _cholmod_analyze(B, mode="simplicial", ordering_method="amd")
        return self.lookup(A, analyse)


SYMBOLIC = _Symbolic()


class QDLDLFactor:
    """A QDLDL LDL^T of a shifted matrix: ``solve(b)`` (b (m,) or (m, r)) and ``negative`` (pivots <= 0)."""

    def __init__(self, solver):
        self.solver = solver
        d = solver.factors()[1]
        self.negative = int((d <= 0).sum())
        self.singular = bool((d == 0).any() or not np.isfinite(d).all())

    def solve(self, b):
        b = np.asarray(b, float)
        if b.ndim == 1:
            return self.solver.solve(b)
        return np.column_stack([self.solver.solve(np.ascontiguousarray(c)) for c in b.T]).reshape(b.shape)


class _QDLDLSolvers(_ByPattern):
    """QDLDL solvers of the last few sparsity patterns (their orderings and symbolic factors), each
    refactored in place for new values while no factor it handed out is still referenced."""

    PER_PATTERN = 2  # solvers of one pattern (a caller may hold one factor while it makes another)

    def factor(self, U):
        """QDLDLFactor of the upper triangle U (CSC, sorted); raises QDLDL's RuntimeError for a zero pivot
        (ValueError for a matrix without entries)."""
        slots, U = self.lookup(U, lambda B: [])  # [[solver, weakref to its last factor], ...]
        for slot in slots:
            if slot[1] is None or slot[1]() is None:  # nobody holds its last factor: refactor in place
                try:
                    slot[0].update(U, upper=True)
                except (RuntimeError, ValueError):  # its factor is now half made: drop the solver
                    slots.remove(slot)
                    raise
                f = QDLDLFactor(slot[0])
                slot[1] = weakref.ref(f)
                return f
        solver = _qdldl.Solver(U, upper=True)
        self.analyses += 1
        f = QDLDLFactor(solver)
        if len(slots) < self.PER_PATTERN:
            slots.append([solver, weakref.ref(f)])
        return f


QDLDL = _QDLDLSolvers()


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
            analysis, A = SYMBOLIC.get(A)
            f = LDLFactor(analysis.cholesky(A))  # a new factor: one handed out earlier stays valid
        except CholmodError:  # exactly singular or not finite
            return None, -1
        if f.singular:
            return None, -1
        return f, f.negative
    if backend() == "qdldl":
        U = sp.triu(A, format="csc")
        U.sort_indices()
        try:
            f = QDLDL.factor(U)
        except (RuntimeError, ValueError):  # a zero pivot (QDLDL stops there), or no entry at all: singular
            return None, -1
        if f.singular:
            return None, -1
        return f, f.negative
    try:
        lu = splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    except RuntimeError:  # exactly singular
        return None, -1
    return lu, int((lu.U.diagonal() <= 0).sum())
