"""The exact Newton step's two contact options side by side on the S4 chain's pull (stop 31).

Variants (``magase.solvers.exact``):
  gn        CONTACT_GAUSS_NEWTON on, no contact prediction (the default)
  gn+pred   CONTACT_GAUSS_NEWTON on, with the prediction
  pred      the shift alone on an indefinite H, with the prediction (the default before stop 31)

Each variant runs ``magase run chain-tensile`` in its own process, two at a time (this machine has two
cores: run them together so that both see the same load), and prints its wall and CPU time, the
Newton steps of every relaxation its rows count (``steps_all``), the settle's, and the increments suspected of a snap.

    python benchmarks/bench_step_forms.py [--variants gn,pred] [--quick] [-o Q=1 -o contact=segments ...]

The published mesh (the default) takes 5-8 minutes a variant.
"""
from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

CHILD = """
import sys
import magase.solvers.exact as X
gn, pred = sys.argv[1] == "1", sys.argv[2] == "1"
X.CONTACT_GAUSS_NEWTON = gn
init = X.ExactNewton.__init__
def patched(self, *a, **k):
    k.setdefault("predict_contacts", pred)
    init(self, *a, **k)
X.ExactNewton.__init__ = patched
import time
from magase.cli import main
try:
    rc = main(sys.argv[3:])
finally:
    print(f"CPU_S {time.process_time():.1f}", file=sys.stderr)
sys.exit(rc)
"""
VARIANTS = {"gn": ("1", "0"), "gn+pred": ("1", "1"), "pred": ("0", "1")}


def run(name, args, out):
    gn, pred = VARIANTS[name]
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", CHILD, gn, pred, "run", "chain-tensile", "-q", "--out", str(out), *args],
                       capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if p.returncode:
        return {"variant": name, "error": (p.stderr or p.stdout).strip().splitlines()[-1:]}
    steps = rows = 0
    for f in sorted(out.glob("*/*/observables.csv")):
        for r in csv.DictReader(open(f)):
            rows += 1
            steps += int(float(r.get("steps_all") or r["steps"]))
    res = json.loads((out / "results.json").read_text())["runs"]
    settle = sum(s.get("steps", 0) for q in res.values() for s in q["settle"]["stages"])
    suspects = sum(leg.get("snap_suspects", 0) for q in res.values() for leg in q.get("loading", {}).get("legs", []))
    cpu = next((float(x.split()[1]) for x in p.stderr.splitlines() if x.startswith("CPU_S")), None)
    return {"variant": name, "wall_s": round(wall, 1), "cpu_s": cpu,
            "rows": rows, "newton_steps_all": steps, "settle_steps": settle,
            "snap_suspects": suspects}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", default="gn,pred")
    ap.add_argument("--quick", action="store_true", help="the quick chain (3 cells, lc 0.5)")
    ap.add_argument("-o", action="append", default=[], help="scene option, as magase run -o")
    a = ap.parse_args()
    names = a.variants.split(",")
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        ap.error(f"unknown variant(s) {unknown}: expected some of {sorted(VARIANTS)}")
    args = (["--quick"] if a.quick else []) + [x for o in a.o for x in ("-o", o)]
    with tempfile.TemporaryDirectory() as tmp, ThreadPoolExecutor(2) as pool:
        futs = [pool.submit(run, n, args, Path(tmp) / n.replace("+", "_")) for n in names]
        for f in futs:
            print(json.dumps(f.result()), flush=True)


if __name__ == "__main__":
    main()
