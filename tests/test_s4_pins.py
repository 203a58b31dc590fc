"""S4 chain: solid pins (the elastomer kept out of a pin's disk), and where the chain passes through
itself (inverted triangles, interpenetration) reported with the cell and the strain."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from magase.scenes.chain import where_failed
from magase.scenes.chain_pins import PinCores, pin_cores
from magase.scenes.chain_setup import chain_atoms, chain_model, chain_terms, inverted, locate


def _chain(cells=2, lc=1.0, solid=True):
    m = chain_model(1.0, "published", cells, lc)
    return chain_atoms(m, chain_terms(m, 100.0, solid_pins=solid))


def _pin_and_node(model, k=1):
    """The upper pin's atoms, centre, radius and the elastomer node nearest above its top."""
    b = model.body_names.index(model.info["pins"][k])
    pin = np.flatnonzero(model.body == b)
    c = model.positions[pin, :2].mean(0)
    R = np.linalg.norm(model.positions[pin, :2] - c, axis=1).max()
    el = np.flatnonzero(model.body < 0)
    d = model.positions[el, :2] - c
    above = el[(d[:, 1] > R + 0.1) & (np.abs(d[:, 0]) < 0.3)]
    j = above[np.argmin(model.positions[above, 1])]
    return pin, c, R, j


def test_pin_core_forces_are_the_gradient_and_balance():
    m = chain_model(1.0, "published", 1, 1.0)
    pin, c, R, j = _pin_and_node(m)
    term = pin_cores(m)[1]
    term.bind(m)
    assert j in term.idx and not np.isin(pin, term.idx).any()
    pos = m.positions[:, :2].copy()
    pos[j] = c + [0.1, R - 0.2]  # 0.2 mm inside the disk
    pos[pin] += [0.05, 0.3]  # the pin moved: the disk follows it

    def energy_forces(p):
        st = SimpleNamespace(positions=p, forces=np.zeros_like(p))
        return term.compute(st), st.forces
    e, f = energy_forces(pos)
    assert e > 0 and np.abs(f.sum(0)).max() < 1e-12 * np.abs(f).max()  # what pushes the node out pulls the pin
    h = 1e-6
    for i in (j, pin[0], pin[3]):
        for d in range(2):
            dp = np.zeros_like(pos)
            dp[i, d] = h
            fd = -(energy_forces(pos + dp)[0] - energy_forces(pos - dp)[0]) / (2 * h)
            assert fd == pytest.approx(f[i, d], rel=1e-6, abs=1e-10)
    assert f[j] @ (pos[j] - (c + [0.05, 0.3])) > 0  # outward


@pytest.mark.parametrize("solid", [False, True], ids=["decks-pin", "solid-pin"])
def test_upper_pin_end_block_pulled_to_0_42_without_inverting(tmp_path, solid):
    """One cell, lc 0.5 mm, pulled to strain 0.42 in 0.5 mm increments. With the decks' pin (its skin
    only) increments at strain 0.33-0.39 turned triangles of the upper end block inside out when
    relaxed whole from the plain move (11 triangles from 0.33 on, recorded as failures before
    increments were refined; refined in sub-increments, none stayed inverted): the inversion was
    the step's, not the pin's. Started from the tangent predictor (the pin's pull solved where the
    block stands) no increment inverts, with either pin, and no node enters the pin's disk."""
    from magase.scenes.chain import run_one
    r = run_one(tmp_path, 1.0, "published", 1, 0.5, 0.0, 0.5, 0.42, None, None, 0.2, "exact", "numba", None,
                fmax=1e-5, plots=False, solid_pins=solid)
    inv = [f for f in r["loading"]["failures"] if f.get("kind") == "inverted"]
    assert not inv and r["loading"]["strain_deck_max"] >= 0.42
    assert not any(x.get("inverted_triangles") for x in r["rows"])
    assert max(x.get("pin_intrusion_mm", 0.0) for x in r["rows"]) < 0.05
    assert not [x for x in r["rows"] if x.get("inverted_tries")]


