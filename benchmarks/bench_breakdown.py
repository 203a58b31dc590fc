"""Where one evaluation's time goes: LAMMPS' own timing breakdown of its native step beside magase's
per-evaluation budget, on each published data file (issue 16, item 2).

LAMMPS: the deck ``bench_backends`` uses for the native evaluation comparison (``fix nve`` on every
atom, springs + dipoles with a 40 mm cutoff + 80 mT, + contact where the file has it), ``run N``
with its end-of-run "MPI task timing breakdown" (Pair / Bond / Neigh / Comm / Modify / Output /
Other), ms per step. magase: one evaluation as an optimizer pays it (``set_positions`` with FixRigid
and FixPlanar, ``get_potential_energy``, ``get_forces``), split by timers wrapped around its pieces
(CPU time, ``time.process_time``, less the clock's own cost per reading; the wrappers' call overhead
lands in the last row, which is the plain evaluation's time less the pieces: negative where the load
changed between the plain and the timed pass), one core.

    python benchmarks/bench_breakdown.py [--steps 2000] [--files ...]
"""
from __future__ import annotations

import argparse
import os
import re
import tempfile
import time
from collections import defaultdict
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import sys  # noqa: E402
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_backends import CUTOFF_MM, FILES, load, lammps_nve_runner, stable_dt, terms_for  # noqa: E402

from magase.calculators import MagnetoMechanical  # noqa: E402
from magase.calculators import magneto  # noqa: E402

SECTIONS = ("Pair", "Bond", "Neigh", "Comm", "Modify", "Output", "Other")


def lammps_breakdown(model, kw, steps, folder):
    """{section: ms per step} from LAMMPS' end-of-run breakdown, and its loop time per step (ms)."""
    run, lmp = lammps_nve_runner(model, kw, 1e-3 * stable_dt(model, kw), folder)
    log = Path(folder) / "breakdown.log"
    lmp.command(f"log {log}")
    c0 = time.process_time()
    lmp.command(f"run {steps} pre no post yes")
    cpu = (time.process_time() - c0) / steps * 1e3
    lmp.command("log none")
    lmp.close()
    text = log.read_text()
    out = {}
    for line in text.splitlines():  # "Section |  min time  |  avg time  |  max time  |%varavg| %total"
        cols = [c.strip() for c in line.split("|")]
        if len(cols) >= 3 and cols[0] in SECTIONS:
            out[cols[0]] = float(cols[2]) / steps * 1e3  # avg (Other has no min column)
    m = re.search(r"^Loop time of ([0-9.eE+-]+)", text, re.M)
    out["loop"] = float(m.group(1)) / steps * 1e3 if m else float("nan")
    out["cpu"] = cpu
    # LAMMPS times its sections by the wall clock; under load wall > CPU, so the sections are
    # scaled by CPU / loop time to compare with magase's CPU figures
    scale = cpu / out["loop"] if out["loop"] > 0 else 1.0
    out["scaled"] = {s: out.get(s, 0.0) * scale for s in SECTIONS}
    return out


class _Null:
    """A calculator that returns stored results: ASE's own cost of the calls (the floor)."""

    implemented_properties = ["energy", "forces"]

    def __init__(self, n):
        self.f = np.zeros((n, 3))

    def get_potential_energy(self, atoms=None, force_consistent=False):
        return 0.0

    def get_forces(self, atoms=None):
        return self.f.copy()


def ase_floor(model, n):
    """CPU ms of set_positions + get_potential_energy + get_forces with the model's constraints and a
    calculator that computes nothing."""
    atoms = model.to_atoms()
    atoms.calc = _Null(len(atoms))
    base = atoms.get_positions()
    c0 = time.process_time()
    for _ in range(n):
        atoms.set_positions(base)
        atoms.get_potential_energy()
        atoms.get_forces()
    return (time.process_time() - c0) / n * 1e3


class Timers:
    def __init__(self):
        self.t = defaultdict(float)
        self.calls = defaultdict(int)
        # what one reading of the CPU clock adds to a timed interval (subtracted per call)
        c = [time.process_time() for _ in range(20001)]
        self.tick = (c[-1] - c[0]) / 20000

    def wrap(self, obj, attr, label):
        f = getattr(obj, attr)

        def timed(*a, **k):
            c0 = time.process_time()
            try:
                return f(*a, **k)
            finally:
                self.t[label] += time.process_time() - c0 - self.tick
                self.calls[label] += 1
        setattr(obj, attr, timed)


