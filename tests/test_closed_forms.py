"""Dipole-dipole and dipole-source results against closed forms, and the field's own identities."""
import numpy as np
import pytest

from magase.calculators.dipoles import dipole_energy_forces
from magase.calculators.fields import DipoleSource, dipole_field
from magase.units import MU0_4PI


def _pair(m1, m2, d):
    pos = np.array([[0.0, 0.0], [d, 0.0]])
    mu = np.array([m1, m2], float)
    f = np.zeros((2, 2))
    t = np.zeros(2)
    e = dipole_energy_forces(pos, mu, np.array([0, 1]), np.inf, f, t)
    return e, f, t


@pytest.mark.parametrize("m,d", [(0.5, 7.0), (0.0567, 12.0)])
def test_head_to_tail(m, d):
    e, f, t = _pair((m, 0, 0), (m, 0, 0), d)
    assert e == pytest.approx(-2 * MU0_4PI * m * m / d**3, rel=1e-13)
    # attraction: dU/dd = 6 c m^2 / d^4 pulls atom 0 toward +x
    assert f[0] == pytest.approx([6 * MU0_4PI * m * m / d**4, 0.0], rel=1e-13)
    assert f[1] == pytest.approx(-f[0], rel=1e-13)
    assert t == pytest.approx([0.0, 0.0], abs=1e-15)


@pytest.mark.parametrize("sign", [1, -1])
def test_side_by_side(sign):
    m, d = 0.3, 5.0
    e, f, t = _pair((0, m, 0), (0, sign * m, 0), d)
    assert e == pytest.approx(sign * MU0_4PI * m * m / d**3, rel=1e-13)
    # parallel side by side repel (atom 0 pushed to -x), antiparallel attract
    assert f[0] == pytest.approx([-sign * 3 * MU0_4PI * m * m / d**4, 0.0], rel=1e-13)
    assert t == pytest.approx([0.0, 0.0], abs=1e-15)


def test_perpendicular_torque():
    """m1 along x at the origin, m2 along y at (d, 0): B of m2 at m1 is -c m / d^3 y, t1 = m1 x B."""
    m, d = 0.2, 4.0
    e, f, t = _pair((m, 0, 0), (0, m, 0), d)
    assert e == pytest.approx(0.0, abs=1e-15)
    assert t[0] == pytest.approx(-MU0_4PI * m * m / d**3, rel=1e-13)
    # B of m1 at m2 is 2 c m / d^3 x, t2 = m2 x B = -2 c m^2 / d^3 z
    assert t[1] == pytest.approx(-2 * MU0_4PI * m * m / d**3, rel=1e-13)


def test_out_of_plane_pair_repels():
    m, d = 0.07, 10.0
    e, f, t = _pair((0, 0, m), (0, 0, m), d)
    assert e == pytest.approx(MU0_4PI * m * m / d**3, rel=1e-13)
    assert f[0, 0] == pytest.approx(-3 * MU0_4PI * m * m / d**4, rel=1e-13)


def _grid(rng, n=20, src=np.zeros(3)):
    p = rng.uniform(-10, 10, size=(n, 3))
    p[np.linalg.norm(p - src, axis=1) < 3] += 6.0
    return p


def test_source_field_is_divergence_and_curl_free_numerically():
    rng = np.random.default_rng(0)
    mom = np.array([0.1, -0.2, 0.292])
    pts = _grid(rng)
    h = 1e-4
    G = np.zeros((len(pts), 3, 3))
    for b in range(3):
        dp = np.zeros(3)
        dp[b] = h
        Bp, _ = dipole_field(pts + dp, np.zeros(3), mom)
        Bm, _ = dipole_field(pts - dp, np.zeros(3), mom)
        G[:, :, b] = (Bp - Bm) / (2 * h)
    B, Ga = dipole_field(pts, np.zeros(3), mom)
    scale = np.abs(G).max(axis=(1, 2))
    assert np.all(np.abs(np.trace(G, axis1=1, axis2=2)) <= 1e-6 * scale)
    assert np.all(np.abs(G - G.transpose(0, 2, 1)).max(axis=(1, 2)) <= 1e-6 * scale)
    assert np.allclose(Ga, G, rtol=1e-6, atol=1e-8 * scale.max())


def test_paper_eq8_radial_force_on_axial_magnet():
    """Paper eqs. 6-8: force on m z at (rho, 0, z) above a source mu z at the origin."""
    mu, m, z, rho = 0.292 * 2.5, 0.07, 15.0, 10.0
    src = DipoleSource((0, 0, -z), (0, 0, 0.292), current=2.5)
    B, G = src.evaluate(np.array([[rho, 0.0, 0.0]]))
    F = np.einsum("a,ab->b", np.array([0, 0, m]), G[0])
    r2 = rho**2 + z**2
    Frho = MU0_4PI * m * mu * 3 * rho * (rho**2 - 4 * z**2) / r2**3.5
    Fz = MU0_4PI * m * mu * 3 * z * (3 * rho**2 - 2 * z**2) / r2**3.5
    assert F[0] == pytest.approx(Frho, rel=1e-12)
    assert F[2] == pytest.approx(Fz, rel=1e-12)
    assert F[0] < 0  # the gradient pulls the magnet radially inward (at d = 15 mm)
    # Eq. 6 as printed has (3 z^2 - rho^2) in the z component; the dipole field
    # c (3 (mu.r) r / r^5 - mu / r^3) gives (2 z^2 - rho^2). Eq. 8 (the force)
    # follows from the correct field, and the field passes div = curl = 0 above.
    Bz = MU0_4PI * mu * (2 * z**2 - rho**2) / r2**2.5
    Brho = MU0_4PI * mu * 3 * rho * z / r2**2.5
    assert B[0, 2] == pytest.approx(Bz, rel=1e-12)
    assert B[0, 0] == pytest.approx(Brho, rel=1e-12)
