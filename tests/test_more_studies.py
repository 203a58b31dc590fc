"""The S4 and A2 accuracy studies (magase.study.more_studies) and the stability subcommand."""
import pytest

from magase.study import STUDIES


def test_s4_and_a2_studies_are_registered_with_a_default_for_every_knob():
    for name in ("chain-tensile", "distributed-dipoles"):
        st = STUDIES[name]
        for quick in (False, True):
            base = st.base(quick)
            assert all(k.name in base for k in st.knobs)
            assert any(s == base for _, _, s in st.variants(quick))  # the default is measured


def test_a2_force_error_falls_as_the_elements_reach_the_crossing_aspect():
    from magase.study.more_studies import distributed_force, distributed_reference
    ref, how = distributed_reference(True)
    assert ref < 0 and "exact" in how  # head to tail: attractive
    coarse, info_c = distributed_force({"size_mm": 5.0, "layers": 4, "family": "polar"})
    good, info_g = distributed_force({"size_mm": 1.25, "layers": 2, "family": "polar"})
    assert info_c["aspect"] > 3 and 0.7 < info_g["aspect"] < 1.1
    assert abs(good / ref - 1) < 0.01 < 0.2 < abs(coarse / ref - 1)  # docs/accuracy.md A2: 0.60 % and 37 %


def test_stability_study_of_an_unknown_scene_is_a_one_line_error(capsys):
    from magase.cli import main
    assert main(["study", "stability", "no-such-scene"]) == 2
    err = capsys.readouterr().err
    assert "no stability map for 'no-such-scene'" in err and "chain-tensile" in err
