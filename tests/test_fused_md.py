"""FusedViscousVerlet: the compiled K-step loop gives ViscousVerlet's trajectory and keeps ASE's observers."""
from __future__ import annotations

import numpy as np
import pytest

from magase.analysis import rigid_fix
from magase.calculators import Contact, Dipoles, MagnetoMechanical, Springs, UniformField
from magase.errors import ParameterError
from magase.grips import Grip
from magase.solvers.damped import ViscousVerlet
from magase.solvers.fused import FusedViscousVerlet
from magase.solvers.md import BlowUpError
from magase.structures import square_lattice


@pytest.fixture(scope="module")
def lattice():
    return square_lattice(lc=1.0)


def lattice_atoms(model, dof=None):
    atoms = model.to_atoms()
    atoms.calc = MagnetoMechanical(model, terms=[Springs(), Dipoles(25.0)], field=UniformField((0.0, -80.0, 0.0)))
    if dof is not None:  # first magnet slides on x only, second may not turn
        fix = rigid_fix(atoms)
        fix.set_dof(fix.names[0], "x")
        fix.set_dof(fix.names[1], "translate")
    return atoms


def trace(cls, atoms, steps=1000, every=250):
    md = cls(atoms, timestep=1e-4, friction=1.0)
    seen = []
    md.attach(lambda: seen.append((md.nsteps, atoms.positions.copy(), atoms.get_potential_energy())), interval=every)
    md.run(steps)
    return seen, atoms


@pytest.mark.parametrize("dof", [None, "restricted"])
def test_fused_trajectory_equals_viscous_verlet(lattice, dof):
    ref, a0 = trace(ViscousVerlet, lattice_atoms(lattice, dof))
    got, a1 = trace(FusedViscousVerlet, lattice_atoms(lattice, dof))
    assert [s for s, _, _ in got] == [s for s, _, _ in ref] == [0, 250, 500, 750, 1000]
    moved = np.abs(a0.positions[:, :2] - lattice.positions[:, :2]).max()
    assert moved > 1e-3  # the field turned the magnets: a real trajectory, not a resting one
    for (_, p0, e0), (_, p1, e1) in zip(ref, got):
        assert np.abs(p1 - p0).max() <= 1e-12 * max(1.0, np.abs(p0).max())
        assert e1 == pytest.approx(e0, rel=1e-10, abs=1e-14)
    assert np.abs(a1.get_momenta() - a0.get_momenta()).max() <= 1e-12 * np.abs(a0.get_momenta()).max()
    assert np.abs(a1.arrays["dipole"] - a0.arrays["dipole"]).max() < 1e-14


def test_fused_refuses_what_it_cannot_fuse(lattice):
    atoms = lattice.to_atoms()
    atoms.calc = MagnetoMechanical(lattice, terms=["springs"], extra_terms=[Contact(10.0, damping=1.0)])
    with pytest.raises(ParameterError, match="term 'contact'"):  # dissipative contact: not fused
        FusedViscousVerlet(atoms, timestep=1e-4, friction=1.0)
    atoms = lattice_atoms(lattice)
    atoms.set_constraint(list(atoms.constraints) + [Grip([0, 1], name="clamp")])  # after FixRigid
    with pytest.raises(ParameterError, match="grip 'clamp' comes after FixRigid"):
        FusedViscousVerlet(atoms, timestep=1e-4, friction=1.0)
    from ase.constraints import FixAtoms
    atoms = lattice_atoms(lattice)
    atoms.set_constraint([FixAtoms([0])] + list(atoms.constraints))
    with pytest.raises(ParameterError, match="constraint FixAtoms"):
        FusedViscousVerlet(atoms, timestep=1e-4, friction=1.0)


def test_fused_blow_up_is_reported(lattice):
    atoms = lattice_atoms(lattice)
    with pytest.raises(BlowUpError, match="time step"):
        FusedViscousVerlet(atoms, timestep=1.0, friction=0.0).run(2000)


def test_fused_blow_up_keeps_the_last_good_state(lattice):
    atoms = lattice_atoms(lattice)
    md = FusedViscousVerlet(atoms, timestep=0.05, friction=0.0)
    with pytest.raises(BlowUpError):
        md.run(5000)
    assert np.isfinite(atoms.positions).all() and 0 < md.nsteps < 5000


