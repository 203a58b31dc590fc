"""S3: the cellular solid buckling under a coil (paper Sec. 3.3, Figs. 6-7; SCENES.md S3).

``cell-buckling``: nine out-of-plane magnets (0.07 A m^2 along +z) in the
elastomer with nine holes' worth of circular holes, the central magnet held
(no translation, no rotation), the coil a point dipole on the axis below the
centre (the decks: 1.5 cm below, 292 emu = 0.292 A m^2 per ampere), contact
between elastomer boundary nodes (the decks: kn = 5e6 dyn/cm = 5 N/mm).
The current is raised in steps (relaxed after each, SCENES.md: 0.1 A) to
``current_max_A`` and lowered again from the collapsed state to 0.

Each sweep is a :class:`~magase.protocols.CurrentRamp`: quasi-static, every
increment relaxed by the exact Newton solver without leaving its branch; the
jump (a snap at a limit point of the imperfect mesh, or a bifurcation where
the lowest eigenvalue crosses zero) is bisected to ``bracket_A`` and recorded
with the eigenvalues at both ends (``results.json["up"]["events"]``). The
buckling current is that bracket on the way up, the unbuckling current the
one on the way down; a sweep that never jumps is recorded as "no buckling up
to X A", never as a number.

Beyond the paper: ``stack`` sub-magnets through the 15 mm thickness, each in
the coil's field at its own height (``stack_base``: the plane at the stacks'
mid-height or at their lower face), and ``magnet_dipoles`` (the magnets'
mutual repulsion), :mod:`magase.calculators.stacks`. ``magnets`` (a model of
:mod:`magase.magnets`, ``point`` the paper's): with a finite model each magnet
is a d 2.5 x h 15 mm cylinder (the stack of five), the coil's field integrated
over its volume (:class:`~magase.magnets.external.FiniteField`, exact up to a
converged quadrature) and, with ``magnet_dipoles``, the magnet-magnet
interaction by that model (:class:`~magase.magnets.FiniteMagnets`).

Order parameter: the twist, the mean change (deg) of the outer magnets' polar
angle about the centre magnet (:func:`twist_deg`): 0 at rest and on the
symmetric branch, of one sign or the other for the two mirror-image collapsed
patterns (the holes inside the square flatten into ellipses along one
diagonal or the other, the outer ring turns about the held centre). The
holes' anisotropy (second moments of their rim nodes, :func:`hole_anisotropy`)
is recorded beside it. :func:`classify` calls a state buckled when |twist|
is above ``BUCKLED_TWIST_DEG``.
"""
from __future__ import annotations

import numpy as np

from .. import analysis, units
from ..calculators import Contact, Springs
from ..calculators.fields import DipoleSource
from ..calculators.stacks import stack_heights
from ..errors import ParameterError
from ..protocols import CurrentRamp
from ..protocols.base import read_trajectory
from ..solvers.hessian import calculator_terms
from ..structures import cellular_solid
from .._progress import bars, note
from .common import describe_terms, md_settings, side_by_side
from .lattice import published_input
from .solve import make_calc
from .cell_magnets import (MAGNET_DIAMETER_MM, MAGNET_THICKNESS_MM, TABLE, check_source,  # noqa: F401 (TABLE: re-exported)
                           check_source_outside, magnet_shape, magnet_terms)

PAPER = {"buckling_A": 2.5, "unbuckling_A": 1.7}
EXPERIMENT = {"buckling_A": 3.85, "unbuckling_A": 2.9}  # Tipton et al. 2012, as the paper quotes them
PUBLISHED_DATA = "lammps-data/cell-lc025.lam"
DECK = {"source_z_cm": -1.5, "moment_per_A_emu": 292.0, "kn_dyn_per_cm": 5e6}  # in.buckle / in.unbuckle
SOURCE_Z_MM = DECK["source_z_cm"] * units.factor("cm")
MOMENT_PER_A = DECK["moment_per_A_emu"] * units.factor("emu")  # A m^2 per A
CONTACT_N_PER_MM = DECK["kn_dyn_per_cm"] * units.factor("dyn/cm")
BUCKLED_TWIST_DEG = 5.0  # |twist| (deg) above which a state counts as buckled
MAXSTEP_MM = 3.0  # exact Newton: the collapse moves the outer magnets ~10 mm; 0.5 mm steps crawl there
CELL_MM, HOLE_R_MM, N_CELLS = 10.0, 4.75, 3  # the published geometry (gmsh_cellular_structure.py)


