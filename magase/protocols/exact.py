"""solver="exact": sparse Newton minimization in generalized coordinates (free atoms + x, y, theta per body).

The scenes' beams are slender (w/L = 0.02, a few nodes across): their
bending modes are ~1e6 times softer than their stretching modes, and
first-order optimizers (FIRE, LBFGS) crawl or diverge. Newton's method with
the exact Hessian converges in tens of steps instead:

* atom-level terms (springs, Hookean contact, harmonic walls, cylindrical
  indenters) have closed-form 2x2 Hessian blocks, assembled sparse;
* terms acting on magnets only (dipoles, external fields) are differentiated
  numerically in the few body coordinates (central differences of the
  generalized force, 6 K evaluations of those terms alone);
* rigid bodies enter through the Jacobian of x_i = c + R(theta) r_i, plus the
  curvature term sum_i f_i . (x_i - c) on theta;
* restricted bodies (FixRigid dof) keep only their allowed directions.

The step solves (H + lambda I) p = -g with a sparse LU in symmetric mode,
whose pivots give the inertia of H (Sylvester): lambda grows until H + lambda I
is positive definite (Levenberg-Marquardt), then a backtracking line search on
the energy. A converged point whose Hessian has a negative eigenvalue is a
saddle (a straight beam under magnetic compression): the solver steps along
that eigenvector and carries on, so it only stops at minima.

Gradients come from the atoms' own calculator (numba or LAMMPS backend); the
Hessian from the numba terms given here, at the same positions.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import eigsh, splu

from ..calculators import Contact, CylindricalIndenter, Dipoles, ExternalField, HarmonicWall, Springs
from ..calculators.base import State
from ..constraints import FixRigid


def _blocks(i, j, K):
    """COO entries of pair blocks K (P, 2, 2) between atoms i and j (+ on ii, jj; - on ij, ji)."""
    rows, cols, vals = [], [], []
    for a, b, s in ((i, i, 1.0), (j, j, 1.0), (i, j, -1.0), (j, i, -1.0)):
        for p in range(2):
            for q in range(2):
                rows.append(2 * a + p)
                cols.append(2 * b + q)
                vals.append(s * K[:, p, q])
    return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)


def _radial(d, r, dU, d2U):
    """Hessian blocks d2U uu + dU/r (I - uu) of a radial potential U(r) (P, 2, 2)."""
    u = d / r[:, None]
    uu = u[:, :, None] * u[:, None, :]
    eye = np.eye(2)[None]
    return d2U[:, None, None] * uu + (dU / r)[:, None, None] * (eye - uu)


def atom_hessian(terms, pos, n):
    """Sparse (2n, 2n) Hessian of the atom-level terms at positions (n, 2) mm, N/mm."""
    rows, cols, vals = [np.zeros(0, np.int64)], [np.zeros(0, np.int64)], [np.zeros(0)]

    def add(r, c, v):
        rows.append(r)
        cols.append(c)
        vals.append(v)

    for t in terms:
        if isinstance(t, Springs):
            i, j = t.bonds[:, 0], t.bonds[:, 1]
            d = pos[i] - pos[j]
            r = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-300)
            add(*_blocks(i, j, _radial(d, r, 2 * t.k * (r - t.r0), 2 * t.k)))
        elif isinstance(t, Contact):
            if t.dissipative or getattr(t, "_table", None) is None:
                continue
            ij, reach, k = t._table
            d = pos[ij[:, 0]] - pos[ij[:, 1]]
            r = np.hypot(d[:, 0], d[:, 1])
            on = (r < reach) & (r > 0)
            if on.any():
                delta = reach[on] - r[on]
                add(*_blocks(ij[on, 0], ij[on, 1], _radial(d[on], r[on], -k[on] * delta, k[on])))
        elif isinstance(t, HarmonicWall):
            s = (pos[t.idx] - t.position) @ t.normal
            on = t.idx[s < t.cutoff]
            nn = np.outer(t.normal, t.normal) * 2 * t.strength
            for p in range(2):
                for q in range(2):
                    add(2 * on + p, 2 * on + q, np.full(on.size, nn[p, q]))
        elif isinstance(t, CylindricalIndenter):
            d = pos[t.idx] - np.asarray(t.center, float)
            r = np.hypot(d[:, 0], d[:, 1])
            on = (r < t.radius) & (r > 0)
            pen = t.radius - r[on]
            K = _radial(d[on], r[on], -t.stiffness * pen**2, 2 * t.stiffness * pen)
            idx = t.idx[on]
            for p in range(2):
                for q in range(2):
                    add(2 * idx + p, 2 * idx + q, K[:, p, q])
        else:
            raise TypeError(f"no Hessian for term {t!r}; pass it as a magnet term or drop it")
    return sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(2 * n, 2 * n)).tocsr()


class Newton:
    """Minimize ``atoms`` (with its calculator and FixRigid) by sparse Newton steps.

    atom_terms: bound numba terms with closed-form Hessians (Springs, Contact,
        HarmonicWall, CylindricalIndenter); they are evaluated here too, so
        pass the ones the calculator uses (or equal ones for another backend).
    magnet_terms: bound terms acting on magnets only (Dipoles, ExternalField).
    fmax: N, on every free atom and on each body's (F, tau / L) as RigidBodyFilter.
    max_step: mm, largest move of an atom (or L dtheta of a body) per step.
    """

    def __init__(self, atoms, atom_terms, magnet_terms=(), fmax=1e-6, max_step=2.0, escape=True):
        self.atoms, self.aterms, self.mterms = atoms, list(atom_terms), list(magnet_terms)
        self.fmax, self.max_step, self.escape = fmax, max_step, escape
        fixes = [c for c in atoms.constraints if isinstance(c, FixRigid)]
        self.fix = fixes[0] if fixes else None
        n = len(atoms)
        self.n = n
        inbody = np.zeros(n, bool)
        if self.fix is not None:
            b = self.fix.bodies
            inbody[b.order] = True
            self.K = b.n_bodies
            W = np.bincount(b.body_of, weights=b.w, minlength=self.K)
            I = np.bincount(b.body_of, weights=b.w * (b.ref**2).sum(1), minlength=self.K)
            self.L = np.sqrt(np.where(I > 0, I / W, 1.0))
        else:
            self.K = 0
        self.free = np.flatnonzero(~inbody)
        self.mag = np.flatnonzero(np.abs(atoms.arrays.get("dipole", np.zeros((n, 3)))).sum(1) > 0)
        self.nsteps = self.nevals = 0

    # ------------------------------------------------------------ coordinates
    def _body_dirs(self):
        """Allowed directions of each body: list of (k, vector in (cx, cy, L theta))."""
        out = []
        for k in range(self.K):
            t, d, rot = self.fix.tmask[k], self.fix.tdir[k], self.fix.rmask[k]
            if t == 2:
                out += [(k, np.array([1.0, 0, 0])), (k, np.array([0, 1.0, 0]))]
            elif t == 1:
                out.append((k, np.array([d[0], d[1], 0.0])))
            if rot:
                out.append((k, np.array([0, 0, 1.0])))
        return out

    def _tangent(self, pos):
        """Sparse T (2N, m): atom displacements per reduced coordinate; and the body directions."""
        nf = self.free.size
        rows = [2 * self.free, 2 * self.free + 1]
        cols = [2 * np.arange(nf), 2 * np.arange(nf) + 1]
        vals = [np.ones(nf), np.ones(nf)]
        dirs = self._body_dirs() if self.K else []
        if dirs:
            b = self.fix.bodies
            c, _ = b.poses(pos)
            for m, (k, v) in enumerate(dirs):
                idx = b.order[b.body_of == k]
                rel = pos[idx] - c[k]
                dx = v[0] - v[2] * rel[:, 1] / self.L[k]
                dy = v[1] + v[2] * rel[:, 0] / self.L[k]
                rows += [2 * idx, 2 * idx + 1]
                cols += [np.full(idx.size, 2 * nf + m)] * 2
                vals += [dx, dy]
        T = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(2 * self.n, 2 * nf + len(dirs))).tocsr()
        return T, dirs

    def _move(self, pos0, p, dirs):
        """Positions (N, 3) after the reduced step p from pos0."""
        nf = self.free.size
        new = np.zeros((self.n, 3))
        new[:, :2] = pos0
        new[self.free, 0] += p[0:2 * nf:2]
        new[self.free, 1] += p[1:2 * nf:2]
        if dirs:
            b = self.fix.bodies
            c, th = b.poses(pos0)
            g = np.zeros((self.K, 3))
            for m, (k, v) in enumerate(dirs):
                g[k] += v * p[2 * nf + m]
            b.place(new, c + g[:, :2], th + g[:, 2] / self.L)
        return new

    # ------------------------------------------------------------ derivatives
    def _state(self, pos, mu=None):
        n = self.n
        mu = np.zeros((n, 3)) if mu is None else mu
        return State(positions=np.ascontiguousarray(pos), dipoles=mu, velocities=None,
                     forces=np.zeros((n, 2)), torques=np.zeros(n), magnets=self.mag)

    def _magnet_gen(self, pos, mu, c, th, dc, dth):
        """Generalized force (K, 3) of the magnet terms with the bodies moved by dc, dth."""
        b = self.fix.bodies
        p = pos.copy()
        b.place(p, c + dc, th + dth)
        ang = b.atom_angles(dth)[self.mag]
        m = mu.copy()
        cs, sn = np.cos(ang), np.sin(ang)
        m[self.mag, 0] = cs * mu[self.mag, 0] - sn * mu[self.mag, 1]
        m[self.mag, 1] = sn * mu[self.mag, 0] + cs * mu[self.mag, 1]
        st = self._state(p, m)
        for t in self.mterms:
            t.compute(st)
        k = b.body[self.mag]
        r = p[self.mag] - (c + dc)[k]
        f = st.forces[self.mag]
        out = np.zeros((self.K, 3))
        np.add.at(out, k, np.c_[f, (r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0] + st.torques[self.mag]) / self.L[k]])
        return out

    def hessian(self, pos, T, dirs):
        """Reduced Hessian (m, m) at pos (N, 2), N/mm."""
        st = self._state(pos)
        for t in self.aterms:  # refresh pair tables (contact) at these positions; forces for the curvature term
            t.compute(st)
        H = (T.T @ atom_hessian(self.aterms, pos, self.n) @ T).tocsc()
        nf = self.free.size
        if dirs:
            b = self.fix.bodies
            c, th = b.poses(pos)
            fx = st.forces
            G = np.zeros(self.K)  # curvature of x_i = c + R(theta) r_i: sum_i f_i . (x_i - c) on theta theta
            for k in range(self.K):
                idx = b.order[b.body_of == k]
                G[k] = (fx[idx] * (pos[idx] - c[k])).sum() / self.L[k] ** 2
            Hm = np.zeros((3 * self.K, 3 * self.K))
            if self.mterms and self.mag.size:
                mu = np.array(self.atoms.arrays["dipole"], float)
                h = 1e-5  # mm (translation) and L dtheta
                for k in np.unique(b.body[self.mag]):
                    for a in range(3):
                        dc = np.zeros((self.K, 2))
                        dth = np.zeros(self.K)
                        if a < 2:
                            dc[k, a] = h
                        else:
                            dth[k] = h / self.L[k]
                        fp = self._magnet_gen(pos, mu, c, th, dc, dth)
                        fm = self._magnet_gen(pos, mu, c, th, -dc, -dth)
                        Hm[:, 3 * k + a] = (-(fp - fm) / (2 * h)).reshape(-1)  # d2U/dq dq_a
                Hm = 0.5 * (Hm + Hm.T)
            for k in range(self.K):
                Hm[3 * k + 2, 3 * k + 2] += G[k]
            V = np.zeros((3 * self.K, len(dirs)))
            for m, (k, v) in enumerate(dirs):
                V[3 * k:3 * k + 3, m] = v
            Hb = V.T @ Hm @ V
            m = H.shape[0]
            a, bb = np.nonzero(Hb)
            H = H + sp.coo_matrix((Hb[a, bb], (a + 2 * nf, bb + 2 * nf)), shape=(m, m)).tocsc()
        return 0.5 * (H + H.T)

    def gradient(self, pos, dirs):
        """Reduced gradient (m,) = -generalized force, from the atoms' calculator."""
        f = self.atoms.get_forces(apply_constraint=False)[:, :2]
        self.nevals += 1
        nf = self.free.size
        g = np.empty(2 * nf + len(dirs))
        g[:2 * nf] = -f[self.free].reshape(-1)
        if dirs:
            b = self.fix.bodies
            c, _ = b.poses(pos)
            F = np.zeros((self.K, 3))
            r = pos[b.order] - c[b.body_of]
            fo = f[b.order]
            np.add.at(F, b.body_of, np.c_[fo, (r[:, 0] * fo[:, 1] - r[:, 1] * fo[:, 0])])
            F[:, 2] /= self.L
            for m, (k, v) in enumerate(dirs):
                g[2 * nf + m] = -F[k] @ v
        return g

    def _fnorm(self, g, dirs):
        nf = self.free.size
        fa = np.hypot(g[0:2 * nf:2], g[1:2 * nf:2]).max(initial=0.0)
        fb = np.zeros(self.K)
        for m, (k, _) in enumerate(dirs):
            fb[k] += g[2 * nf + m] ** 2
        return max(fa, np.sqrt(fb).max(initial=0.0))

    # ------------------------------------------------------------ solver
    @staticmethod
    def _factor(H, lam):
        A = (H + lam * sp.identity(H.shape[0], format="csc")).tocsc()
        try:
            lu = splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        except RuntimeError:  # exactly singular
            return None, -1
        return lu, int((lu.U.diagonal() <= 0).sum())

    def energy(self, pos3=None):
        if pos3 is not None:
            self.atoms.set_positions(pos3, apply_constraint=False)
        self.nevals += 1
        return self.atoms.get_potential_energy()

    def run(self, steps=500, callback=None):
        """Iterate to fmax; returns True when converged at a minimum. ``callback(self)`` may return True to stop."""
        lam_rel = 0.0
        for it in range(steps):
            pos = np.ascontiguousarray(self.atoms.positions[:, :2])
            T, dirs = self._tangent(pos)
            g = self.gradient(pos, dirs)
            e0 = self.energy()
            if callback is not None and callback(self):
                return False
            if g.size == 0:  # nothing may move (every body fixed, no free atom)
                return True
            H = self.hessian(pos, T, dirs)
            scale = float(np.abs(H.diagonal()).mean()) or 1.0
            converged = self._fnorm(g, dirs) < self.fmax
            lam = max(lam_rel, 1e-10) * scale
            while True:
                lu, neg = self._factor(H, lam)
                if lu is not None and neg == 0:
                    break
                lam = max(lam * 10.0, 1e-8 * scale)
            if converged:
                if lam <= 1e-9 * scale or not self.escape:
                    return True
                if not self._escape(H, lam, g, pos, dirs, e0):
                    return True
                continue
            p = -lu.solve(g)
            big = self._rowmax(p, dirs)
            if big > self.max_step:
                p *= self.max_step / big
            slope = g @ p
            alpha, ok = 1.0, False
            for _ in range(40):
                e1 = self.energy(self._move(pos, alpha * p, dirs))
                if e1 <= e0 + 1e-4 * alpha * slope or (abs(e1 - e0) <= 1e-13 * max(abs(e0), 1.0) and alpha < 1e-3):
                    ok = True
                    break
                alpha *= 0.5
            self.nsteps += 1
            if not ok:
                self.atoms.set_positions(self._move(pos, 0 * p, dirs), apply_constraint=False)
                lam_rel = max(lam / scale * 10, 1e-6)
            elif alpha == 1.0:
                lam_rel = lam / scale / 10 if lam / scale > 1e-9 else 0.0
        return False

    def _rowmax(self, p, dirs):
        nf = self.free.size
        a = np.hypot(p[0:2 * nf:2], p[1:2 * nf:2]).max(initial=0.0)
        return max(a, np.abs(p[2 * nf:]).max(initial=0.0))

    def _escape(self, H, lam, g, pos, dirs, e0):
        """Leave a saddle along the most negative curvature direction; True if the energy fell."""
        try:
            if H.shape[0] < 20:  # ARPACK needs k < N; a few coordinates: dense
                w, vv = np.linalg.eigh(H.toarray())
                v = vv[:, :1]
            else:
                _, v = eigsh(H, k=1, sigma=-lam, which="LM")
        except Exception:
            return False
        v = v[:, 0]
        if g @ v > 0:
            v = -v
        v /= self._rowmax(v, dirs)
        for amp in (0.01, 0.03, 0.1, 0.3, 1.0, 3.0):
            for s in (1.0, -1.0):
                e1 = self.energy(self._move(pos, s * amp * self.max_step * v, dirs))
                if e1 < e0 - 1e-12 * max(abs(e0), 1.0):
                    self.nsteps += 1
                    return True
        self.atoms.set_positions(self._move(pos, 0 * v, dirs), apply_constraint=False)
        return False


