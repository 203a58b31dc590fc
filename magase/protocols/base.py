"""The increment loop shared by every protocol: load, relax, observe, write, resume.

A protocol is a list of load values. For increment i, :meth:`Protocol.run`

1. applies the load of increment i (``apply(i)``, absolute: the state of the
   loads follows from i alone, which is what makes resuming exact);
2. relaxes (:func:`~magase.solvers.relax`, quasi-static) or runs
   damped MD with the load ramped from the previous value (``dynamic=True``);
3. records observables: the load value, the energy and energy by term, the
   relaxation's fmax / steps / solver / wall time, and the protocol's own
   (reactions, angles, gaps) -- one row;
4. writes, in ``out``: a frame of ``trajectory.extxyz`` (arrays ``body``,
   ``dipole``, ``forces`` ... intact), ``observables.csv``, ``results.json``
   and ``checkpoint.npz`` (exact positions, momenta, moments, rows).

An interrupted run started again with the same ``out`` resumes after the
last checkpoint and gives the same final result (quasi-static: bit for bit).
A checkpoint is resumed from only if its fingerprint matches: the protocol
and its settings, the starting state (positions, moments), the model
(:meth:`~magase.model.Model.fingerprint`), every term's parameters
(:meth:`~magase.calculators.base.Term.parameters`), the constraints, the
backend and magase's own code (:func:`code_digest`); otherwise the run warns (:class:`~magase.errors.StaleCheckpointWarning`,
"checkpoint in DIR belongs to another run: starting afresh") and starts afresh.
A relaxation that misses its tolerance is recorded in the row
(``converged`` = 0) and in ``results.json["failures"]`` with advice, never
reported as converged. A dynamic (MD) increment whose state is still moving at its
end is recorded the same way: it is not an equilibrium.
"""
from __future__ import annotations

import hashlib
import json
import os
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import analysis
from ..calculators.base import _canonical, parameters_digest
from ..errors import StaleCheckpointWarning
from ..grips import Grip
from ..solvers import MDSettings, Relaxation, generalized_fmax, run_md
from ..solvers.stability import dynamic_equilibrium_check
from .branches import PathFollower

TRAJ, CSV, RESULTS, CHECKPOINT = "trajectory.extxyz", "observables.csv", "results.json", "checkpoint.npz"
EVENTS = "events.extxyz"


@dataclass
class ProtocolResult:
    """rows: one dict per completed increment; failures: rows' failure records."""
    name: str
    rows: list
    failures: list
    wall_s: float
    out: str | None = None
    summary: dict = field(default_factory=dict)
    complete: bool = True

    def column(self, key):
        """One observable over the increments, as an array."""
        return np.array([r.get(key, np.nan) for r in self.rows])

    @property
    def converged(self):
        return not self.failures