# ------------------------------------------------------------------ the model
def cell_model(source="builder", lc=0.25, hole_rims="halved"):
    """The S3 model: the builder's (mm, lc in mm) or the authors' data file read in place."""
    if source == "published":
        from ..io import read_lammps_data
        return read_lammps_data(published_input(PUBLISHED_DATA, "source='builder'"))
    return cellular_solid(lc=float(lc), hole_rims=hole_rims)


def structure_centre(model):
    """Centre (mm) of the elastomer's bounding box."""
    p = model.positions[model.body < 0]
    return 0.5 * (p.min(0) + p.max(0))


def centre_magnet(model):
    """Index of the magnet body at the structure's centre: the builder names it
    (``info["centre_magnet"]``); for the authors' file it is the magnet nearest the centre."""
    name = model.info.get("centre_magnet")
    if name is not None and name in model.body_names:
        return model.body_names.index(name)
    mags = model.magnets
    k = int(np.argmin(np.linalg.norm(model.positions[mags] - structure_centre(model), axis=1)))
    return int(model.body[mags[k]])


def magnet_body(model, held):
    """Body index of the magnet named ``held`` ("centre", a body name, or a body index as text)."""
    magnet_bodies = sorted(int(model.body[i]) for i in model.magnets)
    names = [model.body_names[b] for b in magnet_bodies]
    if held == "centre":
        return centre_magnet(model)
    if held in model.body_names:
        b = model.body_names.index(held)
    elif str(held).isdigit() and int(held) < len(model.body_names):
        b = int(held)
    else:
        parts = sorted(set(model.part_names.values()) | set(model.materials))
        what = "a part, not a magnet" if held in parts else "not a body of this model"
        raise ParameterError(f"held: {held!r} is {what}; expected 'centre', 'none' or one of the magnets "
                             f"{', '.join(names)}")
    if b not in magnet_bodies:
        raise ParameterError(f"held: body {model.body_names[b]!r} is rigid but carries no magnet; expected "
                             f"'centre', 'none' or one of the magnets {', '.join(names)}")
    return b


def contact_group(model):
    """The elastomer's boundary nodes: the builder's "Elastic" part, the data file's type 2."""
    names = set(model.part_names.values())
    return "elastic_boundary" if "elastic_boundary" in names else "Elastic"


# ------------------------------------------------------------------ observables
def rim_nodes(model, tol=0.05):
    """[(rim node indices, checkerboard sign)] of the holes inside the square (published layout)."""
    c0 = structure_centre(model)
    half = N_CELLS * CELL_MM / 2
    el = np.flatnonzero((model.body < 0) & (model.radius > 0))
    out = []
    for j in range(1, N_CELLS):
        for i in range(1, N_CELLS):
            c = c0 + (-half + i * CELL_MM, -half + j * CELL_MM)
            r = np.linalg.norm(model.positions[el] - c, axis=1)
            rim = el[np.abs(r - HOLE_R_MM) < tol]
            if len(rim) < 8:
                raise ParameterError(f"hole at {c.round(3).tolist()} mm: found {len(rim)} rim nodes; the order "
                                     "parameter needs the published hole layout (10 mm cells, 4.75 mm radius)")
            out.append((rim, (-1.0) ** (i + j)))
    return out


def hole_anisotropy(positions, rims):
    """Per hole: sqrt((Cxx - Cyy)^2 + 4 Cxy^2) / (Cxx + Cyy) of its rim nodes' second moment C
    (0 for a circle, 1 for a hole flattened to a slit), any orientation."""
    e = []
    for rim, _ in rims:
        q = positions[rim, :2] - positions[rim, :2].mean(0)
        cxx, cyy, cxy = (q[:, 0] ** 2).mean(), (q[:, 1] ** 2).mean(), (q[:, 0] * q[:, 1]).mean()
        e.append(np.hypot(cxx - cyy, 2 * cxy) / (cxx + cyy))
    return np.array(e)


