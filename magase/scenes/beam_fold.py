"""S1 ``beam-fold-release``: how the authors made their folded 100 MPa beam (issue 10, item 6a).

The published deck ``beam-with-2-dipoles/stability-test/100MPa/folded/in.beam-fold-release``
runs three stages of damped MD (time step 1e-7 s):

1. indent (1e6 steps): the indenter (R 7 mm, ``fix indent`` 1e8 = 100 N/mm) rises
   from y = -7 to 24.5 mm under the middle, while ``fix wall/harmonic yhi 1 1e8 0 0.2``
   acts on every rigid atom: U = k (c - s)^2 within c = 2 mm of the line y = 10 mm,
   k = 100 N/mm, i.e. the cases are kept below y = 8 mm (the straight-beam deck's wall,
   SCENES.md, keeps them below 2 mm);
2. move (1e6 steps): indenter, wall and the rigid-body fix removed, ``fix move linear``
   translates the left magnet group (case and magnet, x < 0 at the start) by +5.6 mm and
   the right one by -5.6 mm along x, neither turning, while the beam follows (a comment
   says "5.55 for 100 MPa");
3. relax (2e6 steps): everything free (rigid again), Langevin damping 1e-5 s.

Here each stage is quasi-static. (1) the indentation in ``increments`` steps, each
relaxed, without the release; (2) the bodies held (translated, not turned) and moved
towards each other in steps of at most ``move_step_mm``, the beam relaxed after each,
case contact on (the deck's granular pair stays on); (3) the bodies released, the whole
relaxed. Per move: the gap it leaves (smallest distance between the cases' atoms), the
cases' angles, and the released state (:func:`magase.scenes.beam.classify`). The
magnets are both +x as the deck sets them (the data file's +x / -x is overridden there).

The other route to a fold, the side-by-side hairpin opened by a gap (``beam-stability``
(d) and its threshold bisection), is kept beside this one in docs/results.md.
"""
from __future__ import annotations

import numpy as np

from ..analysis import body_gap, energies_by_term
from ..calculators import CylindricalIndenter, HarmonicWall
from ..protocols import Indentation
from .._progress import bars, note
from . import shapes
from .beam import PAPER, beam_model, beam_terms, classify
from .common import describe_terms, frame, md_settings, save_frames, side_by_side
from .solve import make_calc, relax

DECK = {"indenter_R_mm": 7.0, "indenter_from_mm": -7.0, "indenter_to_mm": 24.5, "k_N_per_mm": 100.0,
        "wall_line_mm": 10.0, "wall_range_mm": 2.0, "move_mm": 5.6, "move_comment_mm": 5.55}


def deck_terms(model, magnets="point"):
    """The beam's terms (springs, point dipoles cutoff 120 mm, case contact) plus the deck's indenter and
    its wall on every rigid atom."""
    rigid = np.flatnonzero(np.asarray(model.body) >= 0)
    return beam_terms(model, magnets=magnets) + [
        CylindricalIndenter((0.0, DECK["indenter_from_mm"]), DECK["indenter_R_mm"], DECK["k_N_per_mm"],
                            name="indenter"),
        HarmonicWall((0.0, DECK["wall_line_mm"]), (0.0, -1.0), DECK["k_N_per_mm"], cutoff=DECK["wall_range_mm"],
                     atoms=rigid, name="wall")]


def indent(model, backend, solver, increments, md, out):
    """Stage 1: positions (N, 3) after the indenter reached 24.5 mm under the deck's wall (not released)."""
    a = model.to_atoms()
    a.calc = make_calc(model, deck_terms(model), backend)
    heights = np.linspace(0.0, DECK["indenter_to_mm"] - DECK["indenter_from_mm"], increments + 1)
    res = Indentation(a, "indenter", heights, direction=(0.0, 1.0), release_increments=0, solver=solver,
                      fmax=1e-6 if solver == "exact" else 1e-5, steps=3000, md=md, dynamic=solver == "md",
                      maxstep=0.5 if solver == "exact" else None).run(out, progress=bars(), plot=False)
    return a.positions.copy(), res


def cases_touch(atoms):
    """True when the case contact carries load (its energy > 0)."""
    return energies_by_term(atoms).get("contact", 0.0) > 0.0


