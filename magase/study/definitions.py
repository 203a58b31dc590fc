"""Each scene's accuracy study: its key number, knobs, default and tolerance.

S2 compact 3 x 3 lattice (``lattice-compact``): the inner magnets' rotation at
80 mT, field at 90 deg, springs + field torque (the actuation stage of S2).
Knobs: mesh size (refinement path), spring rule (regular / area-weighted), solver, force
tolerance fmax; the wall time is the relaxation's (each mesh is built once, its build time
recorded beside it). Reference: the continuum limit of the same elastic problem (finite
elements, :mod:`magase.continuum.compare`; without scikit-fem: the mesh path). Tolerance:
0.1 deg of 25 deg (0.4 %), the paper's resolution (it reports 25.2 deg).

S1 beam (``beam-unfold``): the gap of the energy maximum when the 100 MPa fold is
opened with the bodies on x only (Fig. 3; paper 7.6 mm), the cheaper of S1's key
numbers (one scan of 25 gaps; the critical modulus needs a bisection of such
solves). Knobs: the beam's mesh size (refinement path), the gap step, solver,
magnet model. Cost: the CPU time of the whole scan (mesh, fold, scan), the wall time beside it.
Tolerance 0.1 mm of 7.6 mm, the paper's resolution.

S3 cellular solid (``cell-buckling``): the current at which it buckles (the lowest
eigenvalue of the last two unbuckled states extrapolated to zero, :mod:`.cell_jump`),
builder mesh, halved rims. Knobs: mesh size (refinement path), current step. Cost:
CPU time of the up-sweep. Tolerance 0.1 A, the paper's current step.

A1 (``magnet-pair-accuracy``): the force between two d = h = 10 mm cylinders head
to tail at 1.1 d, by each magnet model and resolution; error against the
Maxwell-stress reference (independent of every model's quadrature); cost: the
time per pair and evaluation (many magnets, all pairs), the table or element
set-up recorded beside it. Tolerance 0.5 %, the magnet models' acceptance.
"""
from __future__ import annotations

import time

import numpy as np

from .accuracy import AccuracyStudy, Knob

_MODELS = {}
STEPS = 3000  # budget per relaxation: a solver that needs more is charted as not converged


def _compact(lc, springs="regular"):
    from ..scenes.lattice import compact_model
    if (lc, springs) not in _MODELS:
        _MODELS[(lc, springs)] = compact_model(lc, springs)
    return _MODELS[(lc, springs)]


def compact_rotation(s):
    """Inner-magnet rotation (deg) of the compact 3 x 3 lattice at s['B_mT'] (90 deg)."""
    from .. import analysis
    from ..calculators import ExternalField, MagnetoMechanical, Springs, UniformField
    from ..solvers import relax
    t0 = time.perf_counter()
    model = _compact(float(s["lc_mm"]), s.get("springs", "regular"))
    build = time.perf_counter() - t0
    t0 = time.perf_counter()
    atoms = model.to_atoms()
    atoms.calc = MagnetoMechanical(model, terms=[Springs()], field=ExternalField(UniformField.polar(s["B_mT"], 90.0)))
    r = relax(atoms, s["solver"], fmax=float(s["fmax_N"]), steps=STEPS)
    solve = time.perf_counter() - t0
    rot = np.sort(np.abs(analysis.body_rotations(atoms)))
    return float(rot[:4].mean()), {"atoms": model.n_atoms, "converged": bool(r.converged), "status": r.status,
                                   "steps": int(r.steps), "wall_s": solve, "build_s": build}


def compact_continuum(quick):
    """The lattice-compact study's reference: the continuum (finite-element) limit of the same elastic
    problem (:mod:`magase.continuum`), or, without scikit-fem, the finest lattice mesh (said so)."""
    from .. import continuum
    if not continuum.available():
        return None
    from ..continuum.compare import FULL, QUICK, continuum_limit
    cfg = QUICK if quick else FULL
    fe = continuum_limit(cfg["fe_lc"], cfg["fe_refine"])
    return fe["value"], "continuum: " + fe["how"]