def test_run_md_fuses_where_it_can_with_the_same_result(lattice):
    from magase.solvers import run_md
    a0, a1 = lattice_atoms(lattice), lattice_atoms(lattice)
    r0 = run_md(a0, 1e-4, 400, 1.0, check_every=50, fused=False)
    r1 = run_md(a1, 1e-4, 400, 1.0, check_every=50)
    assert (r0["driver"], r1["driver"]) == ("ViscousVerlet", "FusedViscousVerlet")
    assert np.abs(a1.positions - a0.positions).max() <= 1e-12 * np.abs(a0.positions).max()
    a2 = lattice.to_atoms()
    a2.calc = MagnetoMechanical(lattice, terms=["springs"], extra_terms=[Contact(10.0, damping=1.0)])
    assert run_md(a2, 1e-4, 20, 1.0)["driver"] == "ViscousVerlet"
    with pytest.raises(ParameterError, match="contact"):
        run_md(a2, 1e-4, 20, 1.0, fused=True)


def test_fused_contact_equals_viscous_verlet():
    """The cellular solid pressed by its contact (nodes placed overlapping): the fused loop's
    Verlet list and Hooke forces give ViscousVerlet's trajectory."""
    from magase.structures import cellular_solid
    model = cellular_solid(lc=1.0)

    start = _squeezed_alike(model, Contact(5.0), 0.97, field=UniformField((0.0, 0.0, 50.0)))
    assert start.calc.results["contact_count"] > 0  # the contact acts, not only the springs


def _squeezed_alike(model, term, factor, field=None):
    """``model`` with its springs and ``term``, squeezed along x by ``factor``: ViscousVerlet's and the
    fused loop's trajectories from there agree (600 steps, seen every 200); returns the squeezed start."""
    def make():
        a = model.to_atoms()
        a.calc = MagnetoMechanical(model, terms=["springs"], extra_terms=[term], field=field)
        pos = a.positions.copy()
        pos[:, 0] *= factor
        a.set_positions(pos, apply_constraint=False)
        return a
    ref, _ = trace(ViscousVerlet, make(), steps=600, every=200)
    got, _ = trace(FusedViscousVerlet, make(), steps=600, every=200)
    for (_, p0, e0), (_, p1, e1) in zip(ref, got):
        assert np.abs(p1 - p0).max() <= 1e-12 * max(1.0, np.abs(p0).max())
        assert e1 == pytest.approx(e0, rel=1e-10, abs=1e-14)
    start = make()
    start.get_potential_energy()
    return start


def test_fused_area_guard_equals_viscous_verlet():
    """The cellular solid squeezed to 45 % of its width, so every elastic triangle is below half its
    rest area: the fused loop's area guard gives ViscousVerlet's trajectory (the guard acting, not
    only the springs)."""
    from magase.calculators.area_guard import AreaGuard
    from magase.structures import cellular_solid
    start = _squeezed_alike(cellular_solid(lc=1.0), AreaGuard(2.0), 0.45)
    assert start.calc.results["area_guard_active"] > 0
    assert start.calc.results["term_energies"]["area guard"] > 0


def _gripped(model, kind):
    """The lattice with its bottom row in a grip of ``kind`` and a magnet body held by another,
    both moving: each grip form the fused loop has (held, per-atom line, shared line)."""
    atoms = lattice_atoms(model)
    pos = model.positions
    body = model.body
    bottom = np.flatnonzero((pos[:, 1] < pos[:, 1].min() + 1e-6) & (body < 0))
    fix = rigid_fix(atoms)
    k = 0
    members = fix.bodies.order[fix.bodies.starts[k]:fix.bodies.starts[k + 1]]
    if kind == "held":
        Grip(bottom, name="floor", velocity=(0.0, 2e-3)).attach(atoms)
    elif kind == "line":
        Grip(bottom, name="rollers", direction=(1.0, 0.0), velocity=(0.3e-3, 1e-3)).attach(atoms)
    else:
        Grip(bottom, name="slide", direction=(1.0, 1.0), rigid=True, velocity=(0.0, 1e-3)).attach(atoms)
    Grip(members, name="magnet", displacement=(0.0, 0.0)).attach(atoms)
    return atoms


