"""S2 second stage: actuate the compact 3 x 3 lattice, lock its shape, compress it between walls (Fig. 5).

``lattice-compression``, per field B (0, 20, ..., 100 mT):

1. actuate: the compact lattice (published pattern, +x / -x alternating) under a
   uniform field at 90 deg, ramped quasi-statically 0 -> B in 20 mT steps (as
   ``lattice-actuation``), springs + field torque only;
2. lock (:func:`magase.protocols.lock_shape`, only at a checked equilibrium):
   the relaxed shape becomes the rest state, E 3 MPa -> 2.4 GPa, field and magnets'
   moments switched off (the magnets stay rigid bodies);
3. compress between two flat walls, the top one moved down in displacement
   increments, each relaxed to a checked minimum (:class:`DisplacementLoading`
   with the exact solver's path following: the lowest eigenvalue of the reduced
   Hessian, in the rigid-body coordinates, crossing zero is a bifurcation,
   bisected and written with its mode).

What the published deck (``published-inputs/lattice-structures/compression-test/
template/in.compress``) does, and what is kept here:

* walls: rows of soft particles (``pair_style soft``, A = 1e6 erg = 100 mJ,
  cutoff 0.05 cm = 0.5 mm, spacing 0.5 mm) at y = +-23.5 mm, the lattice's
  extent being +-22.5 mm (B = 0): 0.5 mm of free travel before they touch.
  Here the walls start touching the lattice (quasi-statically the free travel
  changes nothing); ``walls=("flat",)`` (default) is a frictionless harmonic wall
  (U = k s^2 past the wall line, k = 2000 N/mm: the stiffness 2k equals a soft
  particle's contact stiffness A (pi / cutoff)^2 = 3950 N/mm at first touch);
  ``"soft"`` is :class:`SoftWall`, the same soft potential against a line
  (the particle rows made flat: no corrugation, so no slip jumps); ``"glued"``
  is the flat wall with the nodes touching it at the start held in x.
* rate: the deck moves the top wall at 0.1 mm/s for 80 s (8 mm); the bottom
  wall is held and its force is the load. Quasi-statically the rate does not
  enter (``--solver md`` runs damped dynamics at the deck's rate).
* strain: the deck's ``ystrain = Ly / Ly0 - 1`` with Ly the lattice's own
  y-extent (not the wall gap; SCENES.md says "from the wall gap"); reported
  here as the compressive strain 1 - Ly / Ly0.
* stress: the deck's ``pyy`` = bottom-wall force / (0.15 cm x Lx0), Lx0 the
  lattice's initial x-extent (45 mm at B = 0). The paper's text instead says
  the area is the centre-to-centre distance of the end magnets (40.5 mm at
  B = 0) times the thickness: 11 % higher stresses than the deck's. The deck's
  definition is used; ``results.json`` holds both areas.
* the lattice floats between the walls in the deck; with frictionless walls the
  whole lattice could slide sideways (a zero mode of the Hessian that would hide
  the buckling eigenvalue), so one bottom node's x is held (it carries no load).

Effective modulus: the least-squares slope of stress against compressive strain
over ``modulus_strain`` (default 0 to 0.5 %). Buckling: the first bifurcation
(lowest eigenvalue through zero) of the path, or where it dips to about zero
(an imperfect bifurcation, :func:`~.compression_buckling.buckling_onset`), its
strain interpolated from the rows, the mode as ``mode-B{B}mT.png``; cross-checked
(:func:`~.compression_buckling.cross_check`) at 0.95 and 1.05 x the onset load by
the fundamental state's stability and by pushes of both signs along the mode.

``--solver md``: each increment moves the wall over ``md_steps`` damped-MD steps,
then holds it and runs up to ``md_settle_steps`` more until the equilibrium check
(fmax 1e-5 N, not a saddle) passes; the actuation stage runs the same MD with its
time step and damping time scaled by sqrt(2.4 GPa / 3 MPa) (the soft lattice's
slower time scale). The deck's constant rate is not reproduced (docs/results.md). ``md_timestep`` 0
(the default) is the deck's 1e-4 ms where each stage is stable at it, else 0.9 x its stable limit
(:mod:`~magase.scenes.compression_md`); an explicit step above that is refused by name.
"""
from __future__ import annotations

import time
from functools import partial

import numpy as np

