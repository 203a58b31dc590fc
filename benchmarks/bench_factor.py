"""One exact-Newton step's pieces on the S4 chain, side by side (CPU seconds, issue 12): the reduced
Hessian (springs through their fixed pattern, or the generic sparse products) and the shifted
factorization (CHOLMOD's LDL^T, QDLDL's, or SuperLU), with the inertia each reports.

    python benchmarks/bench_factor.py [--lc 0.2] [--cells 10] [--repeat 5]

CPU time (time.process_time), BLAS single-threaded: this machine is shared, wall time is not a measure.
"""
from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from magase.scenes import chain_setup as cs  # noqa: E402
from magase.solvers import factor, hessian  # noqa: E402
from magase.solvers.coordinates import Coordinates  # noqa: E402


def cpu(f, repeat):
    f()  # compile / warm
    t = time.process_time()
    for _ in range(repeat):
        out = f()
    return (time.process_time() - t) / repeat, out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lc", type=float, default=0.2, help="mesh size, mm (published 0.2)")
    ap.add_argument("--cells", type=int, default=10)
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args(argv)
    model = cs.chain_model(1.0, "published", a.cells, a.lc)
    chain = cs.chain_atoms(model, cs.chain_terms(model, cs.contact_stiffness(1.0)))
    co = Coordinates(chain.atoms)
    ha = hessian.HessianAssembler(co, chain.atoms.calc)
    pos = co.positions()
    print(f"{a.cells} cells, lc {a.lc} mm: {len(chain.atoms)} atoms, {co.m} coordinates")
    Hs = {}
    for fast in (False, True):
        hessian.FAST_SPRINGS = fast
        s, Hs[fast] = cpu(lambda: ha.reduced(pos), a.repeat)
        print(f"  reduced Hessian, springs {'fixed pattern' if fast else 'generic products':17s} {s:8.4f} s CPU")
    H = Hs[True]
    d = abs(Hs[True] - Hs[False]).max() / abs(Hs[False]).max()
    print(f"  {H.nnz} entries; the two differ by {d:.2g} (relative)")
    scale = float(np.abs(H.diagonal()).mean())
    names = ["superlu"] + (["qdldl"] if factor.have_qdldl() else []) + (["cholmod"] if factor.have_cholmod() else [])
    for lam_rel in (1e-3, 1.0):  # the settle's first state is indefinite at small shifts
        for name in names:
            factor.set_backend(name)
            s, (f, neg) = cpu(lambda: factor.factor(H, lam_rel * scale), a.repeat)
            print(f"  factor H + {lam_rel:g} x mean|diag| I, {name:8s} {s:8.4f} s CPU, {neg} negative pivots")
        if factor.have_qdldl():  # a pattern it has not seen (a contact switched): ordering and symbolic again
            factor.set_backend("qdldl")

            def fresh():
                factor.QDLDL.kept = []
                return factor.factor(H, lam_rel * scale)
            s, (f, neg) = cpu(fresh, a.repeat)
            print(f"  factor H + {lam_rel:g} x mean|diag| I, qdldl, a new pattern {s:8.4f} s CPU")
    factor.set_backend("auto")
    if not factor.have_cholmod():
        print("  (cholmod: not installed; pip install 'scikit-sparse<0.5' with apt-get install libsuitesparse-dev)")


if __name__ == "__main__":
    main()
