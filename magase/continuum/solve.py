"""PlaneProblem: plane-stress FE with Dirichlet dofs, rigid inclusions and loads, solved by load
stepping and Newton on the total energy (exact tangent, backtracking line search).

Unknowns q = (free dofs, (cx, cy, theta) of each body). Loads scale with the load factor
t in (0, 1]: a nodal force vector, the prescribed displacements, and each body's potential.
A tiny Levenberg shift (relative 1e-12 of the tangent's diagonal) keeps free rigid-body modes
(a structure held nowhere) from making the tangent singular; the converged state is judged by
the gradient alone, so the shift does not change the answer.
"""
from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu
from skfem import Basis, ElementTriP1, ElementTriP2, ElementVector, MeshTri, asm

from ..errors import ParameterError
from .rigid import Body, RigidMap

__all__ = ["PlaneProblem", "Body"]


def _solve_spd(H, shift, g):
    """-(H + shift I)^-1 g, or None where H + shift I is not positive definite (or singular).
    CHOLMOD (scikit-sparse) when installed, else SuperLU with a symmetric ordering."""
    A = (H + shift * sp.identity(H.shape[0], format="csc")).tocsc()
    try:
        from sksparse.cholmod import CholmodNotPositiveDefiniteError, cholesky
    except ImportError:
        try:
            return -splu(A, permc_spec="MMD_AT_PLUS_A").solve(g)
        except RuntimeError:
            return None
    try:
        return -cholesky(A)(g)
    except CholmodNotPositiveDefiniteError:
        return None


