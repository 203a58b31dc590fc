"""S4 chain: published arrangements, pre-stretch, smooth dipole cutoff, coarse-to-fine transfer,
bad input, and a quick pull that transforms (closed at rest, open when stretched)."""
from __future__ import annotations

import math
import os
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from magase.calculators import Dipoles
from magase.errors import MagaseError, ParameterError
from magase.structures import phase_chain
from magase.structures.chain import PUBLISHED_ARRANGEMENTS, arrangement_Q, prestretch


def _reference():
    env = os.environ.get("MAGASE_REFERENCE")
    return Path(env) if env else Path(__file__).resolve().parents[2] / "shared" / "reference"


def test_published_block_order_is_ul_ll_lr_ur():
    """PUBLISHED_ARRANGEMENTS rests on the authors' blocks 1..4 of a cell being, in the .msh's
    element-block order, the upper-left, lower-left, lower-right, upper-right magnet."""
    msh = _reference() / "meshes" / "meta-chain-w13-r17-lc02.msh"
    if not msh.is_file():
        pytest.skip(reason=f"the authors' chain mesh is not at {msh} (set MAGASE_REFERENCE)")
    import meshio
    m = meshio.read(msh)
    cents = [m.points[np.unique(b.data)][:, :2].mean(0) for b in m.cells if b.type == "triangle"]
    assert len(cents) == 54
    for k in range(10):
        cell = cents[5 * k: 5 * k + 5]
        y0 = 12.0 * k
        quad = [(np.sign(c[0]), np.sign(c[1] - y0)) for c in cell[1:]]
        assert quad == [(-1, 1), (-1, -1), (1, -1), (1, 1)], (k, quad)


@pytest.mark.parametrize("Q", sorted(PUBLISHED_ARRANGEMENTS))
def test_published_arrangements_have_their_Q(Q):
    assert arrangement_Q(PUBLISHED_ARRANGEMENTS[Q]) == pytest.approx(Q, abs=1e-12)


def test_published_model_moments():
    m1 = phase_chain(Q=1, arrangement="published", cells=1, lc=1.0)
    mu = m1.dipole[m1.magnets]
    assert len(mu) == 4 and np.allclose(mu[:, 0], 0) and (mu[:, 1] > 0).all()
    assert m1.info["Q"] == 1.0
    m0 = phase_chain(Q=0, arrangement="published", cells=1, lc=1.0)
    assert len(m0.magnets) == 0  # the authors' Q = 0 chain has no moments at all
    mb = phase_chain(Q=1, arrangement="builder", cells=1, lc=1.0)  # the builder's: antiparallel
    assert (mb.dipole[mb.magnets][:, 1] < 0).sum() == 2


def test_unknown_Q_and_bad_arrangement():
    with pytest.raises(MagaseError, match="Q: expected one of"):
        phase_chain(Q=0.3, arrangement="published", cells=1, lc=1.0)
    with pytest.raises(MagaseError, match="arrangement"):
        phase_chain(Q=1, arrangement="mine", cells=1, lc=1.0)


def test_prestretch_scales_magnets_not_rest_lengths():
    m = phase_chain(Q=1, arrangement="published", cells=1, lc=1.0)
    p = prestretch(m)
    assert np.array_equal(p.bond_r0, m.bond_r0)
    s = 3.10 / 2.90
    k = m.body_names.index("Magnet 1#1")
    idx = np.flatnonzero(m.body == k)
    c = m.positions[idx[np.argmax(m.masses[idx])]]  # the magnet site at the centre
    r0 = np.linalg.norm(m.positions[idx] - c, axis=1)
    r1 = np.linalg.norm(p.positions[idx] - c, axis=1)
    rim = r0 > 1.0
    assert np.allclose(r1[rim] / r0[rim], s, rtol=1e-6)
    pin = np.flatnonzero(m.body == m.body_names.index("Pins#1"))
    assert np.array_equal(p.positions[pin], m.positions[pin])  # pins are not magnets


# ---------------------------------------------------------------- smooth cutoff
def _pair(r, cutoff=24.0, taper=4.0, dpos=None, dang=0.0):
    """Energy (mJ), forces (2, 2) and torques (2,) of a pair r mm apart through Dipoles.compute."""
    pos = np.array([[0.0, 0.0], [r * math.cos(0.4), r * math.sin(0.4)]])
    if dpos is not None:
        pos = pos + dpos
    mu = np.array([[math.cos(0.3 + dang), math.sin(0.3 + dang), 0.0], [math.cos(-1.1), math.sin(-1.1), 0.0]]) * 0.024
    st = SimpleNamespace(positions=pos, dipoles=mu, magnets=np.array([0, 1]), forces=np.zeros((2, 2)),
                         torques=np.zeros(2))
    e = Dipoles(cutoff, taper=taper).compute(st)
    return e, st.forces, st.torques


