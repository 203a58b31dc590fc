"""S2 second stage on the quick mesh: actuate, lock, compress between walls (lattice-compression).

What the quick mesh resolves: the straight lattice (0 mT) is stiffer than the curved one
(80 mT), and it buckles (its lowest eigenvalue dips to zero) early, confirmed by perturbed
relaxations along the mode; the curved one does not buckle that early. Bad inputs stop
with a named error.
"""
from __future__ import annotations

import numpy as np
import pytest

from magase.calculators import ExternalField, HarmonicWall, Springs, UniformField
from magase.errors import ParameterError
from magase.protocols import lock_shape
from magase.scenes import SCENES
from magase.scenes import compression
from magase.scenes.solve import make_calc
from magase.structures import compact_square_lattice


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("compress")
    return SCENES["lattice-compression"].run(out, quick=True, fields=(0, 80), travel_mm=1.2, increments=10,
                                             cross_check_buckling=True), out


def test_modulus_falls_from_0_to_80_mT(quick):
    res, out = quick
    c0, c80 = res["curves"]
    assert not c0["failures"] and not c80["failures"]
    assert c0["effective_modulus_MPa"] > 1.5 * c80["effective_modulus_MPa"] > 0
    assert res["trend"]["flat"]["modulus_falls_with_B"]
    assert c80["magnet_rotation_inner_deg"] > 15.0 and c0["magnet_rotation_inner_deg"] == 0.0
    assert (out / "stress_strain-builder-flat.png").exists()


def test_straight_lattice_buckles_by_eigenvalue_and_the_check_confirms(quick):
    res, out = quick
    b = res["curves"][0]["buckling"]
    assert b is not None and 0.005 < b["strain"] < 0.03
    if b["kind"].startswith("imperfect"):  # the eigenvalue dips to (nearly) zero and rises again
        assert b["lambda_min_at_onset_N_per_mm"] < 0.1 * b["lambda_min_first_N_per_mm"]
    cc = b["cross_check"]  # the fundamental state loses its stability between 0.95 and 1.05 x the onset
    assert cc["confirmed"], cc["not_confirmed_because"]
    assert cc["before"]["lambda_fundamental_N_per_mm"] > 0 > cc["past"]["lambda_fundamental_N_per_mm"]
    assert cc["before"]["states"] == 1 and min(map(abs, cc["past"]["amplitudes_mm"])) > cc["eps_mm"]
    assert (out / "mode-B0mT-builder-flat.png").exists()
    assert res["curves"][1]["buckling"] is None  # the curved lattice buckles later than this travel


def test_lock_refuses_an_unrelaxed_state():
    model = compact_square_lattice(lc=1.5)
    a = model.to_atoms()
    a.calc = make_calc(model, [Springs(), ExternalField(UniformField((0.0, 80.0, 0.0)))])
    with pytest.raises(ParameterError, match="not relaxed"):
        lock_shape(a, model, E_scale=800.0)


def test_walls_inside_the_lattice_and_travel_past_the_gap_are_refused():
    model = compact_square_lattice(lc=1.5)
    p = model.positions
    bottom, top = compression.walls_for(model, p, "flat", 2000.0, 1.5)
    compression.check_walls(p, bottom, top)  # touching is fine
    inside = HarmonicWall((0.0, p[:, 1].max() - 1.0), (0.0, -1.0), 2000.0, name="top_wall")
    with pytest.raises(ParameterError, match="top_wall starts inside the lattice: atom"):
        compression.check_walls(p, bottom, inside)
    with pytest.raises(ParameterError, match="through each other"):
        compression.check_travel(50.0, float(top.position[1] - bottom.position[1]))
    with pytest.raises(ParameterError, match="option wall"):
        compression.walls_for(model, p, "sticky", 2000.0, 1.5)


def test_published_curved_lattices_are_found_or_named(tmp_path, monkeypatch):
    from conftest import shared_file
    shared_file("lammps-data", "compression-curved", "square-achiral-compact-3x3-B80mT-curved.lam")
    monkeypatch.delenv("MAGASE_REFERENCE", raising=False)
    assert compression._curved_file(80.0).name == "square-achiral-compact-3x3-B80mT-curved.lam"
    with pytest.raises(ParameterError, match="0, 20, 40, 60, 80, 100 mT only, got 30 mT"):
        compression._curved_file(30.0)
    monkeypatch.setenv("MAGASE_REFERENCE", str(tmp_path))
    with pytest.raises(ParameterError, match=r"B80mT-curved.lam is not in MAGASE_REFERENCE=.*source='builder'"):
        SCENES["lattice-compression"].run(tmp_path / "o", quick=True, source="published-curved", fields=(80,))
    assert not (tmp_path / "o").exists()  # nothing written


