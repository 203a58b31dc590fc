"""Flat walls: one-sided harmonic walls and soft repulsive walls, fixed or moving.

A wall is a line through ``position`` (mm) with unit ``normal`` pointing into
the allowed half-plane. An atom at signed distance s = (x - position) . normal
feels

* :class:`HarmonicWall` (LAMMPS ``fix wall/harmonic``, no factor 1/2, like the
  bonds): U = k (c - s)^2 for s < c, with c the ``cutoff`` (default 0: the wall
  acts once an atom crosses the line), force 2 k (c - s) along the normal.
  One-sided: it keeps pushing however deep the atom is.
* :class:`SoftWall` (LAMMPS ``pair_style soft`` against the wall line, the
  paper's S2 walls of soft particles made flat): U = A [1 + cos(pi s / c)]
  for 0 < s < c and U = 2 A for s <= 0. The largest force, pi A / c, is at
  s = c / 2; an atom pushed harder crosses the wall, as the paper's crude
  walls let the lattice slip.

A moving wall has a ``velocity`` (mm/ms): the protocol calls ``set_time(t)``
(position = initial position + velocity t) or sets ``wall.position`` itself;
``state_key()`` returns the position, so the calculator recomputes.
``results()`` holds ``f"{name}_reaction"``: the force (N, (2,)) the atoms push
the wall with, i.e. minus the sum of the wall's forces on them, and
``f"{name}_position"``.

Also here: :func:`select_atoms` and :func:`check_positive`, the selection and
checks shared by the contact, wall, indenter and grip classes.
"""
from __future__ import annotations

import numba
import numpy as np

from ..errors import MissingGroupError, ParameterError
from .base import Term, frozen
from .blocks import atom_triplets