def magase_breakdown(model, kw, n):
    atoms = model.to_atoms()
    calc = atoms.calc = MagnetoMechanical(model, **kw)
    atoms.get_forces()
    jig = np.random.default_rng(0).normal(0.0, 1e-6, (len(atoms), 3))
    jig[:, 2] = 0.0
    base = atoms.get_positions()

    def loop():
        total = 0.0
        for k in range(n):
            new = base + (jig if k % 2 == 0 else -jig)
            c0 = time.process_time()
            atoms.set_positions(new)
            atoms.get_potential_energy()
            atoms.get_forces()
            total += time.process_time() - c0
        return total

    loop()  # warm-up
    plain = loop() / n * 1e3  # without the wrappers
    tm = Timers()
    for c in atoms.constraints:
        tm.wrap(c, "adjust_positions", f"{type(c).__name__}.adjust_positions")
        tm.wrap(c, "adjust_forces", f"{type(c).__name__}.adjust_forces")
    tm.wrap(calc, "_unchanged", "cache check")
    for t in calc.terms:
        tm.wrap(t, "compute", f"term {t.name}")
    calc_calculate = calc.calculate
    tm.wrap(calc, "calculate", "calculate (all)")
    for name in KERNELS:
        tm.wrap(magneto, name, f"calc {name}")
    total = loop() / n * 1e3  # with them
    for name in KERNELS:
        setattr(magneto, name, _orig[name])
    calc.calculate = calc_calculate
    rows = {k: v / n * 1e3 for k, v in tm.t.items()}
    inner = sum(v for k, v in rows.items() if k.startswith(("term", "calc ")))
    rows["calculate: rest (State, dict, arrays)"] = rows.pop("calculate (all)") - inner
    outer = sum(v for k, v in rows.items())
    rows["ASE and Python outside these"] = plain - outer
    return plain, total, rows


#: the calculator's compiled bookkeeping calls (snapshot + planar copy, moments, forces/torques out, moments back)
KERNELS = ("take_state", "moments_at", "finish", "write_back")
_orig = {name: getattr(magneto, name) for name in KERNELS}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--files", nargs="*", default=list(FILES))
    a = ap.parse_args(argv)
    print(f"{os.getloadavg()[0]:.1f} load average at the start; CPU ms per step / evaluation")
    for name in a.files:
        model = load(name)
        kw = terms_for(model, cutoff=CUTOFF_MM)
        with tempfile.TemporaryDirectory(prefix="magase-bd-") as tmp:
            lb = lammps_breakdown(model, kw, a.steps, tmp)
        plain, total, rows = magase_breakdown(model, kw, a.steps)
        print(f"\n### {name} ({model.n_atoms} atoms, {len(model.bonds)} bonds)\n")
        floor = ase_floor(model, a.steps)
        bonds = len(model.bonds)
        print(f"LAMMPS native step: {lb['cpu']:.3f} ms CPU (loop {lb['loop']:.3f} ms wall); sections scaled "
              "to CPU: " + ", ".join(f"{s} {lb['scaled'][s]:.4f}" for s in SECTIONS)
              + f"; Bond {lb['scaled']['Bond'] / bonds * 1e6:.1f} ns per bond")
        print(f"magase evaluation: {plain:.3f} ms CPU ({total:.3f} with timers); 3x LAMMPS needs "
              f"{lb['cpu'] / 3:.3f} ms; springs {rows['term springs'] / bonds * 1e6:.1f} ns per bond; "
              f"ASE's own floor (constraints, a calculator that computes nothing): {floor:.3f} ms")
        print("| piece | ms | % of magase | % of LAMMPS step |\n|---|---|---|---|")
        for k, v in sorted(rows.items(), key=lambda kv: -kv[1]):
            print(f"| {k} | {v:.4f} | {100 * v / plain:.0f} | {100 * v / lb['cpu']:.0f} |")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
