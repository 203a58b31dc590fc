"""Protocols on tiny models: recorded observables against independent calculations; outputs; resume."""
from __future__ import annotations

import json

import numpy as np
import pytest
from ase.io import read

from magase import analysis
from magase.calculators import CylindricalIndenter, MagnetoMechanical
from magase.protocols import (DisplacementLoading, FieldRamp, GapScan, Indentation, bisect, loading_path,
                              lock_shape, read_trajectory, relax)
from protocol_models import (MOMENT, clamped_strip, condensed_stiffness, pinwheel_angle, pinwheel_atoms,
                             pinwheel_energy)

TIMING = ("relax_s", "relax_all_s", "wall_time_s", "trial_s")


def _strip_rows(rows):
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def test_field_ramp_balances_torsional_spring(tmp_path):
    """A magnet on a torsional spring turns to the angle where the field torque balances the spring."""
    _, atoms = pinwheel_atoms()
    B = [0.0, 20.0, 50.0, 80.0]
    res = FieldRamp(atoms, B_mT=B, angle_deg=90.0, fmax=1e-9, steps=200).run(tmp_path)
    assert res.converged
    got = res.column("rot_magnet_deg")
    want = [pinwheel_angle(b) for b in B]
    np.testing.assert_allclose(got, want, atol=1e-5)
    np.testing.assert_allclose(res.column("magnet0_deg"), want, atol=1e-5)  # the moment turned with it
    np.testing.assert_allclose(res.column("energy_mJ"), [pinwheel_energy(np.radians(w), b) for w, b in zip(want, B)],
                               rtol=1e-9, atol=1e-12)
    for f in ("trajectory.extxyz", "observables.csv", "results.json", "magnet_angles.png"):
        assert (tmp_path / f).exists(), f
    info = json.loads((tmp_path / "results.json").read_text())
    assert info["status"] == "complete" and info["backend"] == "numba" and info["failures"] == []
    assert info["parameters"]["B_mT"] == B


def test_field_direction_sweep():
    _, atoms = pinwheel_atoms()
    res = FieldRamp(atoms, B_mT=50.0, angle_deg=[90.0, -90.0], fmax=1e-9, steps=200).run()
    assert res.rows[0]["angle_deg"] == pytest.approx(90.0)
    np.testing.assert_allclose(res.column("rot_magnet_deg"), [pinwheel_angle(50, 90), pinwheel_angle(50, -90, 36.0)],
                               atol=1e-5)


def test_extxyz_keeps_arrays(tmp_path):
    _, atoms = pinwheel_atoms()
    FieldRamp(atoms, B_mT=[0.0, 40.0], angle_deg=90.0, fmax=1e-8).run(tmp_path, plot=False)
    plain = read(tmp_path / "trajectory.extxyz", index=":")  # ase gui's reader
    assert len(plain) == 2 and "body" in plain[-1].arrays
    np.testing.assert_allclose(plain[-1].calc.results["dipole"], atoms.arrays["dipole"], atol=1e-8)  # %16.8f
    last = read_trajectory(tmp_path / "trajectory.extxyz")[-1]
    for k in ("body", "dipole", "dipole_angle", "part", "radius", "forces_raw"):
        assert k in last.arrays, k
    np.testing.assert_array_equal(last.arrays["body"], atoms.arrays["body"])
    np.testing.assert_allclose(last.arrays["dipole"], atoms.arrays["dipole"], atol=1e-8)
    np.testing.assert_allclose(last.positions, atoms.positions, atol=1e-7)
    assert last.info["B_mT"] == pytest.approx(40.0)


def test_strip_follows_linear_stiffness():
    """Grip displacement of a clamped strip: reaction = linear stiffness of the network x u."""
    model, atoms, left, right = clamped_strip()
    k = condensed_stiffness(atoms, left.index, right.index, (1.0, 0.0))
    u = [1e-3, 2e-3, -1e-3]
    res = DisplacementLoading(atoms, right, u, direction=(1, 0), length0=12.0, area=2 * 0.866,
                              fmax=1e-10, steps=200).run()
    assert res.converged
    np.testing.assert_allclose(res.column("reaction_N"), k * np.array(u), rtol=2e-3)
    np.testing.assert_allclose(res.column("strain"), np.array(u) / 12.0)
    # the clamp holds what the grip pushes
    assert left.get_reaction(atoms)[0] == pytest.approx(-right.get_reaction(atoms)[0], rel=1e-6)


def test_loading_unloading_returns():
    _, atoms, left, right = clamped_strip(direction=(0.0, 1.0))  # right end on a vertical roller
    path = loading_path(0.05, 2, back=True)
    res = DisplacementLoading(atoms, right, path, direction=(1, 0), fmax=1e-9, steps=300).run()
    assert res.converged and res.rows[-1]["energy_mJ"] == pytest.approx(0.0, abs=1e-12)
    f = res.column("reaction_N")
    assert f[1] > f[0] > 0 and f[1] == pytest.approx(f[2] * 2, rel=1e-2)  # symmetric path: same force at 0.025


