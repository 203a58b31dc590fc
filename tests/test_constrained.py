"""The constrained minimum (one linear constraint, Newton on the bordered system) against closed forms."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

from magase.solvers.constrained import VectorProblem, constrained_minimum


def _indefinite(m=8, seed=0):
    """A (m x m) with one negative eigenvalue along v, and v."""
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.standard_normal((m, m)))
    w = np.r_[-2.0, np.linspace(1.0, 5.0, m - 1)]
    return Q @ np.diag(w) @ Q.T, Q[:, 0]


def test_quadratic_with_an_indefinite_hessian_is_the_bordered_systems_solution():
    A, v = _indefinite()
    b = np.linspace(-1.0, 1.0, len(v))
    a = v + 0.1 * np.ones_like(v)  # not exactly the negative direction; A is definite on a . x = 0.3
    prob = VectorProblem(lambda x: 0.5 * x @ A @ x - b @ x, lambda x: A @ x - b, lambda x: A, np.ones_like(v), a, 0.3)
    r = constrained_minimum(prob, fmax=1e-10, ctol=1e-12)
    K = np.block([[A, a[:, None]], [a[None, :], np.zeros((1, 1))]])
    exact = np.linalg.solve(K, np.r_[b, 0.3])
    assert r.status == "minimum" and r.steps <= 3
    assert np.allclose(prob.x, exact[:-1], atol=1e-10)
    assert r.multiplier == pytest.approx(exact[-1], rel=1e-8)
    # the unconstrained problem has no minimum: A is indefinite
    assert np.linalg.eigvalsh(A)[0] < 0


def test_nonlinear_problem_matches_scipy_slsqp():
    A, v = _indefinite(seed=1)
    b = np.linspace(0.5, -0.5, len(v))
    E = lambda x: 0.5 * x @ A @ x + 0.25 * (x ** 4).sum() - b @ x  # noqa: E731
    G = lambda x: A @ x + x ** 3 - b  # noqa: E731
    Hs = lambda x: A + np.diag(3 * x ** 2)  # noqa: E731
    prob = VectorProblem(E, G, Hs, np.zeros_like(v) + 2.0, v, 0.0)
    r = constrained_minimum(prob, fmax=1e-10, ctol=1e-12, max_step=0.5)
    ref = minimize(E, np.zeros_like(v), jac=G, method="SLSQP", tol=1e-14,
                   constraints=[{"type": "eq", "fun": lambda x: v @ x, "jac": lambda x: v}])
    assert r.status == "minimum"
    assert np.allclose(prob.x, ref.x, atol=1e-6)
    # the unconstrained Newton would run down the negative direction: the constraint holds it
    assert abs(v @ prob.x) < 1e-12 and np.linalg.eigvalsh(Hs(prob.x))[0] < 0


def test_a_saddle_on_the_constraint_is_not_called_a_minimum():
    A, v = _indefinite(seed=2)
    w = np.linalg.eigh(A)[1][:, 1]  # a positive direction as the constraint: v stays free and negative
    prob = VectorProblem(lambda x: 0.5 * x @ A @ x, lambda x: A @ x, lambda x: A, np.zeros_like(v), w, 0.0)
    r = constrained_minimum(prob, fmax=1e-10, ctol=1e-12)
    assert r.status == "saddle"
