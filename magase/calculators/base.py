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
* ``term.state_key()``: anything that changes when the term's own parameters
  change (a wall that moved, a field that was ramped), so results are never
  stale; compared with ``==`` / ``np.array_equal``.

Optional capabilities, declared by the term (the solvers ask for them and
never test a term's class):

* ``hessian_kind``: ``"atoms"`` -- ``term.hessian(state)`` returns the closed-form
  second derivatives as COO triplets in the 2N planar coordinates
  (:mod:`magase.calculators.blocks`); ``"magnets"`` -- the term acts on magnet
  sites only (through their positions and moments), so the solvers
  differentiate its generalized force numerically in the few body
  coordinates; ``None`` -- no Hessian (the exact Newton solver refuses the
  term by name and ``relax(solver="auto")`` reports its fallback);
* ``term.stiffness(state)``: (N,) upper bound of the stiffness (N/mm) the term
  adds to each atom, for the MD time-step guard (springs are counted from
  their Hessian).

Positions are planar: ``state.positions`` is (N, 2) in mm, C-contiguous
float64. ``state.dipoles`` is (N, 3) in A m^2, the *current* moments (already
rotated with their bodies). ``state.velocities`` is (N, 2) in mm/ms, or None
when the atoms carry no momenta (minimization).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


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

    def state_key(self):
        return ()

    #: "atoms", "magnets" or None (module docstring)
    hessian_kind = None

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
