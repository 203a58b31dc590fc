"""The solver layer: generalized coordinates, relaxations, stability (no loads, no recording).

* :class:`Coordinates` -- free atoms, rigid bodies (x, y, L theta), grips (held, on a line,
  sliding together): the one implementation every solver uses;
* :func:`relax` -- one relaxation by any solver (``SOLVERS``), converged only at a checked
  minimum; :class:`Relaxation` says what happened (status, fallback, stability);
* :class:`ExactNewton` (exact sparse Hessian), :class:`SparseNewton` (preconditioned
  L-BFGS, an ASE Optimizer), :class:`RigidBodyFilter` (ASE's optimizers), :class:`SpringPrecon`
  (the spring Hessian for ASE's PreconLBFGS / PreconFIRE), damped MD
  (:class:`FusedViscousVerlet`: the steps between observer calls in one compiled loop),
  (:func:`run_md`, :func:`stable_timestep`);
* :class:`HessianAssembler`, :func:`lowest_modes`, :func:`analyse` -- eigenvalues and modes.

Protocols (:mod:`magase.protocols`) apply loads and record; they call :func:`relax`.
"""
from .ase_precon import SpringPrecon
from .coordinates import Coordinates
from .exact import ExactNewton
from .filter import RigidBodyFilter
from .fused import FusedViscousVerlet
from .hessian import HessianAssembler, calculator_terms, missing_hessians
from .md import BlowUpError, UnstableTimestepError, check_timestep, run_md, stable_timestep
from .precon import SparseNewton
from .relax import SOLVERS, MDSettings, Relaxation, generalized_fmax, relax
from .stability import Stability, analyse, lowest_modes

__all__ = ["Coordinates", "ExactNewton", "RigidBodyFilter", "HessianAssembler", "calculator_terms",
           "missing_hessians", "BlowUpError", "UnstableTimestepError", "check_timestep", "run_md",
           "stable_timestep", "SparseNewton", "SpringPrecon", "SOLVERS", "MDSettings", "Relaxation", "generalized_fmax",
           "relax", "Stability", "analyse", "lowest_modes", "FusedViscousVerlet"]
