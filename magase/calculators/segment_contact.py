"""Contact between boundary nodes and boundary segments: the disk contact without its washboard.

:class:`~magase.calculators.contact.Contact` (the paper's, LAMMPS GRANULAR) makes each boundary
node a disk whose diameter is its boundary edge. Two such rows of disks touching mesh like gears:
a node nests between two of the other surface's, 0.13 of an edge deeper than on top of one, so
surfaces sliding over each other climb and fall 0.027 mm every 0.2 mm at the S4 chain's mesh
(lc 0.2) and the energy has a local minimum per nest. That corrugation is the mesh's, not the
elastomer's, and it is what keeps an exact Newton step short where faces slide (docs/results.md, S4).

Here each boundary node q is pushed off the other surface's polyline instead. Its overlap with a
boundary edge is h - d, with d the distance from q to the edge (the closest point clamped to
the ends) and h = r_q + r_e the stand-off: r_q its contact radius (half its longer boundary
edge, as the disks'), r_e one radius for every edge (the median contact radius), so two flat
faces in registry stand apart as the disks do. Summed over q's edges, the overlap at a vertex
would count twice (in the wedge outside a convex corner both edges' closest point is the
vertex), so each vertex two of q's edges share is subtracted once::

    U = sum_edges 1/2 k' (h - d_qe)^2_+  -  sum_vertices 1/2 k' (h - |q - v|)^2_+,   k' = k / 2

Every edge and vertex stands off by the same h, so the subtraction cancels the second count
exactly: over a flat or convex face U is 1/2 k' (h - distance to the face)^2, and U >= 0
everywhere (each vertex is dominated by either of its edges). Every node of both faces is
such a q, so two faces pressed together carry k delta per node pair, as the disks do (hence
k / 2). Each piece is C1 (the clamped distance is C1 across an edge's ends), so U is: a node
sliding along a face keeps one edge for the edge's length, over which d is the distance to a
line and the step's quadratic model is the energy's, and crosses a vertex with a jump in
curvature only. (Taking only the deepest edge instead, max over edges, has a kink in the
gradient where two edges tie: the S4 chain's coarse settle stopped at fmax 1.2e-5 N, its
tolerance 1e-5 N, after its 500 steps.)

Which nodes and edges may touch: the sets, stiffnesses and exclusions of :class:`Contact`
(bonded nodes and nodes sharing a triangle never touch; an edge is left out for a node bonded to,
or sharing a triangle with, either of its ends); an edge's ends must be in one set. Conservative
only (no damping, no friction); numba only: LAMMPS has no such pair style, and the LAMMPS
calculator refuses it.
"""
from __future__ import annotations

import numba
import numpy as np

from ..errors import NonFiniteError, ParameterError
from .base import Term
from .contact import Contact
from .neighbors import VerletList
from .walls import check_size


@numba.njit(cache=True)
def _branch(pos, q, a, b):
    """(distance, t) from node q to segment (a, b): t in (0, 1) the closest point's parameter,
    t <= 0 / t >= 1 the closest point at a / b; distance -1 for a segment of zero length."""
    ex = pos[b, 0] - pos[a, 0]
    ey = pos[b, 1] - pos[a, 1]
    wx = pos[q, 0] - pos[a, 0]
    wy = pos[q, 1] - pos[a, 1]
    L2 = ex * ex + ey * ey
    if L2 == 0.0:
        return -1.0, 0.0
    t = (wx * ex + wy * ey) / L2
    if t <= 0.0:
        return np.sqrt(wx * wx + wy * wy), t
    if t >= 1.0:
        vx = pos[q, 0] - pos[b, 0]
        vy = pos[q, 1] - pos[b, 1]
        return np.sqrt(vx * vx + vy * vy), t
    return abs(wx * ey - wy * ex) / np.sqrt(L2), t


@numba.njit(cache=True)
def segment_distances(pos, cq, ca, cb):
    """(P,) distance from node cq[c] to edge (ca[c], cb[c]) (-1 for an edge of zero length)."""
    out = np.empty(cq.size)
    for c in range(cq.size):
        out[c] = _branch(pos, cq[c], ca[c], cb[c])[0]
    return out


