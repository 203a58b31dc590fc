"""S1 scenes: the beam with two magnets (paper Sec. 3.1, Figs. 2-3; SCENES.md S1).

* ``beam-stability``: for each modulus, (a) the straight beam relaxed (does it
  collapse on its own?), (b) the folding test: a cylindrical indenter (R = 7
  mm) rises from y = -7 to 24.5 mm under the middle while a harmonic wall
  keeps the magnet centres below y = 2 mm, then both are removed and the beam
  relaxes, (c) the folded hairpin released, (d) the folded state opened by
  ``gap_open_mm`` and released. Each final state is classified.
* ``beam-unfold``: Fig. 3. The hairpin with the cases side by side (angles
  -/+ 90 deg), both bodies held at each prescribed gap (x translation only),
  the beam relaxed; energy by term against the gap; the local maximum.
* ``beam-critical-modulus``: the constrained folding test of Fig. 3 (bodies
  on x only, start at contact) at trial moduli, bisected to ``tol_MPa``.

Contact between the cases: ``contact="nodes"`` is the paper's granular rule
(boundary nodes as disks of diameter = longer boundary edge, 100 N/mm);
``"faces"`` stops the cases face to face (disks of radius case/2 about the
magnet centres: exact for the parallel faces of the constrained tests), as
the published non-granular input (no contact diameters) has them meet.

Magnets: both moments along +x in the straight state (SCENES.md), as magase
builds them. Note on the published inputs: the 100 MPa data files
(``lammps-data/beam-w2dip-100.0MPa.lam`` and ``beam-w2dip-gran-100.0MPa.lam``)
store the left magnet's moment at +x and the right one's at -x, but every
published deck that reads them (e.g. ``stability-test/100MPa/folded/
in.beam-fold-release``) first runs ``set group dipl/dipr dipole`` with both
angles 0, i.e. both +x: the moments actually simulated are the deck's, not the
data file's. Reading such a file with :func:`magase.io.read_lammps_data` keeps
the file's (+x, -x); set both to +x to reproduce the deck.
"""
from __future__ import annotations

from functools import partial

import numpy as np

from ..calculators import Contact, CylindricalIndenter, HarmonicWall, Springs
from ..parallel import map_tasks
from ..protocols import GapScan, Indentation, bisect
from ..structures import beam_with_magnets
from . import shapes
from .._progress import bars, note
from .common import describe_terms, frame, md_settings, save_frames, side_by_side, write_json
from ..jumps import expected as expected_jump
from .solve import make_calc, relax

MODULI = (1.0, 10.0, 100.0, 1000.0)
PAPER = {"outcomes": {"1": "collapses (folded from straight)", "10": "bistable", "100": "bistable",
                      "1000": "always straight", "100_gap2mm": "straightens"},
         "energy_max_gap_mm": 7.6, "critical_modulus_MPa": (363.0, 364.0)}


def beam_model(E, thickness=10.0, quick=False, lc_beam=None):
    """The S1 beam (mm, MPa): case edges 1.5 mm and beam edges 0.2 mm as the published mesh (quick: 0.4)."""
    lc_beam = (0.4 if quick else 0.2) if lc_beam is None else float(lc_beam)
    return beam_with_magnets(E=float(E), thickness=float(thickness), lc=1.5, lc_beam=lc_beam)


def scaled(model, E):
    """A copy of ``model`` with modulus E (MPa): bonds, materials and info together (Model.with_modulus)."""
    return model.with_modulus(E)


def beam_terms(model, contact="nodes", indent=False, stiffness=100.0, magnets="point"):
    """Springs, dipoles (cutoff 120 mm), case contact (N/mm), optionally the indenter and wall.

    magnets: the magnet model (magase.magnets.MODELS); "point" is the paper's point dipoles."""
    from ..magnets.presets import disk_magnets_term
    terms = [Springs(), disk_magnets_term(model, magnets, cutoff=120.0)]
    if contact == "nodes":
        terms.append(Contact(stiffness, groups={"case": ["C1", "C2"]}))
    elif contact == "faces":
        rad = np.zeros(model.n_atoms)
        rad[model.magnets] = model.info["case_mm"] / 2
        stop = Contact(stiffness, groups={"magnets": model.magnets}, radius=rad, name="stop")
        stop.lammps = False  # LAMMPS keeps magnet sites out of contact: this stop stays in numba
        terms.append(stop)
    elif contact is not None:
        raise ValueError(f"contact: expected 'nodes', 'faces' or None, got {contact!r}")
    if indent:
        terms += [CylindricalIndenter((0.0, -7.0), 7.0, 100.0, name="indenter"),
                  HarmonicWall((0.0, 2.0), (0.0, -1.0), 100.0, atoms=model.magnets, name="wall")]
    return terms


