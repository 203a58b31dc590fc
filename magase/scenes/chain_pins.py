"""S4 chain: the pins as solid cylinders (the elastomer kept out of them).

The decks bond each pin's skin atoms to the elastomer and delete its interior
atoms (``delete_atoms group rgdi``); contact acts only between the
elastomer's boundary atoms (type 2), and the elastomer around a pin is not
boundary. So nothing keeps the elastomer out of the pin's disk, and magase, which
holds only a rigid body's skin too, would let it in. A steel pin is solid:
:class:`PinCores` pushes the elastomer nodes near each pin out of its disk
(the indenter law F = K (R - r)^2, radial, its reaction put on the pin's
atoms so that forces balance and the grip sees it), the disk following the pin.
Measured on ten cells at lc 0.5 mm: with 1 mm increments the 2 mm cap above the
upper pin was drawn into the empty pin at strain 0.37-0.38 (6-11 triangles inside
out, every Q) and, with solid pins, still folded through itself at Q = -1; with
inverted increments retried in sub-steps (:mod:`magase.protocols.refine`) neither
happens, with either pin (docs/results.md, S4: the correction). What remains is
the pin's physics: solid is right for a steel pin.
"""
from __future__ import annotations

import numpy as np

from ..calculators.indenter import CylindricalIndenter, cylinder_indent

PIN_CORE_K = 2000.0  # N/mm^2: 2 N (the bonds' pull at the inversion) leaves a node 0.03 mm inside
REACH_MM = 2.5  # elastomer nodes within R + this of a pin (at rest) are kept out of it
MAX_DEPTH_MM = 0.1  # the penetration the MD stiffness bound assumes (20 N on one node)


class PinCores(CylindricalIndenter):
    """Keep the elastomer out of one pin's disk. pin: the pin's atom indices; nodes: the elastomer
    nodes it acts on; radius (mm); K (N/mm^2). The disk's centre is the pin atoms' mean plus the
    offset it had at rest (pins do not turn here: held, gripped or moving along y)."""

    def __init__(self, pin, nodes, radius, rest_positions, K=PIN_CORE_K, name="pin core"):
        self.pin = np.asarray(pin, np.int64)
        c0 = np.asarray(rest_positions)[self.pin, :2].mean(0)
        super().__init__(c0, radius, K, atoms=np.asarray(nodes, np.int64), name=name)
        self.offset = np.zeros(2)  # the skin's mean is the disk's centre (a round pin, evenly meshed)

    def _follow(self, positions):
        self.center = positions[self.pin, :2].mean(0) + self.offset

    def compute(self, state):
        self._follow(state.positions)
        f = np.zeros_like(state.forces)
        e, reaction, count = cylinder_indent(state.positions, self.idx, self.center, self.radius, self.K, f)
        state.forces += f
        state.forces[self.pin] += np.asarray(reaction)[None, :] / len(self.pin)  # d center / d x_pin = 1 / n
        self._record(reaction, count)
        return float(e)

    def hessian(self, state, gauss_newton=False):
        self._follow(state.positions)  # the nodes' blocks; the pin's own are left out (it is held or gripped)
        return super().hessian(state, gauss_newton)

    def stiffness(self, state):
        out = np.zeros(len(state.positions))
        out[self.idx] = 2.0 * self.K * MAX_DEPTH_MM
        return out

    def parameters(self):  # where the pin is follows from the positions; what defines the term does not move
        return {"pin": self.pin, "idx": getattr(self, "idx", None), "radius": self.radius, "K": self.K,
                "center0": self.center0}

    def describe(self):
        return f"{self.name} (solid pin R {self.radius:g} mm, K {self.K:g} N/mm^2)"


def pin_cores(model, K=PIN_CORE_K):
    """One :class:`PinCores` per pin of a phase_chain model."""
    out = []
    from ..errors import ParameterError
    for k, name in enumerate(model.info["pins"]):
        if name not in model.body_names:
            raise ParameterError(f"chain: pin {name!r} is not a rigid body of the model; bodies: "
                                 f"{list(model.body_names[:4])}...")
        b = model.body_names.index(name)
        pin = np.flatnonzero(model.body == b)
        c = model.positions[pin, :2].mean(0)
        R = float(np.linalg.norm(model.positions[pin, :2] - c, axis=1).max())
        near = np.flatnonzero((model.body < 0) & (np.linalg.norm(model.positions[:, :2] - c, axis=1) < R + REACH_MM))
        out.append(PinCores(pin, near, R, model.positions, K, name=f"pin core {k + 1}"))
    return out
