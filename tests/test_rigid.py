"""FixRigid keeps bodies rigid and moments turning with them, under ASE optimizers and MD."""
import numpy as np
import pytest
from ase.md.langevin import Langevin
from ase.md.verlet import VelocityVerlet
from ase.optimize import BFGS, FIRE, LBFGS

from magase.calculators import MagnetoMechanical, UniformField
from magase.constraints import FixRigid
from magase.model import Model
from magase.optimize import RigidBodyFilter

from conftest import perturbed, two_block_materials


def _rigid_error(atoms, model):
    """Largest relative change of any intra-body distance from the rest shape."""
    worst = 0.0
    for k in range(len(model.body_names)):
        idx = np.flatnonzero(model.body == k)
        d0 = np.linalg.norm(model.positions[idx, None] - model.positions[None, idx], axis=-1)
        d = np.linalg.norm(atoms.positions[idx, None, :2] - atoms.positions[None, idx, :2], axis=-1)
        worst = max(worst, np.abs(d - d0).max() / d0.max())
    return worst


def _check_orientation(atoms, model):
    """Each dipole equals its rest moment turned by its body's fitted angle; |m| preserved."""
    fix = next(c for c in atoms.constraints if isinstance(c, FixRigid))
    _, th = fix.poses(atoms)
    for i in model.magnets:
        a = th[model.body[i]]
        R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        assert np.allclose(atoms.arrays["dipole"][i, :2], R @ model.dipole[i, :2], atol=1e-10 * 0.05)
        assert np.linalg.norm(atoms.arrays["dipole"][i]) == pytest.approx(np.linalg.norm(model.dipole[i]),
                                                                         rel=1e-12)


def _scene(block_mesh, seed=0):
    model = Model.from_mesh(block_mesh, two_block_materials(E=3.0, m=0.05))
    atoms = perturbed(model.to_atoms(), scale=0.03, seed=seed)
    atoms.calc = MagnetoMechanical(model, terms=("springs", "dipoles"),
                                   field=UniformField.polar(40.0, 80.0))
    return model, atoms


@pytest.mark.parametrize("opt,kw", [(FIRE, dict(dt=0.05, maxstep=0.05)), (LBFGS, dict(maxstep=0.05)),
                                    (BFGS, dict(maxstep=0.05, alpha=50.0))])
def test_bodies_stay_rigid_through_minimization(block_mesh, opt, kw):
    model, atoms = _scene(block_mesh)
    th0 = next(c for c in atoms.constraints if isinstance(c, FixRigid)).poses(atoms)[1]
    opt(atoms, logfile=None, **kw).run(fmax=1e-4, steps=300)
    assert _rigid_error(atoms, model) < 1e-10
    th = next(c for c in atoms.constraints if isinstance(c, FixRigid)).poses(atoms)[1]
    assert np.abs(th - th0).max() > 1e-3  # the field really turned the magnets
    _check_orientation(atoms, model)
    assert np.abs(atoms.positions[:, 2]).max() == 0.0


@pytest.mark.parametrize("driver", ["verlet", "langevin"])
def test_bodies_stay_rigid_through_md(block_mesh, driver):
    model, atoms = _scene(block_mesh, seed=1)
    dt = 0.002  # ms, well below the stiffest bond's period
    if driver == "verlet":
        dyn = VelocityVerlet(atoms, timestep=dt, logfile=None)
    else:
        dyn = Langevin(atoms, timestep=dt, temperature_K=0.0, friction=0.5, fixcm=False, logfile=None,
                       rng=np.random.default_rng(0))
    dyn.run(300)
    assert _rigid_error(atoms, model) < 1e-10
    _check_orientation(atoms, model)
    # momenta stay rigid-body momenta
    fix = next(c for c in atoms.constraints if isinstance(c, FixRigid))
    p = atoms.get_momenta()
    q = p.copy()
    fix.adjust_momenta(atoms, q)
    assert np.allclose(p, q, atol=1e-12 * np.abs(p).max())


def _energy_error(block_mesh, dt, t_total=0.2):
    model, atoms = _scene(block_mesh, seed=2)
    dyn = VelocityVerlet(atoms, timestep=dt, logfile=None)
    e0 = atoms.get_total_energy()
    err = []
    for _ in range(10):
        dyn.run(int(round(t_total / dt / 10)))
        err.append(atoms.get_total_energy() - e0)
    return np.abs(err).max(), atoms.get_kinetic_energy()


def test_velocity_verlet_energy_error_is_second_order_in_the_time_step(block_mesh):
    e1, ke = _energy_error(block_mesh, 4e-4)
    e2, _ = _energy_error(block_mesh, 2e-4)
    assert ke > 0.1  # the magnets and field really set it moving
    assert e2 < 1e-3 * ke
    assert 2.5 < e1 / e2 < 6.0  # ~4 for a second-order integrator


