"""Forces and torques are the exact gradient of the energy, for every term and their sum."""
import numpy as np
import pytest

from magase.calculators import (CallableField, DipoleSource, Dipoles, ExternalField, FieldSum,
                                MagnetoMechanical, Springs, UniformField)
from magase.constraints import FixRigid
from magase.model import Model

from conftest import perturbed, two_block_materials

SOURCE = DipoleSource(position=(1.0, -2.0, -6.0), moment_per_ampere=(0.05, 0.1, 0.292), current=2.0)


def _quadratic_field(points):
    """A curl- and divergence-free field B = grad(phi), phi = a x^2 - a y^2 + b xy + c . x (mT mm)."""
    a, b = 3.0, 1.5
    x, y = points[:, 0], points[:, 1]
    B = np.stack([2 * a * x + b * y + 10.0, -2 * a * y + b * x - 20.0, np.full_like(x, 5.0)], axis=1)
    G = np.zeros((len(points), 3, 3))
    G[:, 0, 0], G[:, 0, 1], G[:, 1, 0], G[:, 1, 1] = 2 * a, b, b, -2 * a
    return B, G


CASES = {
    "springs": dict(terms=("springs",)),
    "dipoles": dict(terms=("dipoles",)),
    "dipoles_cut": dict(terms=(Dipoles(cutoff=30.0),)),
    "uniform": dict(terms=(), field=UniformField.polar(80.0, 100.0)),
    "source": dict(terms=(), field=SOURCE),
    "callable": dict(terms=(), field=CallableField(_quadratic_field)),
    "sum": dict(terms=("springs", "dipoles"),
                field=FieldSum(UniformField((20.0, -30.0, 0.0)), SOURCE)),
}


def _setup(block_mesh, case, dirs=((1, 0, 0), (0.6, 0.8, 0))):
    model = Model.from_mesh(block_mesh, two_block_materials(m=0.05, dirs=dirs))
    atoms = perturbed(model.to_atoms(), scale=0.05, seed=3)
    atoms.calc = MagnetoMechanical(model, **CASES[case])
    return model, atoms


def _energy_at(atoms, pos):
    a = atoms.copy()
    a.calc = atoms.calc
    a.set_positions(pos, apply_constraint=False)
    return a.get_potential_energy()


def _fd_force(atoms, i, c, h):
    """-dE/dx_(i, c) by central differences of the energy."""
    p = atoms.positions.copy()
    p[i, c] += h
    ep = _energy_at(atoms, p)
    p[i, c] -= 2 * h
    em = _energy_at(atoms, p)
    return -(ep - em) / (2 * h)


def _rigid_gradient_fd(atoms, k, eps=1e-5):
    """-dE/d(cx, cy, theta) of body k by central differences of rigid moves."""
    fix = next(c for c in atoms.constraints if isinstance(c, FixRigid))
    out = []
    for d, rot in [((eps, 0), 0.0), ((0, eps), 0.0), ((0, 0), eps)]:
        e = []
        for sgn in (1, -1):
            a = atoms.copy()
            a.calc = atoms.calc
            fix2 = next(c for c in a.constraints if isinstance(c, FixRigid))
            fix2.move_body(a, k, sgn * np.asarray(d, float), sgn * rot)
            e.append(a.get_potential_energy())
        out.append(-(e[0] - e[1]) / (2 * eps))
    return np.array(out)


@pytest.mark.parametrize("case", sorted(CASES))
def test_elastic_atom_forces_match_energy_gradient(block_mesh, case):
    model, atoms = _setup(block_mesh, case)
    f = atoms.get_forces(apply_constraint=False)
    rng = np.random.default_rng(1)
    idx = rng.choice(len(atoms), size=12, replace=False)
    h = 1e-5
    scale = np.abs(f).max() + 1e-300
    for i in idx:
        for c in range(2):
            fd = _fd_force(atoms, i, c, h)
            assert abs(fd - f[i, c]) <= 1e-6 * scale + 1e-7 * abs(f[i, c]), (case, i, c, fd, f[i, c])


@pytest.mark.parametrize("case", sorted(CASES))
def test_body_force_and_torque_match_rigid_moves(block_mesh, case):
    model, atoms = _setup(block_mesh, case)
    f = atoms.get_forces(apply_constraint=False)
    fix = next(c for c in atoms.constraints if isinstance(c, FixRigid))
    c, _ = fix.poses(atoms)
    for k in range(2):
        idx = np.flatnonzero(atoms.arrays["body"] == k)
        F = f[idx, :2].sum(0)
        b = atoms.positions[idx, :2] - c[k]
        tau = (b[:, 0] * f[idx, 1] - b[:, 1] * f[idx, 0]).sum()
        fd = _rigid_gradient_fd(atoms, k)
        gen = np.array([F[0], F[1], tau])
        scale = np.abs(gen).max() + np.abs(fd).max() + 1e-300
        assert np.allclose(gen, fd, rtol=1e-6, atol=1e-7 * scale), (case, k, gen, fd)


def test_magnet_torque_reaches_its_body_as_a_pure_couple(block_mesh):
    """A uniform field gives no net force, and the body's moment equals m x B."""
    model, atoms = _setup(block_mesh, "uniform")
    f = atoms.get_forces(apply_constraint=False)
    calc = atoms.calc
    mu, _, _ = calc.current_dipoles(atoms)
    B = calc.term("field").field.B
    fix = next(c for c in atoms.constraints if isinstance(c, FixRigid))
    c, _ = fix.poses(atoms)
    for k in range(2):
        idx = np.flatnonzero(atoms.arrays["body"] == k)
        assert np.allclose(f[idx, :2].sum(0), 0.0, atol=1e-12)
        b = atoms.positions[idx, :2] - c[k]
        tau = (b[:, 0] * f[idx, 1] - b[:, 1] * f[idx, 0]).sum()
        site = idx[np.abs(mu[idx]).sum(1) > 0][0]
        expect = np.cross(mu[site], B)[2]
        assert tau == pytest.approx(expect, rel=1e-10)
        assert calc.results["body_torques"][k] == pytest.approx(expect, rel=1e-10)