@pytest.mark.parametrize("r", [19.0, 20.5, 22.0, 23.7, 23.99])
def test_smooth_cutoff_forces_and_torque_are_the_gradient(r):
    _, f, tq = _pair(r)
    h = 1e-5  # mm, rad: below it the switch's round-off near rc shows (r itself is known to 4e-15 mm)
    for i in range(2):
        for d in range(2):
            dp = np.zeros((2, 2))
            dp[i, d] = h
            fd = -(_pair(r, dpos=dp)[0] - _pair(r, dpos=-dp)[0]) / (2 * h)
            assert fd == pytest.approx(f[i, d], rel=1e-6, abs=1e-13)
    fd = -(_pair(r, dang=h)[0] - _pair(r, dang=-h)[0]) / (2 * h)
    assert fd == pytest.approx(tq[0], rel=1e-6)
    assert np.abs(f.sum(0)).max() <= 1e-12 * np.abs(f).max()  # no net force


def test_smooth_cutoff_is_continuous_and_plain_inside():
    plain = lambda r: _pair(r, cutoff=None, taper=None)[0]  # noqa: E731
    smooth = lambda r: _pair(r)[0]  # noqa: E731
    assert smooth(19.0) == pytest.approx(plain(19.0), rel=1e-14)
    assert smooth(20.0 + 1e-9) == pytest.approx(plain(20.0), rel=1e-6)
    assert abs(smooth(24.0 - 1e-6)) < 1e-12 * abs(plain(24.0))
    assert smooth(24.5) == 0.0
    # the forces vanish continuously at rc too
    assert np.abs(_pair(24.0 - 1e-6)[1]).max() < 1e-9 * np.abs(_pair(20.0)[1]).max()
    # the hard cutoff jumps by the whole pair energy there; the smooth one does not
    hard = lambda r: _pair(r, taper=None)[0]  # noqa: E731
    assert abs(hard(24.0 - 1e-9) - hard(24.0 + 1e-9)) == pytest.approx(abs(plain(24.0)), rel=1e-6)


def test_smooth_cutoff_bad_input_and_lammps_refuses_it():
    with pytest.raises(ParameterError, match="needs a cutoff"):
        Dipoles(None, taper=2.0)
    with pytest.raises(ParameterError, match="taper"):
        Dipoles(10.0, taper=12.0)
    from magase.calculators.lammps_deck import spec_from_terms
    with pytest.raises(ParameterError, match="hard cutoff only"):
        spec_from_terms([Dipoles(24.0, taper=2.0)])
    assert spec_from_terms([Dipoles(24.0)]).dipole_cutoff == 24.0  # the default stays LAMMPS' own


# ---------------------------------------------------------------- transfer and scene
def test_prolong_carries_a_rigid_motion_exactly():
    from magase.scenes.chain_setup import chain_atoms, chain_model, chain_terms
    from magase.solvers.prolong import prolong
    coarse = chain_atoms(*(lambda m: (m, chain_terms(m, 100.0)))(chain_model(1.0, "published", 1, 1.0)))
    fine = chain_atoms(*(lambda m: (m, chain_terms(m, 100.0)))(chain_model(1.0, "published", 1, 0.7)))
    for ch in (coarse, fine):
        for k in range(len(ch.fix.names)):
            ch.fix.set_dof(k, "free")
    th, t = 0.2, np.array([1.5, -0.7])
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    p = coarse.atoms.get_positions()
    p[:, :2] = coarse.model.positions @ R.T + t
    coarse.atoms.set_positions(p, apply_constraint=False)  # exactly rigid already
    out = prolong(coarse.model, coarse.atoms, fine.model, fine.atoms)
    want = fine.model.positions @ R.T + t
    assert np.abs(out[:, :2] - want).max() < 1e-9


def test_chain_pin_must_be_a_rigid_body():
    from magase.scenes.chain_setup import chain_atoms, chain_model, chain_terms
    m = chain_model(1.0, "published", 1, 1.0)
    m.info["pins"] = ["Pins#1", "Elastic"]
    with pytest.raises(ParameterError, match="pin 'Elastic' is not a rigid body"):
        chain_atoms(m, chain_terms(m, 100.0))


def test_scene_rejects_unknown_Q(tmp_path):
    from magase.scenes import SCENES
    with pytest.raises(ParameterError, match="option Q"):
        SCENES["chain-tensile"].values(quick=True, Q=[0.3])


