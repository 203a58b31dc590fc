"""Mesh + materials -> lattice model -> ase.Atoms; save/load; bad input named."""
import math

import numpy as np
import pytest
from ase.optimize import LBFGS

from magase import Elastic, Magnet, Mesh, Model, Rigid
from magase.calculators import MagnetoMechanical
from magase.optimize import RigidBodyFilter
from magase.errors import MissingGroupError, ModelError, NonFiniteError, ParameterError

from conftest import gmsh_two_blocks, perturbed, two_block_materials


def test_regular_springs_interior_full_boundary_half(block_mesh):
    E, h = 3.0, 1.5
    model = Model.from_mesh(block_mesh, two_block_materials(E=E, h=h))
    k = math.sqrt(3) / 4 * E * h
    assert set(np.round(model.bond_k / k, 12)) == {0.5, 1.0}
    # a bond is half-strength exactly when it lies on a boundary (of the elastic part)
    m = block_mesh
    ela = m.triangles_of("ela")
    count = np.bincount(m.edge_of_tri[ela].ravel(), minlength=len(m.edges))
    half = {tuple(e) for e in m.edges[count == 1].tolist()}
    node = model.mesh_node
    for (i, j), kb in zip(model.bonds, model.bond_k):
        key = tuple(sorted((node[i], node[j])))
        assert (kb == pytest.approx(k / 2)) == (key in half)


def test_springs_on_every_loop_including_holes():
    mesh = gmsh_two_blocks(hole=0.3)
    model = Model.from_mesh(mesh, two_block_materials())
    k = math.sqrt(3) / 4 * 3.0 * 1.5
    hole_nodes = set(mesh.loops[0].tolist()) ^ set(mesh.loops[1].tolist())
    inner = min(mesh.loops, key=len)
    on_hole = set(inner.tolist())
    node = model.mesh_node
    hole_bonds = [kb for (i, j), kb in zip(model.bonds, model.bond_k)
                  if node[i] in on_hole and node[j] in on_hole]
    assert len(hole_bonds) == len(inner) and np.allclose(hole_bonds, k / 2)
    assert hole_nodes


def test_area_weighted_springs_give_the_continuum_dilation_energy(block_mesh):
    """Every triangle, regular or not: U = (3/2) E h A eps^2 for a uniform dilation eps."""
    E, h, eps = 3.0, 1.5, 1e-3
    mats = {g: Elastic(E=E, thickness=h) for g in block_mesh.groups}
    model = Model.from_mesh(block_mesh, mats, springs="area")
    atoms = model.to_atoms()
    atoms.calc = MagnetoMechanical(model, terms=("springs",))
    atoms.set_positions(atoms.positions * (1 + eps), apply_constraint=False)
    U = atoms.get_potential_energy()
    assert U == pytest.approx(1.5 * E * h * block_mesh.areas.sum() * eps**2, rel=1e-9)
    # the regular rule is only right for equilateral triangles: it differs on this mesh
    reg = Model.from_mesh(block_mesh, mats)
    a2 = reg.to_atoms()
    a2.calc = MagnetoMechanical(reg, terms=("springs",))
    a2.set_positions(a2.positions * (1 + eps), apply_constraint=False)
    assert a2.get_potential_energy() != pytest.approx(U, rel=1e-3)


def test_masses_bodies_and_interior_nodes(block_mesh):
    mats = two_block_materials()
    full = Model.from_mesh(block_mesh, mats, keep_interior=True)
    lean = Model.from_mesh(block_mesh, mats)
    assert lean.n_atoms < full.n_atoms
    # total mass is the mesh's: area x thickness x density over every part
    expect = sum(block_mesh.group_area(g) * m.thickness * m.density for g, m in mats.items())
    assert lean.masses.sum() == pytest.approx(expect, rel=1e-12)
    for k in range(2):
        for model in (lean, full):
            idx = np.flatnonzero(model.body == k)
            w = model.masses[idx]
            c = (w[:, None] * model.positions[idx]).sum(0) / w.sum()
            I = (w * ((model.positions[idx] - c) ** 2).sum(1)).sum()
            if model is full:
                I_full, M_full = I, w.sum()
        idx = np.flatnonzero(lean.body == k)
        w = lean.masses[idx]
        c = (w[:, None] * lean.positions[idx]).sum(0) / w.sum()
        assert w.sum() == pytest.approx(M_full, rel=1e-9)
        assert (w * ((lean.positions[idx] - c) ** 2).sum(1)).sum() == pytest.approx(I_full, rel=2e-2)
    # one magnet site per magnet, at the disk centre, carrying the moment
    assert len(lean.magnets) == 2
    assert np.allclose(np.abs(lean.positions[lean.magnets, 0]), 6.0 + 1.5, atol=1e-3)
    assert np.allclose(lean.dipole[lean.magnets], [[5e-3, 0, 0]] * 2)
    # no spring inside a rigid body
    b = lean.body[lean.bonds]
    assert not ((b[:, 0] >= 0) & (b[:, 0] == b[:, 1])).any()


def test_magnet_moment_from_magnetization(block_mesh):
    mats = two_block_materials()
    mats["M1"] = Magnet("left", 1.5, magnetization=945e3, direction=(0, 1, 0))
    model = Model.from_mesh(block_mesh, mats)
    area = block_mesh.group_area("M1")
    site = model.magnets[model.body[model.magnets] == 0][0]
    assert model.dipole[site] == pytest.approx([0, 945e3 * area * 1.5 * 1e-9, 0], rel=1e-12)


def test_atoms_arrays(block_model):
    atoms = block_model.to_atoms()
    for name in ("body", "dipole", "boundary", "radius", "part", "dipole_angle"):
        assert name in atoms.arrays
    assert np.array_equal(atoms.get_masses(), block_model.masses)
    assert (atoms.arrays["radius"][atoms.arrays["boundary"] == 1] > 0).all()
    assert np.abs(atoms.positions[:, 2]).max() == 0