@numba.njit(cache=True)
def _grad_hess(pos, q, a, b, need_hess):
    """Distance d from q to segment (a, b), its gradient (6,) over (q, a, b) and, if asked, its
    Hessian (6, 6). Interior: d = |w x e| / |e| with w = q - a, e = b - a; at an end, |q - end|."""
    g = np.zeros(6)
    H = np.zeros((6, 6))
    d, t = _branch(pos, q, a, b)
    if t <= 0.0 or t >= 1.0:
        v = a if t <= 0.0 else b
        k = 2 if t <= 0.0 else 4  # the end's slot in (q, a, b)
        ux = (pos[q, 0] - pos[v, 0]) / d
        uy = (pos[q, 1] - pos[v, 1]) / d
        u = (ux, uy)
        for i in range(2):
            g[i] = u[i]
            g[k + i] = -u[i]
        if need_hess:
            for i in range(2):
                for j in range(2):
                    h = ((1.0 if i == j else 0.0) - u[i] * u[j]) / d
                    H[i, j] = h
                    H[k + i, k + j] = h
                    H[i, k + j] = -h
                    H[k + i, j] = -h
        return d, g, H
    wx = pos[q, 0] - pos[a, 0]
    wy = pos[q, 1] - pos[a, 1]
    ex = pos[b, 0] - pos[a, 0]
    ey = pos[b, 1] - pos[a, 1]
    s = wx * ey - wy * ex
    sg = 1.0 if s >= 0.0 else -1.0
    L = np.sqrt(ex * ex + ey * ey)
    # over y = (wx, wy, ex, ey): d = sg s / L
    ds = np.array([ey, -ex, -wy, wx])
    dL = np.array([0.0, 0.0, ex / L, ey / L])
    gy = sg * (ds / L - s * dL / (L * L))
    # y = A x, x = (q, a, b): w = q - a, e = b - a
    A = np.zeros((4, 6))
    A[0, 0] = A[1, 1] = 1.0
    A[0, 2] = A[1, 3] = -1.0
    A[2, 2] = A[3, 3] = -1.0
    A[2, 4] = A[3, 5] = 1.0
    g[:] = A.T @ gy
    if need_hess:
        d2s = np.zeros((4, 4))
        d2s[0, 3] = d2s[3, 0] = 1.0
        d2s[1, 2] = d2s[2, 1] = -1.0
        d2L = np.zeros((4, 4))
        for i in range(2):
            for j in range(2):
                d2L[2 + i, 2 + j] = ((1.0 if i == j else 0.0) - dL[2 + i] * dL[2 + j]) / L
        Hy = np.zeros((4, 4))
        for i in range(4):
            for j in range(4):
                Hy[i, j] = sg * (d2s[i, j] / L - (ds[i] * dL[j] + dL[i] * ds[j]) / (L * L)
                                 + 2.0 * s * dL[i] * dL[j] / (L * L * L) - s * d2L[i, j] / (L * L))
        H[:, :] = A.T @ Hy @ A
    return d, g, H


@numba.njit(cache=True)
def _radial(pos, q, v):
    """Distance |q - v| and its gradient (4,) over (q, v); (0, zeros) where they coincide."""
    dx = pos[q, 0] - pos[v, 0]
    dy = pos[q, 1] - pos[v, 1]
    r = np.sqrt(dx * dx + dy * dy)
    g = np.zeros(4)
    if r > 0.0:
        g[0], g[1], g[2], g[3] = dx / r, dy / r, -dx / r, -dy / r
    return r, g


@numba.njit(cache=True)
def segment_energy(pos, cq, ca, cb, ch, ck, vq, vv, vh, vk, forces):
    """Energy (mJ) of the edge candidates (q, a, b; stand-off h, stiffness k') minus the vertex
    candidates (q, v), forces added into ``forces`` (N, 2); returns (energy, net touching
    node-edge contacts, largest overlap mm)."""
    e = 0.0
    count = 0
    worst = 0.0
    for c in range(cq.size):
        q, a, b = cq[c], ca[c], cb[c]
        d, t = _branch(pos, q, a, b)
        if d <= 0.0 or d >= ch[c]:  # apart, or on the segment (no direction to push along)
            continue
        d, gr, _ = _grad_hess(pos, q, a, b, False)
        delta = ch[c] - d
        e += 0.5 * ck[c] * delta * delta
        f = ck[c] * delta  # -dU/dd: pushes d up
        atoms = (q, a, b)
        for s in range(3):
            forces[atoms[s], 0] += f * gr[2 * s]
            forces[atoms[s], 1] += f * gr[2 * s + 1]
        count += 1
        worst = max(worst, delta)
    for c in range(vq.size):
        q, v = vq[c], vv[c]
        r, gr = _radial(pos, q, v)
        if r <= 0.0 or r >= vh[c]:
            continue
        delta = vh[c] - r
        e -= 0.5 * vk[c] * delta * delta
        f = -vk[c] * delta
        forces[q, 0] += f * gr[0]
        forces[q, 1] += f * gr[1]
        forces[v, 0] += f * gr[2]
        forces[v, 1] += f * gr[3]
        count -= 1
    return e, count, worst