def test_bad_modulus_range_is_refused(tmp_path):
    with pytest.raises(ParameterError, match="modulus_strain"):
        SCENES["lattice-compression"].run(tmp_path / "o", quick=True, modulus_strain=(0.01, 0.0))


def test_lammps_backend_gives_the_same_curve(tmp_path):
    pytest.importorskip("lammps", reason="the LAMMPS backend needs the lammps extra: pip install -e \".[lammps]\"")
    kw = dict(quick=True, fields=(0,), travel_mm=0.3, increments=1, mesh_mm=1.5, cross_check_buckling=False)
    ref = SCENES["lattice-compression"].run(tmp_path / "n", **kw)["curves"][0]
    lmp = SCENES["lattice-compression"].run(tmp_path / "l", backend="lammps", **kw)["curves"][0]
    assert not ref["failures"] and not lmp["failures"]
    np.testing.assert_allclose(lmp["stress_MPa"], ref["stress_MPa"], rtol=1e-6)
    assert lmp["effective_modulus_MPa"] == pytest.approx(ref["effective_modulus_MPa"], rel=1e-6)


def test_md_settles_each_increment_and_matches_the_quasi_static_curve(tmp_path):
    kw = dict(quick=True, fields=(0,), travel_mm=0.2, increments=1, mesh_mm=1.5, cross_check_buckling=False)
    ref = SCENES["lattice-compression"].run(tmp_path / "n", **kw)["curves"][0]
    res = SCENES["lattice-compression"].run(tmp_path / "m", solver="md", **kw)
    c = res["curves"][0]
    # each increment: 2000 steps with the wall moving, then damped MD at rest until fmax < 1e-5 N
    assert not c["failures"] and len(c["stress_MPa"]) == 7
    np.testing.assert_allclose(c["stress_MPa"], ref["stress_MPa"], rtol=1e-5)
    assert c["effective_modulus_MPa"] == pytest.approx(ref["effective_modulus_MPa"], rel=1e-5)
    lo, hi = res["parameters"]["md_wall_rate_mm_per_s_range"]
    assert 0 < lo <= hi


def test_md_without_settling_says_it_is_not_at_equilibrium(tmp_path):
    res = SCENES["lattice-compression"].run(tmp_path, quick=True, solver="md", fields=(0,), travel_mm=0.2,
                                            increments=1, mesh_mm=1.5, md_steps=200, md_settle_steps=0)
    c = res["curves"][0]
    assert len(c["stress_MPa"]) == 7 and np.all(np.isfinite(c["stress_MPa"]))
    # 200 steps of 1e-4 ms per increment and no settling: every row is recorded as failed, no modulus made
    assert len(c["failures"]) == 7 and "not at equilibrium" in c["failures"][0]["message"]
    assert c["effective_modulus_MPa"] is None


def test_scene_refuses_a_travel_past_the_walls_overlap_before_compressing(tmp_path):
    with pytest.raises(ParameterError, match=r"travel of 60 mm would push the walls through each other"):
        SCENES["lattice-compression"].run(tmp_path / "o", quick=True, fields=(0,), travel_mm=60.0, mesh_mm=1.5)


def test_md_timestep_is_chosen_stable_or_refused_by_name(tmp_path):
    from magase.scenes.compression_md import DECK_TIMESTEP_MS, fit_timestep
    from magase.scenes.common import md_settings
    from magase.solvers.md import stable_timestep
    model = compact_square_lattice(lc=1.5)
    a = model.to_atoms()
    a.calc = make_calc(model, [Springs()], "numba")
    cap = 0.9 * stable_timestep(a)
    auto = md_settings(0.0, 0.1, 10)
    assert fit_timestep(auto, a, "test").timestep == pytest.approx(min(DECK_TIMESTEP_MS, cap))
    big = 10 * cap / DECK_TIMESTEP_MS  # a stage whose deck step (x big) is past the limit: auto takes the limit
    assert fit_timestep(auto, a, "test", scale=big).timestep == pytest.approx(cap)
    assert fit_timestep(md_settings(0.5 * cap, 0.1, 10), a, "test").timestep == pytest.approx(0.5 * cap)
    with pytest.raises(ParameterError, match="md_timestep"):
        fit_timestep(md_settings(2 * cap, 0.1, 10), a, "test")
    # the scene refuses it before any MD step (the actuation's, its step x sqrt(2400 / 3))
    with pytest.raises(ParameterError, match="option md_timestep = 1 ms"):
        SCENES["lattice-compression"].run(tmp_path, quick=True, solver="md", fields=(0,), travel_mm=0.2,
                                          increments=1, mesh_mm=1.5, md_timestep=1.0)
