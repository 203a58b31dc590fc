"""Iterative linear algebra for the exact Newton iteration: same minima as the direct solve, saddles
refused, the choice by size recorded; the block-diagonal magnet Hessian equal to the per-body one."""
from __future__ import annotations

import importlib

import numpy as np
import pytest

from magase import Grip
from magase.calculators import MagnetoMechanical, UniformField
from magase.errors import ParameterError
from magase.solvers import Coordinates, HessianAssembler, relax
from magase.structures.grid import cells_for_nodes, grid_mesh, magnet_grid
from protocol_models import clamped_strip, pinwheel_angle, pinwheel_atoms

pytest.importorskip("pyamg", reason="the iterative Newton step needs pyamg (extras 'test' and 'scale': pip install -e \".[test]\")")
relax_mod = importlib.import_module("magase.solvers.relax")  # the module (magase.solvers.relax is the function)


def _sheet(terms=("springs", "dipoles"), B=(0.0, 80.0, 0.0), cells=(3, 2)):
    """A magnet grid held along its bottom edge, its magnets turned by a field across them."""
    model = magnet_grid(cells, cell_nodes=8, magnet_nodes=2, magnetization=3e5)
    atoms = model.to_atoms()
    y = model.positions[:, 1]
    Grip(np.flatnonzero(y < y.min() + 1e-9), name="base").attach(atoms)
    atoms.calc = MagnetoMechanical(model, terms=terms, field=UniformField(B))
    return model, atoms


def _relaxed(make, linear, **kw):
    _, atoms = make()[:2]
    r = relax(atoms, "exact", linear=linear, **kw)
    return r, atoms.positions.copy()


@pytest.mark.parametrize("terms", [("springs",), ("springs", "dipoles")])
def test_iterative_and_direct_reach_the_same_minimum(terms):
    out = {lin: _relaxed(lambda: _sheet(terms), lin, fmax=1e-10, steps=100) for lin in ("direct", "iterative")}
    for lin, (r, _) in out.items():
        assert r.converged and r.status == "minimum" and r.linear == lin, r.message
        assert r.stability.verdict == "minimum"
    (rd, xd), (ri, xi) = out["direct"], out["iterative"]
    assert ri.linear_iterations > 0 and rd.linear_iterations == 0
    span = np.ptp(xd[:, :2], axis=0).max()
    moved = np.abs(xd - _sheet(terms)[1].positions).max()
    assert moved > 1e-2  # the field did deform the sheet
    assert np.abs(xi - xd).max() <= 1e-8 * span
    assert ri.energy_mJ == pytest.approx(rd.energy_mJ, rel=1e-12)
    assert ri.stability.eigenvalues[0] == pytest.approx(rd.stability.eigenvalues[0], rel=1e-6)


def test_grips_and_held_bodies_agree():
    """A sheared strip (two grips) and the pinwheel (a held frame body, a body free only to turn)."""
    res = {}
    for lin in ("direct", "iterative"):
        _, atoms, _, right = clamped_strip(nx=25, ny=4)
        right.displacement = np.array([0.3, 0.5])
        r = relax(atoms, "exact", fmax=1e-10, linear=lin)
        assert r.converged and r.linear == lin, r.message
        _, wheel = pinwheel_atoms((0.0, 50.0, 0.0))
        w = relax(wheel, "exact", fmax=1e-12, linear=lin)
        assert w.converged and w.linear == lin, w.message
        res[lin] = atoms.positions.copy(), wheel.positions.copy()
    span = np.ptp(res["direct"][0][:, :2], axis=0).max()
    assert np.abs(res["iterative"][0] - res["direct"][0]).max() <= 1e-8 * span
    assert np.abs(res["iterative"][1] - res["direct"][1]).max() <= 1e-8 * 4.0
    from magase.optimize import RigidBodyFilter
    _, wheel = pinwheel_atoms((0.0, 50.0, 0.0))
    wheel.positions = res["iterative"][1]
    assert np.degrees(RigidBodyFilter(wheel).fix.poses(wheel)[1][0]) == pytest.approx(pinwheel_angle(50.0), abs=1e-6)


def _compressed_strip(u=3.0, nx=31, ny=5):
    model, atoms, left, right = clamped_strip(nx=nx, ny=ny)
    atoms.set_positions(atoms.positions)
    x = model.positions[:, 0]
    pos = atoms.positions.copy()
    pos[:, 0] = x - u * (x - x.min()) / np.ptp(x)
    atoms.set_positions(pos, apply_constraint=False)
    right.displacement = np.array([-u, 0.0])
    return model, atoms


