"""Contact between boundary nodes treated as disks (paper Sec. 2.3, LAMMPS GRANULAR).

Each boundary node a is a disk of radius r_a (``model.radius``: half the longer
of its two boundary edges, so its *diameter* is that edge, as in the paper).
Two nodes closer than r_a + r_b overlap by delta = r_a + r_b - d and repel
(Hookean, as LAMMPS ``gran/hooke``)::

    U = 1/2 k delta^2,   F_n = k delta           (k in N/mm, per pair of node sets)

so force and energy go continuously to zero at the onset of contact. For MD
the term can add, as LAMMPS ``gran/hooke/history``,

* normal damping  -gamma_n m_eff v_n   (gamma_n in 1/ms, m_eff = m_a m_b / (m_a + m_b));
* tangential friction  -(k_t xi + gamma_t m_eff v_t), Coulomb-limited to
  mu |F_n|, with a history xi (mm) per contact: the tangential spring's
  stretch, accumulated from the relative tangential *displacement* of the two
  nodes since the previous evaluation, reset when the contact opens, and cut
  back to the Coulomb limit when the contact slips. The normal force
  (spring + damping) is never attractive.

History is advanced from positions, not from a time step: evaluating the same
positions twice adds nothing to it, and gives the same forces again (with the
same velocities). A rejected trial configuration (an optimizer's line search)
would still advance it, which is why dissipation is for MD only: set
``dissipative = False`` (the default when gamma_n = k_t = gamma_t = mu = 0) for
quasi-static minimization; then the term is conservative and ``energy`` is its
potential. The tangential springs' stored energy is reported separately.

Which nodes may touch: ``groups`` names node sets (by part name, body name or
explicit atom indices) and ``stiffness`` says which pairs of sets touch, e.g.
``Contact(1e3, groups={"case": ["C1", "C2"]})`` (S1) or
``Contact({("ela", "ela"): 50.0}, groups={"ela": "ela"})`` (S3, S4). Pairs in one
rigid body, bonded pairs and pairs sharing a triangle never interact.
"""
from __future__ import annotations

import numba
import numpy as np

from ..errors import NonFiniteError, ParameterError
from .base import Term, frozen
from .blocks import EMPTY, pair_triplets, radial_blocks
from .neighbors import VerletList
from .walls import check_positive, check_size, select_atoms


@numba.njit(cache=True)
def hooke_contact(pos, atoms, reach, stiff, forces):
    """Conservative Hookean contact; adds into ``forces`` (N, 2).

    atoms (P, 2): atom indices of each candidate pair; reach (P,) = r_a + r_b
    (mm); stiff (P,) k (N/mm). Per-pair tables, built once per list rebuild,
    spare the hot loop three indirections. Returns (energy mJ, number of
    touching pairs, largest overlap mm).
    """
    e = 0.0
    count = 0
    worst = 0.0
    for p in range(atoms.shape[0]):
        i = atoms[p, 0]
        j = atoms[p, 1]
        dx = pos[i, 0] - pos[j, 0]
        dy = pos[i, 1] - pos[j, 1]
        s = reach[p]
        d2 = dx * dx + dy * dy
        if d2 >= s * s or d2 == 0.0:  # coincident nodes: no direction to push along
            continue
        d = np.sqrt(d2)
        delta = s - d
        k = stiff[p]
        e += 0.5 * k * delta * delta
        f = k * delta / d
        forces[i, 0] += f * dx
        forces[i, 1] += f * dy
        forces[j, 0] -= f * dx
        forces[j, 1] -= f * dy
        count += 1
        worst = max(worst, delta)
    return e, count, worst


