"""The closed-form point-dipole Hessian in body coordinates against finite differences of the forces."""
from __future__ import annotations

import numpy as np
import pytest

from magase.calculators import Dipoles
from magase.magnets import FiniteMagnets
from magase.magnets.shapes import Cylinder
from magase.solvers.coordinates import Coordinates
from magase.solvers.hessian import HessianAssembler
from magase.solvers.magnet_hessian import closed_form_magnet_hessian


class _Differenced(Dipoles):
    """The same term offering no closed form: the assembler finite-differences it."""
    body_hessian_form = None


class _DifferencedFinite(FiniteMagnets):
    """Tabulated magnets offering no pairwise form: the assembler finite-differences all pairs."""
    body_hessian_form = None


def _terms(dipoles):
    from magase.calculators import Contact, Springs
    return [Springs(), dipoles, Contact(100.0)]


def _chain(Q, cutoff, tilt_z=False, seed=0, magnets=None):
    from magase.scenes.chain_setup import chain_atoms, chain_model
    model = chain_model(Q, "published", 1, 1.0)
    rng = np.random.default_rng(seed)
    if tilt_z:  # out-of-plane parts, in the model (a finite magnet's shape follows only moments turned
        # about z, so they are part of its rest moment; turning leaves them alone; they enter m_i . m_j)
        mag = np.flatnonzero(np.abs(model.dipole).sum(1) > 0)
        model.dipole[mag, 2] = 0.4 * np.linalg.norm(model.dipole[mag, :2], axis=1) * rng.choice([-1, 1], mag.size)
    ch = chain_atoms(model, _terms(Dipoles(cutoff) if magnets is None else magnets))
    co = Coordinates(ch.atoms)
    b = co.fix.bodies
    pos = co.positions().copy()
    c, th = b.poses(pos)
    b.place(pos, c + rng.normal(0.0, 0.3, c.shape), th + rng.normal(0.0, 0.2, th.shape))  # off the mesh's symmetry
    ch.atoms.positions[:, :2] = pos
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


def _tabulated(cls, cutoff, components):
    return cls("tabulated", shapes=Cylinder(3.1, 3.18), cutoff=cutoff, table={"components": components})


@pytest.mark.parametrize("Q, cutoff, components, tilt_z", [(1.0, None, (0, 1), False), (0.5, None, (0, 1, 2), True),
                                                           (-0.5, 9.0, (0, 1), False)])
def test_tabulated_pairwise_form_matches_differences(Q, cutoff, components, tilt_z):
    """The tabulated magnets' Hessian pair by pair (closed-form gradient, its d rows differenced per pair)
    against the generic differences of every body's generalized force over all pairs."""
    from magase.scenes.solve import make_calc
    ch, co, pos = _chain(Q, cutoff, tilt_z, magnets=_tabulated(FiniteMagnets, cutoff, components))
    pairwise = HessianAssembler(co, ch.atoms.calc)
    differenced = HessianAssembler(co, make_calc(ch.model, _terms(_tabulated(_DifferencedFinite, cutoff, components)),
                                                 "numba"))
    assert closed_form_magnet_hessian(differenced, pos) is None
    Hc = pairwise.magnet_hessian(pos)
    Hd = differenced.magnet_hessian(pos)
    scale = np.abs(Hd).max()
    assert scale > 1e-3
    assert np.abs(Hc - Hd).max() < 1e-6 * scale
    # the finite shapes matter at these distances: the point-dipole form would be off
    Hp = HessianAssembler(co, make_calc(ch.model, _terms(Dipoles(cutoff)), "numba")).magnet_hessian(pos)
    assert np.abs(Hp - Hd).max() > 1e-3 * scale


def test_only_all_tabulated_pairs_take_the_pairwise_form():
    assert _tabulated(FiniteMagnets, None, (0, 1)).body_hessian_form == "tabulated"
    assert FiniteMagnets("point", shapes=Cylinder(3.1, 3.0)).body_hessian_form is None
    assert FiniteMagnets("exact", shapes=Cylinder(3.1, 3.0)).body_hessian_form is None