def test_save_load_round_trip(block_model, tmp_path):
    block_model.set_body_dof("right", ("x", True))
    path = tmp_path / "m.npz"
    block_model.save(path)
    back = Model.load(path)
    assert back.body_dof == {"right": ("x", True)}
    assert back.body_names == block_model.body_names and back.part_names == block_model.part_names
    atoms = perturbed(block_model.to_atoms(), seed=9)
    atoms.calc = MagnetoMechanical(block_model)
    b = back.to_atoms()
    b.set_positions(atoms.positions, apply_constraint=False)
    b.calc = MagnetoMechanical(back)
    assert b.get_potential_energy() == atoms.get_potential_energy()
    assert np.array_equal(b.get_forces(), atoms.get_forces())


def test_unloaded_scene_relaxes_to_zero_energy_and_force(block_mesh):
    mats = {g: (Elastic(3.0, 1.5) if g == "ela" else Rigid("left" if g in ("C1", "M1") else "right", 1.5))
            for g in block_mesh.groups}
    model = Model.from_mesh(block_mesh, mats)
    atoms = perturbed(model.to_atoms(), scale=0.05, seed=2)
    atoms.calc = MagnetoMechanical(model)
    assert atoms.get_potential_energy() > 1e-4
    assert LBFGS(RigidBodyFilter(atoms), logfile=None, maxstep=0.05).run(fmax=1e-9, steps=3000)
    assert atoms.get_potential_energy() < 1e-15
    assert np.abs(atoms.get_forces()).max() < 1e-9


def test_bad_materials_are_named(block_mesh):
    mats = two_block_materials()
    with pytest.raises(MissingGroupError, match="wing"):
        Model.from_mesh(block_mesh, {**mats, "wing": Elastic(1, 1)})
    del mats["C2"]
    with pytest.raises(ModelError, match="C2"):
        Model.from_mesh(block_mesh, mats)
    mats = two_block_materials()
    mats["ela"] = Elastic(E=-1.0, thickness=1.5)
    with pytest.raises(ModelError, match="'ela'.*E"):
        Model.from_mesh(block_mesh, mats)
    mats = two_block_materials()
    mats["M1"] = Magnet("left", 1.5)
    with pytest.raises(ModelError, match="M1"):
        Model.from_mesh(block_mesh, mats)
    mats = two_block_materials()
    mats["C1"] = Rigid("right", 1.5)  # the left case would touch the left magnet's body
    with pytest.raises(ModelError, match="belongs to two rigid bodies"):
        Model.from_mesh(block_mesh, mats)


def test_bad_arrays_are_named(block_model):
    kw = {k: getattr(block_model, k).copy() for k in ("positions", "masses", "body", "bonds", "bond_k", "bond_r0")}
    bad = dict(kw)
    bad["bond_k"] = kw["bond_k"].copy()
    bad["bond_k"][5] = -1
    with pytest.raises(ModelError, match="bond 5"):
        Model(**bad, body_names=block_model.body_names)
    bad = dict(kw)
    bad["bonds"] = kw["bonds"].copy()
    bad["bonds"][3] = [0, 10**6]
    with pytest.raises(ModelError, match="bond 3"):
        Model(**bad, body_names=block_model.body_names)
    bad = dict(kw)
    dip = np.zeros((len(kw["masses"]), 3))
    el = int(np.flatnonzero(kw["body"] < 0)[0])
    dip[el] = [0.1, 0, 0]
    with pytest.raises(ModelError, match=f"atom {el}"):
        Model(**kw, dipole=dip, body_names=block_model.body_names)


def test_non_finite_positions_raise_before_an_optimizer_sees_them(block_model):
    atoms = block_model.to_atoms()
    atoms.calc = MagnetoMechanical(block_model)
    p = atoms.positions.copy()
    p[17, 0] = np.nan
    atoms.set_positions(p, apply_constraint=False)
    with pytest.raises(NonFiniteError, match="atom 17"):
        atoms.get_forces()


def test_dipole_on_an_elastic_atom_is_refused(block_model):
    atoms = block_model.to_atoms()
    atoms.calc = MagnetoMechanical(block_model)
    el = int(np.flatnonzero(block_model.body < 0)[0])
    atoms.arrays["dipole"][el] = [0.0, 0.1, 0.0]
    with pytest.raises(ParameterError, match=f"atom {el}"):
        atoms.get_potential_energy()


def test_a_group_of_separate_magnets_gives_one_body_and_one_dipole_each(block_mesh):
    """Both disks in one group 'M', both cases in one group 'C', all one body name: two bodies."""
    m = block_mesh
    tg = m.tri_group.copy()
    tg[np.isin(tg, [m.groups["M1"], m.groups["M2"]])] = 10
    tg[np.isin(tg, [m.groups["C1"], m.groups["C2"]])] = 11
    mesh = Mesh.from_arrays(m.points, m.triangles, tg, {"ela": m.groups["ela"], "M": 10, "C": 11})
    model = Model.from_mesh(mesh, {"ela": Elastic(3.0, 1.5), "C": Rigid("end", 1.5),
                                   "M": Magnet("end", 1.5, moment=5e-3)})
    assert model.body_names == ["end#1", "end#2"] or sorted(model.body_names) == ["end#1", "end#2"]
    assert len(model.magnets) == 2
    assert sorted(model.body[model.magnets].tolist()) == [0, 1]
    # numbered by centroid: #1 is the left one here (same y, smaller x)
    assert model.positions[model.magnets][np.argsort(model.body[model.magnets])][0, 0] < 0
