"""S4: the phase-transforming chain pulled to 40 % strain and back (paper Sec. 3.4, Figs. 8-10).

``chain-tensile``, for each Q:

1. the chain (:mod:`.chain_setup`): the authors' magnet arrangement
   (``arrangement="published"``) or the builder's, magnets pre-stretched
   into their holes, settled with the lower pin held and the upper pin free
   along the chain (the deck's relax stage); the state and what it leaves
   (spring energy, rim strain) are reported;
2. the upper pin held by a grip and moved along the chain, displacement
   increments of ``step_mm`` up to 40 % strain and back to the settled
   length, every increment relaxed (exact Newton) with its stability checked;
   snaps (energy release at fixed displacement) and bifurcations are bracketed
   by :class:`~magase.protocols.branches.PathFollower` (the increments are
   refined to ``bracket_tol_mm`` there) and recorded with their energy drop;
3. observables as the deck: strain = d / L0 - 1 with d the distance along the
   chain between the lowest and highest magnet centres and L0 = 113.8 mm (the
   deck's 11.38 cm); the deck records only the pin force, and the stress is the
   paper's nominal stress, force / (chain width 2 L x thickness);
4. per increment and unit cell, the phase (:mod:`.chain_phases`).

Quasi-static: the deck's damped dynamics at 0.1-1 mm/s is replaced by
equilibria at each displacement. ``--solver md`` runs the deck's dynamics
(:mod:`.chain_md`: the pin at constant velocity, the lower pin's force) and,
with ``md_compare``, the quasi-static pull too, compared away from snaps.
The pins are solid (:mod:`.chain_pins`; ``solid_pins=False``: the decks' skin-only
pins, into which the elastomer is drawn at large strain). Every row records
where the chain passes through itself (inverted triangles, interpenetration)
with the cell (:func:`.chain_setup.locate`) and the strain.
"""
from __future__ import annotations

import math
from functools import partial

import numpy as np

from ..errors import ParameterError
from .._progress import bars, note
from ..parallel import map_tasks, star
from ..protocols import DisplacementLoading
from ..protocols.branches import _restore, _snapshot
from ..solvers.hessian import calculator_terms
from ..solvers.inversion import boundary_crossings, elastic_triangles, signed_areas
from . import chain_md
from . import chain_phases as phases
from .chain_setup import (DECK_L0_MM, chain_atoms, chain_model, chain_terms, contact_stiffness,
                          deepest_overlap, grip_upper, inverted, locate, prestress, settle)
from .chain_pins import pin_cores
from .common import describe_terms, frame, side_by_side, write_json

QS = (1.0, 0.5, 0.0, -0.5, -1.0)
PAPER = {"Q1_plateau_stress_kPa": 15.0, "experiment_Q1_plateau_stress_kPa": 12.5,
         "experiment_stress_at_strain_0.4_kPa": 90.0,
         "note": "paper: Q = 1 closed -> dual -> open with a plateau near 15 kPa (experiment about 12.5 kPa); "
                 "Q = 0.5 also transforms; at strain 0.4 the simulated stresses exceed the experiment's "
                 "(about 90 kPa)"}


def _qname(Q):
    return {1.0: "Q1", 0.5: "Q0.5", 0.0: "Q0", -0.5: "Q-0.5", -1.0: "Q-1"}[float(Q)]


def build(Q, arrangement, cells, lc, cutoff, taper, backend, prestretched=True, mass_scale=1.0, magnets="point",
          driven_pin=False, solid_pins=True, area_guard=False, contact="disks"):
    """driven_pin: the upper pin made heavy (:func:`.chain_md.heavy_pin`), for MD at a set velocity;
    area_guard: the barrier on collapsing triangles (:func:`.chain_setup.area_guard_term`);
    contact: "disks" (the decks') or "segments" (:func:`.chain_setup.chain_terms`)."""
    model = chain_model(Q, arrangement, cells, lc, prestretched)
    if mass_scale != 1.0:  # the decks' scaled density (rho_factor 1e4) for damped MD
        model.masses = model.masses * float(mass_scale)
    if driven_pin:
        chain_md.heavy_pin(model, model.info["pins"][1])
    terms = chain_terms(model, contact_stiffness(Q), cutoff, taper, magnets, solid_pins, area_guard, contact)
    return chain_atoms(model, terms, backend)


