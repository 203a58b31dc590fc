"""MagnetoMechanical: the ASE calculator that sums magase's energy terms.

Per evaluation it

1. reads planar positions and, for every rigid body, its angle (best fit of
   its reference shape, :mod:`magase.rigid`). The atoms carry ``dipole``
   (A m^2) and ``dipole_angle``, the body angle at which ``dipole`` was
   last true; the current moment is ``dipole`` turned by the difference.
   So moments follow positions (however they were set) and an edited
   ``dipole`` array is honoured; both arrays are part of the cache check,
   so results are never stale;
2. runs every term (springs, dipoles, fields, contact, walls, ...), which
   add forces and dipole torques;
3. turns each body's dipole torque into the force set that is exactly the
   gradient of the energy through the body angle, so ``forces`` is the full
   generalized force and ASE optimizers and MD drivers need nothing else.

Results: ``energy``, ``free_energy``, ``forces`` (N, 3) in N, and
``term_energies`` (dict, mJ), ``torques`` (N, 3) N mm on each dipole,
``body_torques`` (K,), plus what each term reports.
"""
from __future__ import annotations

import math

import numpy as np
from ase.calculators.calculator import Calculator, PropertyNotImplementedError, all_changes

from ..errors import NonFiniteError, ParameterError
from ..rigid import RigidBodies
from ..rigid import turn_moments
from ._fast import finish, first_loose_dipole, moments_at, same_array, same_state, take_state, write_back
from .base import State, Term
from .dipoles import Dipoles
from .fields import ExternalField
from .springs import Springs

#: names accepted in ``terms=``
TERM_NAMES = {"springs": Springs, "dipoles": Dipoles}