def test_inverted_triangles_are_located_and_recorded_with_the_strain():
    ch = _chain(2, 1.0, False)
    assert inverted(ch) is None
    m = ch.model
    c, _ = ch.magnet_centres()
    # a node of cell 2's elastomer pushed through its neighbours: a triangle inside out in cell 2
    el = np.flatnonzero((m.body < 0) & (m.radius == 0))
    i = el[np.argmin(np.linalg.norm(m.positions[el, :2] - [4.5, c[1, :, 1].mean()], axis=1))]
    nb = m.bonds[(m.bonds == i).any(1)].ravel()
    nb = nb[nb != i]
    p = ch.atoms.get_positions()
    rest = m.positions[:, :2]
    p[i, :2] = 2 * rest[nb].mean(0) - rest[i] + 3.0 * (rest[nb[0]] - rest[i])  # far through its neighbours
    ch.atoms.set_positions(p, apply_constraint=False)
    inv = inverted(ch)
    assert inv is not None and inv["cell"] == 2
    assert locate(ch, c[0, :, 1].mean()) == 1 and locate(ch, -50.0) == 0 and locate(ch, 500.0) == 3
    rows = [{"strain_deck": 0.1 * k, "leg": "load1", "loading": "load"} for k in range(4)]
    for r in rows[1:3]:
        r.update({"inverted_triangles": inv["count"], "inverted_cell": inv["cell"], "inverted_atoms": "1 2 3",
                  "inverted_x_mm": 0.0, "inverted_y_mm": 1.0})
    rows[3].update({"interpenetration_cell": 1, "interpenetration_mm": 0.2})
    fails = where_failed(rows, 2)
    assert [f["kind"] for f in fails] == ["inverted", "interpenetration"]
    assert fails[0]["cell"] == 2 and fails[0]["strain_deck"] == 0.1 and fails[0]["strain_deck_last"] == 0.2
    assert fails[0]["rows"] == 2 and "cell 2" in fails[0]["message"] and "0.1000" in fails[0]["message"]
    assert fails[1]["cell"] == 1 and fails[1]["strain_deck"] == pytest.approx(0.3)


def test_pin_cores_parameters_do_not_move_with_the_pin():
    m = chain_model(1.0, "published", 1, 1.0)
    t = pin_cores(m)[0]
    assert isinstance(t, PinCores)
    t.bind(m)
    k0 = t.state_key()
    st = SimpleNamespace(positions=m.positions[:, :2] + [0.0, 3.0], forces=np.zeros((len(m.positions), 2)))
    t.compute(st)
    assert t.state_key() == k0 and np.allclose(t.center, t.center0 + [0.0, 3.0])


def test_loading_stops_where_the_chain_passes_through_itself():
    """A row inside out even in the smallest sub-steps, or with cells interpenetrating, ends the load
    leg (the chain is unloaded from there, as S2's compression stops); a clean row does not."""
    from magase.scenes.chain import passes_through_itself
    assert passes_through_itself({"status": "minimum", "strain_deck": 0.31}) is None
    why = passes_through_itself({"status": "inverted", "strain_deck": 0.321, "inverted_triangles": 34,
                                 "inverted_cell": 11})
    assert "34 triangles" in why and "0.3210" in why and "cell 11" in why
    why = passes_through_itself({"status": "minimum", "strain_deck": 0.2, "interpenetration_cell": 4,
                                 "interpenetration_mm": 0.31})
    assert "cell 4" in why and "0.2000" in why


