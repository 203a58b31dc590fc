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


#: magnets in the system a model's per-pair cost is measured on (enough pairs to hide per-call overhead)
COST_MAGNETS = {"point": 40, "tabulated": 40, "distributed": 12, "charges": 12, "exact": 2}


def cost_per_pair(shape, model, n=None, spacing=1.5, budget=0.5, seed=0, **options):
    """Wall time (s) per pair of one evaluation of ``model``: n identical magnets (default COST_MAGNETS)
    on a square grid ``spacing`` diameters apart, random in-plane moments, all pairs; the median of
    repeats for about ``budget`` seconds (at least 3)."""
    n = n or COST_MAGNETS[model]
    k = int(np.ceil(np.sqrt(n)))
    step = spacing * shape.reach * 2.0
    pos = np.array([[step * (i % k), step * (i // k)] for i in range(n)], float)
    rng = np.random.default_rng(seed)
    a = rng.uniform(0, 2 * np.pi, n)
    m = 1e-3 * shape.volume  # 1e6 A/m
    mu = np.column_stack([m * np.cos(a), m * np.sin(a), np.zeros(n)])
    term = FiniteMagnets(model=model, **options)
    term.setup(np.arange(n), [shape] * n, mu)
    state = State(positions=pos, dipoles=mu, velocities=None, forces=np.zeros((n, 2)), torques=np.zeros(n),
                  magnets=np.arange(n))
    return per_pair_time(term, state, n, budget)


def per_pair_time(term, state, n, budget=0.5):
    """Median wall time (s) of ``term.compute(state)`` over repeats for about ``budget`` s (at least 3,
    after one warm-up call), divided by the n (n - 1) / 2 pairs of n magnets."""
    import time
    term.compute(state)
    ts, t_end = [], time.perf_counter() + budget
    while time.perf_counter() < t_end or len(ts) < 3:
        t0 = time.perf_counter()
        term.compute(state)
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)) / (n * (n - 1) / 2)