def area_mm2(model):
    """Nominal cross-section (mm^2): the chain's width 2 L times its thickness."""
    return 2.0 * float(model.info["L_mm"]) * float(model.info["thickness_mm"])


def deck_L0(cells):
    """The deck's L0 (113.8 mm, 10 cells: 19 square sides between the end magnets) scaled to ``cells``."""
    return DECK_L0_MM * (2 * int(cells) - 1) / 19.0


def observer(chain, area, L0):
    """Row observables: deck strain, nominal stress (kPa), end distance, phases per cell, where
    boundary nodes pass more than a contact radius into each other (the chain interpenetrates), the
    smallest area ratio of an elastic triangle, and what the area guard holds (where it is on)."""
    r = chain.model.radius
    through = float(r[r > 0].min()) if (r > 0).any() else np.inf
    upper = pin_cores(chain.model)[-1]  # the upper pin: its atoms, radius and the elastomer nodes near it
    tri, rest = elastic_triangles(chain.model)

    def obs(atoms):
        d = chain.end_distance()
        ov = float(atoms.calc.results.get("contact_max_overlap", 0.0))
        row = {"strain_deck": d / L0 - 1.0, "end_distance_mm": d, "contact_max_overlap_mm": ov,
               "pin_intrusion_mm": pin_intrusion(atoms.positions, upper)}
        if ov > through:  # contact no longer holds: find where
            deep = deepest_overlap(chain)
            if deep is not None and deep[0] > through:
                row["interpenetration_cell"], row["interpenetration_mm"] = deep[2], deep[0]
        crossed = boundary_crossings(chain.model, atoms.positions)
        if len(crossed):  # the boundary through itself, with or without triangles inside out
            e = chain.model.boundary_edges[crossed[0]]
            xy = atoms.positions[e.ravel(), :2].mean(0)
            row.update({"crossing_pairs": int(len(crossed)), "crossing_cell": locate(chain, float(xy[1])),
                        "crossing_atoms": f"{e[0, 0]}-{e[0, 1]} {e[1, 0]}-{e[1, 1]}",
                        "crossing_x_mm": float(xy[0]), "crossing_y_mm": float(xy[1])})
        inv = inverted(chain)
        if inv is not None:  # triangles inside out: where, recorded with the row's strain
            row.update({"inverted_triangles": inv["count"], "inverted_cell": inv["cell"],
                        "inverted_atoms": " ".join(map(str, inv["atoms"])),
                        "inverted_x_mm": inv["xy_mm"][0], "inverted_y_mm": inv["xy_mm"][1]})
        row["area_ratio_min"] = float((signed_areas(tri, atoms.positions) / rest).min()) if len(tri) else 1.0
        res = atoms.calc.results
        if "area_guard_active" in res:  # the barrier holds these triangles below half their area
            row["area_guard_triangles"] = int(res["area_guard_active"])
            row["area_guard_mJ"] = float(res.get("term_energies", {}).get("area guard", 0.0))
        c, th = chain.magnet_centres()
        row.update(phases.row_observables(chain, c, th))
        return row
    return obs


def guard_summary(rows):
    """Where the area guard held triangles below half their rest area (the rows where the decks'
    spring model alone would have let them collapse further), and the smallest area ratio."""
    held = [r for r in rows if r.get("area_guard_triangles")]
    ratios = [r["area_ratio_min"] for r in rows if "area_ratio_min" in r]
    out = {"on": any("area_guard_triangles" in r for r in rows), "rows_held": len(held),
           "area_ratio_min": min(ratios) if ratios else None}
    if held:
        big = max(held, key=lambda r: r["area_guard_triangles"])
        out.update({"strain_first": held[0]["strain_deck"], "strain_last": held[-1]["strain_deck"],
                    "triangles_max": big["area_guard_triangles"], "at_strain": big["strain_deck"],
                    "leg": big.get("leg"), "energy_max_mJ": max(r["area_guard_mJ"] for r in held)})
    return out


