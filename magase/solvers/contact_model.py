"""Contacts a Newton step will close, put into the step's quadratic model (semismooth Newton).

Hookean contact, U = k delta^2 / 2 for an overlap delta > 0, is invisible to the Hessian of a
pair that does not touch yet. A Newton step then drives surfaces that are closing (a slit
zipping shut, a cell folding onto itself) through each other; the line search cuts it short,
and the next step sees the one or two pairs that now touch. At the published S4 mesh a settle
took 358 steps for 408 contacts, about one contact per step.

Here the step is predicted first: pairs that do not touch now but overlap at the end of the
step are added to the model with their active branch, k/2 (delta0 - u . dq)^2 (delta0 < 0 their
gap, u the reduced coordinates' rate of separation), and the step is solved again, until no
new pair appears (a primal-dual active set iteration on the linearized problem). The result is
only a search direction: the line search uses the true energy, and convergence and stability are
judged on the true forces and Hessian, so a wrong prediction costs a step, never the answer.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..calculators.contact import Contact
from .hessian import calculator_terms

ROUNDS = 4  # predictions per step


class ClosingContacts:
    """The conservative Hookean contact terms of a calculator, for the step predictions."""

    def __init__(self, calc):
        self.terms = [t for t in calculator_terms(calc) if isinstance(t, Contact) and not t.dissipative]

    def __bool__(self):
        return bool(self.terms)

    def closing(self, now, trial, skip):
        """(i, j, k, gap delta0 <= 0, unit normal (x_i - x_j)/r at ``now``) of the pairs apart at
        ``now`` (N, 2) but overlapping at ``trial`` (N, 2), leaving out the (i, j) in ``skip``."""
        out = []
        for t in self.terms:
            pairs = t.nlist.pairs
            if not len(pairs):
                continue
            ij = t.idx[pairs]
            reach = t.rad[pairs].sum(1)
            k = t.kmat[t.setid[pairs[:, 0]], t.setid[pairs[:, 1]]]
            d0 = now[ij[:, 0]] - now[ij[:, 1]]
            r0 = np.hypot(d0[:, 0], d0[:, 1])
            d1 = trial[ij[:, 0]] - trial[ij[:, 1]]
            r1 = np.hypot(d1[:, 0], d1[:, 1])
            sel = np.flatnonzero((r0 >= reach) & (r1 < reach) & (k > 0) & (r0 > 0))
            for s in sel:
                key = (int(ij[s, 0]), int(ij[s, 1]))
                if key not in skip:
                    out.append((key[0], key[1], float(k[s]), float(reach[s] - r0[s]), d0[s] / r0[s]))
        return out

    @staticmethod
    def model(T, n_atoms, pairs):
        """(U (m, r) sparse, k (r,), delta0 (r,)): U's column = the pair's separation rate per
        reduced coordinate, T (2N, m) the atoms' displacement per coordinate."""
        r = len(pairs)
        i = np.array([p[0] for p in pairs], np.int64)
        j = np.array([p[1] for p in pairs], np.int64)
        nrm = np.array([p[4] for p in pairs], float).reshape(r, 2)
        rows = np.concatenate([2 * i, 2 * i + 1, 2 * j, 2 * j + 1])
        cols = np.tile(np.arange(r), 4)
        vals = np.concatenate([nrm[:, 0], nrm[:, 1], -nrm[:, 0], -nrm[:, 1]])
        E = sp.csc_matrix((vals, (rows, cols)), shape=(2 * n_atoms, r))
        U = (T.T @ E).tocsc()
        return U, np.array([p[2] for p in pairs]), np.array([p[3] for p in pairs])


def predicted_step(newton, H, g, pos, p, contacts, rounds=ROUNDS):
    """The step ``p`` re-solved with the contacts it would close in the model (module docstring);
    ``newton``: the :class:`~magase.solvers.exact.ExactNewton` (its coordinates, its factor of
    H + lam I and max_step). The added pairs' rank-r term is solved by the Woodbury identity with
    that factor (r solves at once), so a prediction costs no factorization. Returns (step, pairs added)."""
    co = newton.coords
    lu = newton.lu
    skip, T = set(), None
    Us, Zs, ks, ds = [], [], [], []
    y = -p  # (H + lam I)^-1 g
    for _ in range(rounds):
        big = co.fmax(p)  # predicted where the step will end: clipped to max_step as the solver clips it
        trial = co.move(pos, p * min(1.0, newton.max_step / big) if big > 0 else p)[:, :2]
        new = contacts.closing(pos, trial, skip)
        if not new:
            break
        if T is None:
            T = co.tangent(pos)
        U, k, d0 = contacts.model(T, len(pos), new)
        Us.append(U)
        Zs.append(np.asarray(lu.solve(U.toarray())).reshape(U.shape))
        ks.append(k)
        ds.append(d0)
        skip.update((a[0], a[1]) for a in new)
        Ua = sp.hstack(Us).tocsc()
        k, d0 = np.concatenate(ks), np.concatenate(ds)
        # (A + U K U^T) x = g - U K d0, A = H + lam I factored: x = w - Z (K^-1 + U^T Z)^-1 U^T w,
        # w = A^-1 (g - U K d0), Z = A^-1 U
        Z = np.hstack(Zs)
        w = y - Z @ (k * d0)
        S = np.diag(1.0 / k) + Ua.T @ Z
        x = w - Z @ np.linalg.solve(S, Ua.T @ w)
        p = -x
    return p, len(skip)
