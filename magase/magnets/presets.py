"""The magnet term of a scene by model name: today's point dipoles, or a finite model with the scene's shapes."""
from __future__ import annotations

from ..calculators.dipoles import Dipoles
from ..errors import ParameterError
from .shapes import Cylinder
from .term import MODELS, FiniteMagnets


def disk_magnets_term(model, magnets="point", cutoff=None, height=None, name="dipoles", **options):
    """The magnet-magnet term of a model whose magnets are disks (structures that record
    ``info["magnet_diameter_mm"]``): ``"point"`` -> :class:`Dipoles`; any other of MODELS ->
    :class:`FiniteMagnets` with cylinders d = info["magnet_diameter_mm"], h = ``height`` (mm; default
    the model's thickness, info["thickness_mm"]), named ``name`` so the scene's energy columns keep theirs.
    The moments stay the model's (A m^2): M = m / V.
    """
    if magnets not in MODELS:
        raise ParameterError(f"magnets: expected one of {', '.join(MODELS)}, got {magnets!r}")
    if magnets == "point":
        return Dipoles(cutoff=cutoff)
    d = model.info.get("magnet_diameter_mm")
    h = height if height is not None else model.info.get("thickness_mm")
    if d is None or h is None:
        raise ParameterError(f"magnets: model {magnets!r} needs the magnets' diameter and height; this model "
                             "records no info['magnet_diameter_mm'] / info['thickness_mm'] (give shapes to "
                             "FiniteMagnets yourself)")
    opts = dict(options)
    if magnets == "tabulated":
        opts.setdefault("table", {"components": (0, 1)})
    t = FiniteMagnets(magnets, shapes=Cylinder(d, h), cutoff=cutoff, name=name, **opts)
    return t
