"""Pseudo-arclength continuation: the whole equilibrium path, unstable branches included.

A quasi-static protocol jumps where its path folds (a snap) and only ever sits
on stable branches. :func:`trace_path` follows the path itself through limit
points, parametrized by arclength s in (generalized coordinates, load):
Keller's method, with the exact sparse Hessian H of :mod:`magase.solvers`:

* predictor: step ds along the unit tangent t = (q', lambda') of the path,
  H q' + g_lambda lambda' = 0 (g_lambda = d(gradient)/d(load), by central
  differences of the protocol's own ``set_value``);
* corrector: Newton on the bordered system
  [[H, g_lambda], [q'^T, w^2 lambda']] (dq, dlambda) = -(g, 0), which stays
  regular at a fold where H alone is singular;
* ds grows after easy corrections and shrinks after hard ones.

The load's weight ``w`` (mm per load unit) makes the arclength commensurate:
1 for displacements in mm; for a field in mT, e.g. a typical displacement per
mT. pacopy, the library the issue names, is now proprietary (licence-managed
since 0.2.x), so this small Keller corrector is magase's own.

Each point: load, energy, the protocol's observables, the lowest eigenvalue
and whether the point is stable.
"""
from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from ..errors import ParameterError
from ..solvers import Coordinates, HessianAssembler, lowest_modes


class _Path:
    def __init__(self, protocol):
        self.p = protocol
        self.atoms = protocol.atoms
        self.co = Coordinates(self.atoms)
        self.hess = HessianAssembler(self.co, self.atoms.calc)

    def load(self, value):
        self.p.set_value(float(value))
        self.atoms.set_positions(self.atoms.get_positions(), apply_constraint=True)

    def gradient(self):
        return -self.co.forces()

    def g_load(self, lam, h):
        self.load(lam + h)
        gp = self.gradient()
        self.load(lam - h)
        gm = self.gradient()
        self.load(lam)
        return (gp - gm) / (2 * h)

    def tangent(self, H, gl, w, prev):
        """Unit tangent (q', lambda') oriented like ``prev`` (or with lambda' > 0 at the start)."""
        m = H.shape[0]
        if prev is None:
            lu = splu((H + 1e-12 * (abs(H.diagonal()).mean() or 1.0) * sp.identity(m)).tocsc())
            t = np.r_[-lu.solve(gl), 1.0]
        else:
            A = sp.bmat([[H, sp.csc_matrix(gl[:, None])], [sp.csr_matrix(prev[None, :m]),
                                                           sp.csr_matrix([[w * w * prev[m]]])]]).tocsc()
            t = splu(A).solve(np.r_[np.zeros(m), 1.0])
        t /= np.sqrt(t[:m] @ t[:m] + (w * t[m]) ** 2)
        if prev is not None and (t[:m] @ prev[:m] + w * w * t[m] * prev[m]) < 0:
            t = -t
        return t


def trace_path(protocol, start, stop, ds=0.05, ds_max=None, ds_min=1e-6, weight=1.0, fmax=1e-8,
               max_points=400, max_corrections=8, h=1e-6, fold_ds=None):
    """Follow the equilibrium path of ``protocol``'s load from ``start`` toward ``stop``.

    protocol : a :class:`~magase.protocols.base.Protocol` (its ``set_value``; its atoms relaxed
        at ``start`` first); start, stop : load values (the protocol's unit); the trace ends when the
        load passes ``stop``, after ``max_points``, or when ds falls below ``ds_min``.
    ds : first arclength step (mm); weight : mm per load unit in the arclength norm.
    fmax : N, corrector tolerance on the generalized force.
    fold_ds : a step across which stability changes is retried with half the step until it is
        shorter than this (default 1e-3 ds), so folds and bifurcations are located, not stepped over.
    Returns a list of dicts: load, energy_mJ, lambda_min_N_per_mm, stable, s, steps, plus
    ``protocol.observe()``.
    """
    from ..solvers import relax
    if not (ds > 0 and weight > 0):
        raise ParameterError(f"trace_path: ds and weight must be > 0, got ds={ds!r}, weight={weight!r}")
    ds_max = 20 * ds if ds_max is None else ds_max
    fold_ds = 1e-3 * ds if fold_ds is None else fold_ds
    path = _Path(protocol)
    co, atoms = path.co, path.atoms
    path.load(start)
    rel = relax(atoms, "exact", fmax=fmax, steps=500)
    if not rel.converged:
        raise ParameterError(f"trace_path: the start ({start}) does not relax to a minimum: {rel.message}")
    lam, s, t_prev = float(start), 0.0, None
    direction = np.sign(stop - start) or 1.0
    points = []
    t0 = time.perf_counter()

    def stability(H):
        w_, _ = lowest_modes(H, k=1)
        scale = float(np.abs(H.diagonal()).mean()) or 1.0
        return (float(w_[0]) if len(w_) else float("nan")), bool(len(w_) and w_[0] > -1e-8 * scale)

    def record(lmin, stable, steps):
        row = {"load": lam, "energy_mJ": float(atoms.get_potential_energy()), "lambda_min_N_per_mm": lmin,
               "stable": stable, "s": s, "steps": steps, "wall_s": time.perf_counter() - t0}
        row.update(protocol.observe())
        points.append(row)

    H = path.hess.reduced()
    record(*stability(H), 0)
    m = co.m
    while len(points) < max_points:
        gl = path.g_load(lam, h)
        t = path.tangent(H, gl, weight, t_prev)
        if t_prev is None and direction < 0:
            t = -t
        pos0, lam0 = co.positions(), lam
        ok = False
        while not ok:
            # predictor
            co.set(co.move(pos0, ds * t[:m]))
            lam = lam0 + ds * t[m]
            path.load(lam)
            dq_acc, dl_acc = ds * t[:m], ds * t[m]
            for k in range(max_corrections):
                g = path.gradient()
                if co.fmax(g) < fmax:
                    ok = True
                    break
                H = path.hess.reduced()
                gl = path.g_load(lam, h)
                A = sp.bmat([[H, sp.csc_matrix(gl[:, None])],
                             [sp.csr_matrix(t[None, :m]), sp.csr_matrix([[weight * weight * t[m]]])]]).tocsc()
                # the arclength constraint: (acc - ds t) . t = 0 in the weighted norm
                c = (dq_acc - ds * t[:m]) @ t[:m] + weight * weight * (dl_acc - ds * t[m]) * t[m]
                try:
                    d = splu(A).solve(-np.r_[g, c])
                except RuntimeError:
                    break
                pos = co.positions()
                co.set(co.move(pos, d[:m]))
                lam += d[m]
                path.load(lam)
                dq_acc, dl_acc = dq_acc + d[:m], dl_acc + d[m]
            if ok:
                H = path.hess.reduced()
                lmin, stable = stability(H)
                if stable != points[-1]["stable"] and ds > fold_ds:
                    ok = False  # stability changed inside this step: locate it with shorter steps
            if not ok:
                co.restore(pos0)
                lam = lam0
                path.load(lam)
                ds *= 0.5
                if ds < ds_min:
                    return points
        s += ds
        t_prev = t
        record(lmin, stable, k)
        if points[-1]["stable"] != points[-2]["stable"]:
            ds = max(ds, 1e-2 * ds_max)  # past the fold: back to a normal step
        elif k <= 2:
            ds = min(ds * 1.5, ds_max)
        elif k >= 5:
            ds *= 0.7
        if (lam - stop) * direction > 0:
            break
    return points
