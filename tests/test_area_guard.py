"""AreaGuard: a barrier on collapsing elastic triangles, zero wherever they keep half their area."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from magase.calculators import MagnetoMechanical
from magase.calculators.area_guard import AreaGuard
from magase.calculators.base import State
from magase.errors import ParameterError
from magase.solvers import relax
from magase.solvers.inversion import inverted_triangles
from protocol_models import clamped_strip


class _Two:
    """Two triangles of a unit square, one elastic body."""
    positions = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0]])
    triangles = np.array([[0, 1, 2], [1, 3, 2]])
    body = -np.ones(4, np.int64)


def _eval(term, p):
    st = State(positions=np.ascontiguousarray(p), dipoles=np.zeros((len(p), 3)), velocities=None,
               forces=np.zeros((len(p), 2)), torques=np.zeros(len(p)), magnets=np.zeros(0, np.int64))
    return term.compute(st), st.forces.copy(), st


@pytest.mark.parametrize("height", [0.45, 0.1, 0.01, -0.3])  # between c and the floor, below it, inside out
def test_forces_and_hessian_are_the_energys_derivatives(height):
    g = AreaGuard(2.0)
    g.bind(_Two)
    rng = np.random.default_rng(1)
    p = _Two.positions[:, :2].copy()
    p[2] = [0.3, height]
    p += rng.normal(0.0, 0.01, p.shape)
    e, f, st = _eval(g, p)
    assert e > 0 and g.active == 1
    h, fd, Hfd = 1e-6, np.zeros_like(p), np.zeros((8, 8))
    for a in range(4):
        for b in range(2):
            q = p.copy()
            q[a, b] += h
            ep, fp, _ = _eval(g, q)
            q[a, b] -= 2 * h
            em, fm, _ = _eval(g, q)
            fd[a, b] = -(ep - em) / (2 * h)
            Hfd[:, 2 * a + b] = -(fp - fm).ravel() / (2 * h)
    r, c, v = g.hessian(st)
    H = sp.coo_matrix((v, (r, c)), shape=(8, 8)).toarray()
    assert np.abs(f - fd).max() < 1e-7 * np.abs(f).max()
    assert np.abs(H - Hfd).max() < 1e-6 * np.abs(H).max()
    assert np.allclose(H, H.T)


def test_nothing_while_every_triangle_keeps_more_than_the_threshold():
    g = AreaGuard(2.0, threshold=0.5)
    g.bind(_Two)
    p = _Two.positions[:, :2].copy()
    p[2] = [0.3, 0.51]  # the first triangle at 51 % of its area, the second stretched
    e, f, st = _eval(g, p)
    assert e == 0.0 and not f.any() and g.active == 0
    assert len(g.hessian(st)[2]) == 0


def test_energy_grows_as_the_area_goes_to_zero_and_stays_finite_past_it():
    g = AreaGuard(2.0)
    g.bind(_Two)
    es = []
    for h in (0.4, 0.2, 0.05, 0.02, 0.0, -0.5):
        p = _Two.positions[:, :2].copy()
        p[2] = [0.3, h]
        es.append(_eval(g, p)[0])
    assert all(b > a for a, b in zip(es, es[1:])) and np.isfinite(es[-1])


@pytest.mark.filterwarnings("ignore::magase.errors.BranchJumpWarning")  # one 8 mm jump, on purpose
def test_one_big_jump_reaches_the_springs_true_minimum_with_the_guard():
    """The strip of test_inversion moved 8 mm across in one increment: springs alone stop in a
    spurious minimum with triangles inside out (3.30 mJ); with the guard the same relaxation
    reaches the smooth bend (0.21 mJ), and there the guard holds nothing, so that state is a
    minimum of the springs alone too."""
    model, atoms, _, right = clamped_strip(nx=41, ny=3)
    el = next(m for m in model.materials.values() if m.kind == "elastic")
    atoms.calc = MagnetoMechanical(model, terms=("springs",), extra_terms=[AreaGuard(el.E * el.thickness)])
    right.displacement = np.array([0.0, 8.0])
    r = relax(atoms, "exact", fmax=1e-6, steps=3000)
    assert r.converged, r.message
    assert inverted_triangles(model, atoms.positions).size == 0
    assert atoms.calc.results["area_guard_active"] == 0
    assert atoms.calc.results["term_energies"]["area guard"] == 0.0
    assert r.energy_mJ < 0.25


def test_bad_parameters_are_refused_by_name():
    for kw, word in ((dict(kappa=0.0), "kappa"), (dict(kappa=1.0, threshold=1.5), "threshold"),
                     (dict(kappa=1.0, threshold=0.5, floor=0.6), "floor")):
        with pytest.raises(ParameterError, match=word):
            AreaGuard(**kw)


def test_the_chain_option():
    from magase.scenes.chain import guard_choice
    assert guard_choice("auto", "exact", "numba") is True
    assert guard_choice("auto", "md", "numba") is False  # the decks' model in their dynamics
    assert guard_choice("auto", "exact", "lammps") is False
    assert guard_choice("no", "exact", "numba") is False
    with pytest.raises(ParameterError, match="area_guard"):
        guard_choice("yes", "exact", "lammps")


def test_the_chain_md_runs_the_guard_fused():
    """-o area_guard=yes with --solver md: the fused MD loop takes the chain with its guard (before, it
    refused the term and run_md fell back to the unfused driver); the fused guard's
    trajectory is ViscousVerlet's (tests/test_fused_md.py)."""
    from magase.scenes.chain import build
    from magase.solvers.fused import FusedViscousVerlet
    ch = build(1.0, "published", 1, 1.0, None, None, "numba", mass_scale=1e4, solid_pins=False, area_guard=True)
    md = FusedViscousVerlet(ch.atoms, timestep=0.05, friction=0.01)
    assert isinstance(md._plan[-1], AreaGuard)
