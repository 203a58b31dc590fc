"""Grips: hold a node set or a rigid body fixed, move it, or restrict it to a line.

A :class:`Grip` is an ASE constraint (the FixAtoms / FixedLine / FixCom
family) on the gripped atoms, relative to their reference positions
``reference`` (mm) and the grip's ``displacement`` (mm, settable: protocols
move the grip by assigning it, or by ``set_time(t)`` = ``velocity * t``):

* ``direction=None``: every gripped atom sits at reference + displacement;
* ``direction=d``, ``rigid=False``: each atom slides freely along its own line
  through reference + displacement in direction d (a roller);
* ``direction=d``, ``rigid=True``: all atoms translate *together* along d by a
  common, mass-weighted amount (a body or a clamp on a slide, e.g. S1's
  magnets restricted to horizontal translation).

:meth:`Grip.get_reaction` is the force (N, (2,)) the grip applies to hold its
atoms: minus the sum of the raw calculator forces on them, keeping the
components the grip holds (for a line grip, the part across the line). A grip
pulling a bar in tension reports a reaction along its pull; stress-strain
curves are built from it. (Walls and indenters report the opposite: the force
on the wall.)

With rigid bodies: a grip holding all atoms of a body must act *before*
FixRigid, so that FixRigid sees a body that does not rotate (it rotates the
magnet moments with the body); :meth:`Grip.attach` puts it first. The
removed degrees of freedom of a gripped body are then counted by both
constraints (temperature in MD of gripped bodies is not meaningful anyway).
In MD (``get_forces(md=True)``) ASE skips ``adjust_forces``: the grip acts
through ``adjust_positions`` and ``adjust_momenta`` (momenta m * velocity).
"""
from __future__ import annotations

import numpy as np

from .calculators.walls import point2, select_atoms, unit_vector
from .constraints import register_with_ase
from .errors import ParameterError