from .. import analysis
from ..calculators import Contact, ExternalField, Springs, UniformField
from ..errors import ParameterError
from ..parallel import map_tasks
from ..protocols import DisplacementLoading, FieldRamp
from ..protocols.locking import lock_shape
from ..solvers.inversion import inverted_triangles
from ..structures import compact_square_lattice
from .._progress import bars, note
from .common import frame, md_settings
from .compression_buckling import buckling_onset, cross_check, plot_mode
from .compression_md import fit_timestep
from .compression_walls import FLAT_K, _glue, _pin, check_travel, check_walls, walls_for  # noqa: F401
from .solve import make_calc

E_LOCKED_MPA = 2400.0  # MPa, the locked lattice (paper: Zou et al. 2023's SMP below Tg)
DECK = {"travel_mm": 8.0, "rate_mm_per_s": 0.1, "free_travel_mm": 0.5, "soft_A_mJ": 100.0,
        "soft_cutoff_mm": 0.5, "timestep_s": 1e-7, "viscous_g_per_s": 0.01}
ACTUATION_STEP_MT = 20.0
CURVED_FIELDS = (0.0, 20.0, 40.0, 60.0, 80.0, 100.0)  # mT: the authors' compression-curved/*.lam
FINE, FINE_STRAIN = 6, 0.012  # six steps of 0.2 % strain first
# snaps and bifurcations of the path bracketed to 1e-4 of Ly0 (0.01 % strain, the last digit the S2 tables
# give strains to; the follower's default, 1e-3 of the first step, is 2e-6 of Ly0: up to six more bisection
# trials of two relaxations each per snap or suspected snap, 8-15 s of the slowest curves' paths)
BRACKET_STRAIN = 1e-4


def actuate(B, lc, solver, backend, md, out, source="builder"):
    """(model, relaxed atoms) of the compact lattice actuated to B mT at 90 deg (0 -> B in 20 mT steps)."""
    if source == "published-curved":
        from ..io import read_lammps_data
        return read_lammps_data(_curved_file(B)), None
    model = compact_square_lattice(lc=lc)
    a = model.to_atoms()
    a.calc = make_calc(model, [Springs(), ExternalField(UniformField((0.0, 0.0, 0.0)))], backend)
    fields = np.unique(np.r_[np.arange(0.0, B, ACTUATION_STEP_MT), B])
    if md is not None:  # the unlocked lattice's time scale is sqrt(E_locked / E) longer: the same MD, rescaled
        import dataclasses
        s = float(np.sqrt(E_LOCKED_MPA / model.modulus()))
        md = fit_timestep(dataclasses.replace(md, timestep=md.timestep * s, friction=md.friction / s), a,
                          "the actuation at 3 MPa, its step x %.3g" % s, scale=s)
    res = FieldRamp(a, fields, angle_deg=90.0, solver=solver, fmax=1e-6 if solver == "exact" else 1e-5,
                    steps=500, md=md, dynamic=solver == "md", maxstep=5.0 if solver == "exact" else None
                    ).run(out, progress=bars(), plot=False)
    if res.failures:
        raise ParameterError(f"lattice-compression: the actuation to {B:g} mT did not relax "
                             f"({res.failures[-1].get('message', res.failures[-1])}); nothing to lock")
    return model, a


def _curved_file(B):
    """The authors' curved, locked lattice for field B (mT), found through published_input."""
    from .lattice import published_input
    if float(B) not in CURVED_FIELDS:
        raise ParameterError(f"lattice-compression: source='published-curved' has lattices for "
                             f"{', '.join(f'{b:g}' for b in CURVED_FIELDS)} mT only, got {B:g} mT")
    return published_input(f"lammps-data/compression-curved/square-achiral-compact-3x3-B{B:g}mT-curved.lam",
                           "source='builder'")