def pin_intrusion(positions, core):
    """How deep (mm) the elastomer node deepest inside a pin's disk is (0: none inside); core: the
    pin's :class:`~.chain_pins.PinCores` (its atoms, radius and nearby nodes)."""
    c = positions[core.pin, :2].mean(0)
    r = np.linalg.norm(positions[np.asarray(core.atoms), :2] - c, axis=1)
    return float(max(0.0, core.radius - r.min())) if len(r) else 0.0


def where_failed(rows, cells):
    """Failure records for the rows where the chain passed through itself: boundary edges crossing
    (:func:`~magase.solvers.inversion.boundary_crossings`), interpenetration (boundary
    nodes deeper than a contact radius) and inverted triangles, each with its cell (0 / cells + 1:
    the lower / upper end block) and strain; one record per run of consecutive inverted rows."""
    out, prev = [], None
    for k, r in enumerate(rows):
        if "crossing_cell" in r:
            out.append({"kind": "crossing", "cell": r["crossing_cell"], "strain_deck": r["strain_deck"],
                        "pairs": r["crossing_pairs"], "atoms": r["crossing_atoms"],
                        "xy_mm": [r["crossing_x_mm"], r["crossing_y_mm"]], "leg": r["leg"],
                        "message": crossing_stop(r)})
        if "interpenetration_cell" in r:
            out.append({"kind": "interpenetration", "cell": r["interpenetration_cell"],
                        "strain_deck": r["strain_deck"], "overlap_mm": r["interpenetration_mm"],
                        "leg": r["leg"], "message": f"cells interpenetrate: boundary nodes of cell "
                        f"{r['interpenetration_cell']} overlap by {r['interpenetration_mm']:.3g} mm "
                        f"(more than a contact radius) at strain {r['strain_deck']:.4f}"})
        if "inverted_triangles" in r:
            if prev is not None and prev == k - 1 and out and out[-1]["kind"] == "inverted":
                f = out[-1]
                f["rows"] += 1
                f["strain_deck_last"] = r["strain_deck"]
                f["count_max"] = max(f["count_max"], r["inverted_triangles"])
            else:
                c = r["inverted_cell"]
                where = ("the lower end block" if c == 0 else "the upper end block" if c == cells + 1
                         else f"cell {c}")
                out.append({"kind": "inverted", "cell": c, "strain_deck": r["strain_deck"],
                            "strain_deck_last": r["strain_deck"], "rows": 1, "count_max": r["inverted_triangles"],
                            "atoms": r["inverted_atoms"], "xy_mm": [r["inverted_x_mm"], r["inverted_y_mm"]],
                            "leg": r["leg"],
                            "loading": r.get("loading"),
                            "message": f"{r['inverted_triangles']} elastic triangle(s) inside out in {where} "
                            f"(atoms {r['inverted_atoms']}) at strain {r['strain_deck']:.4f} ({r['leg']})"})
            prev = k
    return out


def passes_through_itself(row):
    """The load legs' stop rule: triangles inside out even in the smallest sub-steps (status "inverted":
    not a step-size artefact, :mod:`magase.protocols.refine`) or boundary nodes deeper in each other
    than a contact radius. The path beyond is a spring network's artefact (at lc 0.2, Q = 1 the upper
    end block folds over the pin from strain 0.321: 34, then 151, 339 triangles inside out at 450-630
    Newton steps an increment); the chain is unloaded from the leg's last stable state
    (:class:`LastGood`)."""
    if row.get("status") == "inverted":
        return (f"{row.get('inverted_triangles', 'some')} triangles inside out at strain {row['strain_deck']:.4f} "
                f"even in the smallest sub-steps (cell {row.get('inverted_cell', '?')}): the chain passes through "
                "itself; loading stopped, unloaded")
    if "crossing_cell" in row:
        return crossing_stop(row) + "; loading stopped, unloaded"
    if "interpenetration_cell" in row:
        return (f"cells interpenetrate at strain {row['strain_deck']:.4f} (cell {row['interpenetration_cell']}, "
                f"{row['interpenetration_mm']:.3g} mm): loading stopped, unloaded")
    return None