def test_indentation_then_release(tmp_path):
    model, atoms, left, right = clamped_strip()
    ind = CylindricalIndenter(center=(6.0, -2.5), radius=2.0, stiffness=50.0, name="indenter")
    atoms.calc = MagnetoMechanical(model, terms=("springs", ind))
    res = Indentation(atoms, "indenter", heights=[0.8, 1.0], direction=(0, 1), fmax=1e-9, steps=500).run(tmp_path)
    assert res.converged
    up = res.rows[1]
    assert up["reaction_y_N"] < 0 and up["E_indenter_mJ"] > 0  # the strip pushes the indenter down
    rel = res.rows[-1]
    assert rel["released"] == 1 and rel["energy_mJ"] == pytest.approx(0.0, abs=1e-10)


def test_indenter_force_balance():
    model, atoms, left, right = clamped_strip()
    ind = CylindricalIndenter(center=(6.0, -2.5), radius=2.0, stiffness=50.0, name="indenter")
    atoms.calc = MagnetoMechanical(model, terms=("springs", ind))
    p = Indentation(atoms, "indenter", heights=[1.0], direction=(0, 1), release_increments=0, fmax=1e-9, steps=500)
    res = p.run()
    held = left.get_reaction(atoms) + right.get_reaction(atoms)
    np.testing.assert_allclose(held, np.asarray(atoms.calc.results["indenter_reaction"]), atol=1e-7)
    assert res.rows[0]["reaction_N"] == pytest.approx(atoms.calc.results["indenter_reaction"][1])
    assert res.rows[0]["reaction_N"] < -1e-3


def _two_magnets():
    """Two rigid two-atom bodies with moments along +x, joined by one spring of rest length 1 mm."""
    from magase import Model
    pos = np.array([[-1.5, 0.0], [-0.5, 0.0], [-1.0, 0.0], [0.5, 0.0], [1.5, 0.0], [1.0, 0.0]])
    body = np.array([0, 0, 0, 1, 1, 1])
    dip = np.zeros((6, 3))
    dip[[2, 5], 0] = MOMENT
    model = Model(positions=pos, masses=np.full(6, 1e-3), body=body, bonds=np.array([[1, 3]]),
                  bond_k=np.array([0.2]), bond_r0=np.array([1.0]), dipole=dip, body_names=["a", "b"])
    atoms = model.to_atoms()
    atoms.calc = MagnetoMechanical(model, terms=("springs", "dipoles"))
    return model, atoms


def test_gap_scan_energy_by_term(tmp_path):
    _, atoms = _two_magnets()
    gaps = [0.5, 1.0, 2.0, 3.0]
    res = GapScan(atoms, ("a", "b"), gaps, fmax=1e-9).run(tmp_path)
    np.testing.assert_allclose(res.column("gap_measured_mm"), gaps, atol=1e-12)
    g = np.array(gaps)
    np.testing.assert_allclose(res.column("E_springs_mJ"), 0.2 * (g - 1.0) ** 2, atol=1e-12)
    d = g + 1.0  # centre distance: gap + 2 x 0.5 mm
    np.testing.assert_allclose(res.column("E_dipoles_mJ"), -2e5 * MOMENT**2 / d**3, rtol=1e-9)
    assert (tmp_path / "energy_gap.png").exists()
    # force on b along x: spring pulls back beyond r0, dipoles attract
    fb = -2 * 0.2 * (g - 1.0) - 6e5 * MOMENT**2 / d**4
    np.testing.assert_allclose(res.column("force_b_N"), fb, rtol=1e-7, atol=1e-12)


def test_shape_lock_zero_energy_and_scaled_stiffness():
    model, atoms, left, right = clamped_strip()
    right.displacement = np.array([0.0, 0.3])
    relax(atoms, fmax=1e-9)
    assert atoms.get_potential_energy() > 0
    locked, a2 = lock_shape(atoms, model, E_scale=10.0, terms=("springs",))
    assert a2.get_potential_energy() == pytest.approx(0.0, abs=1e-20)
    assert np.abs(a2.get_forces()).max() < 1e-12
    np.testing.assert_allclose(locked.bond_k, 10 * model.bond_k)
    np.testing.assert_allclose(locked.positions, atoms.positions[:, :2])


