"""The solver layer's honesty: statuses per failure kind, grips in every solver, stability as an output,
bifurcations found from the eigenvalue against closed forms, snaps recorded with their energy release."""
from __future__ import annotations

import logging

import numpy as np
import pytest

from magase import Grip, Model
from magase.calculators import Contact, ExternalField, MagnetoMechanical
from magase.calculators.base import Term
from magase.calculators.blocks import EMPTY
from magase.calculators.fields import CallableField
from magase.calculators.walls import HarmonicWall
from magase.errors import ParameterError
from magase.protocols import DisplacementLoading, FieldRamp
from magase.solvers import Coordinates, HessianAssembler, relax
from protocol_models import K_SPRING, MOMENT, clamped_strip, pinwheel_atoms


def _compressed_strip(u, nx=61, ny=5):
    """The strip compressed by u (mm), its nodes placed by the uniform compression (a grip moved
    u in one jump alone turns the triangles beside it inside out: a spurious state)."""
    model, atoms, left, right = clamped_strip(nx=nx, ny=ny)
    atoms.set_positions(atoms.positions)  # the grips take their reference at rest
    x = model.positions[:, 0]
    pos = atoms.positions.copy()
    pos[:, 0] = x - u * (x - x.min()) / np.ptp(x)
    atoms.set_positions(pos, apply_constraint=False)
    right.displacement = np.array([-u, 0.0])
    return model, atoms, left, right


def _euler_strain(model, ny):
    """Critical compressive strain of the clamped-clamped lattice strut, in closed form: Euler,
    P = 4 pi^2 E I / L^2, with the second moment of the lattice's rows. The regular spring rule
    gives boundary rows half the bonds, so the rows' I is the trapezoid rule of y^2 over the width:
    I = h w^3 / 12 (1 + 2 / n^2) for n row spacings. eps = P / (E h w)."""
    x, y = model.positions[:, 0], model.positions[:, 1]
    w, L, n = np.ptp(y), np.ptp(x), ny - 1
    return np.pi**2 * w**2 / (3 * L**2) * (1 + 2 / n**2)


# ------------------------------------------------------------------ failure kinds
def test_saddle_of_a_buckled_strut_is_never_converged():
    """Compressed past buckling, the straight strut has zero force but is a saddle."""
    model, atoms, _, _ = _compressed_strip(3.0)
    r = relax(atoms, "exact", fmax=1e-8, steps=200, escape=False)
    assert not r.converged and r.status == "saddle"
    assert "lowest eigenvalue" in r.message and "bifurcation" in r.message
    assert abs(atoms.positions[:, 1].mean() - model.positions[:, 1].mean()) < 1e-6  # straight: no deflection
    for solver in ("lbfgs", "newton"):  # other solvers stop there too; the check says so
        _, atoms, _, _ = _compressed_strip(3.0)
        r = relax(atoms, solver, fmax=1e-8, steps=3000, escape=False)
        assert r.status == "saddle" and not r.converged, (solver, r.message)
    # with escape (the default) every solver reports the buckled minimum it found
    _, atoms, _, _ = _compressed_strip(3.0)
    r = relax(atoms, "exact", fmax=1e-8, steps=200)
    assert r.converged and r.status == "minimum" and r.stability.verdict == "minimum"
    assert r.stability.eigenvalues[0] > 0 and abs(atoms.positions[:, 1].mean() - model.positions[:, 1].mean()) > 1


class Lying(Term):
    """A force that no energy has: the line search can never agree with it."""
    name = "lying"
    hessian_kind = "atoms"

    def compute(self, state):
        state.forces[:, 1] += 0.3
        return 0.0

    def hessian(self, state, gauss_newton=False):
        return EMPTY


def test_stall_is_a_failure_with_its_reason():
    model, atoms, _, right = clamped_strip()
    atoms.calc = MagnetoMechanical(model, terms=("springs", Lying()))
    r = relax(atoms, "exact", fmax=1e-8, steps=200)
    assert not r.converged and r.status == "stall"
    assert "not the gradient of the energy" in r.message


