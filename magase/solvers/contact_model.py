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
Node-on-segment contact (:mod:`magase.calculators.segment_contact`) is predicted the same way,
each node and edge a pair whose separation is the node's distance to the edge (its vertices'
subtractions are left out of the prediction).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..calculators.contact import Contact
from ..calculators.segment_contact import SegmentContact, _grad_hess, segment_distances
from .hessian import calculator_terms

ROUNDS = 4  # predictions per step


class ClosingContacts:
    """The conservative contact terms of a calculator (disks, node on segment), for the step predictions."""

    def __init__(self, calc):
        self.terms = [t for t in calculator_terms(calc)
                      if (isinstance(t, Contact) and not t.dissipative) or isinstance(t, SegmentContact)]

    def __bool__(self):
        return bool(self.terms)

    def closing(self, now, trial, skip):
        """The contacts apart at ``now`` (N, 2) but overlapping at ``trial`` (N, 2), leaving out the keys
        in ``skip``: (key, k, gap delta0 <= 0, rows, rate) each, ``rate`` the separation's derivative
        along the 2N coordinates ``rows`` at ``now`` (a pair of disks: +-(x_i - x_j)/r; a node on an
        edge: the gradient of its distance over the node and the edge's ends)."""
        out = []
        for t in self.terms:
            out += self._segments(t, now, trial, skip) if isinstance(t, SegmentContact) else \
                self._disks(t, now, trial, skip)
        return out

    @staticmethod
    def _disks(t, now, trial, skip):
        out = []
        pairs = t.nlist.pairs
        if not len(pairs):
            return out
        ij = t.idx[pairs]
        reach = t.rad[pairs].sum(1)
        k = t.kmat[t.setid[pairs[:, 0]], t.setid[pairs[:, 1]]]
        d0 = now[ij[:, 0]] - now[ij[:, 1]]
        r0 = np.hypot(d0[:, 0], d0[:, 1])
        d1 = trial[ij[:, 0]] - trial[ij[:, 1]]
        r1 = np.hypot(d1[:, 0], d1[:, 1])
        sel = np.flatnonzero((r0 >= reach) & (r1 < reach) & (k > 0) & (r0 > 0))
        for s in sel:
            i, j = int(ij[s, 0]), int(ij[s, 1])
            if (i, j) not in skip:
                u = d0[s] / r0[s]
                out.append(((i, j), float(k[s]), float(reach[s] - r0[s]), [2 * i, 2 * i + 1, 2 * j, 2 * j + 1],
                            [u[0], u[1], -u[0], -u[1]]))
        return out

    @staticmethod
    def _segments(t, now, trial, skip):
        out = []
        cq, ca, cb, ch, ck = t._table(now)[:5]
        if not cq.size:
            return out
        d0, d1 = segment_distances(now, cq, ca, cb), segment_distances(trial, cq, ca, cb)
        for s in np.flatnonzero((d0 >= ch) & (d1 < ch) & (ck > 0)):
            q, a, b = int(cq[s]), int(ca[s]), int(cb[s])
            if (q, a, b) not in skip:
                _, g, _ = _grad_hess(now, q, a, b, False)
                out.append(((q, a, b), float(ck[s]), float(ch[s] - d0[s]),
                            [2 * q, 2 * q + 1, 2 * a, 2 * a + 1, 2 * b, 2 * b + 1], list(g)))
        return out

    @staticmethod
    def model(T, n_atoms, contacts):
        """(U (m, r) sparse, k (r,), delta0 (r,)): U's column = the contact's separation rate per
        reduced coordinate, T (2N, m) the atoms' displacement per coordinate."""
        rows = np.concatenate([np.asarray(c[3], np.int64) for c in contacts])
        cols = np.concatenate([np.full(len(c[3]), n, np.int64) for n, c in enumerate(contacts)])
        vals = np.concatenate([np.asarray(c[4], float) for c in contacts])
        E = sp.csc_matrix((vals, (rows, cols)), shape=(2 * n_atoms, len(contacts)))
        U = (T.T @ E).tocsc()
        return U, np.array([c[1] for c in contacts]), np.array([c[2] for c in contacts])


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
        skip.update(c[0] for c in new)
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
