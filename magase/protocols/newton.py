"""SparseNewton: a quasi-Newton optimizer preconditioned by the exact sparse spring Hessian.

The springs dominate the stiffness of every scene but their Hessian is known
in closed form and sparse (:mod:`magase.protocols.hessian`). A Newton step
with it resolves the stiff stretching modes and the soft bending modes of a
slender beam in one solve, where FIRE or plain L-BFGS need thousands of
steps to creep along a bending mode. The other terms (dipoles, fields,
contact, walls) have no Hessian here: an L-BFGS memory on top of the spring
preconditioner (the two-loop recursion with H0^-1 = sparse LU of the spring
Hessian) learns their curvature from the forces, as ASE's PreconLBFGS does
with its generic preconditioners. A backtracking (Armijo) line search on the
energy makes every step a descent step.

It is an ASE :class:`~ase.optimize.optimize.Optimizer`: give it the
:class:`magase.optimize.RigidBodyFilter` of the atoms (or the atoms, which
it wraps)::

    SparseNewton(RigidBodyFilter(atoms), maxstep=5.0).run(fmax=1e-6, steps=500)
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu
from ase.optimize.optimize import Optimizer

from ..optimize import RigidBodyFilter
from .hessian import generalized_hessian


class SparseNewton(Optimizer):
    """Spring-Hessian-preconditioned L-BFGS with a line search (see module docstring).

    maxstep : mm, largest move of any coordinate row in one step (default 5).
    memory : number of L-BFGS pairs kept (default 20).
    refresh : re-assemble and re-factor the spring Hessian every ``refresh``
        steps (default 10; it changes as the network rotates).
    shift : relative diagonal shift of the preconditioner, keeps it definite
        for a floating structure (default 1e-6 of the mean diagonal).
    """

    defaults = {**Optimizer.defaults, "maxstep": 5.0}

    def __init__(self, atoms, restart=None, logfile=None, trajectory=None, maxstep=None,
                 memory=20, refresh=10, shift=1e-6, c1=1e-4, **kwargs):
        if not isinstance(atoms, RigidBodyFilter) and hasattr(atoms, "constraints"):
            atoms = RigidBodyFilter(atoms)
        self.filter = atoms
        self.maxstep = self.defaults["maxstep"] if maxstep is None else float(maxstep)
        self.memory = int(memory)
        self.refresh = int(refresh)
        self.shift = float(shift)
        self.c1 = float(c1)
        self.n_factor = 0
        self.n_evals = 0
        super().__init__(atoms, restart=restart, logfile=logfile, trajectory=trajectory, **kwargs)

    def initialize(self):
        self.s, self.y, self.rho = [], [], []
        self._lu = None
        self._age = 0

    def _factor(self):
        filt = self.filter
        H, held = generalized_hessian(filt, filt.atoms.get_forces(apply_constraint=False))
        d = H.diagonal()
        free = ~held
        scale = d[free].mean() if free.any() else 1.0
        H = H + sp.diags(np.where(free, self.shift * scale, 0.0))
        self._lu = splu(H.tocsc(), permc_spec="MMD_AT_PLUS_A")
        self._held = held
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
            b = rho * (y @ r)
            r += s * (a - b)
        return -r

    def step(self):
        opt = self.optimizable
        if self._lu is None or self._age >= self.refresh:
            self._factor()
        self._age += 1
        x0 = opt.get_x()
        g0 = opt.get_gradient()
        e0 = opt.get_value()
        d = self._direction(g0)
        slope = g0 @ d
        if not slope < 0:  # memory spoiled the direction: restart from the preconditioner alone
            self.s, self.y, self.rho = [], [], []
            d = self._lu.solve(-g0)
            slope = g0 @ d
        # never move a row (an atom or a body pose) by more than maxstep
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
            return
        x1 = opt.get_x()
        g1 = opt.get_gradient()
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
