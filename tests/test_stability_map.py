"""The stability map (magase.study.stability, issue 17 item 4): verdicts against the exact minimum."""
import json

import numpy as np
import pytest

from magase.study import stability
from magase.study.stability import HardStep, run_step, verdict

from protocol_models import clamped_strip


def _strip_past_buckling(quick=True, u=1.2):
    """A clamped 30 mm strip compressed by u mm (affinely, straight: a symmetric start) past its Euler load."""
    def make():
        model, atoms, left, right = clamped_strip(nx=31, ny=3)
        for g in (left, right):  # the grips' reference is the rest state, not the compressed start
            g.take_reference(atoms)
        x = model.positions[:, 0]
        pos = atoms.positions.copy()
        pos[:, 0] = x - u * (x - x.min()) / np.ptp(x)
        atoms.set_positions(pos, apply_constraint=False)
        right.displacement = np.array([-u, 0.0])
        return atoms
    return make


def _label(atoms):
    y = atoms.positions[:, 1] - atoms.calc.model.positions[:, 1]
    return "buckled" if np.abs(y).max() > 0.1 else "straight"


def test_verdicts_name_each_outcome():
    ref = {"energy_mJ": 1.0, "positions": np.zeros((3, 2)), "label": "buckled"}

    def rec(status, energy=1.0, label="buckled", shift=0.0):
        return {"status": status, "energy_mJ": energy, "positions": np.full((3, 2), shift),
                "atoms_obj": label}
    same = lambda a: a  # noqa: E731  (the label rides in atoms_obj here)
    assert verdict(rec("minimum", 1.0 + 1e-6), ref, same) == "right"
    assert verdict(rec("minimum", 1.0, "straight"), ref, same) == "wrong branch"
    assert verdict(rec("minimum", 1.5), ref, same) == "wrong branch"  # another minimum of the same class
    assert verdict(rec("saddle"), ref, same) == "wrong branch"
    assert verdict(rec("inverted"), ref, same) == "wrong branch"
    assert verdict(rec("budget"), ref, same) == "stalled"
    assert verdict(rec("stall"), ref, same) == "stalled"
    assert verdict(rec("blew up", np.nan), ref, same) == "blew up"
    assert verdict(rec("diverged"), ref, same) == "blew up"
    assert verdict(rec("refused"), ref, same) == "refused"


def test_map_of_a_strip_past_buckling(tmp_path, monkeypatch):
    monkeypatch.setattr(stability, "QUASI", ("exact", "fire", "precon-lbfgs"))
    monkeypatch.setattr(stability, "MD_FRACTIONS", (0.9, 1.5))
    step = HardStep("strip", "past buckling", "clamped strip compressed 1.2 mm at once", _strip_past_buckling, _label)
    res = run_step(step, quick=True, steps=400, md_steps=2000)
    cells = {c["solver"]: c for c in res["cells"]}
    assert res["start_label"] == "straight" and res["reference_label"] == "buckled"
    assert cells["exact"]["verdict"] == "right" and cells["exact"]["status"] == "minimum"
    # FIRE from the symmetric start: never pushed off the straight saddle within its budget
    assert cells["fire"]["verdict"] in ("stalled", "wrong branch")
    assert cells["precon-lbfgs"]["verdict"] == "right"  # the strip is not exactly symmetric in its mesh
    # MD at 1.5 x the estimate (guard lifted) blows up; at 0.9 x it runs (the guard's own limit)
    assert cells["md 1.5x"]["verdict"] == "blew up"
    assert cells["md 0.9x"]["verdict"] != "blew up"
    json.dumps(res, default=str)  # what run() writes
    md = stability.table({"scene": "strip", "quick": True, "metric": "m", "cpu_s": 1.0, "steps": [res]})
    assert "| past buckling |" in md and "blew up" in md
    assert stability.chart(tmp_path / "map.png", {"scene": "strip", "quick": True, "steps": [res]}).exists()


def test_unknown_scene_is_refused_naming_the_maps(tmp_path):
    from magase.errors import ParameterError
    with pytest.raises(ParameterError, match="beam-stability"):
        stability.run("no-such-scene", tmp_path)


def test_a_path_reference_judges_the_exact_jump_too(monkeypatch):
    """With HardStep.path the reference is the path-followed state and the exact solver's jump is a cell:
    here the path is the strip buckled in small increments (right), then a wrong 'path' (the straight
    start, another energy) that must turn the exact cell into 'wrong branch'."""
    from magase.solvers import relax
    monkeypatch.setattr(stability, "QUASI", ("exact",))
    monkeypatch.setattr(stability, "MD_FRACTIONS", ())

    def path(quick):
        atoms = _strip_past_buckling(u=0.0)()
        right = [c for c in atoms.constraints if getattr(c, "name", "") == "right"][0]
        for u in np.linspace(0.1, 1.2, 12):
            right.displacement = np.array([-u, 0.0])
            assert relax(atoms, "exact", fmax=1e-8).converged
        return atoms.get_positions(), float(atoms.get_potential_energy())

    def wrong(quick):
        atoms = _strip_past_buckling()()
        return atoms.get_positions(), float(atoms.get_potential_energy())
    good = run_step(HardStep("strip", "jump", "1.2 mm at once", _strip_past_buckling, _label, path=path), True,
                    steps=400)
    assert good["reference"].startswith("path") and good["reference_label"] == "buckled"
    assert good["cells"][0]["verdict"] == "right"
    bad = run_step(HardStep("strip", "jump", "1.2 mm at once", _strip_past_buckling, _label, path=wrong), True,
                   steps=400)
    assert bad["reference_label"] == "straight" and bad["cells"][0]["verdict"] == "wrong branch"
    assert "(path)" in stability.table({"scene": "strip", "quick": True, "metric": "m", "cpu_s": 1.0,
                                        "steps": [bad]})
