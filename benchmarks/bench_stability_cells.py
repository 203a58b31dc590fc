"""Single cells of the stability map rerun with their warnings recorded (docs/stability.md, "Item 6").

    python benchmarks/bench_stability_cells.py

The full maps' cells that end on another minimum than the reference (and the exact cells of the same
steps), each relaxed once by :func:`magase.study.stability.run_cell` with the map's budgets; prints the
status, steps, energy, CPU seconds and the MagaseWarnings the relaxation gave.
"""
from magase.study.stability import run_cell
from magase.study.stability_steps import STEPS

CELLS = [("lattice-compression", "compression past buckling", "exact", True),
         ("cell-buckling", "symmetric bifurcation", "exact", False),
         ("cell-buckling", "symmetric bifurcation", "precon-lbfgs", False),
         ("cell-buckling", "symmetric bifurcation", "lbfgs", False),
         ("beam-stability", "snap to folded", "exact", False),
         ("beam-stability", "snap to folded", "newton", False),
         ("chain-tensile", "first phase snap", "exact", False)]

if __name__ == "__main__":
    for scene, name, solver, quick in CELLS:
        step = next(s for s in STEPS[scene] if s.name == name)
        rec = run_cell(step.prepare(quick), solver, None, 1e-6 if solver == "exact" else 1e-5,
                       3000 if quick else 10000, 20000 if quick else 50000, 8.0 if quick else 30.0)
        print(f"{scene} ({'quick' if quick else 'full'}) {name}: {solver}: {rec['status']}, {rec['steps']} steps, "
              f"E {rec['energy_mJ']:.6f} mJ, {rec['cpu_s']:.1f} s CPU, warned: {rec['warnings'] or 'nothing'}",
              flush=True)