class Compression(DisplacementLoading):
    """The top wall moved down by ``displacements_mm``; rows add the deck's strain and stress.

    strain: 1 - Ly / Ly0 (Ly the lattice's y-extent); stress_MPa: bottom-wall force / (Lx0 h).
    A row whose atoms crossed a wall line (soft walls let an atom through) is recorded failed.
    """

    name = "compression"
    plots = [{"x": "strain_c", "y": ["stress_c_MPa"], "file": "stress_strain.png",
              "ylabel": "nominal compressive stress (MPa)"},
             {"x": "displacement_mm", "y": ["lambda_min_N_per_mm"], "file": "lowest_eigenvalue.png",
              "ylabel": "lowest eigenvalue (N/mm)"}]

    def __init__(self, atoms, bottom, top, displacements_mm, Lx0, Ly0, thickness, **kw):
        self.bottom, self.top = bottom, top
        self.Lx0, self.Ly0, self.h = float(Lx0), float(Ly0), float(thickness)
        self.states = {}  # row index -> relaxed positions (N, 3)
        super().__init__(atoms, top, displacements_mm, direction=(0.0, -1.0), **kw)

    def observe(self):
        row = super().observe()
        a = self.atoms
        row["inverted_triangles"], row["inverted_off_walls"] = self.inverted()
        y = a.positions[:, 1]
        Rb = np.asarray(a.calc.results["bottom_wall_reaction"], float)  # force the atoms push it with
        row["strain_c"] = 1.0 - float(y.max() - y.min()) / self.Ly0
        row["stress_c_MPa"] = -float(Rb[1]) / (self.Lx0 * self.h)
        row["bottom_force_N"] = -float(Rb[1])
        s_lo = float(((a.positions[:, :2] - self.bottom.position) @ self.bottom.normal).min())
        s_hi = float(((a.positions[:, :2] - self.top.position) @ self.top.normal).min())
        row["deepest_mm"] = -min(s_lo, s_hi)
        return row


    def _row(self, i, rel):
        # the relaxed state of every row, for the onset analysis (compression_buckling.buckling_onset: read
        # back from the trajectory it costs 0.3 s a frame, rounded to its 8 decimals)
        self.states[i] = self.atoms.get_positions().copy()
        return super()._row(i, rel)


    def inverted(self):
        """(all, off the walls): triangles inside out against the locked rest state (those of earlier
        increments included, which relax() does not count again), and those none of whose nodes is
        within a mesh size of a wall line: the lattice passing through itself. (A few corner triangles
        under a wall's point contact flip: a local contact artefact, which the stop rule lets pass.)"""
        model = self.atoms.calc.model
        tri = inverted_triangles(model, self.atoms.positions)
        if tri.size == 0:
            return 0, 0
        p = self.atoms.positions[:, :2]
        near = np.zeros(len(p), bool)
        reach = float(np.max(model.bond_r0))  # about the mesh size
        for w in (self.bottom, self.top):
            near |= (p - w.position) @ w.normal < reach
        return int(tri.size), int((~near[model.triangles[tri]].any(axis=1)).sum())


def passes_through_itself(row):
    """The compression's stop rule: triangles inside out away from the walls (in this increment or
    carried from an earlier one)."""
    if row.get("inverted_off_walls", 0) > 0:
        return (f"{row['inverted_off_walls']} triangles turned inside out away from the walls: the lattice "
                "passes through itself (no self-contact); the path beyond is a spring network's artefact")
    return None


def displacement_path(travel_mm, increments, Ly0):
    """Top-wall displacements (mm): ``FINE`` equal steps up to ``FINE_STRAIN`` of Ly0 (the modulus range
    and the straight lattice's early buckling resolved), then ``increments`` equal steps to the travel."""
    u_fine = min(FINE_STRAIN * Ly0, 0.5 * travel_mm)
    fine = np.linspace(0.0, u_fine, FINE + 1)[1:]
    return np.r_[fine, np.linspace(u_fine, travel_mm, int(increments) + 1)[1:]]


def effective_modulus(strain, stress, lo, hi):
    """(slope MPa, points) of stress against strain over lo <= strain <= hi (at least 2 points, the
    unloaded state (0, 0) included)."""
    strain, stress = np.r_[0.0, np.asarray(strain)], np.r_[0.0, np.asarray(stress)]
    m = (strain >= lo) & (strain <= hi)
    if m.sum() < 2:
        return None, int(m.sum())
    return float(np.polyfit(strain[m], stress[m], 1)[0]), int(m.sum())


