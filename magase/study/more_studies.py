"""Accuracy studies of S4 (``chain-tensile``) and A2 (``distributed-dipoles``), added to STUDIES.

S4 (``chain-tensile``): the three-cell Q = 1 chain (published arrangement), settled
(exact Newton) and pulled at its upper pin by ``PULL_MM`` in two increments (each
started from the last state stretched affinely about the lower pin). Key number:
the nominal stress (kPa, pin force / (2 L t)) there, in the transformation
plateau (the quick chain's cells open between pin travel 1 and 5 mm:
docs/stability.md), the phases per cell recorded beside it. Knobs: mesh size
(refinement path), dipole cutoff (mm; 0 = all pairs), magnet model (point /
tabulated), force tolerance fmax. Cost: CPU time of build, settle and pull.
Tolerance 0.5 kPa of ~15 kPa (3 %), the spread of the paper's plateau (it reads
"around 15 kPa").

A2 (``distributed-dipoles``): the force between two d / h = 5 disks (d 10 mm,
M 1e6 A/m across their axes) head to tail at L = 1.1 d by the distributed-dipole
model. Knobs: cross-section element size (its mean element aspect ratio
sqrt(area) / (h / layers) recorded beside it), layers through the thickness,
mesh family. Error against the exact q-B force (fine quadrature; agrees with
the Maxwell-stress reference to 1e-6, docs/results.md A1), independent of the
distributed quadrature. Cost: time per pair and evaluation (many magnets,
:func:`magase.magnets.pair.cost_per_pair`). Tolerance 0.5 %, the magnet models'
acceptance.
"""
from __future__ import annotations

import time
import warnings

import numpy as np

from .accuracy import AccuracyStudy, Knob
from .definitions import STUDIES

PULL_MM = 4.0  # mm of pin travel from the settled chain: inside the plateau