def _free_magnet(gradient):
    """A free rigid magnet (4 atoms + site) in a field with a uniform gradient: nothing holds it."""
    pos = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [0.0, 0.0]])
    dip = np.zeros((5, 3))
    dip[4, 0] = MOMENT
    model = Model(positions=pos, masses=np.full(5, 1e-3), body=np.zeros(5, int), bonds=np.zeros((0, 2), int),
                  bond_k=np.zeros(0), bond_r0=np.zeros(0), dipole=dip, body_names=["magnet"])

    def field(p):
        B = np.zeros((len(p), 3))
        B[:, 0] = 10.0 + gradient * p[:, 0]
        G = np.zeros((len(p), 3, 3))
        G[:, 0, 0] = gradient  # dBx/dx (curl-free enough for a test: the force is what matters)
        return B, G

    atoms = model.to_atoms()
    atoms.calc = MagnetoMechanical(model, terms=(), field=ExternalField(CallableField(field)))
    return atoms


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # ASE's LBFGS divides by zero once its steps run away
def test_divergence_is_a_failure_that_says_what_runs_away():
    atoms = _free_magnet(gradient=5.0)  # mT/mm: a constant pull along +x, no restoring force
    r = relax(atoms, "exact", fmax=1e-8, steps=500)
    assert not r.converged and r.status == "diverged"
    assert "runs away" in r.message and "Contact" in r.message
    atoms = _free_magnet(gradient=5.0)
    r = relax(atoms, "lbfgs", fmax=1e-8, steps=2000)
    assert not r.converged and r.status == "diverged"
    atoms = _free_magnet(gradient=5.0)
    r = relax(atoms, "auto", fmax=1e-8, steps=500)  # no lbfgs retry after a divergence
    assert r.status == "diverged" and r.solver == "exact"


def test_fallback_is_recorded_and_logged(caplog):
    model, atoms, _, right = clamped_strip()
    right.displacement = np.array([0.5, 0.2])
    friction = Contact(10.0, friction=0.3, tangential_stiffness=1.0)
    atoms.calc = MagnetoMechanical(model, terms=("springs", friction))
    with pytest.raises(ParameterError, match="contact.*declare no Hessian"):
        relax(atoms, "exact")
    with caplog.at_level(logging.WARNING, logger="magase.solvers"):
        r = relax(atoms, "auto", fmax=1e-8, steps=3000)
    assert r.converged and r.fallback.startswith("exact -> newton") and "contact" in r.fallback
    assert any("exact -> newton" in m for m in caplog.messages)
    # no closed-form Hessian: the minimum is checked through the forces alone (stability.probe)
    assert r.stability.verdict == "minimum" and r.stability.method.startswith("finite-difference probe")
    assert "contact" in r.stability.method and r.stability.eigenvalues[0] > 0


def test_unsupported_constraints_are_refused_by_name():
    from ase.constraints import FixBondLength
    model, atoms, left, right = clamped_strip()
    atoms.set_constraint(list(atoms.constraints) + [FixBondLength(5, 6)])
    with pytest.raises(ParameterError, match="FixBondLength"):
        relax(atoms, "exact")


# ------------------------------------------------------------------ grips in every solver
@pytest.mark.parametrize("solver", ["exact", "newton", "lbfgs", "fire"])
def test_every_solver_honours_grips(solver):
    """A strip pulled and sheared by its grip: every solver, the same state and reaction."""
    ref = None
    for s in ("exact", solver):
        model, atoms, left, right = clamped_strip()
        right.displacement = np.array([0.4, 0.3])
        r = relax(atoms, s, fmax=1e-9, steps=50000)
        assert r.converged, r.message
        got = (right.get_reaction(atoms), atoms.positions.copy())
        if ref is None:
            ref = got
    x = model.positions[:, 0]
    held = x > x.max() - 0.6
    assert np.allclose(atoms.positions[held, :2], model.positions[held] + [0.4, 0.3], atol=1e-12)
    assert np.allclose(got[0], ref[0], rtol=1e-6, atol=1e-9)
    assert np.abs(got[1] - ref[1]).max() < 1e-6


def test_grip_on_part_of_a_body_is_refused():
    _, atoms = pinwheel_atoms()
    Grip([0, 1], name="half").attach(atoms)
    with pytest.raises(ParameterError, match="grip 'half': holds 2 of the 5 atoms of rigid body 'magnet'"):
        relax(atoms, "exact")


def test_body_slid_by_a_shared_grip_keeps_its_line():
    """A rigid body gripped as a whole on a line (rigid=True): one shared coordinate, no rotation."""
    model, atoms = pinwheel_atoms((0.0, 50.0, 0.0))
    fix = [c for c in atoms.constraints if type(c).__name__ == "FixRigid"][0]
    fix.set_dof("magnet", "free")
    Grip(np.arange(5), name="slide", direction=(1.0, 0.0), rigid=True).attach(atoms)
    co = Coordinates(atoms)
    assert co.m == 1  # the slide; the frame is fixed
    r = relax(atoms, "exact", fmax=1e-10, steps=100)
    assert r.converged, r.message
    c, th = fix.poses(atoms)
    assert abs(c[0, 1]) < 1e-12 and abs(th[0]) < 1e-12


