"""Field ramps: a uniform field's magnitude or direction, or a source's current, step by step.

The calculator must already hold the field term (``MagnetoMechanical(...,
field=UniformField((0, 0, 0)))`` or a :class:`DipoleSource`): terms are bound
when the calculator is built, and the ramp only changes their parameters
(which is part of the cache key, so results are never stale).

    FieldRamp(atoms, B_mT=np.linspace(0, 80, 9), angle_deg=270).run("out/ramp")
    CurrentRamp(atoms, currents_A=np.arange(0, 3.01, 0.1)).run("out/coil")
"""
from __future__ import annotations

import numpy as np

from .. import analysis
from ..calculators.fields import DipoleSource, ExternalField, FieldSum, UniformField, finite_values
from ..errors import ParameterError
from ..solvers.hessian import calculator_terms
from .base import Protocol

MAX_COLUMNS = 16  # per-magnet columns up to this many magnets; beyond, summaries only


def field_term(calc):
    """The calculator's ExternalField term (raises ParameterError naming the fix)."""
    for t in calculator_terms(calc):
        if isinstance(t, ExternalField):
            return t
    raise ParameterError("the calculator has no external field term; build it with "
                         "field=UniformField((0, 0, 0)) (or a DipoleSource) before ramping")


def rotation_observables(atoms):
    """Magnet directions (deg) and body rotations (deg) as columns."""
    row = {}
    ang = analysis.magnet_angles(atoms)
    if len(ang) <= MAX_COLUMNS:
        row.update({f"magnet{k}_deg": float(a) for k, a in enumerate(ang)})
    rot = analysis.body_rotations(atoms)
    if len(rot):
        fix = analysis.rigid_fix(atoms)
        if len(rot) <= MAX_COLUMNS:
            row.update({f"rot_{n}_deg": float(r) for n, r in zip(fix.names, rot)})
        row["rot_mean_abs_deg"] = float(np.abs(rot).mean())
        row["rot_max_abs_deg"] = float(np.abs(rot).max())
    return row


class FieldRamp(Protocol):
    """Uniform field ramp. B_mT: magnitudes (mT) per increment; angle_deg: direction in the
    plane (deg from +x), one value or one per increment (then a direction sweep if B_mT is
    a single value). Other keywords: :class:`~magase.protocols.base.Protocol`."""

    name = "field-ramp"
    plots = [{"x": "B_mT", "y": ["magnet*_deg"], "file": "magnet_angles.png",
              "ylabel": "magnet direction (deg)"},
             {"x": "B_mT", "y": ["rot_*_deg"], "file": "body_rotations.png", "ylabel": "rotation (deg)"},
             {"x": "B_mT", "y": ["energy_mJ", "E_*_mJ"], "file": "energy.png", "ylabel": "energy (mJ)"}]

    def __init__(self, atoms, B_mT, angle_deg=0.0, **kw):
        B = np.atleast_1d(finite_values(B_mT, "FieldRamp: B_mT (mT)", "a finite field"))
        ang = np.atleast_1d(finite_values(angle_deg, "FieldRamp: angle_deg (deg)", "a finite angle"))
        n = max(len(B), len(ang))
        if len(B) not in (1, n) or len(ang) not in (1, n):
            raise ParameterError(f"B_mT ({len(B)} values) and angle_deg ({len(ang)}) must have one value "
                                 "or the same length")
        self.B = np.broadcast_to(B, (n,)).copy()
        self.angle = np.broadcast_to(ang, (n,)).copy()
        self.term = field_term(atoms.calc)
        sweep = len(ang) > 1 and len(B) == 1
        if sweep:
            self.parameter = "angle_deg"
            self.plots = [dict(p, x="angle_deg") for p in self.plots]
        else:
            self.parameter = "B_mT"
        super().__init__(atoms, self.angle if sweep else self.B, **kw)

    def set_value(self, value):
        i = getattr(self, "_i", 0)
        if self.parameter == "B_mT":
            self.term.field = UniformField.polar(value, self.angle[i])
        else:
            self.term.field = UniformField.polar(self.B[i], value)

    def apply(self, i):
        self._i = i
        self.set_value(self.values[i])

    def observe(self):
        row = {"B_mT": float(np.linalg.norm(self.term.field.B)),
               "angle_deg": float(np.degrees(np.arctan2(self.term.field.B[1], self.term.field.B[0])))}
        row.update(rotation_observables(self.atoms))
        return row

    def parameters(self):
        return {"B_mT": self.B.tolist(), "angle_deg": self.angle.tolist()}

    def summary(self, rows):
        last = rows[-1]
        return {k: v for k, v in last.items() if k.startswith(("rot_", "magnet"))} | {"B_final_mT": last["B_mT"]}


def _sources(field):
    if isinstance(field, DipoleSource):
        return [field]
    if isinstance(field, FieldSum):
        return [s for f in field.fields for s in _sources(f)]
    return []


class CurrentRamp(Protocol):
    """Ramp the current (A) of a DipoleSource (a coil) in the calculator's field term.

    source: the DipoleSource (default: the only one in the field)."""

    name = "current-ramp"
    parameter = "current_A"
    plots = [{"x": "current_A", "y": ["rot_*_deg"], "file": "rotations.png", "ylabel": "rotation (deg)"},
             {"x": "current_A", "y": ["energy_mJ", "E_*_mJ"], "file": "energy.png", "ylabel": "energy (mJ)"},
             {"x": "current_A", "y": ["spread_mm"], "file": "spread.png", "ylabel": "magnet spread (mm)"}]

    def __init__(self, atoms, currents_A, source=None, **kw):
        term = field_term(atoms.calc)
        if source is None:
            found = _sources(term.field)
            if len(found) != 1:
                raise ParameterError(f"expected one DipoleSource in the field, found {len(found)}; pass source=")
            source = found[0]
        self.source = source
        self.term = term
        super().__init__(atoms, np.asarray(currents_A, float), **kw)

    def set_value(self, value):
        self.source.current = float(value)

    def observe(self):
        row = rotation_observables(self.atoms)
        c = analysis.body_centroids(self.atoms)
        if len(c):
            # how far the magnets sit from their common centre: drops when the lattice buckles inward
            row["spread_mm"] = float(np.sqrt(((c - c.mean(0)) ** 2).sum(1)).mean())
        return row

    def parameters(self):
        return {"currents_A": list(map(float, self.values)), "source_position_mm": self.source.position.tolist(),
                "moment_per_ampere_Am2": self.source.moment_per_ampere.tolist()}