def check_positive(value, what, unit, zero=False):
    """``value`` as float, or ParameterError naming ``what`` unless finite and > 0 (>= 0 if zero)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{what}: expected a number ({unit}), got {value!r}") from None
    if not np.isfinite(v) or v < 0 or (v == 0 and not zero):
        raise ParameterError(f"{what}: expected a finite value {'>=' if zero else '>'} 0 {unit}, got {value!r}")
    return v


def _names_to_atoms(model, name):
    if hasattr(model, "atoms_of"):
        return np.asarray(model.atoms_of(name), np.int64)
    body_names = list(getattr(model, "body_names", []))
    if name in body_names:
        return np.flatnonzero(np.asarray(model.body) == body_names.index(name))
    ids = [i for i, n in getattr(model, "part_names", {}).items() if n == name]
    if not ids:
        raise MissingGroupError(f"no part or body {name!r}; parts: "
                                f"{sorted(getattr(model, 'part_names', {}).values())}, bodies: {body_names}")
    return np.flatnonzero(np.isin(np.asarray(model.part), ids))


def select_atoms(model, atoms, label) -> np.ndarray:
    """Sorted atom indices from None (all), a part/body name, a list of names, indices or a bool mask.

    Raises MissingGroupError for an unknown name and ParameterError for an
    index out of range or an empty selection; messages start with ``label``.
    """
    n = len(model.positions)
    if atoms is None:
        out = np.arange(n)
    elif isinstance(atoms, str):
        out = _names_to_atoms(model, atoms)
    elif len(atoms) and all(isinstance(x, str) for x in atoms):
        out = np.concatenate([_names_to_atoms(model, a) for a in atoms])
    else:
        arr = np.asarray(atoms)
        if arr.dtype == bool:
            if arr.shape != (n,):
                raise ParameterError(f"{label}: mask has shape {arr.shape}; expected ({n},)")
            out = np.flatnonzero(arr)
        else:
            if arr.size and not np.issubdtype(arr.dtype, np.integer):
                raise ParameterError(f"{label}: expected atom indices (integers), got {arr.dtype} values")
            out = arr.astype(np.int64).reshape(-1)
            bad = out[(out < 0) | (out >= n)]
            if bad.size:
                raise ParameterError(f"{label}: atom index {bad[0]} is outside 0..{n - 1}")
    out = np.unique(out)
    if out.size == 0:
        raise ParameterError(f"{label}: selects no atoms ({atoms!r}); expected at least one")
    return out


def check_size(positions, n, name):
    """The numba kernels do not bounds-check: refuse positions of another system."""
    if positions.shape[0] != n:
        raise ParameterError(f"{name}: got positions of {positions.shape[0]} atoms; it was bound to {n}")


def unit_vector(v, what):
    d = np.asarray(v, float).reshape(-1)
    if d.size != 2 or not np.isfinite(d).all() or np.hypot(*d) == 0:
        raise ParameterError(f"{what}: expected a nonzero finite 2-vector, got {v!r}")
    return d / np.hypot(*d)


def point2(v, what):
    p = np.asarray(v, float).reshape(-1)
    if p.size != 2 or not np.isfinite(p).all():
        raise ParameterError(f"{what}: expected a finite 2-vector (mm), got {v!r}")
    return p.copy()


@numba.njit(cache=True)
def harmonic_wall(pos, idx, point, normal, k, cut, forces):
    """U = k (cut - s)^2 for s < cut; returns (energy, reaction (2,) on the wall, atoms touching)."""
    e = 0.0
    rx = 0.0
    ry = 0.0
    count = 0
    for a in range(idx.size):
        i = idx[a]
        s = (pos[i, 0] - point[0]) * normal[0] + (pos[i, 1] - point[1]) * normal[1]
        if s < cut:
            pen = cut - s
            e += k * pen * pen
            f = 2.0 * k * pen
            forces[i, 0] += f * normal[0]
            forces[i, 1] += f * normal[1]
            rx -= f * normal[0]
            ry -= f * normal[1]
            count += 1
    return e, np.array([rx, ry]), count


@numba.njit(cache=True)
def soft_wall(pos, idx, point, normal, A, cut, forces):
    """U = A (1 + cos(pi s / cut)) for 0 < s < cut, 2 A for s <= 0; returns like harmonic_wall."""
    e = 0.0
    rx = 0.0
    ry = 0.0
    count = 0
    w = np.pi / cut
    for a in range(idx.size):
        i = idx[a]
        s = (pos[i, 0] - point[0]) * normal[0] + (pos[i, 1] - point[1]) * normal[1]
        if s >= cut:
            continue
        count += 1
        if s <= 0.0:
            e += 2.0 * A
            continue
        e += A * (1.0 + np.cos(w * s))
        f = A * w * np.sin(w * s)  # -dU/ds, along +normal
        forces[i, 0] += f * normal[0]
        forces[i, 1] += f * normal[1]
        rx -= f * normal[0]
        ry -= f * normal[1]
    return e, np.array([rx, ry]), count


class PlacedTerm(Term):
    """A term acting on a selection of atoms from a place that may move (walls, indenters).

    Subclasses name the attribute holding the place (``place_attr``: "position",
    "center"); the term reports ``<name>_reaction`` (N), ``<name>_<place_attr>`` (mm)
    and ``<name>_count``. Its cache key is derived from ``parameters()``
    (place, strength, selection, ...): nothing that changes the result is left out.
    """

    place_attr = "position"

    def bind(self, model):
        self.idx = frozen(select_atoms(model, self.atoms, f"{self.name}: atoms"), np.int64)
        self.n_atoms = len(model.positions)

    def _place(self):
        return np.asarray(getattr(self, self.place_attr), float)

    def _record(self, reaction, count):
        self._results = {f"{self.name}_reaction": reaction,
                         f"{self.name}_{self.place_attr}": self._place().copy(),
                         f"{self.name}_count": int(count)}

    def results(self):
        return dict(self._results)

    def parameters(self):
        return {self.place_attr: self._place(), "idx": getattr(self, "idx", None)}


class FlatWall(PlacedTerm):
    """Common part of the flat walls: geometry, motion, selection, results."""

    _kernel = None

    def __init__(self, position, normal, strength, cutoff, atoms=None, velocity=(0.0, 0.0), name="wall"):
        self.name = name
        self.position0 = point2(position, f"{name}: position")
        self.normal = unit_vector(normal, f"{name}: normal")
        self.velocity = point2(velocity, f"{name}: velocity")
        self.strength = strength
        self.cutoff = cutoff
        self.atoms = atoms
        self.position = self.position0.copy()
        self._results = {}

    def parameters(self):
        return {**super().parameters(), "normal": self.normal, "strength": self.strength, "cutoff": self.cutoff,
                "position0": self.position0, "velocity": self.velocity}

    def set_time(self, t):
        """Place the wall where it is at time t (ms): position0 + velocity t."""
        self.position = self.position0 + self.velocity * float(t)

    def compute(self, state):
        check_size(state.positions, self.n_atoms, self.name)
        e, reaction, count = type(self)._kernel(state.positions, self.idx, self._place(),
                                                self.normal, self.strength, self.cutoff, state.forces)
        self._record(reaction, count)
        return float(e)

    hessian_kind = "atoms"

    def describe(self):
        return f"{self.name} ({type(self).__name__}, strength {self.strength:g}, cutoff {self.cutoff:g} mm)"

    def _d2U(self, s):
        """d2U/ds2 (N/mm) at signed distances s from the wall."""
        raise NotImplementedError

    def hessian(self, state, gauss_newton=False):
        s = (state.positions[self.idx] - self._place()) @ self.normal
        on = s < self.cutoff
        k = self._d2U(s[on])
        K = k[:, None, None] * np.outer(self.normal, self.normal)[None]
        return atom_triplets(self.idx[on], K)

    def stiffness(self, state):
        out = np.zeros(len(state.positions))
        out[self.idx] = self._k_max()
        return out

    def __repr__(self):
        return (f"{type(self).__name__}(position={self.position.tolist()}, normal={self.normal.tolist()}, "
                f"name={self.name!r})")


class HarmonicWall(FlatWall):
    """One-sided harmonic wall, U = k (cutoff - s)^2 for s < cutoff.

    position: a point of the wall (mm); normal: into the allowed side;
    stiffness k (N/mm, > 0); cutoff c (mm, >= 0); atoms: selector (default
    all); velocity (mm/ms).
    """

    _kernel = staticmethod(harmonic_wall)

    def __init__(self, position, normal, stiffness, cutoff=0.0, atoms=None, velocity=(0.0, 0.0), name="wall"):
        super().__init__(position, normal, check_positive(stiffness, f"{name}: stiffness", "N/mm"),
                         check_positive(cutoff, f"{name}: cutoff", "mm", zero=True), atoms, velocity, name)

    def _d2U(self, s):
        return np.full(s.shape, 2.0 * self.strength)

    def _k_max(self):
        return 2.0 * self.strength


class SoftWall(FlatWall):
    """Soft repulsive wall, U = A (1 + cos(pi s / cutoff)) for 0 < s < cutoff.

    energy A (mJ, > 0); cutoff (mm, > 0): range of the repulsion; others as
    :class:`HarmonicWall`.
    """

    _kernel = staticmethod(soft_wall)

    def __init__(self, position, normal, energy, cutoff, atoms=None, velocity=(0.0, 0.0), name="wall"):
        super().__init__(position, normal, check_positive(energy, f"{name}: energy", "mJ"),
                         check_positive(cutoff, f"{name}: cutoff", "mm"), atoms, velocity, name)

    def _d2U(self, s):
        w = np.pi / self.cutoff  # U = A (1 + cos w s) on 0 < s < cutoff, constant 2 A behind the wall
        return np.where(s > 0, -self.strength * w * w * np.cos(w * s), 0.0)

    def _k_max(self):
        return self.strength * (np.pi / self.cutoff) ** 2