def classify(atoms):
    """'straight', 'folded' (cases within 3 mm) or 'bent'; with the numbers it used."""
    from ..analysis import body_gap
    c, th = shapes.body_poses(atoms)
    th = (th + 180.0) % 360.0 - 180.0
    gap = body_gap(atoms, 0, 1)
    dist = float(np.linalg.norm(c[1] - c[0]))
    state = "straight" if np.abs(th).max() < 20 and dist > 60 else ("folded" if gap < 3.0 else "bent")
    return state, {"gap_mm": gap, "centre_distance_mm": dist, "angles_deg": th.tolist()}


def _relax(atoms, solver, md):
    with expected_jump():  # releases that snap by design: the state reached is the question (docs/stability.md)
        return relax(atoms, solver, fmax=1e-6 if solver == "exact" else 1e-5, steps=3000, md=md)


def _release(atoms, solver, md):
    fix = shapes.rigid_fix(atoms)
    for k in range(2):
        fix.set_dof(k, "free")
    return _relax(atoms, solver, md)


def stability(out, quick, solver, backend, moduli, thickness, gap_open_mm, increments, open_threshold,
              lc_beam_mm, md_timestep, md_damping, md_steps):
    md = md_settings(md_timestep, md_damping, md_steps) if solver == "md" else None
    base = beam_model(MODULI[0], thickness, quick, lc_beam_mm)
    note(f"meshed the beam: {base.n_atoms} atoms")
    touch = base.info["case_mm"] + 1.5  # centre distance at which the case nodes' disks touch
    hp = base.to_atoms()
    hp.calc = make_calc(base, beam_terms(base, contact=None))
    grid = np.round(np.arange(2.0, 18.0 + 1e-9, 0.25), 4) if open_threshold else []  # gaps beyond contact
    held = {}
    shapes.hairpin(hp, [touch + 0.1] + [touch + g for g in grid] + [touch + gap_open_mm],
                   on_state=lambda at, D: held.__setitem__(round(D - touch, 4), at.positions.copy()))
    hairpin = held[0.1]  # the fold, nodes just short of touching; the beam's shape is E-independent
    note(f"folded the hairpin ({len(held)} held gaps)")
    # each modulus (and the 100 MPa opening threshold) is independent of the others: tasks
    items = [("E", float(E)) for E in moduli] + ([("threshold", 100.0)] if open_threshold and 100.0 in moduli else [])
    rows = {}

    def partial_rows(k, got):  # partial.json: the moduli finished so far, in the order asked
        if items[k][0] == "E":
            rows[f"{items[k][1]:g}"] = got
            write_json(out / "partial.json", {f"{E:g}": rows[f"{E:g}"] for E in moduli if f"{E:g}" in rows})
    got = map_tasks(partial(_stability_task, base=base, hairpin=hairpin, held=held, out=out, solver=solver,
                            backend=backend, md=md, increments=increments, gap_open_mm=gap_open_mm,
                            thickness=thickness), items,
                    labels=[f"E{v:g}MPa" if kind == "E" else "open-threshold" for kind, v in items],
                    what="test", on_done=partial_rows)
    rows = {f"{v:g}": r for (kind, v), r in zip(items, got) if kind == "E"}
    threshold = got[-1] if items[-1][0] == "threshold" else None
    params = {"moduli_MPa": list(moduli), "thickness_mm": base.describe()["thickness_mm"], "gap_open_mm": gap_open_mm,
              "indenter_increments": increments, "atoms": base.n_atoms,
              "contact": describe_terms([t for t in beam_terms(base) if isinstance(t, Contact)]),
              "terms": describe_terms(beam_terms(base, indent=True))}
    return {"paper": PAPER["outcomes"], "open_threshold_100MPa": threshold, "parameters": params, "outcomes": rows,
            "summary": {k: v["outcome"] for k, v in rows.items()} |
                       {f"{k}_opened_{gap_open_mm:g}mm": v["opened"] for k, v in rows.items()}}


