"""The springs' reduced Hessian through its fixed pattern (magase.solvers.spring_hessian) against the
generic sparse products, on a chain cell with rigid bodies (rotations in T), a grip and contact."""
from __future__ import annotations

import numpy as np
import pytest

from magase.calculators import Contact, Dipoles, Springs
from magase.solvers import hessian, spring_hessian
from magase.solvers.coordinates import Coordinates
from magase.solvers.hessian import HessianAssembler


def _cell(seed=0, grip=False):
    from magase.scenes.chain_setup import chain_atoms, chain_model, grip_upper
    ch = chain_atoms(chain_model(1.0, "published", 1, 1.0), [Springs(), Dipoles(), Contact(100.0)])
    if grip:
        grip_upper(ch)
    co = Coordinates(ch.atoms)
    pos = co.positions().copy()
    rng = np.random.default_rng(seed)
    free = co.free
    pos[free] += rng.normal(0.0, 0.05, (free.size, 2))  # bonds stretched and compressed, off the mesh
    b = co.fix.bodies
    c, th = b.poses(pos)
    b.place(pos, c + rng.normal(0.0, 0.1, c.shape), th + rng.normal(0.0, 0.1, th.shape))
    ch.atoms.positions[:, :2] = pos
    return ch, Coordinates(ch.atoms), pos


def _both(co, atoms, pos):
    out = []
    for fast in (False, True):
        old, hessian.FAST_SPRINGS = hessian.FAST_SPRINGS, fast
        try:
            out.append(HessianAssembler(co, atoms.calc).reduced(pos))
        finally:
            hessian.FAST_SPRINGS = old
    return out


@pytest.mark.parametrize("seed, grip", [(0, False), (1, True)])
def test_fixed_pattern_equals_the_generic_products(seed, grip):
    ch, co, pos = _cell(seed, grip)
    H0, H1 = _both(co, ch.atoms, pos)
    scale = abs(H0).max()
    assert H1.shape == H0.shape == (co.m, co.m)
    assert abs(H1 - H0).max() <= 1e-12 * scale
    assert abs(H1 - H1.T).max() == 0.0  # exactly symmetric, as the generic 0.5 (H + H^T)


def test_plan_keeps_the_pattern_not_the_values():
    ch, co, pos = _cell(2)
    springs = [t for t in hessian.calculator_terms(ch.atoms.calc) if spring_hessian.is_springs(t)][0]
    T = co.tangent(pos)
    H1 = spring_hessian.reduced_springs(springs, pos, T)
    moved = pos.copy()
    moved[co.free] *= 1.01  # the same pattern, other bond lengths and body lever arms
    ch.atoms.positions[:, :2] = moved
    Tm = co.tangent(moved)
    H2 = spring_hessian.reduced_springs(springs, moved, Tm)
    assert abs(H2 - H1).max() > 1e-6 * abs(H1).max()  # values follow the positions
    H0, _ = _both(co, ch.atoms, moved)
    rest = HessianAssembler(co, ch.atoms.calc)
    old, hessian.FAST_SPRINGS = hessian.FAST_SPRINGS, True
    try:
        assert abs(rest.reduced(moved) - H0).max() <= 1e-12 * abs(H0).max()
    finally:
        hessian.FAST_SPRINGS = old


def test_another_coordinate_pattern_gets_its_own_plan():
    ch, co, pos = _cell(3, grip=False)
    chg, cog, posg = _cell(3, grip=True)  # the upper pin held: its coordinates are gone from T
    for c, a, p in ((co, ch.atoms, pos), (cog, chg.atoms, posg), (co, ch.atoms, pos)):
        H0, H1 = _both(c, a, p)
        assert H1.shape == (c.m, c.m)
        assert abs(H1 - H0).max() <= 1e-12 * abs(H0).max()


def test_a_subclass_with_other_physics_keeps_the_generic_path():
    class Stiffer(Springs):
        def hessian(self, state, gauss_newton=False):
            r, c, v = super().hessian(state, gauss_newton)
            return r, c, 2.0 * v

    assert spring_hessian.is_springs(Springs())
    assert not spring_hessian.is_springs(Stiffer())
