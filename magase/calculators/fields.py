"""External magnetic fields acting on the magnets.

A field is an object with ``evaluate(points) -> (B, G)`` for points (M, 3) in
mm: B (M, 3) in mT and G (M, 3, 3) with G[k, a, b] = dB_a / dx_b in mT/mm
(None for a uniform field). The :class:`ExternalField` term gives each magnet

    U = -m . B,    f_b = m_a dB_a/dx_b = grad(m . B),    t = m x B.

Fields: :class:`UniformField` (torque only), :class:`DipoleSource` (a coil
approximated by a point dipole, paper Sec. 3.3, moment per ampere times a
current), :class:`FieldSum`, and :class:`CallableField` for any user
function returning B and its gradient.
"""
from __future__ import annotations

import numba
import numpy as np

from ..errors import ParameterError
from ..units import MU0_4PI
from .base import State, Term, key_of


def _vec3(v, what):
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape == (2,):
        a = np.array([a[0], a[1], 0.0])
    if a.shape != (3,) or not np.isfinite(a).all():
        raise ParameterError(f"{what} must be a finite 2- or 3-vector, got {v!r}")
    return a


def finite_values(v, what, expected):
    """``v`` as a float array, or ParameterError naming ``what`` (name and unit), the first bad
    entry and ``expected`` (e.g. 'a finite angle')."""
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{what} = {v!r}: expected {expected}") from None
    bad = np.flatnonzero(~np.isfinite(a.reshape(-1)))
    if bad.size:
        where = f" value {int(bad[0])}" if a.ndim else ""
        raise ParameterError(f"{what}{where} = {a.reshape(-1)[bad[0]]}: expected {expected}")
    return a


class UniformField:
    """Spatially uniform field B (mT). ``UniformField.polar(80, 270)`` gives 80 mT at 270 deg."""

    def __init__(self, B):
        self.B = _vec3(B, "B (mT)")

    @classmethod
    def polar(cls, magnitude_mT, angle_deg):
        magnitude_mT = float(finite_values(magnitude_mT, "magnitude_mT (mT)", "a finite field magnitude"))
        a = np.deg2rad(float(finite_values(angle_deg, "angle_deg (deg)", "a finite angle")))
        return cls((magnitude_mT * np.cos(a), magnitude_mT * np.sin(a), 0.0))

    def evaluate(self, points):
        return np.broadcast_to(self.B, (len(points), 3)).copy(), None

    def parameters(self):
        return {"type": "UniformField", "B": self.B}

    def key(self):
        return ("uniform", tuple(self.B))


@numba.njit(cache=True)
def dipole_field(points, src, mom):
    """B (mT) and dB_a/dx_b (mT/mm) of a point dipole ``mom`` (A m^2) at ``src`` (mm)."""
    n = points.shape[0]
    B = np.zeros((n, 3))
    G = np.zeros((n, 3, 3))
    for k in range(n):
        r = points[k] - src
        r2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
        rn = np.sqrt(r2)
        u = r / rn
        mu = mom[0] * u[0] + mom[1] * u[1] + mom[2] * u[2]
        c3 = MU0_4PI / (r2 * rn)
        for a in range(3):
            B[k, a] = c3 * (3.0 * mu * u[a] - mom[a])
        # d/dx_b of c/r^3 [3 (m.u) u_a - m_a] = 3c/r^4 [m_b u_a + (m.u) d_ab + m_a u_b - 5 (m.u) u_a u_b]
        c4 = 3.0 * c3 / rn
        for a in range(3):
            for b in range(3):
                d = 1.0 if a == b else 0.0
                G[k, a, b] = c4 * (mom[b] * u[a] + mu * d + mom[a] * u[b] - 5.0 * mu * u[a] * u[b])
    return B, G


@numba.njit(cache=True)
def uniform_field_torques(mu, idx, B, torques):
    """A uniform field B (mT) on the moments mu[idx] (A m^2): adds the z-torques m x B (N mm);
    returns the energy -sum m . B (mJ)."""
    e = 0.0
    for a in range(idx.shape[0]):
        i = idx[a]
        torques[i] += mu[i, 0] * B[1] - mu[i, 1] * B[0]
        e -= mu[i, 0] * B[0] + mu[i, 1] * B[1] + mu[i, 2] * B[2]
    return e