# ---------------------------------------------------------------- S4
def chain_stress(s):
    """S4: nominal stress (kPa) of the settled 3-cell Q = 1 chain pulled by PULL_MM at its pin."""
    from ..errors import MagaseWarning
    from ..scenes import chain_phases as phases
    from ..scenes.chain import area_mm2, deck_L0
    from ..scenes.chain_setup import chain_atoms, chain_model, chain_terms, contact_stiffness, grip_upper, settle
    from ..solvers import relax
    cpu, t0 = time.process_time(), time.perf_counter()
    fmax = float(s["fmax_N"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MagaseWarning)  # a study tries the failing variants on purpose
        model = chain_model(1.0, "published", 3, float(s["lc_mm"]))
        cutoff = float(s["cutoff_mm"]) or None
        ch = chain_atoms(model, chain_terms(model, contact_stiffness(1.0), cutoff, None, s["magnets"]))
        r, _ = settle(ch, fmax=fmax)
        if not r.converged:
            raise RuntimeError(f"chain-tensile study: the settle ended {r.status} at lc {s['lc_mm']} mm")
        c, _ = ch.fix.poses(ch.atoms)
        ylo, yhi = float(c[ch.lower, 1]), float(c[ch.upper, 1])
        grip = grip_upper(ch)
        grip.take_reference(ch.atoms)
        steps = 0
        for u0, u in ((0.0, PULL_MM / 2), (PULL_MM / 2, PULL_MM)):
            p = ch.atoms.get_positions()
            p[:, 1] = ylo + (p[:, 1] - ylo) * (1.0 + (u - u0) / (yhi + u0 - ylo))
            grip.displacement = np.array([0.0, u])
            ch.atoms.set_positions(p, apply_constraint=False)
            r = relax(ch.atoms, "exact", fmax=fmax, steps=500)
            steps += r.steps
            if not r.converged:
                raise RuntimeError(f"chain-tensile study: the pull to {u} mm ended {r.status}: {r.message}")
    R = float(grip.get_reaction(ch.atoms)[1])
    cc, th = ch.magnet_centres()
    obs = phases.row_observables(ch, cc, th)
    return R / area_mm2(model) * 1e3, {"atoms": len(ch.atoms), "phases": obs["phases"], "newton_steps": steps,
                                      "strain_deck": ch.end_distance() / deck_L0(3) - 1.0,
                                      "wall_s": time.process_time() - cpu, "elapsed_s": time.perf_counter() - t0}


STUDIES["chain-tensile"] = AccuracyStudy(
    scene="chain-tensile", key=f"stress at {PULL_MM:g} mm pin travel (plateau), 3-cell Q = 1 chain", unit="kPa",
    knobs=[Knob("lc_mm", [0.8, 0.6, 0.5, 0.4, 0.3], quick=[0.8, 0.65, 0.5], unit="mm", refinement=True),
           Knob("cutoff_mm", [12.0, 24.0, 0.0], quick=[24.0, 0.0], unit="mm"),
           Knob("magnets", ["point", "tabulated"], quick=["point"]),
           Knob("fmax_N", [1e-3, 1e-4, 1e-5, 1e-6], quick=[1e-4, 1e-5], unit="N")],
    default={"lc_mm": 0.5, "cutoff_mm": 0.0, "magnets": "point", "fmax_N": 1e-5},
    measure=chain_stress, tolerance=0.033,
    tolerance_why="0.5 kPa of ~15 kPa, the resolution of the paper's plateau ('around 15 kPa')",
    paper_model={"lc_mm": 0.2, "cutoff_mm": 24.0, "magnets": "point",
                 "note": "the published mesh (0.2 mm), the decks' 24 mm cutoff, point dipoles"},
    quick_default={"lc_mm": 0.65}, cost="CPU time of build, settle and pull (s)")


# ---------------------------------------------------------------- A2
A2 = {"d_mm": 10.0, "d_over_h": 5.0, "L_over_d": 1.1, "M_A_per_m": 1e6}
FAMILIES = {"polar": ("polar", 6), "gmsh-frontal": ("gmsh", 6), "gmsh-meshadapt": ("gmsh", 1)}


def _a2_shape():
    from ..magnets import Cylinder
    shape = Cylinder(A2["d_mm"], A2["d_mm"] / A2["d_over_h"])
    mom = np.array([A2["M_A_per_m"] * 1e-9 * shape.volume, 0.0, 0.0])
    return shape, mom


def distributed_force(s):
    """A2: force (N) between the d / h = 5 disks at 1.1 d by the distributed model (s: size_mm, layers,
    family); wall time: per pair and evaluation."""
    from ..magnets import evaluate, pair_term
    from ..magnets.pair import cost_per_pair
    from ..magnets.shapes import distributed_dipoles
    shape, mom = _a2_shape()
    mesh, alg = FAMILIES[s["family"]]
    opts = {"mesh": mesh, "mesh_size": float(s["size_mm"]), "layers": int(s["layers"]), "mesh_algorithm": alg}
    t0 = time.perf_counter()
    term = pair_term(shape, shape, mom, mom, "distributed", **opts)
    setup = time.perf_counter() - t0
    L = A2["L_over_d"] * A2["d_mm"]
    f = evaluate(term, [[0, 0], [L, 0]], [mom, mom])[1][1, 0]
    _, _, aspect = distributed_dipoles(shape, mom / shape.volume, mesh, float(s["size_mm"]), int(s["layers"]), alg)
    n_el = int(np.diff(term._elements["distributed"][0])[0])
    return float(f), {"wall_s": cost_per_pair(shape, "distributed", budget=0.2, **opts), "setup_s": setup,
                      "aspect": float(aspect), "elements": n_el}


def distributed_reference(quick):
    from ..magnets import evaluate, pair_term
    shape, mom = _a2_shape()
    L = A2["L_over_d"] * A2["d_mm"]
    term = pair_term(shape, shape, mom, mom, "exact", exact_nodes={"n_phi": 192, "n_z": 16, "n_r": 16})
    return float(evaluate(term, [[0, 0], [L, 0]], [mom, mom])[1][1, 0]), \
        "exact q-B force (magpylib's field on a 192 x 16 x 16 charge quadrature), as the A2 scene"


STUDIES["distributed-dipoles"] = AccuracyStudy(
    scene="distributed-dipoles", key="force at 1.1 d, d / h = 5 disks head to tail", unit="N",
    knobs=[Knob("size_mm", [5.0, 2.5, 1.7, 1.25, 0.85, 0.63, 0.42], quick=[5.0, 2.5, 1.25], unit="mm"),
           Knob("layers", [1, 2, 4, 8], quick=[1, 2, 4]),
           Knob("family", ["polar", "gmsh-frontal", "gmsh-meshadapt"], quick=["polar", "gmsh-frontal"])],
    default={"size_mm": 1.25, "layers": 4, "family": "polar"}, measure=distributed_force, tolerance=0.005,
    tolerance_why="0.5 %, the acceptance of the magnet models (docs/results.md A1)",
    paper_model={"size_mm": 1.25, "layers": 1, "family": "gmsh-frontal",
                 "note": "the paper's distributed dipoles: one layer on the mid-plane, a gmsh mesh"},
    quick_default={"size_mm": 2.5, "layers": 2}, reference=distributed_reference,
    cost="time per pair and evaluation (s), many magnets (the element set-up recorded beside it)")
