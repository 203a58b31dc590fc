"""RigidBodyFilter for ASE's optimizers (lives in :mod:`magase.solvers.filter`)."""
from .solvers.filter import RigidBodyFilter

__all__ = ["RigidBodyFilter"]
