"""S3's magnets as the scene models them: the coil's field and the magnet-magnet terms by magnet model
(the paper's planar point dipoles, sub-magnet stacks, or finite d 2.5 x h 15 mm cylinders), and the
checks that the coil sits outside every magnet."""
from __future__ import annotations

import numpy as np

from ..calculators import Dipoles, ExternalField
from ..calculators.stacks import StackedDipoles, StackedField, stack_heights
from ..errors import ParameterError

MAGNET_THICKNESS_MM = 15.0  # five 3 mm disks (SCENES.md S3)
MAGNET_DIAMETER_MM = 2.5  # SCENES.md S3; the builder's and the data file's magnet disks
#: the tabulated magnet-magnet model of the stacks: moments along z, tall cylinders (tests/test_s3_finite.py)
TABLE = {"components": (2,), "power": 1}


def check_source(model, position, heights=(0.0,)):
    """ParameterError naming the first magnet (or sub-magnet at one of ``heights``, mm) that sits on
    the coil, where its field is singular."""
    p = np.zeros((len(model.magnets), 3))
    p[:, :2] = model.positions[model.magnets]
    d = np.min([np.linalg.norm(p + (0.0, 0.0, z) - np.asarray(position, float), axis=1) for z in heights], axis=0)
    bad = np.flatnonzero(d < 1e-9)
    if bad.size:
        b = int(model.body[model.magnets[bad[0]]])
        raise ParameterError(f"source_z_mm: magnet {model.body_names[b]!r} at "
                             f"{model.positions[model.magnets[bad[0]]].round(6).tolist()} mm sits on the coil at "
                             f"{np.asarray(position).round(6).tolist()} mm, where the coil's field is singular; "
                             "put the coil below the plane (source_z_mm < 0)")


def check_source_outside(model, position, radius, z_span):
    """ParameterError naming the first magnet (a cylinder of ``radius`` mm spanning ``z_span`` (lo, hi)
    mm about the plane) whose volume holds the coil, where its field is singular."""
    x = np.asarray(position, float)
    if not z_span[0] <= x[2] <= z_span[1]:
        return
    d = np.linalg.norm(model.positions[model.magnets] - x[:2], axis=1)
    bad = np.flatnonzero(d <= radius)
    if bad.size:
        b = int(model.body[model.magnets[bad[0]]])
        raise ParameterError(f"source_z_mm: the coil at {x.round(6).tolist()} mm is inside magnet "
                             f"{model.body_names[b]!r} (a cylinder of radius {radius:g} mm from z = {z_span[0]:g} "
                             f"to {z_span[1]:g} mm), where its field is singular; put the coil below the magnets")


def magnet_shape():
    """The S3 magnet as a finite shape: the stack of five, d 2.5 x h 15 mm."""
    from ..magnets import Cylinder
    return Cylinder(MAGNET_DIAMETER_MM, MAGNET_THICKNESS_MM)


def magnet_terms(coil, stack=1, stack_base="mid", magnet_dipoles=False, magnets="point"):
    """The coil's field term and, if asked, the magnet-magnet term: planar point dipoles for
    ``stack`` = 1 (the paper), else ``stack`` sub-magnets through the 15 mm thickness; with a
    finite ``magnets`` model, d 2.5 x h 15 mm cylinders (the field over their volume, the
    magnet-magnet term by that model) whose mid-height (``stack_base="mid"``) or lower face
    (``"bottom"``) is on the model's plane."""
    from ..magnets import MODELS
    if magnets not in MODELS:
        raise ParameterError(f"magnets: expected one of {', '.join(MODELS)}, got {magnets!r}")
    if magnets != "point":
        if stack != 1:
            raise ParameterError(f"magnets={magnets} with stack={stack}: both model the magnets' thickness; "
                                 "use one (stack=1 with a finite model, or magnets=point with stacks)")
        from ..magnets import FiniteMagnets
        from ..magnets.external import FiniteField
        shape = magnet_shape()
        zc = 0.0 if stack_base == "mid" else shape.h / 2
        terms = [FiniteField(coil, shapes=shape, z=zc)]
        if magnet_dipoles:  # moments along z: the tabulated model needs its out-of-plane function only
            opts = {"table": TABLE} if magnets == "tabulated" else {}
            terms.append(FiniteMagnets(magnets, shapes=shape, name="dipoles", **opts))
        return terms
    if stack == 1:
        terms = [ExternalField(coil)]
        return terms + [Dipoles()] if magnet_dipoles else terms
    h = stack_heights(MAGNET_THICKNESS_MM, int(stack), stack_base)
    return [StackedField(coil, h)] + ([StackedDipoles(h)] if magnet_dipoles else [])