@numba.njit(cache=True)
def segment_hessian(pos, cq, ca, cb, ch, ck, vq, vv, vh, vk, gauss_newton=False):
    """COO triplets (rows, cols, vals) in the 2N coordinates of the energy's Hessian:
    k' (grad d grad d^T - delta Hess d) over (q, a, b) for each touching edge, minus the same over
    (q, v) for each touching vertex. ``gauss_newton``: the curvature terms (delta Hess d) dropped,
    k' (sum over edges - sum over vertices) of grad d grad d^T; a vertex's term cancels that of the
    edge whose nearest point it is, so each node's part is positive semidefinite where the energy's
    counting is exact (a flat or convex face)."""
    gn = 0.0 if gauss_newton else 1.0
    n = 0
    for c in range(cq.size):
        d, t = _branch(pos, cq[c], ca[c], cb[c])
        if 0.0 < d < ch[c]:
            n += 36
    for c in range(vq.size):
        r, _ = _radial(pos, vq[c], vv[c])
        if 0.0 < r < vh[c]:
            n += 16
    rows = np.empty(n, np.int64)
    cols = np.empty(n, np.int64)
    vals = np.empty(n)
    p = 0
    for c in range(cq.size):
        q, a, b = cq[c], ca[c], cb[c]
        d, t = _branch(pos, q, a, b)
        if not 0.0 < d < ch[c]:
            continue
        d, gr, H = _grad_hess(pos, q, a, b, True)
        delta = ch[c] - d
        k = ck[c]
        dof = np.array([2 * q, 2 * q + 1, 2 * a, 2 * a + 1, 2 * b, 2 * b + 1])
        for i in range(6):
            for j in range(6):
                rows[p] = dof[i]
                cols[p] = dof[j]
                vals[p] = k * (gr[i] * gr[j] - gn * delta * H[i, j])
                p += 1
    for c in range(vq.size):
        q, v = vq[c], vv[c]
        r, gr = _radial(pos, q, v)
        if not 0.0 < r < vh[c]:
            continue
        delta = vh[c] - r
        k = vk[c]
        u = (gr[0], gr[1])
        dof = np.array([2 * q, 2 * q + 1, 2 * v, 2 * v + 1])
        for i in range(4):
            for j in range(4):
                # Hess r over (q, v): +-(I - u u^T) / r
                sgn = 1.0 if (i < 2) == (j < 2) else -1.0
                hr = sgn * ((1.0 if i % 2 == j % 2 else 0.0) - u[i % 2] * u[j % 2]) / r
                rows[p] = dof[i]
                cols[p] = dof[j]
                vals[p] = -k * (gr[i] * gr[j] - gn * delta * hr)
                p += 1
    return rows, cols, vals


@numba.njit(cache=True)
def segment_candidates(pairs, idx, seg_start, seg_list, seg_a, seg_b, excl, m):
    """(query, segment) candidates from the node pairs (local) of the neighbour list: each node of
    a pair against the edges at the other; leaves out an edge that has the query node as an end,
    or an end excluded with it (``excl``: sorted keys a * m + b, a < b). Sorted by query, unique."""
    out = np.empty(4 * pairs.shape[0] + 16, np.int64)
    n = 0
    E = seg_a.size
    for p in range(pairs.shape[0]):
        for side in range(2):
            q = pairs[p, side]
            j = pairs[p, 1 - side]
            for s in range(seg_start[j], seg_start[j + 1]):
                e = seg_list[s]
                ok = True
                for end in (seg_a[e], seg_b[e]):
                    if end == q:
                        ok = False
                        break
                    lo, hi = min(q, end), max(q, end)
                    key = lo * m + hi
                    k = np.searchsorted(excl, key)
                    if k < excl.size and excl[k] == key:
                        ok = False
                        break
                if ok:
                    if n == out.size:
                        bigger = np.empty(2 * out.size, np.int64)
                        bigger[:n] = out[:n]
                        out = bigger
                    out[n] = q * E + e
                    n += 1
    return np.unique(out[:n])


