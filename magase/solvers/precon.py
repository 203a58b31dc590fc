"""SparseNewton: L-BFGS preconditioned by the exact sparse spring Hessian (an ASE Optimizer).

The springs dominate the stiffness of every scene and their Hessian is known
in closed form and sparse. A step with it resolves the stiff stretching modes
and the soft bending modes of a slender beam at once, where FIRE or plain
L-BFGS creep along bending modes for thousands of steps. The other terms
(dipoles, fields, contact, walls) are learnt from the forces by an L-BFGS
memory on top (two-loop recursion with H0^-1 = the LU of the spring Hessian,
as ASE's PreconLBFGS does with its generic preconditioners); a backtracking
(Armijo) line search on the energy makes every step a descent step.

Give it the atoms or their :class:`~magase.solvers.filter.RigidBodyFilter`::

    SparseNewton(RigidBodyFilter(atoms), maxstep=5.0).run(fmax=1e-6, steps=500)
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from ase.optimize.optimize import Optimizer
from scipy.sparse.linalg import splu

from .filter import RigidBodyFilter
from .hessian import preconditioner


def filter_preconditioner(filt, shift=1e-6):
    """The spring preconditioner (:func:`~.hessian.preconditioner`) laid out in the (3R,) rows of a
    :class:`RigidBodyFilter`, CSC: unused slots get 1 (their force is always 0), and every used
    coordinate a relative diagonal ``shift`` (x the mean diagonal) that keeps it definite for a
    structure free to move as a whole."""
    co = filt.coords
    Hm = preconditioner(co, filt.atoms.calc, filt.atoms.get_forces(apply_constraint=False))
    n = 3 * len(filt)
    P = sp.csr_matrix((np.ones(co.m), (filt._flat, np.arange(co.m))), shape=(n, co.m))
    d = Hm.diagonal()
    scale = d.mean() if d.size and d.mean() > 0 else 1.0
    used = np.zeros(n, bool)
    used[filt._flat] = True
    return (P @ Hm @ P.T + sp.diags(np.where(used, shift * scale, 1.0))).tocsc()


class SparseNewton(Optimizer):
    """Spring-Hessian-preconditioned L-BFGS with a line search (see module docstring).

    maxstep : mm, largest move of any coordinate row in one step (default 5).
    memory : L-BFGS pairs kept (default 20).
    refresh : re-assemble and re-factor the preconditioner every ``refresh`` steps (default 10).
    shift : relative diagonal shift that keeps it definite for a floating structure (1e-6).
    """

    defaults = {**Optimizer.defaults, "maxstep": 5.0}

    def __init__(self, atoms, restart=None, logfile=None, trajectory=None, maxstep=None,
                 memory=20, refresh=10, shift=1e-6, c1=1e-4, **kwargs):
        if not isinstance(atoms, RigidBodyFilter) and hasattr(atoms, "constraints"):
            atoms = RigidBodyFilter(atoms)
        self.filter = atoms
        self.maxstep = self.defaults["maxstep"] if maxstep is None else float(maxstep)
        self.memory, self.refresh = int(memory), int(refresh)
        self.shift, self.c1 = float(shift), float(c1)
        self.n_factor = self.n_evals = 0
        self.stalls = 0
        super().__init__(atoms, restart=restart, logfile=logfile, trajectory=trajectory, **kwargs)

    def initialize(self):
        self.s, self.y, self.rho = [], [], []
        self._lu = None
        self._age = 0

    def _factor(self):
        self._lu = splu(filter_preconditioner(self.filter, self.shift), permc_spec="MMD_AT_PLUS_A")
        self._age = 0
        self.n_factor += 1

    def _direction(self, g):
        q = g.copy()
        alpha = []
        for s, y, rho in zip(reversed(self.s), reversed(self.y), reversed(self.rho)):
            a = rho * (s @ q)
            alpha.append(a)
            q -= a * y
        r = self._lu.solve(q)
        for (s, y, rho), a in zip(zip(self.s, self.y, self.rho), reversed(alpha)):
            r += s * (a - rho * (y @ r))
        return -r

    def step(self):
        opt = self.optimizable
        if self._lu is None or self._age >= self.refresh:
            self._factor()
        self._age += 1
        x0, g0, e0 = opt.get_x(), opt.get_gradient(), opt.get_value()
        d = self._direction(g0)
        slope = g0 @ d
        if not slope < 0:  # memory spoiled the direction: restart from the preconditioner alone
            self.s, self.y, self.rho = [], [], []
            d = self._lu.solve(-g0)
            slope = g0 @ d
        longest = np.sqrt((d.reshape(-1, 3) ** 2).sum(1)).max()
        t = min(1.0, self.maxstep / longest) if longest > 0 else 1.0
        noise = 1e-14 * max(1.0, abs(e0))
        for _ in range(30):
            opt.set_x(x0 + t * d)
            e1 = opt.get_value()
            self.n_evals += 1
            if np.isfinite(e1) and e1 <= e0 + self.c1 * t * slope + noise:
                break
            t *= 0.5
        else:
            opt.set_x(x0)  # no decrease along d: start afresh next step
            self.s, self.y, self.rho = [], [], []
            self._lu = None
            self.stalls += 1
            return
        self.stalls = 0
        x1, g1 = opt.get_x(), opt.get_gradient()
        s, y = x1 - x0, g1 - g0
        sy = s @ y
        if sy > 1e-12 * np.linalg.norm(s) * np.linalg.norm(y):
            self.s.append(s)
            self.y.append(y)
            self.rho.append(1.0 / sy)
            if len(self.s) > self.memory:
                self.s.pop(0), self.y.pop(0), self.rho.pop(0)

    def todict(self):
        return {"type": "optimization", "optimizer": "SparseNewton", "maxstep": self.maxstep,
                "memory": self.memory, "refresh": self.refresh}
