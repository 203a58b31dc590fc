"""Finite-element reference for the elastic part (issue 17, item 2), on scikit-fem.

Plane stress on a triangle mesh (P1 or P2), magnets as rigid inclusions with
three unknowns each (cx, cy, theta), loads stepped and each step solved by
Newton on the total energy. It gives the mesh-free answer a lattice spring
model converges to (or not), on the same geometry:

* :mod:`.material`: plane-stress Lame constants; linear, St Venant-Kirchhoff
  and compressible neo-Hookean energies, residuals and tangents (forms);
* :mod:`.rigid`: rigid inclusions: the map from (free dofs, body poses) to the
  nodal displacements, its Jacobian and curvature;
* :mod:`.solve`: :class:`PlaneProblem` and Newton with load steps;
* :mod:`.lattice`: the compact 3 x 3 lattice of S2 under a uniform field.

Needs the optional extra ``fem`` (``pip install .[fem]``: scikit-fem).
"""
__all__ = ["Material", "plane_stress_lame", "PlaneProblem", "Body", "available"]


def available():
    """True when scikit-fem (the ``fem`` extra) is installed."""
    try:
        import skfem  # noqa: F401
    except ImportError:
        return False
    return True


def __getattr__(name):  # scikit-fem is imported on first use, so magase imports without the extra
    if name in ("Material", "plane_stress_lame"):
        from . import material
        return getattr(material, name)
    if name in ("PlaneProblem", "Body"):
        from . import solve
        return getattr(solve, name)
    raise AttributeError(name)
