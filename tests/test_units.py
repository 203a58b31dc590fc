"""Conversions into the internal unit system (mm, g, ms; A m^2, mT)."""
import math

import pytest

from magase import units


def test_known_conversions():
    assert units.to_internal(784.855, "erg/G") == pytest.approx(0.784855, rel=1e-12)
    assert units.to_internal(800, "G") == pytest.approx(80.0, rel=1e-12)
    assert units.to_internal(1e9, "Ba") == pytest.approx(100.0, rel=1e-12)
    assert units.to_internal(1e8, "dyn/cm") == pytest.approx(100.0, rel=1e-12)  # N/mm
    assert units.to_internal(1.25, "g/cm^3") == pytest.approx(1.25e-3, rel=1e-12)
    assert units.to_internal(1e-7, "s") == pytest.approx(1e-4, rel=1e-12)  # ms
    assert units.to_internal(1.0, "J") == 1e3
    assert units.from_internal(100.0, "MPa") == 100.0


def test_consistent_mechanics():
    # F = m a: 1 g * 1 mm/ms^2 = 1e-3 kg * 1 m/s^2 = 1e-3 N ... * 1e3 (mm/ms^2 = 1e3 m/s^2)
    assert units.kg * units.m / units.s**2 == pytest.approx(units.N)
    assert units.N * units.mm == pytest.approx(units.mJ)
    assert units.N / units.mm**2 == pytest.approx(units.MPa)
    # m . B with A m^2 and mT is mJ
    assert units.A_m2 * units.T == pytest.approx(units.J)


def test_dipole_prefactor_matches_SI():
    # two 1 A m^2 dipoles 1 cm apart, head to tail: U = -2 mu0/4pi m^2 / r^3 = -2e-7/1e-6 J = -0.2 J
    U_SI = -2 * 1e-7 * 1.0 / 0.01**3
    U = -2 * units.MU0_4PI * 1.0 / (10.0**3)
    assert units.from_internal(U, "J") == pytest.approx(U_SI, rel=1e-12)


def test_magnet_helpers():
    # S2: box 3 x 2 x 1 mm^3, M = 945 kA/m -> 5.67e-3 A m^2
    assert units.moment_from_magnetization(945e3, 6.0) == pytest.approx(5.67e-3, rel=1e-12)
    assert units.magnetization_from_remanence(1.25) == pytest.approx(1.25 / (4e-7 * math.pi))
    assert units.spring_constant(100.0, 10.0) == pytest.approx(433.0127018922193)


def test_unknown_unit_is_named():
    with pytest.raises(ValueError, match="furlong"):
        units.to_internal(1.0, "furlong")