@numba.njit(cache=True)
def granular_contact(pos, vel, has_vel, xprev, has_prev, idx, rad, setid, kmat, mass, pairs, hist,
                     gamma_n, kt, gamma_t, mu, forces):
    """Hookean contact with normal damping and Coulomb friction with history.

    vel (N, 2) mm/ms (ignored unless has_vel); xprev (M, 2) node positions at
    the previous evaluation (ignored unless has_prev), overwritten with the
    current ones; hist (P,) tangential stretch per pair (mm), updated in place.
    Returns (elastic normal energy mJ, touching pairs, largest overlap mm,
    stored tangential energy mJ).
    """
    e = 0.0
    et = 0.0
    count = 0
    worst = 0.0
    for p in range(pairs.shape[0]):
        a = pairs[p, 0]
        b = pairs[p, 1]
        i = idx[a]
        j = idx[b]
        dx = pos[i, 0] - pos[j, 0]
        dy = pos[i, 1] - pos[j, 1]
        s = rad[a] + rad[b]
        d2 = dx * dx + dy * dy
        if d2 >= s * s or d2 == 0.0:
            hist[p] = 0.0  # the contact opened: friction starts afresh next time
            continue
        d = np.sqrt(d2)
        nx = dx / d
        ny = dy / d
        tx = -ny
        ty = nx
        delta = s - d
        k = kmat[setid[a], setid[b]]
        meff = mass[a] * mass[b] / (mass[a] + mass[b])
        vn = 0.0
        vt = 0.0
        if has_vel:
            vx = vel[i, 0] - vel[j, 0]
            vy = vel[i, 1] - vel[j, 1]
            vn = vx * nx + vy * ny
            vt = vx * tx + vy * ty
        e += 0.5 * k * delta * delta
        fn = max(k * delta - gamma_n * meff * vn, 0.0)
        ft = 0.0
        if mu > 0.0:
            if has_prev:
                ux = (pos[i, 0] - xprev[a, 0]) - (pos[j, 0] - xprev[b, 0])
                uy = (pos[i, 1] - xprev[a, 1]) - (pos[j, 1] - xprev[b, 1])
                hist[p] += ux * tx + uy * ty
            ft = -kt * hist[p] - gamma_t * meff * vt
            lim = mu * fn
            if abs(ft) > lim:
                ft = lim if ft > 0.0 else -lim
                # slip: shorten the spring so that it carries what the limit allows
                hist[p] = -(ft + gamma_t * meff * vt) / kt if kt > 0.0 else 0.0
            et += 0.5 * kt * hist[p] * hist[p]
        fx = fn * nx + ft * tx
        fy = fn * ny + ft * ty
        forces[i, 0] += fx
        forces[i, 1] += fy
        forces[j, 0] -= fx
        forces[j, 1] -= fy
        count += 1
        worst = max(worst, delta)
    for a in range(idx.size):
        xprev[a, 0] = pos[idx[a], 0]
        xprev[a, 1] = pos[idx[a], 1]
    return e, count, worst, et


@numba.njit(cache=True)
def carry_history(old_keys, old_hist, new_pairs, m):
    """History of ``new_pairs`` taken from the old list (sorted keys a * m + b); 0 for new pairs."""
    out = np.zeros(new_pairs.shape[0])
    if old_keys.size == 0:
        return out
    for p in range(new_pairs.shape[0]):
        key = new_pairs[p, 0] * m + new_pairs[p, 1]
        k = np.searchsorted(old_keys, key)
        if k < old_keys.size and old_keys[k] == key:
            out[p] = old_hist[k]
    return out


