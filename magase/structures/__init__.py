"""Parametric gmsh builders for the paper's scenes (SCENES.md); each returns a Model.

=================================  =========================================  =====
builder                            published mesh                             scene
=================================  =========================================  =====
``beam_with_magnets()``            ``beam-w2dip.msh`` (cm)                     S1
``square_lattice()``               ``square-achiral.msh``                      S2
``square_lattice(chiral=True)``    ``square-chiral.msh``                       S2
``triangular_lattice()``           ``triangular-achiral.msh``                  S2
``triangular_lattice(chiral=True)``  ``triangular-chiral.msh``                 S2
``compact_square_lattice()``       ``square-achiral-compact-3x3.msh``          S2
``cellular_solid()``               ``cell-lc025.msh``                          S3
``phase_chain(Q=...)``             ``meta-chain-w13-r17-lc02.msh``             S4
=================================  =========================================  =====

:data:`BUILDERS` maps each published mesh name to its builder (defaults =
the published parameters), for scripts and the command line. To bring your
own mesh: ``Model.from_mesh(Mesh.from_file(path), materials)``.
"""
from functools import partial

from .beam import beam_with_magnets
from .cellular import cellular_solid
from .chain import Q_ARRANGEMENTS, phase_chain
from .lattices import compact_square_lattice, square_lattice, triangular_lattice

BUILDERS = {
    "beam-w2dip": beam_with_magnets,
    "square-achiral": square_lattice,
    "square-chiral": partial(square_lattice, chiral=True),
    "triangular-achiral": triangular_lattice,
    "triangular-chiral": partial(triangular_lattice, chiral=True),
    "square-achiral-compact-3x3": compact_square_lattice,
    "cell-lc025": cellular_solid,
    "meta-chain-w13-r17-lc02": phase_chain,
}

__all__ = ["beam_with_magnets", "square_lattice", "compact_square_lattice", "triangular_lattice",
           "cellular_solid", "phase_chain", "Q_ARRANGEMENTS", "BUILDERS"]
