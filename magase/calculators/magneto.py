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

import numpy as np
from ase.calculators.calculator import Calculator, PropertyNotImplementedError, all_changes

from ..errors import NonFiniteError, ParameterError
from ..rigid import RigidBodies
from ..rigid import turn_moments
from ._fast import first_loose_dipole, same_array, to_xyz, xy_checked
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
    # depends on: positions, moments and their angles, the atom count, and
    # the terms' own parameters, compared exactly.
    def _snapshot(self, atoms):
        return (len(atoms), atoms.positions.copy(),
                None if "dipole" not in atoms.arrays else atoms.arrays["dipole"].copy(),
                None if "dipole_angle" not in atoms.arrays else atoms.arrays["dipole_angle"].copy(),
                self._term_keys())

    def check_state(self, atoms, tol=1e-15):
        snap = getattr(self, "_snap", None)
        if snap is None:
            return list(all_changes)
        changes = []
        if len(atoms) != snap[0]:
            return list(all_changes)
        if not same_array(atoms.positions, snap[1]):
            changes.append("positions")
        for k, name in ((2, "dipole"), (3, "dipole_angle")):
            if not same_array(atoms.arrays.get(name), snap[k]):
                changes.append(name)
        if not _same(snap[4], self._term_keys()):
            changes.append("terms")
        return changes

    def get_property(self, name, atoms=None, allow_calculation=True):
        if name not in self.implemented_properties:
            raise PropertyNotImplementedError(f"{name} property not implemented")
        if atoms is None:
            atoms = self.atoms
            if atoms is None:
                raise ValueError("no atoms given and none calculated before")
            changes = []
        else:
            changes = self.check_state(atoms)
            if changes:
                self.results = {}
        if name not in self.results:
            if not allow_calculation:
                return None
            self.calculate(atoms, [name], changes or all_changes)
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
        pos3 = np.ascontiguousarray(atoms.positions)
        pos = np.empty((n, 2))
        bad = xy_checked(pos3, pos)
        if bad >= 0:
            raise NonFiniteError(f"atom {bad} has non-finite position {pos3[bad].tolist()}")
        snap = getattr(self, "_snap", None)
        dip = atoms.arrays.get("dipole")
        # the O(N) search for misplaced dipoles only when the moments changed (check_state
        # has compared them when it handed over its list of changes)
        if snap is None or dip is None or snap[2] is None:
            check = True
        elif system_changes is all_changes or "numbers" in system_changes:
            check = not (same_array(dip, snap[2]) and same_array(atoms.arrays.get("dipole_angle"), snap[3]))
        else:
            check = "dipole" in system_changes or "dipole_angle" in system_changes
        mu, ang, magnets = self.current_dipoles(atoms, check=check, pos2d=pos)
        vel = None
        if any(t.needs_velocities for t in self.terms) and atoms.has("momenta"):
            vel = np.ascontiguousarray(atoms.get_velocities()[:, :2])
        state = State(positions=pos, dipoles=mu, velocities=vel, forces=np.zeros((n, 2)),
                      torques=np.zeros(n), magnets=magnets, time=self.time)
        energies = {}
        extra = {}
        for t in self.terms:
            energies[t.name] = float(t.compute(state))
            extra.update(t.results())
        tau_body = self.bodies.body_torques(state.torques) if self.bodies.n_bodies else np.zeros(0)
        if self.bodies.n_bodies:
            self.bodies.add_torque_forces(state.forces, tau_body, pos)
        forces = np.empty((n, 3))
        atom = to_xyz(state.forces, forces)
        energy = float(sum(energies.values()))
        if not np.isfinite(energy) or atom >= 0:
            bad = [k for k, v in energies.items() if not np.isfinite(v)]
            raise NonFiniteError(f"non-finite result: energy terms {bad}, "
                                 f"first atom with non-finite force {atom if atom >= 0 else None}")
        torques = np.zeros((n, 3))
        torques[magnets, 2] = state.torques[magnets]
        self.results = {"energy": energy, "free_energy": energy, "forces": forces,
                        "term_energies": energies, "torques": torques, "body_torques": tau_body,
                        **extra}
        # keep the arrays in step with the bodies, for trajectories and viewers
        if dip is None or dip.shape != mu.shape:
            atoms.arrays["dipole"] = mu.copy()
        else:
            dip[magnets] = mu[magnets]
        if "dipole_angle" in atoms.arrays:
            atoms.arrays["dipole_angle"][self.bodies.order] = ang[self.bodies.order]
        else:
            atoms.arrays["dipole_angle"] = ang.copy()
        self.atoms = atoms  # for get_property(name) without atoms; the cache is the snapshot
        if check or snap is None or snap[3] is None or "dipole_angle" not in atoms.arrays:
            self._snap = self._snapshot(atoms)
        else:  # only positions and the rows this call wrote have changed since the last snapshot
            np.copyto(snap[1], atoms.positions)
            snap[2][magnets] = atoms.arrays["dipole"][magnets]
            order = self.bodies.order
            snap[3][order] = atoms.arrays["dipole_angle"][order]
            self._snap = (snap[0], snap[1], snap[2], snap[3], self._term_keys())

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
