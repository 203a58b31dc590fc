"""No silent wrong answers (issue 14, item 2 and the .traj part of item 5).

Each test here failed on the code before its fix: a stale resume, a stale
cached energy, coincident magnets giving energy 0, results.json constants,
a modulus in three disagreeing places, ``lammps_available()`` always truthy,
and .traj files that could not be read back with FixRigid.
"""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from magase import Model
from magase.calculators import (Contact, CylindricalIndenter, DipoleSource, Dipoles, ExternalField, FieldSum,
                                HarmonicWall, MagnetoMechanical, SoftWall, Springs, UniformField)
from magase.calculators.fields import CallableField
from magase.errors import ModelError

from protocol_models import pinwheel_model, strip_model


# ------------------------------------------------------------------ (f) lammps_available
def test_lammps_available_is_a_bool_and_the_backend_refuses_without_lammps(monkeypatch):
    import magase.calculators.lammps as lam
    from magase.errors import ParameterError
    from magase.protocols.solvers_backend import make_calculator

    def missing():
        raise ImportError("no lammps here")

    monkeypatch.setattr(lam, "load_lammps", missing)
    assert lam.lammps_available() is False
    ok, why = lam.lammps_status()
    assert ok is False and "no lammps here" in why
    with pytest.raises(ParameterError, match="no lammps here"):
        make_calculator(strip_model(), "lammps", terms=("springs",))


# ------------------------------------------------------------------ (b) stale cache
def _wall_strip():
    model = strip_model()
    atoms = model.to_atoms()
    wall = HarmonicWall((0.0, 0.5), (0.0, 1.0), 1.0, name="wall")  # the bottom row is 0.5 mm inside
    atoms.calc = MagnetoMechanical(model, terms=("springs",), extra_terms=[wall])
    return model, atoms, wall


def test_changed_wall_strength_is_never_stale():
    _, atoms, wall = _wall_strip()
    e1 = atoms.calc.get_term_energies(atoms)["wall"]
    assert e1 > 0
    wall.strength = 2.0
    e2 = atoms.calc.get_term_energies(atoms)["wall"]
    assert e2 == pytest.approx(2 * e1, rel=1e-14)
    wall.cutoff = 0.25
    e3 = atoms.calc.get_term_energies(atoms)["wall"]
    assert e3 != e2


def _bound_terms():
    """One of every term, bound to a small model with two magnets."""
    model = pinwheel_model()
    model.radius[:] = 0.3
    fn = lambda p: (np.tile([0.0, 1.0, 0.0], (len(p), 1)), None)  # noqa: E731
    terms = [Springs(), Dipoles(cutoff=50.0),
             ExternalField(FieldSum(UniformField((0.0, 5.0, 0.0)), DipoleSource((0.0, 0.0, -5.0), (0, 0, 0.1), 2.0),
                                    CallableField(fn))),
             Contact(10.0, damping=0.0), HarmonicWall((0.0, -5.0), (0.0, 1.0), 3.0, name="hw"),
             SoftWall((0.0, -5.0), (0.0, 1.0), 1.0, 0.5, name="sw"),
             CylindricalIndenter((0.0, -9.0), 2.0, 5.0, name="ind")]
    for t in terms:
        t.bind(model)
    return model, terms


def _mutations(t):
    """(description, callable changing one parameter in place or by assignment) for term t."""
    out = []
    for k, v in t.parameters().items():
        if isinstance(v, (bool, dict, str)) or v is None or not hasattr(t, k):
            continue  # flags, nested parameters (fields: tested below), names
        if isinstance(v, (int, float)):
            out.append((k, lambda t=t, k=k, v=v: setattr(t, k, v * 1.5 + 0.25)))
        elif isinstance(v, np.ndarray):  # replaced by a new array, and changed in place where allowed
            out.append((k, lambda t=t, k=k, v=v: setattr(t, k, np.array(v, float) * 1.5 + 0.25)))
            out.append((k + "[0] in place", lambda t=t, k=k: _poke(getattr(t, k))))
    return out


