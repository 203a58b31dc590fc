"""S3 (cell-buckling): the builder against the authors' data file, the sweep's outcome, bad input."""
from __future__ import annotations

import numpy as np
import pytest

from magase.calculators import Contact, ExternalField, MagnetoMechanical, Springs
from magase.calculators.fields import DipoleSource
from magase.errors import ParameterError
from magase.scenes import SCENES
from magase.scenes import cell
from magase.solvers import relax
from magase.structures import cellular_solid

from conftest import shared_file


def _lowest_eigenvalue(model, current=0.0):
    """Lowest eigenvalue (N/mm) of the relaxed cell with the centre held, coil at the deck's place."""
    a = model.to_atoms()
    coil = DipoleSource((*cell.structure_centre(model), cell.SOURCE_Z_MM), (0, 0, cell.MOMENT_PER_A), current)
    a.calc = MagnetoMechanical(model, terms=[Springs(), ExternalField(coil),
                                             Contact(cell.CONTACT_N_PER_MM, groups={"e": cell.contact_group(model)})])
    from magase import analysis
    analysis.rigid_fix(a).set_dof(cell.centre_magnet(model), "fixed")
    r = relax(a, "exact", fmax=1e-7, steps=100)
    assert r.converged
    return r.stability.eigenvalues[0]


def test_deck_constants_through_units():
    assert cell.SOURCE_Z_MM == pytest.approx(-15.0)
    assert cell.MOMENT_PER_A == pytest.approx(0.292)
    assert cell.CONTACT_N_PER_MM == pytest.approx(5.0)


def test_builder_is_the_published_mesh_and_the_data_file_differs_in_rim_stiffness():
    """Same nodes and bonds as the published mesh; the authors' file keeps the four inner holes'
    rim bonds at full stiffness, and hole_rims='published' reproduces its soft-mode stiffness."""
    from magase.io import read_lammps_data
    lam = read_lammps_data(shared_file("lammps-data", "cell-lc025.lam"))
    halved = cellular_solid(lc=0.25)
    pub = cellular_solid(lc=0.25, hole_rims="published")
    k_int = pub.bond_k.max()
    # boundary bonds at half stiffness: every rim in the builder, all but the inner rims in the file
    assert (lam.bond_k < 0.75 * k_int).sum() == (pub.bond_k < 0.75 * k_int).sum() == 624
    assert (halved.bond_k < 0.75 * k_int).sum() == 1104
    assert len(halved.bonds) == len(pub.bonds)
    # the same geometry: every magnet where the file has it (file offset by its own centre)
    c_lam = lam.positions[lam.magnets] - cell.structure_centre(lam)
    c_b = pub.positions[pub.magnets]
    assert np.abs(np.sort(c_lam, axis=0) - np.sort(c_b, axis=0)).max() < 0.03
    l_lam, l_pub, l_half = (_lowest_eigenvalue(m) for m in (lam, pub, halved))
    assert l_pub == pytest.approx(l_lam, rel=0.05)
    assert l_half < 0.75 * l_lam  # the halved inner rims: a softer buckling mode


def test_centre_magnet_by_name_and_by_position():
    m = cellular_solid(lc=1.0)
    k = cell.centre_magnet(m)
    assert m.body_names[k] == m.info["centre_magnet"]
    assert np.allclose(cell.body_centroids(m.positions, m)[k], 0.0, atol=1e-9)
    m.info["centre_magnet"] = None  # as a data file: found by position
    assert cell.centre_magnet(m) == k


def test_twist_is_signed_and_zero_at_rest():
    m = cellular_solid(lc=1.0)
    c0 = cell.body_centroids(m.positions, m)
    k = cell.centre_magnet(m)
    th = np.radians(10.0)
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    assert cell.twist_deg(c0, c0, k) == pytest.approx(0.0, abs=1e-12)
    assert cell.twist_deg(c0 @ rot.T, c0, k) == pytest.approx(10.0)
    assert cell.twist_deg(c0 @ rot, c0, k) == pytest.approx(-10.0)
    assert cell.classify(10.0) == cell.classify(-10.0) == "buckled"
    assert cell.classify(0.5) == "unbuckled"


@pytest.fixture(scope="module")
def quick_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("cell")
    return SCENES["cell-buckling"].run(out, quick=True, lc_mm=0.75, current_max_A=5.0, current_step_A=0.5,
                                       bracket_A=0.25, magnets="point"), out  # the sweep, not the magnet model


def test_quick_sweep_buckles_up_and_unbuckles_lower_down(quick_sweep):
    res, out = quick_sweep
    up, down = res["buckling"], res["unbuckling"]
    assert up["found"] and down["found"]
    assert down["critical_A"] < up["critical_A"] - 0.5  # hysteresis
    assert up["bracket_A"][1] - up["bracket_A"][0] <= 0.25
    twist_up = [r["twist_deg"] for r in res["up"]["rows"]]
    assert abs(twist_up[0]) < 1e-6 and abs(twist_up[-1]) > 30.0
    assert abs(res["down"]["rows"][-1]["twist_deg"]) < 1.0  # back to the symmetric state at 0 A
    assert (out / "hysteresis.png").stat().st_size > 0
    assert all(r["status"] == "minimum" for r in res["up"]["rows"] + res["down"]["rows"])