def plot_curves(path, curves, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for label, c in curves.items():
        ls = "--" if label.endswith(", soft") else (":" if label.endswith(", glued") else "-")
        line, = ax.plot(100 * np.r_[0.0, c["strain"]], np.r_[0.0, c["stress_MPa"]], ls, lw=1.4, label=label)
        if c.get("buckling_strain") is not None:
            ax.plot(100 * c["buckling_strain"], c["buckling_stress_MPa"], "o", color=line.get_color(), ms=5)
    ax.set_xlabel("nominal compressive strain (%)  [1 - Ly / Ly0]")
    ax.set_ylabel("nominal compressive stress (MPa)  [F / (Lx0 h)]")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)


def compress_one(B, out, solver, backend, md, source, lc, wall, wall_stiffness, travel_mm, increments,
                 modulus_strain, check, self_contact=0.0, after_inversion="stop"):
    """Actuate (or read), lock and compress one lattice; returns its record.

    self_contact: N/mm, contact between the elastic boundary nodes (0: none, as the deck);
    after_inversion: "stop" ends the curve at the first increment whose triangles turned
    inside out (the lattice passing through itself: the path beyond it is a spring network's
    artefact), "continue" runs the travel to its end, those rows recorded as failures."""
    t0, c0_cpu = time.perf_counter(), time.process_time()
    sub = out / f"B{B:g}mT-{source}-{wall}-{solver}-{backend}"
    model, act = actuate(B, lc, solver, backend, md, sub / "actuation", source)
    t_act = time.perf_counter() - t0
    if act is not None:
        fit = analysis.body_rotations(act)
        E0 = model.modulus()
        locked, a = lock_shape(act, model, E_scale=E_LOCKED_MPA / E0, calculator=False)
    else:  # the authors' curved lattice: rest lengths and 2.4 GPa bonds are already in the file
        locked, a, fit = model, model.to_atoms(), None
    h = float(locked.info.get("thickness_mm", 1.5))
    p = a.positions[:, :2]
    Lx0, Ly0 = float(np.ptp(p[:, 0])), float(np.ptp(p[:, 1]))
    bottom, top = walls_for(locked, p, wall, wall_stiffness, h)
    check_walls(p, bottom, top)
    check_travel(travel_mm, float(top.position[1] - bottom.position[1]))
    terms = [Springs(), bottom, top]
    if self_contact > 0:
        terms.append(Contact(float(self_contact), groups={"elastic": _elastic_boundary(locked)}, name="self_contact"))
    a.calc = make_calc(locked, terms, backend)
    pin = _pin(a) if wall != "glued" else None
    glued = _glue(a) if wall == "glued" else None
    if md is not None:
        md = fit_timestep(md, a, "the locked lattice between the walls")
    c0 = analysis.body_centroids(a)  # the paper's text: area = end magnets' centre distance x h
    area_text = float(np.ptp(c0[:, 0]) * h) if len(c0) > 1 else None
    u = displacement_path(travel_mm, increments, Ly0)
    prot = Compression(a, bottom, top, u, Lx0, Ly0, h, solver=solver, fmax=1e-6 if solver == "exact" else 1e-5,
                       steps=500, md=md, dynamic=solver == "md", maxstep=None, bracket_tol=BRACKET_STRAIN * Ly0)
    if after_inversion == "stop":
        prot.stop_when = passes_through_itself
    start = a.get_positions().copy()
    res = prot.run(sub / "compression", progress=bars(), plot=True)
    t_comp = time.perf_counter() - t0 - t_act
    rows = res.rows
    strain = np.array([r["strain_c"] for r in rows])
    stress = np.array([r["stress_c_MPa"] for r in rows])
    disp = np.array([r["displacement_mm"] for r in rows])
    conv = np.array([bool(r.get("converged", 1)) for r in rows])
    # only equilibria make a modulus: rows that missed their tolerance (MD still moving) are left out
    E_eff, n_fit = effective_modulus(strain[conv], stress[conv], *modulus_strain)
    failures = list(res.failures)
    deep = [r for r in rows if wall == "soft" and r["deepest_mm"] > 0]
    if deep:
        failures.append({"increment": deep[0]["increment"], "message": f"an atom crossed a soft wall's line at "
                         f"{deep[0]['displacement_mm']:g} mm (the soft potential gives way): the curve past it "
                         "is not a compression; use wall='flat' or smaller increments"})
    rec = {"B_mT": B, "source": source, "wall": wall, "atoms": len(a), "pinned_atom": pin,
           "glued_nodes": None if glued is None else int(len(glued)),
           "Lx0_mm": Lx0, "Ly0_mm": Ly0, "thickness_mm": h,
           "area_deck_mm2": Lx0 * h,
           "area_paper_text_mm2": area_text,
           "magnet_rotation_inner_deg": None, "strain": strain.tolist(), "stress_MPa": stress.tolist(),
           "displacement_mm": disp.tolist(), "effective_modulus_MPa": E_eff, "modulus_points": n_fit,
           "modulus_strain_range": list(modulus_strain),
           "lambda_min_N_per_mm": [r.get("lambda_min_N_per_mm") for r in rows],
           "events": [{k: v for k, v in e.items() if k != "mode"} for e in prot.follower.events]
           if prot.follower else [],
           "failures": failures, "stopped": prot.stopped, "self_contact_N_per_mm": float(self_contact),
           "wall_time_actuation_s": t_act, "wall_time_compression_s": t_comp,
           "md_timestep_ms": None if md is None else md.timestep}
    if fit is not None:
        inner = np.abs(fit)[_inner(act)]
        rec["magnet_rotation_inner_deg"] = float(inner.mean())
    rec["buckling"] = None
    onset = buckling_onset(prot, rows, start, sub / "compression")
    if onset is not None:
        uc = onset["displacement_mm"]
        onset["strain"] = float(np.interp(uc, np.r_[0.0, disp], np.r_[0.0, strain]))
        onset["stress_MPa"] = float(np.interp(uc, np.r_[0.0, disp], np.r_[0.0, stress]))
        if onset.get("ideal_displacement_mm") is not None:
            onset["ideal_strain"] = float(np.interp(onset["ideal_displacement_mm"], np.r_[0.0, disp],
                                                    np.r_[0.0, strain]))
        fr = frame(a)
        fr.positions = onset.pop("state")
        mode = onset.pop("mode")
        if mode is not None:
            onset["mode_png"] = plot_mode(out / f"mode-B{B:g}mT-{source}-{wall}.png", fr, mode,
                                          f"B = {B:g} mT ({source}, {wall} walls): lowest mode at "
                                          f"{100 * onset['strain']:.2f} % strain ({onset['kind'].split(' (')[0]})")
            if check:
                onset["cross_check"] = cross_check(prot, uc, mode, onset.pop("before"))
        onset.pop("before", None)
        rec["buckling"] = onset
    rec["wall_time_s"] = time.perf_counter() - t0
    rec["cpu_time_s"] = time.process_time() - c0_cpu  # the wall time on an idle machine, near enough
    return rec


