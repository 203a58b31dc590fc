"""Generalized coordinates: the one place that knows what may move, and how.

Every solver works in the reduced coordinates q built here from the atoms'
constraints:

* a free atom: (x, y), 2 coordinates (FixPlanar keeps z out);
* a rigid body (FixRigid): (cx, cy, L theta) restricted by its ``dof``, with L
  its radius of gyration, so every coordinate is in mm and every generalized
  force in N (a torque counts as tau / L);
* a :class:`~magase.grips.Grip` that holds its atoms: no coordinate (their
  place is prescribed, and moved by a protocol); a roller grip: one
  coordinate per atom along its line; a grip that moves its set together
  along a line: one shared coordinate (a clamp on a slide). A grip on rigid
  atoms must hold whole bodies;
* ASE's FixAtoms: held.

A constraint declares how it holds atoms through ``coordinate_rules()``
(Grip, FixPlanar); anything else is refused by name. Coordinates are
*incremental*: :meth:`Coordinates.move` applies a step p to given positions
(atoms linearly, bodies placed exactly from their reference shape), so held
and prescribed atoms stay exactly where the constraints put them.
:meth:`tangent` is the Jacobian d x / d q (2N x m) at given positions,
:meth:`generalized_force` is T^T f, and ``rows`` groups the coordinates of one
atom, grip or body, so ``fmax`` means the same for all of them.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from ase.constraints import FixAtoms

from ..constraints import FixPlanar, FixRigid
from ..errors import ParameterError


def constraint_rules(con, atoms):
    """[(kind, indices, direction or None, name)] for a constraint; kind: fixed, line, shared."""
    if hasattr(con, "coordinate_rules"):
        return con.coordinate_rules(atoms)
    if isinstance(con, FixAtoms):
        return [("fixed", np.asarray(con.index, np.int64).reshape(-1), None, "FixAtoms")]
    raise ParameterError(f"constraint {type(con).__name__}: the solvers' generalized coordinates do not know "
                         "how it holds atoms; supported: FixRigid, FixPlanar, magase.Grip, FixAtoms")


class Coordinates:
    """Reduced coordinates of ``atoms`` (module docstring).

    Attributes: ``m`` coordinates; ``rows`` (m,) row of each coordinate and
    ``slots`` (m,) its place 0-2 in that row (ASE's (R, 3) layout for filters);
    ``n_rows``; ``free`` atoms with (x, y); ``fix`` the FixRigid or None; ``L`` (K,) mm.
    """

    def __init__(self, atoms):
        self.atoms = atoms
        n = len(atoms)
        self.n = n
        fixes = [c for c in atoms.constraints if isinstance(c, FixRigid)]
        if len(fixes) > 1:
            raise ParameterError("the solvers support one FixRigid constraint per Atoms, got "
                                 f"{len(fixes)}; merge the bodies into one FixRigid")
        self.fix = fixes[0] if fixes else None
        b = self.fix.bodies if self.fix is not None else None
        self.K = b.n_bodies if b is not None else 0
        body = b.body if b is not None else np.full(n, -1, np.int64)
        names = self.fix.names if self.fix is not None else []
        if self.K:
            W = np.bincount(b.body_of, weights=b.w, minlength=self.K)
            I = np.bincount(b.body_of, weights=b.w * (b.ref**2).sum(1), minlength=self.K)
            self.L = np.sqrt(np.where(I > 0, I / W, 1.0))
            counts = np.bincount(body[body >= 0], minlength=self.K)
        else:
            self.L = np.zeros(0)

        claimed = np.zeros(n, bool)
        held_by = {}
        body_held = np.zeros(self.K, bool)
        lin = []  # (atom indices, direction (2,)) per linear coordinate
        for con in atoms.constraints:
            if isinstance(con, (FixRigid, FixPlanar)):  # bodies below; z is not a planar coordinate
                continue
            for kind, idx, d, name in constraint_rules(con, atoms):
                idx = np.asarray(idx, np.int64)
                twice = idx[claimed[idx]]
                if twice.size:
                    raise ParameterError(f"atom {int(twice[0])} is held by {name} and by {held_by[int(twice[0])]}; "
                                         "an atom may be held by one grip only")
                claimed[idx] = True
                held_by.update({int(i): name for i in idx})
                ks = np.unique(body[idx][body[idx] >= 0])
                for k in ks:
                    got = int((body[idx] == k).sum())
                    if got != counts[k]:
                        raise ParameterError(f"{name}: holds {got} of the {counts[k]} atoms of rigid body "
                                             f"{names[k]!r}; a grip must hold a whole body or none of it")
                    moves = kind != "fixed" or np.any(np.asarray(getattr(con, "displacement", 0.0)) != 0)
                    if moves and (self.fix.tmask[k] != 2 or self.fix.rmask[k] != 1):
                        # FixRigid would undo the grip's move: the body stays put, silently
                        raise ParameterError(f"{name}: moves rigid body {names[k]!r}, whose FixRigid dof restricts "
                                             "it; the two constraints fight and the body would not move: set "
                                             f"its dof to 'free' (fix.set_dof({names[k]!r}, 'free'))")
                if kind == "fixed":
                    body_held[ks] = True
                elif kind == "line":
                    if ks.size:
                        raise ParameterError(f"{name}: a roller (each atom on its own line) cannot hold rigid "
                                             f"body {names[ks[0]]!r}; use rigid=True to slide the body as a whole")
                    lin += [(np.array([i]), d) for i in idx]
                elif kind == "shared":
                    body_held[ks] = True  # its translation is the shared coordinate, no rotation
                    lin.append((idx, d))
                else:
                    raise ParameterError(f"{name}: unknown coordinate rule {kind!r}")
        inbody = body >= 0
        self.free = np.flatnonzero(~claimed & ~inbody)
        nf = self.free.size

        rows_r, rows_c, rows_v = [2 * self.free, 2 * self.free + 1], [2 * np.arange(nf), 2 * np.arange(nf) + 1], \
            [np.ones(nf), np.ones(nf)]
        row = [np.repeat(np.arange(nf), 2)]
        slot = [np.tile([0, 1], nf)]
        j, r = 2 * nf, nf
        for idx, d in lin:
            rows_r += [2 * idx, 2 * idx + 1]
            rows_c += [np.full(idx.size, j)] * 2
            rows_v += [np.full(idx.size, d[0]), np.full(idx.size, d[1])]
            row.append([r])
            slot.append([0])
            j, r = j + 1, r + 1
        self.n_linear = j
        # bodies: allowed directions in (cx, cy, L theta)
        bk, bv = [], []
        for k in range(self.K):
            if body_held[k]:
                continue
            t, dd, rot = self.fix.tmask[k], self.fix.tdir[k], self.fix.rmask[k]
            dirs = []
            if t == 2:
                dirs += [((1.0, 0.0, 0.0), 0), ((0.0, 1.0, 0.0), 1)]
            elif t == 1:
                dirs.append(((dd[0], dd[1], 0.0), 0))
            if rot:
                dirs.append(((0.0, 0.0, 1.0), 2))
            if not dirs:
                continue
            for v, s in dirs:
                bk.append(k)
                bv.append(v)
                row.append([r])
                slot.append([s])
            r += 1
        self.body_k = np.array(bk, np.int64)
        self.body_v = np.array(bv, float).reshape(-1, 3)
        self.m = self.n_linear + len(bk)
        self.rows = np.concatenate([np.asarray(x, np.int64) for x in row]) if row else np.zeros(0, np.int64)
        self.slots = np.concatenate([np.asarray(x, np.int64) for x in slot]) if slot else np.zeros(0, np.int64)
        self.n_rows = int(r)
        self.A = sp.csr_matrix((np.concatenate(rows_v), (np.concatenate(rows_r), np.concatenate(rows_c))),
                               shape=(2 * n, self.m))
        # per body: translation that the linear coordinates give it (shared grips), (2K, m)
        if self.K:
            w = np.zeros(n)
            w[b.order] = b.w / np.bincount(b.body_of, weights=b.w)[b.body_of]
            M = sp.csr_matrix((np.r_[w[b.order], w[b.order]],
                               (np.r_[2 * b.body_of, 2 * b.body_of + 1], np.r_[2 * b.order, 2 * b.order + 1])),
                              shape=(2 * self.K, 2 * n))
            self._body_shift = (M @ self.A).tocsr()
        self.magnets = np.flatnonzero(np.abs(atoms.arrays.get("dipole", np.zeros((n, 3)))).sum(1) > 0)
        self._tan = None  # tangent()'s gathered body atoms

    # ------------------------------------------------------------ geometry
    def positions(self):
        """Current planar positions (N, 2), C-contiguous."""
        return np.ascontiguousarray(self.atoms.positions[:, :2])

    def tangent(self, pos):
        """Sparse T (2N, m): atom displacements per unit of each coordinate at ``pos`` (N, 2)."""
        if not self.body_k.size:
            return self.A
        if self._tan is None:  # which atoms each body coordinate moves: fixed, so gathered once
            b = self.fix.bodies
            idx = [b.order[b.starts[k]:b.starts[k + 1]] for k in self.body_k]
            atom = np.concatenate(idx)
            j = np.repeat(np.arange(self.body_k.size), [i.size for i in idx])
            self._tan = (atom, j, np.r_[2 * atom, 2 * atom + 1], np.r_[self.n_linear + j, self.n_linear + j])
        atom, j, rows, cols = self._tan
        c, _ = self.fix.bodies.poses(pos)
        k = self.body_k[j]
        v = self.body_v[j]
        rel = pos[atom] - c[k]
        vals = np.r_[v[:, 0] - v[:, 2] * rel[:, 1] / self.L[k], v[:, 1] + v[:, 2] * rel[:, 0] / self.L[k]]
        B = sp.csr_matrix((vals, (rows, cols)), shape=(2 * self.n, self.m))
        return (self.A + B).tocsr()

    def body_jacobian(self):
        """Sparse (3K, m): body poses (cx, cy, L theta) per unit of each coordinate."""
        rows, cols, vals = [], [], []
        if self.K and self.n_linear:
            S = self._body_shift.tocoo()  # rows 2k + a -> pose row 3k + a
            rows.append(3 * (S.row // 2) + S.row % 2)
            cols.append(S.col)
            vals.append(S.data)
        for j, (k, v) in enumerate(zip(self.body_k, self.body_v)):
            for a in range(3):
                if v[a]:
                    rows.append([3 * k + a])
                    cols.append([self.n_linear + j])
                    vals.append([v[a]])
        if not rows:
            return sp.csr_matrix((3 * self.K, self.m))
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(3 * self.K, self.m))

    def move(self, pos0, p):
        """Positions (N, 3) after the step p (m,) from planar positions ``pos0`` (N, 2)."""
        new = np.zeros((self.n, 3))
        new[:, 2] = self.atoms.positions[:, 2]
        new[:, :2] = pos0 + (self.A @ p).reshape(-1, 2)
        if self.K:
            b = self.fix.bodies
            c, th = b.poses(pos0)
            c = c + (self._body_shift @ p).reshape(-1, 2) if self.n_linear else c
            if self.body_k.size:
                g = np.zeros((self.K, 3))
                np.add.at(g, self.body_k, self.body_v * p[self.n_linear:, None])
                c = c + g[:, :2]
                th = th + g[:, 2] / self.L
            b.place(new, c, th)
        return new

    def set(self, pos3):
        """Put the atoms at ``pos3`` (N, 3) as the coordinates made them (constraints already met)."""
        self.atoms.set_positions(pos3, apply_constraint=False)

    def restore(self, pos):
        """Put the atoms back at planar positions ``pos`` (N, 2), bodies rebuilt exactly."""
        self.set(self.move(pos, np.zeros(self.m)))

    # ------------------------------------------------------------ forces
    def generalized_force(self, f, pos):
        """(m,) T^T f for raw atom forces f (N, 2+) at positions ``pos`` (N, 2): N, and tau / L on rotations."""
        f2 = np.ascontiguousarray(f[:, :2])
        out = self.A.T @ f2.reshape(-1)
        if self.body_k.size:
            b = self.fix.bodies
            c, _ = b.poses(pos)
            r = pos[b.order] - c[b.body_of]
            fo = f2[b.order]
            F = np.zeros((self.K, 3))
            np.add.at(F, b.body_of, np.c_[fo, r[:, 0] * fo[:, 1] - r[:, 1] * fo[:, 0]])
            F[:, 2] /= self.L
            out[self.n_linear:] = (F[self.body_k] * self.body_v).sum(1)
        return out

    def row_norms(self, g):
        """Norm of a generalized vector per row (atom, grip, body) (n_rows,)."""
        return np.sqrt(np.bincount(self.rows, weights=g * g, minlength=self.n_rows))

    def fmax(self, g):
        """Largest row norm of the generalized vector g (N for forces, mm for steps)."""
        return float(self.row_norms(g).max(initial=0.0))

    def forces(self):
        """Generalized force (m,) of the atoms' calculator at the current positions."""
        return self.generalized_force(self.atoms.get_forces(apply_constraint=False), self.positions())

    def overlapping_magnets(self, pos=None):
        """(atom i, atom j, distance mm) of two magnets of different bodies closer than the mean of their
        bodies' radii of gyration -- bodies that have passed into each other (nothing in the model
        stops point dipoles from meeting but contact) -- or None."""
        mags = self.magnets
        if mags.size < 2 or not self.K:
            return None
        from scipy.spatial import cKDTree

        pos = self.positions() if pos is None else pos
        k = self.fix.bodies.body[mags]
        p = np.ascontiguousarray(pos[mags, :2])
        # candidate pairs within the largest limit from a k-d tree: the all-pairs table was
        # O(magnets^2) memory (3 GB for 1e4 magnets)
        ij = cKDTree(p).query_pairs(float(self.L[k].max()), output_type="ndarray")
        if not len(ij):
            return None
        i, j = ij[:, 0], ij[:, 1]
        d = np.sqrt(((p[i] - p[j]) ** 2).sum(-1))
        bad = np.flatnonzero((d < 0.5 * (self.L[k[i]] + self.L[k[j]])) & (k[i] != k[j]))
        if not bad.size:
            return None
        first = bad[np.lexsort((j[bad], i[bad]))[0]]  # the first pair in row order, as before
        return int(mags[i[first]]), int(mags[j[first]]), float(d[first])

    def field(self, v, pos=None):
        """Atom displacements (N, 2) of a generalized vector v (m,), linearized at ``pos``."""
        pos = self.positions() if pos is None else pos
        return (self.tangent(pos) @ v).reshape(-1, 2)
