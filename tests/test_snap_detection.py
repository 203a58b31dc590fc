"""PathFollower's snap test under grip loading: a snap far smaller than what the grip's own move
stores is found, bracketed at its limit point and recorded with its energy release; a smooth pull
records none."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq, minimize_scalar

from magase import Grip, Model
from magase.calculators import MagnetoMechanical
from magase.calculators.walls import HarmonicWall
from magase.protocols import DisplacementLoading
from protocol_models import clamped_strip, record_start_kinds

M = 0.01  # A m^2, both magnets along +x (head to tail: they attract)
K_SOFT, K_STIFF = 2.0, 2000.0  # N/mm: the spring on the magnet, and the stiff link the grip pulls
X0, X_LINK, G0 = 3.0, 8.0, 9.0  # mm: moving magnet, link atom, grip atom at rest


def _structure(k_soft=K_SOFT):
    """A magnet on a soft spring pushed toward a fixed magnet that attracts it, through a stiff link
    (atom 10, on a roller along x) from the grip (atom 11): moving the grip atom alone stores
    K_STIFF du^2 in the link, a thousand times what the soft spring's path does."""
    sq = np.array([[0.5, 0.0], [0.0, 0.5], [-0.5, 0.0], [0.0, -0.5], [0.0, 0.0]])
    pos = np.vstack([sq, sq + [X0, 0.0], [[X_LINK, 0.0], [G0, 0.0]]])
    dip = np.zeros((12, 3))
    dip[4, 0] = dip[9, 0] = M
    model = Model(positions=pos, masses=np.full(12, 1e-3), body=np.array([0] * 5 + [1] * 5 + [-1, -1]),
                  bonds=np.array([[9, 10], [10, 11]]), bond_k=np.array([k_soft, K_STIFF]),
                  bond_r0=np.array([X_LINK - X0, G0 - X_LINK]), dipole=dip, body_names=["fixed", "moving"],
                  body_dof={"fixed": "fixed", "moving": "x"})
    atoms = model.to_atoms()
    wall = HarmonicWall((1.2, 0.0), (1.0, 0.0), 50.0, atoms=[5, 6, 7, 8])  # the stop in front of the fixed magnet
    atoms.calc = MagnetoMechanical(model, terms=("springs", "dipoles", wall))
    Grip([10], direction=(1.0, 0.0), name="link").attach(atoms)
    return atoms, Grip([11], name="pull").attach(atoms)


K_EFF = K_SOFT * K_STIFF / (K_SOFT + K_STIFF)  # the two springs in series, the link atom relaxed
C = 2 * 1e5 * M * M  # head to tail: U = -2 mu0/4pi m^2 / x^3


def _energy(x, u):
    """Independent 1D energy (mJ): the moving magnet's centre at x, the grip moved by u."""
    s = x - 0.5 - 1.2
    return K_EFF * ((G0 + u - x) - (G0 - X0)) ** 2 - C / x**3 + (50.0 * s * s if s < 0 else 0.0)


def _u_lim():
    """The far branch's limit point: where the minimum of dE/dx over the attraction zone touches 0."""
    def dE(x, u):
        return 2 * K_EFF * (x - G0 - u + (G0 - X0)) + 3 * C / x**4
    return brentq(lambda u: minimize_scalar(lambda x: dE(x, u), bounds=(1.75, 4.0), method="bounded").fun,
                  -2.5, 0.0)