def crossing_stop(row):
    """Why a leg stops at a row whose boundary passes through itself (``crossing_*`` keys), one line."""
    return (f"the elastomer passes through itself at strain {row['strain_deck']:.4f} (cell {row['crossing_cell']}: "
            f"{row['crossing_pairs']} pair(s) of boundary edges cross, first atoms {row['crossing_atoms']} near "
            f"({row['crossing_x_mm']:.2f}, {row['crossing_y_mm']:.2f}) mm)")


def unload_stop(row):
    """The unload leg's stop rule: :func:`ran_away`, or the boundary through itself (every row after
    would start from a state no elastomer reaches)."""
    if "crossing_cell" in row:
        return crossing_stop(row) + "; unloading stopped"
    return ran_away(row)


def ran_away(row):
    """Every leg's stop rule: an increment that diverged (magnets collapsing onto each other, an atom
    gone far, a non-finite energy) leaves a state that is no equilibrium of the chain; every
    increment after it started from there (at lc 0.2 with point dipoles, unloading from strain 0.013:
    14 more rows "diverged" after one step each, with releases of 1e3-1e5 mJ)."""
    if row.get("status") == "diverged":
        return (f"increment {row['increment']} diverged at strain {row['strain_deck']:.4f} (its failure record "
                "has the solver's message): the state after it is no equilibrium; leg stopped")
    return None


def load_stop(row):
    """A load leg's stop rule: :func:`passes_through_itself` or :func:`ran_away`."""
    return passes_through_itself(row) or ran_away(row)


class LastGood:
    """A load leg's stop rule (``rule``: row -> reason or None, e.g. :func:`passes_through_itself`)
    that remembers the last converged row it let pass, so a stopped leg can be unloaded from there:
    the stopped row's state is the artefact the stop is for (unloading from it carried 27 triangles
    inside out through the whole unload at lc 0.2)."""

    def __init__(self, proto, rule):
        self.proto, self.rule = proto, rule
        self.state = (_snapshot(proto.atoms), 0.0)  # (snapshot, load value): the leg's start

    def __call__(self, row):
        why = self.rule(row)
        if why is None and row.get("converged"):
            self.state = (_snapshot(self.proto.atoms), float(row[self.proto.parameter]))
        return why

    def restore(self):
        """Atoms and load back at the last good row (or the leg's start); returns its load value."""
        snap, value = self.state
        a = self.proto.atoms
        _restore(a, snap)
        self.proto.set_value(value)
        a.set_positions(a.get_positions(), apply_constraint=True)
        return value


