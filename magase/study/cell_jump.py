"""S3: the current at which the cellular solid buckles, raised step by step until it jumps.

Shared by the S3 accuracy study (:mod:`.definitions`) and
``benchmarks/bench_cell_convergence.py``: the current is raised in ``step`` A
increments from 0 (exact Newton, centre magnet held, the decks' coil and
contact), relaxing after each, until the structure jumps (twist of the outer
magnets > 5 deg, or a saddle). The critical current from the lowest
eigenvalue of the last two unbuckled states extrapolated linearly to zero
(A) is a continuous estimate of the jump, within 0.02 A of its bracket on
every mesh of docs/results.md.
"""
from __future__ import annotations

import numpy as np


def up_until_jump(model, step, top=6.0, jump_steps=40, stack=1, stack_base="mid", magnet_dipoles=False):
    """{"bracket": (last unbuckled A, first buckled A or None), "eigen": extrapolated A or None,
    "lambda0": lowest eigenvalue at 0 A (N/mm)} of the S3 ``model`` (cell.cell_model) for currents
    0, step, ... top (A). jump_steps: Newton budget of the jumped state (it only has to show the jump)."""
    from .. import analysis
    from ..calculators import Contact, MagnetoMechanical, Springs
    from ..calculators.fields import DipoleSource
    from ..scenes import cell
    from ..solvers import relax
    a = model.to_atoms()
    coil = DipoleSource((*cell.structure_centre(model), cell.SOURCE_Z_MM), (0, 0, cell.MOMENT_PER_A), 0.0)
    a.calc = MagnetoMechanical(model, terms=[Springs(), *cell.magnet_terms(coil, stack, stack_base, magnet_dipoles),
                                             Contact(cell.CONTACT_N_PER_MM, groups={"e": cell.contact_group(model)})])
    analysis.rigid_fix(a).set_dof(cell.centre_magnet(model), "fixed")
    lams = []
    for I in np.round(np.arange(0.0, top + 1e-9, step), 10):
        coil.current = float(I)
        r = relax(a, "exact", fmax=1e-6, steps=jump_steps, maxstep=3.0, escape=False)
        tw = cell.state_twist(a.positions, model)
        if cell.classify(tw) == "buckled" or r.status == "saddle":
            (i1, l1), (i2, l2) = lams[-2], lams[-1]
            return {"bracket": (i2, float(I)), "eigen": i2 + l2 * (i2 - i1) / (l1 - l2), "lambda0": lams[0][1]}
        lams.append((float(I), r.stability.eigenvalues[0]))
        if r.status != "minimum":
            raise RuntimeError(f"{I} A: {r.status} {r.message}")
    return {"bracket": (top, None), "eigen": None, "lambda0": lams[0][1]}