def test_small_snap_under_grip_loading_is_found():
    atoms, grip = _structure()
    u_lim = _u_lim()
    us = np.linspace(0.0, u_lim - 0.3, 13)[1:]
    du = float(us[1] - us[0])
    p = DisplacementLoading(atoms, grip, us, direction=(1.0, 0.0), solver="exact", fmax=1e-10, bracket_tol=1e-3)
    res = p.run()
    snaps = [e for e in p.follower.events if e["kind"] == "snap"]
    assert len(snaps) == 1, p.follower.events
    assert p.follower.suspects >= 1  # counted (the chain's legs report it)
    ev = snaps[0]
    assert min(ev["bracket"]) - 2e-3 <= u_lim <= max(ev["bracket"]) + 2e-3
    lo, hi = ev["bracket"]
    x_far = minimize_scalar(lambda x: _energy(x, lo), bounds=((6 * C / K_EFF) ** 0.2, 4.0), method="bounded").x
    x_near = minimize_scalar(lambda x: _energy(x, hi), bounds=(1.0, 2.0), method="bounded").x
    release = _energy(x_far, hi) - _energy(x_near, hi)
    assert ev["energy_release_mJ"] == pytest.approx(release, rel=0.05)
    # the grip's move alone stores K_STIFF du^2 in the link every increment: the snap releases less
    # than that (a release measured from the grip-moved state, against 20 x a smooth one, missed it)
    assert release < 0.2 * K_STIFF * du * du
    # each row counts every relaxation of its increment: the snapping one its bisection's too
    for row in res.rows:
        assert row["steps_all"] >= row["steps"] and row["relax_all_s"] >= row["relax_s"] - 1e-4
    at = next(r for r in res.rows if r["increment"] == ev["increment"])
    assert at["steps_all"] > at["steps"]


def test_a_snap_bracket_relaxes_no_load_twice(monkeypatch):
    """The bisection's last stable trial and its follow-back of the new branch are the snap's lower end:
    reused for the release and the two-branch test, not relaxed again (they were, 2 of about 12
    relaxations a snap on the S4 chain)."""
    from magase.protocols.branches import PathFollower
    calls = []
    for name in ("_trial", "_carried"):
        orig = getattr(PathFollower, name)
        def wrapped(self, value, *args, _orig=orig, _name=name):
            calls.append((_name, round(float(value), 12)))
            return _orig(self, value, *args)
        monkeypatch.setattr(PathFollower, name, wrapped)
    atoms, grip = _structure()
    us = np.linspace(0.0, _u_lim() - 0.3, 13)[1:]
    p = DisplacementLoading(atoms, grip, us, direction=(1.0, 0.0), solver="exact", fmax=1e-10, bracket_tol=1e-3)
    p.run()
    snaps = [e for e in p.follower.events if e["kind"] == "snap"]
    assert len(snaps) == 1
    lo = round(float(snaps[0]["bracket"][0]), 12)
    assert lo != round(float(us[snaps[0]["increment"] - 1]), 12)  # the bracket narrowed from below
    assert calls.count(("_trial", lo)) == 1 and calls.count(("_carried", lo)) == 1, calls
    assert len(calls) == len(set(calls)), calls


def test_no_snap_before_the_limit_point():
    atoms, grip = _structure()
    us = np.linspace(0.0, 0.9 * _u_lim(), 12)[1:]
    p = DisplacementLoading(atoms, grip, us, direction=(1.0, 0.0), solver="exact", fmax=1e-10, bracket_tol=1e-3)
    res = p.run()
    assert p.follower.events == []
    assert all(r["converged"] for r in res.rows)


def test_no_snap_where_the_path_only_bends():
    """The same structure with a spring stiff enough (9 N/mm: the attraction's curvature 12 C / x^5 stays
    below 2 k outside the stop) that the far branch never folds: the magnet runs ever faster toward
    the stop and lands on it smoothly, a sharp bend of one branch. No snap is recorded."""
    atoms, grip = _structure(k_soft=9.0)
    assert 12 * C / 1.7**5 < 2 * 9.0 * K_STIFF / (9.0 + K_STIFF)  # no fold before the stop (x >= 1.7)
    us = np.linspace(0.0, -3.0, 16)[1:]
    p = DisplacementLoading(atoms, grip, us, direction=(1.0, 0.0), solver="exact", fmax=1e-10, bracket_tol=1e-3)
    res = p.run()
    assert all(r["converged"] for r in res.rows)
    x = [r["reaction_N"] for r in res.rows]
    assert max(np.abs(np.diff(x, 2))) > 10 * abs(np.diff(x, 2)[0])  # the path does bend sharply
    assert [e for e in p.follower.events if e["kind"] == "snap"] == [], p.follower.events
    assert p.follower.suspects >= 1  # the bend's large releases were suspected, and thrown out