def _elastic_boundary(model):
    """Indices of the elastic (non-body) nodes with a contact radius: the lattice's free surfaces."""
    r = np.asarray(model.radius, float)
    return np.flatnonzero((r > 0) & (np.asarray(model.body) < 0))


def _curve(pair, **kw):
    """One (wall, B) curve of the sweep (a task of :func:`magase.parallel.map_tasks`), its progress line."""
    wall, B = pair
    rec = compress_one(B, wall=wall, **kw)
    bk, mod = rec["buckling"] or {}, rec["effective_modulus_MPa"]
    bad = f", {len(rec['failures'])} FAILED increments (results.json: failures)" if rec["failures"] else ""
    if rec["stopped"]:
        bad += (f"; stopped at {100 * rec['strain'][-1]:.1f} % strain (the lattice passes through itself; "
                f"-o self_contact=K keeps it apart), {rec['stopped']['not_run']} increments not run")
    note(f"B = {B:g} mT ({kw['source']}, {wall} walls): modulus "
         + (f"{mod:.1f} MPa" if mod is not None else "not measured (no equilibrium rows in the strain range)")
         + (f", buckles ({bk['kind'].split(' (')[0]}) at {100 * bk['strain']:.2f} % strain" if bk
            else ", no buckling in the travel") + f", {rec['wall_time_s']:.1f} s ({rec['cpu_time_s']:.1f} s CPU)"
         + bad)
    return rec


def _inner(atoms):
    from .lattice import _classes
    return _classes(atoms) == "inner"


