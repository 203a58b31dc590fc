"""A minimum of the energy subject to one linear constraint: Newton on the bordered (KKT) system.

x_c = argmin E(x) subject to c(x) = d . (x - x_ref) = 0, with d an atom displacement field
(N, 2) -- a buckling mode -- and x_ref a reference state: the fundamental (pre-buckling) state
of an imperfect structure with the mode's amplitude held, the reference against which its
onset's stability is tested (:func:`magase.scenes.compression_buckling.cross_check`).

Each step solves the bordered system in the reduced coordinates (gradient g, Hessian H,
constraint gradient a = T^T d, T the coordinates' tangent map)::

    [ H  a ] [dq]    [-g]
    [ a' 0 ] [mu] =  [-c]

by block elimination with one sparse factorization of H (:func:`magase.solvers.factor.factor`,
an LDL^T / symmetric SuperLU that takes an indefinite H: past a buckling load H has a negative
eigenvalue along the mode, which the constraint removes): y1 = H^-1 g, y2 = H^-1 a,
mu = (c - a.y1) / (a.y2), dq = -y1 - mu y2. The bordered matrix's inertia is H's plus one
pivot of sign -(a.y2) (Haynsworth), and the constrained problem is convex at a state exactly
when the bordered matrix has one negative eigenvalue; where it has more, H is shifted
(H + lam I, lam growing tenfold) until it has one. Line search on the l1 merit E + nu |c|.
Converged when the constrained residual g + mu a (the force the constraint does not hold)
is below ``fmax`` on every row and |c| below ``ctol``; ``status`` "minimum" only where the
unshifted bordered matrix has one negative eigenvalue there.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .factor import factor


@dataclass
class ConstrainedResult:
    """status: "minimum", "saddle" (stationary, the constrained Hessian not definite), "stall", "budget".
    multiplier: mu (N per unit of c: the force along a that holds the constraint); steps: Newton steps."""
    status: str
    steps: int
    energy: float
    fmax: float
    constraint: float
    multiplier: float
    message: str = ""

    @property
    def converged(self):
        return self.status == "minimum"


class VectorProblem:
    """E(x) on R^m with c(x) = a . x - b (for tests and small problems): callables energy(x),
    gradient(x), hessian(x) (sparse or dense m x m)."""

    def __init__(self, energy, gradient, hessian, x0, a, b=0.0):
        self.e, self.g, self.h = energy, gradient, hessian
        self.x = np.array(x0, float)
        self.a, self.b = np.asarray(a, float), float(b)

    def state(self):
        return self.x.copy()

    def move(self, state, p):
        self.x = state + p

    def energy(self):
        return float(self.e(self.x))

    def gradient(self):
        return np.asarray(self.g(self.x), float)

    def hessian(self):
        import scipy.sparse as sp
        return sp.csc_matrix(self.h(self.x))

    def constraint(self):
        return float(self.a @ self.x - self.b), self.a

    @staticmethod
    def fmax(v):
        return float(np.abs(v).max(initial=0.0))


class AtomsProblem:
    """The atoms' energy in their reduced coordinates (rigid bodies, grips) with c = d . (x - x_ref),
    d (N, 2) an atom displacement field, x_ref (N, 2) positions."""

    def __init__(self, atoms, direction, ref):
        from .coordinates import Coordinates
        from .hessian import HessianAssembler
        self.atoms = atoms
        self.co = Coordinates(atoms)
        self.hess = HessianAssembler(self.co, atoms.calc)
        self.d = np.asarray(direction, float)[:, :2].reshape(-1)
        self.ref = np.asarray(ref, float)[:, :2].reshape(-1)
        n = len(atoms)
        if self.d.size != 2 * n or self.ref.size != 2 * n:
            raise ValueError(f"constrained relaxation: direction and reference need one row per atom ({n}), "
                             f"got {self.d.size // 2} and {self.ref.size // 2}")

    def state(self):
        return self.co.positions().copy()

    def move(self, state, p):
        self.co.set(self.co.move(state, p))

    def energy(self):
        return float(self.atoms.get_potential_energy())

    def gradient(self):
        pos = self.co.positions()
        return -self.co.generalized_force(self.atoms.get_forces(apply_constraint=False), pos)

    def hessian(self):
        return self.hess.reduced(self.co.positions())

    def constraint(self):
        pos = self.co.positions()
        return float(self.d @ (pos.reshape(-1) - self.ref)), self.co.tangent(pos).T @ self.d

    def fmax(self, v):
        return self.co.fmax(v)


def _bordered(H, a, g, c, lam):
    """(dq, mu, negative eigenvalues of the bordered matrix) with H + lam I; None if singular."""
    F, neg = factor(H, lam)
    if F is None:
        return None
    y1, y2 = F.solve(g), F.solve(a)
    s = float(a @ y2)
    if s == 0.0 or not np.isfinite(s):
        return None
    mu = (c - float(a @ y1)) / s
    return -y1 - mu * y2, mu, neg + int(s > 0)


def constrained_minimum(prob, fmax=1e-6, ctol=1e-9, steps=200, max_step=None):
    """Minimize ``prob`` (:class:`AtomsProblem`, :class:`VectorProblem`) subject to its constraint,
    from its current state; the state is left at the result. ``ctol``: in the constraint's units
    (mm x the direction's scale); ``max_step``: largest row of a step (mm), None for none."""
    fails, n, floor = 0, 0, 0.0  # floor: the shift a failed line search asks for (relative)
    while True:
        x = prob.state()
        e0, g = prob.energy(), prob.gradient()
        c, a = prob.constraint()
        H = prob.hessian()
        scale = float(np.abs(H.diagonal()).mean()) or 1.0
        aa = float(a @ a)
        mu_ls = -float(a @ g) / aa if aa > 0 else 0.0  # the least-squares multiplier at this state
        res = prob.fmax(g + mu_ls * a)
        lam, out = (floor * scale if res >= fmax else 0.0), None
        while True:
            out = _bordered(H, a, g, c, lam)
            if out is not None and out[2] == 1:
                break
            lam = max(10.0 * lam, 1e-8 * scale)
            if lam > 1e6 * scale:
                return ConstrainedResult("stall", n, e0, res, c, mu_ls, "no shift made the bordered matrix "
                                         "definite on the constraint")
        if res < fmax and abs(c) < ctol:
            ok = lam == 0.0
            return ConstrainedResult("minimum" if ok else "saddle", n, e0, res, c, mu_ls,
                                     "" if ok else "stationary, but the Hessian on the constraint is not definite")
        if n >= steps:
            return ConstrainedResult("budget", n, e0, res, c, mu_ls, f"residual {res:.3g} after {n} steps")
        dq, mu, _ = out
        big = prob.fmax(dq)
        if max_step is not None and big > max_step:
            dq *= max_step / big
        nu = 2.0 * abs(mu) + 1e-12
        phi0 = e0 + nu * abs(c)
        slope = float(g @ dq) - nu * abs(c)
        alpha, accepted = 1.0, False
        for _ in range(40):
            prob.move(x, alpha * dq)
            e1 = prob.energy()
            phi1 = e1 + nu * abs(prob.constraint()[0])
            if np.isfinite(phi1) and (phi1 <= phi0 + 1e-4 * alpha * min(slope, 0.0)
                                      or abs(phi1 - phi0) <= 1e-13 * max(abs(phi0), 1.0)):
                accepted = True
                break
            alpha *= 0.5
        n += 1
        if not accepted:
            prob.move(x, 0.0 * dq)
            floor = max(10.0 * lam / scale, 1e-6)
            fails += 1
            if fails >= 4:
                return ConstrainedResult("stall", n, e0, res, c, mu_ls, "4 line searches in a row found no "
                                         "lower merit")
        else:
            fails = 0
            floor = floor / 10.0 if floor > 1e-9 else 0.0
