"""The paper's validation scenes as runnable objects (SCENES.md): ``SCENES[name].run(out_dir, ...)``.

Each :class:`Scene` has ``.name``, ``.description``, ``.options`` (defaults)
and ``.run(out_dir, quick=False, solver=None, backend="numba", **options)``,
which writes ``results.json`` (and the protocol folders, trajectories and
PNGs) into ``out_dir`` and returns the results dict.

solver: None / ``"exact"`` -- quasi-static, every increment relaxed by the
sparse exact-Newton solver of :mod:`.newton` (the fastest here); any solver
of :mod:`magase.protocols` (``"newton"``, ``"lbfgs"``, ``"fire"``, ...);
``"md"`` -- damped MD (viscous velocity Verlet at T = 0) with the paper's timestep and
damping (``md_timestep``, ``md_damping`` in ms; ``md_steps`` per increment).
backend: ``"numba"`` or ``"lammps"`` (walls and indenters stay in numba).
quick: coarser meshes, for CI; the outcomes they resolve are in tests/test_scenes.py.

=======================  ==========================================================
scene                    what
=======================  ==========================================================
beam-stability           S1 folding tests at 1, 10, 100, 1000 MPa; 2 mm opened fold
beam-unfold              S1 Fig. 3: energy by term against the gap, 100 MPa
beam-critical-modulus    S1 critical modulus by bisection (constrained folding test)
lattice-actuation        S2 four lattices at 80 mT; compact 3 x 3 rotation vs field
=======================  ==========================================================
"""
from __future__ import annotations

from . import beam, lattice
from .common import Scene

_MD = {"md_timestep": 1e-4, "md_damping": 1.0, "md_steps": 20000}

SCENES: dict[str, Scene] = {s.name: s for s in (
    Scene("beam-stability", "S1 beam with two magnets: folding tests (indent under a wall, release, relax) "
          "from straight and from folded at 1, 10, 100, 1000 MPa; the 100 MPa fold opened by 2 mm",
          beam.stability, {"moduli": beam.MODULI, "thickness": 10.0, "gap_open_mm": 2.0, "increments": 32,
                           "open_threshold": True,
                           **_MD}),
    Scene("beam-unfold", "S1 Fig. 3: constrained unfolding at 100 MPa (bodies on x only), energy by term "
          "against the gap, the local energy maximum",
          beam.unfold, {"E": 100.0, "thickness": 10.0, "gap_max_mm": 20.0, "gap_step_mm": 0.25, **_MD}),
    Scene("beam-critical-modulus", "S1 critical modulus: bisection with the constrained folding test "
          "(folded at contact, bodies on x only: does it open?)",
          beam.critical_modulus, {"thickness": 10.0, "lo_MPa": 100.0, "hi_MPa": 1124.0, "tol_MPa": 1.0,
                                  "contact": "faces", "open_mm": 1.0, **_MD}),
    Scene("lattice-actuation", "S2 four lattices under 80 mT at their published angles (initial and final "
          "PNGs); compact 3x3 magnet rotation at 0-100 mT",
          lattice.actuation, {"lattices": tuple(lattice.LATTICES), "B_max_mT": 80.0, "increments": 4,
                              "compact_fields": (0, 20, 40, 60, 80, 100), "compact_source": "builder",
                              "check_dipoles": False, **_MD}),
)}

__all__ = ["SCENES", "Scene"]
