"""FusedViscousVerlet: ViscousVerlet with K steps at a time inside one compiled loop.

The paper's protocols are long runs of damped rigid-body dynamics. With
:class:`~magase.solvers.damped.ViscousVerlet` every step is a round trip
through ASE (``set_positions`` with the constraints, ``get_forces`` through
the calculator's cache, ``set_momenta``): array copies and checks that cost
more than the physics. Here the same step -- the same splitting, the same
rigid-body placement (:func:`magase.rigid.rigid_increment`, as FixRigid.adjust_positions), the same
moment-turning law, the same force kernels -- runs inside one numba function
for all the steps between two observer calls, so ASE's ``attach``,
observers and trajectories work unchanged and see exactly the states the
unfused driver would (equal to round-off: tested over 1000 steps).

Fused terms: :class:`~magase.calculators.Springs`, :class:`~magase.calculators.Dipoles`
(all pairs or a hard cutoff), :class:`~magase.calculators.ExternalField` of a
:class:`~magase.calculators.UniformField`, conservative
:class:`~magase.calculators.Contact` (Hooke, its Verlet list rebuilt by the same rule), the
:class:`~magase.calculators.area_guard.AreaGuard` barrier on collapsing triangles, flat walls
(:class:`~magase.calculators.HarmonicWall`, :class:`~magase.calculators.SoftWall`, where they stand
at each observer call: a wall the protocol moves between runs acts as in ViscousVerlet). Constraints: FixPlanar, one FixRigid,
and :class:`~magase.grips.Grip` s ahead of it (held, on a line, or sliding together; a grip's
displacement and velocity are read at each observer call, so a load ramped between runs acts as in
ViscousVerlet).
Anything else is refused by name (use ViscousVerlet): a silently dropped term
would be a wrong trajectory.

    FusedViscousVerlet(atoms, timestep=1e-4, friction=1.0).run(20000)   # ms, 1/ms
"""
from __future__ import annotations

import math

import numba
import numpy as np
from ase.md.md import MolecularDynamics

from ..calculators.area_guard import AreaGuard, guard_energy_forces
from ..calculators.contact import Contact, hooke_contact
from ..calculators.dipoles import Dipoles, dipole_energy_forces
from ..calculators.fields import ExternalField, UniformField
from ..calculators.neighbors import cell_list_pairs, moved_too_far
from ..calculators.springs import Springs, spring_energy_forces
from ..calculators.walls import HarmonicWall, SoftWall, harmonic_wall, soft_wall
from ..constraints import FixPlanar, FixRigid
from ..errors import ParameterError
from ..grips import Grip
from ..rigid import _poses, _project, _torque_forces, rigid_increment, turn_moments