def run_one(out, Q, arrangement, cells, lc, coarse_lc, step_mm, strain_max, cutoff, taper, bracket_tol_mm,
            solver, backend, md, fmax, plots=True, mass_scale=1.0, magnets="point", md_pull=None, solid_pins=True,
            area_guard=False, contact="disks"):
    """Settle and pull one chain; returns its results dict (also written to out/results.json).

    solver "md": md_pull = dict(rate_mm_s, timestep (ms), friction (1/ms), hold_ms[, record_mm]) for
    :func:`.chain_md.pull` (the deck's dynamics); md is then unused."""
    out.mkdir(parents=True, exist_ok=True)
    chain = build(Q, arrangement, cells, lc, cutoff, taper, backend, mass_scale=mass_scale, magnets=magnets,
                  driven_pin=solver == "md", solid_pins=solid_pins, area_guard=area_guard, contact=contact)
    note(f"{_qname(Q)}: {len(chain.atoms)} atoms, {len(chain.model.bonds)} bonds, "
         f"{arrangement} arrangement, Q = {chain.model.info['Q']:.3g}")
    coarse = None
    if coarse_lc and coarse_lc > lc:
        coarse = lambda: build(Q, arrangement, cells, coarse_lc, cutoff, taper, "numba", magnets=magnets,  # noqa: E731
                               solid_pins=solid_pins, area_guard=area_guard, contact=contact)
    start = frame(chain.atoms)
    rel, stages = settle(chain, coarse, fmax=fmax)
    if not rel.converged:
        raise RuntimeError(f"chain-tensile {_qname(Q)}: the settle failed: {rel.message}")
    settled = frame(chain.atoms)
    d0 = chain.end_distance()
    L0 = deck_L0(cells)
    pre = prestress(chain)
    note(f"{_qname(Q)}: settled in " + ", ".join(f"{s['stage']} {s.get('steps', '')} steps "
                                                  f"{s.get('relax_s', s.get('wall_s', 0.0)):.1f} s" for s in stages)
         + f"; end magnets {d0:.2f} mm apart (strain {d0 / L0 - 1:+.4f})")
    c, th = chain.magnet_centres()
    settled_obs = phases.row_observables(chain, c, th)
    area = area_mm2(chain.model)
    if solver == "md":
        return _run_md(out, chain, Q, arrangement, cells, lc, strain_max, md_pull, start, stages, d0, L0, pre,
                       settled_obs, area, plots)
    grip = grip_upper(chain)
    # anchor: a start no predictor makes is stretched between the lower pin and the grip
    kw = dict(direction=(0.0, 1.0), length0=d0, area=area, solver=solver, fmax=fmax, steps=500, md=md,
              anchor=chain.body_atoms(chain.lower),
              dynamic=solver == "md", observables=[observer(chain, area, L0)], bracket_tol=bracket_tol_mm)
    R0 = float(grip.get_reaction(chain.atoms) @ np.array([0.0, 1.0]))
    rows = [{"increment": -1, "displacement_mm": 0.0, "strain_deck": d0 / L0 - 1.0, "reaction_N": R0,
             "stress_kPa": R0 / area * 1e3, "energy_mJ": float(chain.atoms.get_potential_energy()),
             "phases": settled_obs["phases"], "loading": "settled", "leg": "settle", "status": rel.status,
             "steps": rel.steps, "relax_s": rel.wall_s,
             "lambda_min_N_per_mm": rel.eigenvalues[0] if rel.eigenvalues else None,
             **{k: v for k, v in observer(chain, area, L0)(chain.atoms).items() if k.startswith("inverted")}}]
    events, failures, wall, legs = [], [], 0.0, []

    def leg(name, values, kind):
        nonlocal wall
        offset = float(grip.displacement[1])  # a leg's displacements are relative to where the grip is
        proto = DisplacementLoading(chain.atoms, grip, np.asarray(values) - offset, name=f"chain-{name}", **kw)
        if solver != "md":  # MD increments need not be equilibria
            # a stopped load leg is unloaded from its last good row; a stopped unload stays where it stopped
            proto.stop_when = LastGood(proto, load_stop) if kind == "load" else unload_stop
        res = proto.run(out / name, progress=bars(), plot=plots)
        for r in res.rows:
            r["displacement_mm"] += offset
            r["stress_kPa"] = r["stress_MPa"] * 1e3
            r["loading"] = kind
            r["leg"] = name
        rows.extend(res.rows)
        events.extend({**e, "leg": name} for e in (proto.follower.events if proto.follower else []))
        failures.extend({**f, "leg": name, "displacement_mm": f.get("displacement_mm", 0.0) + offset}
                        for f in res.failures)
        wall += res.wall_s
        dropped = getattr(proto.follower, "starts_dropped", 0) if proto.follower else 0
        legs.append({"leg": name, "increments": len(values), "wall_time_s": res.wall_s, "complete": res.complete,
                     "predicted_starts_dropped": dropped,  # their boundary crossed itself (PathFollower._start)
                     # increments suspected of a snap, each bracketed by bisection (PathFollower._snap)
                     "snap_suspects": getattr(proto.follower, "suspects", 0) if proto.follower else 0,
                     **({"stopped": proto.stopped} if proto.stopped else {})})
        if proto.stopped and kind == "unload":
            note(f"{_qname(Q)}: {name} stopped after increment {proto.stopped['after_increment']}: "
                 f"{proto.stopped['reason']}")
        elif proto.stopped:
            back = proto.stop_when.restore() + offset
            proto.stopped.update({"unloaded_from_mm": back, "unloaded_from_strain": chain.end_distance() / L0 - 1.0})
            note(f"{_qname(Q)}: {name} stopped after increment {proto.stopped['after_increment']}: "
                 f"{proto.stopped['reason']} (from the last stable state, pin at {back:.3f} mm, strain "
                 f"{proto.stopped['unloaded_from_strain']:.4f})")
        return res

    # load: the end blocks stretch too, so the pin moves farther than the magnets; legs are added,
    # each sized by the last leg's strain per mm, until the end magnets reach strain_max
    u_now, k = 0.0, 0
    target = (1.0 + strain_max) * L0 - d0  # pin travel if only the cells stretched
    while k < 6:
        k += 1
        n = max(1, math.ceil(target / step_mm))
        vals = u_now + np.linspace(0.0, target, n + 1)[1:]
        e0 = rows[-1]["strain_deck"]
        leg(f"load{k}", vals, "load")
        u_now = float(grip.displacement[1])  # where the leg ended (a stopped leg short of vals[-1])
        e1 = rows[-1]["strain_deck"]
        if e1 >= strain_max - 1e-9 or (failures and solver != "md"):  # MD increments need not be equilibria
            break
        rate = (e1 - e0) / target  # strain per mm of pin travel in this leg
        target = (strain_max - e1) / rate * 1.05 if rate > 0 else target
    n = max(1, math.ceil(u_now / step_mm))
    leg("unload", np.linspace(u_now, 0.0, n + 1)[1:], "unload")
    u_max = u_now
    failures.extend(where_failed(rows, cells))  # recorded failures with the cell and the strain, never silent
    summary = phases.summarize(rows, events, cells)
    last_up = [r for r in rows if r["loading"] == "load"][-1]
    result = {"Q": float(Q), "Q_of_arrangement": chain.model.info["Q"], "arrangement": arrangement,
              "moment_angles_deg": chain.model.info.get("moment_angles_deg"),
              "atoms": len(chain.atoms), "bonds": int(len(chain.model.bonds)), "cells": cells, "lc_mm": lc,
              "terms": describe_terms(calculator_terms(chain.atoms.calc)),
              "settle": {"stages": stages, "end_distance_mm": d0, "strain_deck": d0 / L0 - 1.0, "L0_mm": L0,
                         "pin_distance_mm": chain.pin_distance(), "prestress": pre,
                         "phases": settled_obs["phases"],
                         "phi_deg": {k: v for k, v in settled_obs.items() if k.startswith("phi_")}},
              "loading": {"u_max_mm": u_max, "legs": legs, "step_mm": step_mm,
                          "strain_deck_max": last_up["strain_deck"], "stress_at_max_kPa": last_up["stress_kPa"],
                          "area_mm2": area, "wall_time_s": wall, "failures": failures,
                          "converged": not failures, "area_guard": guard_summary(rows)},
              **summary,
              "rows": [{k: r[k] for k in ("increment", "displacement_mm", "strain_deck", "stress_kPa", "phases",
                                          "energy_mJ", "status", "steps", "relax_s", "loading", "leg",
                                          "contact_max_overlap_mm", "pin_intrusion_mm", "reaction_N",
                                          "released_mJ", "release_mJ",
                                          "interpenetration_cell", "inverted_triangles", "inverted_cell",
                                          "substeps", "refine_depth", "inverted_tries", "area_ratio_min",
                                          "area_guard_triangles", "area_guard_mJ")
                        if k in r} | {"lambda_min_N_per_mm": r.get("lambda_min_N_per_mm")} for r in rows]}
    frames = [start, settled, frame(chain.atoms)]
    if plots:
        side_by_side(out / "prestretch.png", frames[:2], ["as meshed (magnets enlarged)", "settled"], chain.model,
                     suptitle=f"{_qname(Q)} pre-stretch")
    write_json(out / "chain.json", result)
    return result


