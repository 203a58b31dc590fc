"""FiniteField (magase.magnets.external): an external field integrated over finite magnets."""
from __future__ import annotations

import numpy as np
import pytest

from magase.calculators import ExternalField
from magase.calculators.base import State
from magase.calculators.fields import DipoleSource, UniformField
from magase.errors import ParameterError
from magase.magnets import Cuboid, Cylinder
from magase.magnets.external import FiniteField
from magase.magnets.shapes import surface_charges

COIL = DipoleSource((0.7, -0.4, -15.0), (0.0, 0.0, 0.292), 2.5)  # S3's coil, a little off the axis
S3 = Cylinder(2.5, 15.0)


def _term(field, shapes, m0, **kw):
    t = FiniteField(field, **kw)
    t.setup(np.arange(len(m0)), shapes, np.asarray(m0, float))
    return t


def _eval(term, pos, mu):
    n = len(pos)
    st = State(positions=np.ascontiguousarray(pos, float), dipoles=np.ascontiguousarray(mu, float), velocities=None,
               forces=np.zeros((n, 2)), torques=np.zeros(n), magnets=np.arange(n))
    e = term.compute(st)
    return e, st.forces.copy(), st.torques.copy()


def _rotz(mu, k, a):
    out = mu.copy()
    c, s = np.cos(a), np.sin(a)
    out[k, :2] = [c * mu[k, 0] - s * mu[k, 1], s * mu[k, 0] + c * mu[k, 1]]
    return out


CASES = {  # shapes, rest moments (A m^2): S3's tall stacks along z; cylinders and cuboids magnetized in plane
    "z-stacks": ([S3, S3, S3], [[0, 0, 0.07]] * 3),
    "in-plane cylinders": ([Cylinder(3.1, 3.18), Cylinder(2.0, 6.0)], [[0.02, 0.01, 0.0], [-0.01, 0.015, 0.0]]),
    "cuboids": ([Cuboid(3.0, 2.0, 1.0), Cuboid(4.0, 1.5, 2.0)], [[0.006, 0.0, 0.0], [0.0, 0.004, 0.001]]),
}


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("z", [0.0, 7.5])
def test_forces_and_torques_are_minus_the_energy_gradient(case, z):
    shapes, m0 = CASES[case]
    term = _term(COIL, shapes, m0, z=z)
    rng = np.random.default_rng(7)
    pos = rng.uniform(-12, 12, (len(m0), 2))
    mu = np.array(m0, float)
    for k in range(len(mu)):  # turned from rest about z (the shapes turn with them)
        mu = _rotz(mu, k, rng.uniform(0, 2 * np.pi))
    e, f, t = _eval(term, pos, mu)
    h = 1e-5
    for k in range(len(pos)):
        for a in range(2):
            p1, p2 = pos.copy(), pos.copy()
            p1[k, a] += h
            p2[k, a] -= h
            fd = -(_eval(term, p1, mu)[0] - _eval(term, p2, mu)[0]) / (2 * h)
            assert f[k, a] == pytest.approx(fd, rel=1e-6, abs=1e-8 * np.abs(f).max())
        fd_t = -(_eval(term, pos, _rotz(mu, k, h))[0] - _eval(term, pos, _rotz(mu, k, -h))[0]) / (2 * h)
        assert t[k] == pytest.approx(fd_t, rel=1e-6, abs=1e-8 * np.abs(t).max())


def test_small_magnets_tend_to_the_centre_dipole_as_size_squared():
    """The volume average differs from the centre value by O((size / distance)^2)."""
    m0 = [[0.0, 0.0, 0.07], [0.03, 0.02, 0.0]]
    pos = np.array([[4.0, 3.0], [-6.0, 2.0]])
    point = _eval(ExternalField(COIL), pos, np.array(m0, float))
    errs = []
    for size in (1.0, 0.5):
        term = _term(COIL, [Cylinder(size, 2 * size)] * 2, m0, nodes={"n_phi": 16, "n_z": 8, "n_r": 4})
        fin = _eval(term, pos, np.array(m0, float))
        errs.append(max(abs(fin[0] / point[0] - 1), np.abs(fin[1] - point[1]).max() / np.abs(point[1]).max()))
    assert errs[0] < 0.02
    assert errs[0] / errs[1] == pytest.approx(4.0, rel=0.05)


def test_uniform_field_gives_torque_only_and_the_centre_dipoles_torque():
    m0 = [[0.02, 0.01, 0.0], [0.0, 0.0, 0.05]]
    B = UniformField((30.0, -20.0, 10.0))
    pos = np.array([[1.0, 2.0], [5.0, -3.0]])
    e, f, t = _eval(_term(B, [Cylinder(3.0, 4.0), S3], m0), pos, np.array(m0, float))
    e0, f0, t0 = _eval(ExternalField(B), pos, np.array(m0, float))
    assert not f.any()
    assert e == pytest.approx(e0, rel=1e-12)
    assert t == pytest.approx(t0, rel=1e-12, abs=1e-15)


def test_force_agrees_with_surface_charges_in_the_coil_field():
    """Independent check: F = sum over the surface charges sigma = M . n of q B (no field gradient)."""
    shape = S3
    m = np.array([0.0, 0.0, 0.07])
    c = np.array([6.0, 4.0])
    for z in (0.0, 7.5):
        _, f, _ = _eval(_term(COIL, [shape], [m], z=z), c[None], m[None])
        xq, q = surface_charges(shape, m / shape.volume, n_phi=64, n_z=8, n_r=24)
        B, _ = COIL.evaluate(xq + [c[0], c[1], z])
        ref = (q[:, None] * B).sum(0)[:2]
        assert f[0] == pytest.approx(ref, rel=1e-6)


def test_default_quadrature_is_converged_for_the_s3_stacks():
    """The default nodes against a fine quadrature, S3's magnets at the nearest a coil 15 mm below sees them."""
    m0 = [[0.0, 0.0, 0.07]] * 3
    pos = np.array([[10.0, 10.0], [10.0, 0.0], [3.0, -2.0]])
    fine = _eval(_term(COIL, [S3] * 3, m0, nodes={"n_phi": 32, "n_z": 32, "n_r": 8}), pos, np.array(m0, float))
    default = _eval(_term(COIL, [S3] * 3, m0), pos, np.array(m0, float))
    assert default[0] == pytest.approx(fine[0], rel=1e-6)
    assert np.abs(default[1] - fine[1]).max() < 1e-5 * np.abs(fine[1]).max()


def test_magnet_without_shape_is_named_and_bad_nodes_are_refused():
    with pytest.raises(ParameterError, match="magnet at atom 1 has no shape"):
        _term(COIL, [S3, None], [[0, 0, 0.07]] * 2)
    with pytest.raises(ParameterError, match="nodes n_z"):
        FiniteField(COIL, nodes={"n_z": 0})
    with pytest.raises(ParameterError, match="cuboid with its moment along z"):
        _term(COIL, [Cuboid(1, 2, 3)], [[0, 0, 0.01]])
