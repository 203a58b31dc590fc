"""FiniteMagnets: magnet-magnet interaction with each magnet's shape, by one of five models.

Models (``model=``, or per pair through ``pair_models``):

``point``
    one dipole at the centre (the paper's model; the same numbers as
    :class:`magase.calculators.Dipoles`);
``distributed``
    the cross-section triangulated, each triangular prism carrying m a / A at
    its centroid, optionally ``layers`` through the thickness (paper Sec. 4.2);
``charges``
    surface magnetic charges sigma = M . n on both magnets, Coulomb between
    them (the paper's q-q); quadrature nodes set by ``charge_nodes``;
``exact``
    charges on one magnet in magpylib's exact field of the other (q-B),
    energy -M . int B dV over the second magnet (paper eq. A.3); quadrature by
    ``exact_nodes``. Exact up to quadrature, which converges spectrally away
    from contact (tests/test_magnets_exact.py: the converged reference);
``tabulated``
    identical cylinders: the exact pair energy, which is bilinear in the two
    moments and for coaxial cylinders needs only three functions of the
    distance (along the bearing, across it, out of plane), tabulated once as
    ratios to the point-dipole energy and splined; forces and torques are the
    spline's derivatives (:mod:`.tabulated`).

Each magnet's shape (:class:`~.shapes.Cylinder` or :class:`~.shapes.Cuboid`)
comes from ``shapes`` (one shape for every magnet, or a dict keyed by body
name, part name or magnet-site atom index) or from its material's ``shape``
(:class:`magase.model.Magnet`). The shape turns with its rigid body: a
magnet's frame angle follows its moment's in-plane angle (a cuboid's sides
lie along the body's axes as at rest). The torque reported on a magnet is
-dU/dtheta for the whole magnet turned about its centre (moment and shape),
so the calculator's body forces are the exact gradient.

Finite models are undefined where two magnets overlap: that raises
:class:`OverlappingMagnetsError` naming the pair; a finite model asked of a
magnet without a shape raises a ParameterError naming the magnet.
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import CoincidentMagnetsError, ParameterError
from ..calculators.base import State, Term
from ..calculators.dipoles import dipole_energy_forces_checked
from . import kernels
from .fields import field_in_frame
from .shapes import as_shape, distributed_dipoles, overlap, surface_charges, volume_points

MODELS = ("point", "distributed", "charges", "exact", "tabulated")
#: quadrature of the exact model (mantle / caps of a cylinder; n_z x n_z per cuboid face)
EXACT_NODES = {"n_phi": 96, "n_z": 12, "n_r": 12}
#: quadrature of the q-q model (both magnets carry charges)
CHARGE_NODES = {"n_phi": 48, "n_z": 6, "n_r": 6}


class OverlappingMagnetsError(CoincidentMagnetsError):
    """Two finite magnets overlap or touch, where the finite models are undefined (names the pair)."""


class FiniteMagnets(Term):
    """Magnet-magnet energy, forces and torques with finite magnet shapes (module docstring).

    model: one of MODELS, for every pair. pair_models: {(magnet a, magnet b): model} overrides
    (magnets named by body name or site atom index). shapes: a shape for every magnet, a dict
    {body name | part name | site atom: shape}, or None (the materials' ``shape``).
    mesh, mesh_size (mm), layers, mesh_algorithm: the distributed model's cross-section
    (:func:`.shapes.cross_section`; the algorithm is gmsh's, for mesh="gmsh").
    exact_nodes / charge_nodes: quadrature node counts (dicts with n_phi, n_z, n_r).
    cutoff: mm between centres, or None (all pairs). table: options of the tabulated model
    (:func:`.tabulated.build_table`).
    """

    hessian_kind = "magnets"

    @property
    def body_hessian_form(self):
        """The form the bodies' Hessian is computed in (:mod:`magase.solvers.magnet_hessian`):
        "tabulated" where every pair is tabulated (pair by pair in closed form), else None (finite
        differences of all pairs, 6 per body)."""
        return "tabulated" if self.model == "tabulated" and not self.pair_models else None

    def __init__(self, model="exact", shapes=None, pair_models=None, mesh="polar", mesh_size=None, layers=1,
                 mesh_algorithm=6, exact_nodes=None, charge_nodes=None, cutoff=None, table=None, name="magnets"):
        if model not in MODELS:
            raise ParameterError(f"finite magnets: model must be one of {', '.join(MODELS)}, got {model!r}")
        if cutoff is not None and not (math.isfinite(cutoff) and cutoff > 0):
            raise ParameterError(f"finite magnets: cutoff must be a positive distance in mm or None, got {cutoff!r}")
        self.model = model
        self.shapes = shapes
        self.pair_models = dict(pair_models or {})
        for k, v in self.pair_models.items():
            if v not in MODELS:
                raise ParameterError(f"finite magnets: pair {k}: model must be one of {', '.join(MODELS)}, got {v!r}")
        self.mesh, self.mesh_size, self.layers, self.mesh_algorithm = mesh, mesh_size, int(layers), int(mesh_algorithm)
        self.exact_nodes = {**EXACT_NODES, **(exact_nodes or {})}
        self.charge_nodes = {**CHARGE_NODES, **(charge_nodes or {})}
        self.cutoff = cutoff
        self.table_options = dict(table or {})
        self.name = name
        self.sites = None

    # ------------------------------------------------------------ binding
    def bind(self, model):
        sites = np.asarray(model.magnets, np.int64)
        labels, shapes = [], []
        for s in sites:
            body = model.body_names[model.body[s]] if model.body[s] >= 0 else None
            part = model.part_names.get(int(model.part[s]))
            labels.append(f"magnet at atom {s} (body {body!r})")
            shapes.append(self._shape_of(model, s, body, part, labels[-1]))
        names = {}
        for k, s in enumerate(sites):
            names[int(s)] = k
            b = model.body[s]
            if b >= 0:
                names[model.body_names[b]] = k
        self.setup(sites, shapes, model.dipole[sites], labels, names)

    def _shape_of(self, model, site, body, part, label):
        spec = None
        if self.shapes is not None and not isinstance(self.shapes, dict):
            spec = self.shapes
        elif isinstance(self.shapes, dict):
            for key in (body, part, int(site)):
                if key in self.shapes:
                    spec = self.shapes[key]
                    break
        if spec is None and part in model.materials:
            mat = model.materials[part]
            spec = mat.get("shape") if isinstance(mat, dict) else getattr(mat, "shape", None)
        return None if spec is None else as_shape(spec, label)

    def setup(self, sites, shapes, rest_dipoles, labels=None, names=None):
        """Bind to magnet sites directly: atom indices (M,), shapes (M, None where unknown), rest moments
        (M, 3) A m^2; labels name each magnet in errors; names map body names / atoms to magnet index."""
        self.sites = np.asarray(sites, np.int64)
        M = len(self.sites)
        self.labels = labels or [f"magnet at atom {s}" for s in self.sites]
        self.names = names or {int(s): k for k, s in enumerate(self.sites)}
        self.shape_list = list(shapes)
        m0 = np.asarray(rest_dipoles, float).reshape(M, 3)
        self.m0 = m0
        self.m0_norm = np.linalg.norm(m0, axis=1)
        self.alpha0 = np.arctan2(m0[:, 1], m0[:, 0])
        self.cosz0 = np.where(self.m0_norm > 0, m0[:, 2] / np.where(self.m0_norm > 0, self.m0_norm, 1.0), 0.0)
        self.inplane = np.hypot(m0[:, 0], m0[:, 1]) > 1e-12 * np.maximum(self.m0_norm, 1e-300)
        self.pair_model = np.full((M, M), MODELS.index(self.model), np.int64)
        for (a, b), mod in self.pair_models.items():
            ia, ib = self._index(a), self._index(b)
            self.pair_model[ia, ib] = self.pair_model[ib, ia] = MODELS.index(mod)
        used = {MODELS[k] for k in np.unique(self.pair_model[np.triu_indices(M, 1)])} if M > 1 else set()
        # frames: a cylinder's frame turns with its moment (M along x); a cuboid's with its body
        self.gamma = np.zeros(M)
        self.M_frame = np.zeros((M, 3))  # magnetization in the shape frame, A m^2 / mm^3
        for k, sh in enumerate(self.shape_list):
            finite = any(self.pair_model[k, j] != 0 for j in range(M) if j != k)
            if sh is None:
                if finite:
                    mods = sorted({MODELS[self.pair_model[k, j]] for j in range(M) if j != k} - {"point"})
                    raise ParameterError(f"finite magnets: model {', '.join(mods)} needs the shape of "
                                         f"{self.labels[k]}, which has none (give shapes= or the material's shape)")
                continue
            if sh.kind == "cylinder":
                self.gamma[k] = self.alpha0[k] if self.inplane[k] else 0.0
                c, s = math.cos(self.gamma[k]), math.sin(self.gamma[k])
                x, y, z = m0[k]
                self.M_frame[k] = np.array([c * x + s * y, -s * x + c * y, z]) / sh.volume
            else:
                if not self.inplane[k] and finite:
                    raise ParameterError(f"finite magnets: {self.labels[k]} is a cuboid with its moment along z: "
                                         "its in-plane orientation cannot follow the moment")
                self.gamma[k] = 0.0
                self.M_frame[k] = m0[k] / sh.volume
        self.reach = np.array([0.0 if sh is None else sh.reach for sh in self.shape_list])
        self._elements = {}
        for mod in used - {"exact", "tabulated"}:
            self._elements[mod] = self._build_elements(mod)
        if "exact" in used:
            self._exact = [None if sh is None else
                           (surface_charges(sh, self.M_frame[k], **self.exact_nodes),
                            volume_points(sh, **self.exact_nodes)) for k, sh in enumerate(self.shape_list)]
        if "tabulated" in used:
            from .tabulated import table_for
            ks = [k for k in range(M) if any(self.pair_model[k, j] == 4 for j in range(M) if j != k)]
            shp = {self.shape_list[k] for k in ks}
            if len(shp) != 1 or next(iter(shp)).kind != "cylinder":
                raise ParameterError("finite magnets: the tabulated model needs identical cylinders, got "
                                     + ", ".join(sorted(str(s) for s in shp))
                                     + " (a cuboid pair's energy depends on both bodies' orientations, not only "
                                     "on the distance; use exact or charges)")
            self.table = table_for(next(iter(shp)), exact_nodes=self.exact_nodes, **self.table_options)

    def _index(self, key):
        if key not in self.names:
            raise ParameterError(f"finite magnets: pair_models names {key!r}, which is no magnet "
                                 f"(magnets: {sorted(map(str, self.names))})")
        return self.names[key]

    def _build_elements(self, mod):
        """(estart (M+1,), positions (K, 3), values) of the point / distributed / charges element sets."""
        pos, val, start = [], [], [0]
        for k, sh in enumerate(self.shape_list):
            if mod == "point" or sh is None:
                p, v = np.zeros((1, 3)), self.M_frame[k][None, :] * (sh.volume if sh is not None else 0.0)
                if sh is None:  # no shape: the moment in the frame (gamma = 0) is the rest moment
                    v = self.m0[k][None, :]
            elif mod == "distributed":
                p, v, _ = distributed_dipoles(sh, self.M_frame[k], self.mesh, self.mesh_size, self.layers,
                                              self.mesh_algorithm)
            else:
                p, v = surface_charges(sh, self.M_frame[k], **self.charge_nodes)
            pos.append(p)
            val.append(v)
            start.append(start[-1] + len(p))
        return (np.asarray(start, np.int64), np.ascontiguousarray(np.concatenate(pos)),
                np.ascontiguousarray(np.concatenate(val)))

    # ------------------------------------------------------------ evaluation
    def _frames(self, mu):
        """Frame angles (M,) and moment scale factors (M,) from the current moments (M, 3)."""
        norm = np.linalg.norm(mu, axis=1)
        scale = norm / np.where(self.m0_norm > 0, self.m0_norm, 1.0)
        cosz = np.where(norm > 0, mu[:, 2] / np.where(norm > 0, norm, 1.0), 0.0)
        cosz0 = np.where(self.m0_norm > 0, self.m0[:, 2] / np.where(self.m0_norm > 0, self.m0_norm, 1.0), 0.0)
        bad = np.flatnonzero(np.abs(cosz - cosz0) > 1e-9)
        if len(bad):
            k = int(bad[0])
            raise ParameterError(f"finite magnets: the moment of {self.labels[k]} {mu[k].tolist()} A m^2 is not its "
                                 f"rest moment {self.m0[k].tolist()} turned about z: a shape cannot follow it")
        alpha = np.where(self.inplane, np.arctan2(mu[:, 1], mu[:, 0]), 0.0)
        beta = np.where(self.inplane, alpha - self.alpha0, 0.0) + self.gamma
        return beta, scale

    def compute(self, state: State) -> float:
        if self.sites is None:
            raise ParameterError("finite magnets: the term is not bound to a model (MagnetoMechanical binds it)")
        M = len(self.sites)
        if M < 2:
            return 0.0
        if self.model in ("point", "tabulated") and not self.pair_models:
            return self._all_pairs(state)
        pos = np.ascontiguousarray(state.positions[self.sites])
        mu = np.ascontiguousarray(state.dipoles[self.sites])
        beta, scale = self._frames(mu)
        cs = np.ascontiguousarray(np.column_stack([np.cos(beta), np.sin(beta)]))
        a, b = np.triu_indices(M, 1)
        d = pos[b] - pos[a]
        r = np.hypot(d[:, 0], d[:, 1])
        zero = np.flatnonzero(r == 0.0)
        if len(zero):
            i, j = self.sites[a[zero[0]]], self.sites[b[zero[0]]]
            raise CoincidentMagnetsError(f"{self.name}: magnets at atoms {i} and {j} coincide at "
                                         f"({pos[a[zero[0]], 0]:g}, {pos[a[zero[0]], 1]:g}) mm")
        keep = np.ones(len(a), bool) if self.cutoff is None else r <= self.cutoff
        kind = self.pair_model[a, b]
        # overlap: only pairs whose bounding circles meet need the shapes' own test
        near = keep & (kind != 0) & (r <= self.reach[a] + self.reach[b])
        for p in np.flatnonzero(near):
            ia, ib = a[p], b[p]
            if overlap(self.shape_list[ia], pos[ia], beta[ia], self.shape_list[ib], pos[ib], beta[ib]):
                raise OverlappingMagnetsError(
                    f"{self.name}: {self.labels[ia]} and {self.labels[ib]} overlap ({self.shape_list[ia]}, "
                    f"{self.shape_list[ib]}; centres {r[p]:.6g} mm apart): the {MODELS[kind[p]]} model is "
                    "undefined there (add contact between them)")
        f = np.zeros((M, 2))
        t = np.zeros(M)
        energy = 0.0
        for k, mod in enumerate(MODELS):
            sel = np.flatnonzero(keep & (kind == k))
            if not len(sel):
                continue
            pairs = np.ascontiguousarray(np.column_stack([a[sel], b[sel]]))
            if mod == "exact":
                energy += self._exact_pairs(pairs, pos, beta, scale, f, t)
            elif mod == "tabulated":
                ff = np.zeros((M, 2))
                tt = np.zeros(M)
                energy += kernels.tabulated_pairs(pos, mu, np.arange(M), pairs, self.table.dref, self.table.coef,
                                                  self.table.s_max, self.table.power, ff, tt)
                f += ff
                t += tt
            else:
                estart, epos, val = self._elements.get(mod) or self._ensure(mod)
                owner = np.repeat(np.arange(M), np.diff(estart))
                if mod == "charges":
                    energy += kernels.charge_set_pairs(pos, cs, estart, epos, val * scale[owner], pairs, f, t)
                else:
                    energy += kernels.dipole_set_pairs(pos, cs, estart, epos, val * scale[owner][:, None],
                                                       pairs, f, t)
        state.forces[self.sites] += f
        state.torques[self.sites] += t
        return energy

    def _all_pairs(self, state):
        """One model for every pair, point or tabulated: a numba loop over all pairs (no pair lists)."""
        rc2 = np.inf if self.cutoff is None else float(self.cutoff) ** 2
        bad = np.full(2, -1, np.int64)
        if self.model == "point":
            e = dipole_energy_forces_checked(state.positions, state.dipoles, self.sites, rc2, state.forces,
                                             state.torques, bad)
            if bad[0] >= 0:
                i, j = sorted(bad.tolist())
                raise CoincidentMagnetsError(f"{self.name}: magnets at atoms {i} and {j} coincide")
            return e
        if kernels.first_tilted(state.dipoles, self.sites, self.cosz0, 1e-9) >= 0:
            self._frames(state.dipoles[self.sites])  # raises, naming the magnet
        T = self.table
        e = kernels.tabulated_all(state.positions, state.dipoles, self.sites, T.dref, T.coef, T.s_max, T.power, rc2,
                                  T.dref ** 2, state.forces, state.torques, bad)
        if bad[0] >= 0:
            ia, ib = int(bad[0]), int(bad[1])
            r = float(np.hypot(*(state.positions[self.sites[ia]] - state.positions[self.sites[ib]])))
            raise OverlappingMagnetsError(
                f"{self.name}: {self.labels[ia]} and {self.labels[ib]} overlap ({self.shape_list[ia]}, "
                f"{self.shape_list[ib]}; centres {r:.6g} mm apart): the tabulated model is undefined there "
                "(add contact between them)")
        return e

    def _ensure(self, mod):
        self._elements[mod] = self._build_elements(mod)
        return self._elements[mod]

    def _exact_pairs(self, pairs, pos, beta, scale, f, t):
        """q-B over ``pairs`` (a, b): b's charges in a's exact field; a gets the reaction (Newton's third law)."""
        energy = 0.0
        for a, b in pairs:
            (qp, q), (vp, w) = self._exact[b]
            sa, sb = self.shape_list[a], self.shape_list[b]
            ca, sa_ = math.cos(beta[a]), math.sin(beta[a])
            cb, sb_ = math.cos(beta[b]), math.sin(beta[b])
            Rb = np.array([[cb, -sb_, 0], [sb_, cb, 0], [0, 0, 1.0]])
            Ra = np.array([[ca, -sa_, 0], [sa_, ca, 0], [0, 0, 1.0]])
            shift = np.array([pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1], 0.0])
            # points of b, relative to b's centre in the world frame, then in a's frame
            xq = qp @ Rb.T
            xv = vp @ Rb.T
            Ma = self.M_frame[a] * scale[a]
            Bq = field_in_frame(sa, Ma, (xq + shift) @ Ra) @ Ra.T
            Bv = field_in_frame(sa, Ma, (xv + shift) @ Ra) @ Ra.T
            qs = q * scale[b]
            Fq = qs[:, None] * Bq
            Fb = Fq.sum(0)
            tb = float(np.sum(xq[:, 0] * Fq[:, 1] - xq[:, 1] * Fq[:, 0]))
            Mb = Rb @ (self.M_frame[b] * scale[b])
            energy -= float(w @ (Bv @ Mb))
            f[b] += Fb[:2]
            f[a] -= Fb[:2]
            t[b] += tb
            t[a] += -tb - (shift[0] * Fb[1] - shift[1] * Fb[0])
        return energy

    # ------------------------------------------------------------ declarations
    def parameters(self):
        shapes = self.shapes
        if isinstance(shapes, dict):
            shapes = {str(k): as_shape(v).spec() for k, v in shapes.items()}
        elif shapes is not None:
            shapes = as_shape(shapes).spec()
        return {"model": self.model, "shapes": shapes,
                "pair_models": {f"{k[0]}|{k[1]}": v for k, v in self.pair_models.items()},
                "mesh": self.mesh, "mesh_size": self.mesh_size, "layers": self.layers,
                "mesh_algorithm": self.mesh_algorithm,
                "exact_nodes": dict(self.exact_nodes), "charge_nodes": dict(self.charge_nodes),
                "cutoff": self.cutoff, "table": dict(self.table_options)}

    def describe(self):
        extra = {"distributed": f", {self.mesh} mesh {self.mesh_size} mm, {self.layers} layer(s)",
                 "exact": f", nodes {self.exact_nodes}", "charges": f", nodes {self.charge_nodes}"}.get(self.model, "")
        cut = "" if self.cutoff is None else f", cutoff {self.cutoff:g} mm"
        over = f", pair overrides {len(self.pair_models)}" if self.pair_models else ""
        return f"{self.name} ({self.model} magnets{extra}{cut}{over})"

    def stiffness(self, state):
        """As the point dipoles' bound, with distances shrunk by the magnets' reach (a finite magnet is
        stiffer up close than its centre dipole)."""
        out = np.zeros(len(state.positions))
        if self.sites is None or len(self.sites) < 2:
            return out
        p = state.positions[self.sites]
        m = np.linalg.norm(state.dipoles[self.sites], axis=1)
        reach = np.array([0.0 if s is None else s.reach for s in self.shape_list])
        r = np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1))
        gap = np.maximum(r - 0.5 * (reach[:, None] + reach[None, :]), 1e-3 * np.maximum(r, 1e-12))
        np.fill_diagonal(gap, np.inf)
        from ..units import MU0_4PI
        out[self.sites] = (24.0 * MU0_4PI * m[:, None] * m[None, :] / gap ** 5).sum(1)
        return out

    def __repr__(self):
        return f"FiniteMagnets(model={self.model!r})"