def test_reduced_hessian_is_the_derivative_of_the_generalized_force():
    """Grips, bodies and magnets together: H v equals the central difference of the forces."""
    model, atoms = pinwheel_atoms((30.0, 40.0, 0.0))
    fix = [c for c in atoms.constraints if type(c).__name__ == "FixRigid"][0]
    fix.set_dof("magnet", "free")
    co = Coordinates(atoms)
    pos = co.positions()
    H = HessianAssembler(co, atoms.calc).reduced(pos).toarray()
    rng = np.random.default_rng(3)
    v = rng.normal(size=co.m)
    h = 1e-6
    g = []
    for s in (h, -h):
        co.set(co.move(pos, s * v))
        g.append(-co.forces())
    assert np.allclose((g[0] - g[1]) / (2 * h), H @ v, rtol=1e-5, atol=1e-8)


# ------------------------------------------------------------------ stability as an output
def test_euler_strut_bifurcation_from_the_eigenvalue(tmp_path):
    """A clamped-clamped lattice strut compressed by its grip: the protocol brackets the eigenvalue's
    zero crossing, reports the critical strain (closed form within 1 %), and takes the buckled branch."""
    ny = 5
    model, atoms, left, right = clamped_strip(nx=241, ny=ny)
    L = np.ptp(model.positions[:, 0])
    eps = _euler_strain(model, ny)
    u = np.linspace(0, 1.6 * eps * L, 5)[1:]
    p = DisplacementLoading(atoms, right, u, direction=(-1.0, 0.0), length0=L, solver="exact", fmax=1e-9,
                            steps=300, bracket_tol=1e-4 * eps * L)
    res = p.run(tmp_path)
    events = [e for e in p.follower.events if e["kind"] == "bifurcation"]
    assert len(events) == 1, p.follower.events
    ev = events[0]
    crit = ev["critical"] / L
    assert crit == pytest.approx(eps, rel=0.01)
    assert ev["bracket"][1] - ev["bracket"][0] <= 1e-4 * eps * L + 1e-15
    lo, hi = ev["eigenvalues_stable_end_N_per_mm"][0], ev["eigenvalues_unstable_end_N_per_mm"][0]
    assert hi < 0 and lo > hi and abs(lo) < 1e-6  # the lowest eigenvalue crosses zero inside the bracket
    mode = ev["mode"]  # the first buckling mode: transverse, symmetric about the middle
    assert np.abs(mode[:, 1]).max() == pytest.approx(1.0) and np.abs(mode[:, 0]).max() < 0.3
    lam = res.column("lambda_min_N_per_mm")
    assert (lam > 0).all()  # every recorded state is a checked minimum (buckled after the event)
    assert np.ptp(atoms.positions[:, 1]) > 1.0
    assert set(ev["branches"]) == {"+", "-"} and ev["taken"] in ("+", "-")
    assert ev["branches"]["+"]["energy_mJ"] == pytest.approx(ev["branches"]["-"]["energy_mJ"], rel=1e-6)
    import json
    saved = json.loads((tmp_path / "results.json").read_text())["events"]
    assert saved[0]["kind"] == "bifurcation" and "mode" not in saved[0]
    from ase.io import read
    frame = read(tmp_path / "events.extxyz")
    assert frame.arrays["mode"].shape == (len(atoms), 3)


def test_magnet_pitchfork_at_the_closed_form_field():
    """A magnet on a torsional spring (kappa = 8 k r^2), field antiparallel to its moment: the straight
    state loses stability at B = kappa / m exactly."""
    _, atoms = pinwheel_atoms()
    B_cr = 8 * K_SPRING * 1.0**2 / MOMENT  # mT (N mm / A m^2)
    p = FieldRamp(atoms, B_mT=np.arange(20.0, 121.0, 20.0), angle_deg=180.0, solver="exact", fmax=1e-10,
                  bracket_tol=1e-3)
    res = p.run()
    ev = [e for e in p.follower.events if e["kind"] == "bifurcation"]
    assert len(ev) == 1
    assert ev[0]["bracket"][0] <= B_cr <= ev[0]["bracket"][1] and np.ptp(ev[0]["bracket"]) <= 1e-3
    assert res.rows[-1]["converged"] and abs(res.rows[-1]["rot_magnet_deg"]) > 10  # took a tilted branch


