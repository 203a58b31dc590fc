"""An external field on finite magnets: the field integrated over each magnet's volume.

A point dipole feels the field and its gradient at its centre. A finite,
uniformly magnetized rigid magnet in an external field B (sources outside
it, e.g. S3's coil below a 15 mm tall stack) has the energy

    U = -M . int_V B dV,    F = int_V grad(M . B) dV,

and a torque about its centre that includes the lever arms of the force
density: the exact answer, not a model, up to the volume quadrature
(:func:`.shapes.volume_points`: Gauss-Legendre across, trapezoidal around a
cylinder; spectrally accurate for a field that is smooth inside the magnet).
With K nodes p_k (weights w_k, mm^3) in the magnet's frame, x_k = c +
R(beta) p_k (+ the plane's height) and element moments m_k = w_k R(beta) M:

    U = -sum_k m_k . B(x_k),  f = sum_k G(x_k)^T m_k,
    t_z = sum_k [(x_k - c) x G(x_k)^T m_k + m_k x B(x_k)]_z,

which is -dU/dbeta for the magnet turned about its centre with its shape, so
energy, forces and torques are consistent to round-off (tests). One node at
the centre with the whole volume is :class:`~magase.calculators.ExternalField`.
Shapes and frames are those of :class:`.FiniteMagnets` (the same binding: a
shape per magnet from ``shapes`` or its material).
"""
from __future__ import annotations

import numpy as np

from ..calculators.fields import ExternalField
from ..errors import ParameterError
from .shapes import volume_points
from .term import FiniteMagnets

#: volume quadrature of the field term (a smooth external field needs few nodes: tests measure it)
FIELD_NODES = {"n_phi": 12, "n_z": 8, "n_r": 3}


class FiniteField(ExternalField):
    """External field ``field`` on finite magnets (module docstring).

    shapes: as :class:`.FiniteMagnets` (one shape for all, a dict by body / part / site, or None for
    the materials' shapes). nodes: {n_phi, n_z, n_r} of the volume quadrature (FIELD_NODES).
    z: mm, height of the magnets' centres above the model's plane (z = 0); a magnet whose lower
    face is on the plane has z = h / 2.
    """

    lammps = False  # LAMMPS' efield knows no magnet volumes: this term stays in numba

    def __init__(self, field, shapes=None, nodes=None, z=0.0):
        super().__init__(field, z)
        self.shapes = shapes
        self.nodes = {**FIELD_NODES, **(nodes or {})}
        for k, v in self.nodes.items():
            if k not in FIELD_NODES or not (isinstance(v, (int, np.integer)) and v >= 1):
                raise ParameterError(f"finite field: nodes {k}={v!r}: expected positive integers "
                                     f"{', '.join(FIELD_NODES)}")
        self.geometry = None

    def bind(self, model):
        geo = FiniteMagnets("point", shapes=self.shapes)
        geo.bind(model)
        self._setup(geo)

    def setup(self, sites, shapes, rest_dipoles, labels=None):
        """Bind to magnet sites directly (as :meth:`.FiniteMagnets.setup`)."""
        geo = FiniteMagnets("point")
        geo.setup(sites, shapes, rest_dipoles, labels)
        self._setup(geo)

    def _setup(self, geo):
        for k, sh in enumerate(geo.shape_list):
            if sh is None:
                raise ParameterError(f"finite field: {geo.labels[k]} has no shape (give shapes= or the "
                                     "material's shape)")
            if sh.kind == "cuboid" and not geo.inplane[k]:
                raise ParameterError(f"finite field: {geo.labels[k]} is a cuboid with its moment along z: "
                                     "its in-plane orientation cannot follow the moment")
        self.geometry = geo
        pts, w, start = [], [], [0]
        for k, sh in enumerate(geo.shape_list):
            p, wk = volume_points(sh, **self.nodes)
            pts.append(p)
            w.append(wk * (1.0 / sh.volume))  # fractions of the magnet: element moment = m w_k / V
            start.append(start[-1] + len(p))
        self._p = np.concatenate(pts)
        self._w = np.concatenate(w)
        self._owner = np.repeat(np.arange(len(start) - 1), np.diff(start))
        # moments in the shape frame (A m^2): the rest moment, as M_frame V
        self._m_frame = np.array([geo.M_frame[k] * sh.volume for k, sh in enumerate(geo.shape_list)])

    def compute(self, state) -> float:
        geo = self.geometry
        if geo is None:
            raise ParameterError("finite field: the term is not bound to a model (MagnetoMechanical binds it)")
        sites = geo.sites
        if not len(sites):
            return 0.0
        beta, scale = geo._frames(np.ascontiguousarray(state.dipoles[sites]))
        c, s = np.cos(beta)[self._owner], np.sin(beta)[self._owner]
        p = self._p
        # node offsets from each centre in the world frame (z: the centres' height)
        off = np.column_stack([c * p[:, 0] - s * p[:, 1], s * p[:, 0] + c * p[:, 1], p[:, 2] + self.z])
        x = off.copy()
        x[:, :2] += state.positions[sites][self._owner]
        mf = self._m_frame[self._owner] * (self._w * scale[self._owner])[:, None]
        m = np.column_stack([c * mf[:, 0] - s * mf[:, 1], s * mf[:, 0] + c * mf[:, 1], mf[:, 2]])
        B, G = self.field.evaluate(x)
        n = len(sites)
        tz = m[:, 0] * B[:, 1] - m[:, 1] * B[:, 0]
        if G is not None:
            f = np.einsum("ka,kab->kb", m, G)
            tz = tz + off[:, 0] * f[:, 1] - off[:, 1] * f[:, 0]
            state.forces[sites] += np.column_stack([np.bincount(self._owner, f[:, 0], n),
                                                    np.bincount(self._owner, f[:, 1], n)])
        # a cylinder magnetized along its axis does not turn its frame (its energy does not depend on the
        # body's angle; the exact lever-arm torque vanishes by symmetry, the quadrature's would not)
        state.torques[sites] += np.where(geo.inplane, np.bincount(self._owner, tz, n), 0.0)
        return float(-(m * B).sum())

    def parameters(self):
        shapes = self.shapes
        if isinstance(shapes, dict):
            shapes = {str(k): v.spec() if hasattr(v, "spec") else v for k, v in shapes.items()}
        elif shapes is not None and hasattr(shapes, "spec"):
            shapes = shapes.spec()
        return {**super().parameters(), "shapes": shapes, "nodes": dict(self.nodes)}

    def describe(self):
        n = self.nodes
        return f"{self.name} (finite magnets: volume quadrature {n['n_r']} x {n['n_phi']} x {n['n_z']})"

    def __repr__(self):
        return f"FiniteField({type(self.field).__name__})"
