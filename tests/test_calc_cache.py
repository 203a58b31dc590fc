"""The calculator's cache never returns a result for other positions, moments or parameters.

Random edits of every kind the result depends on (one atom's position anywhere in the array, a
magnet's moment, a body's synced angle, the field, a replaced array) are each followed by an
evaluation that must equal, bit for bit, a fresh calculator's on a copy of the same state; an
unchanged state must be served from the cache; bad states raise and leave no stale snapshot.
"""
from __future__ import annotations

import numpy as np
import pytest

from magase.calculators import Dipoles, MagnetoMechanical, Springs, UniformField
from magase.errors import NonFiniteError, ParameterError
from magase.structures import square_lattice


@pytest.fixture(scope="module")
def lattice():
    return square_lattice(lc=1.0)


def make_calc(model, B=(0.0, -80.0, 0.0)):
    return MagnetoMechanical(model, terms=[Springs(), Dipoles(25.0)], field=UniformField(B))


def fresh(model, atoms, B):
    a = atoms.copy()
    a.calc = make_calc(model, B)
    return a.get_potential_energy(), a.get_forces()


def test_random_edits_are_never_stale(lattice):
    rng = np.random.default_rng(7)
    atoms = lattice.to_atoms()
    atoms.calc = calc = make_calc(lattice)
    B = (0.0, -80.0, 0.0)
    body = atoms.arrays["body"]
    sites = np.flatnonzero(np.abs(lattice.dipole).sum(1) > 0)
    kinds = ["last", "any", "moment", "angle", "field", "same", "new-array", "free-angle"]
    seen = set()
    for it in range(60):
        kind = kinds[it % len(kinds)] if it < len(kinds) else rng.choice(kinds)
        seen.add(kind)
        before = calc.results
        if kind == "last":  # only the last coordinate differs: the comparison must reach the end
            atoms.positions[-1, 1] += 1e-7
        elif kind == "any":
            atoms.positions[rng.integers(len(atoms)), rng.integers(2)] += rng.normal(0, 1e-4)
        elif kind == "moment":
            atoms.arrays["dipole"][rng.choice(sites), :2] *= -1.0
        elif kind == "angle":  # the angle the moment is synced to: the moment turns by the change
            atoms.arrays["dipole_angle"][rng.choice(sites)] += 0.3
        elif kind == "field":
            B = (rng.normal(0, 50), rng.normal(0, 50), 0.0)
            calc.term("field").field = UniformField(B)
        elif kind == "new-array":  # the same values in a new array: any answer but a wrong one
            atoms.arrays["dipole"] = atoms.arrays["dipole"].copy()
        elif kind == "free-angle":  # angles of atoms in no body are never read
            atoms.arrays["dipole_angle"][rng.choice(np.flatnonzero(body < 0))] += 1.0
        e, f = atoms.get_potential_energy(), atoms.get_forces()
        if kind in ("same", "free-angle"):
            assert calc.results is before  # served from the cache
        e0, f0 = fresh(lattice, atoms, B)
        assert e == e0, (it, kind)
        assert np.array_equal(f, f0), (it, kind)
    assert seen == set(kinds)


def test_bad_states_raise_and_leave_nothing_stale(lattice):
    atoms = lattice.to_atoms()
    atoms.calc = make_calc(lattice)
    e0 = atoms.get_potential_energy()
    free = int(np.flatnonzero(atoms.arrays["body"] < 0)[-1])
    atoms.arrays["dipole"][free] = (0.0, 0.01, 0.0)  # positions unchanged: the moment alone must be seen
    with pytest.raises(ParameterError, match=f"atom {free} carries a dipole"):
        atoms.get_potential_energy()
    atoms.arrays["dipole"][free] = 0.0
    assert atoms.get_potential_energy() == e0
    x = atoms.positions[-1, 0]
    atoms.positions[-1, 0] = np.nan
    with pytest.raises(NonFiniteError, match=f"atom {len(atoms) - 1}"):
        atoms.get_forces()
    atoms.positions[-1, 0] = x
    assert atoms.get_potential_energy() == e0
    atoms.positions[3, 0] += 1e-3
    assert atoms.get_potential_energy() != e0


def test_moments_and_angles_written_back_match_the_bodies(lattice):
    """After an evaluation the atoms' moments are those the calculation used (turned with the
    bodies), and a second calculator reading them agrees without turning anything."""
    atoms = lattice.to_atoms()
    atoms.calc = make_calc(lattice)
    atoms.get_potential_energy()
    site = int(np.flatnonzero(np.abs(lattice.dipole).sum(1) > 0)[0])
    b = atoms.arrays["body"][site]
    members = np.flatnonzero(atoms.arrays["body"] == b)
    c = atoms.positions[members, :2].mean(0)
    t = 0.2
    R = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
    atoms.positions[members, :2] = (atoms.positions[members, :2] - c) @ R.T + c  # turn the body by 0.2 rad
    m0 = atoms.arrays["dipole"][site, :2].copy()
    e = atoms.get_potential_energy()
    assert np.allclose(atoms.arrays["dipole"][site, :2], R @ m0, rtol=0, atol=1e-12 * np.abs(m0).max())
    other = atoms.copy()
    other.calc = make_calc(lattice)
    assert other.get_potential_energy() == e
