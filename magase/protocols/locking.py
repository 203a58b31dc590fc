"""Shape locking: the current configuration becomes the rest state; stiffen; switch terms off.

S2: actuate a lattice with a field, take the actuated shape as the new rest
state (rest lengths from the current configuration), raise E from 3 MPa to
2.4 GPa and drop the magnetic terms, then compress it::

    model2, atoms2 = lock_shape(atoms, model, E_scale=2400 / 3, terms=("springs",))

The new model's reference positions and moments are the current ones (so
FixRigid bodies and grips made from it start from the locked shape, and the
moments keep their actuated directions). The new atoms carry a fresh
calculator of the requested terms on the requested backend.

Only an equilibrium is locked: a state whose generalized forces (under the
calculator it was relaxed with) exceed ``fmax`` is refused, since locking it
would silently discard the out-of-balance load and give a shape that was never
the actuated one.
"""
from __future__ import annotations

import numpy as np

from ..errors import ParameterError

LOCK_FMAX = 1e-4  # N: default largest generalized force of a state that may be locked


def check_relaxed(atoms, fmax=LOCK_FMAX, what="lock_shape"):
    """Raise ParameterError unless the generalized fmax (N) of ``atoms`` under its calculator is <= fmax."""
    from ..solvers import generalized_fmax
    if atoms.calc is None:
        raise ParameterError(f"{what}: the atoms have no calculator, so nothing says the state is relaxed; "
                             "attach the calculator it was relaxed with, or pass fmax=None")
    fm = generalized_fmax(atoms)
    if not np.isfinite(fm) or fm > fmax:
        raise ParameterError(f"{what}: the state is not relaxed (generalized fmax {fm:.3g} N > {fmax:g} N); "
                             "relax it first (magase.protocols.relax), or pass fmax=None to lock it anyway")
    return fm


def lock_shape(atoms, model, E_scale=1.0, terms=("springs",), field=None, extra_terms=(), backend="numba",
               fmax=LOCK_FMAX, calculator=True, **calc_kw):
    """(locked Model, new Atoms with calculator) from the current ``atoms`` of ``model``.

    E_scale : factor on every bond stiffness (E_new / E_old).
    terms, field, extra_terms : of the new calculator (terms off = not listed).
    backend : "numba" or "lammps".
    fmax : N, largest generalized force of ``atoms`` (under ``atoms.calc``) accepted as relaxed;
        None skips the check.
    calculator : False leaves the new atoms without a calculator (the caller attaches one).
    """
    from .solvers_backend import make_calculator
    if fmax is not None:
        check_relaxed(atoms, fmax)
    pos = np.asarray(atoms.positions[:, :2], float)
    new = model.with_rest_state(pos, E_scale=E_scale)
    new.positions = pos.copy()
    mu = atoms.arrays.get("dipole")
    if mu is not None:
        new.dipole = np.array(mu, float)
    new.info = dict(new.info, locked=True, E_scale=float(E_scale))
    out = new.to_atoms()
    if calculator:
        out.calc = make_calculator(new, backend, terms=terms, field=field, extra_terms=extra_terms, **calc_kw)
    return new, out
