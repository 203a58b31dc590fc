"""The main job, ``magase run beam-relax``: the S1 beam bent into an arc by hand, relaxed.

Springs and magnet-magnet forces only; writes ``beam.extxyz`` (the start, a
frame every 5 solver steps, the end), ``observables.csv`` (energy and magnet
distance per frame, for ``magase plot``) and ``results.json``.
"""
from __future__ import annotations

import time

import numpy as np

from ..protocols.base import viewer_frame
from .. import _progress
from .common import Scene
from .options import Option

OPTIONS = (
    Option("E", "float", 100.0, "MPa", "Young's modulus of the beam", lo=0.0, lo_open=True),
    Option("angle", "float", 150.0, "deg", "initial bend of the beam (total arc angle)", lo=-180.0, hi=180.0),
    Option("fmax", "float", 1e-5, "N", "force tolerance of the relaxation", lo=0.0, lo_open=True),
    Option("steps", "int", 3000, "", "solver step budget", lo=1),
    Option("lc_beam_mm", "float", 0.3, "mm", "mesh size on the beam (cases: 4 mm, quick 6 mm)", lo=0.0,
           lo_open=True, quick=0.6),
)


def beam_relax(out, quick, solver, backend, E, angle, fmax, steps, lc_beam_mm):
    from ase.io import write

    from ..analysis import body_rotations, rigid_fix, rows_to_csv
    from ..deform import bend
    from ..protocols import make_calculator, relax
    from ..structures import beam_with_magnets

    model = beam_with_magnets(E=E, lc=6.0 if quick else 4.0, lc_beam=lc_beam_mm)
    _progress.note(f"meshed the beam: {model.n_atoms} atoms, {len(model.bonds)} bonds")
    atoms = model.to_atoms()
    atoms.set_positions(bend(model, angle), apply_constraint=False)
    atoms.calc = make_calculator(model, backend, terms=("springs", "dipoles"))
    fix = rigid_fix(atoms)
    traj = out / "beam.extxyz"
    traj.unlink(missing_ok=True)
    rows, last = [], [time.perf_counter()]

    def record():
        c, _ = fix.poses(atoms)
        rows.append({"frame": len(rows), "energy_mJ": float(atoms.get_potential_energy()),
                     "magnet_distance_mm": float(np.linalg.norm(c[1] - c[0]))})
        write(traj, viewer_frame(atoms, results=True), format="extxyz", append=len(rows) > 1)
        now = time.perf_counter()
        if now - last[0] > 1.0:  # a progress line at most every second
            last[0] = now
            _progress.note(f"frame {len(rows) - 1}: energy {rows[-1]['energy_mJ']:.6g} mJ, "
                           f"magnet distance {rows[-1]['magnet_distance_mm']:.3f} mm")

    record()
    e0 = rows[0]["energy_mJ"]
    r = relax(atoms, solver, fmax=fmax, steps=steps, logfile=str(out / "relax.log"), observer=(record, 5))
    record()
    (out / "observables.csv").write_text(rows_to_csv(rows))
    _progress.note(f"relaxed: {r.steps} steps, converged {r.converged}")
    return {"solver": r.solver,
            "parameters": {"E_MPa": E, "bend_deg": angle, "lc_beam_mm": lc_beam_mm,
                           "fmax_N": fmax, "thickness_mm": model.describe()["thickness_mm"], "steps": steps},
            "atoms": len(atoms), "bonds": int(len(model.bonds)),
            "converged": r.converged, "steps": r.steps, "message": r.message,
            "energy_start_mJ": float(e0), "energy_end_mJ": float(atoms.get_potential_energy()),
            "term_energies_mJ": atoms.calc.results["term_energies"],
            "magnet_distance_mm": rows[-1]["magnet_distance_mm"],
            "body_angles_deg": body_rotations(atoms).tolist(),
            "failures": [] if r.converged else [r.message], "trajectory": str(traj),
            "plots": [{"x": "frame", "y": ["energy_mJ"], "file": "energy.png", "ylabel": "energy (mJ)"},
                      {"x": "frame", "y": ["magnet_distance_mm"], "file": "magnet_distance.png",
                       "ylabel": "magnet distance (mm)"}]}


BEAM_RELAX = Scene("beam-relax", "S1 beam with two magnets, bent into an arc by hand, relaxed (springs + dipoles)",
                   beam_relax, OPTIONS, default_solver="auto")
