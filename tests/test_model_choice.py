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