class MagnetoMechanical(Calculator):
    """Springs + magnets + fields (+ any extra terms) for a :class:`magase.model.Model`.

    Parameters
    ----------
    model : Model
    terms : sequence of str or Term
        "springs", "dipoles", or Term instances (contact, walls, ...).
    field : field object, 3-vector (mT), or None
        External field (see :mod:`magase.calculators.fields`); added as a term.
    dipole_cutoff : float or None
        mm; used when "dipoles" is given by name.
    """

    implemented_properties = ["energy", "free_energy", "forces"]
    nolabel = True
    #: which engine evaluates the terms (results.json, fingerprints)
    backend = "numba"

    def __init__(self, model, terms=("springs", "dipoles"), field=None, dipole_cutoff=None,
                 extra_terms=(), **kwargs):
        super().__init__(**kwargs)
        self.model = model
        self.terms: list[Term] = []
        for t in list(terms) + list(extra_terms):
            if isinstance(t, str):
                if t not in TERM_NAMES:
                    raise ParameterError(f"unknown term {t!r}; names: {sorted(TERM_NAMES)} "
                                         "(pass other terms as instances)")
                t = Dipoles(dipole_cutoff) if t == "dipoles" else TERM_NAMES[t]()
            if not isinstance(t, Term):
                raise ParameterError(f"terms must be names or Term instances, got {type(t).__name__}")
            self.terms.append(t)
        if field is not None:
            self.terms.append(field if isinstance(field, Term) else ExternalField(field))
        names = [t.name for t in self.terms]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ParameterError(f"two terms share the name(s) {sorted(dup)}; give them distinct .name")
        for t in self.terms:
            t.bind(model)
        self.bodies = RigidBodies(model.body, model.positions, model.masses)
        self.time = 0.0

    # ------------------------------------------------------------ terms
    def term(self, name) -> Term:
        for t in self.terms:
            if t.name == name:
                return t
        raise KeyError(f"no term {name!r}; terms: {[t.name for t in self.terms]}")

    def term_list(self):
        """The energy terms (numba Term objects), for solvers that ask them for Hessians."""
        return list(self.terms)

    def _term_keys(self):
        return [t.state_key() for t in self.terms] + [self.time]

    # ------------------------------------------------------------ ASE
    # ASE's default cache copies the whole Atoms twice per evaluation and
    # compares arrays with isclose; for 1e4-1e5 atoms that costs more than
    # the physics. The cache here is a snapshot of exactly what the result
    # depends on (positions; for atoms in a body the moment and its synced
    # angle; for the rest, that their moment is zero; the atom count; the
    # terms' own parameters), compared exactly in one compiled pass that
    # stops at the first difference (_fast.same_state).
    def _arrays(self, atoms):
        """(positions, dipole, dipole_angle) as float64 C arrays, or None where the snapshot cannot
        be compared against them (missing, other dtype or layout: then the state counts as changed)."""
        pos = atoms.arrays["positions"]
        dip = atoms.arrays.get("dipole")
        ang = atoms.arrays.get("dipole_angle")
        ok = (pos.dtype == np.float64 and pos.flags.c_contiguous and dip is not None and ang is not None
              and dip.dtype == np.float64 and dip.flags.c_contiguous and dip.shape == (len(pos), 3)
              and ang.dtype == np.float64 and ang.flags.c_contiguous and ang.shape == (len(pos),))
        return (pos, dip, ang) if ok else None

    def _unchanged(self, atoms, keys):
        snap = getattr(self, "_snap", None)
        if snap is None or len(atoms) != snap[0].shape[0]:
            return False
        arr = self._arrays(atoms)
        if arr is None or not _same(snap[3], keys):
            return False
        return same_state(arr[0], snap[0], arr[1], snap[1], arr[2], snap[2], self.bodies.order, self.bodies.body)

    def check_state(self, atoms, tol=1e-15):
        if self._unchanged(atoms, self._term_keys()):
            return []
        snap = getattr(self, "_snap", None)
        if snap is None or len(atoms) != snap[0].shape[0]:
            return list(all_changes)
        changes = []
        if not same_array(atoms.positions, snap[0]):
            changes.append("positions")
        if self._arrays(atoms) is None:
            changes += ["dipole", "dipole_angle"]
        if not _same(snap[3], self._term_keys()):
            changes.append("terms")
        return changes or ["dipole"]

    def get_property(self, name, atoms=None, allow_calculation=True):
        if name not in self.implemented_properties:
            raise PropertyNotImplementedError(f"{name} property not implemented")
        if atoms is None:
            atoms = self.atoms
            if atoms is None:
                raise ValueError("no atoms given and none calculated before")
            keys = None
        else:
            keys = self._term_keys()
            if not self._unchanged(atoms, keys):
                self.results = {}
                self._snap = None
        if name not in self.results:
            if not allow_calculation:
                return None
            self._keys = keys  # the keys this state is computed for (calculate stores them)
            self.calculate(atoms, [name], all_changes)
        result = self.results[name]
        return result.copy() if isinstance(result, np.ndarray) else result

    def reset(self):
        super().reset()
        self._snap = None

    def current_dipoles(self, atoms, check=True, pos2d=None):
        """Moments (N, 3) in A m^2 of ``atoms``, turned with their bodies; body angle per atom (N,);
        indices of the magnets."""
        _, th = self.bodies.poses(atoms.positions if pos2d is None else pos2d)
        mu = atoms.arrays.get("dipole")
        if mu is None:  # atoms made elsewhere: moments of the model at rest (angle 0)
            mu, synced = self.model.dipole, np.zeros(len(atoms))
        else:
            synced = atoms.arrays.get("dipole_angle")
            if synced is None:
                synced = np.zeros(len(atoms))
        mu = np.ascontiguousarray(mu, dtype=float)
        if check:
            loose = first_loose_dipole(mu, self.bodies.body)
            if loose >= 0:
                raise ParameterError(f"atom {loose} carries a dipole {mu[loose].tolist()} A m^2 "
                                     "but belongs to no rigid body; a magnet must be a rigid body")
        out, ang = mu.copy(), np.zeros(len(mu))
        rows = turn_moments(mu, self.bodies.order, self.bodies.body_of, th,
                            np.ascontiguousarray(synced, dtype=float), out, ang)
        return out, ang, rows

    def calculate(self, atoms=None, properties=("energy",), system_changes=all_changes):
        atoms = self.atoms if atoms is None else atoms
        n = len(atoms)
        if n != self.model.n_atoms:
            raise ParameterError(f"atoms has {n} atoms but the model {self.model.n_atoms}")
        keys = getattr(self, "_keys", None)
        self._keys = None
        keys = self._term_keys() if keys is None else keys
        self._snap = None  # until this call succeeds
        arr = self._arrays(atoms)
        if arr is None:  # missing or odd moment arrays: the model's at rest, angle 0, float64 copies
            dip = atoms.arrays.get("dipole")
            ang = atoms.arrays.get("dipole_angle")
            if dip is None or np.shape(dip) != (n, 3):
                dip = self.model.dipole
            if ang is None or np.shape(ang) != (n,):
                ang = np.zeros(n)
            atoms.arrays["dipole"] = np.array(dip, dtype=float, order="C")
            atoms.arrays["dipole_angle"] = np.array(ang, dtype=float, order="C")
            if not (atoms.positions.dtype == np.float64 and atoms.positions.flags.c_contiguous):
                atoms.arrays["positions"] = np.ascontiguousarray(atoms.positions, dtype=float)
            arr = self._arrays(atoms)
        pos3, dip, ang = arr
        buf = getattr(self, "_buffers", None)  # reused: fresh arrays cost more than filling these
        if buf is None or buf[0].shape[0] != n:
            buf = self._buffers = (np.empty((n, 3)), np.empty((n, 3)), np.empty(n),  # the snapshot
                                   np.empty((n, 2)), np.zeros((n, 3)), np.zeros(n),  # pos, moments, angles
                                   np.empty((n, 2)), np.empty(n))  # forces, torques
        snap, (pos, mu, mu_ang, f2, tau) = buf[:3], buf[3:]
        bad, loose = take_state(pos3, pos, snap[0], dip, snap[1], ang, snap[2], self.bodies.order,
                                self.bodies.body, f2, tau)  # f2 and tau zeroed in the same pass
        if bad >= 0:
            raise NonFiniteError(f"atom {bad} has non-finite position {pos3[bad].tolist()}")
        if loose >= 0:
            raise ParameterError(f"atom {loose} carries a dipole {dip[loose].tolist()} A m^2 "
                                 "but belongs to no rigid body; a magnet must be a rigid body")
        b = self.bodies
        # the moments turned with their bodies; rows outside bodies are zero (checked above) and
        # stay zero in mu
        if b.n_bodies:
            magnets = moments_at(pos, dip, b.order, b.starts, b.ref, b.w, b.body_of, ang, mu, mu_ang)
        else:
            magnets = np.zeros(0, np.int64)
        vel = None
        if any(t.needs_velocities for t in self.terms) and atoms.has("momenta"):
            vel = np.ascontiguousarray(atoms.get_velocities()[:, :2])
        state = State(positions=pos, dipoles=mu, velocities=vel, forces=f2, torques=tau, magnets=magnets,
                      time=self.time)
        energies = {}
        extra = {}
        for t in self.terms:
            energies[t.name] = float(t.compute(state))
            extra.update(t.results())
        # body torques -> their force sets, forces (N, 3), torques (N, 3): one compiled call
        forces = np.empty((n, 3))
        torques = np.empty((n, 3))
        tau_body, atom = finish(state.forces, state.torques, pos, b.order, b.starts, b.w, b.body_of, b.n_bodies,
                                magnets, forces, torques)
        energy = float(sum(energies.values()))
        if not math.isfinite(energy) or atom >= 0:
            bad = [k for k, v in energies.items() if not np.isfinite(v)]
            raise NonFiniteError(f"non-finite result: energy terms {bad}, "
                                 f"first atom with non-finite force {atom if atom >= 0 else None}")
        self.results = {"energy": energy, "free_energy": energy, "forces": forces,
                        "term_energies": energies, "torques": torques, "body_torques": tau_body,
                        **extra}
        # keep the arrays in step with the bodies, for trajectories and viewers (and the snapshot
        # with them: these writes are this call's own)
        write_back(dip, ang, snap[1], snap[2], mu, mu_ang, magnets, b.order)
        self.atoms = atoms  # for get_property(name) without atoms; the cache is the snapshot
        self._snap = snap + (keys,)

    # ------------------------------------------------------------ conveniences
    def get_term_energies(self, atoms=None):
        """Energy of each term (mJ) for ``atoms``."""
        self.get_property("energy", atoms)
        return dict(self.results["term_energies"])

    def set_time(self, t_ms):
        """Time (ms): moves every term on a prescribed path (walls, indenters) to it."""
        self.time = float(t_ms)
        for t in self.terms:
            if hasattr(t, "set_time"):
                t.set_time(self.time)


def _same(a, b):
    if len(a) != len(b):
        return False
    for x, y in zip(a, b):
        if x is y:  # a term that returns the same key object (Springs): equal by definition
            continue
        try:
            if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
                if not np.array_equal(x, y):
                    return False
            elif x != y:
                return False
        except ValueError:  # tuples holding arrays
            if not np.array_equal(np.asarray(x, dtype=object), np.asarray(y, dtype=object)):
                return False
    return True