def lattice_compression(out, quick, solver, backend, fields, source, walls, wall_stiffness, travel_mm, increments,
                        modulus_strain, cross_check_buckling, mesh_mm, md_timestep, md_damping, md_steps,
                        md_settle_steps=0, self_contact=0.0, after_inversion="stop"):
    md = None
    if solver == "md":
        md = md_settings(md_timestep, md_damping, md_steps)
        md.settle_steps = int(md_settle_steps)
    lo, hi = modulus_strain if len(modulus_strain) == 2 else (None, None)
    if lo is None or not lo < hi:
        raise ParameterError(f"lattice-compression: option modulus_strain: expected two increasing strains "
                             f"(lo,hi), got {list(modulus_strain)}")
    if source == "published-curved":  # every file needed, checked before the first curve
        for B in fields:
            _curved_file(B)
    pairs = [(wall, float(B)) for wall in walls for B in fields]  # one curve each, independent: tasks
    task = partial(_curve, out=out, solver=solver, backend=backend, md=md, source=source, lc=mesh_mm,
                   wall_stiffness=wall_stiffness, travel_mm=travel_mm, increments=increments,
                   modulus_strain=(lo, hi), check=cross_check_buckling, self_contact=self_contact,
                   after_inversion=after_inversion)
    recs = map_tasks(task, pairs, labels=[f"B{B:g}mT-{w}" for w, B in pairs], what="curve")
    by_wall = {}
    for (wall, B), rec in zip(pairs, recs):
        bk = rec["buckling"] or {}
        by_wall.setdefault(wall, {})[f"{B:g} mT"] = {
            "strain": rec["strain"], "stress_MPa": rec["stress_MPa"], "buckling_strain": bk.get("strain"),
            "buckling_stress_MPa": bk.get("stress_MPa")}
    plots = {w: plot_curves(out / f"stress_strain-{source}-{w}.png", c,
                            f"compact 3x3, locked at 2.4 GPa, {w} walls ({source})") for w, c in by_wall.items()}
    if len(by_wall) > 1:
        plots["walls"] = plot_curves(out / f"stress_strain-{source}-walls.png",
                                     {f"{k}, {w}": v for w, c in by_wall.items() for k, v in c.items()},
                                     f"compact 3x3, locked: wall models compared ({source})")
    trend = {}
    for w in walls:
        rw = [r for r in recs if r["wall"] == w]
        mod = [r["effective_modulus_MPa"] for r in rw]
        bk = [None if r["buckling"] is None else r["buckling"]["strain"] for r in rw]
        trend[w] = {"modulus_falls_with_B": bool(all(m is not None for m in mod) and np.all(np.diff(mod) < 0)),
                    "buckling_later_with_B": bool(all(b is not None for b in bk) and np.all(np.diff(bk) > 0))}
    rate = None
    if md is not None:  # mm/s: each increment's displacement over md_steps steps
        steps = np.diff(np.r_[0.0, displacement_path(travel_mm, increments, recs[0]["Ly0_mm"])])
        dt = recs[0]["md_timestep_ms"]  # the compression's, as chosen for the first curve (md_timestep 0: auto)
        rate = [float(1e3 * steps.min() / (md.steps * dt)), float(1e3 * steps.max() / (md.steps * dt))]
    return {"paper": {"trend": "curvier (higher B): lower effective modulus, later onset of global buckling",
                      "published_wall_time": "about 5.5 days per curve (LAMMPS, 8e8 steps)"},
            "deck": DECK, "parameters": {"E_locked_MPa": E_LOCKED_MPA, "walls": list(walls),
                                          "wall_stiffness_N_per_mm": wall_stiffness, "travel_mm": travel_mm,
                                          "increments": increments, "modulus_strain": [lo, hi],
                                          "mesh_mm": mesh_mm, "source": source, "self_contact_N_per_mm": self_contact,
                                          "after_inversion": after_inversion,
                                          "md_wall_rate_mm_per_s_range": rate},
            "curves": recs, "plots": plots, "trend": trend,
            "table": [{"B_mT": r["B_mT"], "wall": r["wall"], "modulus_MPa": r["effective_modulus_MPa"],
                       "buckling_strain": None if r["buckling"] is None else r["buckling"]["strain"],
                       "buckling_kind": None if r["buckling"] is None else r["buckling"]["kind"],
                       "cross_check_confirmed": None if r["buckling"] is None or "cross_check" not in r["buckling"]
                       else r["buckling"]["cross_check"]["confirmed"],
                       "wall_time_s": r["wall_time_s"], "cpu_time_s": r["cpu_time_s"],
                       "stopped_at_strain": r["strain"][-1] if r["stopped"] else None} for r in recs]}
