"""Inverted triangles: a relaxation that turns elastic triangles inside out is never 'converged'."""
from __future__ import annotations

import numpy as np
import pytest

from magase.solvers import relax
from magase.solvers.inversion import inverted_triangles, signed_areas
from protocol_models import clamped_strip, strip_arrays


def strip(uy):
    model, atoms, _, right = clamped_strip(nx=41, ny=3)
    right.displacement = np.array([0.0, uy])
    return model, atoms, right


@pytest.mark.parametrize("solver", ["exact", "lbfgs"])
def test_one_big_jump_into_a_spurious_minimum_is_reported(solver):
    """The end moved 8 mm across in one increment: the solvers stop at zero force with triangles
    turned inside out (a minimum of the spring network only); before the check this was 'converged'."""
    model, atoms, _ = strip(8.0)
    r = relax(atoms, solver, fmax=1e-6, steps=3000)
    assert r.status == "inverted" and not r.converged
    assert r.inverted_triangles == inverted_triangles(model, atoms.positions).size > 0
    assert "smaller increments" in r.message and "atoms" in r.message


def test_the_same_load_in_increments_reaches_the_true_minimum():
    model, atoms, right = strip(0.0)
    for u in np.linspace(0.5, 8.0, 16):
        right.displacement = np.array([0.0, u])
        r = relax(atoms, "exact", fmax=1e-6)
        assert r.converged, r.message
    assert r.inverted_triangles == 0 and inverted_triangles(model, atoms.positions).size == 0
    assert r.energy_mJ < 0.5  # the smooth bend: 0.21 mJ, against 3.30 / 2.60 mJ of the spurious minima


def test_signed_area_and_rest_orientation():
    model, atoms, _ = strip(0.0)
    assert (signed_areas(model.triangles, model.positions) != 0).all()
    pos = model.positions.copy()
    pos[:, 1] *= -1.0  # a mirror turns every triangle over
    assert inverted_triangles(model, pos).size == len(model.triangles)


@pytest.mark.filterwarnings("error::magase.errors.StaleCheckpointWarning")  # the grip's resume must match
def test_a_path_set_to_stop_at_inversion_stops_and_says_so(tmp_path):
    """``stop_when``: the increments after an inverted state are not run (the path
    beyond means nothing), results.json says after which increment; a resume stops there too."""
    import json

    from magase.protocols import DisplacementLoading

    def loading():
        model, atoms, right = strip(0.0)
        p = DisplacementLoading(atoms, right, [0.5, 8.0, 8.5], direction=(0.0, 1.0), solver="exact",
                                fmax=1e-6, branch="none", refine_depth=0)  # keep the inverted increment
        p.stop_when = lambda row: "inverted" if row["status"] == "inverted" else None
        return p

    res = loading().run(tmp_path)
    assert [r["status"] for r in res.rows] == ["minimum", "inverted"]
    assert res.complete and len(res.failures) == 1
    got = json.loads((tmp_path / "results.json").read_text())
    assert got["stopped"] == {"after_increment": 1, "reason": "inverted", "not_run": 1}
    again = loading().run(tmp_path)  # resumed from the checkpoint: nothing more is run
    assert len(again.rows) == 2 and json.loads((tmp_path / "results.json").read_text())["stopped"]["not_run"] == 1
    free = loading()
    free.stop_when = None
    assert len(free.run(None).rows) == 3  # without the rule the whole path runs


def test_a_grip_moved_onto_its_neighbour_is_named_at_once():
    """The 12.5 mm strip's grip moved 1 mm: its atoms land exactly on the nodes two columns in, a bond
    of zero length whose stiffness has no direction (Hessian entries ~1e300). Before, exact Newton spent
    its whole budget under a shift of 1e301 and ended "budget"; now it stops at once and names the bond."""
    model, atoms, _, right = clamped_strip()
    right.displacement = np.array([-1.0, 0.0])
    r = relax(atoms, "exact", fmax=1e-8, steps=500)
    assert r.status == "diverged" and r.steps == 0
    assert "coincide" in r.message and "bonded atoms" in r.message


def two_strips(gap=1.5, nx=13, ny=3):
    """Two separate strips, one above the other ``gap`` mm apart, both clamped at the left; the upper
    one's right end gripped. No contact term: nothing keeps them apart."""
    from magase import Elastic, Grip, Mesh, Model
    from magase.calculators import MagnetoMechanical
    one = strip_arrays(nx, ny)
    h = one[0][:, 1].max() + gap
    pts = np.r_[one[0], one[0] + [0.0, h]]
    tri = np.r_[one[1], one[1] + len(one[0])]
    model = Model.from_mesh(Mesh.from_arrays(pts, tri, groups={"ela": 1}), {"ela": Elastic(E=10.0, thickness=1.0)})
    atoms = model.to_atoms()
    x, y = model.positions[:, 0], model.positions[:, 1]
    Grip(np.flatnonzero(x < x.min() + 0.6), name="left").attach(atoms)
    right = Grip(np.flatnonzero((x > x.max() - 0.6) & (y > h - 0.1)), name="right").attach(atoms)
    atoms.calc = MagnetoMechanical(model, terms=("springs",))
    return model, atoms, right


def test_a_boundary_pushed_through_another_is_crossed_not_converged():
    """The upper strip's end bent down through the lower strip (no contact, no triangle inside out):
    every relaxation before its boundary meets the other's converges; the first one that puts boundary
    edges through each other ends "crossed", naming two atoms of each edge. (Before, it was a minimum:
    measured on the S4 chain at lc 0.2, where contact's disks let a slot's corner slip through.)"""
    from magase.solvers.inversion import boundary_crossings
    model, atoms, right = two_strips()
    assert boundary_crossings(model, atoms.positions).size == 0
    statuses = []
    for u in np.linspace(0.5, 6.0, 12):
        right.displacement = np.array([0.0, -u])
        r = relax(atoms, "exact", fmax=1e-6)
        statuses.append(r.status)
        if r.status != "minimum":
            break
    assert statuses[0] == "minimum" and statuses[-1] == "crossed", statuses
    assert not r.converged and r.crossed_edges > 0 and r.inverted_triangles == 0
    assert "boundary edges cross" in r.message and "atoms" in r.message
    pairs = boundary_crossings(model, atoms.positions)
    upper = len(model.positions) // 2
    e = model.boundary_edges[pairs]  # each crossing pairs an edge of one strip with one of the other
    assert ((e[:, 0] >= upper).all(1) != (e[:, 1] >= upper).all(1)).all()


def test_parts_drawn_through_each_other_are_not_flagged():
    """Crossings already in the rest state (a mesh drawn that way) are not the relaxation's doing."""
    from magase.solvers.inversion import boundary_crossings
    model, atoms, right = two_strips(gap=-1.0)  # the upper strip drawn 1 mm into the lower one
    assert boundary_crossings(model, atoms.positions).size == 0
    right.displacement = np.array([0.0, 0.3])
    r = relax(atoms, "exact", fmax=1e-6)
    assert r.converged and r.crossed_edges == 0
