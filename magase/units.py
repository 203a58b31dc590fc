"""The internal unit system of magase, and every conversion into it.

magase works in a consistent mechanical system built on **mm, g, ms**:

==================  ==============  ====================================
quantity            internal unit   note
==================  ==============  ====================================
length              mm
mass                g
time                ms              an ASE ``timestep`` is in ms
force               N               g mm / ms^2 = 1 N
energy              mJ              N mm
stress, modulus     MPa             N / mm^2
spring constant     N/mm            U = k (r - r0)^2  (no factor 1/2)
density             g/mm^3          1 g/cm^3 = 1e-3 g/mm^3
torque              N mm = mJ
magnetic moment     A m^2           SI, as magnets are specified
magnetic field B    mT              then m . B is in mJ
==================  ==============  ====================================

With moments in A m^2, fields in mT and lengths in mm, the dipole
prefactor mu0 / (4 pi) becomes :data:`MU0_4PI` = 1e5 (mT mm^3 per A m^2,
or mJ mm^3 per (A m^2)^2).

Every conversion lives here: ``to_internal`` / ``from_internal`` and the named
constants below. Inputs from the paper (cgs) go through them.
"""
from __future__ import annotations

import math

import numpy as np

# ---- base quantities, expressed in internal units -------------------------
mm = 1.0
g = 1.0
ms = 1.0
N = 1.0
mJ = 1.0
MPa = 1.0
mT = 1.0
A_m2 = 1.0

# SI
m = 1e3 * mm
cm = 10.0 * mm
um = 1e-3 * mm
kg = 1e3 * g
s = 1e3 * ms
us = 1e-3 * ms
J = 1e3 * mJ
Pa = 1e-6 * MPa
kPa = 1e-3 * MPa
GPa = 1e3 * MPa
T = 1e3 * mT
A = 1.0  # ampere (moment per current: A m^2 / A = m^2)

# cgs (Gaussian / emu)
dyn = 1e-5 * N
erg = 1e-7 * J
Ba = 0.1 * Pa  # barye = dyn / cm^2
G = 1e-4 * T  # gauss
emu = 1e-3 * A_m2  # erg / G
erg_per_G = emu

# mu0 / (4 pi) in internal units: B[mT] = MU0_4PI * m[A m^2] / r[mm]^3
# SI: B[T] = 1e-7 mom[A m^2] / r[m]^3; with r = 1e-3 r[mm] and 1 T = 1e3 mT:
# B[mT] = 1e3 * 1e-7 / 1e-9 * mom / r[mm]^3.
MU0_4PI = 1e5  # = 1e3 * 1e-7 / 1e-9
MU0 = 4.0 * math.pi * MU0_4PI

# named units for the converters (unit name -> factor into internal units)
_UNITS = {
    "mm": mm, "m": m, "cm": cm, "um": um,
    "g": g, "kg": kg,
    "ms": ms, "s": s, "us": us,
    "N": N, "dyn": dyn,
    "mJ": mJ, "J": J, "erg": erg,
    "MPa": MPa, "Pa": Pa, "kPa": kPa, "GPa": GPa, "Ba": Ba,
    "mT": mT, "T": T, "G": G,
    "A m^2": A_m2, "A*m^2": A_m2, "Am2": A_m2, "erg/G": erg_per_G, "emu": emu,
    "g/cm^3": g / cm**3, "g/mm^3": g / mm**3, "kg/m^3": kg / m**3,
    "N/mm": N / mm, "dyn/cm": dyn / cm, "N/m": N / m,
    "A/m": A / m,  # magnetization; M [A/m] * V [m^3] -> A m^2 (see moment_from_magnetization)
}


#: the units of each kind of quantity (for messages that list only what fits)
QUANTITIES = {
    "length": ("mm", "cm", "m", "um"),
    "mass": ("g", "kg"),
    "time": ("ms", "s", "us"),
    "force": ("N", "dyn"),
    "energy": ("mJ", "J", "erg"),
    "stress": ("MPa", "Pa", "kPa", "GPa", "Ba"),
    "field": ("mT", "T", "G"),
    "moment": ("A m^2", "A*m^2", "Am2", "erg/G", "emu"),
    "density": ("g/cm^3", "g/mm^3", "kg/m^3"),
    "stiffness": ("N/mm", "dyn/cm", "N/m"),
    "magnetization": ("A/m",),
}


def factor(unit: str, quantity: str | None = None) -> float:
    """Factor that turns a value in ``unit`` into internal units.

    quantity: "length", "field", ... (keys of :data:`QUANTITIES`): ``unit`` must be one of
    that quantity's units. Raises :class:`magase.errors.ParameterError` (a ValueError) naming
    the accepted units.
    """
    from .errors import ParameterError
    allowed = QUANTITIES[quantity] if quantity is not None else tuple(_UNITS)
    if unit not in allowed or unit not in _UNITS:
        what = f"{quantity} unit" if quantity else "unit"
        raise ParameterError(f"unknown {what} {unit!r}; expected one of {', '.join(allowed)}")
    return _UNITS[unit]


def to_internal(value, unit: str):
    """Convert ``value`` given in ``unit`` to internal units (mm, g, ms, mT, A m^2)."""
    return np.asarray(value, dtype=float) * factor(unit) if np.ndim(value) else float(value) * factor(unit)


def from_internal(value, unit: str):
    """Convert an internal ``value`` to ``unit``."""
    return np.asarray(value, dtype=float) / factor(unit) if np.ndim(value) else float(value) / factor(unit)


def moment_from_magnetization(M_A_per_m: float, volume_mm3: float) -> float:
    """Magnetic moment (A m^2) of a uniformly magnetized body.

    M_A_per_m: magnetization in A/m; volume_mm3: volume in mm^3.
    """
    return float(M_A_per_m) * float(volume_mm3) * 1e-9


def magnetization_from_remanence(Br_T: float) -> float:
    """Magnetization M = Br / mu0 in A/m, from the remanence Br in tesla."""
    return float(Br_T) / (4e-7 * math.pi)


def spring_constant(E_MPa: float, thickness_mm: float) -> float:
    """Bond constant of a regular triangular lattice, sqrt(3)/4 * E * h (N/mm)."""
    return math.sqrt(3.0) / 4.0 * E_MPa * thickness_mm
