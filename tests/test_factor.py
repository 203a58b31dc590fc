"""The shifted symmetric factorization (magase.solvers.factor): inertia, solves, the reused analysis."""
import numpy as np
import pytest
import scipy.sparse as sp

from magase.solvers import factor as fz

NEEDS_CHOLMOD = pytest.mark.skipif(
    not fz.have_cholmod(), reason="CHOLMOD (the optional extra 'fast') is absent: scikit-sparse is not installed "
                                  "(apt-get install libsuitesparse-dev, then pip install -e \".[fast]\"); "
                                  "QDLDL and SuperLU, the fallbacks, are tested here either way")
BACKENDS = ["superlu", "qdldl", pytest.param("cholmod", marks=NEEDS_CHOLMOD)]


def _laplacian_like(n, seed, shift):
    """A sparse symmetric matrix with a mesh-like pattern: a 1D chain plus random long bonds, shifted."""
    rng = np.random.default_rng(seed)
    i = np.r_[np.arange(n - 1), rng.integers(0, n, n)]
    j = np.r_[np.arange(1, n), rng.integers(0, n, n)]
    keep = i != j
    i, j = i[keep], j[keep]
    w = rng.uniform(0.5, 2.0, i.size)
    A = sp.coo_matrix((-w, (i, j)), shape=(n, n))
    A = A + A.T
    d = -np.asarray(A.sum(axis=1)).ravel()
    return (A + sp.diags(d + rng.uniform(0, 0.1, n) - shift)).tocsc()


@pytest.fixture
def use():
    """Switch the backend for one test; the one MAGASE_FACTOR chose is back afterwards (later tests,
    and worker processes compared with this one, expect it)."""
    before = []

    def switch(name):
        before.append(fz.set_backend(name))
    yield switch
    if before:
        fz.set_backend(before[0])


@pytest.mark.parametrize("name", BACKENDS)
@pytest.mark.parametrize("shift", [0.0, 0.3, 1.5])
def test_negative_pivots_count_negative_eigenvalues(use, name, shift):
    use(name)
    H = _laplacian_like(120, 1, shift)
    w = np.linalg.eigvalsh(H.toarray())
    lam = 1e-3
    f, neg = fz.factor(H, lam)
    assert f is not None
    assert neg == int((w + lam < 0).sum())  # Sylvester: the pivots' signs are the eigenvalues'
    b = np.random.default_rng(2).standard_normal(H.shape[0])
    x = f.solve(b)
    assert np.allclose((H + lam * sp.identity(H.shape[0])) @ x, b, atol=1e-9 * np.abs(b).max() * 1e3)


@pytest.mark.parametrize("name", BACKENDS)
def test_singular_is_refused(use, name):
    use(name)
    H = _laplacian_like(40, 3, 0.0).tolil()
    H[7, :] = 0.0  # a coordinate nothing holds: an exactly zero pivot
    H[:, 7] = 0.0
    H = H.tocsc()
    f, neg = fz.factor(H, 0.0)
    assert f is None and neg == -1
    f, neg = fz.factor(sp.csc_matrix([[-0.5]]), 0.5)  # a shift that cancels the one body's curvature: no entry
    assert f is None and neg == -1


@NEEDS_CHOLMOD
def test_cholmod_reuses_the_analysis_only_for_a_pattern_it_has(use):
    use("cholmod")
    H1 = _laplacian_like(200, 4, 0.0)
    H2 = H1.copy()
    H2.data *= 1.7  # same pattern, new values
    H3 = _laplacian_like(200, 5, 0.0)  # another pattern (a contact switched)
    b = np.ones(200)
    fz.SYMBOLIC.kept = []
    n0 = fz.SYMBOLIC.analyses
    f1, _ = fz.factor(H1, 1e-2)
    f2, _ = fz.factor(H2, 1e-2)
    assert fz.SYMBOLIC.analyses == n0 + 1
    f3, _ = fz.factor(H3, 1e-2)
    assert fz.SYMBOLIC.analyses == n0 + 2
    f4, _ = fz.factor(H1, 1e-2)  # back to the first pattern (the contact switched back): kept
    assert fz.SYMBOLIC.analyses == n0 + 2
    for H, f in ((H1, f1), (H2, f2), (H3, f3), (H1, f4)):  # every factor handed out stays the factor of its matrix
        A = (H + 1e-2 * sp.identity(200)).tocsc()
        assert np.allclose(A @ f.solve(b), b, atol=1e-10)


def _with_pairs(H, pairs, k=0.7):
    """H plus a contact spring k (x_i - x_j)^2 / 2 for each pair (i, j): two more off-diagonal entries each."""
    H = H.tolil(copy=True)
    for i, j in pairs:
        H[i, i] += k
        H[j, j] += k
        H[i, j] -= k
        H[j, i] -= k
    return H.tocsc()