def test_resume_matches_uninterrupted(tmp_path):
    B = [0.0, 30.0, 60.0, 90.0]
    _, a1 = pinwheel_atoms()
    full = FieldRamp(a1, B_mT=B, angle_deg=90.0, fmax=1e-9).run(tmp_path / "full", plot=False)
    _, a2 = pinwheel_atoms()
    part = FieldRamp(a2, B_mT=B, angle_deg=90.0, fmax=1e-9).run(tmp_path / "cut", stop_after=2, plot=False)
    assert not part.complete and len(part.rows) == 2
    _, a3 = pinwheel_atoms()  # a fresh process would start from nothing but the folder
    done = FieldRamp(a3, B_mT=B, angle_deg=90.0, fmax=1e-9).run(tmp_path / "cut", plot=False)
    assert done.complete
    assert _strip_rows(done.rows) == _strip_rows(full.rows)
    np.testing.assert_array_equal(a3.positions, a1.positions)
    assert len(read(tmp_path / "cut" / "trajectory.extxyz", index=":")) == len(B)


def test_resume_drops_frames_after_checkpoint(tmp_path):
    """A crash between writing a frame and the checkpoint leaves an extra frame: resume drops it."""
    from ase.io import write
    B = [0.0, 30.0, 60.0]
    _, a = pinwheel_atoms()
    FieldRamp(a, B_mT=B, angle_deg=90.0, fmax=1e-9).run(tmp_path, stop_after=1, plot=False)
    write(tmp_path / "trajectory.extxyz", a, append=True)  # the stray frame
    _, b = pinwheel_atoms()
    res = FieldRamp(b, B_mT=B, angle_deg=90.0, fmax=1e-9).run(tmp_path, plot=False)
    assert len(res.rows) == 3 and len(read(tmp_path / "trajectory.extxyz", index=":")) == 3


