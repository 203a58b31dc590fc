"""The paper's validation scenes as runnable objects (SCENES.md): ``SCENES[name].run(out_dir, ...)``.

Each :class:`Scene` has ``.name``, ``.description``, ``.params`` (its
:class:`~.options.Option` declarations: type, unit, default, quick default,
range; the one source of ``magase run SCENE --help``, of the checks and of the
``options`` record in results.json), ``.options`` (the defaults) and ``.run(out_dir, quick=False, solver=None, backend="numba", **options)``,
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
beam-fold-release        S1 the authors' fold-release procedure (100 MPa): gap left, outcome
beam-unfold              S1 Fig. 3: energy by term against the gap, 100 MPa
beam-critical-modulus    S1 critical modulus by bisection (constrained folding test)
lattice-actuation        S2 four lattices at 80 mT; compact 3 x 3 rotation vs field
lattice-compression      S2 Fig. 5: actuate, lock, compress: modulus, buckling strain
cell-buckling            S3 cellular solid under a coil: current up and down, buckling / unbuckling
=======================  ==========================================================
"""
from __future__ import annotations

import numpy as np

from . import beam, beam_fold, cell, chain, chain_cutoff, compression, lattice, magnets
from .common import Scene
from .model_choice import default_value as _chosen, model_option as _model
from .options import Option


def _md():
    """The damped-MD options (paper values), used only with --solver md."""
    return (Option("md_timestep", "float", 1e-4, "ms", "MD time step", lo=0.0, lo_open=True, solver="md"),
            Option("md_damping", "float", 1.0, "ms", "MD damping time (friction = 1 / damping)", lo=0.0,
                   lo_open=True, solver="md"),
            Option("md_steps", "int", 20000, "", "MD steps per increment", lo=1, solver="md"))


def _positive(name, default, unit, help, **kw):
    return Option(name, "float", default, unit, help, lo=0.0, lo_open=True, **kw)


def _lc_beam(quick, default=0.2):
    return _positive("lc_beam_mm", default, "mm", "mesh size on the beam (cases: 1.5 mm)", quick=quick)


def _gaps_inside(v):
    g = np.arange(0.0, v["gap_max_mm"] + 1e-9, v["gap_step_mm"])
    return ((g > 0.5) & (g < v["gap_max_mm"] - 0.5)).sum() >= 3