def _poke(a):
    if a.flags.writeable:
        a.reshape(-1)[0] += 1.0
    else:  # frozen at bind: an in-place change is refused, never silently ignored
        with pytest.raises(ValueError):
            a.reshape(-1)[0] += 1.0
        raise _Frozen


class _Frozen(Exception):
    pass


def test_every_term_reports_parameters_and_its_key_follows_them():
    _, terms = _bound_terms()
    for t in terms:
        p = t.parameters()
        assert isinstance(p, dict) and p, f"{t.name}: parameters() is empty"
        muts = _mutations(t)
        assert muts, f"{t.name}: no scalar parameter to change"
        for what, change in muts:
            before = t.state_key()
            try:
                change()
            except _Frozen:
                continue
            after = t.state_key()
            from magase.calculators.magneto import _same
            assert not _same([before], [after]), f"{t.name}: changing {what} left state_key() unchanged"


def test_field_parameters_in_place():
    _, terms = _bound_terms()
    from magase.calculators.magneto import _same
    f = terms[2]
    uni, src, call = f.field.fields
    for change in (lambda: uni.B.__setitem__(1, 7.0), lambda: setattr(src, "current", 3.0),
                   lambda: src.position.__setitem__(2, -6.0), lambda: setattr(call, "version", 1),
                   lambda: setattr(call, "fn", lambda p: (np.zeros((len(p), 3)), None)), lambda: setattr(f, "z", 1.0)):
        before = f.state_key()
        change()
        assert not _same([before], [f.state_key()])


def test_bound_spring_arrays_never_go_stale():
    model = strip_model()
    atoms = model.to_atoms()
    atoms.positions[3, 0] += 0.1
    calc = MagnetoMechanical(model, terms=("springs",))
    atoms.calc = calc
    e1 = atoms.get_potential_energy()
    s = calc.term("springs")
    with pytest.raises(ValueError):  # in place: refused, never silently ignored
        s.k[:] *= 2.0
    s.k = s.k * 2.0  # a new array: seen
    assert atoms.get_potential_energy() == pytest.approx(2 * e1, rel=1e-14)
    assert np.array_equal(model.bond_k, strip_model().bond_k)  # the model's own arrays are untouched


def test_contact_parameters_reach_the_key():
    _, terms = _bound_terms()
    c = terms[3]
    from magase.calculators.magneto import _same
    before = c.state_key()
    with pytest.raises(ValueError):  # bound: the neighbour list was built from it, so edits in place are refused
        c.kmat[0, 0] = 99.0
    c.kmat = c.kmat * 2.0
    assert not _same([before], [c.state_key()])
    before = c.state_key()
    c.mu = 0.3
    assert not _same([before], [c.state_key()])


# ------------------------------------------------------------------ (c) coincident magnets
def _two_magnets(shift=(0.0, 0.0)):
    """Two magnet bodies (3 atoms each: two skin atoms + the site); site of B at ``shift``."""
    s = np.asarray(shift, float)
    pos = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, 0.0],
                    s + [0.0, -1.0], s + [0.0, 1.0], s + [0.0, 0.0]])
    dip = np.zeros((6, 3))
    dip[2, 0] = dip[5, 1] = 0.01
    return dict(positions=pos, masses=np.full(6, 1e-3), body=[0, 0, 0, 1, 1, 1], bonds=np.zeros((0, 2)),
                bond_k=[], bond_r0=[], dipole=dip, body_names=["A", "B"])


def test_validate_refuses_coincident_magnets():
    with pytest.raises(ModelError, match=r"magnets? .*2.* and .*5.*\(0(\.0)?, 0(\.0)?\)"):
        Model(**_two_magnets())


def test_dipoles_refuse_coincident_magnets_during_a_run():
    model = Model(**_two_magnets((5.0, 0.0)))
    atoms = model.to_atoms()
    atoms.calc = MagnetoMechanical(model, terms=("dipoles",))
    assert np.isfinite(atoms.get_potential_energy())
    pos = atoms.positions.copy()
    pos[3:, 0] -= 5.0  # body B moved onto A's site
    atoms.set_positions(pos, apply_constraint=False)
    with pytest.raises(ModelError, match=r"2 and 5"):
        atoms.get_potential_energy()