def move_together(atoms, move_mm, step_mm, solver, md):
    """Stage 2: both bodies held, translated towards each other by ``move_mm`` each (mm), in steps of at
    most ``step_mm``, the beam relaxed after each. ``fix move`` would drive the cases into each other
    through their contact; here the move stops before the step that would (the cases touching already:
    no step). Returns (relaxations, mm moved each)."""
    fix = shapes.rigid_fix(atoms)
    c, _ = shapes.body_poses(atoms)
    sign = np.where(c[:, 0] < c[:, 0].mean(), 1.0, -1.0)  # the left group moves +x, the right one -x
    for k in range(2):
        fix.set_dof(k, "fixed")
    n = max(1, int(np.ceil(move_mm / step_mm)))
    runs, done = [], 0.0
    for _ in range(n):
        if cases_touch(atoms):
            break
        keep = atoms.positions.copy()  # a translation leaves the moments as they are
        for k in range(2):
            fix.move_body(atoms, k, np.array([sign[k] * move_mm / n, 0.0]), 0.0)
        if cases_touch(atoms):  # this step would push the cases into each other: undo it
            atoms.set_positions(keep, apply_constraint=False)
            break
        runs.append(relax(atoms, solver, fmax=1e-6 if solver == "exact" else 1e-5, steps=3000, md=md))
        done += move_mm / n
    return runs, done


def fold_release(out, quick, solver, backend, E, thickness, moves_mm, move_step_mm, increments, lc_beam_mm,
                 md_timestep, md_damping, md_steps):
    md = md_settings(md_timestep, md_damping, md_steps) if solver == "md" else None
    model = beam_model(E, thickness, quick, lc_beam_mm)
    note(f"meshed the beam: {model.n_atoms} atoms")
    indented, res = indent(model, backend, solver, increments, md, out / f"indentation-{solver}-{backend}")
    a0 = model.to_atoms()
    a0.set_positions(indented, apply_constraint=False)
    state0, info0 = classify(a0)
    note(f"indented to {DECK['indenter_to_mm']:g} mm under the deck's wall: {state0}, "
         f"gap {info0['gap_mm']:.2f} mm")
    rows, frames, titles, outcomes = [], [frame(a0)], ["indented (deck's wall)"], [state0]
    for move in moves_mm:
        a = model.to_atoms()
        a.calc = make_calc(model, beam_terms(model), backend)
        a.set_positions(indented, apply_constraint=False)
        runs, done = move_together(a, float(move), move_step_mm, solver, md)
        moved, moved_info = classify(a)
        frames.append(frame(a))
        r = relax(a, solver, fmax=1e-6 if solver == "exact" else 1e-5, steps=3000, md=md)  # bodies free again
        final, final_info = classify(a)
        frames.append(frame(a))
        titles += [f"moved {done:g} of {move:g} mm each, held", f"moved {done:g} mm, released"]
        outcomes += [f"gap {moved_info['gap_mm']:.2f} mm", final]
        rows.append({"move_mm": float(move), "moved_mm": done, "blocked_by_contact": bool(done < move - 1e-9),
                     "gap_left_mm": moved_info["gap_mm"],
                     "centre_distance_mm": moved_info["centre_distance_mm"],
                     "angles_deg": moved_info["angles_deg"],
                     "move_converged": all(x.converged for x in runs), "released": final,
                     "released_gap_mm": body_gap(a, 0, 1), "released_detail": final_info,
                     "release_converged": r.converged, "release_status": r.status})
        note(f"moved {done:g} of {move:g} mm each" + (" (the cases touch: the deck's fix move would push them "
             "into each other)" if done < move - 1e-9 else "") + f": gap {moved_info['gap_mm']:.2f} mm, angles "
             f"{', '.join(f'{t:.0f}' for t in moved_info['angles_deg'])} deg -> released: {final}")
    save_frames(out / "states.extxyz", frames)
    side_by_side(out / "fold_release.png", frames, titles, model,
                 suptitle=f"S1 beam, E = {E:g} MPa: the published fold-release procedure", outcomes=outcomes)
    return {"paper": {"100_gap2mm": PAPER["outcomes"]["100_gap2mm"]},
            "parameters": {"E_MPa": model.modulus(), "thickness_mm": model.describe()["thickness_mm"],
                           "atoms": model.n_atoms, "deck": DECK, "indenter_increments": increments,
                           "move_step_mm": move_step_mm, "terms": describe_terms(deck_terms(model))},
            "indented": {"state": state0, **info0, "failures": res.failures},
            "moves": rows,
            "summary": {f"move {r['move_mm']:g} mm": f"gap {r['gap_left_mm']:.2f} mm -> {r['released']}"
                        for r in rows}}
