"""Exceptions raised by magase. Each one names the offending node, bond, magnet or file.

All derive from :class:`MagaseError` and from ``ValueError`` so that generic
``except ValueError`` code keeps working.
"""


class MagaseError(ValueError):
    """Base class of all magase errors."""


class MeshError(MagaseError):
    """A mesh is unreadable or invalid (degenerate triangle, stray node, ...)."""


class MissingGroupError(MeshError, KeyError):
    """A physical group asked for is not in the mesh (the message lists those present)."""

    def __str__(self):  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class ModelError(MagaseError):
    """A model is inconsistent: bad material, bond, body or magnet."""


class CoincidentMagnetsError(ModelError):
    """Two magnets sit at the same point, where their interaction is singular (names both atoms)."""


class ParameterError(MagaseError):
    """A parameter is out of its valid range (negative stiffness, zero radius, ...)."""


class NonFiniteError(MagaseError, FloatingPointError):
    """Positions or results are not finite (NaN or inf); names the first bad atom."""


class GeometryError(ParameterError):
    """A structure builder was given geometry it cannot mesh."""


class StaleCheckpointWarning(UserWarning):
    """A folder holds a checkpoint of another run (model, terms, backend or settings): not resumed from."""


class MagaseWarning(UserWarning):
    """Base class of magase's warnings: a method chosen where it is measured to fail (issue 17)."""


class SlenderStructureWarning(MagaseWarning):
    """FIRE / BFGS / plain L-BFGS chosen on a slender structure, where they creep along soft bending modes."""


class PointDipoleRangeWarning(MagaseWarning):
    """Point dipoles closer than the distance where their force error passes 20 % (names the pair)."""


class UncheckedSaddleWarning(MagaseWarning):
    """A state taken for an equilibrium that a lowest-eigenvalue check finds to be a saddle (a symmetric
    bifurcation passed by a solver that cannot see eigenvalues)."""


class UnstableStartWarning(MagaseWarning):
    """A descent solver (not the exact Newton) started where the energy curves downward: past a
    bifurcation or a limit point it lands on whichever branch its first steps take, not the path's."""


class BranchJumpWarning(MagaseWarning):
    """One relaxation from a stable start whose big move crossed an instability (a negative eigenvalue
    along the straight segment from start to end): it may land on another branch than a loading path's."""