@pytest.mark.parametrize("contact", ["disks", "segments"])
def test_quick_pull_transforms(tmp_path, contact):
    """One cell, coarse mesh: closed at rest (the magnets close the pores), open when stretched,
    stress rising at the end; every increment a checked minimum; with either contact."""
    from magase.scenes.chain import run_one
    # 0.5 mm steps: one 1.3 mm step turned two hinge triangles inside out (status "inverted")
    res = run_one(tmp_path, 1.0, "published", 1, 0.6, 0.0, 0.5, 0.15, None, None, 0.2, "exact", "numba", None,
                  fmax=1e-5, plots=False, contact=contact)
    assert ("node on segment" in res["terms"]) == (contact == "segments")
    assert res["settle"]["strain_deck"] < -0.03  # the magnets' attraction shortens the free chain
    assert res["settle"]["phases"] == "c"
    assert res["phases_at_max"] == "o"
    assert res["loading"]["strain_deck_max"] >= 0.15 - 1e-9
    assert res["loading"]["converged"]
    load = [r for r in res["rows"] if r["loading"] == "load"]
    assert len(load) >= 2 and load[-1]["stress_kPa"] > load[0]["stress_kPa"] > 0
    assert any(t["to"] == "open" for t in res["transitions"])


def test_interpenetration_is_located():
    """Two boundary nodes of the elastomer pushed into each other are found, with their cell."""
    from magase.scenes.chain_setup import chain_atoms, chain_model, chain_terms, deepest_overlap
    ch = chain_atoms(*(lambda m: (m, chain_terms(m, 100.0)))(chain_model(1.0, "published", 2, 1.0)))
    m = ch.model
    rmin = m.radius[m.radius > 0].min()
    assert deepest_overlap(ch) is None or deepest_overlap(ch)[0] < rmin  # as meshed: nothing passes through
    c, _ = ch.magnet_centres()
    nodes = np.flatnonzero((m.radius > 0) & (m.body < 0))
    y_cell2 = c[1, :, 1].mean()
    near = nodes[np.argsort(np.abs(m.positions[nodes, 1] - y_cell2))]
    bonded = {tuple(sorted(b)) for b in m.bonds.tolist()}
    i = near[0]
    j = next(k for k in near[1:] if tuple(sorted((i, k))) not in bonded and
             np.linalg.norm(m.positions[k] - m.positions[i]) > 1.5)
    p = ch.atoms.get_positions()
    p[j, :2] = p[i, :2] + 0.01
    ch.atoms.set_positions(p, apply_constraint=False)
    ov, pair, cell = deepest_overlap(ch)
    assert set(pair) == {i, j} and cell == 2 and ov > m.radius[i]


def test_interpenetration_is_located_with_segment_contact():
    """With node-on-segment contact, a node pushed onto the middle of another part's edge (where the
    disks at the edge's ends overlap it least) is found by the segments' own overlap, with its cell."""
    from magase.calculators.segment_contact import segment_distances
    from magase.scenes.chain_setup import chain_atoms, chain_model, chain_terms, deepest_overlap
    m = chain_model(1.0, "published", 2, 1.0)
    ch = chain_atoms(m, chain_terms(m, 100.0, contact="segments"))
    from magase.calculators.segment_contact import SegmentContact
    seg = next(t for t in ch.atoms.calc.terms if isinstance(t, SegmentContact))
    rmin = m.radius[m.radius > 0].min()
    assert deepest_overlap(ch) is None or deepest_overlap(ch)[0] < rmin  # as meshed: nothing passes through
    c, _ = ch.magnet_centres()
    y_cell2 = c[1, :, 1].mean()
    edges = seg.idx[seg.seg]  # (the term's edges are in its own node numbering)
    mid = m.positions[edges, :2].mean(1)
    k = int(np.argmin(np.abs(mid[:, 1] - y_cell2)))
    e = edges[k]
    nodes = np.flatnonzero((m.radius > 0) & (m.body < 0))
    far = nodes[np.linalg.norm(m.positions[nodes, :2] - mid[k], axis=1) > 3.0]  # another part of the boundary
    q = far[np.argmin(np.abs(m.positions[far, 1] - y_cell2))]
    p = ch.atoms.get_positions()
    p[q, :2] = 0.5 * (p[e[0], :2] + p[e[1], :2])  # onto the edge's middle
    ch.atoms.set_positions(p, apply_constraint=False)
    ov, (node, ends), cell = deepest_overlap(ch)
    assert node == q and set(ends) == {int(e[0]), int(e[1])} and cell == 2
    assert ov == pytest.approx(m.radius[q] + seg.edge_radius, rel=1e-6)  # distance 0: the whole stand-off
    d = segment_distances(p[:, :2], np.array([q]), np.array([e[0]]), np.array([e[1]]))
    assert d[0] == pytest.approx(0.0, abs=1e-9)


def test_chain_takes_a_finite_magnet_model():
    from magase.magnets.term import FiniteMagnets
    from magase.scenes.chain_setup import chain_terms
    from magase.structures import phase_chain
    model = phase_chain(cells=1, lc=1.0)
    terms = chain_terms(model, 100.0, magnets="tabulated")
    assert isinstance(terms[1], FiniteMagnets) and terms[1].name == "dipoles"
    with pytest.raises(ParameterError, match="taper"):
        chain_terms(model, 100.0, cutoff=24.0, taper=2.0, magnets="tabulated")
