"""One pair of magnets, outside any model: energy, force and torques by any finite-magnet model.

For the accuracy studies (A1, A2), the tabulation and the tests: two magnet
sites at given centres (mm) with given moments (A m^2) and shapes.
"""
from __future__ import annotations

import numpy as np

from ..calculators.base import State
from .term import FiniteMagnets


def pair_term(shape_a, shape_b, m_a, m_b, model="exact", **options):
    """A FiniteMagnets term bound to two sites (atoms 0, 1) with rest moments m_a, m_b (3,) A m^2."""
    term = FiniteMagnets(model=model, **options)
    term.setup([0, 1], [shape_a, shape_b], np.array([m_a, m_b], float),
               labels=["magnet a (atom 0)", "magnet b (atom 1)"])
    return term


def evaluate(term, centres, moments):
    """(energy mJ, forces (2, 2) N, torques (2,) N mm) of a bound two-site term at centres (2, 2) mm
    with current moments (2, 3) A m^2."""
    state = State(positions=np.ascontiguousarray(centres, float).reshape(2, 2),
                  dipoles=np.ascontiguousarray(moments, float).reshape(2, 3), velocities=None,
                  forces=np.zeros((2, 2)), torques=np.zeros(2), magnets=np.array([0, 1]))
    e = term.compute(state)
    return e, state.forces, state.torques


def pair(shape_a, shape_b, m_a, m_b, r, model="exact", **options):
    """Energy, forces, torques of magnet a at the origin and b at r (2,) mm, moments as at rest."""
    term = pair_term(shape_a, shape_b, m_a, m_b, model, **options)
    return evaluate(term, [[0.0, 0.0], list(r)], [m_a, m_b])
