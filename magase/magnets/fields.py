"""Exact fields of uniformly magnetized cylinders and cuboids, from magpylib's closed forms.

magpylib works in any length unit (its fields are scale invariant) and is
linear in the polarization J = mu0 M: given J in mT (J = MU0 * M with M in
A m^2 / mm^3) and lengths in mm, B comes out in mT. The shapes sit in their
own frame (centre at the origin, cylinder axis / cuboid sides along the axes).
"""
from __future__ import annotations

import numpy as np

from ..units import MU0


def field_in_frame(shape, M, x):
    """B (K, 3) in mT at points x (K, 3) mm of the shape's frame; M (3,) A m^2/mm^3 in the same frame.

    Outside the magnet B = mu0 H is the field a charge on another magnet feels.
    """
    from magpylib.func import cuboid_field, cylinder_field
    x = np.ascontiguousarray(x, float).reshape(-1, 3)
    if not len(x):
        return np.zeros((0, 3))
    J = np.broadcast_to(MU0 * np.asarray(M, float), x.shape)
    if shape.kind == "cylinder":
        dims = np.broadcast_to(np.array([shape.d, shape.h]), (len(x), 2))
        B = cylinder_field("B", x, dims, J, squeeze=False)
    else:
        dims = np.broadcast_to(np.array([shape.a, shape.b, shape.h]), x.shape)
        B = cuboid_field("B", x, dims, J, squeeze=False)
    return np.asarray(B, float).reshape(-1, 3)
