"""Pull the S4 chain by its upper pin in small increments with the exact solver (issue 15's test).

The lower pin is held (FixRigid dof "fixed"), the upper pin's atoms are held by a Grip that
DisplacementLoading moves along the chain (or a plain relax() loop with --loop); springs + all-pairs dipoles + conservative contact. The first
relaxation settles the pre-stretched elastomer around the magnets. Each increment prints its
status, Newton steps, wall time, the pin's reaction and the lowest eigenvalues.

    python benchmarks/bench_chain_pull.py [--cells 10] [--step 0.1] [--strain 0.05] [--Q 1]
                                          [--published] [--free-pin]

--published uses the scene's chain (magase.scenes.chain_setup: the authors' arrangement, magnets
pre-stretched into their holes, the decks' contact stiffness); --free-pin settles with the upper
pin free along the chain, as the deck and `magase run chain-tensile` do.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from magase import Grip
from magase.calculators import Contact, Dipoles, MagnetoMechanical
from magase.constraints import FixRigid
from magase.protocols import DisplacementLoading
from magase.solvers import relax
from magase.structures import phase_chain


def chain_atoms(cells, Q=1.0, lc=0.2, cutoff=None, contact_N_per_mm=100.0, published=False):
    if published:
        from magase.scenes.chain_setup import chain_model, contact_stiffness
        model, contact_N_per_mm = chain_model(Q, "published", cells, lc), contact_stiffness(Q)
    else:
        model = phase_chain(Q=Q, cells=cells, lc=lc)
    atoms = model.to_atoms()
    fix = next(c for c in atoms.constraints if isinstance(c, FixRigid))
    lo, hi = fix.index_of("Pins#1"), fix.index_of("Pins#2")
    fix.set_dof(lo, "fixed")
    b = fix.bodies
    grip = Grip(b.order[b.starts[hi]:b.starts[hi + 1]], name="upper pin").attach(atoms)
    atoms.calc = MagnetoMechanical(model, terms=("springs", Dipoles(cutoff), Contact(contact_N_per_mm)))
    c, _ = fix.poses(atoms)
    return model, atoms, grip, float(c[hi, 1] - c[lo, 1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=10)
    ap.add_argument("--Q", type=float, default=1.0)
    ap.add_argument("--step", type=float, default=0.1, help="mm per increment")
    ap.add_argument("--strain", type=float, default=0.05)
    ap.add_argument("--fmax", type=float, default=1e-5, help="N")
    ap.add_argument("--lc", type=float, default=0.2, help="mesh size, mm (published 0.2)")
    ap.add_argument("--loop", action="store_true", help="plain relax() per increment instead of the protocol")
    ap.add_argument("--out", default=None, help="protocol output folder (default: none written)")
    ap.add_argument("--published", action="store_true", help="the scene's pre-stretched published chain")
    ap.add_argument("--free-pin", action="store_true", help="settle with the upper pin free along y")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    model, atoms, grip, L0 = chain_atoms(a.cells, a.Q, a.lc, published=a.published)
    if a.free_pin:  # the grip slides along y with the pin during the settle, then holds it
        grip.direction, grip.rigid = np.array([0.0, 1.0]), True
    print(f"{a.cells} cells, {len(atoms)} atoms, {len(model.bonds)} bonds, pins {L0:.3f} mm apart; "
          f"built in {time.perf_counter() - t0:.1f} s", flush=True)
    r = relax(atoms, "exact", fmax=a.fmax, steps=800)
    if a.free_pin:
        grip.direction, grip.rigid, grip.reference = None, False, atoms.positions[grip.index, :2].copy()
    print(f"settle: {r.status}, {r.steps} steps, {r.wall_s:.1f} s, lowest eigenvalues "
          f"{np.round(r.eigenvalues, 8).tolist()} N/mm", flush=True)
    n = int(round(a.strain * L0 / a.step))
    u = a.step * np.arange(1, n + 1)
    if a.loop:  # plain relax() per increment, no predictor, no event detection
        walls = []
        for ui in u:
            grip.displacement = np.array([0.0, ui])
            r = relax(atoms, "exact", fmax=a.fmax, steps=200)
            walls.append(r.wall_s)
            print(f"u {ui:6.2f} mm  strain {ui / L0:.4f}  {r.status:8s} {r.steps:3d} steps {r.wall_s:6.2f} s  "
                  f"reaction {grip.get_reaction(atoms)[1]:+.5f} N  lambda_min "
                  f"{r.eigenvalues[0] if r.eigenvalues else float('nan'):.3g}", flush=True)
    else:  # the protocol: secant predictor, eigenvalues, bifurcations and snaps bracketed
        p = DisplacementLoading(atoms, grip, u, direction=(0.0, 1.0), length0=L0, solver="exact", fmax=a.fmax,
                                steps=200)
        res = p.run(a.out)
        walls = []
        for row in res.rows:
            walls.append(row["relax_s"])
            print(f"u {row['displacement_mm']:6.2f} mm  strain {row['strain']:.4f}  {row['status']:8s} "
                  f"{row['steps']:3d} steps {row['relax_s']:6.2f} s  reaction {row['reaction_N']:+.5f} N  "
                  f"lambda_min {row.get('lambda_min_N_per_mm', float('nan')):.3g}")
        print("events:", [{k: v for k, v in e.items() if k != "mode"} for e in p.follower.events])
    print(f"{n} increments: median {np.median(walls):.2f} s, max {np.max(walls):.2f} s per increment "
          f"(total {time.perf_counter() - t0:.0f} s)")

if __name__ == "__main__":
    main()
