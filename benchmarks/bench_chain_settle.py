"""Where the S4 chain's settle spends its time: Newton steps, factorizations, line-search trials, and the
seconds in each piece (issue 12).

    python benchmarks/bench_chain_settle.py [--cells 10] [--lc 0.5] [--Q 1] [--magnets closed|fd]
    python benchmarks/bench_chain_settle.py --lc 0.2 --pieces      # one Hessian + one LU, no settle
    python benchmarks/bench_chain_settle.py --factor superlu       # the factorization side by side

The solver's pieces are wrapped (counted and timed) in this process only; ``--magnets fd`` switches the
closed-form magnet Hessian off (finite differences, as before it existed) for a side-by-side run.
Prints the machine's load average with the timings: this machine is shared.
"""
from __future__ import annotations

import argparse
import collections
import os
import time

import numpy as np

from magase.scenes import chain_setup as cs
from magase.solvers import exact, factor, hessian, relax
from magase.solvers.coordinates import Coordinates

SECONDS, CALLS = collections.defaultdict(float), collections.Counter()


def _timed(name, f, clock=time.perf_counter):
    """f, its calls and seconds (by ``clock``) added to SECONDS[name] and CALLS[name]."""
    def g(*a, **k):
        t = clock()
        try:
            return f(*a, **k)
        finally:
            SECONDS[name] += clock() - t
            CALLS[name] += 1
    return g


def instrument():
    H = hessian.HessianAssembler
    H.magnet_hessian = _timed("magnet Hessian", H.magnet_hessian)
    H.reduced = _timed("reduced Hessian (with magnets)", H.reduced)
    exact.ExactNewton.factor = staticmethod(_timed("factorization", exact.ExactNewton.factor))
    exact.ExactNewton.energy = _timed("energy", exact.ExactNewton.energy)
    exact.ExactNewton.gradient = _timed("gradient", exact.ExactNewton.gradient)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=10)
    ap.add_argument("--lc", type=float, default=0.5, help="mesh size, mm (published 0.2)")
    ap.add_argument("--Q", type=float, default=1.0)
    ap.add_argument("--magnets", choices=("closed", "fd"), default="closed", help="magnet Hessian")
    ap.add_argument("--pieces", action="store_true", help="time one Hessian and one LU only")
    ap.add_argument("--factor", choices=factor.BACKENDS, default="auto", help="the Newton step's factorization")
    a = ap.parse_args(argv)
    factor.set_backend(a.factor)
    if a.magnets == "fd":
        hessian.closed_form_magnet_hessian = lambda *args: None
    t0 = time.perf_counter()
    model = cs.chain_model(a.Q, "published", a.cells, a.lc)
    chain = cs.chain_atoms(model, cs.chain_terms(model, cs.contact_stiffness(a.Q)))
    print(f"{a.cells} cells, lc {a.lc} mm: {len(chain.atoms)} atoms, {len(model.bonds)} bonds; built in "
          f"{time.perf_counter() - t0:.1f} s", flush=True)
    instrument()
    if a.pieces:
        co = Coordinates(chain.atoms)
        ha = hessian.HessianAssembler(co, chain.atoms.calc)
        for rnd in range(2):  # the first round compiles; the second is reported
            SECONDS.clear()
            CALLS.clear()
            pos = co.positions()
            H = ha.reduced(pos)
            exact.ExactNewton.factor(H, 1e-3 * float(np.abs(H.diagonal()).mean()))
            chain.atoms.positions[0, 0] += 1e-9  # a fresh force evaluation
            forces = _timed("forces", chain.atoms.get_forces)
            forces()
        print(f"{H.shape[0]} coordinates, {H.nnz} Hessian entries; one call of each:")
    else:
        t, c = time.perf_counter(), time.process_time()
        r = relax(chain.atoms, "exact", fmax=1e-5, steps=800)
        print(f"settle: {r.status}, {r.steps} Newton steps, {time.perf_counter() - t:.1f} s wall, "
              f"{time.process_time() - c:.1f} s CPU, energy {r.energy_mJ:.8f} mJ, lowest eigenvalue "
              f"{r.eigenvalues[0] if r.eigenvalues else float('nan'):.6g} N/mm; magnet Hessian {a.magnets}, "
              f"factorization {factor.backend()}")
    for k in SECONDS:
        print(f"  {k:32s} {CALLS[k]:5d} calls {SECONDS[k]:9.3f} s")
    print(f"load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