STUDIES = {
    "lattice-compact": AccuracyStudy(
        scene="lattice-compact", key="inner-magnet rotation at 80 mT", unit="deg",
        knobs=[Knob("lc_mm", [0.75, 0.5, 0.35, 0.25, 0.18, 0.13], quick=[1.0, 0.75, 0.5], unit="mm",
                    refinement=True),
               Knob("springs", ["regular", "area"]),
               Knob("solver", ["lbfgs", "newton", "exact"], quick=["newton", "exact"]),
               Knob("fmax_N", [1e-3, 1e-4, 1e-5, 1e-6, 1e-8], quick=[1e-3, 1e-5], unit="N")],
        default={"lc_mm": 0.25, "springs": "regular", "solver": "exact", "fmax_N": 1e-6, "B_mT": 80.0},
        measure=compact_rotation, tolerance=0.004, reference=lambda quick: compact_continuum(quick),
        tolerance_why="0.1 deg of 25 deg, the paper's resolution (it reports 25.2 deg)",
        paper_model={"lc_mm": 0.25, "springs": "regular", "note": "the paper's mesh size and bond rule"},
        quick_default={"lc_mm": 0.75}),
}


# ---------------------------------------------------------------- S1: the Fig. 3 barrier gap
def beam_barrier_gap(s):
    """S1 (``beam-unfold``): gap (mm) of the energy maximum when the 100 MPa fold is opened with the
    bodies on x only (paper: 7.6 mm), from a scan of gaps 0 ... 12 mm in steps s['gap_step_mm']."""
    import tempfile
    import warnings
    from pathlib import Path
    from ..errors import MagaseWarning
    from ..scenes import beam
    cpu, t0 = time.process_time(), time.perf_counter()
    with tempfile.TemporaryDirectory() as d, warnings.catch_warnings():
        warnings.simplefilter("ignore", MagaseWarning)  # a study tries the failing variants on purpose
        r = beam.unfold(Path(d), False, s["solver"], "numba", 100.0, 10.0, 12.0, float(s["gap_step_mm"]),
                        float(s["lc_beam_mm"]), 1e-4, 1.0, 1000, magnets=s["magnets"])
    # the cost charted is the CPU time: on this shared machine the wall time of one scan varied 5x with the load
    return float(r["energy_max_gap_mm"]), {"atoms": r["parameters"]["atoms"], "failures": len(r["failures"]),
                                           "wall_s": time.process_time() - cpu, "elapsed_s": time.perf_counter() - t0}


# ---------------------------------------------------------------- A1: the force at 1.1 d
A1_SHAPE = {"d_mm": 10.0, "h_mm": 10.0, "M_A_per_m": 1e6, "L_over_d": 1.1}


def _a1_term(spec):
    """(pair term, model, options) of a variant 'model' or 'model:resolution' (tabulated:nodes,
    distributed:mesh_mm/layers, charges:n_phi/n_z, exact:n_phi/n_z)."""
    from ..magnets import Cylinder, pair_term
    shape = Cylinder(A1_SHAPE["d_mm"], A1_SHAPE["h_mm"])
    m = A1_SHAPE["M_A_per_m"] * 1e-9 * shape.volume
    mod, _, res = spec.partition(":")
    opts = {}
    if mod == "tabulated" and res:
        opts = {"table": {"nodes": int(res), "components": (0, 1)}}
    elif mod == "tabulated":
        opts = {"table": {"components": (0, 1)}}
    elif mod == "distributed" and res:
        size, layers = res.split("/")
        opts = {"mesh_size": float(size), "layers": int(layers)}
    elif mod in ("charges", "exact") and res:
        n_phi, n_z = (int(x) for x in res.split("/"))
        opts = {f"{'charge' if mod == 'charges' else 'exact'}_nodes": {"n_phi": n_phi, "n_z": n_z, "n_r": n_z}}
    mom = np.array([m, 0.0, 0.0])
    return shape, mom, mod, opts, pair_term(shape, shape, mom, mom, mod, **opts)


def pair_force(s):
    """A1: force (N) between two d = h = 10 mm cylinders, M = 1e6 A/m across their axes, head to tail at
    1.1 d, by the model s['model']; wall time: per pair and evaluation (cost_per_pair, many magnets)."""
    from ..magnets import evaluate
    from ..magnets.pair import cost_per_pair
    t0 = time.perf_counter()
    shape, mom, mod, opts, term = _a1_term(s["model"])
    setup = time.perf_counter() - t0
    L = A1_SHAPE["L_over_d"] * A1_SHAPE["d_mm"]
    f = evaluate(term, [[0, 0], [L, 0]], [mom, mom])[1][1, 0]
    cost = cost_per_pair(shape, mod, budget=0.2, **opts)
    return float(f), {"wall_s": cost, "setup_s": setup}