@pytest.mark.parametrize("supersets", [True, False])
@pytest.mark.parametrize("name", ["qdldl", pytest.param("cholmod", marks=NEEDS_CHOLMOD)])
def test_contacts_touching_and_letting_go_meet_a_kept_analysis(use, monkeypatch, name, supersets):
    """Two contact pairs switching on and off in turn (Newton's iterates on the S4 chain): with supersets the
    union of the first two patterns serves all four; each factor is still its own matrix's (solves, inertia)."""
    use(name)
    monkeypatch.setattr(fz, "SUPERSETS", supersets)
    H0 = _laplacian_like(200, 4, 0.8)  # indefinite, as the shifted Hessian near a snap
    a, b = (10, 150), (33, 171)
    assert H0[a] == 0 and H0[b] == 0  # neither pair is in the mesh's pattern
    seq = [_with_pairs(H0, [a]), _with_pairs(H0, [b]), _with_pairs(H0, [a, b]), H0,
           _with_pairs(H0, [a]), _with_pairs(H0, [b])]
    kept = fz.SYMBOLIC if name == "cholmod" else fz.QDLDL
    kept.kept = []
    n0 = kept.analyses
    rhs = np.random.default_rng(8).standard_normal(200)
    for H in seq:
        f, neg = fz.factor(H, 1e-2)
        A = H + 1e-2 * sp.identity(200)
        assert neg == int((np.linalg.eigvalsh(A.toarray()) < 0).sum()) > 0
        assert np.allclose(A @ f.solve(rhs), rhs, atol=1e-9)
        del f  # nobody holds it: QDLDL may refactor its solver in place
    # supersets: a, then a's and b's union (which holds the other four); without: a, b, a+b, none
    assert kept.analyses - n0 == (2 if supersets else 4)


def test_a_pattern_beyond_the_slack_gets_its_own_analysis(use, monkeypatch):
    """Placing a matrix in a much larger kept pattern would add fill for nothing: past UNION_SLACK it is analysed
    as it is (QDLDL: the same rule)."""
    use("qdldl")
    monkeypatch.setattr(fz, "UNION_SLACK", 1)  # a pair adds one entry to the upper triangle (QDLDL's pattern): two add 2
    H0 = _laplacian_like(200, 4, 0.0)
    fz.QDLDL.kept = []
    n0 = fz.QDLDL.analyses
    for H in (_with_pairs(H0, [(10, 150), (33, 171)]), H0):
        f, _ = fz.factor(H, 1e-2)
        del f
    assert fz.QDLDL.analyses - n0 == 2
    assert fz.QDLDL.kept[0][1].size == sp.triu(H0 + sp.identity(200)).nnz  # H0 kept in its own pattern


@pytest.mark.parametrize("name", ["qdldl", pytest.param("cholmod", marks=NEEDS_CHOLMOD)])
def test_backends_agree_on_a_newton_step(name):
    H = _laplacian_like(300, 6, 0.8)
    g = np.random.default_rng(7).standard_normal(300)
    out = {}
    for b in ("superlu", name):
        old = fz.set_backend(b)
        try:
            f, neg = fz.factor(H, 0.1)  # indefinite: the shift leaves negative eigenvalues
            out[b] = (f.solve(g), neg)
        finally:
            fz.set_backend(old)
    assert out["superlu"][1] == out[name][1] > 0
    assert np.allclose(out["superlu"][0], out[name][0], rtol=1e-10, atol=1e-12)


def test_qdldl_refactors_in_place_only_a_factor_nobody_holds(use):
    use("qdldl")
    H1 = _laplacian_like(200, 4, 0.0)
    H2 = H1.copy()
    H2.data *= 1.7  # same pattern, new values
    b = np.ones(200)
    fz.QDLDL.kept = []
    n0 = fz.QDLDL.analyses
    f1, _ = fz.factor(H1, 1e-2)
    f2, _ = fz.factor(H2, 1e-2)  # f1 still held: a second solver, f1 untouched
    assert fz.QDLDL.analyses == n0 + 2
    for H, f in ((H1, f1), (H2, f2)):
        assert np.allclose((H + 1e-2 * sp.identity(200)) @ f.solve(b), b, atol=1e-10)
    del f1
    f3, _ = fz.factor(H1, 0.5)  # f1's solver is free again: refactored in place, no new analysis
    assert fz.QDLDL.analyses == n0 + 2
    for H, lam, f in ((H2, 1e-2, f2), (H1, 0.5, f3)):
        A = H + lam * sp.identity(200)
        assert np.allclose(A @ f.solve(b), b, atol=1e-10)
        B = np.c_[b, np.arange(200.0)]  # several right-hand sides at once, as the contact model solves
        assert np.allclose(A @ f.solve(B), B, atol=1e-8)


def test_auto_takes_qdldl_where_cholmod_is_absent(use, monkeypatch):
    use("auto")
    monkeypatch.setattr(fz, "_cholmod_analyze", None)
    assert fz.backend() == "qdldl"
    monkeypatch.setattr(fz, "_qdldl", None)
    assert fz.backend() == "superlu"


def test_unknown_backend_is_named():
    with pytest.raises(ValueError, match="'umfpack'"):
        fz.set_backend("umfpack")


def test_environment_backend_is_checked():
    import os
    import subprocess
    import sys
    env = dict(os.environ, MAGASE_FACTOR="umfpack")
    out = subprocess.run([sys.executable, "-c", "import magase.solvers.factor"], env=env, capture_output=True,
                         text=True)
    assert out.returncode != 0 and "MAGASE_FACTOR" in out.stderr
