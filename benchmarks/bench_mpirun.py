"""Strong scaling of the LAMMPS deck route: one model's damped rigid-body MD on 1 and 2 MPI ranks.

For one model too big for a machine, magase writes the deck (``write_lammps_input``) and LAMMPS runs
it under ``mpirun -np N lmp -in in.magase``. This times that deck, the same one ``bench_native.py``
runs in-process (springs + dipoles with a 40 mm cutoff + 80 mT, fix rigid/nve for the magnets, fix nve
and a T = 0 Langevin drag for the rest, half magase's stable time step), with the ``lmp`` and
``mpirun`` that the ``lammps`` and ``mpich`` wheels install. Runs of 1 and 2 ranks alternate
(``--repeats``) so that a change in the machine's load hits both; LAMMPS' own "Loop time" is reported.

    python benchmarks/bench_mpirun.py [--file square-achiral.lam] [--steps 2000] [--ranks 1 2] [--repeats 2]
"""
from __future__ import annotations

import argparse
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_native import DAMPING_MS, FILES, REF, terms
from magase.calculators import MagnetoMechanical, UniformField
from magase.calculators.lammps_deck import write_lammps_input
from magase.io import read_lammps_data
from magase.solvers import stable_timestep


def tool(name):
    """``name`` beside this Python (the wheels' bin folder) or on PATH."""
    here = Path(sys.executable).parent / name
    return str(here) if here.exists() else shutil.which(name)


def loop_time(log):
    """LAMMPS' 'Loop time of X on N procs' of the last run (s, procs) and its '% CPU use' (the CPU time
    the ranks got per wall second: below 100 % they waited for a core)."""
    text = Path(log).read_text()
    m = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs", text)
    cpu = re.findall(r"([0-9.]+)% CPU use with", text)
    return float(m[-1][0]), int(m[-1][1]), float(cpu[-1]) if cpu else float("nan")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--file", default="square-achiral.lam", help="published data file (the largest: 14,996 atoms)")
    ap.add_argument("--steps", type=int, default=2000, help="MD steps per run")
    ap.add_argument("--ranks", type=int, nargs="*", default=[1, 2])
    ap.add_argument("--repeats", type=int, default=2, help="alternating runs per rank count")
    a = ap.parse_args(argv)
    mpirun, lmp = tool("mpirun"), tool("lmp")
    if mpirun is None or lmp is None:
        raise SystemExit(f"need mpirun and lmp (pip install lammps mpich); found {mpirun}, {lmp}")
    ids = FILES.get(a.file)
    data = REF / "lammps-data"
    model = read_lammps_data(data / a.file, rigid_ids=None if ids is None else data / ids)
    probe = model.to_atoms()
    probe.calc = MagnetoMechanical(model, terms=terms(model), field=UniformField((0.0, 80.0, 0.0)))
    dt = 0.5 * stable_timestep(probe)
    times = {n: [] for n in a.ranks}
    with tempfile.TemporaryDirectory(prefix="magase-mpirun-") as tmp:
        deck = write_lammps_input(model, tmp, terms=terms(model), field=UniformField((0.0, 80.0, 0.0)),
                                  md={"timestep_ms": dt, "steps": a.steps, "damping_ms": DAMPING_MS,
                                      "thermo": a.steps})
        for r in range(a.repeats):
            for n in a.ranks:
                log = Path(tmp) / f"log.np{n}.{r}"
                t0 = time.perf_counter()
                subprocess.run([mpirun, "-np", str(n), lmp, "-in", deck.name, "-log", str(log), "-screen", "none"],
                               cwd=tmp, check=True)
                wall = time.perf_counter() - t0
                loop, procs, cpu = loop_time(log)
                assert procs == n, (procs, n)
                times[n].append(loop)
                print(f"np {n}, run {r + 1}: loop {loop:.2f} s ({1e3 * loop / a.steps:.3f} ms/step), "
                      f"{cpu:.0f} % CPU use per rank, process {wall:.2f} s, load {open('/proc/loadavg').read()[:14]}",
                      flush=True)
    base = statistics.median(times[a.ranks[0]])
    print(f"\n{a.file}: {model.n_atoms} atoms, {a.steps} steps, dt {dt:.3g} ms (LAMMPS loop time, median)")
    print("| ranks | loop s | ms/step | speedup | efficiency |\n|---|---|---|---|---|")
    for n in a.ranks:
        t = statistics.median(times[n])
        print(f"| {n} | {t:.2f} | {1e3 * t / a.steps:.3f} | {base / t:.2f} | {base / t / n * a.ranks[0]:.2f} |")


if __name__ == "__main__":
    main()