@numba.njit(cache=True)
def _fused_steps(nsteps, dt, damp, pos, mom, masses, f,
                 order, starts, ref, w, body_of, tmask, tdir, rmask,
                 bi, bj, k, r0, mu, synced, magnets, use_dip, rc2, B, use_field, max_move,
                 use_contact, c_idx, c_rad, c_setid, c_allow, c_body, c_excl, c_kmat, skin, pairs, cref,
                 g_starts, g_idx, g_target, g_kind, g_dir, g_vel,
                 w_starts, w_idx, w_point, w_normal, w_strength, w_cut, w_kind,
                 use_guard, a_tri, a_a0, a_kappa, a_c, a_floor):
    """``nsteps`` damped Verlet steps in place on pos (N, 2), mom (N, 2), f (N, 2) raw forces,
    mu (N, 3) moments and synced (N,) their angles. Returns (energy of the last step (mJ), steps
    done): it stops before a step that would move an atom by more than ``max_move`` (mm) or
    to a non-finite place (a blow-up), leaving the state of the step before."""
    n = pos.shape[0]
    K = starts.shape[0] - 1
    new = np.empty((n, 2))
    ang = np.zeros(n)
    tau = np.zeros(n)
    e = 0.0
    tab_atoms, tab_reach, tab_stiff = _contact_table(pairs, c_idx, c_rad, c_setid, c_kmat)
    hdt = 0.5 * dt  # the arithmetic below is ViscousVerlet's, operation for operation
    # planar state (FixPlanar: z never moves, z momenta are zero after a step), as flat views so
    # that the per-coordinate loops compile to vector code
    P = pos.reshape(-1)
    Q = mom.reshape(-1)
    F = f.reshape(-1)
    W = new.reshape(-1)
    m2 = np.empty(2 * n)
    for i in range(n):
        m2[2 * i] = masses[i]
        m2[2 * i + 1] = masses[i]
    for step in range(nsteps):
        # half kick (with the friction half step) and drift; the half-kicked momenta are not kept:
        # the step's momenta are those of the constrained move (below), as in ViscousVerlet
        far = False
        for t in range(2 * n):
            x = P[t] + dt * (Q[t] * damp + hdt * F[t]) / m2[t]
            W[t] = x
            far |= not (abs(x - P[t]) <= max_move)  # NaN too
        if far:  # nothing has been written yet: the state is the step before's
            return e, step, pairs
        # grips act first (Grip.attach puts them ahead of FixRigid), as Grip.adjust_positions
        _grip_positions(new, masses, g_starts, g_idx, g_target, g_kind, g_dir)
        # FixRigid.adjust_positions: the rigid increment of each body, applied exactly
        if K > 0:
            moved = rigid_increment(pos, new, order, starts, ref, w, tmask, tdir, rmask)
            if moved:  # the moments follow their bodies (RigidBodies.sync_moments), turned in place
                _, th = _poses(new, order, starts, ref, w)
                turn_moments(mu, order, body_of, th, synced, mu, ang)
                for a in range(order.shape[0]):
                    synced[order[a]] = ang[order[a]]
        # momenta from the constrained move; positions updated
        # and the raw forces zeroed (the calculator's sum; ASE's get_forces(md=True) applies no constraint)
        for t in range(2 * n):
            Q[t] = (W[t] - P[t]) * m2[t] / dt
            P[t] = W[t]
            F[t] = 0.0
        tau[:] = 0.0
        e = spring_energy_forces(pos, bi, bj, k, r0, f)
        if use_dip:
            e += dipole_energy_forces(pos, mu, magnets, rc2, f, tau)
        if use_contact:
            if moved_too_far(pos, c_idx, cref, 0.5 * skin):
                pairs = cell_list_pairs(pos, c_idx, c_rad, c_setid, c_allow, c_body, c_excl, skin)
                for a in range(c_idx.shape[0]):
                    cref[a, 0] = pos[c_idx[a], 0]
                    cref[a, 1] = pos[c_idx[a], 1]
                tab_atoms, tab_reach, tab_stiff = _contact_table(pairs, c_idx, c_rad, c_setid, c_kmat)
            e += hooke_contact(pos, tab_atoms, tab_reach, tab_stiff, f)[0]
        if use_guard:
            e += guard_energy_forces(pos, a_tri, a_a0, a_kappa, a_c, a_floor, f)[0]
        for q in range(w_kind.shape[0]):  # flat walls, where the protocol put them for this run
            sel = w_idx[w_starts[q]:w_starts[q + 1]]
            if w_kind[q] == 0:
                e += harmonic_wall(pos, sel, w_point[q], w_normal[q], w_strength[q], w_cut[q], f)[0]
            else:
                e += soft_wall(pos, sel, w_point[q], w_normal[q], w_strength[q], w_cut[q], f)[0]
        if use_field:
            for a in range(magnets.shape[0]):
                i = magnets[a]
                tau[i] += mu[i, 0] * B[1] - mu[i, 1] * B[0]
                e -= mu[i, 0] * B[0] + mu[i, 1] * B[1] + mu[i, 2] * B[2]
        if K > 0:
            tb = np.zeros(K)
            for a in range(order.shape[0]):
                tb[body_of[a]] += tau[order[a]]
            _torque_forces(f, tb, pos, order, starts, w)
        # second half kick; set_momenta applies FixPlanar, then FixRigid's projection
        for t in range(2 * n):
            Q[t] = (Q[t] + hdt * F[t]) * damp
        _grip_momenta(mom, masses, g_starts, g_idx, g_kind, g_dir, g_vel)
        if K > 0:
            _project(mom, pos, order, starts, w, tmask, tdir, rmask)
    return e, nsteps, pairs