def twist_deg(centroids, rest, centre):
    """Mean change (deg) of the other bodies' polar angle about body ``centre``, from ``rest``
    (both (K, 2) mm): the collapsed pattern's turn, signed."""
    others = np.arange(len(rest)) != centre
    a = centroids[others] - centroids[centre]
    b = rest[others] - rest[centre]
    d = np.angle((a[:, 0] + 1j * a[:, 1]) / (b[:, 0] + 1j * b[:, 1]))
    return float(np.degrees(d.mean()))


def body_centroids(positions, model):
    """(K, 2) mm mass-weighted centroids of the model's bodies at ``positions`` (N, 2+)."""
    K = int(model.body.max()) + 1
    sel = model.body >= 0
    w = model.masses[sel]
    c = np.zeros((K, 2))
    for d in range(2):
        c[:, d] = np.bincount(model.body[sel], w * positions[sel, d], K) / np.bincount(model.body[sel], w, K)
    return c


def state_twist(positions, model):
    """The twist (deg) of a configuration of ``model`` (:func:`twist_deg`)."""
    return twist_deg(body_centroids(positions, model), body_centroids(model.positions, model), centre_magnet(model))


def classify(twist):
    """'buckled' or 'unbuckled' from the twist (deg)."""
    return "buckled" if abs(twist) > BUCKLED_TWIST_DEG else "unbuckled"


# ------------------------------------------------------------------ one sweep
def _sweep(model, atoms, currents, out, solver, backend, md, bracket, rims):
    rest = body_centroids(model.positions, model)
    centre = centre_magnet(model)

    def observe(a):
        tw = twist_deg(body_centroids(a.positions, model), rest, centre)
        e = hole_anisotropy(a.positions, rims)
        return {"twist_deg": tw, "buckled": int(classify(tw) == "buckled"), "hole_anisotropy": float(e.mean()),
                **{f"hole{k}_anisotropy": float(x) for k, x in enumerate(e)}}

    ramp = CurrentRamp(atoms, currents, solver=solver, fmax=1e-6 if solver == "exact" else 1e-5,
                       steps=500 if solver != "md" else 2000, md=md, dynamic=solver == "md",
                       observables=[observe], bracket_tol=bracket, maxstep=MAXSTEP_MM if solver == "exact" else None)
    ramp.plots = ramp.plots + [{"x": "current_A", "y": ["twist_deg"], "file": "twist.png",
                                "ylabel": "twist of the outer magnets (deg)"}]
    return ramp.run(out, progress=bars())


def _jump(res, rows, direction):
    """The jump of a sweep: the event's bracket, or the increments around the first change of class."""
    cls = [r["buckled"] for r in rows]
    start = cls[0]
    k = next((i for i, c in enumerate(cls) if c != start), None)
    events = [e for e in (res.get("events") or []) if e["kind"] in ("snap", "bifurcation")]
    ev = next((e for e in events if e["increment"] == k), None)
    if k is None:
        top = rows[-1]["current_A"]
        what = "buckling" if direction == "up" else "unbuckling"
        return {"found": False, "text": f"no {what} {'up' if direction == 'up' else 'down'} to {top:g} A",
                "events": events}
    out = {"found": True, "increment": k, "jump_at_A": rows[k]["current_A"],
           "last_before_A": rows[k - 1]["current_A"] if k else None}
    if ev is not None and ev["increment"] == k:
        out.update({"bracket_A": sorted(ev["bracket"]), "critical_A": ev["critical"], "kind": ev["kind"],
                    "source": "bisected event"})
    else:  # MD, or an event elsewhere: the increments themselves bracket it
        lo, hi = sorted((rows[k - 1]["current_A"], rows[k]["current_A"])) if k else (rows[k]["current_A"],) * 2
        out.update({"bracket_A": [lo, hi], "critical_A": 0.5 * (lo + hi), "kind": "class change",
                    "source": "increments"})
    out["other_events"] = [e for e in events if e is not ev]
    out["text"] = f"{out['critical_A']:.3f} A (bracket {out['bracket_A'][0]:.4f}-{out['bracket_A'][1]:.4f} A)"
    return out


