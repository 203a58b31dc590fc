"""S2 compression with ``--solver md``: the time step, chosen stable or refused before a step is taken.

The deck's time step is 1e-7 s (1e-4 ms, with 1000 x mass scaling). On the published 0.25 mm mesh
the locked lattice's stability limit of explicit MD, 2 / omega_max from its stiffest springs and
lightest nodes (:func:`magase.solvers.md.stable_timestep`, walls included), is 7.0e-5 ms: the deck's
step would blow up. ``md_timestep = 0`` (the default) takes the deck's step where the lattice is
stable at it, else ``safety`` (MDSettings.safety, 0.9) x its limit; an explicit step above that
is refused with a one-line error naming the option. Each stage is checked on its own atoms: the
actuation (3 MPa, its step scaled by sqrt(2400 / 3), as :func:`~magase.scenes.compression.actuate`
does) and the locked compression.
"""
from __future__ import annotations

import dataclasses

from ..errors import ParameterError

DECK_TIMESTEP_MS = 1e-4  # the deck's 1e-7 s


def fit_timestep(md, atoms, stage, scale=1.0):
    """``md`` with its time step resolved for ``atoms`` (calculator and constraints set): 0 (auto) ->
    min(deck x scale, safety x limit); an explicit one above safety x limit raises ParameterError.
    ``scale``: the stage's factor on the compression's time step (the actuation's sqrt(E ratio))."""
    from ..solvers.md import stable_timestep
    cap = md.safety * float(stable_timestep(atoms))
    if md.timestep == 0:
        return dataclasses.replace(md, timestep=min(DECK_TIMESTEP_MS * scale, cap))
    if md.timestep > cap:
        raise ParameterError(
            f"lattice-compression: option md_timestep = {md.timestep / scale:.3g} ms is above the stable limit "
            f"of this mesh ({stage}: {md.safety:g} x 2/omega_max = {cap / scale:.3g} ms, from its stiffest "
            f"springs and lightest nodes); give -o md_timestep={cap / scale:.2g} or less, or 0 (auto)")
    return md