def pair_reference(quick):
    from ..magnets import Cylinder
    from ..magnets.reference import mst_force
    shape = Cylinder(A1_SHAPE["d_mm"], A1_SHAPE["h_mm"])
    f = mst_force(shape, np.array([A1_SHAPE["M_A_per_m"] * 1e-9, 0.0, 0.0]), A1_SHAPE["L_over_d"] * A1_SHAPE["d_mm"])
    return float(f), "Maxwell stress of magpylib's total field on the mid-plane (magase.magnets.reference)"


STUDIES["beam-unfold"] = AccuracyStudy(
    scene="beam-unfold", key="gap of the energy maximum (Fig. 3, 100 MPa)", unit="mm",
    knobs=[Knob("lc_beam_mm", [0.8, 0.6, 0.4, 0.3, 0.25, 0.2], quick=[0.8, 0.6, 0.5], unit="mm", refinement=True),
           Knob("gap_step_mm", [1.0, 0.5], quick=[1.0], unit="mm"),
           Knob("solver", ["newton", "exact"], quick=["exact"]),
           Knob("magnets", ["point", "tabulated"], quick=["point"])],
    default={"lc_beam_mm": 0.4, "gap_step_mm": 0.5, "solver": "exact", "magnets": "point"},
    measure=beam_barrier_gap, tolerance=0.013,
    tolerance_why="0.1 mm of 7.6 mm, the paper's resolution (it reports 0.76 cm)",
    paper_model={"lc_beam_mm": 0.2, "magnets": "point", "note": "the published mesh (0.2 mm on the beam), point dipoles"},
    quick_default={"lc_beam_mm": 0.6}, cost="CPU time of the scan (s): mesh, fold, 25 gaps")

STUDIES["magnet-pair-accuracy"] = AccuracyStudy(
    scene="magnet-pair-accuracy", key="force at L = 1.1 d, head to tail", unit="N",
    knobs=[Knob("model", ["point", "tabulated:8", "tabulated:16", "tabulated:24", "tabulated",
                          "distributed:5/1", "distributed:2.5/2", "distributed:2/5", "charges:24/3", "charges",
                          "exact:48/6", "exact"],
                quick=["point", "tabulated:8", "tabulated:16", "distributed:5/1", "charges:24/3"])],
    default={"model": "tabulated"}, measure=pair_force, tolerance=0.005,
    tolerance_why="0.5 %, the acceptance of the magnet models (docs/results.md A1)",
    paper_model={"model": "point", "note": "the paper's point dipoles"},
    quick_default={"model": "tabulated:16"}, reference=pair_reference,
    cost="time per pair and evaluation (s), many magnets (the table's set-up recorded beside it)")


# ---------------------------------------------------------------- S3: the buckling current
def cell_buckling_current(s):
    """S3: current (A) at which the builder's cell (lc s['lc_mm'], halved rims) buckles, from the
    lowest eigenvalue extrapolated to zero over a sweep in steps of s['current_step_A']."""
    from ..scenes import cell
    from .cell_jump import up_until_jump
    cpu, t0 = time.process_time(), time.perf_counter()
    model = cell.cell_model("builder", float(s["lc_mm"]), "halved")
    r = up_until_jump(model, float(s["current_step_A"]))
    if r["eigen"] is None:
        raise RuntimeError(f"cell-buckling study: no jump up to {r['bracket'][0]} A at lc {s['lc_mm']} mm")
    return float(r["eigen"]), {"atoms": model.n_atoms, "bracket_A": list(r["bracket"]),
                               "lambda0_N_per_mm": r["lambda0"], "wall_s": time.process_time() - cpu,
                               "elapsed_s": time.perf_counter() - t0}


STUDIES["cell-buckling"] = AccuracyStudy(
    scene="cell-buckling", key="buckling current (eigenvalue extrapolated to zero)", unit="A",
    knobs=[Knob("lc_mm", [0.7, 0.5, 0.35, 0.25, 0.177, 0.125], quick=[0.7, 0.6, 0.5], unit="mm", refinement=True),
           Knob("current_step_A", [0.2, 0.1, 0.05], quick=[0.2, 0.1], unit="A")],
    default={"lc_mm": 0.25, "current_step_A": 0.1}, measure=cell_buckling_current, tolerance=0.04,
    tolerance_why="0.1 A of 2.5 A, the paper's current step",
    paper_model={"lc_mm": 0.25, "hole_rims": "published", "note": "the published mesh; its data file's rim rule "
                 "(inner holes' rims at full stiffness) is not a knob here"},
    quick_default={"lc_mm": 0.6, "current_step_A": 0.2}, cost="CPU time of the up-sweep (s)")