SCENES: dict[str, Scene] = {s.name: s for s in (
    Scene("beam-stability", "S1 beam with two magnets: folding tests (indent under a wall, release, relax) "
          "from straight and from folded at 1, 10, 100, 1000 MPa; the 100 MPa fold opened by 2 mm",
          beam.stability, (
              Option("moduli", "floats", beam.MODULI, "MPa", "beam moduli to test", lo=0.0, lo_open=True),
              _positive("thickness", 10.0, "mm", "depth of beam and cases"),
              Option("gap_open_mm", "float", 2.0, "mm", "gap by which the fold is opened before release",
                     lo=0.0, lo_open=True, hi=18.0),
              Option("increments", "int", 32, "", "indenter increments (0 to 31.5 mm)", lo=1, quick=8),
              Option("open_threshold", "bool", True, "", "bisect the smallest opening gap that straightens "
                     "the 100 MPa fold", quick=False),
              _lc_beam(0.8), *_md())),
    Scene("beam-fold-release", "S1 the authors' fold-release procedure (100 MPa): indent under the deck's "
          "wall, move the magnets together (translated, not turned), release: the gap it leaves, the outcome",
          beam_fold.fold_release, (
              _positive("E", 100.0, "MPa", "beam modulus"),
              _positive("thickness", 10.0, "mm", "depth of beam and cases"),
              Option("moves_mm", "floats", (5.55, 5.6), "mm", "how far each magnet group is moved towards the "
                     "other (deck: 5.6; its comment: 5.55 for 100 MPa)", lo=0.0, lo_open=True),
              _positive("move_step_mm", 0.5, "mm", "largest move between two relaxations"),
              Option("increments", "int", 32, "", "indenter increments (-7 to 24.5 mm)", lo=1, quick=8),
              _lc_beam(0.8), *_md())),
    Scene("beam-unfold", "S1 Fig. 3: constrained unfolding at 100 MPa (bodies on x only), energy by term "
          "against the gap, the local energy maximum",
          beam.unfold, (
              _positive("E", 100.0, "MPa", "beam modulus"),
              _positive("thickness", 10.0, "mm", "depth of beam and cases"),
              _positive("gap_max_mm", 20.0, "mm", "largest gap between the cases"),
              _positive("gap_step_mm", _chosen("beam-unfold", "gap_step_mm", 0.25), "mm", "gap increment",
                        quick=0.5),
              _lc_beam(0.4, _chosen("beam-unfold", "lc_beam_mm", 0.2)), *_md(),
              magnets.model_option(_chosen("beam-unfold", "magnets", "point")), _model()),
          checks=((_gaps_inside, "gap_max_mm / gap_step_mm: need at least 3 gaps between 0.5 mm and "
                   "gap_max_mm - 0.5 mm to locate the energy maximum"),)),
    Scene("beam-critical-modulus", "S1 critical modulus: bisection with the constrained folding test "
          "(folded at contact, bodies on x only: does it open?)",
          beam.critical_modulus, (
              _positive("thickness", 10.0, "mm", "depth of beam and cases"),
              _positive("lo_MPa", 100.0, "MPa", "lower end of the bisection bracket"),
              _positive("hi_MPa", 1124.0, "MPa", "upper end of the bisection bracket"),
              _positive("tol_MPa", 1.0, "MPa", "bisection tolerance"),
              Option("contact", "str", "faces", "", "case contact: 'faces' (face to face) or 'nodes' "
                     "(the paper's boundary-node disks)", choices=("faces", "nodes")),
              _positive("open_mm", 1.0, "mm", "centre-distance increase that counts as opening"),
              _lc_beam(0.4), *_md(), magnets.model_option(_chosen("beam-critical-modulus", "magnets", "point")),
              _model()),
          checks=((lambda v: v["lo_MPa"] < v["hi_MPa"], "lo_MPa must be below hi_MPa"),)),
    Scene("lattice-actuation", "S2 four lattices under 80 mT at their published angles (initial and final "
          "PNGs); compact 3x3 magnet rotation at 0-100 mT",
          lattice.actuation, (
              Option("lattices", "strs", tuple(lattice.LATTICES), "", "lattices to actuate",
                     choices=tuple(lattice.LATTICES)),
              Option("source", "str", "builder", "", "the four lattices: 'builder' (gmsh, published magnet "
                     "patterns) or 'published' (the authors' LAMMPS data files)", choices=("builder", "published")),
              Option("B_max_mT", "float", 80.0, "mT", "largest field of the ramp", lo=0.0, lo_open=True),
              Option("increments", "int", 4, "", "field increments of the ramp", lo=1, quick=2),
              Option("compact_fields", "floats", (0, 20, 40, 60, 80, 100), "mT",
                     "fields of the compact 3x3 ramp", lo=0.0),
              Option("compact_source", "str", "builder", "", "compact lattice: 'builder' (gmsh) or "
                     "'published' (the authors' LAMMPS input)", choices=("builder", "published")),
              Option("check_dipoles", "bool", False, "", "rerun the compact ramp with dipole-dipole forces"),
              _positive("mesh_mm", 0.25, "mm", "mesh size of the four lattices", quick=0.75),
              _positive("compact_mesh_mm", _chosen("lattice-actuation", "compact_mesh_mm", 0.25), "mm",
                        "mesh size of the compact lattice", quick=0.5),
              Option("compact_springs", "str", _chosen("lattice-actuation", "compact_springs", "regular"), "",
                     "compact lattice's spring rule: 'regular' (the paper's) or 'area' (area-weighted)",
                     choices=("regular", "area")),
              *_md(), _model())),
    Scene("lattice-compression", "S2 Fig. 5: compact 3x3 actuated at 0-100 mT, shape locked (2.4 GPa), "
          "compressed between walls: stress-strain, effective modulus, buckling strain by eigenvalue",
          compression.lattice_compression, (
              Option("fields", "floats", (0, 20, 40, 60, 80, 100), "mT", "actuation fields, one curve each",
                     lo=0.0, quick=(0, 80)),
              Option("source", "str", "builder", "", "'builder' (actuate the gmsh lattice, then lock) or "
                     "'published-curved' (the authors' curved lattices, compression-curved/*.lam)",
                     choices=("builder", "published-curved")),
              Option("walls", "strs", ("flat",), "", "wall models, one set of curves each: 'flat' (frictionless "
                     "harmonic), 'soft' (the deck's soft potential against a line), 'glued' (flat, the nodes "
                     "touching at the start held in x)", choices=("flat", "soft", "glued")),
              _positive("wall_stiffness", compression.FLAT_K, "N/mm", "flat wall: k of U = k s^2"),
              _positive("travel_mm", 7.5, "mm", "top-wall travel from first touch (deck: 8 mm, 0.5 of them "
                        "before touching)", quick=3.0),
              Option("increments", "int", 15, "", "displacement increments after the six first ones of 0.2 % "
                     "strain each", lo=1, quick=10),
              Option("modulus_strain", "floats", (0.0, 0.005), "", "strain range of the modulus fit (lo,hi)",
                     lo=0.0),
              Option("cross_check_buckling", "bool", True, "", "perturbed relaxations along the mode just "
                     "before and past the buckling load", quick=False),
              _positive("mesh_mm", 0.25, "mm", "mesh size of the compact lattice", quick=0.75),
              Option("md_timestep", "float", 0.0, "ms", "MD time step (0: the deck's 1e-7 s = 1e-4 ms where the "
                     "lattice is stable at it, else 0.9 x its stable limit, 2/omega_max from the stiffest springs "
                     "and lightest nodes: 7.0e-5 ms on the published 0.25 mm mesh)", lo=0.0, solver="md"),
              Option("md_damping", "float", 0.1, "ms", "MD damping time (friction = 1 / damping; about critical "
                     "for the locked lattice's slowest mode: the paper's 1 ms settles it ten times slower)",
                     lo=0.0, lo_open=True, solver="md"),
              Option("md_steps", "int", 2000, "", "MD steps per increment with the wall moving", lo=1,
                     solver="md"),
              Option("md_settle_steps", "int", 100000, "", "budget of further MD steps per increment with the "
                     "wall held, run until the equilibrium check passes (0: none)", lo=0, solver="md"),
              Option("self_contact", "float", 0.0, "N/mm", "contact stiffness between the lattice's own "
                     "boundary nodes (0: none, as the deck)", lo=0.0),
              Option("after_inversion", "str", "stop", "", "'stop': a curve ends at the first increment whose "
                     "triangles turned inside out (the lattice passing through itself); 'continue': run the "
                     "travel, those rows recorded as failures", choices=("stop", "continue")))),
    *magnets.SCENES,
    Scene("chain-tensile", "S4 phase-transforming chain: pre-stretch, settle, pull to 40 % strain and back "
          "for each Q; phases per cell, snaps, stress-strain and phase map",
          chain.tensile, (
              Option("Q", "floats", chain.QS, "", "orientation parameters Q to run", choices=None,
                     lo=-1.0, hi=1.0),
              Option("arrangement", "str", "published", "", "magnet arrangement: 'published' (the authors') "
                     "or 'builder' (phase_chain's Q_ARRANGEMENTS)", choices=("published", "builder")),
              Option("cells", "int", 10, "", "unit cells", lo=1, quick=3),
              _positive("lc_mm", 0.2, "mm", "mesh size (published 0.2)", quick=0.5),
              Option("coarse_lc_mm", "float", 0.5, "mm", "where lc_mm is finer, settle on this coarser mesh "
                     "first and carry the state over (0: settle directly; at the published 0.2 mm a direct "
                     "settle does not converge in its 500 Newton steps)", lo=0.0),
              _positive("step_mm", 1.0, "mm", "pin displacement increment", quick=1.0),
              _positive("strain_max", 0.4, "", "largest strain (end magnets, as the deck)"),
              Option("cutoff_mm", "float", _chosen("chain-tensile", "cutoff_mm", 0.0), "mm",
                     "dipole cutoff (0: all pairs; the decks use 24)", lo=0.0),
              Option("taper_mm", "float", 0.0, "mm", "width of the smooth dipole cutoff's taper below the "
                     "cutoff (0: a hard cutoff)", lo=0.0),
              _positive("bracket_tol_mm", 0.05, "mm", "how finely snaps and bifurcations are bracketed",
                        quick=0.1),
              Option("md_timestep", "float", 0.0, "ms", "MD time step (0: the deck's, 0.01 ms for Q = 1, "
                     "0.1 ms for the others)", lo=0.0, solver="md"),
              _positive("md_damping", 100.0, "ms", "MD damping time (the decks' Langevin 0.1 s)", solver="md"),
              Option("md_rate_mm_s", "float", 0.0, "mm/s", "pin speed (0: the deck's, 1 mm/s for Q = 1, "
                     "0.1 for the others)", lo=0.0, solver="md"),
              Option("md_hold_ms", "float", 20000.0, "ms", "hold at the top before unloading (the decks' 20 s)",
                     lo=0.0, solver="md"),
              Option("md_compare", "bool", True, "", "also run the quasi-static pull and compare the curves "
                     "away from snaps", solver="md"),
              Option("md_density_scale", "float", 1e4, "", "density factor for MD (the decks' rho_factor 1e4)",
                     lo=0.0, lo_open=True, solver="md"),
              magnets.model_option(_chosen("chain-tensile", "magnets", "point")), _model(),
              Option("solid_pins", "str", "auto", "", "keep the elastomer out of the pins: 'yes'; 'no' as the "
                     "decks (only a pin's skin exists, so nothing keeps the elastomer out of its disk); "
                     "'auto': yes quasi-static, no with --solver md (the fused MD has no kernel for it)",
                     choices=("auto", "yes", "no")),
              Option("area_guard", "str", "auto", "", "a barrier on elastic triangles squeezed below half "
                     "their rest area (the elastomer's resistance to collapse, which springs lack; zero "
                     "above it): 'yes' (quasi-static or --solver md); 'no' as the decks; 'auto': yes "
                     "quasi-static on numba, no with --solver md (the decks' model in their dynamics) or "
                     "--backend lammps", choices=("auto", "yes", "no")),
              Option("contact", "str", "disks", "", "contact between the elastomer's boundaries: 'disks' as the "
                     "decks (each boundary node a disk its edge wide); 'segments': each boundary node against "
                     "the other surface's edges (the same stand-off without the disks' washboard; quasi-static "
                     "on numba only)", choices=("disks", "segments"))),
          checks=((lambda v: all(q in chain.QS for q in v["Q"]),
                   "option Q: expected values among 1, 0.5, 0, -0.5, -1 (the published arrangements)"),
                  (lambda v: v["taper_mm"] == 0 or 0 < v["taper_mm"] < v["cutoff_mm"],
                   "option taper_mm: a taper needs a cutoff_mm larger than it"),
                  (lambda v: v["taper_mm"] == 0 or v["magnets"] == "point",
                   "option taper_mm: the smooth cutoff is for point dipoles; add -o magnets=point (the default "
                   "magnets is the chosen finite model) or -o model=paper"))),
    Scene("chain-cutoff", "S4 cutoff study (Fig. 10): the Q = 1 tensile curve with dipole cutoffs against all "
          "pairs; largest stress difference and wall time per cutoff",
          chain_cutoff.study, (
              Option("cutoffs_mm", "floats", (20.0, 24.0, 40.0), "mm", "dipole cutoffs (all pairs always runs)",
                     lo=0.0, lo_open=True),
              Option("taper_mm", "float", 0.0, "mm", "smooth cutoff: taper width below each cutoff (0: the "
                     "published hard cutoff)", lo=0.0),
              Option("Q", "float", 1.0, "", "orientation parameter", lo=-1.0, hi=1.0),
              Option("arrangement", "str", "published", "", "magnet arrangement", choices=("published", "builder")),
              Option("cells", "int", 10, "", "unit cells", lo=1, quick=3),
              _positive("lc_mm", 0.2, "mm", "mesh size (published 0.2)", quick=0.5),
              _positive("step_mm", 1.0, "mm", "pin displacement increment", quick=1.0),
              _positive("strain_max", 0.4, "", "largest strain (end magnets, as the deck)"),
              _positive("bracket_tol_mm", 0.05, "mm", "how finely bifurcations are bracketed", quick=0.1),
              *_md()),
          checks=((lambda v: v["Q"] in chain.QS, "option Q: expected one of 1, 0.5, 0, -0.5, -1"),
                  (lambda v: v["taper_mm"] < min(v["cutoffs_mm"]), "option taper_mm: must be below every cutoff"))),
    Scene("cell-buckling", "S3 cellular solid under a coil: current raised in steps until it buckles, then "
          "lowered until it unbuckles; jumps bracketed, hysteresis of the holes' ellipticity, snapshots",
          cell.buckling, (
              Option("source", "str", "builder", "", "model: 'builder' (gmsh) or 'published' (the authors' "
                     "data file)", choices=("builder", "published")),
              _positive("lc_mm", _chosen("cell-buckling", "lc_mm", 0.25), "mm", "builder mesh size", quick=0.5),
              Option("hole_rims", "str", "halved", "", "builder: 'halved' (every boundary bond at half "
                     "stiffness) or 'published' (inner holes' rims at full stiffness, as the authors' file)",
                     choices=("halved", "published")),
              _positive("current_max_A", 3.0, "A", "top current of the sweep"),
              _positive("current_step_A", _chosen("cell-buckling", "current_step_A", 0.1), "A", "current increment"),
              _positive("bracket_A", 0.01, "A", "width to which each jump is bisected"),
              Option("source_z_mm", "float", cell.SOURCE_Z_MM, "mm", "coil (point dipole) height; below "
                     "the plane is < 0"),
              _positive("moment_per_A", cell.MOMENT_PER_A, "A m^2/A", "coil moment per ampere (along +z)"),
              _positive("contact_N_per_mm", cell.CONTACT_N_PER_MM, "N/mm", "contact stiffness between "
                        "elastomer boundary nodes"),
              Option("held", "str", "centre", "", "magnet held fixed: 'centre', 'none' or a body name"),
              Option("stack", "int", 1, "", "sub-magnets through the 15 mm thickness, each at its own height "
                     "in the coil's field (1: the paper's planar model; the magnets: 5)", lo=1),
              Option("stack_base", "str", "mid", "", "where the model's plane cuts the stacks: 'mid' (their "
                     "mid-height) or 'bottom' (their lower face, towards the coil)", choices=("mid", "bottom")),
              Option("magnet_dipoles", "bool", False, "", "magnet-magnet interaction between the nine magnets "
                     "(the paper leaves it out)"),
              magnets.model_option(_chosen("cell-buckling", "magnets", "point")), _model(),
              Option("md_timestep", "float", 1e-3, "ms", "MD time step (the deck's 1 ms at 1e6 x density)",
                     lo=0.0, lo_open=True, solver="md"),
              Option("md_damping", "float", 1.0, "ms", "MD damping time (the deck's Langevin 1 s at 1e6 x "
                     "density)", lo=0.0, lo_open=True, solver="md"),
              Option("md_steps", "int", 20000, "", "MD steps per increment (the deck: 1e6 steps per 0.01 A; "
                     "the soft mode's relaxation time near buckling is far longer than 20 ms)", lo=1,
                     solver="md")),
          checks=((lambda v: v["current_step_A"] < v["current_max_A"],
                   "current_step_A must be below current_max_A"),
                  (lambda v: v["bracket_A"] < v["current_step_A"], "bracket_A must be below current_step_A"),
                  (lambda v: v["magnets"] == "point" or v["stack"] == 1,
                   "magnets (a finite model) and stack > 1 both model the magnets' thickness; use one (with "
                   "stack > 1 add -o magnets=point: the default magnets is the chosen finite model)"))),
)}

__all__ = ["SCENES", "Scene", "Option"]