def test_resume_drops_a_half_written_frame(tmp_path):
    """Ctrl-C while a frame is being written leaves a frame no extxyz reader can parse (CI saw
    "Frame has 619 atoms, expected 1380"): resume cuts the file back to its checkpointed length."""
    B = [0.0, 30.0, 60.0]
    _, a1 = pinwheel_atoms()
    full = FieldRamp(a1, B_mT=B, angle_deg=90.0, fmax=1e-9).run(tmp_path / "full", plot=False)
    _, a = pinwheel_atoms()
    FieldRamp(a, B_mT=B, angle_deg=90.0, fmax=1e-9).run(tmp_path / "cut", stop_after=1, plot=False)
    traj = tmp_path / "cut" / "trajectory.extxyz"
    whole = traj.read_text()
    traj.write_text(whole + whole[: len(whole) // 3])  # the next frame, cut off a third of the way
    with pytest.raises(Exception):
        read(traj, index=":")
    _, b = pinwheel_atoms()
    res = FieldRamp(b, B_mT=B, angle_deg=90.0, fmax=1e-9).run(tmp_path / "cut", plot=False)
    assert _strip_rows(res.rows) == _strip_rows(full.rows)
    frames = read(traj, index=":")
    assert len(frames) == 3
    np.testing.assert_array_equal(frames[-1].positions, read(tmp_path / "full" / "trajectory.extxyz").positions)


def test_a_checkpoint_of_a_longer_run_is_not_resumed(tmp_path):
    """A folder checkpointed after 3 increments, reused by a 2-increment protocol: afresh, with a warning."""
    from magase.errors import StaleCheckpointWarning
    _, a = pinwheel_atoms()
    FieldRamp(a, B_mT=[0.0, 30.0, 60.0, 90.0], angle_deg=90.0, fmax=1e-9).run(tmp_path, stop_after=3, plot=False)
    _, b = pinwheel_atoms()
    with pytest.warns(StaleCheckpointWarning, match="another run"):
        res = FieldRamp(b, B_mT=[0.0, 30.0], angle_deg=90.0, fmax=1e-9).run(tmp_path, plot=False)
    assert res.complete and len(res.rows) == 2
    assert len(read(tmp_path / "trajectory.extxyz", index=":")) == 2


def test_a_checkpoint_of_other_code_is_not_resumed(tmp_path, monkeypatch):
    """A folder checkpointed by other magase code (a fix in between): afresh, with a warning; the same
    code resumes it."""
    import warnings
    from magase.errors import StaleCheckpointWarning
    import magase.protocols.base as base
    _, a = pinwheel_atoms()
    FieldRamp(a, B_mT=[0.0, 30.0, 60.0], angle_deg=90.0, fmax=1e-9).run(tmp_path, stop_after=2, plot=False)
    real = base.code_digest()
    monkeypatch.setattr(base, "code_digest", lambda: "0" * 16 if real != "0" * 16 else "1" * 16)
    _, b = pinwheel_atoms()
    with pytest.warns(StaleCheckpointWarning, match="magase's code"):
        res = FieldRamp(b, B_mT=[0.0, 30.0, 60.0], angle_deg=90.0, fmax=1e-9).run(tmp_path, stop_after=2, plot=False)
    assert len(res.rows) == 2
    monkeypatch.undo()
    _, c = pinwheel_atoms()
    with pytest.warns(StaleCheckpointWarning, match="magase's code"):  # the other code's checkpoint, this code
        FieldRamp(c, B_mT=[0.0, 30.0, 60.0], angle_deg=90.0, fmax=1e-9).run(tmp_path, stop_after=2, plot=False)
    _, d = pinwheel_atoms()
    with warnings.catch_warnings():
        warnings.simplefilter("error", StaleCheckpointWarning)
        res = FieldRamp(d, B_mT=[0.0, 30.0, 60.0], angle_deg=90.0, fmax=1e-9).run(tmp_path, plot=False)
    assert res.complete and len(res.rows) == 3


def test_small_budget_is_recorded_as_failure(tmp_path):
    _, atoms = pinwheel_atoms()
    res = FieldRamp(atoms, B_mT=[80.0], angle_deg=90.0, solver="lbfgs", fmax=1e-9, steps=2).run(tmp_path)
    assert not res.converged and res.rows[0]["converged"] == 0
    info = json.loads((tmp_path / "results.json").read_text())
    assert info["converged"] is False and "raise steps" in info["failures"][0]["message"]


def test_bisect_finds_critical_field(tmp_path):
    """Critical B at which the pinwheel turns past 20 deg, against the independent balance."""
    calls = []

    def turns(B, folder):
        calls.append(B)
        _, atoms = pinwheel_atoms((0.0, B, 0.0))
        r = relax(atoms, fmax=1e-10, steps=200)
        rot = float(analysis.body_rotations(atoms)[0])
        return rot > 20.0, {"rot_deg": rot, "converged": int(r.converged)}

    res = bisect(turns, 0.0, 100.0, tol=0.05, out=tmp_path, parameter="B_mT")
    th = np.radians(20.0)
    h = 1e-6
    torque = (pinwheel_energy(th + h, 0) - pinwheel_energy(th - h, 0)) / (2 * h)
    B_c = torque / (MOMENT * np.cos(th))  # field along +y: torque m B cos(theta)
    lo, hi = res["critical"]
    assert lo <= B_c <= hi and hi - lo < 0.05
    n = len(calls)
    again = bisect(turns, 0.0, 100.0, tol=0.05, out=tmp_path, parameter="B_mT")
    assert len(calls) == n and again["critical"] == res["critical"]  # resumed from the folder


def test_dynamic_field_ramp_settles_at_the_balance():
    """The paper's way: MD with the field ramped during each increment, then held."""
    from magase.protocols import MDSettings, stable_timestep
    _, atoms = pinwheel_atoms()
    md = MDSettings(timestep=0.2 * stable_timestep(atoms), friction=2.0, steps=3000, check_every=20)
    res = FieldRamp(atoms, B_mT=[25.0, 50.0, 50.0], angle_deg=90.0, solver="md", md=md, dynamic=True,
                    fmax=1e-6).run()
    assert res.rows[-1]["rot_magnet_deg"] == pytest.approx(pinwheel_angle(50.0), abs=1e-3)


def test_bisect_does_not_reuse_another_evaluations_trials(tmp_path):
    """Trials are read back for the same evaluation only: a different key starts afresh."""
    calls = []

    def above(v, folder, threshold=30.0):
        calls.append(v)
        return v > threshold

    first = bisect(above, 0.0, 100.0, tol=1.0, out=tmp_path, parameter="B_mT", key={"solver": "a"})
    n = len(calls)
    again = bisect(above, 0.0, 100.0, tol=1.0, out=tmp_path, parameter="B_mT", key={"solver": "a"})
    assert len(calls) == n and again["critical"] == first["critical"]  # resumed: nothing recomputed
    other = bisect(lambda v, f: above(v, f, 60.0), 0.0, 100.0, tol=1.0, out=tmp_path, parameter="B_mT",
                   key={"solver": "b"})
    assert len(calls) > n and 59.0 <= other["critical"][0] < other["critical"][1] <= 61.0


def test_bisect_does_not_reuse_trials_of_other_code(tmp_path, monkeypatch):
    """The same evaluation and key, made by other magase code: afresh."""
    import magase.protocols.base as base
    calls = []

    def above(v, folder):
        calls.append(v)
        return v > 30.0

    bisect(above, 0.0, 100.0, tol=1.0, out=tmp_path, parameter="B_mT", key={"solver": "a"})
    n = len(calls)
    monkeypatch.setattr(base, "code_digest", lambda: "other code")
    again = bisect(above, 0.0, 100.0, tol=1.0, out=tmp_path, parameter="B_mT", key={"solver": "a"})
    assert len(calls) == 2 * n and 29.0 <= again["critical"][0] < again["critical"][1] <= 31.0