ATOM_TERMS = (Springs, Contact, HarmonicWall, CylindricalIndenter)
MAGNET_TERMS = (Dipoles, ExternalField)


def hessian_terms(calc):
    """(atom terms, magnet terms) of ``calc`` for :class:`Newton`: its own numba terms, or the
    numba twins (``calc.hessian_terms``) of a LAMMPS calculator, kept in step with the live ones.

    Raises TypeError when a term has no Hessian here (e.g. a soft wall, dissipative contact).
    """
    terms = getattr(calc, "hessian_terms", None)
    if terms is None:
        terms = [getattr(t, "term", t) for t in calc.terms]
    else:  # keep the twins' parameters in step with the live terms (moved walls, ramped fields)
        live = {getattr(t, "term", t).name: getattr(t, "term", t) for t in calc.terms}
        for t in terms:
            src = live.get(t.name)
            for attr in ("position", "center", "field"):
                if src is not None and hasattr(src, attr):
                    setattr(t, attr, getattr(src, attr))
    other = [t for t in terms if not isinstance(t, ATOM_TERMS + MAGNET_TERMS)]
    if other:
        raise TypeError(f"solver 'exact' has no Hessian for {other[0]!r}; use solver='newton' or 'lbfgs'")
    if any(getattr(t, "dissipative", False) for t in terms):
        raise TypeError("solver 'exact' minimizes conservative terms only (contact damping/friction is on)")
    return ([t for t in terms if isinstance(t, ATOM_TERMS)],
            [t for t in terms if isinstance(t, MAGNET_TERMS)])
