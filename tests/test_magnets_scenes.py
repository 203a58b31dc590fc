"""The A1 / A2 scenes and the S1 magnet-model option, on their quick settings (small lists)."""
import json

import pytest

from magase.errors import ParameterError
from magase.scenes import SCENES


def test_pair_accuracy_scene_reports_errors_costs_and_charts(tmp_path):
    res = SCENES["magnet-pair-accuracy"].run(tmp_path / "a1", quick=True, L_over_d=[1.1],
                                             models=["point", "exact"])
    err = res["error_at_1.1d"]
    assert err["head-to-tail"]["point"]["error"] == pytest.approx(0.2368, abs=5e-4)  # paper: about 25 %
    assert abs(err["head-to-tail"]["exact"]["error"]) < 1e-5
    assert abs(err["side-by-side"]["exact"]["error"]) < 1e-5
    costs = res["time_per_pair_s"]
    assert costs["exact"] > 100 * costs["point"]  # the reference model is the slow one
    for f in res["figures"]:
        assert (tmp_path / "a1" / f.split("/")[-1]).stat().st_size > 10000
    assert json.loads((tmp_path / "a1" / "results.json").read_text())["scene"] == "magnet-pair-accuracy"


def test_distributed_scene_error_changes_sign_and_lumped_refinement_does_not_converge(tmp_path):
    res = SCENES["distributed-dipoles"].run(tmp_path / "a2", quick=True, families=["polar"],
                                            sizes_mm=[5.0, 2.5, 1.7, 0.63, 0.32], layers=[1, 4])
    lumped = res["summary"]["polar, 1 layer(s)"]
    layered = res["summary"]["polar, 4 layer(s)"]
    assert lumped["error_coarsest"] < -0.2 and lumped["error_finest"] > 0.2  # under, then over
    assert len(lumped["zero_crossings"]) == 1 and 0.5 < lumped["zero_crossings"][0] < 1.0
    assert abs(layered["error_finest"]) < 0.02  # layering through the thickness converges
    assert res["exact_force_N"] == pytest.approx(res["maxwell_stress_force_N"], rel=1e-5)


def test_registered():
    assert {"magnet-pair-accuracy", "distributed-dipoles"} <= set(SCENES)


def test_beam_scenes_take_a_magnet_model():
    vals = SCENES["beam-critical-modulus"].values(quick=True, magnets="exact")
    assert vals["magnets"] == "exact"
    with pytest.raises(ParameterError, match="option magnets"):
        SCENES["beam-unfold"].values(quick=True, magnets="multipole")
