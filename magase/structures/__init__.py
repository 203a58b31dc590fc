"""Parametric gmsh builders for the paper's scenes (SCENES.md); each returns a Model."""
from .beam import beam_with_magnets
from .cellular import cellular_solid
from .lattices import compact_square_lattice, square_lattice, triangular_lattice

__all__ = ["beam_with_magnets", "cellular_solid", "square_lattice", "compact_square_lattice", "triangular_lattice"]