def test_a_diverged_increment_ends_the_leg():
    """A diverged increment (magnets collapsed onto each other) leaves no equilibrium to go on from: every
    leg, unloading too, stops there; the load legs' other reasons still stop them; a clean row stops none."""
    from magase.scenes.chain import load_stop, ran_away
    row = {"status": "diverged", "strain_deck": -0.0201, "increment": 3}
    assert "increment 3 diverged at strain -0.0201" in ran_away(row) and load_stop(row) == ran_away(row)
    assert ran_away({"status": "minimum", "strain_deck": 0.1, "increment": 2}) is None
    assert ran_away({"status": "inverted", "strain_deck": 0.321, "increment": 9}) is None  # the load rule's
    assert "triangles inside out" in load_stop({"status": "inverted", "strain_deck": 0.321, "increment": 9})


def test_a_stopped_leg_is_unloaded_from_its_last_stable_state():
    """The stopped row's state is the artefact the stop is for: the atoms and the grip go back to
    the last row the rule let pass (here the stop comes at the third of four pulls: back to the
    second), exactly as a run that ended there left them."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).parent))
    from protocol_models import clamped_strip
    from magase.protocols import DisplacementLoading
    from magase.scenes.chain import LastGood

    def pulled(values, rule=None):
        _, atoms, _, right = clamped_strip(nx=13, ny=3)
        p = DisplacementLoading(atoms, right, values, direction=(0.0, 1.0), solver="exact", fmax=1e-9)
        if rule is not None:
            p.stop_when = LastGood(p, rule)
        p.run()
        return p, atoms, right
    p, atoms, right = pulled([0.5, 1.0, 1.5, 2.0], lambda r: "too far" if r["displacement_mm"] > 1.2 else None)
    assert p.stopped["after_increment"] == 2 and np.allclose(right.displacement, [0.0, 1.5])
    assert p.stop_when.restore() == 1.0
    _, ref, _ = pulled([0.5, 1.0])
    assert np.allclose(right.displacement, [0.0, 1.0]) and np.abs(atoms.positions - ref.positions).max() < 1e-9
    p, atoms, right = pulled([0.5, 1.0], lambda r: "at once")  # stopped at the first row: back to the start
    assert p.stop_when.restore() == 0.0 and np.allclose(right.displacement, [0.0, 0.0])
    assert np.abs(atoms.positions - pulled([])[1].positions).max() == 0.0


def test_magnets_brought_to_touch_end_the_relaxation_as_diverged(monkeypatch):
    """Two finite magnets 4e-6 mm short of touching: the energy is defined, but a Hessian from finite
    differences of all pairs (1e-5 mm; the finite models without a pairwise form) pushes them into
    each other, where the model is undefined. The relaxation ends "diverged" naming the pair (before,
    the error escaped the solver and ended the whole chain-tensile run with nothing written: lc 0.2,
    unloading from strain 0.013). The tabulated model's pairwise form needs no such move: there the
    Hessian is formed."""
    from magase.magnets import FiniteMagnets
    from magase.scenes.chain import build
    from magase.solvers.coordinates import Coordinates
    from magase.solvers.exact import ExactNewton
    from magase.solvers.hessian import HessianAssembler
    ch = build(1.0, "published", 1, 1.0, None, None, "numba", magnets="tabulated", solid_pins=False)
    a, b = ch.atoms, ch.fix.bodies
    pos = a.positions[:, :2]
    c, th = b.poses(pos)
    sites = np.flatnonzero(np.abs(a.arrays["dipole"]).sum(1) > 0)
    s0, s3 = (int(next(s for s in sites if b.body[s] == k)) for k in (0, 3))
    target = c.copy()  # magnet 4's body moved so its centre is 3.1 mm + 4e-6 below magnet 1's
    target[3] = c[3] + (pos[s0] + [0.0, -(3.1 + 4e-6)] - pos[s3])
    new = pos.copy()
    b.place(new, target, th)
    p3 = a.positions.copy()
    p3[:, :2] = new
    a.set_positions(p3, apply_constraint=False)
    assert np.isfinite(a.get_potential_energy())
    co = Coordinates(a)
    assert np.isfinite(HessianAssembler(co, a.calc).reduced(co.positions()).data).all()
    monkeypatch.setattr(FiniteMagnets, "body_hessian_form", None)  # as the models differenced over all pairs
    nw = ExactNewton(a, fmax=1e-5)
    assert not nw.run(5)
    assert nw.status == "diverged" and "Magnet 1#1" in nw.message and "Magnet 4#1" in nw.message


def test_a_boundary_through_itself_is_recorded_with_the_cell_and_stops_every_leg():
    """Measured at the published mesh (Q = 0.5, default run): a slot's corner node slipped between two
    contact disks of the opposite face and nine rows were "minimum" with the slot's faces through each
    other, no triangle inside out. Here a boundary node of cell 2 is put across a face of another part
    of the boundary: the row records the crossing with its cell, and both the load and the unload
    rule stop there."""
    from magase.scenes.chain import load_stop, observer, unload_stop
    from magase.solvers.inversion import boundary_crossings
    ch = _chain(2, 1.0, False)
    m, a = ch.model, ch.atoms
    obs = observer(ch, 38.16, 60.0)
    clean = obs(a)
    assert "crossing_cell" not in clean and load_stop(dict(clean, status="minimum", increment=1)) is None
    assert unload_stop(dict(clean, status="minimum", increment=1)) is None
    c, _ = ch.magnet_centres()
    y2 = c[1, :, 1].mean()
    # a boundary node of cell 2 and the nearest boundary node not within two edges of it
    be = m.boundary_edges
    nodes = np.unique(be)
    i = nodes[np.argmin(np.abs(m.positions[nodes, 1] - y2) + np.abs(m.positions[nodes, 0] - 2.0))]
    near = {int(i)}
    for _ in range(3):
        near |= set(be[np.isin(be, list(near)).any(1)].ravel().tolist())
    far = np.array([n for n in nodes if n not in near])
    j = far[np.argmin(np.linalg.norm(m.positions[far, :2] - m.positions[i, :2], axis=1))]
    p = a.get_positions()
    p[i, :2] = p[i, :2] + 1.5 * (p[j, :2] - p[i, :2])  # half as far again past the other boundary
    a.set_positions(p, apply_constraint=False)
    assert len(boundary_crossings(m, a.positions)) > 0
    row = dict(obs(a), status="minimum", increment=4, leg="unload")
    assert row["crossing_cell"] == 2 and row["crossing_pairs"] > 0
    for why in (load_stop(row), unload_stop(row)):
        assert "passes through itself" in why and "cell 2" in why and f"{row['strain_deck']:.4f}" in why
    fails = where_failed([row], 2)  # (the node moved alone also turns its own triangles over)
    assert fails[0]["kind"] == "crossing" and fails[0]["cell"] == 2 and "cell 2" in fails[0]["message"]


def test_a_predictor_never_carries_the_boundary_through_itself(tmp_path, monkeypatch):
    """The quick chain (3 cells, lc 0.5, Q = 1, the scene's defaults): unloading, the secant predictor
    carried a slot's two faces 0.6 mm through each other at strain -0.017 (an X of two edges, no node
    near the other's line) and the relaxation started there; the leg stopped at the crossing. Now a
    start that crosses where the last state did not is dropped (for the first-order predictors, else
    the plain move), and the whole pull
    and unload run clean. (Fails with the check switched off: the unload stops at that row.)"""
    import json
    from magase.protocols import branches
    from magase.scenes import SCENES
    calls = []
    real = branches._tunnelled
    monkeypatch.setattr(branches, "_tunnelled", lambda a, b: calls.append(1) or real(a, b))
    SCENES["chain-tensile"].run(tmp_path, quick=True, Q=[1.0])
    got = json.loads((tmp_path / "Q1" / "chain.json").read_text())
    assert calls and not [r for r in got["rows"] if "crossing_cell" in r]
    assert not [f for f in got["loading"]["failures"] if f["kind"] == "crossing"]
    unload = [r for r in got["rows"] if r["leg"] == "unload"]
    assert unload and unload[-1]["strain_deck"] < -0.05  # back to the settled length (-0.08), not stopped