def _run_md(out, chain, Q, arrangement, cells, lc, strain_max, md_pull, start, stages, d0, L0, pre, settled_obs,
            area, plots):
    """The deck's damped pull of a settled chain (:func:`.chain_md.pull`); the result as run_one's."""
    obs = observer(chain, area, L0)
    rows, rec = chain_md.pull(chain, area, L0, strain_max, d0 / L0 - 1.0, observe=obs, **md_pull)
    failures = where_failed(rows, cells)
    tr = phases.transitions(rows, cells)
    by = {}
    for t in tr:
        by.setdefault(f"{t['loading']}: {t['from']}->{t['to']}", []).append(round(float(np.mean(t["strain_deck"])), 4))
    load = [r for r in rows if r["loading"] in ("settled", "load")]
    top = load[-1]
    result = {"Q": float(Q), "Q_of_arrangement": chain.model.info["Q"], "arrangement": arrangement, "solver": "md",
              "atoms": len(chain.atoms), "bonds": int(len(chain.model.bonds)), "cells": cells, "lc_mm": lc,
              "terms": describe_terms(calculator_terms(chain.atoms.calc)),
              "settle": {"stages": stages, "end_distance_mm": d0, "strain_deck": d0 / L0 - 1.0, "L0_mm": L0,
                         "prestress": pre, "phases": settled_obs["phases"]},
              "md": rec,
              "loading": {"u_max_mm": max(r["displacement_mm"] for r in rows), "strain_deck_max": top["strain_deck"],
                          "stress_at_max_kPa": top["stress_kPa"], "area_mm2": area, "failures": failures,
                          "converged": not failures,
                          "wall_time_s": sum(x["cpu_s"] for x in rec["legs"]), "time_is": "CPU s"},
              "transitions": tr, "transitions_summary": by, "snaps": [],
              "snaps_note": "MD: no energy-balance snaps (the damping dissipates on every path); see the "
                            "quasi-static run's",
              "phases_first": rows[0]["phases"], "phases_at_max": top["phases"], "phases_last": rows[-1]["phases"],
              "rows": [{k: r[k] for k in ("increment", "time_ms", "displacement_mm", "strain_deck", "stress_kPa",
                                          "stress_upper_kPa", "phases", "energy_mJ", "kinetic_mJ", "loading", "leg",
                                          "contact_max_overlap_mm", "reaction_N", "interpenetration_cell",
                                          "inverted_triangles", "inverted_cell") if k in r} for r in rows]}
    if plots:
        side_by_side(out / "md_end.png", [start, frame(chain.atoms)], ["as meshed", "after the MD pull"], chain.model,
                     suptitle=f"{_qname(Q)} MD")
    write_json(out / "chain.json", result)
    return result