@numba.njit(cache=True)
def _grip_positions(new, masses, starts, idx, target, kind, gdir):
    """Grip.adjust_positions for every grip: held (kind 0), each atom on its line (1), all along one
    line by their mass-weighted common amount (2); target = reference + displacement (mm)."""
    for g in range(starts.shape[0] - 1):
        d0, d1 = gdir[g, 0], gdir[g, 1]
        su = 0.0
        if kind[g] == 2:
            sm = 0.0
            for a in range(starts[g], starts[g + 1]):
                i = idx[a]
                su += masses[i] * ((new[i, 0] - target[a, 0]) * d0 + (new[i, 1] - target[a, 1]) * d1)
                sm += masses[i]
            su /= sm
        for a in range(starts[g], starts[g + 1]):
            i = idx[a]
            if kind[g] == 0:
                new[i, 0] = target[a, 0]
                new[i, 1] = target[a, 1]
            else:
                p = su if kind[g] == 2 else (new[i, 0] - target[a, 0]) * d0 + (new[i, 1] - target[a, 1]) * d1
                new[i, 0] = target[a, 0] + p * d0
                new[i, 1] = target[a, 1] + p * d1


@numba.njit(cache=True)
def _grip_momenta(mom, masses, starts, idx, kind, gdir, gvel):
    """Grip.adjust_momenta: held atoms move with the grip's velocity; on a line, the part along it
    is kept (per atom, or shared in proportion to mass) and the grip's velocity across it imposed."""
    for g in range(starts.shape[0] - 1):
        d0, d1 = gdir[g, 0], gdir[g, 1]
        v0, v1 = gvel[g, 0], gvel[g, 1]
        if kind[g] != 0:
            vd = v0 * d0 + v1 * d1
            v0 = v0 - vd * d0
            v1 = v1 - vd * d1
        sp = 0.0
        sm = 0.0
        if kind[g] == 2:
            for a in range(starts[g], starts[g + 1]):
                i = idx[a]
                sp += mom[i, 0] * d0 + mom[i, 1] * d1
                sm += masses[i]
        for a in range(starts[g], starts[g + 1]):
            i = idx[a]
            m = masses[i]
            if kind[g] == 0:
                f = 0.0
            elif kind[g] == 1:
                f = mom[i, 0] * d0 + mom[i, 1] * d1
            else:
                f = m / sm * sp
            mom[i, 0] = f * d0 + m * v0
            mom[i, 1] = f * d1 + m * v1


@numba.njit(cache=True)
def _contact_table(pairs, idx, rad, setid, kmat):
    """Per-pair atoms, reach r_a + r_b and stiffness (as Contact.compute's table)."""
    P = pairs.shape[0]
    atoms = np.empty((P, 2), np.int64)
    reach = np.empty(P)
    stiff = np.empty(P)
    for p in range(P):
        a, b = pairs[p, 0], pairs[p, 1]
        atoms[p, 0] = idx[a]
        atoms[p, 1] = idx[b]
        reach[p] = rad[a] + rad[b]
        stiff[p] = kmat[setid[a], setid[b]]
    return atoms, reach, stiff


def _plan(atoms):
    """What the fused loop needs from the calculator and constraints, or ParameterError naming
    the first thing it cannot fuse."""
    calc = atoms.calc
    if calc is None or not hasattr(calc, "term_list"):
        raise ParameterError("FusedViscousVerlet needs a MagnetoMechanical calculator on the atoms")
    if getattr(calc, "backend", "numba") != "numba":
        raise ParameterError(f"FusedViscousVerlet runs numba kernels; the calculator's backend is {calc.backend!r}")
    springs = dip = field = contact = guard = None
    walls = []
    for t in calc.term_list():
        if isinstance(t, Springs) and springs is None:
            springs = t
        elif isinstance(t, Dipoles) and type(t) is Dipoles and dip is None:
            dip = t
        elif isinstance(t, ExternalField) and isinstance(t.field, UniformField) and field is None:
            field = t
        elif type(t) is Contact and not t.dissipative and contact is None:
            contact = t
        elif type(t) in (HarmonicWall, SoftWall):
            walls.append(t)
        elif type(t) is AreaGuard and guard is None:
            guard = t
        else:
            raise ParameterError(f"FusedViscousVerlet: term {t.name!r} ({t!r}) has no fused kernel; "
                                 "use ViscousVerlet for this calculator")
    fix = None
    grips = []
    for c in atoms.constraints:
        if isinstance(c, FixRigid) and fix is None:
            fix = c
        elif type(c) is Grip and fix is None:  # ahead of FixRigid (Grip.attach): the order ASE applies
            grips.append(c)
        elif type(c) is Grip:
            raise ParameterError(f"FusedViscousVerlet: grip {c.name!r} comes after FixRigid in atoms.constraints; "
                                 "attach grips with Grip.attach (ahead of FixRigid) or use ViscousVerlet")
        elif not isinstance(c, FixPlanar):
            raise ParameterError(f"FusedViscousVerlet: constraint {type(c).__name__} has no fused form; "
                                 "use ViscousVerlet")
    if not any(isinstance(c, FixPlanar) for c in atoms.constraints):
        raise ParameterError("FusedViscousVerlet is planar: the atoms need FixPlanar (Model.to_atoms adds it)")
    if fix is not None and fix.bodies.n_atoms != len(atoms):
        raise ParameterError(f"FixRigid covers {fix.bodies.n_atoms} atoms but atoms has {len(atoms)}")
    return springs, dip, field, contact, fix, grips, walls, guard


