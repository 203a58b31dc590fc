"""Displacement-controlled loading (grips, walls) with reaction forces; indentation then release.

    u = loading_path(2.0, 10, back=True)               # 0 -> 2 mm -> 0 in 10 + 10 increments
    DisplacementLoading(atoms, grip, u, direction=(1, 0), length0=L, area=w * h).run("out/tension")
    Indentation(atoms, indenter, heights=np.linspace(0, 31.5, 22), direction=(0, 1),
                release_terms=("indenter", "wall"), release_increments=1).run("out/fold")

The reaction is what moves the load: a :class:`magase.grips.Grip`'s
:meth:`~magase.grips.Grip.get_reaction` (the force the grip applies), or a
wall's / indenter's ``{name}_reaction`` (the force the atoms push it with).
``reaction_N`` is its component along ``direction``; with ``length0`` (mm)
and ``area`` (mm^2) the rows also hold ``strain`` and ``stress_MPa``.
"""
from __future__ import annotations

import numpy as np

from ..calculators.walls import unit_vector
from ..errors import ParameterError
from ..grips import Grip
from ..solvers.hessian import calculator_terms
from .base import Protocol


def loading_path(u_max, n, back=False, start=0.0):
    """Displacements start -> u_max in n increments (then back to start in n more if ``back``)."""
    up = np.linspace(start, u_max, int(n) + 1)[1:]
    if not back:
        return up
    return np.concatenate([up, np.linspace(u_max, start, int(n) + 1)[1:]])


def _term(calc, name):
    terms = calculator_terms(calc)
    for t in terms:
        if t.name == name:
            return t
    raise ParameterError(f"no term {name!r} in the calculator; terms: {[t.name for t in terms]}")


class DisplacementLoading(Protocol):
    """Move ``target`` by u * direction for every u in ``displacements_mm``; record the reaction.

    target : a Grip (attached to the atoms), or the name (or instance) of a wall or
        indenter term of the calculator (moved from its initial position).
    direction : (2,), the loading direction; reaction_N is the reaction along it.
    length0 (mm), area (mm^2) : optional, for strain = u / length0 and stress = reaction / area.
    anchor : optional atom indices that stay put while a Grip target moves (a held end): where no
        predictor makes an increment's start, the path follower starts from the last state stretched
        between the anchor and the grip (:meth:`stretch`) instead of the grip moved alone.
    """

    name = "displacement"
    parameter = "displacement_mm"
    start_value = 0.0  # u = 0: the target where it stood
    plots = [{"x": "displacement_mm", "y": ["reaction_N"], "file": "force_displacement.png",
              "ylabel": "reaction (N)"},
             {"x": "strain", "y": ["stress_MPa"], "file": "stress_strain.png", "ylabel": "nominal stress (MPa)"},
             {"x": "displacement_mm", "y": ["energy_mJ", "E_*_mJ"], "file": "energy.png", "ylabel": "energy (mJ)"}]

    def __init__(self, atoms, target, displacements_mm, direction=(1.0, 0.0), length0=None, area=None,
                 anchor=None, **kw):
        self.direction = unit_vector(direction, "direction")
        if isinstance(target, str):
            target = _term(atoms.calc, target)
        if isinstance(target, Grip):
            if target not in atoms.constraints:
                raise ParameterError(f"{target.name}: attach the grip to the atoms first (grip.attach(atoms))")
            self._origin = target.displacement.copy()
        elif hasattr(target, "position0") or hasattr(target, "center0"):
            self._origin = np.array(getattr(target, "position0", getattr(target, "center0", None)), float)
        else:
            raise ParameterError(f"target: expected a Grip or a wall/indenter term, got {type(target).__name__}")
        self.target = target
        self.length0, self.area = length0, area
        self.anchor = None if anchor is None else np.asarray(anchor, np.int64).ravel()
        if self.anchor is not None:
            if not isinstance(target, Grip):
                raise ParameterError("anchor: the stretched start is for a Grip target")
            bad = self.anchor[(self.anchor < 0) | (self.anchor >= len(atoms))]
            if self.anchor.size == 0 or bad.size:
                raise ParameterError(f"anchor: expected atom indices in 0..{len(atoms) - 1}, got "
                                     f"{bad[0] if bad.size else 'none'}")
        super().__init__(atoms, np.asarray(displacements_mm, float), **kw)

    def stretch(self, du):
        """Carry the atoms, the grip already moved by ``du`` (mm) along ``direction`` and the rest where
        they stood, as a stretch between the anchor and the grip: each atom moves by du times its
        fraction of the way from the anchor to the grip along ``direction`` (0 at the anchor, 1 at the
        grip, clipped). The map is monotone along the direction and leaves the other unchanged, so it
        puts no face through another and turns no triangle over (where |du| is below the anchor-grip
        distance); rigid bodies follow as the constraints place them. False (nothing moved) without an
        anchor."""
        if self.anchor is None or not du:
            return False
        a = self.atoms
        pos = a.get_positions()
        n = self.direction
        s = pos[:, :2] @ n
        s_a = float(s[self.anchor].mean())
        span = float(s[self.target.index].mean()) - float(du) - s_a  # the grip where the rest stood
        if abs(span) <= abs(du):
            return False
        w = np.clip((s - s_a) / span, 0.0, 1.0)
        w[self.target.index] = 0.0  # moved already
        pos[:, :2] += float(du) * w[:, None] * n
        a.set_positions(pos, apply_constraint=True)
        return True

    @property
    def tangent_predictor(self):
        """A gripped load is carried by the tangent predictor (:func:`~magase.solvers.linear_predictor.tangent_step`;
        measured on the S4 chain); walls and indenters keep the linear predictor they were measured with."""
        return isinstance(self.target, Grip)

    def set_value(self, u):
        p = self._origin + float(u) * self.direction
        t = self.target
        if isinstance(t, Grip):
            t.displacement = p
        elif hasattr(t, "position0"):
            t.position = p
        else:
            t.center = p

    def reaction(self):
        """(2,) N reaction of the target."""
        a = self.atoms
        if isinstance(self.target, Grip):
            return self.target.get_reaction(a)
        a.get_potential_energy()
        return np.asarray(a.calc.results[f"{self.target.name}_reaction"], float)

    def observe(self):
        R = self.reaction()
        u = float((self._current() - self._origin) @ self.direction)
        row = {"reaction_N": float(R @ self.direction), "reaction_x_N": float(R[0]), "reaction_y_N": float(R[1])}
        if self.length0:
            row["strain"] = u / float(self.length0)
        if self.area:
            row["stress_MPa"] = row["reaction_N"] / float(self.area)
        return row

    def _current(self):
        t = self.target
        if isinstance(t, Grip):
            return t.displacement
        return np.asarray(getattr(t, "position", getattr(t, "center", None)), float)

    def parameters(self):
        return {"displacements_mm": [v if isinstance(v, str) else float(v) for v in self.values], "direction": self.direction.tolist(),
                "length0_mm": self.length0, "area_mm2": self.area,
                "anchor_atoms": None if self.anchor is None else int(self.anchor.size),
                "target": getattr(self.target, "name", type(self.target).__name__)}

    def summary(self, rows):
        u = np.array([r["displacement_mm"] for r in rows])
        f = np.array([r["reaction_N"] for r in rows])
        out = {"max_reaction_N": float(np.abs(f).max()), "final_reaction_N": float(f[-1])}
        small = np.abs(u) > 0
        if small.any():
            k = np.polyfit(u[small][:3], f[small][:3], 1)[0] if small.sum() >= 2 else f[small][0] / u[small][0]
            out["initial_stiffness_N_per_mm"] = float(k)
        return out


