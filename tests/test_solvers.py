"""Solvers: every one reaches the same minimum; budgets and MD time steps are never silently wrong."""
from __future__ import annotations

import numpy as np
import pytest

from magase.protocols import (MDSettings, SparseNewton, UnstableTimestepError, BlowUpError, check_timestep,
                              relax, run_md, stable_timestep)
from magase.optimize import RigidBodyFilter
from magase.errors import ParameterError
from protocol_models import clamped_strip, pinwheel_angle, pinwheel_atoms


@pytest.mark.parametrize("solver", ["newton", "lbfgs", "bfgs", "fire", "fire2", "precon-lbfgs", "precon-fire", "auto"])
def test_every_solver_reaches_the_balance(solver):
    _, atoms = pinwheel_atoms((0.0, 50.0, 0.0))
    r = relax(atoms, solver, fmax=1e-7, steps=5000)
    assert r.converged, r.message
    rot = np.degrees(RigidBodyFilter(atoms).fix.poses(atoms)[1][0])
    assert rot == pytest.approx(pinwheel_angle(50.0), abs=1e-3)


def test_solvers_agree_on_a_sheared_strip():
    energies = {}
    for solver in ("newton", "lbfgs", "fire"):
        _, atoms, left, right = clamped_strip()
        right.displacement = np.array([0.3, 0.5])
        r = relax(atoms, solver, fmax=1e-8, steps=20000)
        assert r.converged, r.message
        energies[solver] = r.energy_mJ
    assert energies["newton"] == pytest.approx(energies["lbfgs"], rel=1e-9)
    assert energies["newton"] == pytest.approx(energies["fire"], rel=1e-9)


def test_newton_leaves_the_saddle_of_a_compressed_strip():
    """A clamped strip compressed past buckling: the straight state has zero force but is a saddle.
    (In 0.5 mm increments: one 3 mm jump of the grip turned the triangles beside it inside out,
    a spurious minimum this test once took for the buckled state.)"""
    out = {}
    for solver in ("newton", "lbfgs"):
        _, atoms, left, right = clamped_strip(nx=25)
        for u in np.arange(0.5, 3.01, 0.5):
            right.displacement = np.array([-u, 0.0])
            r = relax(atoms, solver, fmax=1e-8, steps=5000)
            assert r.converged, r.message
        out[solver] = (r.energy_mJ, r.stability.verdict == "minimum", np.ptp(atoms.positions[:, 1]))
    assert out["newton"][1] and out["newton"][2] > 3.0  # buckled, a true minimum
    assert out["newton"][0] < out["lbfgs"][0] or out["lbfgs"][1]


def test_sparse_newton_is_an_ase_optimizer():
    _, atoms, left, right = clamped_strip()
    right.displacement = np.array([0.0, 1.0])
    atoms.set_positions(atoms.get_positions())
    opt = SparseNewton(atoms, logfile=None)  # wraps the atoms in a RigidBodyFilter itself
    assert opt.run(fmax=1e-8, steps=200)
    assert opt.nsteps < 50


def test_small_budget_fails_with_advice():
    _, atoms = pinwheel_atoms((0.0, 80.0, 0.0))
    r = relax(atoms, "lbfgs", fmax=1e-9, steps=1)
    assert not r.converged and r.fmax_N > 1e-9 and "raise steps" in r.message
    _, atoms = pinwheel_atoms((0.0, 80.0, 0.0))
    r = relax(atoms, "auto", fmax=1e-12, steps=1)
    assert not r.converged and r.solver == "exact>lbfgs" and len(r.attempts) == 1
    assert "raise steps" in r.attempts[0]["message"]


def test_bad_solver_and_dense_bfgs_refused():
    _, atoms = pinwheel_atoms()
    with pytest.raises(ParameterError, match="unknown solver"):
        relax(atoms, "cg")
    _, atoms, *_ = clamped_strip(nx=60, ny=20)
    with pytest.raises(ParameterError, match="dense"):
        relax(atoms, "bfgs")


def test_stable_timestep_bounds_the_fastest_mode():
    """Gershgorin bound <= the true limit 2 / omega_max from the mass-weighted Hessian."""
    _, atoms, left, right = clamped_strip()
    for g in (left, right):  # free strip: the stiffness alone sets omega
        atoms.constraints.remove(g)
    dt = stable_timestep(atoms)
    n = len(atoms)
    H = np.zeros((2 * n, 2 * n))
    h = 1e-6
    x0 = atoms.positions.copy()
    for k in range(2 * n):
        d = np.zeros((n, 3))
        d[k // 2, k % 2] = h
        atoms.positions = x0 + d
        fp = atoms.get_forces(apply_constraint=False)[:, :2].ravel()
        atoms.positions = x0 - d
        fm = atoms.get_forces(apply_constraint=False)[:, :2].ravel()
        H[:, k] = -(fp - fm) / (2 * h)
    atoms.positions = x0
    m = np.repeat(atoms.get_masses(), 2)
    w2 = np.linalg.eigvalsh(H / np.sqrt(np.outer(m, m))).max()
    assert dt <= 2 / np.sqrt(w2) * (1 + 1e-9)
    assert dt > 0.3 * 2 / np.sqrt(w2)  # not uselessly conservative


def test_too_large_md_timestep_is_refused():
    _, atoms, left, right = clamped_strip()
    limit = stable_timestep(atoms)
    with pytest.raises(UnstableTimestepError, match="stability limit"):
        check_timestep(atoms, 2 * limit)
    with pytest.raises(UnstableTimestepError):
        relax(atoms, "md", fmax=1e-6, md=MDSettings(timestep=1.5 * limit, friction=1.0, steps=100))


def test_md_blow_up_is_detected():
    _, atoms, left, right = clamped_strip()
    right.displacement = np.array([0.0, 0.5])
    atoms.set_positions(atoms.get_positions())
    limit = stable_timestep(atoms)
    with pytest.raises(BlowUpError):
        run_md(atoms, 3 * limit, 2000, friction=0.0, safety=100.0)


def test_damped_md_relaxes_to_the_minimum():
    _, atoms = pinwheel_atoms((0.0, 50.0, 0.0))
    dt = 0.2 * stable_timestep(atoms)  # rigid rotation under Langevin needs the margin
    r = relax(atoms, "md", fmax=1e-6, md=MDSettings(timestep=dt, friction=2.0, steps=200000, check_every=50))
    assert r.converged, r.message
    rot = np.degrees(RigidBodyFilter(atoms).fix.poses(atoms)[1][0])
    assert rot == pytest.approx(pinwheel_angle(50.0), abs=1e-3)