def _atomic_write(path, text):
    tmp = Path(str(path) + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    return x


def backend_name(calc):
    """'numba', 'lammps', or for a sum of calculators (the scenes' SumCalc) their backends joined by '+'
    ('lammps+numba'); another ASE calculator by its class name."""
    subs = getattr(calc, "calcs", None)
    if subs is not None:
        names = []
        for c in subs:
            n = backend_name(c)
            if n not in names:
                names.append(n)
        return "+".join(names)
    return getattr(calc, "backend", type(calc).__name__)


def calculator_fingerprint(calc):
    """What a calculator's results depend on besides the state: backend, model, terms' parameters."""
    if calc is None:
        return None
    model = getattr(calc, "model", None)
    return {"backend": backend_name(calc),
            "model": model.fingerprint() if hasattr(model, "fingerprint") else None,
            "terms": [[type(t).__name__, getattr(t, "name", ""),
                       parameters_digest(t.parameters()) if hasattr(t, "parameters") else repr(t)]
                      for t in getattr(calc, "terms", [])]}


def _state_digest(atoms):
    """Digest of the starting state: positions, momenta, moments and their angles."""
    return parameters_digest({k: atoms.arrays[k] for k in ("positions", "momenta", "dipole", "dipole_angle")
                              if k in atoms.arrays})


_CODE = []


def code_digest():
    """16 hex digits hashing magase's own .py files (names and bytes; once per process, about 10 ms):
    a checkpoint written by other code is not resumed from. (A fix to a solver changes the rows
    after it; a resume would keep the old rows before it and mix the two in one curve.)"""
    if not _CODE:
        from .. import _sources_hash
        _CODE.append(_sources_hash(None))
    return _CODE[0]


def _constraints_digest(atoms):
    return parameters_digest([c.todict() if hasattr(c, "todict") else type(c).__name__ for c in atoms.constraints])


class Protocol:
    """Base protocol (see module docstring). Subclasses set ``parameter`` (column name with
    unit, e.g. ``"B_mT"``), implement :meth:`set_value` and optionally :meth:`observe`,
    :meth:`summary`, ``plots``.

    atoms : ase.Atoms with calculator and constraints (from ``model.to_atoms()``).
    values : sequence of load values, one per increment.
    solver, fmax (N), steps, maxstep (mm), md (:class:`MDSettings`): see :func:`relax`.
    dynamic : with solver="md", run md.steps MD steps per increment with the load
        ramped linearly from the previous value (the paper's way); no equilibrium required.
    observables : extra callables atoms -> dict of scalars, recorded every increment.
    branch, bracket_tol, perturbation_mm, snap_ratio : how the path is followed through
        instabilities (:class:`~magase.protocols.branches.PathFollower`): bifurcations and
        snaps are bracketed and recorded in ``results.json["events"]`` (their modes in
        ``events.extxyz``); ``branch="none"`` only relaxes (saddles escaped as the solver will).
    refine_depth : an increment whose relaxation turns elastic triangles inside out (status
        "inverted") is retried from the last good state in halved sub-increments, down to
        1 / 2**refine_depth of its step (:mod:`~magase.protocols.refine`); recorded in its row
        (``substeps``, ``refine_depth``, ``inverted_tries``); 0: never.
    stop_when : optional callable row -> reason (str) or None: after a row with a reason the path
        ends, the increments left are not run, and ``results.json["stopped"]`` says after which
        increment and why (e.g. a state the model cannot represent: the path beyond it means
        nothing). A resume stops there too.
    """

    name = "protocol"
    parameter = "value"
    plots: list = []
    stop_when = None
    start_value = None  # the load value of the starting state, if there is one (refines a first increment)

    def __init__(self, atoms, values, *, solver="auto", fmax=1e-5, steps=2000, maxstep=None, md=None,
                 dynamic=False, observables=(), name=None, branch="lower", bracket_tol=None,
                 perturbation_mm=1e-3, snap_ratio=20.0, refine_depth=4):
        self.atoms = atoms
        self.values = list(values)
        self.solver, self.fmax, self.steps, self.maxstep = solver, float(fmax), int(steps), maxstep
        self.md = md if md is not None else (MDSettings() if solver == "md" else None)
        self.dynamic = bool(dynamic)
        if self.dynamic and solver != "md":
            raise ValueError("dynamic=True runs MD: give solver='md' and md=MDSettings(...)")
        self.extra_observables = list(observables)
        if name is not None:
            self.name = name
        self.path = {"branch": branch, "bracket_tol": bracket_tol, "perturbation_mm": perturbation_mm,
                     "snap_ratio": snap_ratio, "refine_depth": int(refine_depth)}
        self.follower = None

    # ------------------------------------------------------------ to override
    def set_value(self, value):
        """Put the load at ``value`` (absolute)."""
        raise NotImplementedError

    def apply(self, i):
        """Set every load as it is at increment ``i``."""
        self.set_value(self.values[i])

    def observe(self) -> dict:
        """Protocol-specific observables of the relaxed ``self.atoms``."""
        return {}

    def summary(self, rows) -> dict:
        """Key quantities (with units in their names) from the rows."""
        return {}

    def parameters(self) -> dict:
        """Parameters with units, for results.json."""
        return {}

    # ------------------------------------------------------------ the loop
    def _fingerprint(self):
        # everything the rows depend on: a checkpoint made otherwise is not resumed from.
        # The starting state is taken once, at the first call (in _restore, before any load);
        # terms, calculators and constraints as they stand: both the checkpoint (after
        # increment i) and _restore (after apply(next - 1)) see the loads of the same increment.
        if getattr(self, "_fp_start", None) is None:
            self._fp_start = _state_digest(self.atoms)
            for c in self.atoms.constraints:  # a grip's reference is the starting state (else it is taken at
                if isinstance(c, Grip):         # its first act: after the checkpoint's digest, not before)
                    c.take_reference(self.atoms)
        a = self.atoms
        calcs = [("atoms.calc", calculator_fingerprint(a.calc))]
        for k, v in sorted(vars(self).items()):  # e.g. Indentation's full and released calculators
            if k != "atoms" and v is not a.calc and hasattr(v, "terms") and hasattr(v, "get_potential_energy"):
                calcs.append((k, calculator_fingerprint(v)))
        key = json.dumps(_jsonable([self.name, [repr(v) for v in self.values], len(self.atoms), self.solver,
                                    self.fmax, self.steps, self.maxstep, self.dynamic, self.parameters(),
                                    None if self.md is None else _canonical(vars(self.md)),
                                    backend_name(a.calc), self._fp_start, calcs, _constraints_digest(a),
                                    self.path, code_digest()]),
                         sort_keys=True, default=repr)
        return hashlib.sha1(key.encode()).hexdigest()

    def _relax(self, i):
        a = self.atoms
        if not self.dynamic:
            if self.follower is None:
                self.follower = PathFollower(self, **self.path)
            from ..jumps import expected
            with expected():  # the follower detects snaps and bifurcations itself and bisects to them
                return self.follower.increment(i)
        v1 = self.values[i]
        v0 = self.values[i - 1] if i > 0 else v1
        numeric = all(isinstance(v, (int, float, np.number)) for v in (v0, v1))
        if numeric:
            self.set_value(v0)
            load = lambda f: self.set_value(v0 + f * (v1 - v0))  # noqa: E731
        else:
            self.apply(i)
            load = None
        md = self.md
        out = run_md(a, md.timestep, md.steps, md.friction, check_every=md.check_every, load=load,
                     safety=md.safety)
        self.apply(i)
        fm = generalized_fmax(a)
        settle = getattr(md, "settle_steps", 0)
        if fm >= self.fmax and settle > 0:  # the ramp is done: damped MD at its final load until it is at rest
            s = run_md(a, md.timestep, settle, md.friction, fmax=self.fmax, check_every=md.check_every,
                       safety=md.safety)
            out = {"steps": out["steps"] + s["steps"], "wall_s": out["wall_s"] + s["wall_s"]}
            fm = generalized_fmax(a)
        ok = fm < self.fmax
        stab = dynamic_equilibrium_check(a) if ok else None  # MD cannot see a saddle: its lowest eigenvalue can
        if stab is not None and stab.verdict == "saddle":
            return Relaxation(False, "md-dynamic", out["steps"], fm, float(a.get_potential_energy()), out["wall_s"],
                              f"md-dynamic: saddle (lowest eigenvalue {stab.eigenvalues[0]:.3g} N/mm) at zero force",
                              status="saddle", stability=stab)
        return Relaxation(ok, "md-dynamic", out["steps"], fm, float(a.get_potential_energy()), out["wall_s"],
                          "" if ok else f"md-dynamic: fmax {fm:.3g} N > {self.fmax:.3g} N at the end of the "
                          f"increment's {out['steps']} MD steps (settle budget {settle}): not at equilibrium (raise md.steps, "
                          "md.settle_steps or the friction, or use a quasi-static solver)", stability=stab)

    def _row(self, i, rel):
        a = self.atoms
        v = self.values[i]
        row = {"increment": i, self.parameter: v if isinstance(v, (int, float, np.number)) else str(v),
               "energy_mJ": float(a.get_potential_energy())}
        for k, e in a.calc.results.get("term_energies", {}).items():
            row[f"E_{k}_mJ"] = float(e)
        row.update({"fmax_N": rel.fmax_N, "converged": int(rel.converged), "steps": rel.steps,
                    "solver": rel.solver, "relax_s": round(rel.wall_s, 4), "status": rel.status})
        if getattr(rel, "stability", None) is not None and rel.stability.eigenvalues:
            row["lambda_min_N_per_mm"] = float(rel.stability.eigenvalues[0])
            row["stability"] = rel.stability.verdict
        if getattr(rel, "spent", None) is not None:  # every relaxation of the increment, checks included
            row["steps_all"], row["relax_all_s"] = int(rel.spent[0]), round(float(rel.spent[1]), 4)
        if getattr(rel, "fallback", ""):
            row["fallback"] = rel.fallback
        if getattr(rel, "refinement", None):  # the increment was retried in sub-increments (protocols.refine)
            row.update(rel.refinement)
        if getattr(rel, "release_mJ", None) is not None:  # energy released at fixed load (PathFollower)
            row["release_mJ"] = rel.release_mJ
        if getattr(rel, "start_crossed", False):  # the predictor's start crossed: started from the plain move
            row["start_crossed"] = 1
        row.update(self.observe())
        for fn in self.extra_observables:
            row.update(fn(a))
        return _jsonable(row)

    def _write_frame(self, path, row):
        from .frames import append_frame  # ASE's extxyz bytes, 2.4 x faster
        f = self.atoms.get_forces(apply_constraint=False)
        a = viewer_frame(self.atoms)
        a.new_array("forces_raw", f)
        a.info.update({k: v for k, v in row.items() if isinstance(v, (int, float, str))})
        append_frame(path, a)

    def _checkpoint(self, out, nxt, rows, failures, wall):
        a = self.atoms
        data = {"positions": a.positions, "momenta": a.get_momenta(), "next": np.array(nxt),
                "rows": np.array(json.dumps(rows)), "failures": np.array(json.dumps(failures)),
                "wall": np.array(wall), "fingerprint": np.array(self._fingerprint()),
                # the frame files' lengths now: a resume cuts them back to these, which also drops
                # a frame half written when the run was interrupted
                **{f"bytes_{f}": np.array((out / f).stat().st_size if (out / f).exists() else 0)
                   for f in (TRAJ, EVENTS)}}
        for k in ("dipole", "dipole_angle"):
            if k in a.arrays:
                data[k] = a.arrays[k]
        if self.follower is not None:  # the path's memory, so a resumed run predicts as an unbroken one
            data.update(self.follower.state_arrays())
        tmp = out / (CHECKPOINT + ".tmp.npz")
        np.savez(tmp, **data)
        os.replace(tmp, out / CHECKPOINT)

    def _restore(self, out):
        self._fingerprint()  # takes the starting state now, before any load is applied
        ck = out / CHECKPOINT
        if not ck.exists():
            return None
        a = self.atoms
        try:
            d = np.load(ck, allow_pickle=False)
            saved, nxt = str(d["fingerprint"]), int(d["next"])
        except Exception as exc:  # unreadable or of an older format
            warnings.warn(f"checkpoint in {out} is unreadable ({type(exc).__name__}: {exc}): starting afresh",
                          StaleCheckpointWarning, stacklevel=3)
            return None
        if nxt > len(self.values):  # a run of more increments (its fingerprint cannot be taken here)
            warnings.warn(f"checkpoint in {out} belongs to another run: starting afresh (it has {nxt} "
                          f"increments done, this protocol {len(self.values)} in all)", StaleCheckpointWarning,
                          stacklevel=3)
            return None
        start = (a.calc, {k: a.arrays[k].copy() for k in ("positions", "momenta", "dipole", "dipole_angle")
                          if k in a.arrays})
        if nxt > 0:
            self.apply(nxt - 1)  # the loads the checkpoint was taken at
        if saved != self._fingerprint():
            # a different run in this folder: back to the starting state, and say so
            a.calc = start[0]
            for k, v in start[1].items():
                a.arrays[k][...] = v
            warnings.warn(f"checkpoint in {out} belongs to another run: starting afresh (its model, terms, "
                          "constraints, backend, starting state, settings or magase's code differ)",
                          StaleCheckpointWarning,
                          stacklevel=3)
            return None
        a.set_positions(d["positions"], apply_constraint=False)
        a.set_momenta(d["momenta"], apply_constraint=False)
        for k in ("dipole", "dipole_angle"):
            if k in d:
                a.arrays[k] = d[k].copy()
        if not self.dynamic:
            self.follower = PathFollower(self, **self.path)
            self.follower.load_state(d)
        nbytes = {f: int(d[f"bytes_{f}"]) for f in (TRAJ, EVENTS) if f"bytes_{f}" in d}
        return nxt, json.loads(str(d["rows"])), json.loads(str(d["failures"])), float(d["wall"]), nbytes

    def _results(self, rows, failures, wall, complete):
        a = self.atoms
        return _jsonable({
            "protocol": self.name, "status": "complete" if complete else "running",
            "increments": len(self.values), "completed": len(rows),
            "parameter": self.parameter, "parameters": self.parameters(),
            "solver": self.solver, "fmax_N": self.fmax, "steps": self.steps, "dynamic": self.dynamic,
            "md": None if self.md is None else vars(self.md),
            "backend": backend_name(a.calc), "atoms": len(a), "wall_time_s": wall,
            "key_quantities": self.summary(rows) if rows else {},
            "events": self._events(), "fallbacks": [{"increment": r["increment"], "fallback": r["fallback"]}
                                                      for r in rows if r.get("fallback")],
            "failures": failures, "converged": not failures, "stopped": getattr(self, "stopped", None),
            "files": {"trajectory": TRAJ, "observables": CSV}, "plots": self.plots})

    def _events(self):
        """Bifurcations and snaps found so far (without their modes), for results.json."""
        evs = [] if self.follower is None else self.follower.events
        return [{k: v for k, v in e.items() if k != "mode"} for e in evs]

    def _write_events(self, out, done):
        """events.extxyz: one frame per event not yet written, the mode as per-atom array ``mode``."""
        from ase.io import write
        evs = [] if self.follower is None else self.follower.events
        for e in evs[done:]:
            if e.get("mode") is None:
                continue
            a = self.atoms.copy()
            a.set_constraint()
            a.calc = None
            m = np.zeros((len(a), 3))
            m[:, :2] = e["mode"]
            a.new_array("mode", m)
            a.info.update({"kind": e["kind"], "critical": e["critical"], "increment": e["increment"]})
            write(out / EVENTS, a, format="extxyz", append=True)
        return len(evs)

    def run(self, out=None, resume=True, progress=None, stop_after=None, plot=True):
        """Run every increment (see module docstring); returns a :class:`ProtocolResult`.

        out : folder for the outputs (None: nothing written, no resume).
        resume : continue from ``out``'s checkpoint if it belongs to this protocol.
        progress : tqdm bar (None: only on a terminal).
        stop_after : stop after this many increments (as if interrupted; for tests).
        """
        from tqdm.auto import tqdm
        out = None if out is None else Path(out)
        start, rows, failures, wall0 = 0, [], [], 0.0
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
            got = self._restore(out) if resume else None
            if got is None:
                for f in (TRAJ, CSV, RESULTS, CHECKPOINT, EVENTS):
                    (out / f).unlink(missing_ok=True)
            else:
                start, rows, failures, wall0, nbytes = got
                _truncate_frames(out / TRAJ, start, nbytes.get(TRAJ))
                if EVENTS in nbytes:  # events written after the checkpoint are found and written again
                    _cut_to(out / EVENTS, nbytes[EVENTS])
        t0 = time.perf_counter()
        show = sys.stderr.isatty() if progress is None else progress
        bar = tqdm(total=len(self.values), initial=start, desc=self.name, disable=not show, leave=False)
        last = [0.0]

        def on_step(info):  # a long relaxation shows its steps, fmax and energy on the bar
            now = time.perf_counter()
            if now - last[0] > 0.5:
                last[0] = now
                bar.set_postfix_str(f"{info['solver']} step {info['steps']}, fmax {info['fmax_N']:.2e} N, "
                                    f"E {info['energy_mJ']:.6g} mJ")

        self.on_step = on_step
        complete = True
        written = 0
        self.stopped = None
        for i in range(start, len(self.values)):
            why = self.stop_when(rows[-1]) if rows and self.stop_when is not None else None
            if why:  # also after a resume
                self.stopped = {"after_increment": rows[-1]["increment"], "reason": why,
                                "not_run": len(self.values) - i}
                break
            if stop_after is not None and i - start >= stop_after:
                complete = False
                break
            rel = self._relax(i)
            row = self._row(i, rel)
            rows.append(row)
            if out is not None:
                written = self._write_events(out, written)
            if not rel.converged:  # dynamic increments too: a state still moving is not an equilibrium
                failures.append({"increment": i, self.parameter: row[self.parameter], "message": rel.message})
            wall = wall0 + time.perf_counter() - t0
            if out is not None:
                self._write_frame(out / TRAJ, row)
                _atomic_write(out / CSV, analysis.rows_to_csv(rows))
                self._checkpoint(out, i + 1, rows, failures, wall)
                _atomic_write(out / RESULTS, json.dumps(self._results(rows, failures, wall, False), indent=1))
            bar.update(1)
            bar.set_postfix(fmax=f"{rel.fmax_N:.1e}", ok=rel.converged)
        bar.close()
        wall = wall0 + time.perf_counter() - t0
        res = ProtocolResult(self.name, rows, failures, wall, None if out is None else str(out),
                             self.summary(rows) if rows else {}, complete)
        if out is not None:
            _atomic_write(out / RESULTS, json.dumps(self._results(rows, failures, wall, complete), indent=1))
            if plot and complete and self.plots:
                from .plots import plot_folder
                plot_folder(out)
        return res


def viewer_frame(atoms, results=False):
    """A calculator- and constraint-free copy of ``atoms`` for trajectory files and viewers.

    Besides magase's arrays it carries ``moment`` (N, 3), the current magnetic moments in A m^2
    (a name plain ``ase.io.read`` keeps as an array; ``dipole`` it files under the calculator's
    results), and ``initial_magmoms``: each magnet's moment *direction* as a 2 mm vector, which
    ``ase gui`` draws as an arrow (View > Show magmoms) -- directions only, since the moments
    themselves (1e-3 to 1 A m^2) would be invisible or huge at ase gui's scale.
    results : keep the energy (mJ) and raw forces (N) as a single-point calculator.
    """
    a = atoms.copy()
    a.set_constraint()
    a.calc = None
    if results and atoms.calc is not None:  # energy and forces as ASE's own extxyz writer keeps them
        from ase.calculators.singlepoint import SinglePointCalculator
        a.calc = SinglePointCalculator(a, energy=float(atoms.get_potential_energy()),
                                       forces=atoms.get_forces(apply_constraint=False))
    mu = np.asarray(atoms.arrays.get("dipole", np.zeros((len(atoms), 3))), float)
    a.new_array("moment", mu.copy())
    n = np.linalg.norm(mu, axis=1)
    a.set_initial_magnetic_moments(np.where(n[:, None] > 0, 2.0 * mu / np.where(n > 0, n, 1.0)[:, None], 0.0))
    return a


def read_trajectory(path, index=":"):
    """Frames of a magase extxyz trajectory with every per-atom array in ``atoms.arrays``.

    ``ase.io.read`` files a per-atom array named like a calculator property
    (``dipole``) under ``atoms.calc.results``; this puts it back in the arrays
    so frames carry it as ``model.to_atoms()`` does.
    """
    from ase.io import read
    frames = read(path, index=index, format="extxyz")
    one = not isinstance(frames, list)
    for a in [frames] if one else frames:
        res = getattr(a.calc, "results", {})
        dip = res.get("dipole")
        if dip is not None and np.ndim(dip) == 2 and len(dip) == len(a):
            a.new_array("dipole", np.asarray(dip, float))
            res.pop("dipole")
    return frames


def _cut_to(path, nbytes):
    """Cut ``path`` back to its first ``nbytes`` bytes (0: remove it); False if it is shorter."""
    if not path.exists():
        return nbytes == 0
    if path.stat().st_size < nbytes:
        return False
    if nbytes == 0:
        path.unlink()
    else:
        with open(path, "r+b") as f:
            f.truncate(nbytes)
    return True


def _truncate_frames(path, n, nbytes=None):
    """Keep the first n frames of an extxyz file (frames written after the last checkpoint go).

    nbytes : the file's length when the checkpoint was taken; the file is cut back to it, which
    also drops a frame half written by an interrupted run (which no extxyz reader can parse).
    """
    if not path.exists():
        return
    if nbytes is not None and _cut_to(path, nbytes):
        return
    from ase.io import write
    try:
        frames = read_trajectory(path)
    except Exception as exc:  # damaged (a checkpoint of an older magase, or edited): kept aside
        path.replace(path.with_name(path.name + ".damaged"))
        warnings.warn(f"{path} is unreadable ({exc}); moved to {path.name}.damaged, the resumed run "
                      "writes its frames from the checkpoint on", StaleCheckpointWarning, stacklevel=3)
        return
    if len(frames) != n:
        path.unlink()
        for a in frames[:n]:
            write(path, a, format="extxyz", append=True)
