"""The compression's buckling onset and its cross-check on a structure with a known buckling load.

A slender strip (40 x 2 mm, a triangulated spring network) between glued platens is a
clamped-clamped column: Euler's load P = 4 pi^2 E I / L^2, E the strip's own axial modulus
(measured from its first increment), I = t h^3 / 12. A small bow (0.02 mm, the first mode's
shape) makes it an imperfect bifurcation, as the lattices are: the lowest eigenvalue dips to
about zero and rises, and the path drifts into the mode before the onset, so the amplitude a
push leaves grows only 2.6 x across the onset. The cross-check instead tests what changes at
a critical load: the fundamental state's stability (a minimum before, unstable past) and the
pushes of both signs (one state before, both leaving the fundamental state past). A column
bowed 10 x more bends from the first load: its linear continuation is no equilibrium, and the
check tests x_c, the minimum with the mode's amplitude held (magase/solvers/constrained.py).
"""
from __future__ import annotations

import numpy as np
import pytest

from magase.calculators import Springs
from magase.mesh import Mesh
from magase.model import Elastic, Model
from magase.scenes import compression as C
from magase.scenes.compression_buckling import buckling_onset, cross_check
from magase.scenes.solve import make_calc

L_MM, H_MM, D_MM, BOW_MM = 40.0, 2.0, 0.5, 0.02


def _strip(bow=BOW_MM):
    nx, ny = int(round(L_MM / D_MM)) + 1, int(round(H_MM / D_MM)) + 1
    x, y = np.meshgrid(np.arange(ny) * D_MM, np.arange(nx) * D_MM)  # the column along y
    pts = np.c_[x.ravel(), y.ravel()]
    pts[:, 0] += bow * np.sin(np.pi * pts[:, 1] / L_MM) ** 2  # the clamped column's first mode
    i, j = (g.ravel() for g in np.meshgrid(np.arange(ny - 1), np.arange(nx - 1)))
    p00, p10, p01, p11 = j * ny + i, j * ny + i + 1, (j + 1) * ny + i, (j + 1) * ny + i + 1
    flip = ((i + j) % 2 == 1)[:, None]
    tri = np.vstack([np.where(flip, np.c_[p00, p10, p01], np.c_[p00, p10, p11]),
                     np.where(flip, np.c_[p10, p11, p01], np.c_[p00, p11, p01])])
    mesh = Mesh.from_arrays(pts, tri, np.ones(len(tri), int), groups={"Elastic": 1}, source="<strip>")
    return Model.from_mesh(mesh, {"Elastic": Elastic(E=100.0, thickness=1.0)})


def _column(out, bow=BOW_MM):
    model = _strip(bow)
    a = model.to_atoms()
    p = a.positions[:, :2]
    bottom, top = C.walls_for(model, p, "glued", 2000.0, 1.0)
    a.calc = make_calc(model, [Springs(), bottom, top], "numba")
    C._glue(a)
    L = float(np.ptp(p[:, 1]))
    prot = C.Compression(a, bottom, top, np.linspace(0.05, 0.45, 9), float(np.ptp(p[:, 0])), L, 1.0,
                         solver="exact", fmax=1e-7, steps=500, maxstep=None)
    start = a.get_positions().copy()
    rows = prot.run(out, resume=False, plot=False).rows
    k_axial = rows[0]["bottom_force_N"] / rows[0]["displacement_mm"]  # N/mm, before any bending
    E = k_axial * L / (H_MM * 1.0)
    u_euler = 4 * np.pi ** 2 * E * (H_MM ** 3 / 12) / L ** 2 / k_axial
    return prot, rows, buckling_onset(prot, rows, start, out), u_euler


@pytest.fixture(scope="module")
def column(tmp_path_factory):
    return _column(tmp_path_factory.mktemp("column"))


def test_onset_by_eigenvalue_is_the_clamped_columns_euler_load(column):
    prot, rows, onset, u_euler = column
    assert onset is not None and onset["kind"].startswith("imperfect")
    # 2 % above Euler here (4 elements across the strip); shear would lower it by about 2 %
    assert onset["displacement_mm"] == pytest.approx(u_euler, rel=0.05)


def test_cross_check_confirms_the_onset_of_an_imperfect_column(column):
    prot, rows, onset, u_euler = column
    cc = cross_check(prot, onset["displacement_mm"], onset["mode"], onset["before"])
    assert cc["confirmed"], cc["not_confirmed_because"]
    assert cc["before"]["lambda_fundamental_N_per_mm"] > 0 > cc["past"]["lambda_fundamental_N_per_mm"]
    assert cc["before"]["states"] == 1 and cc["before"]["separation_mm"] < 1e-3
    assert cc["past"]["mode_overlap"] > 0.99
    # the pre-buckling path is straight: its linear continuation is near equilibrium (the test applies)
    assert cc["past"]["fmax_fundamental_N"] < 0.01 * cc["past"]["wall_force_N"]
    # the old amplitude-ratio rule (A_past > 5 A_before) missed it: the bow drifts into the mode early
    assert cc["amplitude_ratio"] < 5