def tensile(out, quick, solver, backend, Q, arrangement, cells, lc_mm, coarse_lc_mm, step_mm, strain_max,
            cutoff_mm, taper_mm, bracket_tol_mm, md_timestep=0.0, md_damping=chain_md.DECK_DAMPING_MS,
            md_rate_mm_s=0.0, md_hold_ms=chain_md.DECK_HOLD_MS, md_compare=True, md_density_scale=1e4,
            magnets="point", solid_pins="auto", area_guard="auto", contact="disks"):
    """solver "md": the deck's damped pull per Q (md_timestep, md_rate_mm_s 0: the deck's for that Q);
    md_compare: also the quasi-static run of the same chain, and the two compared away from snaps."""
    if contact == "segments" and (solver == "md" or backend == "lammps"):
        raise ParameterError("option contact=segments: node-on-segment contact is a numba term of the quasi-static "
                             "pull (the fused MD and LAMMPS have the decks' disks only); use -o contact=disks")
    cutoff = None if cutoff_mm == 0 else cutoff_mm
    taper = None if taper_mm == 0 else taper_mm
    solid_pins = {"yes": True, "no": False}.get(solid_pins, solver != "md")  # "auto": see the option
    area_guard = guard_choice(area_guard, solver, backend)
    runs = {}
    md_of = {}
    if solver == "md":
        for q in Q:
            rate = md_rate_mm_s or chain_md.deck_rate(q)
            md_of[_qname(q)] = dict(rate_mm_s=rate, timestep=md_timestep or chain_md.deck_timestep(q),
                                    friction=1.0 / md_damping, hold_ms=md_hold_ms)
    scale = md_density_scale if solver == "md" else 1.0
    args = [(out / _qname(q), q, arrangement, cells, lc_mm, coarse_lc_mm, step_mm, strain_max, cutoff, taper,
             bracket_tol_mm, solver, backend, None, 1e-5, True, scale, magnets, md_of.get(_qname(q)), solid_pins,
             area_guard, contact) for q in Q]  # one chain per Q, independent: tasks
    for q, res in zip(Q, map_tasks(partial(star, run_one), args, labels=map(_qname, Q), what="chain")):
        runs[_qname(q)] = res
        note(f"{_qname(q)}: transitions {res['transitions_summary']}; {len(res['snaps'])} snaps; "
             f"{res['loading']['wall_time_s']:.0f} s")
    comparisons = {}
    if solver == "md" and md_compare:
        for q in Q:
            name = _qname(q)
            qs = run_one(out / name / "quasi-static", q, arrangement, cells, lc_mm, coarse_lc_mm, step_mm, strain_max,
                         cutoff, taper, bracket_tol_mm, "exact", backend, None, fmax=1e-5, magnets=magnets,
                         solid_pins=solid_pins, area_guard=area_guard)
            comparisons[name] = md_against_qs(out / name, name, qs, runs[name])
            note(f"{name}: MD against quasi-static away from snaps: largest difference "
                 f"{comparisons[name]['max_abs_difference_kPa']} kPa")
    phases.plot_all(out, runs)
    return {"paper": PAPER, "arrangement": arrangement, "dipole_cutoff_mm": cutoff, "taper_mm": taper,
            "solid_pins": solid_pins, "area_guard": area_guard, "contact": contact,
            "magnets": magnets,
            "runs": {k: {kk: vv for kk, vv in v.items() if kk != "rows"} for k, v in runs.items()},
            "plots": ["stress_strain.png", "phase_map.png"] + [f"{k}/md_vs_qs.png" for k in comparisons],
            **({"md_vs_quasi_static": comparisons} if comparisons else {})}