class Contact(Term):
    """Disk contact between boundary nodes (see the module docstring).

    stiffness : float or dict {(set, set): float}, N/mm
        Normal stiffness k (U = k delta^2 / 2). A float applies to every pair
        of ``groups`` (each group with itself included); a dict lists the
        pairs of sets that touch.
    groups : dict {set name: selector}, optional
        A selector is a part or body name, a list of them, or atom indices.
        Names select the boundary nodes (radius > 0) of those parts; indices
        must all have a radius > 0. Default: one set "boundary" of all nodes
        with radius > 0.
    damping : float, 1/ms      normal damping gamma_n (MD only).
    tangential_stiffness : float, N/mm    k_t.
    tangential_damping : float, 1/ms      gamma_t.
    friction : float           Coulomb coefficient mu (0: frictionless).
    radius : float or (N,) array, mm, optional   overrides ``model.radius``.
    skin : float, mm, optional   Verlet skin (default half the largest radius).
    """

    def __init__(self, stiffness, groups=None, damping=0.0, tangential_stiffness=0.0,
                 tangential_damping=0.0, friction=0.0, radius=None, skin=None, name="contact"):
        self.name = name
        if isinstance(stiffness, dict):
            self._pairs = {tuple(k): check_positive(v, f"{name}: stiffness of sets {tuple(k)}", "N/mm")
                           for k, v in stiffness.items()}
            self._k_all = None
        else:
            self._k_all = check_positive(stiffness, f"{name}: stiffness", "N/mm")
            self._pairs = None
        self.groups = groups
        self.gamma_n = check_positive(damping, f"{name}: damping", "1/ms", zero=True)
        self.kt = check_positive(tangential_stiffness, f"{name}: tangential_stiffness", "N/mm", zero=True)
        self.gamma_t = check_positive(tangential_damping, f"{name}: tangential_damping", "1/ms", zero=True)
        self.mu = check_positive(friction, f"{name}: friction", "(no unit)", zero=True)
        self._radius = radius
        self._skin = None if skin is None else check_positive(skin, f"{name}: skin", "mm")
        #: MD dissipation on/off; switch off for quasi-static minimization
        self.dissipative = bool(self.gamma_n or self.kt or self.gamma_t or self.mu)
        self._results = {}

    @property
    def needs_velocities(self):
        return self.dissipative

    # ------------------------------------------------------------ setup
    def bind(self, model):
        n = len(model.positions)
        rad = np.asarray(model.radius if self._radius is None else np.broadcast_to(self._radius, (n,)),
                         dtype=float)
        bad = np.flatnonzero(~(np.isfinite(rad) & (rad >= 0)))
        if bad.size:
            raise ParameterError(f"{self.name}: node {bad[0]} has contact radius {rad[bad[0]]} mm; "
                                 "expected a finite radius >= 0 (0 = not a contact node)")
        if self.groups is None and not (rad > 0).any():
            raise ParameterError(f"{self.name}: no node has a contact radius > 0 mm; expected boundary "
                                 "nodes with radii (model.radius or radius=)")
        groups = self.groups if self.groups is not None else {"boundary": np.flatnonzero(rad > 0)}
        names = list(groups)
        setof = np.full(n, -1, np.int64)
        for s, gname in enumerate(names):
            sel = groups[gname]
            by_name = isinstance(sel, str) or (len(sel) and all(isinstance(x, str) for x in sel))
            atoms = select_atoms(model, sel, f"{self.name}: set {gname!r}")
            if by_name:
                atoms = atoms[rad[atoms] > 0]
                if atoms.size == 0:
                    raise ParameterError(f"{self.name}: set {gname!r} ({sel!r}) has no boundary nodes "
                                         "(radius > 0); expected at least one")
            bad = atoms[~(np.isfinite(rad[atoms]) & (rad[atoms] > 0))]
            if bad.size:
                raise ParameterError(f"{self.name}: node {bad[0]} of set {gname!r} has contact radius "
                                     f"{rad[bad[0]]} mm; expected a finite radius > 0")
            twice = atoms[setof[atoms] >= 0]
            if twice.size:
                raise ParameterError(f"{self.name}: node {twice[0]} is in sets {names[setof[twice[0]]]!r} "
                                     f"and {gname!r}; expected each node in one set")
            setof[atoms] = s
        S = len(names)
        kmat = np.zeros((S, S))
        if self._pairs is None:
            kmat[:] = self._k_all
        else:
            for (g1, g2), k in self._pairs.items():
                for g in (g1, g2):
                    if g not in names:
                        raise ParameterError(f"{self.name}: stiffness names set {g!r}; sets are {names}")
                kmat[names.index(g1), names.index(g2)] = kmat[names.index(g2), names.index(g1)] = k
        idx = np.flatnonzero(setof >= 0)
        m = idx.size
        local = np.full(n, -1, np.int64)
        local[idx] = np.arange(m)
        # bonded pairs and pairs sharing a triangle never touch: their springs hold them apart
        tri = np.asarray(getattr(model, "triangles", np.zeros((0, 3))), np.int64).reshape(-1, 3)
        edges = np.concatenate([np.asarray(model.bonds, np.int64).reshape(-1, 2),
                                tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [0, 2]]])
        le = local[edges]
        le = le[(le >= 0).all(1)]
        body = np.asarray(model.body, np.int64)[idx]
        self.idx, self.rad, self.setid, self.kmat = idx, np.ascontiguousarray(rad[idx]), setof[idx], kmat
        self.mass = np.ascontiguousarray(np.asarray(model.masses, float)[idx])
        skin = self._skin if self._skin is not None else 0.5 * float(self.rad.max(initial=0.0))
        self.nlist = VerletList(idx, self.rad, self.setid, kmat > 0, body, le, skin=skin if skin > 0 else 1.0)
        self.set_names = names
        self.n_atoms = n
        # bound data is frozen: the neighbour list was built from it (kmat > 0 says which sets
        # touch), so an in-place edit would be silently half-applied; it raises instead
        self.idx, self.rad, self.setid, self.kmat, self.mass = (
            frozen(self.idx, np.int64), frozen(self.rad), frozen(self.setid, np.int64), frozen(kmat),
            frozen(self.mass))
        self.reset_history()

    def reset_history(self):
        """Forget all tangential springs (start of a new MD run)."""
        self._hist = np.zeros(len(self.nlist.pairs))
        self._hist_pairs = self.nlist.pairs
        self._xprev = np.zeros((self.idx.size, 2))
        self._table_pairs = None
        self._has_prev = False

    # ------------------------------------------------------------ evaluation
    def compute(self, state):
        pos = state.positions
        check_size(pos, self.n_atoms, self.name)
        rebuilt = self.nlist.update(pos)
        pairs = self.nlist.pairs
        if not self.dissipative:
            if rebuilt or self._table_pairs is not pairs:
                self._table = (np.ascontiguousarray(self.idx[pairs]), self.rad[pairs].sum(1),
                               self.kmat[self.setid[pairs[:, 0]], self.setid[pairs[:, 1]]])
                self._table_pairs = pairs
            e, count, worst = hooke_contact(pos, *self._table, state.forces)
            et = 0.0
        else:
            if rebuilt or self._hist_pairs is not pairs:
                m = np.int64(self.idx.size)
                old = self._hist_pairs[:, 0] * m + self._hist_pairs[:, 1]
                order = np.argsort(old)
                self._hist = carry_history(old[order], self._hist[order], pairs, m)
                self._hist_pairs = pairs
            vel = state.velocities
            has_vel = vel is not None
            e, count, worst, et = granular_contact(
                pos, vel if has_vel else self._xprev, has_vel, self._xprev, self._has_prev,
                self.idx, self.rad, self.setid, self.kmat, self.mass, pairs, self._hist,
                self.gamma_n, self.kt, self.gamma_t, self.mu, state.forces)
            self._has_prev = True
        if not np.isfinite(e):
            bad = self.idx[~np.isfinite(pos[self.idx]).all(1)]
            where = f"atom {bad[0]} at {pos[bad[0]]}" if bad.size else "a contact force"
            raise NonFiniteError(f"{self.name}: energy is not finite ({e}); check {where}")
        self._results = {f"{self.name}_count": int(count), f"{self.name}_max_overlap": float(worst),
                         f"{self.name}_tangential_energy": float(et)}
        return float(e)

    def results(self):
        return dict(self._results)

    @property
    def hessian_kind(self):
        # damping and friction depend on the path, not only on positions: no energy to differentiate
        return None if self.dissipative else "atoms"

    # the Newton step may drop the overlaps' curvature where the exact Hessian is indefinite
    # (solvers/exact.py): a step that overshoots into contact makes it, and the next undoes it
    step_gauss_newton = True

    def hessian(self, state, gauss_newton=False):
        """Pair blocks k [u u^T - (delta / r)(I - u u^T)]; ``gauss_newton``: k u u^T (the pressed
        pair's negative stiffness across the normal dropped)."""
        if self.dissipative:
            return super().hessian(state)
        self.nlist.update(state.positions)
        pairs = self.nlist.pairs
        ij = self.idx[pairs]
        reach = self.rad[pairs].sum(1)
        k = self.kmat[self.setid[pairs[:, 0]], self.setid[pairs[:, 1]]]
        d = state.positions[ij[:, 0]] - state.positions[ij[:, 1]]
        r = np.hypot(d[:, 0], d[:, 1])
        on = (r < reach) & (r > 0) & (k > 0)
        if not on.any():
            return EMPTY
        delta = reach[on] - r[on]  # U = k delta^2 / 2
        dU = np.zeros_like(delta) if gauss_newton else -k[on] * delta
        return pair_triplets(ij[on, 0], ij[on, 1], radial_blocks(d[on], r[on], dU, k[on]))

    def stiffness(self, state):
        # a boundary node touches at most a few others at once; 4 is generous in 2D
        out = np.zeros(len(state.positions))
        out[self.idx] = 4.0 * float(self.kmat.max()) if self.kmat.size else 0.0
        return out


    def parameters(self):
        return {"kmat": getattr(self, "kmat", None), "gamma_n": self.gamma_n, "kt": self.kt,
                "gamma_t": self.gamma_t, "mu": self.mu, "dissipative": self.dissipative,
                "idx": getattr(self, "idx", None), "rad": getattr(self, "rad", None),
                "setid": getattr(self, "setid", None), "mass": getattr(self, "mass", None)}

    def describe(self):
        k = self._k_all if self._pairs is None else {f"{a}-{b}": v for (a, b), v in self._pairs.items()}
        sets = sorted(self.groups) if self.groups is not None else ["boundary"]
        k = f"{k:g} N/mm" if not isinstance(k, dict) else f"{k} N/mm"
        return f"{self.name} ({k}, sets {sets}{', dissipative' if self.dissipative else ''})"

    def __repr__(self):
        k = self._k_all if self._pairs is None else self._pairs
        return f"Contact(stiffness={k!r}, groups={self.groups!r}, dissipative={self.dissipative})"