def _stability_task(item, base, hairpin, held, out, solver, backend, md, increments, gap_open_mm, thickness):
    """One task of beam-stability: ("E", modulus) -> its four tests' row; ("threshold", 100.0) -> the
    opening gap from which the fold straightens."""
    kind, E = item
    if kind == "threshold":
        return _open_threshold(scaled(base, E), held, backend, out / f"open-threshold-{backend}")
    model = scaled(base, E)
    sub = out / f"E{E:g}MPa"
    sub.mkdir(exist_ok=True)
    row, frames = {}, []
    # (a) straight, on its own
    a = model.to_atoms()
    a.calc = make_calc(model, beam_terms(model), backend)
    r = _relax(a, solver, md)
    row["straight"], row["straight_detail"] = classify(a)
    row["straight_converged"] = r.converged
    frames.append(frame(a))
    note(f"E = {E:g} MPa: straight beam relaxed -> {row['straight']}")
    # (b) folding test: indent under the wall, release, relax
    a = model.to_atoms()
    terms = beam_terms(model, indent=True)
    a.calc = make_calc(model, terms, backend)
    heights = np.linspace(0.0, 31.5, increments + 1)  # from 0: MD ramps from each value to the next
    proto = Indentation(a, "indenter", heights, direction=(0.0, 1.0), release_terms=("indenter", "wall"),
                        solver=solver, fmax=1e-6 if solver == "exact" else 1e-5, steps=3000, md=md,
                        dynamic=solver == "md", maxstep=0.5 if solver == "exact" else None)
    proto.released_calc = make_calc(model, [t for t in terms if t.name not in ("indenter", "wall")], backend)
    res = proto.run(sub / f"indentation-{solver}-{backend}", progress=bars(), plot=False)
    row["indented"], row["indented_detail"] = classify(a)
    note(f"E = {E:g} MPa: indented ({increments} increments) and released -> {row['indented']}")
    row["indentation_failures"] = len(res.failures)
    frames.append(frame(a))
    # (c) the folded hairpin released
    a = model.to_atoms()
    a.calc = make_calc(model, beam_terms(model), backend)
    a.set_positions(hairpin, apply_constraint=False)
    r = _release(a, solver, md)
    row["folded"], row["folded_detail"] = classify(a)
    frames.append(frame(a))
    note(f"E = {E:g} MPa: fold released -> {row['folded']}")
    # (d) the fold opened by gap_open_mm beyond contact (cases side by side, held while the
    #     beam relaxes), released
    a = model.to_atoms()
    a.calc = make_calc(model, beam_terms(model), backend)
    a.set_positions(held[round(gap_open_mm, 4)], apply_constraint=False)
    r = _relax(a, solver, md)
    row["opened"], row["opened_detail"] = classify(a)
    frames.append(frame(a))
    note(f"E = {E:g} MPa: fold opened by {gap_open_mm:g} mm, released -> {row['opened']}")
    row["bistable"] = row["straight"] == "straight" and row["folded"] == "folded"
    row["outcome"] = ("collapses" if row["straight"] == "folded" else "bistable" if row["bistable"]
                      else "always straight" if row["folded"] == "straight" else "other")
    save_frames(sub / "final_states.extxyz", frames)
    side_by_side(sub / "final_states.png", frames, ["straight, relaxed", "indented, released",
                                                     "folded, released", f"folded + {gap_open_mm} mm, released"],
                 model, suptitle=f"S1 beam, E = {E:g} MPa, h = {thickness:g} mm: {row['outcome']}",
                 outcomes=[row["straight"], row["indented"], row["folded"], row["opened"]])
    return row


