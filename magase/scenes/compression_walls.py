"""S2 compression: the walls (flat, soft, glued), the checks on where they start and how far they go,
and the pin that removes the lattice's sideways slide (used by :mod:`magase.scenes.compression`)."""
from __future__ import annotations

import numpy as np

from ..calculators import HarmonicWall, SoftWall
from ..errors import ParameterError
from ..grips import Grip

DECK_SOFT = {"soft_A_mJ": 100.0, "soft_cutoff_mm": 0.5}  # the deck's pair soft: A = 1e6 erg, cutoff 0.05 cm
GLUE_TOUCH_MM = 0.02  # mm: nodes this close to a wall at the start are glued to it (wall="glued")
FLAT_K = 2000.0  # N/mm, U = k s^2: 2k = a soft particle's contact stiffness at first touch


def walls_for(model, positions, kind, stiffness, thickness):
    """(bottom, top) wall terms touching the lattice at its y-extent, and what they are."""
    y = positions[:, 1]
    lo, hi = float(y.min()), float(y.max())
    if kind in ("flat", "glued"):
        make = lambda p, n, name: HarmonicWall((0.0, p), n, stiffness, name=name)  # noqa: E731
        off = 0.0
    elif kind == "soft":
        off = DECK_SOFT["soft_cutoff_mm"]
        make = lambda p, n, name: SoftWall((0.0, p), n, DECK_SOFT["soft_A_mJ"], off, name=name)  # noqa: E731
    else:
        raise ParameterError(f"lattice-compression: option wall: expected 'flat', 'soft' or 'glued', "
                             f"got {kind!r}")
    return make(lo - off, (0.0, 1.0), "bottom_wall"), make(hi + off, (0.0, -1.0), "top_wall")


def check_walls(positions, bottom, top):
    """ParameterError if a wall starts inside the lattice (an atom on the wrong side of its line)."""
    for w in (bottom, top):
        s = (positions[:, :2] - w.position) @ w.normal
        if (s < -1e-9).any():
            i = int(np.argmin(s))
            raise ParameterError(f"lattice-compression: {w.name} starts inside the lattice: atom {i} is "
                                 f"{-s[i]:.3g} mm past it; place the wall at or beyond the lattice's extent")


def check_travel(u_max, gap0):
    if u_max >= gap0:
        raise ParameterError(f"lattice-compression: a wall travel of {u_max:g} mm would push the walls through "
                             f"each other (initial gap {gap0:.3g} mm); compress by less than the gap")


def _pin(atoms):
    """Hold the x of the bottom node nearest the lattice's middle (removes the sideways slide of the whole
    lattice between frictionless walls; it carries no load)."""
    p = atoms.positions[:, :2]
    body = atoms.arrays.get("body")
    ok = np.ones(len(p), bool) if body is None else np.asarray(body) < 0
    y0 = p[ok, 1].min()
    cand = np.flatnonzero(ok & (p[:, 1] < y0 + 1e-6 + 0.3))
    i = int(cand[np.argmin(np.abs(p[cand, 0] - p[:, 0].mean()))])
    g = Grip([i], direction=(0.0, 1.0), name="x_pin")
    g.attach(atoms)
    return i


def _glue(atoms, touch_mm=GLUE_TOUCH_MM):
    """Glued platens: hold the x of every elastic node within ``touch_mm`` of the lattice's bottom or top
    extent at the start (they still slide along y, against the wall). Returns their indices."""
    p = atoms.positions[:, :2]
    body = atoms.arrays.get("body")
    ok = np.ones(len(p), bool) if body is None else np.asarray(body) < 0
    y = p[:, 1]
    idx = np.flatnonzero(ok & ((y < y.min() + touch_mm) | (y > y.max() - touch_mm)))
    Grip(idx, direction=(0.0, 1.0), name="glued_platens").attach(atoms)
    return idx
