"""The closed-form point-dipole Hessian in body coordinates against finite differences of the forces."""
from __future__ import annotations

import numpy as np
import pytest

from magase.calculators import Dipoles
from magase.solvers.coordinates import Coordinates
from magase.solvers.hessian import HessianAssembler
from magase.solvers.magnet_hessian import closed_form_magnet_hessian


class _Differenced(Dipoles):
    """The same term offering no closed form: the assembler finite-differences it."""
    body_hessian_form = None


def _terms(dipoles):
    from magase.calculators import Contact, Springs
    return [Springs(), dipoles, Contact(100.0)]


def _chain(Q, cutoff, tilt_z=False, seed=0):
    from magase.scenes.chain_setup import chain_atoms, chain_model
    model = chain_model(Q, "published", 1, 1.0)
    ch = chain_atoms(model, _terms(Dipoles(cutoff)))
    co = Coordinates(ch.atoms)
    b = co.fix.bodies
    pos = co.positions().copy()
    rng = np.random.default_rng(seed)
    c, th = b.poses(pos)
    b.place(pos, c + rng.normal(0.0, 0.3, c.shape), th + rng.normal(0.0, 0.2, th.shape))  # off the mesh's symmetry
    ch.atoms.positions[:, :2] = pos
    if tilt_z:  # out-of-plane parts (turning leaves them alone; they enter m_i . m_j)
        mu = ch.atoms.arrays["dipole"]
        mu[co.magnets, 2] = 0.4 * np.linalg.norm(mu[co.magnets, :2], axis=1) * rng.choice([-1, 1], co.magnets.size)
    return ch, co, pos


@pytest.mark.parametrize("Q, cutoff, tilt_z", [(1.0, None, False), (0.5, None, True), (-0.5, 9.0, False)])
def test_closed_form_matches_differences(Q, cutoff, tilt_z):
    from magase.scenes.solve import make_calc
    ch, co, pos = _chain(Q, cutoff, tilt_z)
    closed = HessianAssembler(co, ch.atoms.calc)
    differenced = HessianAssembler(co, make_calc(ch.model, _terms(_Differenced(cutoff)), "numba"))
    assert closed_form_magnet_hessian(differenced, pos) is None
    Hc = closed.magnet_hessian(pos)
    Hd = differenced.magnet_hessian(pos)
    scale = np.abs(Hd).max()
    assert scale > 1e-3  # the magnets interact: the comparison means something
    assert np.abs(Hc - Hd).max() < 1e-6 * scale
    assert np.abs(Hc - Hc.T).max() == 0.0


def test_tapered_dipoles_keep_finite_differences():
    assert Dipoles(20.0, taper=4.0).body_hessian_form is None
    assert Dipoles(20.0).body_hessian_form == "point-dipole"
