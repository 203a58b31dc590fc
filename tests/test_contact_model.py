"""Contacts a Newton step will close, put into its model (magase.solvers.contact_model)."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

from magase.jumps import expected
from magase.scenes.chain import build
from magase.solvers.contact_model import ClosingContacts, predicted_step
from magase.solvers import exact
from magase.solvers.exact import ExactNewton


def _chain():
    return build(1.0, "published", 2, 0.5, 24.0, None, "numba", magnets="point")


def _relax(predict):
    ch = _chain()
    nw = ExactNewton(ch.atoms, fmax=1e-5, predict_contacts=predict)
    with expected():  # the settle snaps the cells closed by design
        nw.run(500)
    return nw, ch


def test_prediction_reaches_the_same_minimum_in_fewer_steps(monkeypatch):
    """Two cells pulled shut by their magnets: 18 contact pairs close. Without the prediction a
    Newton step sees about one new pair at a time (57 steps); with it, 25. (Measured with the
    shift alone on indefinite steps: the contact's Gauss-Newton steps do most of it on their own,
    test_gauss_newton_steps_reach_the_same_minimum_in_fewer_steps.)"""
    monkeypatch.setattr(exact, "CONTACT_GAUSS_NEWTON", False)
    a, ca = _relax(True)
    b, cb = _relax(False)
    assert a.status == b.status == "minimum"
    assert a.predicted > 0 and b.predicted == 0
    assert a.nsteps < 0.6 * b.nsteps
    assert a.energy_now == pytest.approx(b.energy_now, abs=1e-6)
    assert ca.atoms.calc.results["contact_count"] == cb.atoms.calc.results["contact_count"] > 0
    assert np.abs(ca.atoms.positions - cb.atoms.positions).max() < 1e-4


def test_gauss_newton_steps_reach_the_same_minimum_in_fewer_steps(monkeypatch):
    """The same closing cells without the prediction: a step that overshoots into contact leaves
    H indefinite (a pressed pair's negative stiffness across its normal). The shift that fixes it
    on every coordinate took 57 steps; the contact's Gauss-Newton form on those steps, 21, to the
    same minimum, which the exact Hessian certifies."""
    b, cb = _relax(False)
    monkeypatch.setattr(exact, "CONTACT_GAUSS_NEWTON", False)
    a, ca = _relax(False)
    assert a.status == b.status == "minimum"
    assert b.gauss_newton_steps > 0 and a.gauss_newton_steps == 0
    assert b.nsteps < 0.6 * a.nsteps
    assert a.energy_now == pytest.approx(b.energy_now, abs=1e-6)
    assert np.abs(ca.atoms.positions - cb.atoms.positions).max() < 1e-4
    assert b.lam <= 1e-9 * float(np.abs(b.H.diagonal()).mean())  # certified on the exact H, unshifted


def test_woodbury_step_solves_the_augmented_model():
    """The predicted step equals a direct solve of (H + lam I + U K U^T) x = g - U K d0 with the
    pairs it reports, found from a state where the cells are closing."""
    ch = _chain()
    nw = ExactNewton(ch.atoms, fmax=1e-5, predict_contacts=False)
    contacts = ClosingContacts(ch.atoms.calc)
    co = nw.coords
    for _ in range(60):  # Newton steps until one would close pairs that do not touch yet
        with expected():
            nw.run(nw.nsteps + 1)  # the budget counts all steps so far
        pos = co.positions()
        g = nw.gradient(pos)
        H = nw.hess.reduced(pos)
        nw._prepare(H, float(np.abs(H.diagonal()).mean()), False, 1e-3)
        p0 = nw._direction(H, g)
        p, added = predicted_step(nw, H, g, pos, p0, contacts, rounds=1)
        if added:
            break
    assert added > 0
    new = contacts.closing(pos, co.move(pos, p0 * min(1.0, nw.max_step / co.fmax(p0)))[:, :2], set())
    assert len(new) == added
    U, k, d0 = contacts.model(co.tangent(pos), len(pos), new)
    # nw.H: the matrix the step was solved with (the Gauss-Newton form where H was indefinite)
    A = (nw.H + nw.lam * sp.identity(H.shape[0]) + U @ sp.diags(k) @ U.T).tocsc()
    x = spsolve(A, g - U @ (k * d0))
    assert np.allclose(p, -x, rtol=1e-7, atol=1e-10 * np.abs(x).max())