def test_quick_sweep_eigenvalue_falls_to_the_jump(quick_sweep):
    res, _ = quick_sweep
    eig = res["eigenvalue_critical"]
    lam = [r["lambda_min_N_per_mm"] for r in res["up"]["rows"][:res["buckling"]["increment"]]]
    assert all(np.diff(lam) < 0)  # the buckling mode softens as the current rises
    assert eig["limit_point_A"] == pytest.approx(res["buckling"]["critical_A"], abs=0.5)


def test_never_buckles_is_text_not_a_number(tmp_path):
    res = SCENES["cell-buckling"].run(tmp_path, quick=True, lc_mm=1.0, current_max_A=1.0, current_step_A=0.5,
                                      bracket_A=0.25, magnets="point")
    assert res["buckling_current_A"] == "no buckling up to 1 A"
    assert res["buckling"]["found"] is False


@pytest.mark.parametrize("opts,match", [
    ({"source_z_mm": 0.0}, r"coil at \[0.0, -0.0, 0.0\] mm is inside magnet 'Magnetic#5'"),  # the finite default
    ({"source_z_mm": 0.0, "magnets": "point"}, r"magnet 'Magnetic#5' .* sits on the coil"),
    ({"held": "Elastic"}, r"held: 'Elastic' is a part, not a magnet"),
    ({"held": "nothing"}, r"held: 'nothing' is not a body of this model"),
    ({"current_step_A": 0.0}, r"current_step_A"),
    ({"bracket_A": 0.5}, r"bracket_A must be below current_step_A"),
])
def test_bad_input_named(tmp_path, opts, match):
    with pytest.raises(ParameterError, match=match):
        SCENES["cell-buckling"].run(tmp_path / "x", quick=True, lc_mm=1.0, **opts)
    assert not (tmp_path / "x").exists()


def test_bifurcation_bracket_is_not_pushed_past_the_jump(quick_sweep):
    """A bisection trial that jumps to the collapsed branch is past the instability, not stable:
    the stable end of the bracket is on the unbuckled branch with lambda_min -> 0+."""
    res, _ = quick_sweep
    ev = next(e for e in res["up"]["events"] if e["increment"] == res["buckling"]["increment"])
    k = res["buckling"]["increment"]
    lam_before = res["up"]["rows"][k - 1]["lambda_min_N_per_mm"]  # the last unbuckled increment
    stable_end = ev.get("eigenvalues_stable_end_N_per_mm") or ev.get("eigenvalues_before_N_per_mm")
    assert 0 < stable_end[0] < 0.5 * lam_before


def test_lammps_backend_gives_the_same_sweep(tmp_path, capfd):
    """The default (chosen) finite magnets on LAMMPS: the same sweep as numba, their field term in numba
    beside LAMMPS, said on stderr in one line and in results.json."""
    pytest.importorskip("lammps", reason="the LAMMPS backend needs the lammps extra: pip install -e \".[lammps]\"")
    kw = dict(quick=True, lc_mm=1.0, current_max_A=1.0, current_step_A=0.5, bracket_A=0.25)
    a = SCENES["cell-buckling"].run(tmp_path / "numba", **kw)
    assert "backend_note" not in a["model_choice"] and "has no LAMMPS term" not in capfd.readouterr().err
    b = SCENES["cell-buckling"].run(tmp_path / "lammps", backend="lammps", **kw)
    note = [ln for ln in capfd.readouterr().err.splitlines() if "has no LAMMPS term" in ln]
    assert len(note) == 1 and "magnets=tabulated" in note[0] and "-o model=paper" in note[0]
    assert b["model_choice"]["backend_note"] == note[0] and b["magnets"]["model"] == "tabulated"
    mm = a["model_choice"]["magnet_model"]  # the default's magnet model, chosen by the rule, recorded
    assert mm["chosen_settings"] == {"magnets": "tabulated"} and mm["chosen_within_tolerance"]
    assert a["model_choice"]["this_run"]["magnets"] == "tabulated"
    for way in ("up", "down"):
        ea = [r["energy_mJ"] for r in a[way]["rows"]]
        eb = [r["energy_mJ"] for r in b[way]["rows"]]
        assert np.allclose(ea, eb, rtol=1e-7, atol=1e-9)
        sa = [r["spread_mm"] for r in a[way]["rows"]]
        sb = [r["spread_mm"] for r in b[way]["rows"]]
        assert np.allclose(sa, sb, atol=1e-7)


def test_md_solver_runs_the_sweep_dynamically(tmp_path):
    res = SCENES["cell-buckling"].run(tmp_path, quick=True, solver="md", lc_mm=1.0, current_max_A=1.0,
                                      current_step_A=0.5, bracket_A=0.25, md_steps=200, magnets="point")
    assert res["solver"] == "md" and res["up"]["rows"][-1]["current_A"] == 1.0
    assert res["up"]["events"] == []  # dynamics: no bisection, the classifier alone


def test_eigenvalue_extrapolation_of_a_linear_and_a_square_root_fall():
    rows = [{"current_A": i, "lambda_min_N_per_mm": 3.0 - i} for i in (0.0, 1.0, 2.0)]
    assert cell.eigen_critical(rows, 3)["bifurcation_A"] == pytest.approx(3.0)
    rows = [{"current_A": i, "lambda_min_N_per_mm": np.sqrt(3.0 - i)} for i in (0.0, 1.0, 2.0)]
    assert cell.eigen_critical(rows, 3)["limit_point_A"] == pytest.approx(3.0)
    assert cell.eigen_critical(rows[:1], 1) is None
