"""The contract every energy term follows.

A term is a small class that owns its parameters (validated, with units) and
calls a pure numba kernel. The combined calculator
(:class:`magase.calculators.MagnetoMechanical`) builds one :class:`State` per
evaluation and hands it to each term in turn:

* ``term.bind(model)`` once, when the calculator is built: the term reads the
  static data it needs (bonds, boundary nodes, radii, bodies) from the model;
* ``term.compute(state) -> float``: returns the term's energy (mJ) and *adds*
  its forces (N) into ``state.forces`` (shape (N, 2)) and the torque about z
  (N mm) on each atom's dipole into ``state.torques`` (shape (N,)). The
  calculator turns dipole torques into forces on the magnet's rigid body.
* ``term.results() -> dict``: extra per-term results after ``compute``
  (e.g. the reaction force on a wall), merged into ``calc.results``.
* ``term.parameters() -> dict``: every parameter the term's result depends
  on (scalars, tuples, arrays, nested dicts for fields), keyed by attribute
  name. Protocol fingerprints hash it (:func:`parameters_digest`), so a
  checkpoint is never resumed with other parameters;
* ``term.state_key()``: derived from ``parameters()`` (:func:`key_of`), so a
  changed parameter -- a wall that moved, a stiffness that was edited, a field
  that was ramped -- can never return a stale result. Compared with ``==`` on
  every evaluation, so it is cheap: scalars and small arrays (up to
  ``SMALL_ARRAY`` entries) by value; a large array by identity when it is
  frozen (read-only: the terms freeze the big static arrays they copy at
  ``bind``, so an in-place edit raises instead of going unseen, and a new
  array is a new key), else by value (correct, but O(size) per call).

Optional capabilities, declared by the term (the solvers ask for them and
never test a term's class):

* ``hessian_kind``: ``"atoms"`` -- ``term.hessian(state)`` returns the closed-form
  second derivatives as COO triplets in the 2N planar coordinates
  (:mod:`magase.calculators.blocks`); ``"magnets"`` -- the term acts on magnet
  sites only (through their positions and moments), so the solvers
  differentiate its generalized force numerically in the few body
  coordinates; ``None`` -- no Hessian (the exact Newton solver refuses the
  term by name and ``relax(solver="auto")`` reports its fallback);
* ``one_body``: True for a ``"magnets"`` term that is a sum over magnets of a function of
  each magnet's own pose and moment (external fields): its Hessian is block diagonal by body;
* ``term.stiffness(state)``: (N,) upper bound of the stiffness (N/mm) the term
  adds to each atom, for the MD time-step guard (springs are counted from
  their Hessian).

Positions are planar: ``state.positions`` is (N, 2) in mm, C-contiguous
float64. ``state.dipoles`` is (N, 3) in A m^2, the *current* moments (already
rotated with their bodies). ``state.velocities`` is (N, 2) in mm/ms, or None
when the atoms carry no momenta (minimization).
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field

import numpy as np

#: arrays up to this size enter a state key by value; larger ones by identity when frozen
SMALL_ARRAY = 64


def frozen(a, dtype=float):
    """A read-only C-contiguous copy of ``a``: bound static data whose in-place edit must raise."""
    out = np.array(a, dtype=dtype, order="C", copy=True)
    out.flags.writeable = False
    return out


class _Identity:
    """Key part for an object compared by identity (holds a reference: its id cannot be reused)."""

    __slots__ = ("obj",)

    def __init__(self, obj):
        self.obj = obj

    def __eq__(self, other):
        return isinstance(other, _Identity) and other.obj is self.obj

    __hash__ = None

    def __repr__(self):
        return f"<same {type(self.obj).__name__} {id(self.obj):#x}>"


class _LargeArray:
    """Key part for a large *writeable* array: identity and a copy of its values (O(size) per call)."""

    __slots__ = ("obj", "values")

    def __init__(self, a):
        self.obj = a
        self.values = a.copy()

    def __eq__(self, other):
        return (isinstance(other, _LargeArray) and other.obj is self.obj
                and other.values.shape == self.values.shape and bool(np.array_equal(other.values, self.values)))

    __hash__ = None


_SCALARS = frozenset([type(None), bool, int, float, str, np.float64, np.float32, np.int64, np.int32, np.bool_])


def key_of(value):
    """Cheap comparable key of a parameter value (see the module docstring).

    Exact type tests first: this runs for every term on every evaluation.
    """
    t = type(value)
    if t in _SCALARS:
        return value
    if t is np.ndarray:
        if value.size <= SMALL_ARRAY:
            return (value.shape, value.dtype, value.tobytes())
        # frozen (read-only): cannot change in place, so the same object is the same values
        return _LargeArray(value) if value.flags.writeable else _Identity(value)
    if t is dict:
        return tuple([(k, key_of(v)) for k, v in value.items()])
    if t is tuple or t is list:
        return tuple([key_of(v) for v in value])
    if isinstance(value, (np.number, np.bool_, str)):
        return value
    if isinstance(value, np.ndarray):
        return key_of(np.asarray(value))
    return _Identity(value)  # callables and other objects: identity (a mutated closure is not seen)


def _canonical(value):
    """JSON-able, process-independent form of a parameter value (for fingerprints)."""
    if value is None or isinstance(value, (bool, str, np.bool_)):
        return bool(value) if isinstance(value, np.bool_) else value
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return repr(float(value))  # exact
    if isinstance(value, np.ndarray):
        a = np.ascontiguousarray(value)
        return {"array": hashlib.sha1(a.tobytes()).hexdigest(), "dtype": str(a.dtype), "shape": list(a.shape)}
    if isinstance(value, dict):
        return {str(k): _canonical(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [_canonical(v) for v in value]
    if callable(value):  # a function is known by its name; its closure and code are not hashed
        return {"callable": f"{getattr(value, '__module__', '?')}.{getattr(value, '__qualname__', type(value).__name__)}"}
    if hasattr(value, "parameters"):
        return {"object": type(value).__name__, "parameters": _canonical(value.parameters())}
    return {"object": type(value).__name__, "repr": repr(value)}


def parameters_digest(params) -> str:
    """sha1 of a term's ``parameters()`` (or any nest of them), stable across processes."""
    return hashlib.sha1(json.dumps(_canonical(params), sort_keys=True).encode()).hexdigest()


