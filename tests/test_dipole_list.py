"""Dipoles' Verlet list (many magnets, hard cutoff) gives the all-pairs kernel's result bit for bit,
however the magnets move, and is rebuilt only when a magnet has moved half the skin."""
from __future__ import annotations

import numpy as np
import pytest

from magase.calculators import Dipoles
from magase.calculators.base import State
from magase.calculators.dipole_list import LIST_MIN
from magase.calculators.dipoles import dipole_energy_forces_checked
from magase.errors import CoincidentMagnetsError


def _state(pos, mu, magnets):
    n = len(pos)
    return State(positions=np.ascontiguousarray(pos), dipoles=mu, velocities=None, forces=np.zeros((n, 2)),
                 torques=np.zeros(n), magnets=magnets)


def _reference(pos, mu, magnets, rc):
    s = _state(pos, mu, magnets)
    bad = np.full(2, -1, np.int64)
    e = dipole_energy_forces_checked(s.positions, mu, magnets, rc * rc, s.forces, s.torques, bad)
    return e, s.forces, s.torques


def test_list_equals_all_pairs_bit_for_bit_while_magnets_move():
    rng = np.random.default_rng(3)
    m = 300
    n = m + 50  # atoms that are not magnets as well
    pos = rng.uniform(0.0, 300.0, (n, 2))
    mu = np.zeros((n, 3))
    magnets = np.sort(rng.choice(n, m, replace=False)).astype(np.int64)
    mu[magnets] = rng.normal(0.0, 0.05, (m, 3))
    term = Dipoles(30.0, skin=3.0)
    assert m >= LIST_MIN
    for it in range(40):
        # mostly small moves (the list is reused), now and then one that forces a rebuild
        pos[magnets] += rng.normal(0.0, 2.0 if it % 10 == 9 else 0.3, (m, 2))
        s = _state(pos, mu, magnets)
        e = term.compute(s)
        e0, f0, t0 = _reference(pos, mu, magnets, 30.0)
        assert e == e0 and np.array_equal(s.forces, f0) and np.array_equal(s.torques, t0), it
    assert 4 <= term._list.builds < 40  # reused in between, rebuilt when needed
    # pairs near the cutoff did cross it: the test can tell a stale list from a fresh one
    assert len(term._list.pairs) > 1000


def test_list_reports_coincident_magnets():
    rng = np.random.default_rng(1)
    m = LIST_MIN + 6
    pos = rng.uniform(0.0, 100.0, (m, 2))
    pos[5] = pos[17]
    mu = np.zeros((m, 3))
    mu[:, 0] = 0.01
    with pytest.raises(CoincidentMagnetsError, match="atoms 5 and 17"):
        Dipoles(20.0).compute(_state(pos, mu, np.arange(m)))


def test_a_changed_magnet_set_rebuilds():
    rng = np.random.default_rng(2)
    n = 200
    pos = rng.uniform(0.0, 200.0, (n, 2))
    mu = rng.normal(0.0, 0.05, (n, 3))
    term = Dipoles(25.0)
    a = np.arange(0, n - 20, dtype=np.int64)
    b = np.arange(20, n, dtype=np.int64)
    for idx in (a, b, a):
        s = _state(pos, mu, idx)
        e = term.compute(s)
        assert e == _reference(pos, mu, idx, 25.0)[0]
