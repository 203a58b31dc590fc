"""Item 3 of issue 17: each studied scene's default model is its study's cheapest variant within the
stated tolerance (from the saved numbers); model=paper is one option away; results.json says which."""
import json

import pytest

from magase.errors import ParameterError
from magase.scenes import SCENES, model_choice
from magase.study import measured


def _fake(monkeypatch, variants, reference=10.0, tol=0.01, how="Richardson limit"):
    monkeypatch.setitem(measured.MEASURED, "fake", {
        "command": "x", "run": "y", "unit": "mm", "tolerance": tol, "cost": "s",
        "default": {"lc": 0.4}, "reference": reference, "reference_how": how, "variants": variants})


def test_the_cheapest_variant_within_tolerance_is_chosen(monkeypatch):
    _fake(monkeypatch, [{"knob": "lc", "value": 0.8, "key": 9.0, "cost": 1.0},      # 10 %: out
                        {"knob": "lc", "value": 0.4, "key": 9.95, "cost": 3.0},     # 0.5 %: in
                        {"knob": "lc", "value": 0.3, "key": 9.999, "cost": 2.0},    # in and cheaper
                        {"knob": "lc", "value": 0.2, "key": 10.0, "cost": 0.5, "error_known": False}])
    c = model_choice.choose("fake")
    assert c["settings"] == {"lc": 0.3} and c["within_tolerance"]
    assert c["error"] == pytest.approx(1e-4)


def test_no_variant_within_tolerance_keeps_the_default_and_says_so(monkeypatch):
    _fake(monkeypatch, [{"knob": "lc", "value": 0.4, "key": 9.0, "cost": 3.0},
                        {"knob": "lc", "value": 0.2, "key": 10.0, "cost": 9.0, "error_known": False}],
          how="finest lc = 0.2")
    c = model_choice.choose("fake")  # the reference itself (error unknown) is never "within tolerance"
    assert c["settings"] == {"lc": 0.4} and not c["within_tolerance"] and c["error"] == pytest.approx(0.1)
    assert "lower bound" in c["why"]


def test_scene_defaults_are_the_chosen_variants():
    bu = model_choice.choose("beam-unfold")
    assert SCENES["beam-unfold"].options["lc_beam_mm"] == bu["settings"]["lc_beam_mm"] == 0.25
    assert bu["within_tolerance"] and bu["error"] < 0.013
    cb = model_choice.choose("cell-buckling")
    assert not cb["within_tolerance"] and SCENES["cell-buckling"].options["lc_mm"] == 0.25
    assert SCENES["magnet-pair-accuracy"].options["table_nodes"] == 40


def test_model_paper_is_one_option_away_and_explicit_options_win():
    v = SCENES["beam-unfold"].values(model="paper")
    assert (v["lc_beam_mm"], v["magnets"], v["gap_step_mm"]) == (0.2, "point", 0.25)
    assert SCENES["beam-unfold"].values(model="paper", lc_beam_mm=0.3)["lc_beam_mm"] == 0.3
    assert SCENES["beam-unfold"].values(quick=True, model="paper")["lc_beam_mm"] == 0.4  # --quick stays quick
    c = SCENES["cell-buckling"].values(model="paper")
    assert c["hole_rims"] == "published" and c["lc_mm"] == 0.25
    assert SCENES["lattice-actuation"].values(model="paper")["compact_springs"] == "regular"
    with pytest.raises(ParameterError, match="option model"):
        SCENES["beam-unfold"].values(model="best")


def test_results_record_the_model_and_its_measured_error(tmp_path):
    res = SCENES["magnet-pair-accuracy"].run(tmp_path, quick=True, L_over_d=[1.1], models=["point"],
                                             table_nodes=40)
    rec = json.loads((tmp_path / "results.json").read_text())["model_choice"]
    assert rec == res["model_choice"]
    assert rec["model"] == "chosen" and rec["chosen_variant"] == {"table_nodes": 40}
    assert rec["chosen_error"] == pytest.approx(7.7e-8) and rec["chosen_within_tolerance"]
    assert rec["this_run_is_the_model"] and rec["this_run_measured_error"] == pytest.approx(7.7e-8)
    assert "magase study accuracy magnet-pair-accuracy" in rec["source"]
    assert "model" not in res["options"] or res["options"]["model"]["value"] == "chosen"


MAGNET_SCENES = ("beam-unfold", "beam-critical-modulus", "cell-buckling", "chain-tensile")


@pytest.mark.parametrize("scene", MAGNET_SCENES)
def test_magnet_model_default_is_the_rules_choice_and_paper_gives_point_dipoles(scene):
    """Where magnets come close, the default magnet model is the cheapest within the table's tolerance
    (point dipoles miss it in every scene's table); model=paper gives the paper's point dipoles."""
    ch = model_choice.choose(f"{scene}:magnets")
    m, rows = model_choice._rows(f"{scene}:magnets")
    point = next(r for r in rows if r["value"] == "point")
    assert point["error"] > m["tolerance"] and ch["within_tolerance"]  # the measured tables
    assert SCENES[scene].options["magnets"] == ch["settings"]["magnets"] == "tabulated"
    assert SCENES[scene].values(quick=True)["magnets"] == "tabulated"
    assert SCENES[scene].values(quick=True, model="paper")["magnets"] == "point"
    assert SCENES[scene].values(model="paper", magnets="exact")["magnets"] == "exact"  # explicit wins


