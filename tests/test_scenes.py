"""Quick versions of the S1 / S2 scenes (coarse meshes): the outcomes those meshes resolve.

The full meshes reproduce more (docs/results.md); here, in about half a minute:
S1 -- 1 MPa collapses, 10 and 100 MPa are bistable, 1 GPa is always straight;
the constrained energy barrier and the critical modulus exist where they should
(the quick beam is ~15 % stiffer in bending, so both sit lower than the paper's);
S2 -- the compact lattice's magnets turn with the field; with the published
patterns the achiral and the chiral lattices deform.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from magase.scenes import SCENES
from magase.solvers import Coordinates, HessianAssembler


def test_registry():
    assert set(SCENES) >= {"beam-stability", "beam-unfold", "beam-fold-release", "beam-critical-modulus",
                           "lattice-actuation", "lattice-compression", "chain-tensile", "chain-cutoff", "cell-buckling"}
    for s in SCENES.values():
        assert s.name and s.description and callable(s.run)
    with pytest.raises(ValueError, match="unknown option"):
        SCENES["beam-unfold"].run("/tmp/never", bogus=1)


def test_exact_newton_hessian_matches_forces(tmp_path):
    """The solver's Hessian is the derivative of the calculator's forces (beam with contact + dipoles)."""
    from magase.deform import bend
    from magase.scenes import beam
    from magase.scenes.solve import make_calc

    model = beam.beam_model(100.0, quick=True)
    atoms = model.to_atoms()
    atoms.set_positions(bend(model, 120.0), apply_constraint=False)
    atoms.calc = make_calc(model, beam.beam_terms(model, indent=True))
    co = Coordinates(atoms)
    pos = co.positions()
    H = HessianAssembler(co, atoms.calc).reduced(pos)
    v = np.random.default_rng(1).normal(size=H.shape[0])
    h = 1e-5
    g = []
    for s in (h, -h):
        co.set(co.move(pos, s * v))
        g.append(-co.forces())
    fd = (g[0] - g[1]) / (2 * h)
    assert np.abs(fd - H @ v).max() < 1e-4 * np.abs(H @ v).max()


def test_beam_stability_quick(tmp_path):
    res = SCENES["beam-stability"].run(tmp_path, quick=True, increments=12, open_threshold=False)
    s = res["summary"]
    assert s["1"] == "collapses"
    assert s["10"] == "bistable" and s["100"] == "bistable"
    assert s["1000"] == "always straight"
    assert res["outcomes"]["100"]["indented"] == "folded"  # the folding test folds it
    assert res["outcomes"]["1000"]["indented"] == "straight"
    assert json.loads((tmp_path / "results.json").read_text())["scene"] == "beam-stability"
    assert (tmp_path / "E100MPa" / "final_states.png").exists()


def test_beam_unfold_quick(tmp_path):
    res = SCENES["beam-unfold"].run(tmp_path, quick=True, gap_step_mm=0.5, model="paper")  # against the paper
    assert res["minimum_at_contact"]
    assert 5.0 < res["energy_max_gap_mm"] < 9.0  # quick mesh 6.3, full mesh 7.6 (paper 7.6)
    e = np.array(res["E_elastic_mJ"])
    assert (np.diff(e) < 0).all()  # the beam relaxes as the cases part
    assert (tmp_path / "fig3.png").exists()


def test_critical_modulus_quick(tmp_path):
    res = SCENES["beam-critical-modulus"].run(tmp_path, quick=True, model="paper")  # against the paper
    assert res["model_choice"]["this_run"] == {"magnets": "point"}
    lo, hi = res["critical_modulus_MPa"]
    assert hi - lo <= 1.0
    # bisection of relaxations agrees with the one-state linear estimate (elastic force ~ E)
    assert lo - 1.0 <= res["linear_estimate"]["critical_modulus_MPa"] <= hi + 1.0
    assert 250.0 < lo < 400.0  # quick mesh 307, full mesh 366-367 (paper 363-364)


def test_lattice_actuation_quick(tmp_path):
    res = SCENES["lattice-actuation"].run(tmp_path, quick=True, lattices=("square-achiral", "square-chiral"),
                                         compact_fields=(0, 20, 40, 80), model="paper")  # the paper's springs
    assert res["model_choice"]["model"] == "paper" and res["compact"]["springs"] == "regular"
    rot = [r["inner_deg"] for r in res["compact"]["rotations"]]
    assert rot[0] == 0.0 and np.all(np.diff(rot) > 0)
    for got, paper in zip(rot[1:], (6.9, 13.5, 25.2)):
        assert abs(got - paper) < 3.0  # quick mesh; the full mesh is within 0.75 deg
    sq = res["lattices"]["square-achiral"]
    assert sq["rotation_rel_mean_deg"] > 5.0 and not sq["failures"]
    ch = res["lattices"]["square-chiral"]
    assert ch["neighbour_rotation_mean_deg"] > 10.0 and not ch["failures"]  # published pattern: it deforms
    assert (tmp_path / "square-achiral-builder.png").exists() and (tmp_path / "compact.png").exists()


def test_lammps_backend_critical_modulus(tmp_path):
    pytest.importorskip("lammps", reason="the LAMMPS backend needs the lammps extra: pip install -e \".[lammps]\"")
    res = SCENES["beam-critical-modulus"].run(tmp_path, quick=True, backend="lammps", lo_MPa=250.0, hi_MPa=378.0,
                                              model="paper")  # the point dipoles in LAMMPS
    assert "backend_note" not in res["model_choice"]
    lo, hi = res["critical_modulus_MPa"]
    assert lo - 1.0 <= res["linear_estimate"]["critical_modulus_MPa"] <= hi + 1.0