def test_the_eigenvalue_crossing_is_bracketed_from_its_interpolation(monkeypatch):
    """The pinwheel's lowest eigenvalue falls linearly with the field (kappa - m B): the two trials
    placed 0.45 tolerance either side of its interpolated zero bracket B_cr, where halving the
    20 mT increment (65 -> 85 mT) down to 1e-3 mT takes 15; the bracket is as valid either way."""
    from magase.protocols.branches import PathFollower
    B_cr = 8 * K_SPRING * 1.0**2 / MOMENT
    calls = {"n": 0}
    trial = PathFollower._trial

    def counted(self, value):
        calls["n"] += 1
        return trial(self, value)
    monkeypatch.setattr(PathFollower, "_trial", counted)

    def bracket():
        calls["n"] = 0
        _, atoms = pinwheel_atoms()
        p = FieldRamp(atoms, B_mT=np.arange(25.0, 126.0, 20.0), angle_deg=180.0, solver="exact", fmax=1e-10,
                      bracket_tol=1e-3)
        p.run()
        ev = [e for e in p.follower.events if e["kind"] == "bifurcation"]
        assert len(ev) == 1 and ev[0]["bracket"][0] <= B_cr <= ev[0]["bracket"][1]
        assert np.ptp(ev[0]["bracket"]) <= 1e-3 + 1e-12
        return calls["n"]
    guessed = bracket()
    bisect = PathFollower._bisect
    monkeypatch.setattr(PathFollower, "_bisect", lambda self, lo, hi, unstable, lam=None: bisect(self, lo, hi, unstable))
    halved = bracket()
    assert guessed <= 2 < 14 <= halved


def _snap_structure():
    """A magnet on a spring, pushed by its grip toward a fixed magnet that attracts it, a stop in front;
    returns (atoms, grip, 1D energy(x, u), x_far(u), limit displacement u_lim, C, k)."""
    from scipy.optimize import brentq, minimize_scalar
    m = 0.01  # A m^2, both along +x (head to tail attract)
    k = 2.0  # N/mm
    # atoms: fixed magnet body (0-4), moving magnet body (5-9), grip atom 10
    sq = np.array([[0.5, 0.0], [0.0, 0.5], [-0.5, 0.0], [0.0, -0.5], [0.0, 0.0]])
    x0, g0 = 3.0, 8.0
    pos = np.vstack([sq, sq + [x0, 0.0], [[g0, 0.0]]])
    dip = np.zeros((11, 3))
    dip[4, 0] = dip[9, 0] = m
    body = np.array([0] * 5 + [1] * 5 + [-1])
    bonds = np.array([[9, 10]])
    r0 = g0 - x0
    model = Model(positions=pos, masses=np.full(11, 1e-3), body=body, bonds=bonds, bond_k=np.array([k]),
                  bond_r0=np.array([r0]), dipole=dip, body_names=["fixed", "moving"],
                  body_dof={"fixed": "fixed", "moving": "x"})
    atoms = model.to_atoms()
    wall = HarmonicWall((1.2, 0.0), (1.0, 0.0), 50.0, atoms=[5, 6, 7, 8])  # keeps it from the fixed one
    atoms.calc = MagnetoMechanical(model, terms=("springs", "dipoles", wall))
    grip = Grip([10], name="pull").attach(atoms)

    C = 2 * 1e5 * m * m  # head-to-tail: U = -2 mu0/4pi m^2 / x^3

    def energy(x, u):  # the moving magnet's centre at x, the grip moved by u; wall on the nodes at x - 0.5
        s = x - 0.5 - 1.2
        return k * ((g0 + u - x) - r0) ** 2 - C / x**3 + (50.0 * s * s if s < 0 else 0.0)

    def x_of(u):  # the far branch: beyond the inflection of the attraction
        return minimize_scalar(lambda x: energy(x, u), bounds=((6 * C / k) ** 0.2, 4.0), method="bounded").x

    # the far branch exists while dE/dx has a local minimum above 0 -> limit point where it touches 0
    def dE(x, u):
        return 2 * k * (x - g0 - u + r0) + 3 * C / x**4

    def crit(u):  # min over x in the attraction zone of dE/dx
        return minimize_scalar(lambda x: dE(x, u), bounds=(1.75, 4.0), method="bounded").fun

    u_lim = brentq(crit, -2.5, 0.0)
    return atoms, grip, energy, x_of, u_lim, C, k


