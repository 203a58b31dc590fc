"""Exact Newton with and without the contact prediction (magase.solvers.contact_model), side by side:
the S4 chain's settle, where the magnets pull the cells shut and the holes' rims zip into contact.

    python benchmarks/bench_contact_model.py [--lc 0.2] [--cells 10] [--coarse 0.5]

At lc < coarse the chain is first settled on the coarse mesh and carried over (as chain-tensile
does); both runs then start from that same state. Prints Newton steps, factorizations, CPU s,
the energy reached and the touching pairs. CPU time: the machine is shared.
"""
from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from magase.jumps import expected  # noqa: E402
from magase.scenes import chain_setup as cs  # noqa: E402
from magase.scenes.chain import build  # noqa: E402
from magase.solvers import exact, relax  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lc", type=float, default=0.2, help="mesh size, mm (published 0.2)")
    ap.add_argument("--cells", type=int, default=10)
    ap.add_argument("--coarse", type=float, default=0.5, help="coarse settle's mesh size, mm (0: none)")
    a = ap.parse_args(argv)
    if a.coarse and a.coarse > a.lc:
        co = build(1.0, "published", a.cells, a.coarse, 24.0, None, "numba", magnets="point")
        with expected():
            relax(co.atoms, "exact", fmax=1e-5, steps=500)
    count = [0]
    plain = exact.factor_shifted

    def counted(H, lam):
        count[0] += 1
        return plain(H, lam)
    exact.factor_shifted = counted
    for predict in (False, True):
        ch = build(1.0, "published", a.cells, a.lc, 24.0, None, "numba", magnets="point")
        if a.coarse and a.coarse > a.lc:  # the same coarse state carried over for both runs
            cs.prolong(co.model, co.atoms, ch.model, ch.atoms)
        count[0] = 0
        nw = exact.ExactNewton(ch.atoms, fmax=1e-5, predict_contacts=predict)
        t = time.process_time()
        with expected():  # the settle snaps the cells closed by design
            nw.run(1000)
        cpu = time.process_time() - t
        touching = ch.atoms.calc.results.get("contact_count")
        print(f"{a.cells} cells, lc {a.lc} mm, {len(ch.atoms)} atoms, prediction {'on ' if predict else 'off'}: "
              f"{nw.status}, {nw.nsteps} steps, {count[0]} factorizations, {cpu:.1f} s CPU, "
              f"E {nw.energy_now:.8f} mJ, {touching} pairs touching, {nw.predicted} pairs predicted")
    exact.factor_shifted = plain


if __name__ == "__main__":
    main()
