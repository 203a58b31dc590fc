"""A grip that moves a body whose FixRigid dof holds it: refused, not silently ignored."""
from __future__ import annotations

import numpy as np
import pytest

from magase.analysis import rigid_fix
from magase.calculators import MagnetoMechanical
from magase.errors import ParameterError
from magase.grips import Grip
from magase.solvers import relax


def gripped_block(block_model, dof):
    atoms = block_model.to_atoms()
    atoms.calc = MagnetoMechanical(block_model, terms=("springs",))
    fix = rigid_fix(atoms)
    name = [n for n in fix.names if n.startswith("right")][0]
    fix.set_dof(name, dof)
    right = np.flatnonzero(atoms.arrays["body"] == fix.index_of(name))
    grip = Grip(right, name="pull").attach(atoms)
    return atoms, grip, right


def test_grip_moving_a_fixed_body_is_refused(block_model):
    """Reported in the S4 work: the pin's body had dof 'fixed', the grip moved its atoms, FixRigid put
    them back, nothing moved and every increment said 'minimum'."""
    atoms, grip, _ = gripped_block(block_model, "fixed")
    grip.displacement = np.array([0.5, 0.0])
    with pytest.raises(ParameterError, match="pull.*dof"):
        relax(atoms, "exact", fmax=1e-6)


def test_grip_moves_a_free_body(block_model):
    atoms, grip, right = gripped_block(block_model, "free")
    x0 = atoms.positions[right, 0].copy()
    grip.displacement = np.array([0.5, 0.0])
    r = relax(atoms, "exact", fmax=1e-6)
    assert r.converged, r.message
    assert atoms.positions[right, 0] == pytest.approx(x0 + 0.5)