def eigen_critical(rows, k):
    """Critical current from the lowest eigenvalues of the stable states before increment k.

    At a limit point lambda_min ~ sqrt(I_c - I) (lambda^2 linear in I); at a bifurcation
    lambda_min ~ (I_c - I). Both extrapolations from the last two stable states are given.
    """
    st = [(r["current_A"], r.get("lambda_min_N_per_mm")) for r in rows[:k]
          if r.get("lambda_min_N_per_mm") is not None and r["lambda_min_N_per_mm"] > 0]
    if len(st) < 2:
        return None
    (i1, l1), (i2, l2) = st[-2], st[-1]
    fold = i2 + l2**2 * (i2 - i1) / (l1**2 - l2**2) if l1**2 != l2**2 else None
    lin = i2 + l2 * (i2 - i1) / (l1 - l2) if l1 != l2 else None
    return {"limit_point_A": fold, "bifurcation_A": lin, "from_A": [i1, i2],
            "lambda_N_per_mm": [l1, l2], "lambda_at_0A_N_per_mm": rows[0].get("lambda_min_N_per_mm")}


# ------------------------------------------------------------------ the scene
def buckling(out, quick, solver, backend, source, lc_mm, hole_rims, current_max_A, current_step_A, bracket_A,
             source_z_mm, moment_per_A, contact_N_per_mm, held, stack, stack_base, magnet_dipoles,
             md_timestep, md_damping, md_steps, magnets="point"):
    md = md_settings(md_timestep, md_damping, md_steps) if solver == "md" else None
    model = cell_model(source, lc_mm, hole_rims)
    pos = (*structure_centre(model), float(source_z_mm))
    if magnets != "point":
        h = MAGNET_THICKNESS_MM
        check_source_outside(model, pos, MAGNET_DIAMETER_MM / 2, (-h / 2, h / 2) if stack_base == "mid" else (0.0, h))
    else:
        check_source(model, pos, [0.0] if stack == 1 else stack_heights(MAGNET_THICKNESS_MM, int(stack), stack_base))
    hold = None if held == "none" else magnet_body(model, held)
    rims = rim_nodes(model)
    coil = DipoleSource(pos, (0.0, 0.0, float(moment_per_A)), 0.0)
    terms = [Springs(), *magnet_terms(coil, stack, stack_base, magnet_dipoles, magnets), Contact(float(contact_N_per_mm), groups={"ela": contact_group(model)})]
    atoms = model.to_atoms()
    atoms.calc = make_calc(model, terms, backend)
    if hold is not None:
        analysis.rigid_fix(atoms).set_dof(hold, "fixed")
    n = int(round(float(current_max_A) / float(current_step_A)))
    up = np.round(np.arange(n + 1) * float(current_step_A), 10)
    down = up[::-1]
    note(f"{model.n_atoms} atoms ({source}{', lc ' + format(lc_mm, 'g') + ' mm' if source == 'builder' else ''}); "
         f"current 0 -> {up[-1]:g} -> 0 A in {current_step_A:g} A steps")
    tag = f"{solver}-{backend}"
    r_up = _sweep(model, atoms, up, out / f"up-{tag}", solver, backend, md, bracket_A, rims)
    note(f"up sweep: {r_up.wall_s:.1f} s")
    r_dn = _sweep(model, atoms, down, out / f"down-{tag}", solver, backend, md, bracket_A, rims)
    note(f"down sweep: {r_dn.wall_s:.1f} s")
    import json
    res_up = json.loads((out / f"up-{tag}" / "results.json").read_text())
    res_dn = json.loads((out / f"down-{tag}" / "results.json").read_text())
    j_up, j_dn = _jump(res_up, r_up.rows, "up"), _jump(res_dn, r_dn.rows, "down")
    # with no jump in the sweep, the extrapolation says how far above its top the instability lies
    eig = eigen_critical(r_up.rows, j_up["increment"] if j_up["found"] else len(r_up.rows))
    hyst = _hysteresis(out / "hysteresis.png", r_up.rows, r_dn.rows, j_up, j_dn)
    snaps = _snapshots(out, model, out / f"up-{tag}", out / f"down-{tag}", r_up.rows, r_dn.rows, j_up, j_dn)
    note(f"buckles: {j_up['text']}; unbuckles: {j_dn['text']}")
    cols = ("current_A", "twist_deg", "hole_anisotropy", "buckled", "spread_mm", "lambda_min_N_per_mm", "energy_mJ", "steps",
            "status")
    return {"paper": PAPER, "experiment": EXPERIMENT,
            "model": {**model.describe(), "atoms": model.n_atoms, "bonds": int(len(model.bonds)),
                      "source": source, "lc_mm": lc_mm if source == "builder" else 0.25,
                      "hole_rims": hole_rims if source == "builder" else "published (data file)",
                      "terms": describe_terms(calculator_terms(atoms.calc)),
                      "held": None if hold is None else model.body_names[hold]},
            "coil": {"position_mm": list(pos), "moment_per_A_Am2": float(moment_per_A)},
            "magnets": {"model": magnets, "shape": None if magnets == "point" else magnet_shape().spec(),
                        "plane_at": stack_base if (stack > 1 or magnets != "point") else None,
                        "sub_magnets": int(stack), "heights_mm": None if stack == 1 else
                        stack_heights(MAGNET_THICKNESS_MM, int(stack), stack_base).tolist(),
                        "magnet_magnet": bool(magnet_dipoles)},
            "buckling": j_up, "unbuckling": j_dn,
            "buckling_current_A": j_up.get("critical_A") if j_up["found"] else j_up["text"],
            "unbuckling_current_A": j_dn.get("critical_A") if j_dn["found"] else j_dn["text"],
            "eigenvalue_critical": eig,
            "up": {"rows": [{c: r.get(c) for c in cols} for r in r_up.rows], "events": res_up["events"],
                   "wall_time_s": r_up.wall_s, "failures": r_up.failures},
            "down": {"rows": [{c: r.get(c) for c in cols} for r in r_dn.rows], "events": res_dn["events"],
                     "wall_time_s": r_dn.wall_s, "failures": r_dn.failures},
            "sweep_wall_time_s": r_up.wall_s + r_dn.wall_s,
            "png": {"hysteresis": hyst, "snapshots": snaps}}


