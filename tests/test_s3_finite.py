"""S3 with finite magnets: cell-buckling's magnet terms, the stacks' tabulated table, the coil inside a magnet."""
from __future__ import annotations

import numpy as np
import pytest

from magase.calculators import Dipoles, ExternalField, MagnetoMechanical
from magase.calculators.fields import DipoleSource
from magase.calculators.stacks import StackedField
from magase.errors import ParameterError
from magase.magnets import FiniteMagnets, evaluate, pair, pair_term
from magase.magnets.external import FiniteField
from magase.scenes import cell
from magase.structures import cellular_solid

COIL = DipoleSource((0.0, 0.0, cell.SOURCE_Z_MM), (0.0, 0.0, cell.MOMENT_PER_A), 1.0)
M_Z = np.array([0.0, 0.0, 0.07])  # A m^2, the stack of five


def test_magnet_terms_by_model():
    assert [type(t) for t in cell.magnet_terms(COIL, 1, "mid", True, "point")] == [ExternalField, Dipoles]
    terms = cell.magnet_terms(COIL, 1, "bottom", True, "tabulated")
    assert [type(t) for t in terms] == [FiniteField, FiniteMagnets]
    assert terms[0].z == pytest.approx(7.5)  # the stacks' lower face on the plane: centres 7.5 mm above it
    assert terms[1].model == "tabulated" and terms[1].name == "dipoles"
    assert [type(t) for t in cell.magnet_terms(COIL, 1, "mid", False, "exact")] == [FiniteField]
    with pytest.raises(ParameterError, match="magnets=exact with stack=5"):
        cell.magnet_terms(COIL, 5, "mid", False, "exact")
    with pytest.raises(ParameterError, match="magnets: expected one of"):
        cell.magnet_terms(COIL, 1, "mid", False, "dipole")


def test_finite_field_on_the_cell_is_the_fine_stack_limit_not_the_centre_dipole():
    """On the S3 model at 1 A: the field over each 15 mm magnet differs from the centre dipole's by
    more than 10 % on the magnets (the coil sees their near ends), and a stack of many thin slices
    along the axis converges to it (the cross-section matters little 10 mm from the axis)."""
    model = cellular_solid(lc=1.0)
    coil = DipoleSource((*cell.structure_centre(model), cell.SOURCE_Z_MM), (0.0, 0.0, cell.MOMENT_PER_A), 1.0)

    def body_forces(terms):
        a = model.to_atoms()
        a.calc = MagnetoMechanical(model, terms=terms)
        f = a.get_forces()
        return np.array([f[model.body == b].sum(0)[:2] for b in sorted(set(model.body[model.magnets]))])

    point = body_forces(cell.magnet_terms(coil, 1, "mid", False, "point"))
    finite = body_forces(cell.magnet_terms(coil, 1, "mid", False, "exact"))
    fine_stack = body_forces([StackedField(coil, np.linspace(-7.5, 7.5, 61)[:-1] + 0.125)])
    outer = np.linalg.norm(point, axis=1) > 1e-6  # the held centre magnet sits on the axis: no force
    change = np.linalg.norm(finite - point, axis=1)[outer] / np.linalg.norm(point, axis=1)[outer]
    assert change.min() > 0.1
    assert np.abs(fine_stack - finite).max() < 0.01 * np.abs(finite).max()


def test_stacks_table_is_within_1e3_of_exact():
    """The tabulated model of S3's tall stacks (moments along z, s = d / r): energy and force against the
    exact model from 1.2 d to far away (a coarse 24-interval table, the scene's has 40)."""
    sh = cell.magnet_shape()
    term = pair_term(sh, sh, M_Z, M_Z, "tabulated", table={**cell.TABLE, "nodes": 24})
    for r in (3.0, 5.0, 10.0, 14.14, 30.0):
        e, f, t = evaluate(term, [[0.0, 0.0], [r, 0.0]], [M_Z, M_Z])
        ex = pair(sh, sh, M_Z, M_Z, [r, 0.0], "exact")
        assert e == pytest.approx(ex[0], rel=1e-4)
        assert f[1, 0] == pytest.approx(ex[1][1, 0], rel=1e-3)
        assert not t.any()  # moments along z: no torque


def test_stacks_table_forces_are_its_energy_gradient():
    sh = cell.magnet_shape()
    term = pair_term(sh, sh, M_Z, M_Z, "tabulated", table={**cell.TABLE, "nodes": 8})
    c = np.array([[0.3, -0.2], [6.1, 4.4]])
    e, f, _ = evaluate(term, c, [M_Z, M_Z])
    h = 1e-6
    for a in range(2):
        c1, c2 = c.copy(), c.copy()
        c1[1, a] += h
        c2[1, a] -= h
        fd = -(evaluate(term, c1, [M_Z, M_Z])[0] - evaluate(term, c2, [M_Z, M_Z])[0]) / (2 * h)
        assert f[1, a] == pytest.approx(fd, rel=1e-6)
    assert f.sum(0) == pytest.approx([0.0, 0.0], abs=1e-12)


def test_coil_inside_a_magnet_is_named():
    model = cellular_solid(lc=1.0)
    c = cell.structure_centre(model)
    with pytest.raises(ParameterError, match="inside magnet 'Magnetic#5'"):
        cell.check_source_outside(model, (*c, -5.0), cell.MAGNET_DIAMETER_MM / 2, (-7.5, 7.5))
    cell.check_source_outside(model, (*c, -5.0), cell.MAGNET_DIAMETER_MM / 2, (0.0, 15.0))  # below the stacks


def test_scene_takes_a_magnet_model_and_refuses_it_with_stacks():
    from magase.scenes import SCENES
    assert SCENES["cell-buckling"].values(quick=True, magnets="tabulated")["magnets"] == "tabulated"
    assert SCENES["cell-buckling"].values(quick=True)["magnets"] == "tabulated"  # the chosen model
    assert SCENES["cell-buckling"].values(quick=True, model="paper")["magnets"] == "point"  # the paper's
    with pytest.raises(ParameterError, match="stack > 1 both model the magnets' thickness"):
        SCENES["cell-buckling"].values(quick=True, magnets="exact", stack=5)


def test_table_power_is_checked():
    from magase.magnets.tabulated import build_table
    with pytest.raises(ParameterError, match="table power must be 1 or 2, got 3"):
        build_table(cell.magnet_shape(), nodes=4, components=(2,), power=3)