def _open_threshold(model, held, backend, out):
    """Smallest face gap (mm, beyond contact) from which the released 100 MPa fold straightens."""
    def straightens(g, folder):
        a = model.to_atoms()
        a.calc = make_calc(model, beam_terms(model), backend)
        a.set_positions(held[round(g, 4)], apply_constraint=False)
        r = _relax(a, "exact", None)
        state, info = classify(a)
        note(f"open threshold: gap {g:g} mm -> {state}")
        return state == "straight", {"state": state, "converged": r.converged}

    res = bisect(straightens, 2.0, 18.0, 0.26, out=out, parameter="gap_mm", key={"backend": backend, "model": model.fingerprint()})
    return {"bracket_mm": list(res["critical"]), "note": "cases side by side (-/+90 deg) at contact + gap, "
            "beam relaxed with them held, then everything released (exact Newton)"}


def _contact_hairpin(model, backend="numba"):
    """Hairpin positions with the cases face to face (centre distance = case side)."""
    a = model.to_atoms()
    a.calc = make_calc(model, beam_terms(model, contact=None))
    return shapes.hairpin(a, [model.info["case_mm"]])


def unfold(out, quick, solver, backend, E, thickness, gap_max_mm, gap_step_mm, lc_beam_mm, md_timestep, md_damping,
           md_steps, magnets="point"):
    md = md_settings(md_timestep, md_damping, md_steps) if solver == "md" else None
    model = beam_model(E, thickness, quick, lc_beam_mm)
    note(f"meshed the beam: {model.n_atoms} atoms")
    pos = _contact_hairpin(model)
    note("folded the hairpin to contact")
    a = model.to_atoms()
    terms = beam_terms(model, contact="faces", magnets=magnets)
    a.calc = make_calc(model, terms, backend)
    a.set_positions(pos, apply_constraint=False)
    gaps = np.round(np.arange(0.0, gap_max_mm + 1e-9, gap_step_mm), 6)
    scan = GapScan(a, ("left", "right"), gaps, solver=solver, fmax=1e-6 if solver == "exact" else 1e-5,
                   steps=3000, md=md, dynamic=solver == "md")  # MD: the gap moves during each increment
    note(f"scanning {len(gaps)} gaps, 0 to {gaps[-1]:g} mm")
    res = scan.run(out / f"scan-{solver}-{backend}{'' if magnets == 'point' else '-' + magnets}", progress=bars())
    g = res.column("gap_mm")
    e = res.column("energy_mJ")
    i = int(np.argmax(np.where((g > 0.5) & (g < gap_max_mm - 0.5), e, -np.inf)))
    lo, hi = max(i - 2, 0), min(i + 3, len(g))
    p = np.polyfit(g[lo:hi], e[lo:hi], 2)
    gmax = float(-p[1] / (2 * p[0]))
    _fig3(out / "fig3.png", g, res.column("E_springs_mJ"), res.column("E_dipoles_mJ"), e, gmax, E, thickness)
    return {"paper": {"energy_max_gap_mm": PAPER["energy_max_gap_mm"]},
            "parameters": {"E_MPa": model.modulus(), "thickness_mm": model.describe()["thickness_mm"],
                           "gaps_mm": [float(gaps[0]), float(gaps[-1]), gap_step_mm], "terms": describe_terms(terms),
                           "constraint": "bodies on x only, angles -/+90 deg", "atoms": model.n_atoms},
            "energy_max_gap_mm": gmax, "energy_max_mJ": float(np.polyval(p, gmax)),
            "energy_at_contact_mJ": float(e[0]), "minimum_at_contact": bool(e[0] < e[1]),
            "gap_mm": g.tolist(), "E_total_mJ": e.tolist(), "E_elastic_mJ": res.column("E_springs_mJ").tolist(),
            "E_magnetic_mJ": res.column("E_dipoles_mJ").tolist(), "failures": res.failures}


