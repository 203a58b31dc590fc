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
    Grip([0, 1], name="clamp").attach(atoms)
    with pytest.raises(ParameterError, match="constraint Grip"):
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

    def make():
        a = model.to_atoms()
        a.calc = MagnetoMechanical(model, terms=["springs"], extra_terms=[Contact(5.0)],
                                   field=UniformField((0.0, 0.0, 50.0)))
        pos = a.positions.copy()
        pos[:, 0] *= 0.97  # squeeze: the holes' boundary nodes come within reach
        a.set_positions(pos, apply_constraint=False)
        return a
    ref, a0 = trace(ViscousVerlet, make(), steps=600, every=200)
    got, a1 = trace(FusedViscousVerlet, make(), steps=600, every=200)
    start = make()
    start.get_potential_energy()
    assert start.calc.results["contact_count"] > 0  # the contact acts, not only the springs
    for (_, p0, e0), (_, p1, e1) in zip(ref, got):
        assert np.abs(p1 - p0).max() <= 1e-12 * max(1.0, np.abs(p0).max())
        assert e1 == pytest.approx(e0, rel=1e-10, abs=1e-14)