class SegmentContact(Term):
    """Node-on-segment contact between boundary nodes and boundary edges (module docstring).

    stiffness, groups, radius, skin : as :class:`~magase.calculators.contact.Contact` (k in N/mm per
        node pair: each node of two touching faces gets k / 2).
    """

    hessian_kind = "atoms"
    dissipative = False
    needs_velocities = False
    step_gauss_newton = True  # the Newton step may drop the overlaps' curvature (solvers/exact.py)

    def __init__(self, stiffness, groups=None, radius=None, skin=None, name="contact"):
        self.name = name
        # the node sets, their stiffnesses and exclusions are Contact's: one rule for who may touch
        self._nodes = Contact(stiffness, groups=groups, radius=radius, skin=skin, name=name)
        self._results = {}

    def bind(self, model):
        nodes = self._nodes
        nodes.bind(model)
        self.idx, self.rad, self.setid, self.kmat = nodes.idx, nodes.rad, nodes.setid, nodes.kmat
        m = self.idx.size
        local = np.full(len(model.positions), -1, np.int64)
        local[self.idx] = np.arange(m)
        be = np.asarray(getattr(model, "boundary_edges", np.zeros((0, 2))), np.int64).reshape(-1, 2)
        le = local[be] if be.size else np.zeros((0, 2), np.int64)
        le = le[(le >= 0).all(1)]
        allow = self.kmat > 0
        mixed = np.flatnonzero(self.setid[le[:, 0]] != self.setid[le[:, 1]])
        if mixed.size:
            a, b = self.idx[le[mixed[0]]]
            raise ParameterError(f"{self.name}: boundary edge ({a}, {b}) joins nodes of sets "
                                 f"{nodes.set_names[self.setid[le[mixed[0], 0]]]!r} and "
                                 f"{nodes.set_names[self.setid[le[mixed[0], 1]]]!r}; segment contact needs "
                                 "each edge within one set (its stiffness is one along it)")
        if not len(le):
            raise ParameterError(f"{self.name}: segment contact needs boundary edges between contact nodes; "
                                 "the model has none (model.boundary_edges)")
        self.seg = np.ascontiguousarray(le)
        inc = np.concatenate([le[:, 0], le[:, 1]])
        order = np.argsort(inc, kind="stable")
        self.seg_list = np.ascontiguousarray(np.concatenate([np.arange(len(le))] * 2)[order])
        self.seg_start = np.zeros(m + 1, np.int64)
        np.add.at(self.seg_start, inc + 1, 1)
        self.seg_start = np.cumsum(self.seg_start)
        rmax = float(self.rad.max())
        # one radius for every edge: a vertex's two edges and the vertex itself stand off alike, so
        # the vertex's subtraction cancels the overlap its two edges both count, exactly
        self.edge_radius = float(np.median(self.rad))
        # a node within h of an edge is within r_q + r_j + 2 rmax of one of its ends j (L / 2 <= rmax)
        self.nlist = VerletList(self.idx, self.rad + rmax, self.setid, allow, nodes.nlist.body,
                                skin=nodes.nlist.skin)
        self.nlist.excl = nodes.nlist.excl  # Contact's exclusion keys (bonded, one triangle): one rule
        self.n_atoms = len(model.positions)
        self._table_pairs = None

    def _table(self, pos):
        """Candidate arrays for ``pos``: edges (q, a, b atoms, stand-off h, k') and the vertices
        (q, v, h, k') that two of q's candidate edges share, whose overlap is counted twice."""
        self.nlist.update(pos)
        pairs = self.nlist.pairs
        if self._table_pairs is not pairs:
            m, E = self.idx.size, len(self.seg)
            keys = segment_candidates(pairs, self.idx, self.seg_start, self.seg_list, self.seg[:, 0],
                                      self.seg[:, 1], self.nlist.excl, np.int64(m))
            q, e = keys // E, keys % E
            a, b = self.seg[e, 0], self.seg[e, 1]
            h = self.rad[q] + self.edge_radius
            k = 0.5 * self.kmat[self.setid[q], self.setid[a]]  # (a and b are in one set)
            # the ends of q's edges: an end two of them share is a vertex, subtracted once
            uk, cnt = np.unique(np.r_[q * m + a, q * m + b], return_counts=True)
            two = cnt == 2
            vq, vv = uk[two] // m, uk[two] % m
            c = np.ascontiguousarray
            self._tab = (c(self.idx[q]), c(self.idx[a]), c(self.idx[b]), c(h), c(k), c(self.idx[vq]),
                         c(self.idx[vv]), c(self.rad[vq] + self.edge_radius),
                         c(0.5 * self.kmat[self.setid[vq], self.setid[vv]]))
            self._table_pairs = pairs
        return self._tab

    def compute(self, state):
        pos = state.positions
        check_size(pos, self.n_atoms, self.name)
        e, count, worst = segment_energy(pos, *self._table(pos), state.forces)
        if not np.isfinite(e):
            raise NonFiniteError(f"{self.name}: energy is not finite ({e}); check the boundary nodes' positions")
        self._results = {f"{self.name}_count": int(count), f"{self.name}_max_overlap": float(worst)}
        return float(e)

    def results(self):
        return dict(self._results)

    def hessian(self, state, gauss_newton=False):
        return segment_hessian(state.positions, *self._table(state.positions), bool(gauss_newton))

    def stiffness(self, state):
        return self._nodes.stiffness(state)  # the same nodes and stiffnesses as the disks'

    def parameters(self):
        return {"kmat": getattr(self, "kmat", None), "idx": getattr(self, "idx", None),
                "rad": getattr(self, "rad", None), "setid": getattr(self, "setid", None),
                "segments": getattr(self, "seg", None)}

    def describe(self):
        return self._nodes.describe().replace(f"{self.name} (", f"{self.name} (node on segment, ", 1)