# ------------------------------------------------------------------ (a) resume
def _ramp(model, out, extra=()):
    from magase.protocols import FieldRamp
    atoms = model.to_atoms()
    atoms.calc = MagnetoMechanical(model, terms=("springs",), extra_terms=list(extra),
                                   field=ExternalField(UniformField((0.0, 0.0, 0.0))))
    return FieldRamp(atoms, [1.0, 2.0, 3.0], angle_deg=90.0, solver="exact", fmax=1e-9, steps=200).run(
        out, progress=False, plot=False)


def test_resume_refuses_a_checkpoint_of_another_model(tmp_path):
    soft = pinwheel_model()
    stiff = pinwheel_model()
    stiff.bond_k = stiff.bond_k * 2.0
    first = _ramp(soft, tmp_path / "run")
    fresh = _ramp(stiff, tmp_path / "fresh")
    with pytest.warns(UserWarning, match="belongs to another run: starting afresh"):
        again = _ramp(stiff, tmp_path / "run")
    assert again.column("energy_mJ").tolist() == fresh.column("energy_mJ").tolist()
    assert again.column("energy_mJ").tolist() != first.column("energy_mJ").tolist()
    # the same model again: resumed, no warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        same = _ramp(stiff, tmp_path / "run")
    assert same.column("energy_mJ").tolist() == fresh.column("energy_mJ").tolist()


def test_resume_refuses_a_checkpoint_of_other_term_parameters(tmp_path):
    def wall(k):
        return HarmonicWall((0.0, -0.5), (0.0, 1.0), k, atoms="magnet", name="wall")
    model = pinwheel_model()
    _ramp(model, tmp_path / "run", [wall(1.0)])
    fresh = _ramp(model, tmp_path / "fresh", [wall(2.0)])
    with pytest.warns(UserWarning, match="belongs to another run"):
        again = _ramp(model, tmp_path / "run", [wall(2.0)])
    assert again.column("energy_mJ").tolist() == fresh.column("energy_mJ").tolist()


def test_model_fingerprint_sees_every_physical_array():
    m = pinwheel_model()
    fp = m.fingerprint()
    assert fp == pinwheel_model().fingerprint()
    for change in (lambda x: x.positions.__setitem__((0, 0), 1.5), lambda x: x.bond_k.__setitem__(0, 0.3),
                   lambda x: x.bond_r0.__setitem__(0, 2.5), lambda x: x.masses.__setitem__(0, 2e-3),
                   lambda x: x.dipole.__setitem__((4, 0), 0.02), lambda x: x.bonds.__setitem__((0, 1), 6),
                   lambda x: x.radius.__setitem__(0, 0.5), lambda x: x.body_dof.__setitem__("magnet", "free")):
        x = pinwheel_model()
        change(x)
        assert x.fingerprint() != fp


# ------------------------------------------------------------------ (e) one modulus
def test_with_modulus_keeps_bonds_materials_and_info_together():
    m = strip_model(E=10.0)
    m.info["E_MPa"] = 10.0
    h = m.with_modulus(25.0)
    assert np.allclose(h.bond_k, m.bond_k * 2.5, rtol=1e-15)
    assert h.materials["ela"].E == 25.0 and h.info["E_MPa"] == 25.0
    assert m.materials["ela"].E == 10.0  # the original is untouched
    assert h.modulus() == 25.0
    bad = strip_model(E=10.0)
    bad.info["E_MPa"] = 3.0
    with pytest.raises(ModelError, match="E_MPa"):
        bad.with_modulus(5.0)


def test_beam_scaled_model_has_one_modulus():
    from magase.scenes.beam import scaled
    from magase.structures import beam_with_magnets
    base = beam_with_magnets(E=100.0, lc=6.0, lc_beam=1.0)
    m = scaled(base, 50.0)
    assert m.info["E_MPa"] == 50.0
    assert all(mat.E == 50.0 for mat in m.materials.values() if getattr(mat, "kind", "") == "elastic")
    assert np.allclose(m.bond_k, base.bond_k / 2, rtol=1e-15)