class DipoleSource:
    """A point-dipole source, e.g. an electromagnet (paper Sec. 3.3).

    position: mm (3-vector; a source below the plane has z < 0);
    moment_per_ampere: A m^2 per A (the paper's coil: 0.292 along +z);
    current: A (ramp it in a protocol; the moment is moment_per_ampere * current).
    """

    def __init__(self, position, moment_per_ampere, current=1.0):
        self.position = _vec3(position, "source position (mm)")
        self.moment_per_ampere = _vec3(moment_per_ampere, "source moment per ampere (A m^2/A)")
        self.current = float(current)

    @property
    def moment(self):
        return self.moment_per_ampere * self.current

    def evaluate(self, points):
        pts = np.ascontiguousarray(points, dtype=float)
        d = np.linalg.norm(pts - self.position, axis=1)
        if (d == 0).any():
            raise ParameterError(f"magnet {int(np.flatnonzero(d == 0)[0])} sits on the dipole source "
                                 f"at {self.position.tolist()} mm, where its field is singular")
        return dipole_field(pts, self.position, self.moment)

    def parameters(self):
        return {"type": "DipoleSource", "position": self.position, "moment_per_ampere": self.moment_per_ampere,
                "current": self.current}

    def key(self):
        return ("dipole", tuple(self.position), tuple(self.moment))


class FieldSum:
    """Superposition of fields."""

    def __init__(self, *fields):
        if not fields:
            raise ParameterError("FieldSum needs at least one field")
        self.fields = list(fields)

    def evaluate(self, points):
        B = np.zeros((len(points), 3))
        G = None
        for f in self.fields:
            b, g = f.evaluate(points)
            B += b
            if g is not None:
                G = g.copy() if G is None else G + g
        return B, G

    def parameters(self):
        return {"type": "FieldSum", "fields": [field_parameters(f) for f in self.fields]}

    def key(self):
        return tuple(f.key() for f in self.fields)


class CallableField:
    """A user field: ``fn(points (M, 3) mm) -> (B (M, 3) mT, G (M, 3, 3) mT/mm or None)``.

    ``fn`` is known by its identity (cache key) and its qualified name
    (protocol fingerprints): a closure whose captured variables are mutated,
    or a function whose globals change, cannot be seen. ``version`` is part
    of both: bump it (or pass a new function) when ``fn`` changes behaviour,
    so results are recomputed and checkpoints are not resumed from.
    """

    def __init__(self, fn, version=0):
        if not callable(fn):
            raise ParameterError(f"CallableField needs a callable, got {type(fn).__name__}")
        self.fn = fn
        self.version = version

    def evaluate(self, points):
        out = self.fn(np.asarray(points, float))
        B, G = out if isinstance(out, tuple) else (out, None)
        B = np.asarray(B, float)
        if B.shape != (len(points), 3):
            raise ParameterError(f"user field returned B of shape {B.shape}, expected ({len(points)}, 3)")
        if G is not None:
            G = np.asarray(G, float)
            if G.shape != (len(points), 3, 3):
                raise ParameterError(f"user field returned a gradient of shape {G.shape}, "
                                     f"expected ({len(points)}, 3, 3)")
        return B, G

    def parameters(self):
        return {"type": "CallableField", "fn": self.fn, "version": self.version}

    def key(self):
        return ("callable", id(self.fn), self.version)


def field_parameters(field) -> dict:
    """``field.parameters()``; for a user field object without it, its ``key()`` or identity."""
    if hasattr(field, "parameters"):
        return field.parameters()
    if hasattr(field, "key"):
        return {"type": type(field).__name__, "key": field.key()}
    return {"type": type(field).__name__, "object": field}


class ExternalField(Term):
    """Energy, gradient force and torque of an external field on every magnet.

    The magnets lie in the plane z = ``z`` (mm); out-of-plane forces are dropped.
    """

    name = "field"

    def __init__(self, field, z=0.0):
        if not hasattr(field, "evaluate"):
            field = UniformField(field)
        self.field = field
        self.z = float(z)

    def compute(self, state: State) -> float:
        idx = state.magnets
        if len(idx) == 0:
            return 0.0
        if type(self.field) is UniformField:  # torque only: one compiled pass over the magnets
            return uniform_field_torques(state.dipoles, idx, np.asarray(self.field.B, dtype=float), state.torques)
        pts = np.empty((len(idx), 3))
        pts[:, :2] = state.positions[idx]
        pts[:, 2] = self.z
        B, G = self.field.evaluate(pts)
        m = state.dipoles[idx]
        if G is not None:
            f = np.einsum("ka,kab->kb", m, G)
            state.forces[idx] += f[:, :2]
        state.torques[idx] += m[:, 0] * B[:, 1] - m[:, 1] * B[:, 0]
        return float(-(m * B).sum())

    def parameters(self):
        return {"z": self.z, "field": field_parameters(self.field)}

    def state_key(self):  # compared on every evaluation: a uniform field's key in short
        if type(self.field) is UniformField:
            return ("uniform", key_of(self.z), key_of(self.field.B))
        return key_of(self.parameters())

    hessian_kind = "magnets"
    #: each magnet's energy depends on its own position and moment only (solvers.hessian)
    one_body = True

    def __repr__(self):
        return f"ExternalField({type(self.field).__name__})"
