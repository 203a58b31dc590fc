"""LAMMPS backend against the numba backend, closed forms, and its own standalone deck.

Skipped, with the reason, when the ``lammps`` extra is not installed (CI installs it).
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from ase.md.verlet import VelocityVerlet

from magase import units
from magase.calculators import DipoleSource, FieldSum, MagnetoMechanical, UniformField
from magase.calculators.contact import Contact
from magase.calculators.lammps import LammpsCalculator, lammps_available, load_lammps, write_lammps_input
from magase.io import read_lammps_data
from magase.optimize import RigidBodyFilter
from magase.protocols import SparseNewton

from test_lammps_io import BEAM_IDS, PUBLISHED, REF, needs_ref, small_model

OK, WHY = lammps_available()
pytestmark = pytest.mark.skipif(not OK, reason=f"LAMMPS backend unavailable: {WHY}")
TOL = 1e-9


def rotate_bodies_and_all(model, seed, sigma=0.02, body_angle=0.05, global_angle=0.7):
    """Rest state, each body turned about its centroid, every node jiggled, then the whole turned."""
    rng = np.random.default_rng(seed)
    atoms = model.to_atoms()
    pos = atoms.positions[:, :2].copy()
    for k in range(len(model.body_names)):
        sel = model.body == k
        c = pos[sel].mean(0)
        a = rng.uniform(-body_angle, body_angle)
        R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        pos[sel] = (pos[sel] - c) @ R.T + c
    pos[model.body < 0] += rng.normal(0.0, sigma, ((model.body < 0).sum(), 2))
    a = global_angle
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    atoms.positions[:, :2] = pos @ R.T + rng.normal(0.0, 1.0, 2)
    return atoms


def both(model, atoms, **kw):
    out = []
    for cls in (MagnetoMechanical, LammpsCalculator):
        a = atoms.copy()
        a.calc = cls(model, **kw)
        e = a.get_potential_energy()
        out.append((e, a.get_forces(apply_constraint=False), dict(a.calc.results["term_energies"]),
                    a.calc.results["torques"][:, 2].copy()))
    return out


def assert_parity(res, scale=None):
    (e1, f1, t1, q1), (e2, f2, t2, q2) = res
    assert t1.keys() == t2.keys()
    for k in t1:
        s = scale or max(abs(t1[k]), 1e-300)
        assert abs(t1[k] - t2[k]) <= TOL * s, (k, t1[k], t2[k])
    assert np.abs(f1 - f2).max() <= TOL * max(np.abs(f1).max(), 1e-300)
    assert np.abs(q1 - q2).max() <= TOL * max(np.abs(q1).max(), 1e-300)
    # the comparison is not vacuous: something was nonzero
    assert np.abs(f1).max() > 0 or any(t1.values()) or not t1


# ------------------------------------------------------------ conversions, against closed forms
def test_dipole_pair_and_uniform_field_closed_forms():
    m = small_model()
    atoms = m.to_atoms()
    i, j = m.magnets
    r = m.positions[i] - m.positions[j]
    d = np.linalg.norm(r)
    rh = np.append(r / d, 0.0)
    mi, mj = m.dipole[i], m.dipole[j]
    U = units.MU0_4PI / d**3 * (mi @ mj - 3 * (mi @ rh) * (mj @ rh))
    atoms.calc = LammpsCalculator(m, terms=("dipoles",))
    assert atoms.get_potential_energy() == pytest.approx(U, rel=1e-13)
    Bj = units.MU0_4PI / d**3 * (3 * (mj @ rh) * rh - mj)
    assert atoms.calc.results["torques"][i, 2] == pytest.approx(np.cross(mi, Bj)[2], rel=1e-12)
    B = np.array([20.0, -35.0, 4.0])
    atoms.calc = LammpsCalculator(m, terms=(), field=UniformField(B))
    assert atoms.get_potential_energy() == pytest.approx(-(mi + mj) @ B, rel=1e-13)
    np.testing.assert_allclose(atoms.calc.results["torques"][[i, j], 2], np.cross([mi, mj], B)[:, 2], rtol=1e-13)


# ------------------------------------------------------------ parity on the published files
CASES = {
    "springs": dict(terms=("springs",)),
    "dipoles": dict(terms=("dipoles",)),
    "dipoles_cutoff": dict(terms=("dipoles",), dipole_cutoff=80.0),
    "uniform": dict(terms=(), field=UniformField((30.0, -50.0, 20.0))),
    "source": dict(terms=(), field=DipoleSource((2.0, -3.0, -15.0), (0.0, 0.0, 0.292), 2.5)),
    "all": dict(terms=("springs", "dipoles"), dipole_cutoff=40.0,
                field=FieldSum(UniformField((3.0, 4.0, 0.0)), DipoleSource((0.0, 0.0, -15.0), (0.05, 0, 0.292), 1.0))),
}


@needs_ref
@pytest.mark.parametrize("name", sorted(PUBLISHED))
@pytest.mark.parametrize("case", sorted(CASES))
def test_parity_published(name, case):
    model = read_lammps_data(REF / name, rigid_ids=PUBLISHED[name][4])
    kw = CASES[case]
    for seed, atoms in enumerate([model.to_atoms(), rotate_bodies_and_all(model, seed=7)]):
        res = both(model, atoms, **kw)
        # a field term sums -m.B over magnets of both signs: compare against the sum of |m.B|
        scale = None
        if case == "uniform":
            scale = np.abs(model.dipole).sum() * 70.0
        assert_parity(res, scale)


@needs_ref
def test_parity_dipole_cutoff_really_cuts():
    """The compact lattice (magnets 13.5 mm apart) at a 15 mm cutoff: neighbours in, diagonals out."""
    model = read_lammps_data(REF / "square-achiral-compact-3x3.lam")
    atoms = rotate_bodies_and_all(model, seed=3)
    full, cut = both(model, atoms, terms=("dipoles",)), both(model, atoms, terms=("dipoles",), dipole_cutoff=15.0)
    assert_parity(cut)
    assert abs(cut[0][0] - full[0][0]) > 1e-3 * abs(full[0][0])


@needs_ref
def test_parity_contact_beam_cases_touching():
    model = read_lammps_data(REF / "beam-w2dip-gran-100.0MPa.lam", rigid_ids=BEAM_IDS)
    atoms = model.to_atoms()
    b0, b1 = model.body == 0, model.body == 1
    # slide the right case against the left one: 0.5 mm overlap, 3 mm offset
    atoms.positions[b1, 0] += atoms.positions[b0, 0].max() - atoms.positions[b1, 0].min() - 0.5
    atoms.positions[b1, 1] += 3.0
    k = 1e8 * units.factor("dyn/cm")  # the paper's 1e8 dyn/cm
    kw = dict(terms=("springs", "dipoles", Contact(k)))
    res = both(model, atoms, **kw)
    assert_parity(res)
    assert res[0][2]["contact"] > 0


@needs_ref
def test_parity_contact_cell_elastomer():
    model = read_lammps_data(REF / "cell-lc025.lam")
    atoms = rotate_bodies_and_all(model, seed=5, sigma=0.05)
    calc = MagnetoMechanical(model, terms=(Contact(50.0),))
    atoms.calc = calc
    atoms.get_potential_energy()
    assert calc.results["contact_count"] > 0
    res = both(model, atoms, terms=("springs", Contact(50.0)),
               field=DipoleSource((0.0, 0.0, -15.0), (0.0, 0.0, 0.292), 2.5))
    assert_parity(res)


# ------------------------------------------------------------ interchangeable under ASE drivers
def relax(model, cls, atoms, steps, fmax=1e-6):
    a = atoms.copy()
    a.calc = cls(model, terms=("springs", "dipoles"))
    opt = SparseNewton(RigidBodyFilter(a), logfile=None)
    converged = opt.run(fmax=fmax, steps=steps)
    return a, converged, opt.nsteps


@needs_ref
def test_beam_relaxation_same_final_state():
    """S1: the right case turned by 0.1 rad relaxes to the same state with either backend."""
    model = read_lammps_data(REF / "beam-w2dip-100.0MPa.lam", rigid_ids=BEAM_IDS)
    atoms = model.to_atoms()
    sel = model.body == 1
    c = atoms.positions[sel, :2].mean(0)
    a = 0.1
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    atoms.positions[sel, :2] = (atoms.positions[sel, :2] - c) @ R.T + c
    a1, ok1, n1 = relax(model, MagnetoMechanical, atoms, 2000)
    a2, ok2, n2 = relax(model, LammpsCalculator, atoms, 2000)
    assert ok1 and ok2  # both reach the force tolerance
    # within the tolerance: a residual force of 1e-6 N on the softest spring (~200 N/mm) is 5e-9 mm;
    # the soft rigid-body modes are the limit, so compare at 1e-6 mm
    np.testing.assert_allclose(a2.positions, a1.positions, atol=1e-6)
    assert a2.get_potential_energy() == pytest.approx(a1.get_potential_energy(), rel=1e-8)
    assert a2.calc.results["lammps_setups"] < n2  # most steps reuse LAMMPS' neighbour lists


def test_velocity_verlet_same_trajectory():
    m = small_model()
    trajs = []
    for cls in (MagnetoMechanical, LammpsCalculator):
        a = m.to_atoms()
        a.positions[10:, 1] += 0.05
        a.calc = cls(m, terms=("springs", "dipoles"), field=UniformField((0.0, 40.0, 0.0)))
        VelocityVerlet(a, timestep=0.01).run(50)
        trajs.append(a.positions.copy())
    np.testing.assert_allclose(trajs[1], trajs[0], atol=1e-9)


def test_unsupported_terms_raise():
    from magase.calculators.fields import CallableField
    from magase.errors import ParameterError
    m = small_model()
    with pytest.raises(ParameterError, match="CallableField"):
        LammpsCalculator(m, terms=(), field=CallableField(lambda p: (np.zeros_like(p), None)))
    with pytest.raises(ParameterError, match="dissipative"):
        LammpsCalculator(m, terms=(Contact(10.0, friction=0.1),))


# ------------------------------------------------------------ the standalone deck
def _tool(name):
    for d in (Path(sys.prefix) / "bin", Path(sys.executable).parent):
        if (d / name).exists():
            return str(d / name)
    return shutil.which(name)


def _thermo(text):
    """Rows of the first thermo table in a LAMMPS log (list of dicts)."""
    lines = text.splitlines()
    h = next(i for i, ln in enumerate(lines) if ln.split()[:2] == ["Step", "PotEng"])
    keys = lines[h].split()
    rows = []
    for ln in lines[h + 1:]:
        if not re.match(r"^\s*\d+\s", ln):
            break
        rows.append(dict(zip(keys, map(float, ln.split()))))
    return rows


def _run_standalone(deck, np_):
    mpirun, lmp = _tool("mpirun"), _tool("lmp")
    if mpirun is None or lmp is None:
        pytest.skip(f"standalone run needs mpirun and lmp from the lammps/mpich wheels (found {mpirun}, {lmp})")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("OMPI_", "PMI_", "MPI"))}
    out = subprocess.run([mpirun, "-np", str(np_), lmp, "-in", deck.name, "-log", "log.lammps"], cwd=deck.parent,
                         capture_output=True, text=True, timeout=300, env=env)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    return (deck.parent / "log.lammps").read_text()


@needs_ref
def test_standalone_deck_run0_matches_in_process(tmp_path):
    model = read_lammps_data(REF / "beam-w2dip-gran-100.0MPa.lam", rigid_ids=BEAM_IDS)
    kw = dict(terms=("springs", "dipoles"), field=FieldSum(UniformField((0.0, 80.0, 0.0)),
                                                          DipoleSource((0.0, 0.0, -15.0), (0.0, 0.0, 0.292), 1.0)))
    deck = write_lammps_input(model, tmp_path, **kw)
    row = _thermo(_run_standalone(deck, 2))[0]
    atoms = model.to_atoms()
    atoms.calc = LammpsCalculator(model, **kw)
    atoms.calc.get_potential_energy(atoms)
    te = atoms.calc.results["term_energies"]
    erg = units.factor("erg")
    assert row["PotEng"] * erg == pytest.approx(sum(te.values()), rel=1e-7)  # the log prints 8 digits
    assert row["E_bond"] * erg == pytest.approx(te["springs"], rel=1e-7)


@needs_ref
def test_standalone_md_two_ranks_matches_in_process(tmp_path):
    """The same deck, damped MD with fix rigid/nve: mpirun -np 2 and in-process agree."""
    model = read_lammps_data(REF / "beam-w2dip-gran-100.0MPa.lam", rigid_ids=BEAM_IDS)
    md = dict(timestep_ms=1e-4, steps=20, damping_ms=1.0, thermo=20, dump="final.dump")
    kw = dict(terms=("springs", "dipoles", Contact(100.0)), field=UniformField((0.0, 80.0, 0.0)), md=md)
    deck = write_lammps_input(model, tmp_path / "np2", **kw)
    _run_standalone(deck, 2)
    deck1 = write_lammps_input(model, tmp_path / "np1", **kw)
    lmp = load_lammps().lammps(cmdargs=["-log", "none", "-screen", "none"])
    cwd = os.getcwd()
    try:
        os.chdir(deck1.parent)
        lmp.file(deck1.name)
    finally:
        os.chdir(cwd)
        lmp.close()

    def last_frame(p):
        text = p.read_text().split("ITEM: ATOMS")[-1].splitlines()[1:]
        return np.array([[float(v) for v in ln.split()] for ln in text if ln.strip()])

    a, b = last_frame(tmp_path / "np2" / "final.dump"), last_frame(tmp_path / "np1" / "final.dump")
    np.testing.assert_allclose(a[:, 1:5], b[:, 1:5], rtol=0, atol=1e-9)
    moved = a[:, 1:3] - model.positions[a[:, 0].astype(int) - 1] / 10.0
    assert np.abs(moved).max() > 0  # the run did something
