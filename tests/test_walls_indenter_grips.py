"""Walls, the cylindrical indenter and grips: closed forms, gradients, motion, reactions, bad inputs."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from magase.calculators.base import State
from magase.calculators.indenter import CylindricalIndenter
from magase.calculators.walls import HarmonicWall, SoftWall
from magase.errors import MissingGroupError, ParameterError
from magase.grips import Grip


def stand_in(pos, part=None, part_names=None):
    n = len(pos)
    return SimpleNamespace(positions=np.asarray(pos, float), body=np.full(n, -1), body_names=[],
                           part=np.zeros(n, int) if part is None else np.asarray(part),
                           part_names={0: "ela"} if part_names is None else part_names)


def evaluate(term, pos):
    pos = np.ascontiguousarray(pos, float)
    state = State(positions=pos, dipoles=np.zeros((len(pos), 3)), velocities=None,
                  forces=np.zeros((len(pos), 2)), torques=np.zeros(len(pos)), magnets=np.zeros(0, int))
    return term.compute(state), state.forces


def fd_forces(term, pos, h=1e-6):
    out = np.zeros_like(pos)
    for i in range(len(pos)):
        for k in range(2):
            p = pos.copy()
            p[i, k] += h
            ep = evaluate(term, p)[0]
            p[i, k] -= 2 * h
            out[i, k] = -(ep - evaluate(term, p)[0]) / (2 * h)
    return out


def random_points(n=40, seed=0):
    return np.random.default_rng(seed).uniform(-2, 2, (n, 2))


# ---------------------------------------------------------------- walls
def test_harmonic_wall_closed_form_and_reaction():
    # wall y = 1 keeping atoms below it (normal -y), k = 3 N/mm: U = k pen^2, F = 2 k pen
    w = HarmonicWall((0.0, 1.0), (0.0, -1.0), 3.0)
    pos = np.array([[0.0, 1.2], [5.0, 0.5], [1.0, 1.05]])
    w.bind(stand_in(pos))
    e, f = evaluate(w, pos)
    assert e == pytest.approx(3.0 * (0.2**2 + 0.05**2), rel=1e-12)
    assert f == pytest.approx(np.array([[0, -1.2], [0, 0], [0, -0.3]]), rel=1e-12)
    r = w.results()
    assert r["wall_reaction"] == pytest.approx(-f.sum(0)) and r["wall_count"] == 2
    # a cutoff moves the onset out to s = c
    w2 = HarmonicWall((0.0, 1.0), (0.0, -1.0), 3.0, cutoff=0.6)
    w2.bind(stand_in(pos))
    assert evaluate(w2, pos)[0] == pytest.approx(3.0 * (0.8**2 + 0.1**2 + 0.65**2), rel=1e-12)


@pytest.mark.parametrize("wall", [HarmonicWall((0.3, -0.2), (1.0, 2.0), 2.5, cutoff=0.4),
                                  SoftWall((0.3, -0.2), (1.0, 2.0), 0.7, cutoff=1.5)])
def test_wall_forces_are_minus_energy_gradient(wall):
    pos = random_points()
    wall.bind(stand_in(pos))
    e, f = evaluate(wall, pos)
    assert wall.results()["wall_count"] > 5
    assert np.abs(f - fd_forces(wall, pos)).max() < 1e-6 * np.abs(f).max()


def test_soft_wall_profile():
    A, c = 0.5, 2.0
    w = SoftWall((0.0, 0.0), (1.0, 0.0), A, cutoff=c)
    s = np.array([-0.3, 0.0, 0.5, 1.0, 1.999999, 2.0, 3.0])
    pos = np.stack([s, np.zeros_like(s)], 1)
    w.bind(stand_in(pos))
    e, f = evaluate(w, pos)
    expect = np.where(s <= 0, 2 * A, np.where(s < c, A * (1 + np.cos(np.pi * s / c)), 0.0))
    assert e == pytest.approx(expect.sum(), rel=1e-12)
    assert f[:, 0] == pytest.approx(np.where((s > 0) & (s < c), A * np.pi / c * np.sin(np.pi * s / c), 0),
                                    abs=1e-12)
    assert f[3, 0] == pytest.approx(np.pi * A / c)  # the largest push, at half the range
    assert abs(f[4, 0]) < 1e-5 and f[0, 0] == 0.0  # zero at both ends: continuous


def test_moving_wall_and_atom_selection():
    pos = np.array([[0.0, 0.0], [0.0, 0.5], [0.0, 0.9]])
    model = stand_in(pos, part=[1, 0, 1], part_names={0: "ela", 1: "C1"})
    w = HarmonicWall((0.0, 2.0), (0.0, -1.0), 1.0, atoms="C1", velocity=(0.0, -0.1))
    w.bind(model)
    assert w.idx.tolist() == [0, 2]
    key0 = w.state_key()
    assert evaluate(w, pos)[0] == 0.0
    w.set_time(15.0)  # now at y = 0.5: only atom 2 (C1, y = 0.9) is past it; atom 1 is not selected
    assert w.position.tolist() == pytest.approx([0.0, 0.5]) and w.state_key() != key0
    e, f = evaluate(w, pos)
    assert e == pytest.approx(0.4**2) and f[1].tolist() == [0, 0]
    assert w.results()["wall_position"] == pytest.approx([0.0, 0.5])
    w.position = (0.0, -1.0)  # a protocol may also place it by hand
    assert evaluate(w, pos)[0] == pytest.approx(1.0**2 + 1.9**2)
    with pytest.raises(MissingGroupError, match="C2"):
        HarmonicWall((0, 0), (0, 1), 1.0, atoms="C2").bind(model)


def test_wall_bad_inputs():
    with pytest.raises(ParameterError, match=r"stiffness.*-2"):
        HarmonicWall((0, 0), (0, 1), -2.0)
    with pytest.raises(ParameterError, match="normal"):
        HarmonicWall((0, 0), (0, 0), 1.0)
    with pytest.raises(ParameterError, match="cutoff"):
        SoftWall((0, 0), (0, 1), 1.0, cutoff=0.0)
    with pytest.raises(ParameterError, match="position"):
        HarmonicWall((0, np.nan), (0, 1), 1.0)
    with pytest.raises(ParameterError, match=r"atom index 7"):
        HarmonicWall((0, 0), (0, 1), 1.0, atoms=[7]).bind(stand_in(np.zeros((3, 2))))


# ---------------------------------------------------------------- indenter
def test_indenter_closed_form():
    K, R = 2.0, 1.5
    ind = CylindricalIndenter((1.0, 1.0), R, K)
    pos = np.array([[1.0, 2.0], [1.0 + 3.0, 1.0], [1.3, 0.6]])  # r = 1, 3, 0.5
    ind.bind(stand_in(pos))
    e, f = evaluate(ind, pos)
    assert e == pytest.approx(K / 3 * (0.5**3 + 1.0**3), rel=1e-12)
    assert f[0] == pytest.approx([0.0, K * 0.5**2], rel=1e-12)  # radially outward, K (R - r)^2
    assert f[2] == pytest.approx(K * 1.0 * np.array([0.3, -0.4]) / 0.5, rel=1e-12)
    assert f[1].tolist() == [0.0, 0.0]
    assert ind.results()["indenter_reaction"] == pytest.approx(-f.sum(0)) and ind.results()["indenter_count"] == 2


def test_indenter_gradient_and_smooth_rim():
    ind = CylindricalIndenter((0.2, -0.1), 1.3, 5.0)
    pos = random_points(seed=1)
    ind.bind(stand_in(pos))
    e, f = evaluate(ind, pos)
    assert ind.results()["indenter_count"] > 5
    assert np.abs(f - fd_forces(ind, pos)).max() < 1e-6 * np.abs(f).max()
    for eps in (1e-3, 1e-6):  # F = K eps^2 just inside the rim
        p = pos.copy()
        p[0] = [0.2 + 1.3 - eps, -0.1]
        assert evaluate(ind, p)[1][0, 0] == pytest.approx(5.0 * eps**2, rel=1e-6)
    with pytest.raises(ParameterError, match="positions of 1 atoms"):
        evaluate(ind, pos[:1])


def test_indenter_path_and_velocity():
    pos = np.array([[0.0, 0.0]])
    up = CylindricalIndenter((0.0, -7.0), 7.0, 1.0, velocity=(0.0, 0.5))
    up.bind(stand_in(pos))
    key = up.state_key()
    up.set_time(2.0)
    assert up.center.tolist() == [0.0, -6.0] and up.state_key() != key
    assert evaluate(up, pos)[0] == pytest.approx(1.0**3 / 3)
    path = CylindricalIndenter((0, 0), 7.0, 1.0, path=lambda t: (np.sin(t), -7.0 + t))
    path.set_time(1.0)
    assert path.center == pytest.approx([np.sin(1.0), -6.0])


def test_indenter_bad_inputs():
    with pytest.raises(ParameterError, match=r"radius.*got 0"):
        CylindricalIndenter((0, 0), 0.0, 1.0)
    with pytest.raises(ParameterError, match=r"stiffness.*-1"):
        CylindricalIndenter((0, 0), 1.0, -1.0)
    with pytest.raises(ParameterError, match="path"):
        CylindricalIndenter((0, 0), 1.0, 1.0, path=3.0)


# ---------------------------------------------------------------- grips (with the core model)
def chain(n=5, k=1.0, body=None):
    from magase import Model

    pos = np.stack([np.arange(n, dtype=float), np.zeros(n)], 1)
    bonds = np.stack([np.arange(n - 1), np.arange(1, n)], 1)
    return Model(positions=pos, masses=np.full(n, 1e-3), body=np.full(n, -1) if body is None else body,
                 bonds=bonds, bond_k=np.full(n - 1, k), bond_r0=np.ones(n - 1))


def relax(atoms, fmax=1e-9):
    from ase.optimize import LBFGS

    assert LBFGS(atoms, maxstep=0.1, alpha=10.0, logfile=None).run(fmax=fmax, steps=500)


def test_grips_stretch_a_chain_and_report_the_tension():
    from magase.calculators import MagnetoMechanical

    model = chain()
    atoms = model.to_atoms()
    atoms.calc = MagnetoMechanical(model, terms=("springs",))
    left = Grip.from_model(model, [0], name="left").attach(atoms)
    right = Grip.from_model(model, [4], name="right").attach(atoms)
    right.displacement = np.array([0.4, 0.0])
    atoms.set_positions(atoms.positions)  # let the grips place their atoms
    relax(atoms)
    assert atoms.positions[4, :2].tolist() == [4.4, 0.0] and atoms.positions[0, :2].tolist() == [0.0, 0.0]
    assert atoms.positions[:, 0] == pytest.approx(np.arange(5) * 1.1, abs=1e-8)
    T = 2 * 1.0 * 0.1  # U = k (r - r0)^2 per bond
    assert right.get_reaction(atoms) == pytest.approx([T, 0.0], abs=1e-8)
    assert left.get_reaction(atoms) == pytest.approx([-T, 0.0], abs=1e-8)


def test_line_grip_slides_and_reacts_across_the_line():
    from magase.calculators import MagnetoMechanical

    model = chain(2)
    atoms = model.to_atoms()
    atoms.calc = MagnetoMechanical(model, terms=("springs",))
    Grip([0], reference=[[0.0, 0.0]]).attach(atoms)
    roller = Grip([1], reference=[[1.5, 0.3]], direction=(1.0, 0.0)).attach(atoms)
    atoms.set_positions(atoms.positions)
    relax(atoms)
    assert atoms.positions[1, :2] == pytest.approx([np.sqrt(1 - 0.09), 0.3], abs=1e-8)
    # reaction: only across the line; the part along it is free
    forces = np.array([[0, 0, 0], [2.0, -3.0, 0.0]])
    assert roller.get_reaction(atoms, forces) == pytest.approx([0.0, 3.0])


def test_rigid_line_grip_moves_a_body_as_one():
    from magase.calculators import MagnetoMechanical

    # atoms 0 (fixed) -- spring -- body {1, 2}; the body may only translate along x
    model = chain(3, body=np.array([-1, 0, 0]))
    model.bond_r0[0] = 0.5  # the spring pushes the body away along x
    atoms = model.to_atoms()
    atoms.calc = MagnetoMechanical(model, terms=("springs",))
    Grip([0], reference=[[0.0, 0.0]]).attach(atoms)
    slide = Grip.from_model(model, "body0", direction=(1.0, 0.0), rigid=True, displacement=(0.0, 0.2))
    slide.attach(atoms)
    atoms.set_positions(atoms.positions)
    assert atoms.positions[1:, 1].tolist() == [0.2, 0.2]
    relax(atoms)
    p = atoms.positions[:, :2]
    assert p[1, 1] == pytest.approx(0.2) and p[2, 1] == pytest.approx(0.2)  # no rotation
    assert p[2, 0] - p[1, 0] == pytest.approx(1.0)  # still rigid
    assert np.hypot(*p[1]) == pytest.approx(0.5, abs=1e-7)  # the spring relaxed by sliding
    mom = np.array([[0, 0, 0], [1.0, 2.0, 0], [3.0, -1.0, 0]]) * 1e-3
    slide.adjust_momenta(atoms, mom)
    assert mom[1:, :2] == pytest.approx(np.array([[2e-3, 0.0], [2e-3, 0.0]]))  # common velocity along x


def test_grip_in_md_holds_and_moves():
    from ase.md.verlet import VelocityVerlet

    from magase.calculators import MagnetoMechanical

    model = chain()
    atoms = model.to_atoms()
    atoms.calc = MagnetoMechanical(model, terms=("springs",))
    held = Grip.from_model(model, [0, 1]).attach(atoms)
    pull = Grip.from_model(model, [4], velocity=(0.01, 0.0)).attach(atoms)
    atoms.set_velocities(np.random.default_rng(0).normal(0, 0.01, (5, 3)) * [1, 1, 0])
    md = VelocityVerlet(atoms, timestep=0.01)
    for step in range(1, 51):
        pull.set_time(step * 0.01)
        md.run(1)
        assert atoms.positions[:2, :2].tolist() == [[0.0, 0.0], [1.0, 0.0]]
        assert atoms.get_velocities()[:2].tolist() == [[0.0] * 3] * 2
    assert atoms.positions[4, 0] == pytest.approx(4.0 + 0.5 * 0.01)
    assert atoms.get_velocities()[4, :2] == pytest.approx([0.01, 0.0])
    assert held.get_removed_dof(atoms) == 4


def test_grip_copy_todict_and_index_shuffle():
    from ase import Atoms

    g = Grip([1, 3], reference=[[1, 0], [3, 0]], direction=(0, 2), displacement=(0.1, 0), name="g")
    c = g.copy()
    assert c is not g and c.todict() == g.todict() and c.direction.tolist() == [0.0, 1.0]
    atoms = Atoms("H5", positions=np.zeros((5, 3)))
    atoms.set_constraint(g)
    sub = atoms[1:]  # atom 1 -> 0, atom 3 -> 2
    assert sub.constraints[0].index.tolist() == [0, 2]
    assert sub.constraints[0].reference.tolist() == [[1, 0], [3, 0]]
    assert atoms.copy().constraints[0].index.tolist() == [1, 3]


def test_grip_bad_inputs():
    with pytest.raises(ParameterError, match="grip on no nodes"):
        Grip([])
    model = chain(3)
    with pytest.raises(ParameterError, match="grip on no nodes"):
        Grip.from_model(model, np.zeros(3, bool))
    with pytest.raises(ParameterError, match="direction"):
        Grip([0], direction=(0.0, 0.0))
    with pytest.raises(ParameterError, match="rigid=True needs a direction"):
        Grip([0], rigid=True)
    with pytest.raises(ParameterError, match=r"reference.*\(2, 2\)"):
        Grip([0, 1], reference=[[0.0, 0.0]])
    with pytest.raises(ParameterError, match="atom 1 is gripped twice"):
        Grip([1, 1])


def test_wall_and_indenter_in_the_calculator():
    from magase.calculators import MagnetoMechanical

    model = chain()
    atoms = model.to_atoms()
    wall = HarmonicWall((0.0, 1.0), (0.0, -1.0), 2.0, velocity=(0.0, -0.5))
    ind = CylindricalIndenter((2.0, -2.0), 2.1, 1.0)
    atoms.calc = MagnetoMechanical(model, terms=("springs", wall, ind))
    assert atoms.get_potential_energy() == pytest.approx(1.0 / 3 * 0.1**3)  # atom 2 is 0.1 inside
    wall.set_time(3.0)  # the wall comes down to y = -0.5 without the atoms moving: recompute
    e = atoms.get_potential_energy()
    assert e == pytest.approx(5 * 2.0 * 0.5**2 + 1.0 / 3 * 0.1**3)
    res = atoms.calc.results
    assert res["wall_reaction"] == pytest.approx([0.0, 5 * 2 * 2.0 * 0.5])
    assert res["indenter_reaction"] == pytest.approx([0.0, -1.0 * 0.1**2])
    assert res["term_energies"]["wall"] == pytest.approx(5 * 2.0 * 0.5**2)
    ind.center = (2.0, -10.0)
    assert atoms.get_potential_energy() == pytest.approx(5 * 2.0 * 0.5**2)
    f = atoms.get_forces()
    assert f[:, 1] == pytest.approx(np.full(5, -2 * 2.0 * 0.5))


def test_md_timestep_limit_counts_the_indenter():
    """The indenter's stiffness bound enters the MD time-step limit (its K used to shadow the method,
    so any MD run with an indenter failed in ``stable_timestep``)."""
    from magase.calculators import MagnetoMechanical
    from magase.solvers.md import stable_timestep

    model = chain()
    atoms = model.to_atoms()
    atoms.calc = MagnetoMechanical(model, terms=("springs",))
    free = stable_timestep(atoms)
    ind = CylindricalIndenter((2.0, -2.0), 2.1, 50.0)
    atoms.calc = MagnetoMechanical(model, terms=("springs", ind))
    with_indenter = stable_timestep(atoms)
    assert np.isfinite(with_indenter) and 0 < with_indenter < free
    assert ind.stiffness(SimpleNamespace(positions=atoms.positions[:, :2]))[0] == pytest.approx(2 * 50.0 * 2.1)


def test_attach_takes_the_reference_so_a_start_set_by_hand_is_not_added_to_the_displacement():
    """The stability map's strip was compressed by hand, then its grip moved by the same amount: with the
    reference taken at the first act the pull doubled (1.2 mm for a stated 0.6). attach() takes it now."""
    from protocol_models import clamped_strip
    model, atoms, left, right = clamped_strip(nx=11, ny=3)
    rest = atoms.positions.copy()
    squeezed = rest.copy()
    squeezed[:, 0] *= 0.98
    atoms.set_positions(squeezed, apply_constraint=False)
    right.displacement = np.array([-0.5, 0.0])
    atoms.set_positions(atoms.get_positions(), apply_constraint=True)
    np.testing.assert_allclose(atoms.positions[right.index, 0], rest[right.index, 0] - 0.5, atol=1e-12)
    np.testing.assert_allclose(atoms.positions[left.index, :2], rest[left.index, :2], atol=1e-12)
    late = Grip(right.index, name="by hand")  # added with set_constraint: its reference is its first act's
    atoms.set_constraint([late])
    before = atoms.positions.copy()
    atoms.set_positions(squeezed, apply_constraint=True)
    np.testing.assert_allclose(late.reference, before[right.index, :2])
