"""The LAMMPS backend: the same energy terms evaluated by LAMMPS, in-process.

Install with ``pip install "magase[lammps]"`` (the PyPI ``lammps`` wheel, built
against MPICH, and the ``mpich`` wheel). That wheel's ``liblammps.so`` needs
``libmpi.so.12``, which the ``mpich`` wheel installs outside the dynamic
loader's path; :func:`load_lammps` loads it first (``RTLD_GLOBAL``), so no
``LD_LIBRARY_PATH`` is needed. The ``lmp`` and ``mpirun`` commands that the
wheels install run the standalone decks of :func:`write_lammps_input`.

:class:`LammpsCalculator` is a :class:`~magase.calculators.MagnetoMechanical`
whose terms are evaluated by one LAMMPS instance (``run 0`` per
configuration; see :mod:`magase.calculators.lammps_deck` for the styles).
Everything around the terms -- body poses, moments rotating with their
bodies, torques turned into force couples, results -- is the numba
calculator's own code, so the two are interchangeable under FixRigid, ASE
optimizers and MD drivers, and ``term_energies`` has the same keys.

Walls and indenters are LAMMPS fixes (``fix wall/harmonic``, ``fix
wall/region`` on a plane for an oblique harmonic wall, ``fix wall/lepton`` for
the soft cosine wall, ``fix indent ... cylinder ... side out``); their
energies land in ``term_energies`` under the terms' names and their
reactions (the fix's global vector) in ``<name>_reaction``, with
``<name>_position`` / ``<name>_center`` and ``<name>_count`` (atoms in range,
counted from positions) as the numba terms report them. Positions are
re-set on every call, so a moved wall or indenter is never stale.

Limits:

* contact is the conservative Hookean part only (no damping or friction);
* LAMMPS' granular pair styles tally no energy, so the contact energy is
  U = sum F^2 / 2k from each touching pair's normal force (``compute
  pair/local force``, exact for the Hookean law); that compute needs
  ``single()`` from every pair sub-style, which ``lj/cut/dipole/cut`` lacks,
  so with dipoles or a field the contact runs in a second LAMMPS instance
  (springs + contact + walls share one). It needs one stiffness for all
  set pairs;
* a SoftWall with an oblique normal (fix wall/lepton takes axis faces only,
  fix wall/region has no cosine style) and user-callable fields have no
  LAMMPS form and raise :class:`~magase.errors.ParameterError`.
"""
from __future__ import annotations

import ctypes
import shutil
import tempfile
from pathlib import Path

import numpy as np
from ase.calculators.calculator import all_changes

from .. import units
from ..errors import NonFiniteError, ParameterError
from ..io.lammps_data import write_lammps_data
from .base import Term
from .lammps_deck import (big_cutoff, deck_box, position_commands, setup_commands, spec_from_terms,
                          wall_commands, wall_depth_cm, wall_offset_cm, write_lammps_input)
from .magneto import MagnetoMechanical

__all__ = ["LammpsCalculator", "LammpsEngine", "load_lammps", "lammps_available", "lammps_status",
           "write_lammps_input"]

_MODULE = None


def _preload_mpi():
    """Load the ``mpich`` wheel's libmpi globally, so that liblammps.so resolves it."""
    try:
        from importlib import metadata
        files = metadata.files("mpich") or []
    except Exception:  # no mpich wheel: a system MPI (or a serial LAMMPS) may still work
        return None
    for f in files:
        if f.name.startswith("libmpi.so.12"):
            path = Path(f.locate())
            if path.exists():
                ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
                return path
    return None


def load_lammps():
    """The ``lammps`` Python module, ready to create instances (ImportError says how to install)."""
    global _MODULE
    if _MODULE is None:
        try:
            _preload_mpi()
            import lammps
            lammps.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"]).close()
        except (ImportError, OSError) as exc:
            raise ImportError(f"the LAMMPS backend needs the PyPI 'lammps' and 'mpich' packages: "
                              f"pip install 'magase[lammps]' ({type(exc).__name__}: {exc})") from exc
        _MODULE = lammps
    return _MODULE


def lammps_status():
    """(True, version) if LAMMPS can be loaded, else (False, the reason as a string)."""
    try:
        mod = load_lammps()
    except ImportError as exc:
        return False, str(exc)
    lmp = mod.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    try:
        return True, lmp.version()
    finally:
        lmp.close()


def lammps_available() -> bool:
    """True if LAMMPS can be loaded (a plain bool, so ``if not lammps_available():`` works).

    :func:`lammps_status` gives the version, or the reason it cannot be loaded.
    """
    return bool(lammps_status()[0])


