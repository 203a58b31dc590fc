"""Damped rigid-body MD, each engine in its own loop: magase's ViscousVerlet against LAMMPS' ``run N``.

The comparison issue 16 asks for: not one Python round trip per LAMMPS call, but LAMMPS running N
steps itself with the fixes magase writes for damped MD (``fix rigid/nve molecule`` for the bodies,
``fix nve`` for the rest, ``fix langevin`` at T = 0 as the drag, ``fix efield`` for the field),
against magase's ViscousVerlet + FixRigid on the same published data file, the same terms
(springs + dipoles with a 40 mm cutoff + 80 mT, + contact where the file has contact diameters),
the same time step (half the stability limit magase computes), one core. Blocks of the two are
interleaved so that a change in the machine's load hits both alike; medians per step are reported.

    python benchmarks/bench_native.py [--steps 200] [--blocks 3] [--files square-achiral.lam ...]

magase runs twice: ViscousVerlet (one ASE round trip per step) and FusedViscousVerlet
(the same steps inside one compiled loop between observer calls). ``bench_backends.py`` reports
the fused driver against LAMMPS' loop beside the evaluation comparisons, in one run.
"""
from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

from magase.calculators import Dipoles, MagnetoMechanical, UniformField
from magase.calculators.contact import Contact
from magase.calculators.lammps import lammps_status, load_lammps
from magase.calculators.lammps_deck import write_lammps_input
from magase.errors import ParameterError
from magase.io import read_lammps_data
from magase.solvers import stable_timestep
from magase.solvers.damped import ViscousVerlet
from magase.solvers.fused import FusedViscousVerlet

REF = Path(os.environ.get("MAGASE_REFERENCE", Path(__file__).resolve().parents[2] / "shared" / "reference"))
FILES = {
    "beam-w2dip-100.0MPa.lam": "beam-w2dip-100.0MPa-rigid-ID.txt",
    "cell-lc025.lam": None,
    "square-achiral.lam": None,
    "square-achiral-compact-3x3.lam": None,
}
DAMPING_MS = 1.0  # ms: drag m v / damping (Langevin at T = 0; ViscousVerlet friction 1 / damping)


def terms(model):
    t = ["springs", Dipoles(40.0)]
    if (model.radius > 0).any():
        t.append(Contact(100.0))
    return t


def open_deck(deck, folder):
    """A quiet LAMMPS instance that has run ``deck`` (a file in ``folder``, which its paths are relative to)."""
    lmp = load_lammps().lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        lmp.file(deck.name)
    finally:
        os.chdir(cwd)
    return lmp


def lammps_runner(model, dt_ms, folder):
    """A LAMMPS instance set up from magase's deck (10 warm-up steps run); returns run(n) -> seconds."""
    deck = write_lammps_input(model, folder, terms=terms(model), field=UniformField((0.0, 80.0, 0.0)),
                              md={"timestep_ms": dt_ms, "steps": 10, "damping_ms": DAMPING_MS, "thermo": 10**9})
    lmp = open_deck(deck, folder)

    def run(n):
        t0 = time.perf_counter()
        lmp.command(f"run {int(n)} pre no post no")
        return time.perf_counter() - t0
    return run, lmp


def magase_runner(model, dt_ms, driver=ViscousVerlet):
    atoms = model.to_atoms()
    atoms.calc = MagnetoMechanical(model, terms=terms(model), field=UniformField((0.0, 80.0, 0.0)))
    dyn = driver(atoms, dt_ms, friction=1.0 / DAMPING_MS)
    dyn.run(10)

    def run(n):
        t0 = time.perf_counter()
        dyn.run(int(n))
        return time.perf_counter() - t0
    return run


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200, help="MD steps per block")
    ap.add_argument("--blocks", type=int, default=3, help="interleaved blocks per engine")
    ap.add_argument("--files", nargs="*", default=list(FILES), help="published data files")
    a = ap.parse_args(argv)
    ok, why = lammps_status()
    if not ok:
        raise SystemExit(f"LAMMPS backend unavailable: {why}")
    data = REF / "lammps-data"
    if not data.is_dir():
        raise SystemExit(f"published data files not found at {data} (set MAGASE_REFERENCE)")
    print(f"LAMMPS {why}; damped rigid-body MD, {a.steps} steps x {a.blocks} interleaved blocks, one core")
    print("| file | atoms | terms | dt (ms) | ViscousVerlet ms/step | Fused ms/step | LAMMPS ms/step "
          "| LAMMPS/ViscousVerlet | LAMMPS/Fused |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in a.files:
        ids = FILES.get(name)
        model = read_lammps_data(data / name, rigid_ids=None if ids is None else data / ids)
        probe = model.to_atoms()
        probe.calc = MagnetoMechanical(model, terms=terms(model), field=UniformField((0.0, 80.0, 0.0)))
        dt = 0.5 * stable_timestep(probe)
        with tempfile.TemporaryDirectory(prefix="magase-native-") as tmp:
            run_l, lmp = lammps_runner(model, dt, tmp)
            run_m = magase_runner(model, dt)
            try:  # a term without a fused kernel: the fused driver refuses it by name
                run_f = magase_runner(model, dt, FusedViscousVerlet)
            except ParameterError:
                run_f = None
            tm, tf, tl = [], [], []
            for _ in range(a.blocks):
                tm.append(run_m(a.steps) / a.steps)
                if run_f is not None:
                    tf.append(run_f(a.steps) / a.steps)
                tl.append(run_l(a.steps) / a.steps)
            lmp.close()
        m, l_ = statistics.median(tm) * 1e3, statistics.median(tl) * 1e3
        f = statistics.median(tf) * 1e3 if tf else None
        names = "+".join(t if isinstance(t, str) else t.name for t in terms(model)) + "+field"
        fs, fr = (f"{f:.3f}", f"{l_ / f:.2f}") if f else ("n/a (contact)", "")
        print(f"| {name} | {model.n_atoms} | {names} | {dt:.3g} | {m:.3f} | {fs} | {l_:.3f} | {l_ / m:.2f} | {fr} |",
              flush=True)


if __name__ == "__main__":
    main()