def _fig3(path, g, el, mag, tot, gmax, E, h):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(9, 3.6))
    for y, lab, c in ((tot, "total", "k"), (el, "elastic", "tab:blue"), (mag, "magnetic (dipole-dipole)", "tab:orange")):
        ax.plot(g, y, ".-", label=lab, c=c, ms=3)
    ax.axvline(gmax, ls="--", c="0.5", lw=0.8)
    ax.set_xlabel("gap between the cases (mm)")
    ax.set_ylabel("energy (mJ)")
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(f"(b) E = {E:g} MPa, h = {h:g} mm", fontsize=10)
    near = np.abs(g - gmax) < 4
    bx.plot(g[near], tot[near], ".-", c="k", ms=3)
    bx.axvline(gmax, ls="--", c="0.5", lw=0.8, label=f"maximum at {gmax:.2f} mm\n(paper: 7.6 mm)")
    bx.set_xlabel("gap between the cases (mm)")
    bx.set_ylabel("total energy (mJ)")
    bx.set_title("(c) close-up of the barrier", fontsize=10)
    bx.legend(loc="lower center", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def critical_modulus(out, quick, solver, backend, thickness, lo_MPa, hi_MPa, tol_MPa, contact, open_mm,
                     lc_beam_mm, md_timestep, md_damping, md_steps, magnets="point"):
    md = md_settings(md_timestep, md_damping, md_steps) if solver == "md" else None
    base = beam_model(100.0, thickness, quick, lc_beam_mm)
    note(f"meshed the beam: {base.n_atoms} atoms")
    start = base.info["case_mm"] + (1.5 if contact == "nodes" else 0.0)  # centre distance at contact
    a0 = base.to_atoms()
    a0.calc = make_calc(base, beam_terms(base, contact=None))
    pos = shapes.hairpin(a0, [start])  # the held beam's shape does not depend on E
    lin = _linear_estimate(a0, base, start, magnets)

    def opens(E, folder):
        model = scaled(base, E)
        a = model.to_atoms()
        a.calc = make_calc(model, beam_terms(model, contact=contact, magnets=magnets), backend)
        a.set_positions(pos, apply_constraint=False)
        fix = shapes.rigid_fix(a)
        for k in range(2):
            fix.set_dof(k, "x")
        gone = lambda *_: shapes.centre_distance(a) > start + open_mm  # noqa: E731
        if solver == "exact":
            r = relax(a, "exact", fmax=1e-7, steps=400, callback=lambda nw: gone())
        else:
            r = relax(a, solver, fmax=1e-5, steps=3000, md=md)
        d = shapes.centre_distance(a)
        note(f"trial E = {E:.6g} MPa: {'opens' if d > start + open_mm else 'stays folded'}")
        return d > start + open_mm, {"centre_distance_mm": d, "converged": r.converged, "steps": r.steps}

    # one folder per variant: finished trials are read back (resume), never across variants
    tag = (f"bisect-{solver}-{backend}-{contact}-h{thickness:g}-open{open_mm:g}"
           f"{'' if lc_beam_mm == 0.2 else f'-lc{lc_beam_mm:g}'}{'' if magnets == 'point' else '-' + magnets}")
    res = bisect(opens, lo_MPa, hi_MPa, tol_MPa, out=out / tag, parameter="E_MPa", key={"tag": tag, "model": base.fingerprint()})
    return {"paper": {"critical_modulus_MPa": PAPER["critical_modulus_MPa"]},
            "parameters": {"thickness_mm": base.describe()["thickness_mm"], "contact": contact,
                           "terms": describe_terms(beam_terms(base, contact=contact, magnets=magnets)),
                           "contact_centre_distance_mm": start,
                           "bracket_start_MPa": [lo_MPa, hi_MPa], "tol_MPa": tol_MPa, "open_threshold_mm": open_mm,
                           "atoms": base.n_atoms},
            "critical_modulus_MPa": list(res["critical"]), "estimate_MPa": res["estimate"],
            "trials": res["trials"], "linear_estimate": lin}


def _linear_estimate(atoms, model, start, magnets="point"):
    """E_c from one held state: the elastic force scales with E, the magnetic one does not."""
    from ..calculators.base import State
    pos = np.ascontiguousarray(atoms.positions[:, :2])
    out = {}
    for t in beam_terms(model, contact=None, magnets=magnets):
        t.bind(model)
        st = State(positions=pos, dipoles=np.array(atoms.arrays["dipole"]), velocities=None,
                   forces=np.zeros((len(pos), 2)), torques=np.zeros(len(pos)), magnets=model.magnets)
        t.compute(st)
        out[t.name] = float(st.forces[atoms.arrays["body"] == 1, 0].sum())  # x force on the right body
    E0 = model.modulus()
    return {"centre_distance_mm": start, "elastic_force_N_at_100MPa": out["springs"],
            "magnetic_force_N": out["dipoles"], "critical_modulus_MPa": -E0 * out["dipoles"] / out["springs"]}
