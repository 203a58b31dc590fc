"""S4 chain under the deck's damped dynamics against the quasi-static pull (issue 12, item 4).

One cell on a coarse mesh (456 atoms), pulled to strain 0.15 and back: the
deck's MD (1 mm/s, damping time 100 ms, density x 1e4) must follow the
quasi-static curve to within what its damping explains. The lower pin (where
the deck measures) carries the quasi-static force minus the damping force on
the moving chain, gamma M v / 6 for a bar whose velocity grows linearly to v
at the pulled end (``chain_md.drag_stress_kPa``: 0.65 kPa here). Allowed: 1.5 x
that for the largest difference (the mass sits in the magnets, not uniformly,
and the pin starts at full speed), and the mean difference no larger than it
and of the sign of a lag (below on loading, above on unloading). Measured:
0.82 kPa largest, -0.41 / +0.46 mean; 13.3 kPa at 10 x the rate (the lag ten
times larger, as the estimate says); 2.0 kPa undamped (the chain rings).
Time step 0.05 ms instead of the deck's 0.01 (0.23 x this mesh's stability
limit; the two give the same curve to 1e-3 kPa, measured) and a 0.5 s hold
instead of 20 s, to keep the test fast.
"""
from __future__ import annotations

import numpy as np
import pytest

from magase.scenes import chain_md
from magase.scenes.chain import md_against_qs, run_one

DECK = dict(rate_mm_s=1.0, timestep=0.05, friction=1.0 / chain_md.DECK_DAMPING_MS, hold_ms=500.0)


def _pull(out, solver, md_pull=None):
    # the decks' skin-only pins: the fused MD driver has no kernel for solid pins (and at strain 0.15
    # nothing reaches into a pin)
    return run_one(out, 1.0, "published", 1, 1.0, 0.0, 0.25, 0.15, None, None, 0.2, solver, "numba", None,
                   fmax=1e-5, plots=False, mass_scale=1e4 if solver == "md" else 1.0, md_pull=md_pull,
                   solid_pins=False)


@pytest.fixture(scope="module")
def qs(tmp_path_factory):
    return _pull(tmp_path_factory.mktemp("qs"), "exact")


def _compare(tmp_path, qs, **change):
    md = _pull(tmp_path, "md", {**DECK, **change})
    return md, md_against_qs(tmp_path, "Q1", qs, md)


@pytest.fixture(scope="module")
def deck_drag():
    """The damping's share of the stress at the deck's rate and damping, for this chain (kPa)."""
    from magase.scenes.chain import area_mm2, build
    ch = build(1.0, "published", 1, 1.0, None, None, "numba", mass_scale=1e4, solid_pins=False)
    return chain_md.drag_stress_kPa(ch, area_mm2(ch.model), DECK["rate_mm_s"], DECK["friction"])


def _within_damping(c, drag):
    return (c["max_abs_difference_kPa"] <= 1.5 * drag and c["load"]["mean_difference_kPa"] < 0
            and c["unload"]["mean_difference_kPa"] > 0
            and max(abs(c[k]["mean_difference_kPa"]) for k in ("load", "unload")) <= drag)


def test_deck_md_follows_the_quasi_static_curve(tmp_path, qs, deck_drag):
    md, c = _compare(tmp_path, qs)
    assert c["drag_estimate_kPa"] == pytest.approx(deck_drag)
    assert md["md"]["driver"] == "FusedViscousVerlet"  # the pin driven by velocity: nothing unfusable
    assert md["loading"]["strain_deck_max"] >= 0.15 and md["rows"][-1]["strain_deck"] < 0.15 / 2
    assert c["load"]["points"] >= 8 and c["unload"]["points"] >= 8
    assert 0.3 < c["drag_estimate_kPa"] < 1.0
    assert _within_damping(c, deck_drag), c
    # the upper pin carries the damping force on top of the lower one's: larger on loading
    load = [r for r in md["rows"] if r["loading"] == "load"][3:]
    assert np.mean([r["stress_upper_kPa"] - r["stress_kPa"] for r in load]) > 0.5 * c["drag_estimate_kPa"]


@pytest.mark.parametrize("change", [{"rate_mm_s": 10.0}, {"friction": 0.0}], ids=["10x-rate", "undamped"])
def test_too_fast_or_undamped_md_is_caught(tmp_path, qs, deck_drag, change):
    _, c = _compare(tmp_path, qs, **change)
    assert not _within_damping(c, deck_drag)  # the tolerance is the deck's, whatever this run's
    assert c["max_abs_difference_kPa"] > 1.5 * deck_drag


def test_away_from_snaps_rule():
    rows = [{"strain_deck": e, "loading": "load"} for e in np.linspace(0.0, 0.1, 11)]
    snaps = [{"strain_deck": [0.045, 0.052], "loading": "load"}, {"strain_deck": [0.0, 0.1], "loading": "unload"}]
    keep = chain_md.away_from_snaps(rows, snaps, 0.011)
    assert keep.tolist() == [True, True, True, True, False, False, False, True, True, True, True]
