"""DisplacementLoading's stretched start: where no predictor makes an increment's start, the last state
is stretched between an anchor and the grip instead of the grip moved alone."""
from __future__ import annotations

import numpy as np
import pytest

from magase.errors import ParameterError
from magase.protocols import DisplacementLoading
from protocol_models import clamped_strip, record_start_kinds


def _pull(us, anchor=True, **kw):
    model, atoms, left, right = clamped_strip(nx=25, ny=4)
    p = DisplacementLoading(atoms, right, us, direction=(1.0, 0.0), solver="exact", fmax=1e-9,
                            anchor=left.index if anchor else None, **kw)
    return atoms, left, right, p


def test_the_stretch_spreads_the_grip_move_between_anchor_and_grip():
    atoms, left, right, p = _pull([0.5])
    x0 = atoms.positions[:, 0].copy()
    p.set_value(0.5)
    atoms.set_positions(atoms.get_positions(), apply_constraint=True)
    e_moved = atoms.get_potential_energy()
    assert p.stretch(0.5)
    x = atoms.positions[:, 0]
    assert np.allclose(x[right.index], x0[right.index] + 0.5) and np.allclose(x[left.index], x0[left.index])
    free = np.setdiff1d(np.arange(len(atoms)), np.r_[left.index, right.index])
    w = (x0[free] - x0[left.index].mean()) / (x0[right.index].mean() - x0[left.index].mean())
    assert np.allclose(x[free] - x0[free], 0.5 * np.clip(w, 0, 1))
    assert np.all(np.diff(x[np.argsort(x0)]) >= -1e-12)  # monotone along the pull: nothing passes another
    assert atoms.get_potential_energy() < 0.1 * e_moved
    assert not DisplacementLoading(atoms, right, [0.5], direction=(1.0, 0.0)).stretch(0.5)  # no anchor


def test_a_bad_anchor_is_refused_by_name():
    model, atoms, left, right = clamped_strip(nx=25, ny=4)
    with pytest.raises(ParameterError, match="anchor.*100"):
        DisplacementLoading(atoms, right, [0.5], anchor=[0, 1, len(atoms)])


def test_starts_no_predictor_makes_are_stretched(monkeypatch):
    """Every predictor switched off: with an anchor the increments start stretched, without one as
    the grip moved alone; both end at the same states, the stretched starts far nearer them (each
    increment's release, its start's energy above the relaxed state, is a fraction of the other's)."""
    from magase.protocols import branches
    monkeypatch.setattr(branches.PathFollower, "_predict", lambda self, value, last=None: False)
    monkeypatch.setattr(branches, "tangent_step", lambda *a, **k: None)
    monkeypatch.setattr(branches, "linear_step", lambda *a, **k: None)
    kinds = record_start_kinds(monkeypatch)
    got = {}
    for anchor in (True, False):
        kinds.clear()
        atoms, left, right, p = _pull(np.linspace(0.0, 1.5, 6)[1:], anchor=anchor)
        res = p.run()
        assert all(r["converged"] for r in res.rows)
        assert kinds == ["stretch" if anchor else "plain"] * 5
        got[anchor] = (np.array([r["release_mJ"] for r in res.rows]), atoms.positions.copy())
    assert np.all(got[True][0] < 0.2 * got[False][0]) and np.all(got[True][0] > 0)
    assert np.abs(got[True][1] - got[False][1]).max() < 1e-6