class Grip:
    """Grip on atoms ``indices`` (see the module docstring).

    indices : atom indices (non-empty).
    reference : (n, 2 or 3) mm, reference positions of those atoms; default: their positions when
        :meth:`attach` adds the grip (or, for a grip added by hand with ``set_constraint``, when it
        first acts). Positions set after ``attach`` do not move the reference: a start compressed by
        hand and a grip displacement are not added up.
    direction : None or (2,), line of free motion.
    rigid : with ``direction``, move all atoms by one common amount.
    displacement : (2,) mm;  velocity : (2,) mm/ms (momenta of held atoms, ``set_time``).
    """

    def __init__(self, indices, reference=None, direction=None, rigid=False,
                 displacement=(0.0, 0.0), velocity=(0.0, 0.0), name="grip"):
        self.name = name
        idx = np.asarray(indices).reshape(-1)
        if idx.size == 0:
            raise ParameterError(f"{name}: grip on no nodes; expected at least one atom index, got {indices!r}")
        if not np.issubdtype(idx.dtype, np.integer) or (idx < 0).any():
            raise ParameterError(f"{name}: expected atom indices >= 0, got {indices!r}")
        if np.unique(idx).size != idx.size:
            raise ParameterError(f"{name}: atom {idx[np.argmax(np.bincount(idx))]} is gripped twice")
        self.index = idx.astype(np.int64)
        self.reference = None
        if reference is not None:
            ref = np.asarray(reference, float)
            if ref.ndim != 2 or ref.shape[0] != idx.size or ref.shape[1] < 2 or not np.isfinite(ref).all():
                raise ParameterError(f"{name}: reference: expected finite ({idx.size}, 2) positions (mm), "
                                     f"got shape {ref.shape}")
            self.reference = ref[:, :2].copy()
        self.direction = None if direction is None else unit_vector(direction, f"{name}: direction")
        if rigid and self.direction is None:
            raise ParameterError(f"{name}: rigid=True needs a direction of motion; got direction=None")
        self.rigid = bool(rigid)
        self.displacement = point2(displacement, f"{name}: displacement")
        self.velocity = point2(velocity, f"{name}: velocity")

    @classmethod
    def from_model(cls, model, atoms, **kwargs):
        """Grip the atoms of ``model`` selected by part/body name(s), indices or mask, at rest positions."""
        label = kwargs.get("name", "grip")
        try:
            idx = select_atoms(model, atoms, f"{label}: atoms")
        except ParameterError as err:
            raise ParameterError(f"{err} (grip on no nodes)") from None
        return cls(idx, reference=np.asarray(model.positions)[idx], **kwargs)

    def attach(self, atoms):
        """Add this grip to ``atoms`` ahead of the other constraints (see module docstring), its
        reference the atoms' positions now unless one was given."""
        self.take_reference(atoms)
        atoms.set_constraint([self] + list(atoms.constraints))
        return self

    def set_time(self, t):
        """Displacement at time t (ms) for a grip moving at ``velocity``."""
        self.displacement = self.velocity * float(t)

    def take_reference(self, atoms):
        """Take the reference from the atoms' current positions if none is set yet (as the
        grip's first act would); protocols call it at their start, so that a checkpoint and
        its resume describe the grip alike."""
        if self.reference is None:
            self.reference = atoms.positions[self.index, :2].copy()
        return self.reference

    # ------------------------------------------------------------ helpers
    def _target(self, atoms):
        return self.take_reference(atoms) + self.displacement

    def _along(self, vec, masses):
        """Components of vec (n, 2) kept free by the grip (the rest is held)."""
        d = self.direction
        if d is None:
            return np.zeros_like(vec)
        if not self.rigid:
            return (vec @ d)[:, None] * d
        # a common motion: share the total along d in proportion to mass
        return (masses / masses.sum() * (vec @ d).sum())[:, None] * d

    def coordinate_rules(self, atoms):
        """How the solvers' generalized coordinates treat the gripped atoms (declared capability):
        held in place ("fixed"), each on its own line ("line"), or together along one line ("shared")."""
        kind = "fixed" if self.direction is None else ("shared" if self.rigid else "line")
        return [(kind, self.index, self.direction, f"grip {self.name!r}")]

    # ------------------------------------------------------------ ASE constraint API
    def adjust_positions(self, atoms, new):
        target = self._target(atoms)
        u = new[self.index, :2] - target
        if self.direction is None:
            new[self.index, :2] = target
        elif not self.rigid:
            new[self.index, :2] = target + (u @ self.direction)[:, None] * self.direction
        else:
            m = atoms.get_masses()[self.index]
            s = (m * (u @ self.direction)).sum() / m.sum()
            new[self.index, :2] = target + s * self.direction

    def adjust_forces(self, atoms, forces):
        m = atoms.get_masses()[self.index]
        forces[self.index, :2] = self._along(forces[self.index, :2], m)
        forces[self.index, 2:] = 0.0

    def adjust_momenta(self, atoms, momenta):
        m = atoms.get_masses()[self.index]
        p = momenta[self.index, :2]
        if self.direction is None:
            free = np.zeros_like(p)
            v = self.velocity
        else:
            # per-atom (or common) motion along d from the momenta, across d from the grip's velocity
            free = self._along(p, m)
            v = self.velocity - (self.velocity @ self.direction) * self.direction
        momenta[self.index, :2] = free + m[:, None] * v

    def get_removed_dof(self, atoms):
        n = self.index.size
        if self.direction is None:
            return 2 * n
        return n if not self.rigid else 2 * n - 1

    def index_shuffle(self, atoms, ind):
        # ind (indices, slice or mask) picks the old atoms that remain, in their new order
        ind = np.arange(len(atoms))[ind]
        where = {int(old): new for new, old in enumerate(np.atleast_1d(ind))}
        keep = [k for k, i in enumerate(self.index) if int(i) in where]
        if not keep:
            raise IndexError(f"{self.name}: all gripped atoms were removed")
        self.index = np.array([where[int(self.index[k])] for k in keep], np.int64)
        if self.reference is not None:
            self.reference = self.reference[keep]

    def todict(self):
        return {"name": "Grip",
                "kwargs": {"indices": self.index.tolist(),
                           "reference": None if self.reference is None else self.reference.tolist(),
                           "direction": None if self.direction is None else self.direction.tolist(),
                           "rigid": self.rigid, "displacement": self.displacement.tolist(),
                           "velocity": self.velocity.tolist(), "name": self.name}}

    def copy(self):
        # ASE's default copy looks the class up in ase.constraints, which does not know it
        return Grip(**self.todict()["kwargs"])

    # ------------------------------------------------------------ observables
    def get_reaction(self, atoms, forces=None):
        """Force (N, (2,)) the grip applies: minus the held part of the raw forces on its atoms.

        forces : (N, 2 or 3) raw calculator forces; default
        ``atoms.get_forces(apply_constraint=False)``.
        """
        f = atoms.get_forces(apply_constraint=False) if forces is None else np.asarray(forces)
        f = f[self.index, :2]
        m = atoms.get_masses()[self.index]
        return -(f - self._along(f, m)).sum(axis=0)

    def __repr__(self):
        mode = "fixed" if self.direction is None else f"line {self.direction.tolist()}"
        mode += " rigid" if self.rigid else ""
        return f"Grip({self.name!r}, {self.index.size} atoms, {mode}, displacement={self.displacement.tolist()})"


register_with_ase(Grip)