def guard_choice(option, solver, backend):
    """The area_guard option ("auto", "yes", "no") as a bool: "auto" is yes for the quasi-static pull
    on the numba backend; no for --solver md (the MD keeps the decks' model; "yes" runs the guard in
    the fused MD too) and for --backend lammps (LAMMPS has no such potential)."""
    if option == "yes" and backend == "lammps":
        raise ParameterError("option area_guard=yes: LAMMPS has no area barrier; use --backend numba or "
                             "-o area_guard=no")
    return {"yes": True, "no": False}.get(option, solver != "md" and backend != "lammps")


def md_against_qs(out, name, qs, md):
    """The MD curve against the quasi-static one (:func:`.chain_md.compare`) and md_vs_qs.png."""
    rec = md["md"]
    snaps = qs["snaps"] + [{"strain_deck": e["strain_deck"], "loading": e.get("loading")}
                           for e in qs.get("follower_snaps", []) if "strain_deck" in e]
    window = chain_md.snap_window(qs["rows"], qs["settle"]["L0_mm"], rec["rate_mm_s"], rec["friction_per_ms"])
    cmp = chain_md.compare(qs["rows"], md["rows"], snaps, window)
    cmp.update({"rule": "quasi-static increments farther in strain than window_strain from both ends of every "
                        "snap bracket of the same direction (energy-balance snaps and PathFollower's); window = "
                        "one quasi-static increment's strain + the strain of three damping times of pin travel; "
                        "MD stress (the lower pin's force, as the deck) interpolated in strain at those increments",
                "snaps_left_out": snaps, "drag_estimate_kPa": rec["drag_estimate_kPa"],
                "md_rate_mm_s": rec["rate_mm_s"], "md_timestep_ms": rec["timestep_ms"],
                "md_damping_ms": rec["damping_ms"], "md_cpu_s": md["loading"]["wall_time_s"],
                "qs_wall_s": qs["loading"]["wall_time_s"]})
    chain_md.plot(out / "md_vs_qs.png", qs["rows"], md["rows"],
                  f"{name}: quasi-static and MD ({rec['rate_mm_s']:g} mm/s, damping {rec['damping_ms'] or np.inf:g} "
                  f"ms); largest difference away from snaps {cmp['max_abs_difference_kPa']:.2f} kPa "
                  f"(damping estimate {rec['drag_estimate_kPa']:.2f})", snaps)
    return cmp
