"""Load increments that turn triangles inside out are retried in halved sub-increments
(magase.protocols.refine): a step-size artefact is refined away and recorded in the row; a state
that is inside out at any step size stays a recorded failure."""
from __future__ import annotations

import numpy as np
import pytest

from magase import Grip
from magase.calculators import MagnetoMechanical
from magase.protocols import DisplacementLoading
from magase.solvers.inversion import inverted_triangles
from protocol_models import clamped_strip, strip_model


@pytest.fixture(autouse=True)
def plain_starts(monkeypatch):
    """These tests need increments that invert: started as before the tangent predictor (which lands
    the 8 mm pull on the smooth bend at once: test_the_tangent_start_needs_no_refinement)."""
    monkeypatch.setattr(DisplacementLoading, "tangent_predictor", property(lambda self: False))


def _strip_pull(u, **kw):
    model, atoms, _, right = clamped_strip(nx=41, ny=3)
    p = DisplacementLoading(atoms, right, u, direction=(0.0, 1.0), solver="exact", fmax=1e-6, **kw)
    return model, atoms, p


def test_one_big_increment_that_inverts_is_refined_to_the_true_minimum():
    """The strip's end moved 8 mm across in one increment lands in a spurious minimum (3.30 mJ,
    3 triangles inside out: tests/test_inversion.py); in sub-increments it reaches the smooth bend
    (0.21 mJ) that 16 small increments reach, and the row says it was refined."""
    model, atoms, p = _strip_pull([8.0])
    res = p.run()
    r = res.rows[-1]
    assert r["status"] == "minimum" and r["converged"] == 1 and not res.failures
    assert r["energy_mJ"] < 0.5 and inverted_triangles(model, atoms.positions).size == 0
    assert r["substeps"] >= 2 and r["refine_depth"] >= 1 and r["inverted_tries"] >= 1
    assert r["displacement_mm"] == 8.0 and np.allclose(p.target.displacement, [0.0, 8.0])


def test_the_tangent_start_needs_no_refinement(monkeypatch):
    """From the tangent predictor (the first-order bend, solved where the strip stands) the same 8 mm
    increment reaches the smooth bend directly: no inverted try, no sub-steps."""
    monkeypatch.setattr(DisplacementLoading, "tangent_predictor", property(lambda self: True))
    model, atoms, p = _strip_pull([8.0])
    res = p.run()
    r = res.rows[-1]
    assert r["status"] == "minimum" and not res.failures and p.follower.tangents == 1
    assert r["energy_mJ"] < 0.5 and inverted_triangles(model, atoms.positions).size == 0
    assert "substeps" not in r


def test_refinement_off_keeps_the_inverted_increment():
    model, atoms, p = _strip_pull([8.0], refine_depth=0)
    res = p.run()
    assert res.rows[-1]["status"] == "inverted" and len(res.failures) == 1
    assert "substeps" not in res.rows[-1]


def test_an_increment_that_needs_no_refinement_is_untouched():
    _, _, p = _strip_pull(np.linspace(0.5, 8.0, 16))
    res = p.run()
    assert not res.failures and not any("substeps" in r for r in res.rows)


def test_a_state_inside_out_at_any_step_stays_a_recorded_failure():
    """The top row of a three-row strip pushed down through the clamped bottom row: every triangle
    must turn over whatever the step, so the increment is refined to its smallest sub-step and still
    recorded as inverted, at the increment's own load."""
    model = strip_model(nx=9, ny=3)
    atoms = model.to_atoms()
    y = model.positions[:, 1]
    Grip(np.flatnonzero(y < 0.1), name="bottom").attach(atoms)
    top = Grip(np.flatnonzero(y > y.max() - 0.1), name="top").attach(atoms)
    atoms.calc = MagnetoMechanical(model, terms=("springs",))
    p = DisplacementLoading(atoms, top, [-3.6, -3.8], direction=(0.0, 1.0), solver="exact", fmax=1e-6,
                            refine_depth=2)
    res = p.run()
    r = res.rows[0]
    assert r["status"] == "inverted" and r["converged"] == 0 and len(res.failures) == 1
    assert r["refine_depth"] == 2 and "not a step-size artefact" in res.failures[0]["message"]
    assert inverted_triangles(model, atoms.positions).size > 0
    assert "substeps" not in res.rows[1]  # the next increment is not refined again from the old good state
    assert np.allclose(top.displacement, [0.0, -3.8])


def test_the_increments_after_a_refined_one_start_with_its_sub_steps():
    """Two 8 mm increments: the first inverts whole and is refined; the second starts with the
    sub-steps that held (no inverted first try) and ends at the same smooth branch."""
    model, atoms, p = _strip_pull([8.0, 8.5])
    res = p.run()
    a, b = res.rows
    assert a["inverted_tries"] >= 1 and a["refine_depth"] >= 1
    assert b["inverted_tries"] == 0 and b["refine_depth"] >= a["refine_depth"] - 1 and b["substeps"] >= 1
    assert not res.failures and inverted_triangles(model, atoms.positions).size == 0


def test_a_coarser_level_that_inverts_again_is_tried_later():
    """The follower's memory: a clean increment at its level moves one level coarser; a coarser level
    that inverts again goes back to the level that held and doubles the clean increments it waits."""
    from magase.protocols import PathFollower
    from magase.protocols.refine import refine_increment
    _, atoms, p = _strip_pull([8.0])
    start = {"positions": atoms.positions.copy()}
    f = PathFollower(p, **p.path)
    assert (f.level, f.hold, f.clean) == (0, 1, 0)
    f.level, f.coarsened_from, f.cost = 1, 2, [0, 0.0]  # as if level 2 had held and level 1 is tried
    rel = refine_increment(f, 0, 16.0, (0.0, start), 1)  # halves of 8 mm: each inverts whole
    assert rel.converged and rel.refinement["inverted_tries"] > 0
    assert f.level == rel.refinement["refine_depth"] >= 2 and f.hold == 2 and f.clean == 0
    f.prev, f.prev2 = None, None
    f.level, f.coarsened_from, f.hold, f.cost = 1, 1, 1, [0, 0.0]
    atoms.positions[:] = start["positions"]
    rel = refine_increment(f, 0, 8.0, (0.0, start), 1)  # 4 mm halves of the 8 mm jump: they hold
    assert rel.converged and rel.refinement["inverted_tries"] == 0
    assert f.level == 0 and f.coarsened_from == 1  # one clean increment (hold 1): one level coarser


def test_a_try_that_stays_inside_out_is_stopped_early(monkeypatch):
    """The 8 mm pull's first try ends inverted; watched every 2 Newton steps and stopped once
    inside out at 2 counts in a row (the defaults, 10 and 4, are for the S4 chain's 100-500 step
    tries; this strip's try is shorter), the refinement reaches the same smooth bend for fewer
    steps in all than with the try run to its end."""
    from functools import partial
    import pytest
    import magase.protocols.refine as refine
    original = refine.inversion_watch
    monkeypatch.setattr(refine, "inversion_watch", partial(original, every=2, persist=2))
    _, _, p = _strip_pull([8.0])
    watched = p.run().rows[-1]
    monkeypatch.setattr(refine, "inversion_watch", lambda atoms, before: (lambda newton: False))
    _, _, q = _strip_pull([8.0])
    plain = q.run().rows[-1]
    assert watched["status"] == plain["status"] == "minimum"
    assert watched["energy_mJ"] == pytest.approx(plain["energy_mJ"], rel=1e-6)
    assert watched["inverted_tries"] >= 1 and plain["inverted_tries"] >= 1
    assert watched["steps"] < plain["steps"]
