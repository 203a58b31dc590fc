"""LAMMPS data files: the published inputs load, Model -> data -> Model is exact, bad files are named."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from magase import Model, units
from magase.calculators import DipoleSource, FieldSum, MagnetoMechanical, UniformField
from magase.io import (LammpsDataError, parse_lammps_data, read_lammps_data, read_rigid_ids,
                       write_lammps_data, write_rigid_ids)

REF = Path(__file__).resolve().parents[2] / "shared" / "reference" / "lammps-data"
BEAM_IDS = REF / "beam-w2dip-100.0MPa-rigid-ID.txt"
needs_ref = pytest.mark.skipif(not REF.is_dir(), reason=f"published LAMMPS data not found at {REF}")

# file -> (atoms, bonds, bodies, magnets, rigid-ID file)
PUBLISHED = {
    "beam-w2dip-100.0MPa.lam": (2787, 6539, 2, 2, BEAM_IDS),
    "beam-w2dip-gran-100.0MPa.lam": (2787, 6539, 2, 2, BEAM_IDS),
    "cell-lc025.lam": (6237, 14736, 9, 9, None),
    "square-achiral.lam": (14996, 36921, 9, 9, None),
    "square-achiral-compact-3x3.lam": (14926, 33816, 16, 16, None),
}


def small_model():
    """Two rigid square bodies with a magnet each, joined by an elastic strip (mm, g, N/mm, A m^2)."""
    pts, body, dip = [], [], []
    for k, x0 in enumerate((0.0, 6.0)):
        for dx, dy in ((0, 0), (2, 0), (2, 2), (0, 2)):
            pts.append((x0 + dx, dy))
            body.append(k)
            dip.append((0, 0, 0))
        pts.append((x0 + 1.0, 1.0))
        body.append(k)
        dip.append((0.05 * (1 - 2 * k), 0.02, 0.01))
    pts += [(3.0, 0.5), (4.0, 0.5), (3.0, 1.5), (4.0, 1.5)]
    body += [-1] * 4
    dip += [(0, 0, 0)] * 4
    bonds = [(1, 10), (2, 12), (10, 11), (12, 13), (10, 12), (11, 13), (10, 13), (11, 5), (13, 8)]
    pos = np.array(pts, float)
    r0 = np.linalg.norm(pos[[b[0] for b in bonds]] - pos[[b[1] for b in bonds]], axis=1)
    n = len(pts)
    radius = np.zeros(n)
    radius[[0, 1, 2, 3, 5, 6, 7, 8]] = 0.6
    return Model(positions=pos, masses=np.linspace(0.5, 1.5, n), body=body, bonds=bonds,
                 bond_k=np.linspace(10.0, 20.0, len(bonds)), bond_r0=r0 * 0.97, dipole=np.array(dip, float),
                 boundary=radius > 0, radius=radius)


def perturbed_atoms(model, seed=0, sigma=0.05):
    atoms = model.to_atoms()
    rng = np.random.default_rng(seed)
    atoms.positions[:, :2] += rng.normal(0.0, sigma, (len(atoms), 2))
    return atoms


def evaluate(model, atoms, **kw):
    calc = MagnetoMechanical(model, **kw)
    a = atoms.copy()
    a.calc = calc
    return a.get_potential_energy(), a.get_forces(apply_constraint=False), calc.results["term_energies"]


FIELDS = dict(terms=("springs", "dipoles"),
              field=FieldSum(UniformField((20.0, -35.0, 4.0)), DipoleSource((1.0, 2.0, -15.0), (0.0, 0.1, 0.292), 2.0)))


def test_round_trip_small_model_is_exact(tmp_path):
    m = small_model()
    path = write_lammps_data(m, tmp_path / "m.lam", rigid_ids=True)
    assert (tmp_path / "m-rigid-ID.txt").exists()
    back = read_lammps_data(path, rigid_ids=tmp_path / "m-rigid-ID.txt")
    for name in ("positions", "masses", "bond_k", "bond_r0", "dipole", "radius"):
        np.testing.assert_allclose(getattr(back, name), getattr(m, name), rtol=1e-14, atol=1e-300, err_msg=name)
    np.testing.assert_array_equal(back.body, m.body)
    np.testing.assert_array_equal(back.bonds, m.bonds)
    np.testing.assert_array_equal(back.boundary, m.boundary)
    atoms = perturbed_atoms(m)
    e1, f1, t1 = evaluate(m, atoms, **FIELDS)
    e2, f2, t2 = evaluate(back, atoms, **FIELDS)
    assert e2 == pytest.approx(e1, rel=1e-12)
    np.testing.assert_allclose(f2, f1, rtol=0, atol=1e-12 * np.abs(f1).max())
    assert t1.keys() == t2.keys()


def test_data_file_is_in_cgs(tmp_path):
    m = small_model()
    d = parse_lammps_data(write_lammps_data(m, tmp_path / "m.lam"))
    np.testing.assert_allclose(d.x[:, :2], m.positions / 10.0)  # mm -> cm
    np.testing.assert_allclose(d.bond_k, m.bond_k * 1e6)  # N/mm -> dyn/cm
    np.testing.assert_allclose(d.mu, m.dipole * 1e3)  # A m^2 -> erg/G
    np.testing.assert_allclose(d.masses, m.masses)
    # the paper's types: elastic 1, rigid boundary (contact) 4, rigid 3, magnet 5
    assert d.types.tolist() == [4, 4, 4, 4, 5] * 2 + [1] * 4
    assert (d.molecule[m.body >= 0] == m.body[m.body >= 0] + 2).all() and (d.molecule[m.body < 0] == 1).all()


def test_rigid_ids_round_trip_and_errors(tmp_path):
    p = write_rigid_ids(tmp_path / "r.txt", [1, 2, 3], [-1, 0, 1])
    assert read_rigid_ids(p).tolist() == [0, 1, 2]
    assert read_rigid_ids(p, ids=[3, 1]).tolist() == [2, 0]
    with pytest.raises(LammpsDataError, match=r"atom IDs \[7\]"):
        read_rigid_ids(p, ids=[1, 7])
    (tmp_path / "bad.txt").write_text("5\n1 0\n2 1\n")
    with pytest.raises(LammpsDataError, match="count line says 5"):
        read_rigid_ids(tmp_path / "bad.txt")


def test_bad_data_files_are_named(tmp_path):
    good = write_lammps_data(small_model(), tmp_path / "m.lam").read_text()
    (tmp_path / "short.lam").write_text(good.replace("14 atoms", "15 atoms"))
    with pytest.raises(LammpsDataError, match="header says 15 atoms"):
        parse_lammps_data(tmp_path / "short.lam")
    lines = good.splitlines()
    i = lines.index("Atoms  # hybrid dipole molecular sphere") + 2
    lines[i] = " ".join(lines[i].split()[:7])
    (tmp_path / "cols.lam").write_text("\n".join(lines))
    with pytest.raises(LammpsDataError, match="expected 12"):
        parse_lammps_data(tmp_path / "cols.lam")


@needs_ref
@pytest.mark.parametrize("name", sorted(PUBLISHED))
def test_published_files_load(name):
    atoms, bonds, bodies, magnets, ids = PUBLISHED[name]
    m = read_lammps_data(REF / name, rigid_ids=ids)
    assert (m.n_atoms, len(m.bonds), len(m.body_names), len(m.magnets)) == (atoms, bonds, bodies, magnets)
    assert np.all(m.bond_k > 0) and np.all(m.bond_r0 > 0) and np.all(m.masses > 0)
    # every magnet sits in its own body
    assert len(set(m.body[m.magnets].tolist())) == magnets


@needs_ref
def test_beam_units_match_the_paper():
    m = read_lammps_data(REF / "beam-w2dip-gran-100.0MPa.lam", rigid_ids=BEAM_IDS)
    # bond constant sqrt(3)/4 E h with E = 100 MPa and the files' depth h = 1 cm
    assert np.median(m.bond_k) == pytest.approx(units.spring_constant(100.0, 10.0), rel=1e-12)
    # 784.855 erg/G = 0.784855 A m^2, antiparallel along the beam axis in this file
    np.testing.assert_allclose(np.abs(m.dipole[m.magnets, 0]), 0.7848548)
    # case + magnet: 1.5 cm x 1.5 cm x 1 cm at 7.5 g/cm^3 -- only with LAMMPS' 3D sphere mass
    for k in (0, 1):
        assert m.masses[m.body == k].sum() == pytest.approx(2.25 * 7.5, rel=2e-3)
    # only the cases' boundary nodes (type 4) touch in S1; the magnet site's sphere is no contact
    np.testing.assert_array_equal(m.radius > 0, m.part == 4)


@needs_ref
def test_without_rigid_ids_molecules_are_bodies():
    m = read_lammps_data(REF / "beam-w2dip-100.0MPa.lam")
    assert len(m.body_names) == 4  # magnets and cases are separate molecules in the file


@needs_ref
@pytest.mark.parametrize("name", ["beam-w2dip-gran-100.0MPa.lam", "cell-lc025.lam"])
def test_round_trip_published(tmp_path, name):
    m = read_lammps_data(REF / name, rigid_ids=PUBLISHED[name][4])
    back = read_lammps_data(write_lammps_data(m, tmp_path / "rt.lam"))
    atoms = perturbed_atoms(m, sigma=0.02)
    e1, f1, t1 = evaluate(m, atoms, **FIELDS)
    e2, f2, t2 = evaluate(back, atoms, **FIELDS)
    for k in t1:
        assert t2[k] == pytest.approx(t1[k], rel=1e-12, abs=1e-15), k
    assert e2 == pytest.approx(e1, rel=1e-12)
    np.testing.assert_allclose(f2, f1, rtol=0, atol=1e-12 * np.abs(f1).max())
    assert math.isfinite(e1)
