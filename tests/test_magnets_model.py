"""Finite magnets inside a model: shapes from the materials (and through save/load), the calculator's
body forces as the energy's gradient for rigid motions of the magnets, parity with Dipoles."""
import dataclasses

import numpy as np
import pytest

from magase.calculators import Dipoles, MagnetoMechanical
from magase.deform import bend
from magase.errors import ParameterError
from magase.magnets import FiniteMagnets
from magase.model import Model
from magase.structures import beam_with_magnets

NODES = {"exact_nodes": {"n_phi": 32, "n_z": 6, "n_r": 6}}


@pytest.fixture(scope="module")
def model():
    m = beam_with_magnets(E=100.0, lc=6.0, lc_beam=0.8)
    for k, shape in (("M1", {"kind": "cuboid", "a": 8.0, "b": 5.0, "h": 10.0}),
                     ("M2", {"kind": "cylinder", "d": 10.0, "h": 10.0})):
        m.materials[k] = dataclasses.replace(m.materials[k], shape=shape)
    return m


def _atoms(model, terms, angle=170.0):
    a = model.to_atoms()
    a.set_positions(bend(model, angle), apply_constraint=False)
    a.calc = MagnetoMechanical(model, terms=terms)
    return a


def _rigid(a, body, dxy, dth):
    """Positions with body ``body`` moved rigidly: turned by dth about its centroid, shifted by dxy (mm)."""
    p = a.positions.copy()
    idx = np.flatnonzero(a.arrays["body"] == body)
    c = p[idx, :2].mean(0)
    r = p[idx, :2] - c
    cs, sn = np.cos(dth), np.sin(dth)
    p[idx, 0] = c[0] + cs * r[:, 0] - sn * r[:, 1] + dxy[0]
    p[idx, 1] = c[1] + sn * r[:, 0] + cs * r[:, 1] + dxy[1]
    return p


@pytest.mark.parametrize("kind", ["exact", "distributed", "tabulated-free"])
def test_calculator_forces_are_the_gradient_for_rigid_motions_of_the_magnets(model, kind):
    if kind == "tabulated-free":  # identical cylinders needed: override the cuboid by shapes=
        term = FiniteMagnets("tabulated", shapes={"left": {"kind": "cylinder", "d": 10.0, "h": 10.0},
                                                  "right": {"kind": "cylinder", "d": 10.0, "h": 10.0}},
                             table={"nodes": 8, "components": (0, 1)}, **NODES)
    else:
        term = FiniteMagnets(kind, mesh_size=3.0, layers=2, **NODES)
    a = _atoms(model, [term])
    F = a.get_forces()
    x0 = a.positions.copy()
    h = 1e-5
    for body, dxy, dth in ((0, (1.0, 0.3), 0.0), (1, (0.0, 0.0), 1.0), (0, (0.2, -0.5), 0.7)):
        d = (_rigid(a, body, np.array(dxy) * h, dth * h) - x0) / h
        ep = a.calc.get_potential_energy(_moved(a, x0 + h * d))
        em = a.calc.get_potential_energy(_moved(a, x0 - h * d))
        a.set_positions(x0, apply_constraint=False)
        fd = -(ep - em) / (2 * h)
        assert fd == pytest.approx(float((F * d).sum()), rel=1e-5, abs=1e-9)


def _moved(a, pos):
    a.set_positions(pos, apply_constraint=False)
    return a


def test_shapes_from_materials_survive_save_and_load(model, tmp_path):
    model.save(tmp_path / "m.npz")
    back = Model.load(tmp_path / "m.npz")
    assert back.materials["M1"].shape == {"kind": "cuboid", "a": 8.0, "b": 5.0, "h": 10.0}
    e1 = _atoms(model, [FiniteMagnets("exact", **NODES)]).get_potential_energy()
    e2 = _atoms(back, [FiniteMagnets("exact", **NODES)]).get_potential_energy()
    assert e1 == e2


def test_point_model_in_a_calculator_equals_dipoles(model):
    a = _atoms(model, [FiniteMagnets("point", name="dipoles")])
    b = _atoms(model, [Dipoles()])
    assert a.get_potential_energy() == pytest.approx(b.get_potential_energy(), rel=1e-13)
    np.testing.assert_allclose(a.get_forces(), b.get_forces(), rtol=1e-11, atol=1e-13)


def test_magnet_without_shape_is_named_at_bind():
    m = beam_with_magnets(E=100.0, lc=6.0, lc_beam=0.8)
    with pytest.raises(ParameterError, match=r"needs the shape of magnet at atom \d+ \(body 'left'\)"):
        MagnetoMechanical(m, terms=[FiniteMagnets("charges")])
