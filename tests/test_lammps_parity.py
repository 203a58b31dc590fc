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
from magase.calculators.indenter import CylindricalIndenter
from magase.calculators.lammps import LammpsCalculator, lammps_status, load_lammps, write_lammps_input
from magase.calculators.walls import HarmonicWall, SoftWall
from magase.errors import ParameterError
from magase.io import read_lammps_data
from magase.optimize import RigidBodyFilter
from magase.protocols import SparseNewton

from test_lammps_io import BEAM_IDS, PUBLISHED, REF, needs_ref, perturbed_atoms, small_model

OK, WHY = lammps_status()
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
        pytest.skip(reason=f"standalone run needs mpirun and lmp from the lammps/mpich wheels (found {mpirun}, {lmp})")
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


# ------------------------------------------------------------ walls and the indenter (LAMMPS fixes)


def both_fix(model, atoms, make_terms, extra_keys, **kw):
    """Like :func:`both`, each calculator with its own (fresh) wall/indenter terms; plus their results."""
    out = []
    for cls in (MagnetoMechanical, LammpsCalculator):
        a = atoms.copy()
        a.calc = cls(model, extra_terms=make_terms(), **kw)
        e = a.get_potential_energy()
        out.append(((e, a.calc.results["forces"].copy(), dict(a.calc.results["term_energies"]),
                     a.calc.results["torques"][:, 2].copy()), {k: a.calc.results[k] for k in extra_keys}))
    return out


def assert_fix_parity(out, names):
    (r1, x1), (r2, x2) = out
    assert_parity([r1, r2])
    for name in names:
        assert r1[2][name] > 0  # the wall or indenter really acts
        R1, R2 = x1[f"{name}_reaction"], x2[f"{name}_reaction"]
        assert np.abs(R1 - R2).max() <= TOL * np.abs(R1).max(), (name, R1, R2)
        assert x1[f"{name}_count"] == x2[f"{name}_count"] > 0
    for k in x1:
        if k.endswith(("_position", "_center")):
            np.testing.assert_array_equal(x1[k], x2[k])


FACES = {  # small model spans x 0..8, y 0..2 mm; each wall presses on a few atoms
    "xlo": ((0.5, 0.0), (1.0, 0.0)), "xhi": ((7.5, 0.0), (-1.0, 0.0)),
    "ylo": ((0.0, 0.3), (0.0, 1.0)), "yhi": ((0.0, 1.7), (0.0, -1.0)),
    "oblique": ((0.0, 0.7), (0.3, 1.0)),
}


@pytest.mark.parametrize("face", sorted(FACES))
@pytest.mark.parametrize("cutoff", [0.0, 0.2])
def test_harmonic_wall_each_face(face, cutoff):
    m = small_model()
    p, n = FACES[face]
    out = both_fix(m, perturbed_atoms(m, seed=1), lambda: [HarmonicWall(p, n, 30.0, cutoff=cutoff)],
                   ["wall_reaction", "wall_position", "wall_count"], terms=("springs", "dipoles"))
    assert_fix_parity(out, ["wall"])


