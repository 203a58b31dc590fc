"""ViscousVerlet lives in :mod:`magase.solvers.damped`."""
from .solvers.damped import ViscousVerlet

__all__ = ["ViscousVerlet"]