# ------------------------------------------------------------------ (d) results
def test_backend_name_of_a_summed_lammps_calculator():
    from magase.calculators.lammps import lammps_available
    if not lammps_available():
        pytest.skip(reason="the LAMMPS backend needs the lammps extra: pip install -e \".[lammps]\"")
    from magase.protocols.base import backend_name
    from magase.scenes.solve import make_calc
    model = pinwheel_model()
    rad = np.zeros(model.n_atoms)
    rad[model.magnets] = 0.5
    stop = Contact(10.0, groups={"m": model.magnets}, radius=rad, name="stop")
    stop.lammps = False
    calc = make_calc(model, [Springs(), stop], "lammps")
    assert type(calc).__name__ == "SumCalc"
    assert backend_name(calc) == "lammps+numba"
    assert backend_name(MagnetoMechanical(model, terms=("springs",))) == "numba"


def test_cli_beam_relax_reports_the_model_thickness(tmp_path, monkeypatch):
    import json

    import magase.structures as st
    from magase.cli import main
    real = st.beam_with_magnets
    monkeypatch.setattr(st, "beam_with_magnets", lambda **kw: real(**{**kw, "thickness": 7.0}))
    main(["run", "beam-relax", "--quick", "--out", str(tmp_path), "--steps", "3"])
    res = json.loads((tmp_path / "results.json").read_text())
    assert res["parameters"]["thickness_mm"] == 7.0


def test_describe_terms_reads_the_terms_used():
    from magase.scenes.common import describe_terms
    d = describe_terms([Springs(), ExternalField(UniformField((0, 1, 0))), Dipoles(), Contact(42.0)])
    assert d.split(" + ")[:3] == ["springs", "field", "dipoles"]
    assert "42" in d


# ------------------------------------------------------------------ item 5: .traj with FixRigid
def test_optimizer_trajectory_round_trips_rigid_bodies(tmp_path):
    import ase.io
    from ase.optimize import BFGS

    from magase import Grip
    from magase.constraints import FixPlanar, FixRigid

    model = pinwheel_model()
    model.body_dof["magnet"] = ("x", True)
    atoms = model.to_atoms()
    Grip([5, 6], name="hold", direction=(0.0, 1.0)).attach(atoms)
    atoms.calc = MagnetoMechanical(model, terms=("springs",), field=UniformField((0.0, 20.0, 0.0)))
    path = tmp_path / "x.traj"
    opt = BFGS(atoms, trajectory=str(path), logfile=None)
    opt.run(fmax=1e-9, steps=4)
    frames = ase.io.read(path, ":")
    assert len(frames) >= 3
    got = frames[-1]
    kinds = [type(c).__name__ for c in got.constraints]
    assert kinds == ["Grip", "FixPlanar", "FixRigid"]
    a, b = atoms.constraints[2], got.constraints[2]
    assert isinstance(b, FixRigid) and isinstance(got.constraints[1], FixPlanar)
    assert b.names == a.names
    for k in ("body", "order", "starts", "body_of"):
        assert np.array_equal(getattr(a.bodies, k), getattr(b.bodies, k)), k
    assert np.allclose(a.bodies.ref, b.bodies.ref, rtol=0, atol=1e-12)
    assert np.allclose(a.bodies.w, b.bodies.w, rtol=0, atol=0)
    assert np.array_equal(a.tmask, b.tmask) and np.array_equal(a.tdir, b.tdir) and np.array_equal(a.rmask, b.rmask)
    assert b._dof == a._dof
    g = got.constraints[0]
    assert g.name == "hold" and g.index.tolist() == [5, 6] and np.allclose(g.direction, (0.0, 1.0))
    # the rebuilt constraints act as the originals: same poses
    assert np.allclose(b.poses(got)[1], a.poses(frames[-1])[1])