def test_harmonic_wall_closed_form():
    """One atom 0.1 mm behind an xlo wall with cutoff 0.05: U = k 0.15^2, F = 2 k 0.15, reaction opposite."""
    m = small_model()
    atoms = m.to_atoms()
    atoms.calc = LammpsCalculator(m, terms=(), extra_terms=[HarmonicWall((0.1, 0.0), (1, 0), 40.0, cutoff=0.05,
                                                                         atoms=[0])])
    assert atoms.get_potential_energy() == pytest.approx(40.0 * 0.15**2, rel=1e-13)
    np.testing.assert_allclose(atoms.calc.results["wall_reaction"], [-80.0 * 0.15, 0.0], rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("face", ["xlo", "yhi"])
def test_soft_wall_axis_faces(face):
    """fix wall/lepton with the cosine law, including atoms behind the line (flat 2 A, no force)."""
    m = small_model()
    p, n = FACES[face]
    out = both_fix(m, perturbed_atoms(m, seed=2), lambda: [SoftWall(p, n, 3.0, cutoff=1.2)],
                   ["wall_reaction", "wall_count"], terms=("springs",))
    assert_fix_parity(out, ["wall"])


def test_oblique_soft_wall_raises():
    m = small_model()
    with pytest.raises(ParameterError, match="oblique normal.*no LAMMPS form.*wall/lepton"):
        LammpsCalculator(m, terms=(), extra_terms=[SoftWall((0, 0), (1, 1), 1.0, cutoff=0.5)])


def test_moving_wall_follows_and_is_never_stale():
    """A wall driven by set_time through the structure (and past D / 2: a rebuild), then set directly."""
    m = small_model()
    atoms = perturbed_atoms(m, seed=4)
    calcs = []
    for cls in (MagnetoMechanical, LammpsCalculator):
        a = atoms.copy()
        a.calc = cls(m, terms=("springs", "dipoles"),
                     extra_terms=[HarmonicWall((-0.5, 0.0), (1, 0), 25.0, cutoff=0.1, velocity=(0.6, 0.0))])
        calcs.append(a)
    seen = []
    for t in [0.0, 1.0, 2.0, 2.5, 4.0, 7.0, 12.0]:
        res = []
        for a in calcs:
            a.calc.set_time(t)
            res.append((a.get_potential_energy(), a.get_forces(apply_constraint=False),
                        dict(a.calc.results["term_energies"]), a.calc.results["torques"][:, 2].copy(),
                        a.calc.results["wall_reaction"].copy()))
        assert_parity([r[:4] for r in res])
        np.testing.assert_allclose(res[1][4], res[0][4], rtol=0, atol=TOL * np.abs(res[0][4]).max())
        assert calcs[1].calc.results["wall_position"][0] == pytest.approx(-0.5 + 0.6 * t, abs=1e-15)
        seen.append(res[1][2]["wall"])
        if t == 2.5:  # moves by variables: no new LAMMPS setup
            assert calcs[1].calc.results["lammps_setups"] == 1
    assert len(set(seen)) == len(seen) and seen[-1] > seen[1] > 0  # every position evaluated afresh
    assert calcs[1].calc.results["lammps_setups"] > 1  # 6.7 mm deep: the wall plane was moved back
    for a in calcs:
        a.calc.term("wall").position = np.array([3.5, 0.0])
    res = [(a.get_potential_energy(), a.get_forces(apply_constraint=False), dict(a.calc.results["term_energies"]),
            a.calc.results["torques"][:, 2].copy()) for a in calcs]
    assert_parity(res)


def test_indenter_inside_and_across_rim():
    m = small_model()
    atoms = perturbed_atoms(m, seed=3)
    xy = atoms.positions[:, :2]
    c = np.array([3.5, 1.0])
    r = np.hypot(*(xy - c).T)
    R = 1.0
    assert ((r < R) & (r > 0)).sum() >= 2 and (r > R).any()  # some inside, some just outside the rim
    for center in (c, c + (0.4, -0.3), c + (3.0, 0.0)):
        out = both_fix(m, atoms, lambda: [CylindricalIndenter(center, R, 20.0)],
                       ["indenter_reaction", "indenter_center", "indenter_count"],
                       terms=("springs", "dipoles"), field=UniformField((0.0, 30.0, 0.0)))
        assert_fix_parity(out, ["indenter"])


def test_indenter_closed_form_and_path():
    """One atom at r from the axis: U = K/3 (R - r)^3 (fix indent side out), following a path."""
    m = small_model()
    atoms = m.to_atoms()
    x0 = atoms.positions[10, :2]
    ind = CylindricalIndenter((0, 0), 0.5, 7.0, atoms=[10], path=lambda t: x0 + (0.1 * t, 0.0))
    atoms.calc = LammpsCalculator(m, terms=(), extra_terms=[ind])
    for t in (1.0, 3.0, 6.0):
        atoms.calc.set_time(t)
        r = 0.1 * t
        U = 7.0 / 3.0 * max(0.5 - r, 0.0) ** 3
        assert atoms.get_potential_energy() == pytest.approx(U, rel=1e-12, abs=1e-300)
        F = atoms.calc.results["indenter_reaction"]
        np.testing.assert_allclose(F, [7.0 * max(0.5 - r, 0.0) ** 2, 0.0], rtol=1e-12, atol=1e-300)


@needs_ref
def test_walls_and_indenter_on_published_beam():
    """S1-like: the beam between a floor (ylo) and a ceiling (yhi), a cylinder pushing from below,
    with springs, dipoles and a field; then the indenter moved along its path."""
    model = read_lammps_data(REF / "beam-w2dip-100.0MPa.lam", rigid_ids=BEAM_IDS)
    atoms = rotate_bodies_and_all(model, seed=11, global_angle=0.0)
    lo, hi = atoms.positions[:, :2].min(0), atoms.positions[:, :2].max(0)
    strip = atoms.positions[model.body < 0, :2]  # the elastic beam, 1.15 mm thick, between the cases
    mid = 0.5 * (strip.min(0) + strip.max(0))

    def terms():
        return [HarmonicWall((0.0, lo[1] + 0.4), (0, 1), 50.0, name="floor"),
                HarmonicWall((0.0, hi[1] - 0.2), (0, -1), 50.0, cutoff=0.1, name="ceiling"),
                CylindricalIndenter((mid[0], strip[:, 1].min() - 6.8), 7.0, 30.0, velocity=(0.0, 0.5))]
    names = ["floor", "ceiling", "indenter"]
    keys = [f"{n}_{k}" for n in names for k in ("reaction", "count")]
    kw = dict(terms=("springs", "dipoles"), field=UniformField((0.0, 40.0, 0.0)))
    calcs = []
    for cls in (MagnetoMechanical, LammpsCalculator):
        a = atoms.copy()
        a.calc = cls(model, extra_terms=terms(), **kw)
        calcs.append(a)
    for t in (0.0, 2.0, 4.0):
        out = []
        for a in calcs:
            a.calc.set_time(t)
            e = a.get_potential_energy()
            out.append(((e, a.calc.results["forces"].copy(), dict(a.calc.results["term_energies"]),
                         a.calc.results["torques"][:, 2].copy()), {k: a.calc.results[k] for k in keys}))
        assert_fix_parity(out, names)


def test_standalone_deck_with_walls_and_indenter(tmp_path):
    """The deck runs the same fixes: mpirun -np 2 lmp prints the in-process energies."""
    m = small_model()

    def terms():
        return [HarmonicWall((0.5, 0.0), (1, 0), 30.0, cutoff=0.2), SoftWall((0, 1.7), (0, -1), 3.0, 1.2, name="soft"),
                HarmonicWall((0.0, 0.7), (0.3, 1.0), 20.0, name="slope"), CylindricalIndenter((3.5, 1.0), 1.0, 20.0)]
    deck = write_lammps_input(m, tmp_path, terms=("springs", "dipoles"), extra_terms=terms())
    row = _thermo(_run_standalone(deck, 2))[0]
    atoms = m.to_atoms()
    atoms.calc = LammpsCalculator(m, terms=("springs", "dipoles"), extra_terms=terms())
    atoms.get_potential_energy()
    te = atoms.calc.results["term_energies"]
    ref = MagnetoMechanical(m, terms=("springs", "dipoles"), extra_terms=terms()).get_term_energies(m.to_atoms())
    erg = units.factor("erg")
    for name, col in (("wall", "f_w0"), ("soft", "f_w1"), ("slope", "f_w2"), ("indenter", "f_i0")):
        assert ref[name] > 0
        assert te[name] == pytest.approx(ref[name], rel=TOL)
        assert row[col] * erg == pytest.approx(te[name], rel=1e-7)  # the log prints 8 digits
    assert row["PotEng"] * erg == pytest.approx(sum(te.values()), rel=1e-7)


def test_standalone_md_moving_wall(tmp_path):
    """In the MD deck a wall moves as position + velocity * time: at every dumped frame its
    LAMMPS energy is magase's wall energy on that frame with the wall set to that time."""
    m = small_model()

    def wall():
        return HarmonicWall((0.3, 0.0), (1, 0), 30.0, cutoff=0.05, velocity=(2.0, 0.0))
    dt, every = 1e-3, 100
    md = dict(timestep_ms=dt, steps=2 * every, damping_ms=1.0, thermo=every, dump="frames.dump")
    deck = write_lammps_input(m, tmp_path, terms=("springs",), extra_terms=[wall()], md=md)
    rows = _thermo(_run_standalone(deck, 2))
    frames = (tmp_path / "frames.dump").read_text().split("ITEM: TIMESTEP")[1:]
    assert len(frames) == len(rows) == 3
    calc = MagnetoMechanical(m, terms=(), extra_terms=[wall()])
    atoms = m.to_atoms()
    energies = []
    for row, frame in zip(rows, frames):
        step = int(frame.split()[0])
        assert step == row["Step"]
        table = np.array([[float(v) for v in ln.split()] for ln in frame.split("ITEM: ATOMS")[1].splitlines()[1:]
                          if ln.strip()])
        atoms.positions[table[:, 0].astype(int) - 1, :2] = table[:, 1:3] * units.factor("cm")
        calc.set_time(step * dt)
        e = calc.get_term_energies(atoms)["wall"]
        assert e > 0
        assert row["f_w0"] * units.factor("erg") == pytest.approx(e, rel=1e-7)  # 8 printed digits
        energies.append(e)
    assert energies[2] > energies[0]  # the wall moved in


@needs_ref
def test_contact_and_walls_share_one_instance_without_dipoles():
    """Springs + contact + a wall: one LAMMPS instance (pair/local works without a dipole style)."""
    model = read_lammps_data(REF / "beam-w2dip-gran-100.0MPa.lam", rigid_ids=BEAM_IDS)
    atoms = model.to_atoms()
    b0, b1 = model.body == 0, model.body == 1
    atoms.positions[b1, 0] += atoms.positions[b0, 0].max() - atoms.positions[b1, 0].min() - 0.5
    atoms.positions[b1, 1] += 3.0
    floor = atoms.positions[:, 1].min() + 0.3
    out = both_fix(model, atoms, lambda: [HarmonicWall((0.0, floor), (0, 1), 40.0)],
                   ["wall_reaction", "wall_count", "contact_count"], terms=("springs", Contact(100.0)))
    assert_fix_parity(out, ["wall"])
    assert out[0][0][2]["contact"] > 0 and out[0][1]["contact_count"] == out[1][1]["contact_count"] > 0
    calc = LammpsCalculator(model, terms=("springs", Contact(100.0)))
    assert len(calc.engine.instances) == 1
    assert len(LammpsCalculator(model, terms=("springs", "dipoles", Contact(100.0))).engine.instances) == 2


def test_velocity_verlet_with_moving_wall_and_indenter():
    """MD with a wall and an indenter moving every step: both backends give one trajectory."""
    m = small_model()
    trajs = []
    for cls in (MagnetoMechanical, LammpsCalculator):
        a = m.to_atoms()
        a.calc = cls(m, terms=("springs", "dipoles"),
                     extra_terms=[HarmonicWall((0.2, 0.0), (1, 0), 30.0, velocity=(1.0, 0.0)),
                                  CylindricalIndenter((3.5, -0.6), 1.0, 20.0, velocity=(0.0, 2.0))])
        md = VelocityVerlet(a, timestep=0.01)
        energies = []
        for k in range(40):
            a.calc.set_time(k * 0.01)
            md.run(1)
            energies.append(a.calc.results["term_energies"]["indenter"])
        assert max(energies) > 0
        trajs.append(a.positions.copy())
    np.testing.assert_allclose(trajs[1], trajs[0], atol=1e-9)
    assert np.abs(trajs[0] - m.to_atoms().positions).max() > 1e-3  # the walls pushed