def test_restricted_and_fixed_bodies(block_mesh):
    model = Model.from_mesh(block_mesh, two_block_materials(E=3.0, m=0.05))
    model.set_body_dof("left", "fixed")
    model.set_body_dof("right", "x")
    atoms = perturbed(model.to_atoms(), scale=0.02, seed=4)
    atoms.calc = MagnetoMechanical(model, field=UniformField.polar(60.0, 90.0))
    fix = next(c for c in atoms.constraints if isinstance(c, FixRigid))
    c0, th0 = fix.poses(atoms)
    FIRE(atoms, logfile=None, dt=0.05, maxstep=0.05).run(fmax=1e-4, steps=200)
    c1, th1 = fix.poses(atoms)
    assert np.allclose(c1[0], c0[0], atol=1e-12) and th1[0] == pytest.approx(th0[0], abs=1e-12)
    assert c1[1, 1] == pytest.approx(c0[1, 1], abs=1e-12) and th1[1] == pytest.approx(th0[1], abs=1e-12)
    assert abs(c1[1, 0] - c0[1, 0]) > 1e-4  # it did move along x
    assert fix.get_removed_dof(atoms) == 2 * len(fix.bodies.order) - 1


def test_orientation_edit_is_never_stale(block_mesh):
    """Changing only a magnet's moment array changes the energy at once."""
    model, atoms = _scene(block_mesh)
    e0 = atoms.get_potential_energy()
    site = model.magnets[0]
    atoms.arrays["dipole"][site] *= -1
    e1 = atoms.get_potential_energy()
    assert e1 != pytest.approx(e0)
    atoms.arrays["dipole"][site] *= -1
    assert atoms.get_potential_energy() == pytest.approx(e0, rel=1e-14)


def test_copy_and_index_shuffle_keep_bodies(block_mesh):
    model, atoms = _scene(block_mesh)
    b = atoms.copy()
    fix = next(c for c in b.constraints if isinstance(c, FixRigid))
    assert fix.bodies.n_bodies == 2
    keep = np.flatnonzero(atoms.arrays["body"] != 0)
    b = atoms[keep]  # ASE slicing calls index_shuffle
    fix = next(c for c in b.constraints if isinstance(c, FixRigid))
    assert fix.bodies.n_bodies == 1 and fix.names == ["right"]
    assert np.array_equal(np.sort(fix.bodies.order), np.flatnonzero(b.arrays["body"] == 1))
    assert len(keep) == len(b)


def test_bad_dof_is_named(block_mesh):
    model = Model.from_mesh(block_mesh, two_block_materials())
    atoms = model.to_atoms()
    fix = next(c for c in atoms.constraints if isinstance(c, FixRigid))
    with pytest.raises(ValueError, match="left"):
        fix.set_dof("left", "sideways")
    with pytest.raises(KeyError, match="middle"):
        fix.set_dof("middle", "fixed")


def test_filter_generalized_forces_are_the_energy_gradient(block_mesh):
    model, atoms = _scene(block_mesh, seed=6)
    filt = RigidBodyFilter(atoms)
    x0 = filt.get_positions()
    g = filt.get_forces()
    h = 1e-6
    rows = list(range(len(filt.free) - 3, len(filt)))  # a few free atoms and every body row
    for r in rows:
        for c in range(3 if r >= len(filt.free) else 2):
            e = []
            for s in (1, -1):
                x = x0.copy()
                x[r, c] += s * h
                filt.set_positions(x)
                e.append(atoms.get_potential_energy())
            filt.set_positions(x0)
            assert -(e[0] - e[1]) / (2 * h) == pytest.approx(g[r, c], abs=1e-6 * np.abs(g).max())


@pytest.mark.parametrize("opt", [FIRE, LBFGS])
def test_filter_minimization_respects_dof_and_rigidity(block_mesh, opt):
    model = Model.from_mesh(block_mesh, two_block_materials(E=3.0, m=0.05))
    model.set_body_dof("right", "x")
    atoms = perturbed(model.to_atoms(), scale=0.02, seed=7)
    atoms.calc = MagnetoMechanical(model, field=UniformField.polar(60.0, 90.0))
    fix = next(c for c in atoms.constraints if isinstance(c, FixRigid))
    c0, th0 = fix.poses(atoms)
    kw = dict(maxstep=0.05) if opt is LBFGS else dict(dt=0.05, maxstep=0.05)
    opt(RigidBodyFilter(atoms), logfile=None, **kw).run(fmax=1e-5, steps=400)
    c1, th1 = fix.poses(atoms)
    assert c1[1, 1] == pytest.approx(c0[1, 1], abs=1e-12) and th1[1] == pytest.approx(th0[1], abs=1e-12)
    assert abs(th1[0] - th0[0]) > 1e-3
    assert _rigid_error(atoms, model) < 1e-10
    _check_orientation(atoms, model)
