"""SpringPrecon: ASE's PreconLBFGS / PreconFIRE on magase models, slender strips included."""
from __future__ import annotations

import numpy as np
import pytest
from ase.optimize.precon import PreconLBFGS

from magase.errors import ParameterError
from magase.solvers import RigidBodyFilter, SpringPrecon, relax
from protocol_models import clamped_strip, pinwheel_angle, pinwheel_atoms


def slender_strip(uy=2.0):
    """A 40 mm x 1.7 mm strip, left end held, right end moved 2 mm across: soft bending modes."""
    _, atoms, _, right = clamped_strip(nx=41, ny=3)
    right.displacement = np.array([0.0, uy])
    return atoms


def test_precon_solves_its_own_matrix_and_is_definite():
    _, atoms = pinwheel_atoms((0.0, 30.0, 0.0))
    filt = RigidBodyFilter(atoms)
    pc = SpringPrecon()
    P = pc.make_precon(filt)
    x = np.random.default_rng(0).normal(size=P.shape[0])
    assert pc.solve(pc.Pdot(x)) == pytest.approx(x, rel=1e-8, abs=1e-10)
    assert abs(P - P.T).max() < 1e-12 * abs(P).max()
    assert np.linalg.eigvalsh(pc.asarray()).min() > 0


def test_precon_is_reused_until_atoms_move():
    atoms = slender_strip()
    filt = RigidBodyFilter(atoms)
    pc = SpringPrecon(refresh_mm=0.5)
    pc.make_precon(filt)
    pc.make_precon(filt)
    assert pc.n_factor == 1
    pos = atoms.positions.copy()
    pos[5, 1] += 0.6
    atoms.set_positions(pos, apply_constraint=False)
    pc.make_precon(filt)
    assert pc.n_factor == 2


def test_ase_precon_lbfgs_runs_a_slender_strip_in_few_steps():
    """The spring Hessian makes bending as easy as stretching: ASE's own PreconLBFGS, driven
    directly, reaches the exact solver's minimum in a small fraction of plain L-BFGS's steps."""
    ref = relax(slender_strip(), "exact", fmax=1e-6)
    plain = relax(slender_strip(), "lbfgs", fmax=1e-6, steps=3000)
    atoms = slender_strip()
    opt = PreconLBFGS(RigidBodyFilter(atoms), precon=SpringPrecon(), maxstep=0.5, logfile=None)
    assert opt.run(fmax=1e-6, steps=200)
    assert ref.converged and plain.converged
    assert atoms.get_potential_energy() == pytest.approx(ref.energy_mJ, rel=1e-7)
    assert opt.nsteps * 5 < plain.steps


def test_precon_fire_converges_where_fire_does_not():
    fire = relax(slender_strip(), "fire", fmax=1e-6, steps=1000)
    pfire = relax(slender_strip(), "precon-fire", fmax=1e-6, steps=1000)
    assert not fire.converged and fire.status == "budget"
    assert pfire.converged, pfire.message
    assert pfire.energy_mJ == pytest.approx(relax(slender_strip(), "exact", fmax=1e-6).energy_mJ, rel=1e-7)


def test_precon_needs_the_rigid_body_filter():
    _, atoms = pinwheel_atoms((0.0, 30.0, 0.0))
    with pytest.raises(ParameterError, match="RigidBodyFilter"):
        SpringPrecon().make_precon(atoms)
    with pytest.raises(ParameterError, match="refresh_mm"):
        SpringPrecon(refresh_mm=0.0)


def test_a_filter_made_after_a_grip_moved_puts_the_grip_in_place():
    """Driving an ASE optimizer on RigidBodyFilter directly once ended at zero energy with the
    grip's atoms left at their reference (the displacement never acted): a silent wrong answer."""
    _, atoms, _, right = clamped_strip(nx=41, ny=3)
    ref = atoms.positions[right.index, 1].copy()
    right.displacement = np.array([0.0, 2.0])
    RigidBodyFilter(atoms)
    assert atoms.positions[right.index, 1] == pytest.approx(ref + 2.0)