def test_magnet_choice_follows_the_numbers_not_a_fixed_name(monkeypatch):
    """If point dipoles were within the tolerance, the rule would keep them (they are the cheaper)."""
    monkeypatch.setitem(measured.MEASURED, "fake:magnets", {
        "command": "x", "run": "y", "unit": "mm", "tolerance": 0.01, "cost": "s", "default": {"magnets": "point"},
        "reference": 10.0, "reference_how": "exact", "variants": [
            {"knob": "magnets", "value": "point", "key": 10.05, "cost": 1.0},
            {"knob": "magnets", "value": "tabulated", "key": 10.0, "error": 1e-5, "cost": 2.0}]})
    monkeypatch.setitem(model_choice.CHOICES, "fake", model_choice.ModelChoice(None, {}, {"magnets": "point"},
                                                                               magnets="fake:magnets"))
    assert model_choice.CHOICES["fake"].chosen() == {"magnets": "point"}
    measured.MEASURED["fake:magnets"]["variants"][0]["key"] = 10.2  # 2 %: out
    assert model_choice.CHOICES["fake"].chosen() == {"magnets": "tabulated"}


def test_records_of_the_magnet_model():
    bu = model_choice.record("beam-unfold", SCENES["beam-unfold"].values())
    assert bu["chosen_variant"] == {"lc_beam_mm": 0.25, "gap_step_mm": 0.5, "magnets": "tabulated"}
    assert bu["this_run_is_the_model"] and bu["this_run_measured_error"] == pytest.approx(0.0025, abs=1e-4)
    assert bu["magnet_model"]["chosen_error"] < 0.01 and bu["magnet_model"]["this_run_measured_error"] < 0.01
    cm = model_choice.record("beam-critical-modulus", SCENES["beam-critical-modulus"].values(model="paper"))
    assert cm["study"] == "beam-critical-modulus:magnets" and cm["this_run"] == {"magnets": "point"}
    assert cm["this_run_is_the_model"] and cm["this_run_measured_error"] == pytest.approx(366.75 / 346.25 - 1)
    assert "critical modulus" in cm["key"] and "backend_note" not in cm


def test_chain_tensile_choice_keeps_its_default_where_no_variant_is_within_and_says_so():
    c = model_choice.choose("chain-tensile", {"cutoff_mm"})
    assert not c["within_tolerance"] and c["error"] == pytest.approx(12.58 / 11.26 - 1)
    assert "default stays" in c["why"]
    v, p = SCENES["chain-tensile"].values(quick=True, Q=[1.0]), SCENES["chain-tensile"].values(model="paper")
    assert (v["cutoff_mm"], v["magnets"]) == (0.0, "tabulated")
    assert (p["cutoff_mm"], p["magnets"], p["lc_mm"]) == (24.0, "point", 0.2)
    rec = model_choice.record("chain-tensile", v)
    assert rec["chosen_within_tolerance"] is False and rec["magnet_model"]["chosen_within_tolerance"]
    with pytest.raises(ParameterError, match="taper_mm: the smooth cutoff is for point dipoles; add -o magnets=point"):
        SCENES["chain-tensile"].values(cutoff_mm=24.0, taper_mm=4.0)
    assert SCENES["chain-tensile"].values(cutoff_mm=24.0, taper_mm=4.0, magnets="point")["taper_mm"] == 4.0


def test_distributed_dipoles_choice_is_recorded_with_whether_the_sweep_has_it():
    c = model_choice.choose("distributed-dipoles")
    assert c["within_tolerance"] and c["settings"] == {"size_mm": 0.63, "layers": 4, "family": "polar"}
    full = model_choice.record("distributed-dipoles", SCENES["distributed-dipoles"].values())
    assert full["this_run_includes_the_chosen_variant"] and full["chosen_error"] == pytest.approx(0.0024)
    quick = model_choice.record("distributed-dipoles", SCENES["distributed-dipoles"].values(quick=True))
    assert not quick["this_run_includes_the_chosen_variant"]  # the quick sweep has 1 and 2 layers
    p = SCENES["distributed-dipoles"].values(model="paper")
    assert tuple(p["layers"]) == (1,) and tuple(p["families"]) == ("gmsh-frontal",)


def test_lammps_with_a_finite_magnet_model_says_where_it_runs():
    v = SCENES["beam-unfold"].values(quick=True, backend="lammps")
    note = model_choice.backend_note("beam-unfold", v, "lammps")
    assert "magnets=tabulated has no LAMMPS term" in note and "-o model=paper" in note and "\n" not in note
    assert model_choice.backend_note("beam-unfold", v, "numba") is None
    assert model_choice.backend_note("beam-unfold", SCENES["beam-unfold"].values(model="paper"), "lammps") is None
    assert model_choice.record("beam-unfold", v, "lammps")["backend_note"] == note