def test_individual_body_atom_forces_are_the_gradient_through_the_body_angle(block_mesh):
    """Moving one atom of a body changes the fitted angle; forces on body atoms account for it."""
    model, atoms = _setup(block_mesh, "sum")
    f = atoms.get_forces(apply_constraint=False)
    idx = np.flatnonzero(atoms.arrays["body"] == 1)[:6]
    h = 1e-6
    scale = np.abs(f).max()
    for i in idx:
        for c in range(2):
            assert _fd_force(atoms, i, c, h) == pytest.approx(f[i, c], abs=1e-6 * scale)


@pytest.mark.parametrize("case", ["springs", "dipoles", "dipoles_cut"])
def test_internal_terms_have_zero_net_force_and_torque(block_mesh, case):
    model, atoms = _setup(block_mesh, case)
    f = atoms.get_forces(apply_constraint=False)
    r = atoms.positions
    scale = np.abs(f).max()
    assert np.allclose(f.sum(0), 0.0, atol=1e-10 * scale * len(atoms))
    torque = (r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0]).sum()
    assert abs(torque) <= 1e-10 * scale * len(atoms) * np.abs(r).max()


@pytest.mark.parametrize("case", ["springs", "dipoles", "sum"])
def test_energy_invariant_and_forces_corotate_under_rigid_motion_of_the_scene(block_mesh, case):
    if case == "sum":  # external fields break the symmetry: only internal terms are invariant
        case = "dipoles"
    model, atoms = _setup(block_mesh, case)
    e0 = atoms.get_potential_energy()
    f0 = atoms.get_forces(apply_constraint=False)
    phi = 0.7
    R = np.array([[np.cos(phi), -np.sin(phi), 0], [np.sin(phi), np.cos(phi), 0], [0, 0, 1]])
    shift = np.array([3.0, -7.0, 0.0])
    a = atoms.copy()
    a.calc = atoms.calc
    a.set_positions(atoms.positions @ R.T + shift, apply_constraint=False)
    assert a.get_potential_energy() == pytest.approx(e0, rel=1e-10, abs=1e-14)
    assert np.allclose(a.get_forces(apply_constraint=False), f0 @ R.T, rtol=1e-8,
                       atol=1e-10 * np.abs(f0).max())
    # the moments turned with their bodies
    assert np.allclose(a.arrays["dipole"], atoms.arrays["dipole"] @ R.T, atol=1e-12)


def test_mirror_symmetry_of_the_magnet_pair(block_mesh):
    """Mirroring the scene in x = 0 (with moments reflected as axial vectors are not: in-plane polar) keeps U."""
    model = Model.from_mesh(block_mesh, two_block_materials(m=0.05, dirs=((1, 0, 0), (1, 0, 0))))
    atoms = perturbed(model.to_atoms(), seed=5)
    atoms.calc = MagnetoMechanical(model, terms=("springs", "dipoles"))
    e0 = atoms.get_potential_energy()
    mirrored = model.copy()
    mirrored.positions[:, 0] *= -1
    mirrored.dipole[:, 0] *= -1
    b = mirrored.to_atoms()
    b.calc = MagnetoMechanical(mirrored, terms=("springs", "dipoles"))
    p = atoms.positions.copy()
    p[:, 0] *= -1
    b.set_positions(p, apply_constraint=False)
    assert b.get_potential_energy() == pytest.approx(e0, rel=1e-10)


def test_relabelling_the_mesh_nodes_changes_nothing(block_mesh):
    """Same scene, nodes numbered in another order: same energy, same forces per node."""
    rng = np.random.default_rng(11)
    m = block_mesh
    perm = rng.permutation(len(m.points))  # new node k is old node perm[k]
    inv = np.argsort(perm)
    from magase import Mesh
    m2 = Mesh.from_arrays(m.points[perm], inv[m.triangles], m.tri_group, m.groups)
    mats = two_block_materials(m=0.05, dirs=((1, 0, 0), (0.6, 0.8, 0)))
    a, b = Model.from_mesh(m, mats), Model.from_mesh(m2, mats)
    disp = rng.normal(scale=0.05, size=(len(m.points), 2))
    results = []
    for model, d in ((a, disp), (b, disp[perm])):
        atoms = model.to_atoms()
        p = atoms.positions.copy()
        node = model.mesh_node
        p[node >= 0, :2] += np.where((model.body[node >= 0] < 0)[:, None], d[node[node >= 0]], 0.0)
        atoms.set_positions(p, apply_constraint=False)
        atoms.calc = MagnetoMechanical(model, field=UniformField((10.0, 5.0, 0.0)))
        f = atoms.get_forces(apply_constraint=False)
        orig = np.where(node >= 0, perm[node] if model is b else node, -1)
        results.append((atoms.get_potential_energy(), {int(o): f[i] for i, o in enumerate(orig) if o >= 0}))
    assert results[0][0] == pytest.approx(results[1][0], rel=1e-12)
    for k, v in results[0][1].items():
        assert np.allclose(v, results[1][1][k], rtol=1e-9, atol=1e-12)