def _guard_arrays(guard):
    """(on, triangles, signed rest areas, kappa, threshold, floor) of the area guard, or an empty set."""
    if guard is None:
        return False, np.zeros((0, 3), np.int64), np.zeros(0), 0.0, 0.5, 0.02
    return (True, np.ascontiguousarray(guard.tri, np.int64), np.ascontiguousarray(guard.a0, float), guard.kappa,
            guard.threshold, guard.floor)


def _wall_arrays(walls):
    """Flat arrays of the walls (each where it stands now: position, normal, strength, cutoff)."""
    starts = np.zeros(len(walls) + 1, np.int64)
    for q, wl in enumerate(walls):
        starts[q + 1] = starts[q] + wl.idx.size
    idx = np.concatenate([np.zeros(0, np.int64)] + [np.asarray(wl.idx, np.int64) for wl in walls])
    point = np.array([wl._place() for wl in walls], float).reshape(-1, 2)
    normal = np.array([wl.normal for wl in walls], float).reshape(-1, 2)
    return (starts, np.ascontiguousarray(idx), point, normal, np.array([float(wl.strength) for wl in walls]),
            np.array([float(wl.cutoff) for wl in walls]),
            np.array([0 if type(wl) is HarmonicWall else 1 for wl in walls], np.int64))


def _grip_arrays(atoms, grips):
    """Flat arrays of the grips for the compiled loop (targets as Grip._target: reference + displacement)."""
    starts = np.zeros(len(grips) + 1, np.int64)
    idx, target = [np.zeros(0, np.int64)], [np.zeros((0, 2))]
    kind = np.zeros(len(grips), np.int64)
    gdir, gvel = np.zeros((len(grips), 2)), np.zeros((len(grips), 2))
    for g, grip in enumerate(grips):
        idx.append(grip.index)
        target.append(np.asarray(grip._target(atoms), float))
        starts[g + 1] = starts[g] + grip.index.size
        kind[g] = 0 if grip.direction is None else (2 if grip.rigid else 1)
        if grip.direction is not None:
            gdir[g] = grip.direction
        gvel[g] = grip.velocity
    return (starts, np.ascontiguousarray(np.concatenate(idx), np.int64),
            np.ascontiguousarray(np.concatenate(target), float), kind, gdir, gvel)


