"""Shape locking: the current configuration becomes the rest state; stiffen; switch terms off.

S2: actuate a lattice with a field, take the actuated shape as the new rest
state (rest lengths from the current configuration), raise E from 3 MPa to
2.4 GPa and drop the magnetic terms, then compress it::

    model2, atoms2 = lock_shape(atoms, model, E_scale=2400 / 3, terms=("springs",))

The new model's reference positions and moments are the current ones (so
FixRigid bodies and grips made from it start from the locked shape, and the
moments keep their actuated directions). The new atoms carry a fresh
calculator of the requested terms on the requested backend.
"""
from __future__ import annotations

import numpy as np


def lock_shape(atoms, model, E_scale=1.0, terms=("springs",), field=None, extra_terms=(), backend="numba",
               **calc_kw):
    """(locked Model, new Atoms with calculator) from the current ``atoms`` of ``model``.

    E_scale : factor on every bond stiffness (E_new / E_old).
    terms, field, extra_terms : of the new calculator (terms off = not listed).
    backend : "numba" or "lammps".
    """
    from .solvers_backend import make_calculator
    pos = np.asarray(atoms.positions[:, :2], float)
    new = model.with_rest_state(pos, E_scale=E_scale)
    new.positions = pos.copy()
    mu = atoms.arrays.get("dipole")
    if mu is not None:
        new.dipole = np.array(mu, float)
    new.info = dict(new.info, locked=True, E_scale=float(E_scale))
    out = new.to_atoms()
    out.calc = make_calculator(new, backend, terms=terms, field=field, extra_terms=extra_terms, **calc_kw)
    return new, out