def test_iterative_refuses_the_saddle_of_a_buckled_strut():
    """Straight and compressed past buckling: zero force, a saddle (found by the direct solve, which keeps
    the mirror symmetry; the AMG aggregates do not, so an iterative run from off the saddle may buckle on
    its own). Started there, without escapes it is reported as a saddle (the LOBPCG certificate finds the
    negative eigenvalue); with them it buckles to the direct solver's minimum."""
    model, atoms = _compressed_strip()
    r = relax(atoms, "exact", fmax=1e-9, steps=200, escape=False, linear="direct")
    assert r.status == "saddle"
    r = relax(atoms, "exact", fmax=1e-8, steps=200, escape=False, linear="iterative")
    assert not r.converged and r.status == "saddle" and r.linear == "iterative", r.message
    assert r.stability.verdict == "saddle" and r.stability.eigenvalues[0] < 0
    assert "lowest eigenvalue" in r.message
    assert abs(atoms.positions[:, 1].mean() - model.positions[:, 1].mean()) < 1e-6  # still straight
    out = {}
    for lin in ("direct", "iterative"):
        _, atoms = _compressed_strip()
        r = relax(atoms, "exact", fmax=1e-9, steps=200, linear=lin)
        assert r.converged and r.status == "minimum" and r.stability.verdict == "minimum", r.message
        out[lin] = r.energy_mJ, np.ptp(atoms.positions[:, 1])
    assert out["iterative"][1] > 3.0  # buckled
    assert out["iterative"][0] == pytest.approx(out["direct"][0], rel=1e-9)


def test_iterative_is_deterministic():
    runs = [_relaxed(lambda: _sheet(), "iterative", fmax=1e-9) for _ in range(2)]
    assert np.array_equal(runs[0][1], runs[1][1])
    assert runs[0][0].linear_iterations == runs[1][0].linear_iterations
    assert runs[0][0].stability.eigenvalues == runs[1][0].stability.eigenvalues


def test_auto_picks_by_size_and_bad_linear_is_refused(monkeypatch):
    _, atoms = _sheet()
    assert relax(atoms, "exact", fmax=1e-8).linear == "direct"  # small: below the crossover
    m = Coordinates(atoms).m
    monkeypatch.setattr(relax_mod, "ITERATIVE_MIN_COORDS", m)
    _, atoms = _sheet()
    r = relax(atoms, "auto", fmax=1e-8)
    assert r.converged and r.linear == "iterative"
    _, atoms = _sheet()
    assert relax(atoms, "auto", fmax=1e-8, escape=False).linear == "direct"  # branch following stays direct
    with pytest.raises(ParameterError, match="linear"):
        relax(atoms, "exact", linear="cholesky")


def test_one_body_magnet_hessian_equals_the_per_body_differences():
    """Fields act on each magnet alone: displacing every body at once gives the same blocks, to the bit."""
    _, atoms = _sheet(terms=("springs",))
    atoms.positions[:, :2] += 0.05 * np.sin(np.arange(len(atoms)))[:, None]
    co = Coordinates(atoms)
    ha = HessianAssembler(co, atoms.calc)
    pos = co.positions()
    block = ha.magnet_hessian(pos).toarray()
    for t in ha.mterms:
        t.one_body = False  # this instance only: the general path, six evaluations per body
    dense = ha.magnet_hessian(pos)
    assert np.abs(dense).max() > 0 and np.array_equal(block, dense)


def test_grid_builder_sizes_and_errors():
    model = magnet_grid((3, 2), cell_nodes=8, magnet_nodes=2)
    assert len(model.body_names) == 6
    assert len(grid_mesh(cells_for_nodes(10_000)).points) == pytest.approx(10_000, rel=0.05)
    with pytest.raises(ParameterError, match="magnet_nodes"):
        grid_mesh((2, 2), cell_nodes=4, magnet_nodes=3)
    with pytest.raises(ParameterError, match="cell_nodes"):
        grid_mesh((2, 2), cell_nodes=2)


def test_unconverged_certificate_is_never_a_minimum():
    """LOBPCG stopped after one iteration: fmax is met but the lowest eigenvalue is not resolved."""
    from magase.solvers.iterative import IterativeNewton
    _, atoms = _sheet(cells=(6, 6))
    nw = IterativeNewton(atoms, fmax=1e-8, eig_maxiter=1, eig_tol=1e-12)
    assert nw.run(50) is False
    assert nw.status == "uncertified" and nw.fmax_now < 1e-8 and "not certified" in nw.message
