"""ViscousVerlet: velocity Verlet with exact viscous damping halves, for T = 0 protocols."""
import numpy as np
import pytest
from ase.md.verlet import VelocityVerlet

from magase.calculators import MagnetoMechanical, UniformField
from magase.damped import ViscousVerlet
from magase.model import Model

from conftest import perturbed, two_block_materials


def _dimer(stretch=0.1, k=2.0, m=1e-3):
    model = Model(positions=[[0.0, 0.0], [1.0, 0.0]], masses=[m, m], body=[-1, -1],
                  bonds=[[0, 1]], bond_k=[k], bond_r0=[1.0])
    atoms = model.to_atoms()
    atoms.positions[1, 0] += stretch
    atoms.calc = MagnetoMechanical(model, terms=("springs",))
    return atoms


def test_without_friction_it_is_velocity_verlet(block_mesh):
    model = Model.from_mesh(block_mesh, two_block_materials(m=0.05))
    runs = []
    for cls, kw in ((VelocityVerlet, {}), (ViscousVerlet, {"friction": 0.0})):
        atoms = perturbed(model.to_atoms(), seed=4)
        atoms.calc = MagnetoMechanical(model, field=UniformField.polar(40.0, 70.0))
        cls(atoms, timestep=1e-3, logfile=None, **kw).run(100)
        runs.append(atoms.positions.copy())
    assert np.allclose(runs[0], runs[1], rtol=0, atol=1e-12)


def test_damped_dimer_decays_as_the_closed_form():
    """Relative coordinate: mu x'' = -2k' x - gamma mu x', with U = k (r - r0)^2 (stiffness 2k)."""
    k, m, gamma, x0 = 2.0, 1e-3, 5.0, 0.1
    atoms = _dimer(x0, k, m)
    mu = m / 2
    w0 = np.sqrt(2 * k / mu)
    dt = 0.01 / w0
    steps = int(round(3 * 2 * np.pi / w0 / dt))
    dyn = ViscousVerlet(atoms, timestep=dt, friction=gamma, logfile=None)
    dyn.run(steps)
    t = steps * dt
    wd = np.sqrt(w0**2 - gamma**2 / 4)
    x = x0 * np.exp(-gamma * t / 2) * (np.cos(wd * t) + gamma / (2 * wd) * np.sin(wd * t))
    r = atoms.positions[1, 0] - atoms.positions[0, 0] - 1.0
    assert r == pytest.approx(x, abs=2e-4 * x0)
    assert abs(r) < x0 * np.exp(-gamma * t / 2) * 1.1  # and it did decay


def test_damping_dissipates_to_rest(block_mesh):
    model = Model.from_mesh(block_mesh, two_block_materials(m=0.05))
    atoms = perturbed(model.to_atoms(), seed=5)
    atoms.calc = MagnetoMechanical(model, field=UniformField.polar(40.0, 70.0))
    dyn = ViscousVerlet(atoms, timestep=2e-3, friction=20.0, logfile=None)
    e = []
    for _ in range(20):
        dyn.run(200)  # 8 ms in all: many damping times (1/20 ms) and strip periods
        e.append(atoms.get_total_energy())
    assert all(b <= a + 1e-12 for a, b in zip(e, e[1:]))  # monotone at this damping
    assert atoms.get_kinetic_energy() < 1e-3 * abs(e[0] - e[-1])


def test_bad_friction_refused():
    with pytest.raises(ValueError, match="friction"):
        ViscousVerlet(_dimer(), timestep=1e-3, friction=-1.0)