class LammpsEngine:
    """LAMMPS evaluating a set of bound magase terms (internal units in and out).

    ``evaluate(positions (N, 2) mm, dipoles (N, 3) A m^2)`` returns
    (energies {term name: mJ}, forces (N, 2) N, torques (N,) N mm about z).
    Term parameters (a field's strength, a source's current) are re-read on
    every call; a change of structure (number of sources) rebuilds. Contact
    runs in an instance of its own when dipoles or a field are present:
    LAMMPS reports a granular pair's force (hence its Hookean energy
    F^2 / 2k) only through ``compute pair/local``, which a hybrid holding
    ``lj/cut/dipole/cut`` refuses. ``workdir`` keeps the data files.
    ``term_results`` maps term names to their extra results.
    """

    def __init__(self, model, terms, workdir=None):
        from .contact import Contact
        from .dipoles import Dipoles
        from .fields import ExternalField

        terms = list(terms)
        dipolar = any(isinstance(t, (Dipoles, ExternalField)) for t in terms)
        if dipolar:
            groups = [[t for t in terms if not isinstance(t, Contact)], [t for t in terms if isinstance(t, Contact)]]
        else:
            groups = [terms]
        groups = [g for g in groups if g] or [[]]
        self.model = model
        self.instances = [_Instance(model, g, None if workdir is None else Path(workdir) / f"part{i}")
                          for i, g in enumerate(groups)]
        self.term_results = {}

    @property
    def spec(self):
        return self.instances[-1].spec

    @property
    def n_setups(self):
        return sum(i.n_setups for i in self.instances)

    def evaluate(self, positions, dipoles):
        n = self.model.n_atoms
        energies, forces, torques = {}, np.zeros((n, 2)), np.zeros(n)
        for inst in self.instances:
            e, f, t = inst.evaluate(positions, dipoles)
            energies.update(e)
            forces += f
            torques += t
            self.term_results.update(inst.term_results)
        return energies, forces, torques

    def close(self):
        for inst in self.instances:
            inst.close()


