"""Each scene's accuracy study: its key number, knobs, default and tolerance.

S2 compact 3 x 3 lattice (``lattice-compact``): the inner magnets' rotation at
80 mT, field at 90 deg, springs + field torque (the actuation stage of S2).
Knobs: mesh size (refinement path), solver, force tolerance fmax; the wall time is the
relaxation's (each mesh is built once, its build time recorded beside it). Tolerance:
0.1 deg of 25 deg (0.4 %), the paper's resolution (it reports 25.2 deg).
"""
from __future__ import annotations

import time

import numpy as np

from .accuracy import AccuracyStudy, Knob

_MODELS = {}
STEPS = 3000  # budget per relaxation: a solver that needs more is charted as not converged


def _compact(lc):
    from ..structures import compact_square_lattice
    if lc not in _MODELS:
        _MODELS[lc] = compact_square_lattice(lc=lc)
    return _MODELS[lc]


def compact_rotation(s):
    """Inner-magnet rotation (deg) of the compact 3 x 3 lattice at s['B_mT'] (90 deg)."""
    from .. import analysis
    from ..calculators import ExternalField, MagnetoMechanical, Springs, UniformField
    from ..solvers import relax
    t0 = time.perf_counter()
    model = _compact(float(s["lc_mm"]))
    build = time.perf_counter() - t0
    t0 = time.perf_counter()
    atoms = model.to_atoms()
    atoms.calc = MagnetoMechanical(model, terms=[Springs()], field=ExternalField(UniformField.polar(s["B_mT"], 90.0)))
    r = relax(atoms, s["solver"], fmax=float(s["fmax_N"]), steps=STEPS)
    solve = time.perf_counter() - t0
    rot = np.sort(np.abs(analysis.body_rotations(atoms)))
    return float(rot[:4].mean()), {"atoms": model.n_atoms, "converged": bool(r.converged), "status": r.status,
                                   "steps": int(r.steps), "wall_s": solve, "build_s": build}


STUDIES = {
    "lattice-compact": AccuracyStudy(
        scene="lattice-compact", key="inner-magnet rotation at 80 mT", unit="deg",
        knobs=[Knob("lc_mm", [0.75, 0.5, 0.35, 0.25, 0.18, 0.13], quick=[1.0, 0.75, 0.5], unit="mm",
                    refinement=True),
               Knob("solver", ["lbfgs", "newton", "exact"], quick=["newton", "exact"]),
               Knob("fmax_N", [1e-3, 1e-4, 1e-5, 1e-6, 1e-8], quick=[1e-3, 1e-5], unit="N")],
        default={"lc_mm": 0.25, "solver": "exact", "fmax_N": 1e-6, "B_mT": 80.0},
        measure=compact_rotation, tolerance=0.004,
        tolerance_why="0.1 deg of 25 deg, the paper's resolution (it reports 25.2 deg)",
        paper_model={"lc_mm": 0.25, "springs": "regular", "note": "the paper's mesh size and bond rule"},
        quick_default={"lc_mm": 0.75}),
}
