"""S1 beam-fold-release: the deck's "move the magnets together" stage stops where the cases touch."""
from __future__ import annotations

import numpy as np

from magase.scenes import beam, beam_fold, shapes
from magase.scenes.solve import make_calc


def test_the_move_stops_before_the_cases_are_pushed_into_each_other():
    model = beam.beam_model(100.0, quick=True, lc_beam=0.8)
    a = model.to_atoms()
    a.calc = make_calc(model, beam.beam_terms(model, contact=None))
    touch = model.info["case_mm"] + 1.5  # centre distance at which the largest contact disks meet
    pos = shapes.hairpin(a, [touch + 3.0])
    b = model.to_atoms()
    b.calc = make_calc(model, beam.beam_terms(model))
    b.set_positions(pos, apply_constraint=False)
    assert not beam_fold.cases_touch(b)
    d0 = shapes.centre_distance(b)
    runs, done = beam_fold.move_together(b, 3.0, 0.5, "exact", None)  # 6 mm of closing asked, < 3 mm free
    assert 0.0 < done < 3.0 and len(runs) == round(done / 0.5)
    assert not beam_fold.cases_touch(b) and all(r.converged for r in runs)
    assert abs(shapes.centre_distance(b) - (d0 - 2 * done)) < 1e-9
    _, th = shapes.body_poses(b)
    _, th0 = shapes.body_poses(a)
    assert np.allclose(th, th0)  # translated, not turned (fix move)
