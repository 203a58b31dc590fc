"""The MD critical time step, measured by bisection until blow-up, against stable_timestep's estimate.

`stable_timestep` bounds omega_max by Gershgorin on the mass-weighted spring
Hessian in the rigid-body coordinates, plus the stiffness the other terms
declare (a dipole pair's curvature bound, contact, walls) and the magnet terms' Hessian
in the bodies' coordinates (their torques' stiffness on a body's rotation). Here each scene's
model runs undamped velocity Verlet (FusedViscousVerlet, friction 0) from a
seeded random kick for ``--steps`` steps at a trial dt; it is unstable when the
driver reports a blow-up or the total energy drifts by more than 50 %.
Bisection on dt (``--tol`` relative) brackets the critical step. The estimate
is reported with and without the magnets' terms, so the table says where
leaving the magnetic stiffness out would matter (the strong, close magnets of
S4; a soft structure whose magnets sit in a strong field).

    python benchmarks/bench_timestep.py [--steps 3000] [--tol 0.02] [--quick] [--only S4]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from magase.calculators import Dipoles, MagnetoMechanical, Springs, UniformField
from magase.solvers import stable_timestep
from magase.solvers.fused import FusedViscousVerlet
from magase.solvers.md import BlowUpError


def scenes(quick):
    from magase.structures import beam_with_magnets, phase_chain, square_lattice
    yield "S1 beam, 100 MPa, springs + dipoles", beam_with_magnets(lc=6.0, lc_beam=0.6), [Springs(), Dipoles()], None
    yield ("S2 square-achiral, springs + dipoles + 80 mT", square_lattice(lc=1.0 if quick else 0.5),
           [Springs(), Dipoles()], UniformField((0.0, -80.0, 0.0)))
    yield ("S4 chain (3 cells, Q = 1), springs + dipoles", phase_chain(cells=3, lc=0.6 if quick else 0.3),
           [Springs(), Dipoles()], None)
    # S4 as loaded: pre-stretched and settled (every cell closed, the magnets at their closest, about 6 mm
    # centre to centre, 1.94 d), with the decks' contact: the strong magnets at close range
    yield ("S4 chain (3 cells, Q = 1), pre-stretched and settled (closed), springs + dipoles + contact",
           *settled_chain(0.6 if quick else 0.5))
    # where the magnets' torque sets the limit: a soft beam (1e-6 MPa) whose cases' magnets sit in a 1 T
    # field along their moments (an equilibrium; rotational stiffness |m| |B| on each case)
    yield ("S1 beam, 1e-6 MPa, springs + 1 T along the moments", beam_with_magnets(E=1e-6, lc=6.0, lc_beam=0.6),
           [Springs()], UniformField((1000.0, 0.0, 0.0)))


def settled_chain(lc):
    """(model, terms, field, positions) of the settled 3-cell Q = 1 chain (the scene's own set-up)."""
    from magase.scenes.chain_setup import chain_atoms, chain_model, chain_terms, contact_stiffness, settle
    model = chain_model(1.0, "published", 3, lc)
    ch = chain_atoms(model, chain_terms(model, contact_stiffness(1.0)))
    settle(ch)
    return model, chain_terms(model, contact_stiffness(1.0)), None, ch.atoms.get_positions()


def kicked(model, terms, field, seed=0, positions=None):
    atoms = model.to_atoms()
    if positions is not None:
        atoms.set_positions(positions, apply_constraint=False)
    atoms.calc = MagnetoMechanical(model, terms=terms, field=field)
    rng = np.random.default_rng(seed)
    v = np.zeros((len(atoms), 3))
    v[:, :2] = rng.normal(scale=1e-3, size=(len(atoms), 2))  # mm/ms
    atoms.set_velocities(v)  # FixRigid projects the kick onto rigid motions
    return atoms


def stable(model, terms, field, dt, steps, positions=None):
    atoms = kicked(model, terms, field, positions=positions)
    e0 = atoms.get_potential_energy() + atoms.get_kinetic_energy()
    scale = abs(e0) + atoms.get_kinetic_energy() + 1e-12
    md = FusedViscousVerlet(atoms, dt, friction=0.0, logfile=None)
    drift = []
    md.attach(lambda: drift.append(abs(atoms.get_potential_energy() + atoms.get_kinetic_energy() - e0)), interval=100)
    try:
        md.run(steps)
    except BlowUpError:
        return False
    return max(drift) < 0.5 * scale


def critical(model, terms, field, est, steps, tol, positions=None):
    stable_at = lambda m, t, f, dt, n: stable(m, t, f, dt, n, positions)  # noqa: E731
    lo, hi = 0.0, None
    dt = est
    while hi is None:  # grow until unstable
        if stable_at(model, terms, field, dt, steps):
            lo, dt = dt, dt * 2.0
            if dt > 64 * est:
                return lo, np.inf
        else:
            hi = dt
    if lo == 0.0:  # unstable at the estimate itself: search below it
        lo = est / 64
        while not stable_at(model, terms, field, lo, steps):
            lo /= 2
    while hi - lo > tol * hi:
        mid = 0.5 * (lo + hi)
        if stable_at(model, terms, field, mid, steps):
            lo = mid
        else:
            hi = mid
    return lo, hi


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--tol", type=float, default=0.02)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--only", default="", help="run only the scenes whose label contains this text")
    a = ap.parse_args(argv)
    print("| scene | atoms | estimate (ms) | estimate, springs only (ms) | critical, measured (ms) | measured / estimate | wall s |")
    print("|---|---|---|---|---|---|---|")
    for label, model, terms, field, *pos in scenes(a.quick):
        pos = pos[0] if pos else None
        if a.only not in label:
            continue
        t0 = time.perf_counter()
        probe = kicked(model, terms, field, positions=pos)
        est = stable_timestep(probe)
        bare = model.to_atoms()
        if pos is not None:
            bare.set_positions(pos, apply_constraint=False)
        bare.calc = MagnetoMechanical(model, terms=[Springs()])  # no magnet terms, no field
        est_springs = stable_timestep(bare)
        lo, hi = critical(model, terms, field, est, a.steps, a.tol, pos)
        print(f"| {label} | {model.n_atoms} | {est:.4g} | {est_springs:.4g} | {lo:.4g}-{hi:.4g} | "
              f"{lo / est:.2f}-{hi / est:.2f} | {time.perf_counter() - t0:.0f} |", flush=True)


if __name__ == "__main__":
    main()