class _Instance:
    """One LAMMPS instance for one :class:`LammpsSpec` (see :class:`LammpsEngine`)."""

    def __init__(self, model, terms, workdir=None):
        self.model = model
        self.terms = list(terms)
        self._workdir = workdir
        self._lmp = None
        self._tmp = None
        self.n_setups = 0  # full LAMMPS setups (neighbour builds) so far, for tests and tuning
        self.n_calls = 0
        self.term_results = {}
        self._offsets = None
        self._build(spec_from_terms(self.terms))

    # ------------------------------------------------------------ life cycle
    def _build(self, spec):
        self.close()
        mod = load_lammps()
        if self._workdir is None:
            self._tmp = tempfile.mkdtemp(prefix="magase-lammps-")
        folder = Path(self._workdir or self._tmp)
        folder.mkdir(parents=True, exist_ok=True)
        data = write_lammps_data(self.model, folder / "model.lam", box=deck_box(self.model, spec))
        self._big = max(big_cutoff(self.model, spec), getattr(self, "_big", 0.0))
        if self._offsets is None or len(self._offsets) != len(spec.walls):
            self._offsets = [wall_offset_cm(w, self.model.positions) for w in spec.walls]
        cmds, self._energy = setup_commands(self.model, spec, data, self._big, offsets=self._offsets)
        self._reactions = wall_commands(spec, self._offsets)[2] if (spec.walls or spec.indenters) else {}
        self._placed = position_commands(spec, self._offsets)
        self._lmp = mod.lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
        self._lmp.commands_list(cmds)
        self.spec, self._structure = spec, spec.structure()
        self._fresh = True
        self._B = np.asarray(spec.B, float).copy()
        self.commands = cmds

    def close(self):
        if self._lmp is not None:
            self._lmp.close()
            self._lmp = None
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

    # ------------------------------------------------------------ evaluation
    def _sync_parameters(self, spec):
        """Push field parameters that may change between calls (no rebuild)."""
        if not np.array_equal(spec.B, self._B):
            B = np.asarray(spec.B) / units.factor("G")
            self._lmp.commands_list([f"fix fB magnets efield {B[0]:.17g} {B[1]:.17g} {B[2]:.17g}",
                                     "fix_modify fB energy yes"])
            self._B = np.asarray(spec.B, float).copy()
            self._fresh = True  # a new fix needs a full setup
        placed = position_commands(spec, self._offsets)
        if placed != self._placed:  # moved walls and indenters: equal-style variables, no new setup
            self._lmp.commands_list([c for c, old in zip(placed, self._placed) if c != old])
            self._placed = placed

    def _check_walls(self, pos, spec):
        """Rebuild with deeper LAMMPS wall planes if an atom went more than D / 2 behind a wall."""
        deep = [wall_depth_cm(w, pos) for w in spec.walls]
        if any(d > 0.5 * D for d, D in zip(deep, self._offsets)):
            self._offsets = [max(D, wall_offset_cm(w, pos)) for w, D in zip(spec.walls, self._offsets)]
            self._build(spec)

    def evaluate(self, positions, dipoles):
        spec = spec_from_terms(self.terms)
        pos = np.asarray(positions, float)[:, :2]
        if spec.structure() != self._structure:
            self._offsets = [wall_offset_cm(w, pos) for w in spec.walls]
            self._build(spec)
        if spec.walls:
            self._check_walls(pos, spec)
        self._sync_parameters(spec)
        self._check_cutoff(pos, spec)
        L, n = self._lmp, self.model.n_atoms
        cm, emu = units.factor("cm"), units.factor("emu")
        ids = L.numpy.extract_atom("id")
        row = np.asarray(ids, np.int64) - 1
        own = row < n
        x = L.numpy.extract_atom("x")
        mu = L.numpy.extract_atom("mu")
        x[own, :2] = pos[row[own]] / cm
        x[own, 2] = 0.0
        mu[own, :3] = np.asarray(dipoles, float)[row[own]] / emu
        for s, (p, m) in enumerate(spec.sources):
            k = np.flatnonzero(row == n + s)
            x[k] = np.asarray(p) / cm
            mu[k, :3] = np.asarray(m) / emu
        mu[:, 3] = np.linalg.norm(mu[:, :3], axis=1)
        # After the first full setup, one step without any integrator: positions stay put,
        # LAMMPS rebuilds neighbour lists only when an atom moved half the skin, and the
        # new step number makes every compute evaluate afresh. ("run 0 pre no" would
        # recompute nothing.)
        self.n_calls += 1
        L.command("run 0 post no" if self._fresh else "run 1 pre no post no")
        if self._fresh:
            self.n_setups += 1
            self._fresh = False
        f = L.numpy.extract_atom("f")
        tq = L.numpy.extract_atom("torque")
        forces = np.zeros((n, 2))
        torques = np.zeros(n)
        forces[row[own]] = f[own, :2] * units.factor("dyn")
        torques[row[own]] = tq[own, 2] * units.factor("dyn") * cm
        energies = self._energies()
        self._fix_results(spec, pos)
        return energies, forces, torques

    def _fix_results(self, spec, pos):
        """Reactions (N) from the wall and indenter fixes' global vectors; positions; counts."""
        from lammps import LMP_STYLE_GLOBAL, LMP_TYPE_VECTOR
        dyn = units.factor("dyn")
        for t in list(spec.walls) + list(spec.indenters):
            fid, how = self._reactions[t.name]
            if how[0] == "dim":
                reaction = np.zeros(2)
                reaction[how[1]] = how[2] * self._lmp.extract_fix(fid, LMP_STYLE_GLOBAL, LMP_TYPE_VECTOR, 0, 0)
            else:
                reaction = np.array([self._lmp.extract_fix(fid, LMP_STYLE_GLOBAL, LMP_TYPE_VECTOR, k, 0)
                                     for k in range(2)])
            reaction = reaction * dyn
            p = pos[t.idx]
            if t in spec.walls:
                s = (p - np.asarray(t.position, float)) @ t.normal
                self.term_results[t.name] = {f"{t.name}_reaction": reaction,
                                             f"{t.name}_position": np.array(t.position, float),
                                             f"{t.name}_count": int((s < t.cutoff).sum())}
            else:
                r2 = ((p - np.asarray(t.center, float)) ** 2).sum(1)
                self.term_results[t.name] = {f"{t.name}_reaction": reaction,
                                             f"{t.name}_center": np.array(t.center, float),
                                             f"{t.name}_count": int((r2 < t.radius ** 2).sum())}

    def _energies(self):
        L = self._lmp
        thermo = L.last_thermo()
        erg = units.factor("erg")
        out = {}
        for term, sources in self._energy.items():
            e = 0.0
            for kind, ident in sources:
                if kind == "thermo":
                    e += thermo[ident]
                elif kind == "compute":
                    e += thermo[f"c_{ident}"]
                elif kind == "fix":
                    e += thermo[f"f_{ident}"]
                else:  # Hookean contact: U = F^2 / 2k from each touching pair's force
                    e += self._contact_energy(ident)
            out[term] = float(e) * erg
        return out

    def _contact_energy(self, ident):
        c = self.spec.contact
        L = self._lmp
        from lammps import LMP_STYLE_LOCAL, LMP_TYPE_VECTOR
        F = L.numpy.extract_compute(ident, LMP_STYLE_LOCAL, LMP_TYPE_VECTOR)
        if F is None or len(F) == 0:
            F = np.zeros(0)
        if len(set(c.kmat[c.kmat > 0].tolist())) != 1:
            raise ParameterError(f"{c.name}: the LAMMPS contact energy needs one stiffness for all "
                                 "set pairs; forces are exact either way")
        k = float(c.kmat[c.kmat > 0][0]) / units.factor("dyn/cm")
        F = np.asarray(F)
        touching = F[F > 0]
        self.term_results[c.name] = {f"{c.name}_count": int(touching.size),
                                f"{c.name}_max_overlap": float(touching.max(initial=0.0) / k) * units.factor("cm"),
                                f"{c.name}_tangential_energy": 0.0}
        return float((F ** 2).sum() / (2.0 * k))

    def _check_cutoff(self, pos, spec):
        """'All pairs' is a cutoff of twice the initial span: rebuild if the magnets spread beyond it."""
        mags = self.model.magnets
        pts = [np.column_stack([pos[mags], np.zeros(len(mags))])] + [p[None] for p, _ in spec.sources]
        pts = np.vstack(pts) / units.factor("cm")
        if len(pts) > 1 and np.ptp(pts, axis=0).sum() > 0.9 * self._big:
            self._big = 2.0 * float(np.ptp(pts, axis=0).sum())
            self._build(spec)


