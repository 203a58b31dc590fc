"""Loading protocols: load increments, a relaxation after each, observables recorded after each.

Usage (units mm, N, mJ, mT, A, ms)::

    from magase.protocols import (FieldRamp, CurrentRamp, DisplacementLoading, Indentation,
                                  GapScan, lock_shape, bisect, relax, loading_path, MDSettings)

    atoms = model.to_atoms()
    atoms.calc = make_calculator(model, "numba", terms=("springs",), field=UniformField((0, 0, 0)))
    res = FieldRamp(atoms, B_mT=np.linspace(0, 80, 5), angle_deg=270).run("out/ramp")
    res.rows[-1]["rot_mean_abs_deg"], res.failures, res.column("B_mT")

Every protocol is a :class:`Protocol` (``magase.protocols.base``) taking
``solver=`` ("auto" = "newton" then "lbfgs"; "newton", "lbfgs", "bfgs",
"fire", "fire2", "md"), ``fmax=`` (N, generalized force through
RigidBodyFilter), ``steps=`` (budget per increment), ``md=MDSettings(timestep
ms, friction 1/ms, steps)`` and ``dynamic=True`` (MD with the load ramped
during each increment, as the paper). ``run(out)`` writes into ``out``:
``trajectory.extxyz`` (``ase gui``; arrays body, dipole, forces_raw ...),
``observables.csv``, ``results.json`` (parameters with units, key
quantities, solver, backend, wall time, failures), PNG plots and
``checkpoint.npz``. ``ase.io.read`` files the per-atom ``dipole`` under
``atoms.calc.results``; :func:`read_trajectory` puts it back in the arrays.
Run it again with the same ``out`` to resume.

* :class:`FieldRamp` -- uniform field magnitude (``B_mT``) or direction sweep;
* :class:`CurrentRamp` -- current (A) of a DipoleSource (coil);
* :class:`DisplacementLoading` -- a Grip, wall or indenter moved by u along a
  direction; ``reaction_N``, ``strain``, ``stress_MPa``; :func:`loading_path`
  builds load/unload paths;
* :class:`Indentation` -- indenter path, then release (terms removed, relaxed);
* :class:`GapScan` -- gap between two bodies prescribed, rest relaxed;
  energy by term against gap;
* :func:`lock_shape` -- current shape -> rest state, modulus scaled, terms off;
* :func:`bisect` -- critical parameter between two classes of relaxed states;
* :func:`relax` -- one relaxation; :class:`SparseNewton` -- the sparse
  spring-Hessian optimizer (an ASE Optimizer); :func:`run_md`,
  :func:`stable_timestep` -- damped MD with a stability guard;
* :func:`make_calculator` -- the calculator of either backend.
"""
from .base import Protocol, ProtocolResult, read_trajectory, viewer_frame
from .branches import PathFollower
from .continuation import trace_path
from .bisect import bisect
from .loading import DisplacementLoading, Indentation, loading_path
from .locking import lock_shape
from .ramps import CurrentRamp, FieldRamp
from .scan import GapScan
from ..solvers import (SOLVERS, BlowUpError, MDSettings, Relaxation, SparseNewton, UnstableTimestepError,
                       check_timestep, generalized_fmax, relax, run_md, stable_timestep)
from .solvers_backend import BACKENDS, make_calculator

__all__ = ["viewer_frame", "PathFollower", "trace_path", "Protocol", "ProtocolResult", "read_trajectory", "FieldRamp", "CurrentRamp", "DisplacementLoading", "Indentation",
           "loading_path", "GapScan", "lock_shape", "bisect", "relax", "Relaxation", "MDSettings", "SOLVERS",
           "SparseNewton", "run_md", "stable_timestep", "check_timestep", "BlowUpError",
           "UnstableTimestepError", "generalized_fmax", "make_calculator", "BACKENDS"]
