"""Accuracy studies: Richardson extrapolation, the Pareto front, and a quick study end to end."""
from __future__ import annotations

import json

import pytest

from magase.cli import main
from magase.study.accuracy import AccuracyStudy, Knob, pareto, richardson


def test_richardson_recovers_a_known_limit_and_order():
    h = [0.8, 0.5, 0.3]
    v = [2.0 + 3.0 * x**2 for x in h]
    lim, p = richardson(h, v)
    assert lim == pytest.approx(2.0, rel=1e-9) and p == pytest.approx(2.0, rel=1e-6)


def test_richardson_refuses_a_sequence_that_does_not_converge():
    assert richardson([0.25, 0.18, 0.13], [24.45, 25.13, 26.39])[0] is None  # the compact lattice's meshes
    lim, why = richardson([0.8, 0.5, 0.3], [1.0, 1.2, 1.1])
    assert lim is None and "oscillates" in why


def test_pareto_front():
    rows = [{"wall_s": 1, "error": 0.1}, {"wall_s": 2, "error": 0.01}, {"wall_s": 3, "error": 0.05},
            {"wall_s": 0.5, "error": 0.2}]
    assert pareto(rows) == [0, 1, 3]


def test_a_study_of_a_closed_form(tmp_path):
    """Key number 1 + h^2 with a cost ~ 1/h^2: the default's error and the cheapest within tolerance."""
    def measure(s):
        h = s["h"]
        return 1.0 + h**2 + (1e-3 if s["method"] == "sloppy" else 0.0), {"wall_s": 1.0 / h**2}
    st = AccuracyStudy("toy", "x", "", [Knob("h", [0.4, 0.2, 0.1], refinement=True), Knob("method", ["sloppy", "exact"])],
                       {"h": 0.2, "method": "exact"}, measure, tolerance=0.05, tolerance_why="test")
    res = st.run(tmp_path)
    assert res["reference"] == pytest.approx(1.0, rel=1e-9) and "Richardson" in res["reference_how"]
    assert res["default_error"] == pytest.approx(0.04, rel=1e-6) and res["default_within_tolerance"]
    assert res["cheapest_within_tolerance"]["value"] == 0.2
    assert (tmp_path / "accuracy-toy.png").stat().st_size > 0


def test_cli_study_quick(tmp_path, capsys):
    assert main(["study", "accuracy", "lattice-compact", "--quick", "--out", str(tmp_path)]) == 0
    res = json.loads((tmp_path / "results.json").read_text())
    assert {r["knob"] for r in res["variants"]} == {"lc_mm", "springs", "solver", "fmax_N"}
    try:
        import skfem  # noqa: F401
        assert res["reference_how"].startswith("continuum: ")  # the FE reference (quick: one coarse P2 mesh)
        assert all(r["key"] < res["reference"] for r in res["variants"] if r["knob"] == "lc_mm")
    except ImportError:
        assert "finest lc_mm" in res["reference_how"]  # without the fem extra: the mesh path
    assert all(r["converged"] for r in res["variants"] if r["value"] != 1e-3)
    coarse = [r["key"] for r in res["variants"] if r["knob"] == "lc_mm"]
    assert coarse[0] < coarse[1] < coarse[2]  # refining softens the lattice: the magnets turn further
    assert main(["study", "accuracy", "no-such-scene"]) == 2


def test_a1_study_measures_the_point_dipole_excess_against_the_reference():
    """The A1 study's key number by model: point dipoles 23.7 % too strong at 1.1 d (docs/results.md A1), the
    exact model within 2e-4 at its coarse quadrature, each against the independent Maxwell-stress reference."""
    from magase.study.definitions import STUDIES, pair_force, pair_reference
    ref, how = pair_reference(True)
    assert "Maxwell" in how and ref == pytest.approx(-20.4398, rel=1e-5)
    point, info = pair_force({"model": "point"})
    assert point / ref - 1 == pytest.approx(0.237, abs=1e-3) and info["wall_s"] > 0
    exact, _ = pair_force({"model": "exact:48/6"})
    assert abs(exact / ref - 1) < 2e-4
    st = STUDIES["magnet-pair-accuracy"]
    assert st.base(True)["model"] in st.knobs[0].quick  # the quick default is one of the quick variants


def test_every_study_names_a_default_for_each_knob():
    from magase.study.definitions import STUDIES
    for name, st in STUDIES.items():
        for quick in (False, True):
            assert {k.name for k in st.knobs} <= set(st.base(quick)), name
            assert any(s == st.base(quick) for _, _, s in st.variants(quick)), (name, quick)  # the default is charted


def test_s3_study_measure_lies_in_its_jump_bracket():
    """The S3 key number (eigenvalue extrapolated to zero) falls inside (within 0.02 A of) the bracket the
    step-by-step sweep finds."""
    from magase.study.definitions import cell_buckling_current
    i07, info = cell_buckling_current({"lc_mm": 0.7, "current_step_A": 0.2})
    lo, hi = info["bracket_A"]
    assert lo - 0.02 <= i07 <= hi + 0.02 and hi - lo == pytest.approx(0.2)
    assert 2.5 < i07 < 5.0  # the 0.7 mm mesh: stiffer than the 0.5 mm one (2.81 A, docs/results.md)
