"""The tangent predictor of a gripped load step (magase.solvers.linear_predictor.tangent_step):
the first-order solution at the new load, from the Hessian where the structure stands."""
from __future__ import annotations

import numpy as np

from magase.protocols import DisplacementLoading
from magase.solvers import relax
from magase.solvers.exact import ExactNewton
from magase.solvers.linear_predictor import tangent_step
from protocol_models import clamped_strip


def _bent_strip():
    """The clamped strip's free end gripped and moved across (bending: geometrically nonlinear)."""
    model, atoms, _, right = clamped_strip(nx=21, ny=3)

    def set_value(u):
        right.displacement = np.array([0.0, u])
    return model, atoms, right, set_value


def _miss(dv):
    """Largest position error (mm) of the tangent start and of the plain move against the relaxed
    state at load dv, from the relaxed state at 0."""
    model, atoms, right, set_value = _bent_strip()
    start = atoms.positions.copy()
    set_value(dv)
    atoms.set_positions(start, apply_constraint=True)
    plain = atoms.positions.copy()
    assert relax(atoms, "exact", fmax=1e-10).converged
    exact = atoms.positions.copy()
    atoms.set_positions(start, apply_constraint=False)
    set_value(0.0)
    assert tangent_step(atoms, set_value, 0.0, dv) is not None
    tangent = atoms.positions.copy()
    assert np.allclose(right.displacement, [0.0, dv])
    return np.abs(tangent - exact).max(), np.abs(plain - exact).max()


def test_the_tangent_start_misses_the_relaxed_state_by_the_square_of_the_step():
    big, plain_big = _miss(0.4)
    small, plain_small = _miss(0.2)
    assert big < 0.1 * plain_big and small < 0.1 * plain_small  # far closer than the plain move
    assert 3.0 < big / small < 5.0  # O(dv^2): halving the step quarters the miss (plain: halves it)
    assert 1.8 < plain_big / plain_small < 2.2


def test_a_refused_tangent_leaves_the_plain_moved_state(monkeypatch):
    model, atoms, right, set_value = _bent_strip()
    start = atoms.positions.copy()
    set_value(0.5)
    atoms.set_positions(start, apply_constraint=True)
    plain = atoms.positions.copy()
    atoms.set_positions(start, apply_constraint=False)
    set_value(0.0)
    monkeypatch.setattr(ExactNewton, "factor", staticmethod(lambda H, lam: (None, -1)))  # "singular"
    assert tangent_step(atoms, set_value, 0.0, 0.5) is None
    assert np.array_equal(atoms.positions, plain) and np.allclose(right.displacement, [0.0, 0.5])


def test_gripped_increments_start_from_the_tangent_and_reach_the_same_states(monkeypatch):
    """Pulled along its axis in 1 mm increments (the spacing of its nodes), the strip's end block is
    crushed by the plain move; the tangent starts each increment near its minimum: the same states
    in fewer Newton steps than with the tangent switched off (the linear predictor, as before)."""
    def run(tangent):
        monkeypatch.setattr(DisplacementLoading, "tangent_predictor", property(lambda self: tangent))
        _, atoms, _, right = clamped_strip(nx=21, ny=3)
        p = DisplacementLoading(atoms, right, [1.0, 2.0, 3.0], direction=(0.3, 1.0), solver="exact", fmax=1e-9)
        res = p.run()
        assert not res.failures and all(r["status"] == "minimum" for r in res.rows)
        return atoms.positions.copy(), sum(r["steps"] for r in res.rows), p.follower.tangents
    pos_on, steps_on, used = run(True)
    pos_off, steps_off, unused = run(False)
    assert used >= 2 and unused == 0  # the first two increments have no secant yet
    assert np.abs(pos_on - pos_off).max() < 1e-6
    assert steps_on < steps_off