def test_cross_check_refuses_an_onset_placed_too_early(column):
    prot, rows, onset, u_euler = column
    cc = cross_check(prot, 0.6 * onset["displacement_mm"], onset["mode"], onset["before"])
    assert not cc["confirmed"] and "past it the fundamental state is still stable" in cc["not_confirmed_because"]


@pytest.fixture(scope="module")
def bowed_column(tmp_path_factory):
    return _column(tmp_path_factory.mktemp("bowed"), bow=10 * BOW_MM)


def test_cross_check_of_a_strongly_imperfect_column_uses_the_constrained_state(bowed_column):
    """A 0.2 mm bow: the path bends from the first load, its linear continuation is 1.4 / 4 % of the
    wall force from equilibrium (the linearized test does not apply); the fundamental state with the
    mode's amplitude held (x_c, Newton on the bordered system) is stable before the onset, unstable past."""
    prot, rows, onset, u_euler = bowed_column
    assert onset is not None
    cc = cross_check(prot, onset["displacement_mm"], onset["mode"], onset["before"])
    b, p = cc["before"], cc["past"]
    assert p["fmax_linear_N"] > 0.01 * cc["wall_force_path_N"]  # x_lin is no reference here
    assert cc["reference"] == "constrained"
    assert b["constrained_status"] == p["constrained_status"] == "minimum"
    assert b["lambda_fundamental_N_per_mm"] > 0 > p["lambda_fundamental_N_per_mm"]
    assert p["mode_overlap"] > 0.99
    assert cc["confirmed"], cc["not_confirmed_because"]


def test_constrained_state_holds_the_modes_amplitude_at_its_start(bowed_column):
    from magase.scenes.compression_buckling import _constrained_state, _mode_amplitude
    prot, rows, onset, u_euler = bowed_column
    m = np.asarray(onset["mode"], float)
    m = m / np.abs(m).max()
    start = onset["before"][2][1]
    prot.set_value(onset["displacement_mm"])
    prot.atoms.set_positions(onset["before"][1][1], apply_constraint=True)
    r = _constrained_state(prot, m, start)
    assert r.converged
    assert abs(_mode_amplitude(prot.atoms.get_positions(), start, m)) < 1e-9
    # the natural path's state there has grown along the mode; x_c has not
    assert abs(_mode_amplitude(onset["before"][1][1], start, m)) > 0.1


def test_mode_held_onset_of_the_bowed_column_is_near_euler_and_confirmed(bowed_column):
    """The second onset, where x_c's lowest eigenvalue crosses zero (a bracketed search over the load),
    is Euler's load of the column to the mesh's 2 %, below the natural path's dip onset (5.5 % above
    Euler for this bow); the perturbed relaxations just before and just past it confirm it."""
    prot, rows, onset, u_euler = bowed_column
    cc = cross_check(prot, onset["displacement_mm"], onset["mode"], onset["before"])
    mh = cc["mode_held_onset"]
    assert mh["found"], mh["why_not"]
    assert mh["displacement_mm"] == pytest.approx(u_euler, rel=0.04)
    assert mh["displacement_mm"] < onset["displacement_mm"]
    lo, hi = mh["bracket_mm"]
    assert hi - lo < 0.005 * hi and len(mh["evaluations"]) <= 8
    c2 = mh["cross_check"]
    assert c2["reference"] == "constrained"
    assert c2["before"]["lambda_fundamental_N_per_mm"] > 0 > c2["past"]["lambda_fundamental_N_per_mm"]
    assert c2["before"]["states"] == 1
    assert c2["confirmed"], c2["not_confirmed_because"]


def test_mode_held_onset_says_so_where_x_c_does_not_lose_stability_in_the_travel(bowed_column):
    from magase.scenes.compression_xc import _lam_xc, mode_held_onset
    prot, rows, onset, u_euler = bowed_column
    m = np.asarray(onset["mode"], float)
    m = m / np.abs(m).max()
    start = onset["before"][2][1]
    seeds = []
    for u in (0.4 * u_euler, 0.5 * u_euler):
        lam, _, pos, status = _lam_xc(prot, m, start, u, onset["before"][1][1])
        assert lam > 0 and status == "minimum"
        seeds.append((u, lam, pos, status))
    mh = mode_held_onset(prot, m, start, seeds, u_max=0.8 * u_euler)
    assert not mh["found"] and mh["displacement_mm"] is None
    assert "still stable at the travel's end" in mh["why_not"]
