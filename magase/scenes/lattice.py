"""S2 scenes, first stage: lattices with weak magnets actuated by a uniform field (paper Sec. 3.2, Fig. 4).

``lattice-actuation``: the four lattices of Fig. 4 under a uniform field ramped to
80 mT at their published angles (270, 100, 70, 115 deg), springs + field torque
only, and the compact 3 x 3 lattice at 0 ... 100 mT with the rotation of its
magnets at each field. The compact lattice's moments alternate +x / -x (as the
published input); the field is perpendicular to them (90 deg), the direction
that turns neighbours the opposite ways. The paper's rotations (6.9, 13.5,
25.2 deg at 20, 40, 80 mT) are those of the four inner magnets; the rows hold
inner, edge, corner and mean rotations.

Dipole-dipole interaction is left out (SCENES.md): ``check_dipoles=True`` reruns
the compact ramp with it and reports the change of the rotations.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..solvers.hessian import calculator_terms
from .. import analysis
from ..calculators import Dipoles, ExternalField, Springs, UniformField
from ..errors import ParameterError
from ..protocols import FieldRamp
from ..structures import compact_square_lattice, square_lattice, triangular_lattice
from .._progress import bars, note
from .common import common_value, describe_terms, frame, md_settings, side_by_side
from .solve import make_calc

LATTICES = {"square-achiral": (lambda **k: square_lattice(**k), 270.0),
            "square-chiral": (lambda **k: square_lattice(chiral=True, **k), 100.0),
            "triangular-achiral": (lambda **k: triangular_lattice(**k), 70.0),
            "triangular-chiral": (lambda **k: triangular_lattice(chiral=True, **k), 115.0)}
PAPER_ROTATION = {0: 0.0, 20: 6.9, 40: 13.5, 80: 25.2}
PUBLISHED_INPUT = "lammps-data/square-achiral-compact-3x3.lam"  # under the authors' reference folder


def published_input(relative=PUBLISHED_INPUT, instead="compact_source='builder'"):
    """Path of one of the authors' files, ``relative`` to their reference folder: under
    $MAGASE_REFERENCE if set, else under ../shared/reference beside the clone.

    Absent, a ParameterError names the file, where it looked, and ``instead`` (what to use
    without it)."""
    env = os.environ.get("MAGASE_REFERENCE")
    roots = [Path(env)] if env else [Path(__file__).resolve().parents[2].parent / "shared" / "reference"]
    for root in roots:
        if (root / relative).is_file():
            return root / relative
    where = f"MAGASE_REFERENCE={env}" if env else f"{roots[0]} (../shared/reference beside the clone)"
    raise ParameterError(f"the authors' input {relative} is not in {where}; "
                         f"set MAGASE_REFERENCE to the folder holding lammps-data/, or use {instead}")


# mm: a free lattice may turn as a whole, a soft mode Newton takes in few steps
RAMP_MAXSTEP = 5.0


def rigid_fit(p0, p1):
    """Rotation (deg) of the best rigid fit of p1 (N, 2) onto p0, and p1 turned back onto p0."""
    c0, c1 = p0.mean(0), p1.mean(0)
    a, b = p0 - c0, p1 - c1
    th = np.arctan2((a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum(), (a * b).sum())
    c, s = np.cos(-th), np.sin(-th)
    back = (b @ np.array([[c, s], [-s, c]])) + c0
    return float(np.degrees(th)), back


def _ramp(model, B, angle, out, solver, backend, md, dipoles=False):
    a = model.to_atoms()
    field = ExternalField(UniformField((0.0, 0.0, 0.0)))
    terms = [Springs(), field] + ([Dipoles()] if dipoles else [])
    a.calc = make_calc(model, terms, backend)
    start = frame(a)
    ramp = FieldRamp(a, B, angle_deg=angle, solver=solver, fmax=1e-6 if solver == "exact" else 1e-5,
                     steps=500, md=md, dynamic=solver == "md",
                     maxstep=RAMP_MAXSTEP if solver == "exact" else None)
    res = ramp.run(out, progress=bars(), plot=False)
    return a, start, res


def _classes(atoms):
    """'inner' / 'edge' / 'corner' per body of a square lattice, from the centroids."""
    c = analysis.body_centroids(atoms)
    d = np.abs(c - c.mean(0))
    lim = d.max() - 1e-6 * max(d.max(), 1.0)
    edge_x, edge_y = d[:, 0] > lim - 1.0, d[:, 1] > lim - 1.0
    return np.where(edge_x & edge_y, "corner", np.where(edge_x | edge_y, "edge", "inner"))


def _rotations(row, atoms, cls):
    """Mean |rotation| (deg) of the inner, edge and corner magnets from a FieldRamp row."""
    names = analysis.rigid_fix(atoms).names
    rot = np.abs([row[f"rot_{n}_deg"] for n in names])
    out = {f"{k}_deg": float(rot[cls == k].mean()) for k in ("inner", "edge", "corner") if (cls == k).any()}
    return out | {"mean_deg": float(rot.mean())}


def neighbour_rotation(atoms, rot_deg):
    """Mean and max |rotation difference| (deg) of neighbouring magnets (centres closer than 1.2 x the
    nearest distance): zero when the lattice only turns as a whole."""
    c = analysis.body_centroids(atoms)
    d = np.hypot(*(c[:, None, :] - c[None]).transpose(2, 0, 1))
    near = d[np.triu_indices(len(c), 1)].min()
    i, j = np.nonzero(np.triu(d < 1.2 * near, 1))
    diff = np.abs(np.asarray(rot_deg)[i] - np.asarray(rot_deg)[j])
    return float(diff.mean()), float(diff.max()), int(len(i))


def _lattice_model(name, source, lc):
    if source == "published":  # the authors' data file with its own moments, read in place (never copied)
        from ..io import read_lammps_data
        return read_lammps_data(published_input(f"lammps-data/{name}.lam", "source='builder'"))
    return LATTICES[name][0](lc=lc)


def actuation(out, quick, solver, backend, lattices, source, B_max_mT, increments, compact_fields,
              compact_source, check_dipoles, mesh_mm, compact_mesh_mm, md_timestep, md_damping, md_steps,
              compact_springs="regular"):
    md = md_settings(md_timestep, md_damping, md_steps) if solver == "md" else None
    if compact_source == "published":
        published_input()  # a missing input fails now, not after the four lattices
    if source == "published":
        for name in lattices:
            published_input(f"lammps-data/{name}.lam", "source='builder'")
    lc = mesh_mm
    shapes_out, used = {}, {}  # used: what each run's model and terms actually were
    for name in lattices:
        angle = LATTICES[name][1]
        model = _lattice_model(name, source, lc)
        B = np.linspace(0.0, B_max_mT, increments + 1)  # B = 0 first: rows and plots start unloaded
        a, start, res = _ramp(model, B, angle, out / f"{name}-{source}-{solver}-{backend}", solver, backend, md)
        turn, back = rigid_fit(start.positions[:, :2], a.positions[:, :2])
        aligned = frame(a)
        aligned.positions[:, :2] = back
        png = side_by_side(out / f"{name}-{source}.png", [start, frame(a), aligned],
                           ["initial", f"{B_max_mT:g} mT at {angle:g} deg",
                            f"same, whole-lattice turn ({turn:.1f} deg) removed"], model, suptitle=name)
        rot_all = analysis.body_rotations(a)
        rot = np.abs(rot_all - turn)
        nb_mean, nb_max, nb_pairs = neighbour_rotation(a, rot_all)
        used[name] = {**model.describe(), "terms": describe_terms(calculator_terms(a.calc))}
        shapes_out[name] = {"field_angle_deg": angle, "atoms": model.n_atoms, "bonds": int(len(model.bonds)),
                            "magnets": int(len(model.magnets)), "png": png, "wall_time_s": res.wall_s,
                            "B_mT": [float(r["B_mT"]) for r in res.rows],
                            "lattice_turn_deg": turn, "net_moment_Am2": model.dipole.sum(0)[:2].tolist(),
                            "rotation_rel_mean_deg": float(rot.mean()), "rotation_rel_max_deg": float(rot.max()),
                            "neighbour_rotation_mean_deg": nb_mean, "neighbour_rotation_max_deg": nb_max,
                            "neighbour_pairs": nb_pairs, "source": source,
                            "pattern": model.info.get("pattern_signs", "from the data file"),
                            "failures": res.failures, "model": used[name]}
        note(f"{name}: {model.n_atoms} atoms, {B_max_mT:g} mT at {angle:g} deg, whole-lattice turn "
             f"{turn:.1f} deg, magnets turn {float(rot.mean()):.1f} deg relative to it, neighbours "
             f"{nb_mean:.1f} deg relative to each other")
    compact = _compact(out, compact_mesh_mm, solver, backend, md, compact_fields, compact_source, check_dipoles,
                       compact_springs)
    used["compact"] = compact["model"]
    if "dipole_check" in compact:
        used["compact-dipole-check"] = {**compact["model"], "terms": compact["dipole_check_terms"]}
    return {"paper": {"compact_rotation_deg": PAPER_ROTATION},
            "parameters": {"E_MPa": common_value(used, "E_MPa"), "thickness_mm": common_value(used, "thickness_mm"),
                           "moment_Am2": common_value(used, "moment_Am2"), "B_max_mT": B_max_mT,
                           "increments": increments, "mesh_mm": lc, "compact_mesh_mm": compact_mesh_mm,
                           "compact_springs": compact_springs,
                           "terms": common_value(used, "terms")},
            "lattices": shapes_out, "compact": compact}


def compact_model(lc, springs="regular"):
    """The builder's compact 3 x 3 lattice at mesh size lc (mm) with the spring rule ``springs``
    ("regular": the paper's; "area": area-weighted), both from the same gmsh mesh."""
    if springs == "regular":
        return compact_square_lattice(lc=lc)
    from ..continuum.lattice import compact_mesh, lattice_model
    return lattice_model(*compact_mesh(lc), springs)


def _compact(out, lc, solver, backend, md, fields, source, check_dipoles, springs="regular"):
    if source == "published":  # the authors' own input, read in place (never copied)
        springs = "the data file's bonds"  # the authors' input carries its own bond constants
        from ..io import read_lammps_data
        model = read_lammps_data(published_input())
    else:
        model = compact_model(lc, springs)
    B = [float(b) for b in fields]
    a, start, res = _ramp(model, B, 90.0, out / f"compact-{source}-{solver}-{backend}", solver, backend, md)
    cls = _classes(start)
    rows = [{"B_mT": b, **_rotations(r, a, cls)} for b, r in zip(B, res.rows)]
    side_by_side(out / "compact.png", [start, frame(a)], ["initial", f"{B[-1]:g} mT at 90 deg"], model,
                 suptitle="square-achiral-compact-3x3")
    note(f"compact 3x3 ({source}): inner magnets turn " + ", ".join(
        f"{r['inner_deg']:.2f}" for r in rows) + f" deg at {', '.join(f'{b:g}' for b in B)} mT")
    result = {"source": source, "springs": springs, "atoms": model.n_atoms, "field_angle_deg": 90.0, "rotations": rows,
              "wall_time_s": res.wall_s, "failures": res.failures,
              "model": {**model.describe(), "terms": describe_terms(calculator_terms(a.calc))}}
    if check_dipoles:
        ad, _, resd = _ramp(model, B, 90.0, out / f"compact-{source}-dipoles-{solver}-{backend}", solver, backend, md,
                            dipoles=True)
        with_dd = []
        for b, rr, r in zip(B, resd.rows, rows):
            rd = _rotations(rr, ad, cls)
            with_dd.append({"B_mT": b, "inner_deg": rd["inner_deg"],
                            "change_inner_deg": rd["inner_deg"] - r["inner_deg"],
                            "change_mean_deg": rd["mean_deg"] - r["mean_deg"]})
        result["dipole_check"] = with_dd
        result["dipole_check_terms"] = describe_terms(calculator_terms(ad.calc))
    return result