def _hysteresis(path, up, down, j_up, j_dn):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.plot([r["current_A"] for r in up], [r["twist_deg"] for r in up], "o-", ms=3, label="current up")
    ax.plot([r["current_A"] for r in down], [r["twist_deg"] for r in down], "s--", ms=3, label="current down")
    for j, c in ((j_up, "C0"), (j_dn, "C1")):
        if j["found"]:
            ax.axvspan(*j["bracket_A"], color=c, alpha=0.3)
    for x, t in ((PAPER["buckling_A"], "paper up"), (PAPER["unbuckling_A"], "paper down")):
        ax.axvline(x, color="grey", lw=0.8, ls=":")
        ax.annotate(t, (x, 0), rotation=90, fontsize=7, color="grey", va="bottom")
    ax.set_xlabel("coil current (A)")
    ax.set_ylabel("twist of the outer magnets about the centre (deg)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return str(path)


def _snapshots(out, model, up_dir, dn_dir, up, down, j_up, j_dn):
    """PNG at 0 A, just before and after each jump, and at the top current."""
    fu = read_trajectory(up_dir / "trajectory.extxyz")
    fd = read_trajectory(dn_dir / "trajectory.extxyz")
    picks = [(fu[0], f"{up[0]['current_A']:g} A")]
    for frames, rows, j, way in ((fu, up, j_up, "up"), (fd, down, j_dn, "down")):
        if j["found"] and j["increment"] > 0:
            k = j["increment"]
            picks += [(frames[k - 1], f"{rows[k - 1]['current_A']:g} A ({way}, before)"),
                      (frames[k], f"{rows[k]['current_A']:g} A ({way}, after)")]
        if way == "up":
            picks.append((fu[-1], f"{up[-1]['current_A']:g} A (top)"))
    pngs = []
    for k in range(0, len(picks), 3):
        chunk = picks[k:k + 3]
        path = out / f"snapshots-{k // 3 + 1}.png"
        outc = [f"{classify(t)} (twist {t:.1f} deg)" for t in (state_twist(f.positions, model) for f, _ in chunk)]
        side_by_side(path, [f for f, _ in chunk], [t for _, t in chunk], model, outcomes=outc)
        pngs.append(str(path))
    return pngs


__all__ = ["buckling", "cell_model", "centre_magnet", "classify", "hole_anisotropy", "rim_nodes", "twist_deg", "state_twist",
           "eigen_critical", "PAPER", "EXPERIMENT"]
