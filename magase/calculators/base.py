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

    def __repr__(self):
        return f"{type(self).__name__}()"