class FusedViscousVerlet(MolecularDynamics):
    """Damped velocity Verlet (as :class:`ViscousVerlet`), the steps between observer calls fused.

    timestep : ms.  friction : 1/ms (1 / damping time).  max_fused : most steps per compiled call.
    A step that would move an atom by more than half the shortest bond raises BlowUpError
    (the state is that of the step before).
    """

    def __init__(self, atoms, timestep, friction, max_fused=100000, **kwargs):
        if not (friction >= 0 and math.isfinite(friction)):
            raise ValueError(f"friction: expected a rate >= 0 in 1/ms, got {friction!r}")
        super().__init__(atoms, timestep, **kwargs)
        self.friction = float(friction)
        self.max_fused = int(max_fused)
        self._plan = _plan(atoms)
        springs = self._plan[0]
        # a step that moves an atom by half the shortest bond is a blow-up (as run_md's check)
        self.max_move = 0.5 * float(springs.r0.min()) if springs is not None and len(springs.r0) else np.inf

    def todict(self):
        d = super().todict()
        d["friction"] = self.friction
        return d

    def _gap(self):
        """Steps to the next observer call (ASE calls observer (f, interval) when nsteps % interval == 0)."""
        gap = self.max_steps - self.nsteps
        for _, interval, _, _ in self.observers:
            if interval > 0:
                gap = min(gap, interval - self.nsteps % interval)
            elif -interval > self.nsteps:
                gap = min(gap, -interval - self.nsteps)
        return max(1, min(gap, self.max_fused))

    def _advance(self, nsteps):
        atoms = self.atoms
        springs, dip, field, contact, fix, grips, walls, guard = self._plan
        n = len(atoms)
        pos = np.ascontiguousarray(atoms.positions[:, :2], dtype=float)
        mom = np.ascontiguousarray(atoms.get_momenta()[:, :2], dtype=float)
        f = np.ascontiguousarray(atoms.get_forces(md=True)[:, :2], dtype=float).copy()
        masses = np.ascontiguousarray(atoms.get_masses(), dtype=float)
        # the calculator turns the stored moments to the bodies' current angles: start from those
        mu, ang, magnets = atoms.calc.current_dipoles(atoms)
        mu = np.ascontiguousarray(mu, dtype=float)
        synced = np.ascontiguousarray(ang, dtype=float).copy()
        if fix is not None:
            b = fix.bodies
            order, starts, ref, w, body_of = b.order, b.starts, b.ref, b.w, b.body_of
            tmask, tdir, rmask = fix.tmask, np.ascontiguousarray(fix.tdir, float), fix.rmask
        else:
            order = body_of = tmask = rmask = np.zeros(0, np.int64)
            starts = np.zeros(1, np.int64)
            ref, w, tdir = np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2))
        if springs is not None:
            bi, bj, k, r0 = springs.bi, springs.bj, springs.k, springs.r0
        else:
            bi = bj = np.zeros(0, np.int32)
            k = r0 = np.zeros(0)
        rc2 = np.inf if dip is None or dip.cutoff is None else float(dip.cutoff) ** 2
        B = np.zeros(3) if field is None else np.asarray(field.field.evaluate(np.zeros((1, 3)))[0][0], float)
        if contact is not None:
            nl = contact.nlist
            cargs = (True, nl.idx, nl.radius, nl.setid, nl.allow, nl.body, nl.excl, np.ascontiguousarray(contact.kmat),
                     nl.skin, np.ascontiguousarray(nl.pairs, np.int64),
                     np.full((nl.idx.size, 2), np.nan) if nl._ref is None else nl._ref.copy())
        else:
            cargs = (False, np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int64), np.zeros((1, 1), np.bool_),
                     np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((1, 1)), 1.0,
                     np.zeros((0, 2), np.int64), np.zeros((0, 2)))
        damp = math.exp(-0.5 * self.friction * self.dt)
        _, done, pairs = _fused_steps(int(nsteps), float(self.dt), damp, pos, mom, masses, f,
                                      order, starts, ref, w, body_of, tmask, tdir, rmask,
                                      bi, bj, k, r0, mu, synced, np.ascontiguousarray(magnets, np.int64),
                                      dip is not None, rc2, B, field is not None, self.max_move, *cargs,
                                      *_grip_arrays(atoms, grips), *_wall_arrays(walls), *_guard_arrays(guard))
        if contact is not None:  # the list as the term would have it now
            nl.pairs, nl._ref = pairs, cargs[-1]
            contact._table_pairs = None
        # hand the state back: moments at their bodies' angles, so the calculator turns nothing
        if "dipole" in atoms.arrays:
            atoms.arrays["dipole"][...] = mu
        else:
            atoms.arrays["dipole"] = mu
        atoms.arrays["dipole_angle"] = synced
        p3 = atoms.get_positions()
        p3[:, :2] = pos
        atoms.set_positions(p3, apply_constraint=False)
        m3 = np.zeros((n, 3))
        m3[:, :2] = mom
        atoms.set_momenta(m3, apply_constraint=False)
        if done < nsteps or not np.isfinite(pos).all():
            from .md import BlowUpError
            self.nsteps += done  # the steps that were taken (irun adds them only on success)
            raise BlowUpError(f"FusedViscousVerlet: step {self.nsteps + 1} would move an atom by more "
                              f"than {self.max_move:.3g} mm (half the shortest bond): blow-up; lower the time "
                              f"step ({self.dt:g} ms; see stable_timestep)")

    def irun(self, steps=50):
        self.max_steps = self.nsteps + steps
        if self.nsteps == 0:
            self._refresh_properties()
            self.log()
            self.call_observers()
        yield self.nsteps == self.max_steps
        while self.nsteps < self.max_steps:
            k = self._gap()
            self._advance(k)
            self.nsteps += k
            self._refresh_properties()
            self.log()
            self.call_observers()
            yield self.nsteps == self.max_steps

    def step(self, forces=None):
        self._advance(1)
        return self.atoms.get_forces(md=True)