@dataclass
class State:
    positions: np.ndarray  # (N, 2) mm
    dipoles: np.ndarray  # (N, 3) A m^2, current orientation
    velocities: np.ndarray | None  # (N, 2) mm/ms or None
    forces: np.ndarray  # (N, 2) N, accumulated by the terms
    torques: np.ndarray  # (N,) N mm about z on each atom's dipole
    magnets: np.ndarray  # indices of atoms that carry a nonzero dipole
    time: float = 0.0  # ms, for terms that move on a prescribed path
    extra: dict = field(default_factory=dict)


class Term:
    """Base class of an energy term (see the module docstring)."""

    #: key of this term in ``calc.results['term_energies']``
    name = "term"
    #: True when the term needs ``state.velocities`` (damping, friction)
    needs_velocities = False

    def bind(self, model) -> None:  # pragma: no cover - trivial default
        """Read static data from the :class:`magase.model.Model`."""

    def compute(self, state: State) -> float:
        raise NotImplementedError

    def results(self) -> dict:
        return {}

    def parameters(self) -> dict:
        """Every parameter the term's result depends on, by attribute name (see module docstring).

        A term whose result depends on anything else than the state must list
        it here: the default ``state_key`` and protocol fingerprints see only this.
        """
        return {}

    def state_key(self):
        return key_of(self.parameters())

    def describe(self) -> str:
        """One line saying what the term is, with its main parameters and units (for results.json)."""
        return self.name

    #: "atoms", "magnets" or None (module docstring)
    hessian_kind = None

    #: True for a "magnets" term with no body-body coupling (module docstring)
    one_body = False

    #: True for a term whose (Gauss-Newton) Hessian preconditions L-BFGS (the springs)
    preconditions = False

    def hessian(self, state: State, gauss_newton=False):
        """COO triplets (rows, cols, vals) of the Hessian (N/mm) in the 2N planar coordinates;
        ``gauss_newton``: only its positive semidefinite part, where the term has one."""
        raise NotImplementedError(f"{self.name}: no closed-form Hessian (hessian_kind = {self.hessian_kind!r})")

    def stiffness(self, state: State):
        """(N,) N/mm, upper bound of the stiffness this term adds to each atom (MD time step)."""
        return np.zeros(len(state.positions))

    def __repr__(self):
        return f"{type(self).__name__}()"