def test_snap_is_recorded_with_its_energy_release():
    """A magnet on a spring, pushed by its grip toward a fixed magnet that attracts it (displacement
    control): past the limit point the far equilibrium vanishes and the magnet snaps onto the stop.
    The limit point from an independent 1D energy, the release from the two branches' energies."""
    from scipy.optimize import minimize_scalar
    atoms, grip, energy, x_of, u_lim, C, k = _snap_structure()
    u_lim_snap = u_lim
    us = np.linspace(0.0, u_lim - 0.3, 13)[1:]
    p = DisplacementLoading(atoms, grip, us, direction=(1.0, 0.0), solver="exact", fmax=1e-10,
                            bracket_tol=1e-3)
    p.run()
    snaps = [e for e in p.follower.events if e["kind"] == "snap"]
    assert len(snaps) == 1, p.follower.events
    ev = snaps[0]
    assert min(ev["bracket"]) - 2e-3 <= u_lim_snap <= max(ev["bracket"]) + 2e-3
    u_hi = ev["bracket"][1]
    x_far = x_of(ev["bracket"][0])
    x_near = minimize_scalar(lambda x: energy(x, u_hi), bounds=(1.0, 2.0), method="bounded").x
    release = energy(x_far, u_hi) - energy(x_near, u_hi)
    assert ev["energy_release_mJ"] == pytest.approx(release, rel=0.05)


def test_arclength_traces_the_fold_a_snap_cuts_across():
    """Pseudo-arclength continuation follows the same structure's path through its limit point: the load
    turns at u_lim (independent 1D energy; located by step halving where stability changes) and the
    branch beyond, which the snap cuts across, is traced as unstable."""
    from magase.protocols.continuation import trace_path
    atoms, grip, energy, x_of, u_lim, C, k = _snap_structure()
    p = DisplacementLoading(atoms, grip, [0.0], direction=(1.0, 0.0))
    pts = trace_path(p, 0.0, -0.6, ds=0.02, fmax=1e-10, max_points=40)
    loads = np.array([q["load"] for q in pts])
    stable = np.array([q["stable"] for q in pts])
    assert (~stable).any(), "no unstable branch traced"
    turn = int(np.argmax(~stable))  # the first unstable point: the fold, located to fold_ds
    assert loads[turn - 1] == pytest.approx(u_lim, abs=1e-4) and loads[turn] == pytest.approx(u_lim, abs=1e-4)
    assert stable[:turn].all() and not stable[turn:].any()
    assert loads[turn + 5] > loads[turn] + 1e-3  # the unstable branch turns back: the S the snap cuts
    lam = np.array([q["lambda_min_N_per_mm"] for q in pts])
    assert (np.diff(lam[:turn]) < 0).all()  # the far branch softens monotonically toward the fold
    assert all(q["steps"] <= 8 for q in pts)


def test_magnets_meeting_without_contact_is_a_divergence():
    """Two free magnets attracting head to tail with nothing between them: they pass into each other.
    That is a divergence (a missing contact), never a budget or a minimum."""
    sq = np.array([[0.5, 0.0], [0.0, 0.5], [-0.5, 0.0], [0.0, -0.5], [0.0, 0.0]])
    pos = np.vstack([sq, sq + [3.0, 0.0]])
    dip = np.zeros((10, 3))
    dip[4, 0] = dip[9, 0] = 0.01
    model = Model(positions=pos, masses=np.full(10, 1e-3), body=np.array([0] * 5 + [1] * 5),
                  bonds=np.zeros((0, 2), int), bond_k=np.zeros(0), bond_r0=np.zeros(0), dipole=dip,
                  body_names=["a", "b"], body_dof={"a": "fixed", "b": "x"})
    for solver in ("exact", "lbfgs"):
        atoms = model.to_atoms()
        atoms.calc = MagnetoMechanical(model, terms=("dipoles",))
        r = relax(atoms, solver, fmax=1e-8, steps=300)
        assert r.status == "diverged" and not r.converged, (solver, r.message)
        assert "Contact" in r.message  # the advice names the missing term
        if solver == "exact":  # checked every step: caught as they meet (L-BFGS sees them fly apart after)
            assert "overlap" in r.message


def test_no_snap_from_a_load_that_does_not_touch_yet():
    """A wall lowered onto a clamped strip: the first increments do nothing (release exactly 0), then the
    wall presses smoothly. Zero releases are no baseline for a snap: no events (a false-snap regression)."""
    model, atoms, left, right = clamped_strip()
    top = model.positions[:, 1].max()
    wall = HarmonicWall((0.0, top + 0.5), (0.0, -1.0), 20.0, name="lid")
    atoms.calc = MagnetoMechanical(model, terms=("springs", wall))
    p = DisplacementLoading(atoms, "lid", np.linspace(0.1, 1.2, 12), direction=(0.0, -1.0), solver="exact",
                            fmax=1e-9)
    res = p.run()
    assert res.rows[0]["reaction_N"] == 0.0 and abs(res.rows[-1]["reaction_N"]) > 0  # untouched, then pressed
    assert p.follower.events == [], p.follower.events