@pytest.mark.parametrize("kind", ["held", "line", "shared"])
def test_fused_grips_equal_viscous_verlet(lattice, kind):
    """1000 steps with grips whose displacement is ramped between runs (as run_md's load does):
    the fused trajectory is ViscousVerlet's to round-off."""
    def run(cls):
        atoms = _gripped(lattice, kind)
        grips = [c for c in atoms.constraints if isinstance(c, Grip)]
        md = cls(atoms, timestep=1e-4, friction=1.0)
        seen = []
        for chunk in range(4):
            for g in grips:  # the load: the grips move between runs
                g.displacement = g.displacement + np.array([0.0, 2e-3]) if g.name != "magnet" else \
                    g.displacement + np.array([1e-3, 0.0])
            md.run(250)
            seen.append((atoms.positions.copy(), atoms.get_momenta(), atoms.get_potential_energy()))
        return seen, atoms
    ref, a0 = run(ViscousVerlet)
    got, a1 = run(FusedViscousVerlet)
    assert np.abs(a0.positions[:, :2] - lattice.positions[:, :2]).max() > 1e-3
    for (p0, m0, e0), (p1, m1, e1) in zip(ref, got):
        assert np.abs(p1 - p0).max() <= 1e-12 * max(1.0, np.abs(p0).max())
        # momenta are (new - old) m / dt: a round-off change of a position changes them by that / dt
        # (a shared grip sums its atoms in another order than numpy's pairwise sum)
        dx = np.abs(m1 - m0)[:, :2] * 1e-4 / a1.get_masses()[:, None]
        assert dx.max() <= 1e-12 * max(1.0, np.abs(p0).max())
        assert e1 == pytest.approx(e0, rel=1e-10, abs=1e-14)
    g = next(c for c in a1.constraints if isinstance(c, Grip) and c.name != "magnet")
    held = a1.positions[g.index, :2] - (g.reference + g.displacement)
    if kind == "held":
        assert np.abs(held).max() < 1e-12
    else:  # off the line by round-off only
        d = g.direction
        assert np.abs(held[:, 0] * d[1] - held[:, 1] * d[0]).max() < 1e-12


def test_fused_walls_equal_viscous_verlet(lattice):
    """A harmonic floor pressing the bottom row and a soft ceiling over the top, both moved between
    runs (as a protocol's load moves them): 1000 fused steps give ViscousVerlet's trajectory."""
    from magase.calculators import HarmonicWall, SoftWall
    lo, hi = lattice.positions[:, 1].min(), lattice.positions[:, 1].max()

    def make():
        atoms = lattice.to_atoms()
        walls = [HarmonicWall((0.0, lo + 0.2), (0.0, 1.0), 5.0, name="floor"),
                 SoftWall((0.0, hi + 0.1), (0.0, -1.0), 1e-3, 0.5, name="ceiling")]
        atoms.calc = MagnetoMechanical(lattice, terms=[Springs(), Dipoles(25.0)], extra_terms=walls,
                                       field=UniformField((0.0, -80.0, 0.0)))
        return atoms, walls

    def run(cls):
        atoms, walls = make()
        md = cls(atoms, timestep=1e-4, friction=1.0)
        seen = []
        for chunk in range(4):
            walls[0].position = walls[0].position + np.array([0.0, 0.05])
            walls[1].position = walls[1].position - np.array([0.0, 0.05])
            md.run(250)
            seen.append((atoms.positions.copy(), atoms.get_potential_energy(),
                         atoms.calc.results["floor_count"], atoms.calc.results["ceiling_count"]))
        return seen
    ref, got = run(ViscousVerlet), run(FusedViscousVerlet)
    assert ref[-1][2] > 0 and ref[-1][3] > 0  # both walls act
    for (p0, e0, _, _), (p1, e1, _, _) in zip(ref, got):
        assert np.abs(p1 - p0).max() <= 1e-12 * max(1.0, np.abs(p0).max())
        assert e1 == pytest.approx(e0, rel=1e-10, abs=1e-14)
