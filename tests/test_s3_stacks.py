"""Sub-magnet stacks (magase.calculators.stacks): reduction to the planar terms, finite differences."""
from __future__ import annotations

import numpy as np
import pytest

from magase.calculators import Dipoles, ExternalField
from magase.calculators.base import State
from magase.calculators.fields import DipoleSource
from magase.calculators.stacks import StackedDipoles, StackedField, stack_heights
from magase.errors import ParameterError


def _state(pos, mu):
    n = len(pos)
    return State(positions=np.ascontiguousarray(pos, float), dipoles=np.asarray(mu, float), velocities=None,
                 forces=np.zeros((n, 2)), torques=np.zeros(n), magnets=np.arange(n))


def _config(seed=3):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-12, 12, (4, 2))
    mu = rng.normal(size=(4, 3)) * 0.05
    return pos, mu


def _eval(term, pos, mu):
    st = _state(pos, mu)
    e = term.compute(st)
    return e, st.forces.copy(), st.torques.copy()


def _rotz(mu, k, a):
    out = mu.copy()
    c, s = np.cos(a), np.sin(a)
    out[k, :2] = [c * mu[k, 0] - s * mu[k, 1], s * mu[k, 0] + c * mu[k, 1]]
    return out


COIL = DipoleSource((0.5, -0.3, -15.0), (0.0, 0.0, 0.292), 2.0)


@pytest.mark.parametrize("term", [StackedField(COIL, stack_heights(15.0, 5)), StackedDipoles(stack_heights(15.0, 5)),
                                  StackedField(COIL, stack_heights(15.0, 3, "bottom"))])
def test_forces_and_torques_are_minus_the_energy_gradient(term):
    pos, mu = _config()
    e, f, t = _eval(term, pos, mu)
    h = 1e-5
    for k in range(len(pos)):
        for a in range(2):
            p1, p2 = pos.copy(), pos.copy()
            p1[k, a] += h
            p2[k, a] -= h
            fd = -(_eval(term, p1, mu)[0] - _eval(term, p2, mu)[0]) / (2 * h)
            assert f[k, a] == pytest.approx(fd, rel=1e-6, abs=1e-9 * np.abs(f).max())
        fd_t = -(_eval(term, pos, _rotz(mu, k, h))[0] - _eval(term, pos, _rotz(mu, k, -h))[0]) / (2 * h)
        assert t[k] == pytest.approx(fd_t, rel=1e-6, abs=1e-9 * np.abs(t).max())


def test_one_height_in_the_plane_is_the_planar_model():
    pos, mu = _config(5)
    for stacked, planar in ((StackedField(COIL, [0.0]), ExternalField(COIL)), (StackedDipoles([0.0]), Dipoles())):
        e1, f1, t1 = _eval(stacked, pos, mu)
        e2, f2, t2 = _eval(planar, pos, mu)
        assert e1 == pytest.approx(e2, rel=1e-12)
        assert np.allclose(f1, f2, rtol=1e-10, atol=1e-14) and np.allclose(t1, t2, rtol=1e-10, atol=1e-14)


def test_internal_stack_interaction_has_no_net_force_and_parallel_stacks_repel_less_than_points():
    pos = np.array([[0.0, 0.0], [10.0, 0.0]])
    mu = np.array([[0, 0, 0.07], [0, 0, 0.07]])
    _, f, t = _eval(StackedDipoles(stack_heights(15.0, 5)), pos, mu)
    assert np.allclose(f.sum(0), 0.0, atol=1e-15) and np.allclose(t, 0.0, atol=1e-15)
    _, fp, _ = _eval(Dipoles(), pos, mu)
    assert fp[1, 0] > f[1, 0] > 0  # repulsion, weaker when spread through 15 mm than at one point
    assert fp[1, 0] == pytest.approx(3e5 * 0.07**2 / 10.0**4)  # 3 mu0/4pi m^2 / r^4 (N)


def test_bad_stack_parameters():
    with pytest.raises(ParameterError, match="stack: expected an integer"):
        stack_heights(15.0, 0)
    with pytest.raises(ParameterError, match="stack base"):
        stack_heights(15.0, 5, "top")
    with pytest.raises(ParameterError, match="heights"):
        StackedField(COIL, [])