def test_no_snap_on_a_smooth_pull():
    """A clamped strip pulled and pushed back by its end grip: smooth throughout, no events."""
    model, atoms, left, right = clamped_strip(nx=25, ny=4)
    us = np.r_[np.linspace(0.0, 1.5, 11)[1:], np.linspace(1.5, 0.0, 11)[1:]]
    p = DisplacementLoading(atoms, right, us, direction=(1.0, 0.0), solver="exact", fmax=1e-9)
    res = p.run()
    assert all(r["converged"] for r in res.rows)
    assert p.follower.events == [], p.follower.events


def test_a_snap_inside_refined_increments_is_still_found():
    """Every increment run in four sub-increments, as protocols.refine runs one that inverted: each
    sub-step goes through the snap test, so the snap is found and bracketed at the same limit point."""
    from magase.protocols import PathFollower
    atoms, grip = _structure()
    u_lim = _u_lim()
    us = np.linspace(0.0, u_lim - 0.3, 13)[1:]
    p = DisplacementLoading(atoms, grip, us, direction=(1.0, 0.0), solver="exact", fmax=1e-10, bracket_tol=1e-3)
    f = p.follower = PathFollower(p, **p.path)
    whole = f.increment

    def in_quarters(i):
        f.level = 2  # the refinement level the next increment starts with: 1/4 of the step
        return whole(i)
    f.increment = in_quarters
    res = p.run()
    assert all(r["substeps"] == 4 for r in res.rows)
    snaps = [e for e in f.events if e["kind"] == "snap"]
    assert len(snaps) == 1, f.events
    assert min(snaps[0]["bracket"]) - 2e-3 <= u_lim <= max(snaps[0]["bracket"]) + 2e-3


def test_a_branch_followed_back_starts_from_its_tangent():
    """The snap test follows the new branch back from the state after the jump (PathFollower._carried):
    that state is carried to the trial's load by the tangent predictor, not moved plainly (on the S4
    chain at lc 0.2 a pin moved 0.5-1 mm past the elastomer started 70-130 Newton steps, 324 N)."""
    from magase.solvers import relax
    atoms, grip = _structure()
    p = DisplacementLoading(atoms, grip, np.linspace(0.0, -0.5, 6)[1:], direction=(1.0, 0.0), solver="exact",
                            fmax=1e-10)
    p.run()
    f = p.follower
    v, snap = f.prev[0], f.prev[1]
    dv = 0.05  # back toward the start, as a follow-back goes
    e_plain = f._release(v + dv, snap)
    tangents = f.tangents
    e_carried = f._carried(v + dv, snap, v)
    assert f.tangents == tangents + 1
    e_min = relax(atoms, "exact", fmax=1e-10, escape=False).energy_mJ
    assert e_plain - e_min > 1.0  # the link alone stores K_STIFF dv^2 = 5 mJ
    assert 0.0 <= e_carried - e_min < 1e-3 * (e_plain - e_min)


def test_a_secant_start_that_crosses_falls_back_to_the_tangent(monkeypatch):
    """A secant start whose boundary crosses itself is dropped for the tangent predictor, not for the
    plain move (a grip moved alone crushes what it holds: on the S4 chain's unload at lc 0.2 such a
    start cost 87 Newton steps from 15,400 mJ). Here every secant start is made to "cross"."""
    from magase.protocols import branches
    model, atoms, left, right = clamped_strip(nx=25, ny=4)
    us = np.linspace(0.0, 1.5, 7)[1:]
    p = DisplacementLoading(atoms, right, us, direction=(1.0, 0.0), solver="exact", fmax=1e-9)
    secant = {"on": False}
    real_predict = branches.PathFollower._predict

    def predict(self, value, last=None):
        secant["on"] = real_predict(self, value, last)
        return secant["on"]
    monkeypatch.setattr(branches.PathFollower, "_predict", predict)
    kinds = record_start_kinds(monkeypatch)

    def tunnelled(atoms, before):  # "crossed" exactly when the secant made the start
        crossed, secant["on"] = secant["on"], False
        return crossed
    monkeypatch.setattr(branches, "_tunnelled", tunnelled)
    res = p.run()
    assert all(r["converged"] for r in res.rows)
    assert p.follower.starts_dropped >= 3  # increments 3 on: the secant would have carried them
    assert "secant" not in kinds and "plain" not in kinds and kinds.count("linear") == len(us), kinds
