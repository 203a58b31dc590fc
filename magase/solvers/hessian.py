"""The Hessian in the generalized coordinates, from what each term declares it can give.

H_q = T^T H_x T + (rotation curvature) + J_b^T H_b J_b:

* H_x (2N x 2N): the closed-form Hessians of the terms with
  ``hessian_kind == "atoms"`` (springs, conservative contact, walls, the
  indenter), summed from their COO triplets;
* rotation curvature: x_i = c + R(theta) r_i bends with theta, which adds
  sum_i f_i . (x_i - c) / L^2 on each rotation coordinate (f the atom terms' forces);
* H_b (3K x 3K): terms with ``hessian_kind == "magnets"`` (dipoles, fields) act
  on magnet sites only; central differences of their generalized force in the
  bodies' (cx, cy, L theta) give it with 6 evaluations of those terms per magnet
  body. Moments at the displaced poses come from the calculator
  (``current_dipoles``), the one place that turns moments with bodies.

A term without a Hessian (``hessian_kind is None``) is reported by name by
:func:`missing_hessians`; nothing here discovers capabilities by catching errors.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..calculators.base import State
from .magnet_hessian import closed_form_magnet_hessian
from .spring_hessian import is_springs, reduced_springs

FD_STEP = 1e-5  # mm (translations) and L dtheta (rotations)
FAST_SPRINGS = True  # the springs through spring_hessian (False: the generic products, for side-by-side runs)


def calculator_terms(calc):
    """The energy terms of ``calc`` as numba Term objects (a LAMMPS calculator's own twins)."""
    if hasattr(calc, "term_list"):
        return list(calc.term_list())
    return list(getattr(calc, "terms", []))


def missing_hessians(calc):
    """Names of the calculator's terms that declare no Hessian."""
    return [t.name for t in calculator_terms(calc) if getattr(t, "hessian_kind", None) is None]


def _state(pos, mu, magnets):
    n = len(pos)
    return State(positions=np.ascontiguousarray(pos), dipoles=mu, velocities=None, forces=np.zeros((n, 2)),
                 torques=np.zeros(n), magnets=magnets)


def atom_hessian(terms, state, gauss_newton=False):
    """(2N, 2N) CSR sum of the atom-level terms' Hessians at ``state`` (``gauss_newton``: each term's
    positive semidefinite part, where it has one)."""
    n = len(state.positions)
    parts = [t.hessian(state, gauss_newton=True) if gauss_newton else t.hessian(state) for t in terms]
    if not parts:
        return sp.csr_matrix((2 * n, 2 * n))
    r, c, v = (np.concatenate(x) for x in zip(*parts))
    return sp.coo_matrix((v, (r, c)), shape=(2 * n, 2 * n)).tocsr()


def rotation_curvature(coords, pos, forces, positive=False):
    """(m, m) diagonal: x_i = c + R(theta) r_i bends with theta, adding sum_i f_i . (x_i - c) / L^2 on
    each rotation coordinate (f: forces (N, 2+) of the atom terms); ``positive`` clamps it at 0."""
    m = coords.m
    rot = np.flatnonzero(coords.body_v[:, 2] != 0) if coords.body_k.size else np.zeros(0, np.int64)
    if not rot.size:
        return sp.csc_matrix((m, m))
    b = coords.fix.bodies
    c, _ = b.poses(pos)
    rel = pos[b.order] - c[b.body_of]
    G = np.bincount(b.body_of, weights=(forces[b.order, :2] * rel).sum(1), minlength=coords.K) / coords.L**2
    g = G[coords.body_k[rot]] * coords.body_v[rot, 2] ** 2
    j = coords.n_linear + rot
    return sp.csc_matrix((np.clip(g, 0, None) if positive else g, (j, j)), shape=(m, m))


class HessianAssembler:
    """Reduced Hessians of ``calc`` in the coordinates ``coords`` (module docstring)."""

    def __init__(self, coords, calc):
        self.coords, self.calc = coords, calc
        terms = calculator_terms(calc)
        missing = [t.name for t in terms if getattr(t, "hessian_kind", None) is None]
        if missing:
            raise ValueError(f"no Hessian for term(s) {missing}")
        self.aterms = [t for t in terms if t.hessian_kind == "atoms"]
        self.mterms = [t for t in terms if t.hessian_kind == "magnets"]

    def _moments(self, pos):
        atoms = self.coords.atoms
        mu, _, _ = self.calc.current_dipoles(atoms, check=False, pos2d=pos)
        return mu

    def _magnet_force(self, pos):
        """Generalized force (K, 3) of the magnet terms on the bodies at positions ``pos``."""
        co = self.coords
        b = co.fix.bodies
        st = _state(pos, self._moments(pos), co.magnets)
        for t in self.mterms:
            t.compute(st)
        c, _ = b.poses(pos)
        k = b.body[co.magnets]
        r = pos[co.magnets] - c[k]
        f = st.forces[co.magnets]
        out = np.zeros((co.K, 3))
        np.add.at(out, k, np.c_[f, (r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0] + st.torques[co.magnets]) / co.L[k]])
        return out

    def magnet_hessian(self, pos):
        """(3K, 3K) Hessian of the magnet terms in the bodies' (cx, cy, L theta): in closed form where every
        magnet term offers one (point dipoles); else central differences, sparse block diagonal from 6
        evaluations in all when every magnet term is ``one_body`` (each magnet's energy depends on its own
        pose only: external fields), else dense, 6 per body."""
        closed = closed_form_magnet_hessian(self, pos)  # point dipoles: no differences needed
        if closed is not None:
            return closed
        co = self.coords
        if not self.mterms or not co.magnets.size or not co.K:
            return np.zeros((3 * co.K, 3 * co.K))
        if all(getattr(t, "one_body", False) for t in self.mterms):
            return self._block_magnet_hessian(pos)
        Hb = np.zeros((3 * co.K, 3 * co.K))
        c, th = co.fix.bodies.poses(pos)
        for k in np.unique(co.fix.bodies.body[co.magnets]):
            for a in range(3):
                Hb[:, 3 * k + a] = self._force_derivative(pos, c, th, k, a).reshape(-1)
        return 0.5 * (Hb + Hb.T)

    def _force_derivative(self, pos, c, th, ks, a):
        """(K, 3) minus the derivative of the bodies' magnet forces along coordinate ``a`` (cx, cy or
        L theta) of the bodies ``ks`` (one index or several, displaced together), central differences."""
        co = self.coords
        dc, dth = np.zeros((co.K, 2)), np.zeros(co.K)
        if a < 2:
            dc[ks, a] = FD_STEP
        else:
            dth[ks] = FD_STEP / co.L[ks]
        fs = []
        for s in (1.0, -1.0):
            p = pos.copy()
            co.fix.bodies.place(p, c + s * dc, th + s * dth)
            fs.append(self._magnet_force(p))
        return -(fs[0] - fs[1]) / (2 * FD_STEP)

    def _block_magnet_hessian(self, pos):
        """magnet_hessian for one-body terms: every magnet body displaced at once along each of its
        three coordinates; a body's response is its own diagonal block (no body feels another)."""
        co = self.coords
        c, th = co.fix.bodies.poses(pos)
        ks = np.unique(co.fix.bodies.body[co.magnets])
        rows, cols, vals = [], [], []
        for a in range(3):
            col = self._force_derivative(pos, c, th, ks, a)[ks]  # (k, 3): d force_k / d q_(k, a)
            rows.append((3 * ks[:, None] + np.arange(3)).ravel())
            cols.append(np.repeat(3 * ks + a, 3))
            vals.append(col.ravel())
        Hb = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                           shape=(3 * co.K, 3 * co.K)).tocsr()
        return 0.5 * (Hb + Hb.T)

    def atom_part(self, pos, terms=None):
        """(H_x (2N, 2N) of ``terms`` (default: every atom term), forces (N, 2) of every atom term) at ``pos``."""
        st = _state(pos, np.zeros((len(pos), 3)), self.coords.magnets)
        for t in self.aterms:  # forces for the rotation curvature (and fresh pair tables)
            t.compute(st)
        return atom_hessian(self.aterms if terms is None else terms, st), st.forces

    def reduced(self, pos=None, magnets=True):
        """Reduced Hessian (m, m) CSC at ``pos`` (default: current), N/mm.

        The springs' part goes straight into its fixed pattern (:mod:`.spring_hessian`) where
        ``FAST_SPRINGS``; the other terms' through the sparse products, as before."""
        co = self.coords
        pos = co.positions() if pos is None else pos
        T = co.tangent(pos)
        self._last = (pos, T)  # for gauss_newton_part
        fast = [t for t in self.aterms if is_springs(t)] if FAST_SPRINGS else []
        Hx, f = self.atom_part(pos, [t for t in self.aterms if t not in fast])
        H = (T.T @ Hx @ T).tocsc() + rotation_curvature(co, pos, f)
        if magnets and self.mterms and co.K:
            J = co.body_jacobian()
            Hb = self.magnet_hessian(pos)
            H = H + (J.T @ sp.csr_matrix(Hb) @ J).tocsc()
        H = 0.5 * (H + H.T)
        for t in fast:  # exactly symmetric already
            H = H + reduced_springs(t, pos, T)
        return H.tocsc()

    def gauss_newton_part(self):
        """(m, m) CSC to add to the last :meth:`reduced` Hessian (at its positions) for its step form:
        the terms that declare ``step_gauss_newton`` (penalty contact) with their Gauss-Newton Hessians
        in place of their exact ones (the curvature of their overlaps dropped). None where no term
        declares it or nothing is dropped (no overlap)."""
        terms = [t for t in self.aterms if getattr(t, "step_gauss_newton", False)]
        last = getattr(self, "_last", None)
        if not terms or last is None:
            return None
        pos, T = last
        st = _state(pos, np.zeros((len(pos), 3)), self.coords.magnets)
        D = atom_hessian(terms, st, gauss_newton=True) - atom_hessian(terms, st)
        D.eliminate_zeros()
        if not D.nnz:
            return None
        D = (T.T @ D @ T).tocsc()
        return 0.5 * (D + D.T)


def preconditioner(coords, calc, forces=None):
    """Positive semidefinite spring Hessian (Gauss-Newton) in the reduced coordinates, CSC, for
    L-BFGS preconditioning: compressed bonds' negative geometric stiffness clamped to 0, rotation
    curvature kept only where positive; other atom terms (contact, walls) included when they declare one."""
    pos = coords.positions()
    # the terms that declare themselves a preconditioner (the springs): their stiffness is known
    # up front and dominates; contact and walls come and go, L-BFGS learns them
    terms = [t for t in calculator_terms(calc) if getattr(t, "preconditions", False)]
    st = _state(pos, np.zeros((len(pos), 3)), coords.magnets)
    Hx = atom_hessian(terms, st, gauss_newton=True)
    T = coords.tangent(pos)
    H = (T.T @ Hx @ T).tocsc()
    if forces is not None:
        H = H + rotation_curvature(coords, pos, forces, positive=True)
    return H


def max_stiffness(H):
    """Gershgorin bound (N/mm) on the largest eigenvalue of a symmetric matrix."""
    return float(abs(H).sum(axis=1).max()) if H.shape[0] else 0.0