class _LammpsTerm(Term):
    """Stands in for one magase term; the first of them carries all LAMMPS forces and torques."""

    def __init__(self, engine, term, carries_forces):
        self.engine, self.term, self.carries = engine, term, carries_forces
        self.name = term.name

    def compute(self, state):
        key = id(state)
        cache = self.engine._last
        if cache is None or cache[0] != key:
            if not np.isfinite(state.positions).all():
                raise NonFiniteError("non-finite positions reached the LAMMPS backend")
            self.engine._last = (key, state, *self.engine.evaluate(state.positions, state.dipoles))
            cache = self.engine._last
        _, _, energies, forces, torques = cache
        if self.carries:
            state.forces += forces
            state.torques += torques
        return energies.get(self.name, 0.0)

    def results(self):
        # the wrapped term never ran: only what LAMMPS measured is reported
        return dict(self.engine.term_results.get(self.name, {}))

    def parameters(self):
        return self.term.parameters()

    def state_key(self):
        return self.term.state_key()


class LammpsCalculator(MagnetoMechanical):
    """:class:`MagnetoMechanical` with its terms evaluated by LAMMPS (same arguments).

    model, terms, field, dipole_cutoff, extra_terms: as for MagnetoMechanical
    (supported: springs, dipoles with or without cutoff, UniformField,
    DipoleSource and FieldSum fields, conservative Contact, HarmonicWall,
    SoftWall on an axis-aligned face, CylindricalIndenter). workdir: a folder
    to keep LAMMPS' data file in (default: temporary). Extra result:
    ``lammps_setups`` (neighbour-list builds so far).
    """

    backend = "lammps"

    def __init__(self, model, terms=("springs", "dipoles"), field=None, dipole_cutoff=None,
                 extra_terms=(), workdir=None, **kwargs):
        super().__init__(model, terms=terms, field=field, dipole_cutoff=dipole_cutoff,
                         extra_terms=extra_terms, **kwargs)
        for t in self.terms:
            if getattr(t, "dissipative", False):
                raise ParameterError(f"{t.name}: the LAMMPS backend evaluates contact without damping "
                                     "or friction; set dissipative=False (quasi-static) or use "
                                     "MagnetoMechanical for MD with friction")
        self.engine = LammpsEngine(model, self.terms, workdir=workdir)
        self.engine._last = None
        self.terms = [_LammpsTerm(self.engine, t, i == 0) for i, t in enumerate(self.terms)]

    def calculate(self, atoms=None, properties=("energy",), system_changes=all_changes):
        self.engine._last = None  # never reuse an evaluation across calls
        super().calculate(atoms, properties, system_changes)
        self.results["lammps_setups"] = self.engine.n_setups

    def term(self, name):
        t = super().term(name)
        return t.term if isinstance(t, _LammpsTerm) else t

    def term_list(self):
        """The numba terms LAMMPS stands in for (live: a moved wall or ramped field is the same
        object), so the solvers' Hessians follow the LAMMPS run's parameters."""
        return [t.term if isinstance(t, _LammpsTerm) else t for t in self.terms]

    def set_time(self, t_ms):
        """Time (ms): moves every wrapped term on a prescribed path (walls, indenters) to it."""
        self.time = float(t_ms)
        for t in self.terms:
            inner = t.term if isinstance(t, _LammpsTerm) else t
            if hasattr(inner, "set_time"):
                inner.set_time(self.time)
