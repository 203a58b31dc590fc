"""The tabulated model: the exact pair energy of identical cylinders, tabulated once, splined.

Why three functions of one variable suffice. The energy of two uniformly
magnetized magnets is bilinear in their magnetizations, U = M_a . K(x) . M_b.
For two cylinders with parallel axes (z) centred in one plane, K depends only
on the centre distance r in the bearing frame (x along the line of centres):
the pair is symmetric under y -> -y and z -> -z, so K is diagonal, and a
cylinder's shape does not turn with its moment. So

    U = c m_a m_b / r^3 [-2 gx(r) ax bx + gy(r) ay by + gz(r) az bz]

with (ax, ay, az), (bx, by, bz) the unit moments in the bearing frame and
g = 1 for point dipoles. The table holds g - 1 as cubic splines in
s = (d / r)^2 (g - 1 ~ s far away: no quadrupole), s in [0, s_max], from exact
(q-B) energies at the nodes (``power=1``: in s = d / r instead, uniform in 1 / r,
for tall cylinders, h >> d, whose g varies on the scale r ~ h, a sliver of the
s = (d / r)^2 axis near 0); forces and torques are the spline's derivatives,
so they are conservative. Beyond the table's far end (s = 0) the pair is the
point dipole exactly; pairs closer than its near end (r < d / sqrt(s_max),
still outside contact) continue the last cubic.

``build_table`` reports the table's error against the exact model at the
midpoints between nodes: energy, and radial force (the spline's derivative
against the exact q-B force), the largest relative error of each.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from ..units import MU0_4PI


@dataclass(frozen=True)
class Table:
    dref: float  # mm, the length in s = (dref / r)^2 (the cylinder diameter)
    s_max: float
    coef: np.ndarray  # (3, 4, n)
    r_min: float  # mm, the table's nearest distance
    error: dict = field(default_factory=dict)
    power: int = 2  # s = (dref / r)^power


_CONFIGS = ((1.0, 0.0, 0.0, -2.0), (0.0, 1.0, 0.0, 1.0), (0.0, 0.0, 1.0, 1.0))  # unit moment, dipole factor


def _exact_ratio(shape, r, comp, exact_nodes):
    """(g, exact radial force on b, point-dipole radial force on b) for moments along component ``comp``."""
    from .pair import pair
    M = 1e6 * 1e-9  # any magnetization: g does not depend on it
    m = M * shape.volume
    u = np.array(_CONFIGS[comp][:3]) * m
    e, f, _ = pair(shape, shape, u, u, [r, 0.0], "exact", exact_nodes=exact_nodes)
    k = _CONFIGS[comp][3]
    e_dip = MU0_4PI * m * m * k / r ** 3
    return e / e_dip, f[1, 0], 3.0 * e_dip / r


def build_table(shape, nodes=40, r_min=1.01, components=(0, 1, 2), exact_nodes=None, power=2):
    """Table of ``shape`` (a Cylinder): ``nodes`` intervals in s = (d / r)^power on [0, (1 / r_min)^power],
    r_min in diameters, power 2 or 1 (module docstring).

    components: which of (along, across, out of plane) to tabulate from the exact model (the others stay
    point dipoles: use (0, 1) when every moment is in the plane, (2,) when every moment is along z).
    """
    from scipy.interpolate import CubicSpline
    from ..errors import ParameterError
    from .term import EXACT_NODES
    if power not in (1, 2):
        raise ParameterError(f"tabulated magnets: table power must be 1 or 2, got {power!r}")
    exact_nodes = {**EXACT_NODES, **(exact_nodes or {})}
    d = shape.d
    s_max = 1.0 / float(r_min) ** power
    s = np.linspace(0.0, s_max, int(nodes) + 1)
    coef = np.zeros((3, 4, int(nodes)))
    err = {}
    for c in components:
        g = np.ones_like(s)
        for k in range(1, len(s)):
            g[k] = _exact_ratio(shape, d / s[k] ** (1.0 / power), c, exact_nodes)[0]
        sp = CubicSpline(s, g - 1.0)
        coef[c] = sp.c
        # error at midpoints: energy ratio, and the radial force from the spline's derivative
        sm = 0.5 * (s[1:] + s[:-1])
        e_err, f_err = 0.0, 0.0
        for sk in sm[:: max(1, len(sm) // 8)].tolist() + [sm[-1]]:
            r = d / sk ** (1.0 / power)
            g_ex, f_ex, f_dip = _exact_ratio(shape, r, c, exact_nodes)
            g_tab = 1.0 + sp(sk)
            # U = U_dip g; F = -dU/dr = F_dip g - U_dip dg/ds ds/dr, ds/dr = -power s / r
            u_dip = f_dip * r / 3.0
            f_tab = f_dip * g_tab + u_dip * sp(sk, 1) * power * sk / r
            e_err = max(e_err, abs(g_tab / g_ex - 1.0))
            f_err = max(f_err, abs(f_tab / f_ex - 1.0))
        err[("along", "across", "out of plane")[c]] = {"energy": e_err, "force": f_err}
    return Table(dref=d, s_max=s_max, coef=np.ascontiguousarray(coef), r_min=float(r_min) * d, error=err,
                 power=int(power))


@functools.lru_cache(maxsize=16)
def _cached(spec, nodes, r_min, components, exact_key, power):
    from .shapes import as_shape
    return build_table(as_shape(dict(spec)), nodes, r_min, components, dict(exact_key), power)


def table_for(shape, nodes=40, r_min=1.01, components=(0, 1, 2), exact_nodes=None, power=2):
    """build_table, cached per process (tables take seconds: build them once)."""
    from .term import EXACT_NODES
    ex = {**EXACT_NODES, **(exact_nodes or {})}
    return _cached(tuple(sorted(shape.spec().items())), int(nodes), float(r_min), tuple(components),
                   tuple(sorted(ex.items())), power)
