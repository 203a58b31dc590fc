"""Before/after: one evaluation (set_positions + get_potential_energy + get_forces, FixRigid and
FixPlanar applied) on each published data file, for two checkouts of magase, in alternating
subprocesses so that a change in the machine's load hits both alike. CPU ms per evaluation,
median over rounds [min-max].

    python benchmarks/bench_eval_ab.py --before /path/to/old/checkout --after /path/to/new/checkout
                                       [--rounds 4] [--n 500]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import json, os, sys, time
sys.path.insert(0, {bench!r})
import numpy as np
from bench_backends import CUTOFF_MM, FILES, load, terms_for
import magase
from magase.calculators import MagnetoMechanical
out = {{"magase": magase.__file__}}
for name in FILES:
    m = load(name)
    atoms = m.to_atoms()
    atoms.calc = MagnetoMechanical(m, **terms_for(m, cutoff=CUTOFF_MM))
    atoms.get_forces()
    jig = np.random.default_rng(0).normal(0.0, 1e-6, (len(atoms), 3))
    jig[:, 2] = 0.0
    a, b = atoms.get_positions() + jig, atoms.get_positions() - jig
    for k in range(50):
        atoms.set_positions(a if k % 2 else b); atoms.get_potential_energy(); atoms.get_forces()
    c0 = time.process_time()
    for k in range({n}):
        atoms.set_positions(a if k % 2 else b)
        atoms.get_potential_energy()
        atoms.get_forces()
    out[name] = (time.process_time() - c0) / {n} * 1e3
print(json.dumps(out))
"""


def run(checkout, n):
    env = dict(os.environ, PYTHONPATH=str(checkout), OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1",
               NUMBA_CACHE_DIR=os.environ.get("NUMBA_CACHE_DIR", "/tmp/numba-ab") + "-" + Path(checkout).name)
    code = CHILD.format(bench=str(Path(__file__).resolve().parent), n=n)
    # cwd: with -c the current directory comes first on sys.path, ahead of PYTHONPATH
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True,
                         cwd=tempfile.gettempdir())
    out = json.loads(res.stdout.strip().splitlines()[-1])
    where = Path(out.pop("magase")).resolve()
    if Path(checkout).resolve() not in where.parents:
        raise SystemExit(f"{checkout}: the child imported magase from {where}")
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", required=True)
    ap.add_argument("--after", required=True)
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--n", type=int, default=500, help="evaluations per file per round")
    a = ap.parse_args(argv)
    run(a.before, 5), run(a.after, 5)  # numba caches warm
    got = {"before": [], "after": []}
    for _ in range(a.rounds):
        got["before"].append(run(a.before, a.n))
        got["after"].append(run(a.after, a.n))
    print(f"{os.getloadavg()[0]:.1f} load average at the end; CPU ms per evaluation, median [min-max] over "
          f"{a.rounds} alternating rounds of {a.n}\n")
    print("| file | before | after | before / after |\n|---|---|---|---|")
    for name in got["before"][0]:
        b = [r[name] for r in got["before"]]
        f = [r[name] for r in got["after"]]
        ratio = [x / y for x, y in zip(b, f)]
        print(f"| {name} | {statistics.median(b):.3f} [{min(b):.3f}-{max(b):.3f}] | "
              f"{statistics.median(f):.3f} [{min(f):.3f}-{max(f):.3f}] | {statistics.median(ratio):.2f} "
              f"[{min(ratio):.2f}-{max(ratio):.2f}] |")


if __name__ == "__main__":
    main()