class PlaneProblem:
    """points (n, 2) mm and triangles (m, 3) of the elastic region; material: :class:`Material`;
    order 1 or 2 (P1 / P2 triangles)."""

    def __init__(self, points, triangles, material, order=2, intorder=None):
        if order not in (1, 2):
            raise ParameterError(f"continuum: element order must be 1 or 2, got {order!r}")
        p = np.asarray(points, float)[:, :2].T.copy()
        t = np.asarray(triangles, np.int64).T.copy()
        self.mesh = MeshTri(p, t)
        self.material = material
        el = ElementVector(ElementTriP2() if order == 2 else ElementTriP1())
        self.basis = Basis(self.mesh, el, intorder=intorder or 2 * order)
        n = self.basis.N
        self.comp = np.zeros(n, np.int64)
        for c, idx in enumerate(self.basis.split_indices()):
            self.comp[idx] = c
        self.doflocs = self.basis.doflocs
        self.fixed = np.zeros(n, bool)
        self.fixed_value = np.zeros(n)
        self.force = np.zeros(n)
        self.bodies = []
        self.forms = material.forms()
        self.u = np.zeros(n)
        self.poses = np.zeros((0, 3))

    # ---------------------------------------------------------------- set-up
    def dofs_where(self, where, comp=None):
        """Dof indices whose node (x, y) satisfies ``where(x, y)`` (boolean arrays), of component
        ``comp`` (0: x, 1: y; None: both)."""
        x, y = self.doflocs
        sel = np.asarray(where(x, y), bool)
        if comp is not None:
            sel &= self.comp == comp
        return np.flatnonzero(sel)

    def fix(self, dofs, value=0.0):
        """Prescribe dofs (their displacement, mm, reached at load factor 1)."""
        self.fixed[dofs] = True
        self.fixed_value[dofs] = value

    def add_body(self, body):
        self.bodies.append(body)
        self.poses = np.zeros((len(self.bodies), 3))

    # ---------------------------------------------------------------- u(q)
    def _layout(self):
        self._rmap = RigidMap(self.bodies, self.doflocs, self.comp, linear=self.material.model == "linear")
        clash = self.fixed & self._rmap.owned
        if clash.any():
            raise ParameterError(f"continuum: dof {int(np.flatnonzero(clash)[0])} is both prescribed and "
                                 "on a rigid inclusion")
        self.free = np.flatnonzero(~self.fixed & ~self._rmap.owned)

    def _u(self, q, t):
        nf = len(self.free)
        u = t * self.fixed_value * self.fixed
        u[self.free] = q[:nf]
        parts = self._rmap.values(q[nf:].reshape(-1, 3))
        for dofs, ub, _, _ in parts:
            u[dofs] = ub
        return u, parts

    def _jac(self, parts):
        nf, n = len(self.free), self.basis.N
        rows, cols, vals = [self.free], [np.arange(nf)], [np.ones(nf)]
        for k, (dofs, _, J, _) in enumerate(parts):
            for j in range(3):
                rows.append(dofs)
                cols.append(np.full(len(dofs), nf + 3 * k + j))
                vals.append(J[:, j])
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(n, nf + 3 * len(parts)))

    def _grad(self, u):
        """The displacement gradient (2, 2, elements, quadrature points)."""
        return self.basis.interpolate(u).grad

    def total_energy(self, q, t):
        u, _ = self._u(q, t)
        e = float(self.forms[0].assemble(self.basis, G=self._grad(u))) - t * self.force @ u
        for b, pose in zip(self.bodies, q[len(self.free):].reshape(-1, 3)):
            if b.potential is not None:
                e += b.potential(pose, t)[0]
        return e

    def _grad_hess(self, q, t, hessian=True):
        nf = len(self.free)
        u, parts = self._u(q, t)
        G = self._grad(u)
        r = asm(self.forms[1], self.basis, P=self.material.stress(G)) - t * self.force
        J = self._jac(parts)
        g = J.T @ r
        pots = []
        for k, b in enumerate(self.bodies):
            if b.potential is not None:
                sl = slice(nf + 3 * k, nf + 3 * k + 3)
                _, dV, d2V = b.potential(q[sl], t)
                g[sl] += dV
                pots.append((nf + 3 * k, d2V))
        if not hessian:
            return g, None
        K = asm(self.forms[2], self.basis, C=self.material.tangent_tensor(G))
        H = (J.T @ K @ J).tocsr()
        dd = np.zeros(len(g))
        for k, (dofs, _, _, d2) in enumerate(parts):
            dd[nf + 3 * k + 2] += r[dofs] @ d2  # the rotation's curvature times the nodal forces
        H = H + sp.diags(dd)
        for i0, d2V in pots:
            idx = np.arange(i0, i0 + 3)
            H = H + sp.csr_matrix((d2V.ravel(), (np.repeat(idx, 3), np.tile(idx, 3))), shape=H.shape)
        return g, H.tocsc()

    # ---------------------------------------------------------------- Newton
    def solve(self, steps=1, rtol=1e-9, gtol=0.0, maxiter=60, progress=None):
        """Load factor 0 -> 1 in ``steps`` equal steps, Newton at each until |gradient|_inf < max(gtol,
        rtol x the step's first gradient) (N, N mm). Returns a record: steps, Newton iterations, final
        gradient, wall time (s)."""
        t0 = time.perf_counter()
        self._layout()
        nf = len(self.free)
        q = np.concatenate([self.u[self.free], self.poses.ravel()])
        its = []
        for t in np.linspace(0.0, 1.0, steps + 1)[1:]:
            q, k, gn = self._newton(q, float(t), rtol, gtol, maxiter)
            its.append(k)
            if progress:
                progress(f"load {t:.3f}: {k} Newton iterations, |g| {gn:.2e}")
        self.u, _ = self._u(q, 1.0)
        self.poses = q[nf:].reshape(-1, 3).copy()
        return {"steps": steps, "newton_iterations": its, "gradient": gn, "dofs": int(self.basis.N),
                "wall_s": time.perf_counter() - t0}

    def _newton(self, q, t, rtol, gtol, maxiter):
        e = self.total_energy(q, t)
        for k in range(maxiter):
            g, H = self._grad_hess(q, t)
            gn = float(np.abs(g).max()) if len(g) else 0.0
            if k == 0:
                gtol = max(gtol, rtol * gn)
            diag = np.abs(H.diagonal())
            # round-off floor: the residual of a state that large cannot be assembled more exactly
            floor = 1e-13 * (diag.max() if len(diag) else 0.0) * max(np.abs(q).max(initial=0.0), 1e-12)
            if gn <= max(gtol, floor):
                return q, k, gn
            shift = 1e-12 * (diag.mean() if len(diag) else 1.0)
            for _ in range(8):
                dq = _solve_spd(H, shift, g)
                if dq is not None and g @ dq < 0:
                    break
                shift = max(shift * 100.0, 1e-6 * diag.mean())  # not a descent direction: shift toward gradient descent
            a = 1.0
            for _ in range(30):  # backtracking (Armijo) on the total energy
                qn = q + a * dq
                en = self.total_energy(qn, t)
                if np.isfinite(en) and en <= e + 1e-4 * a * (g @ dq) + 1e-13 * abs(e):
                    break
                a *= 0.5
            q, e = qn, en
        g, _ = self._grad_hess(q, t, hessian=False)
        gn = float(np.abs(g).max())
        if gn >= gtol:
            raise RuntimeError(f"continuum Newton did not converge at load factor {t:.4g}: |g| {gn:.3g} "
                               f"after {maxiter} iterations")
        return q, maxiter, gn

    # ---------------------------------------------------------------- results
    def reaction(self, dofs):
        """Internal force (N) on the given dofs at the solved state (the reaction where prescribed)."""
        return asm(self.forms[1], self.basis, P=self.material.stress(self._grad(self.u)))[dofs]