class Indentation(DisplacementLoading):
    """Move an indenter (or wall) term by ``heights`` (mm) along ``direction``, then release.

    Rows hold the height in ``height_mm`` (plotted as "indenter height (mm)").

    release_terms : names of the terms removed for the release (default: the indenter);
        the release relaxes under a calculator without them (numba backend).
    release_increments : relaxations after the release (1 is a full relaxation).
    """

    name = "indentation"
    parameter = "height_mm"  # the ``heights`` asked for; 'release' on the release rows
    plots = [{"x": "height_mm", "y": ["reaction_N"], "file": "force_height.png",
              "ylabel": "indenter reaction (N)"},
             {"x": "height_mm", "y": ["energy_mJ", "E_*_mJ"], "file": "energy.png", "ylabel": "energy (mJ)"}]

    def __init__(self, atoms, indenter, heights, direction=(0.0, 1.0), release_terms=None,
                 release_increments=1, **kw):
        from ..calculators import MagnetoMechanical
        self.full_calc = atoms.calc
        name = indenter if isinstance(indenter, str) else indenter.name
        drop = set(release_terms or (name,))
        self.n_indent = len(heights)
        super().__init__(atoms, indenter, heights, direction=direction, **kw)
        kept = [t for t in calculator_terms(self.full_calc) if t.name not in drop]
        self.released_calc = MagnetoMechanical(self.full_calc.model, terms=kept)
        self.release_terms = sorted(drop)
        self.values = list(self.values) + ["release"] * int(release_increments)

    def apply(self, i):
        if i < self.n_indent:
            self.atoms.calc = self.full_calc
            self.set_value(self.values[i])
        else:
            self.set_value(self.values[self.n_indent - 1])
            self.atoms.calc = self.released_calc

    def observe(self):
        if self.atoms.calc is self.full_calc:
            row = super().observe()
        else:
            row = {"reaction_N": 0.0, "reaction_x_N": 0.0, "reaction_y_N": 0.0}
        row["released"] = int(self.atoms.calc is self.released_calc)
        return row

    def parameters(self):
        return super().parameters() | {"release_terms": self.release_terms}

    def summary(self, rows):
        f = [r["reaction_N"] for r in rows if not r.get("released")]
        return {"max_reaction_N": float(np.max(np.abs(f))) if f else 0.0,
                "released_energy_mJ": rows[-1]["energy_mJ"] if rows[-1].get("released") else None}
