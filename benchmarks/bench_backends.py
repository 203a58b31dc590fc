"""magase against LAMMPS on the published data files: per call, and against LAMMPS' own ``run N`` loop.

Three comparisons, measured in one run (one core; BLAS and OpenMP single-threaded):

1. **Evaluation, per call.** One energy + forces evaluation, numba (MagnetoMechanical) against
   LAMMPS called once per evaluation through its Python module (LammpsCalculator: scatter,
   ``run 0``, gather). Terms: springs + dipoles (all pairs) + 80 mT, + contact where the file has
   contact diameters; positions jiggled by 1e-6 mm between calls. Mostly LAMMPS' round trip.
2. **Evaluation against LAMMPS' native step.** magase's ``set_positions`` + ``get_potential_energy``
   + ``get_forces`` (FixRigid and FixPlanar applied, as an optimizer pays) against one step
   of LAMMPS' own loop (``run N pre no post no``, ``fix nve`` on every atom: the cheapest step
   that evaluates the same terms, with its neighbour-list checks and integration). Terms: springs
   + dipoles with a 40 mm cutoff + 80 mT (+ contact).
3. **Damped rigid-body MD against LAMMPS' native step.** FusedViscousVerlet + FixRigid against the
   deck magase writes for the paper's dynamics (fix rigid/nve molecule, fix nve, fix langevin at
   T = 0, fix efield), the same terms and time step (half magase's stability limit); plus the S4
   chain (``--chain``: 10 cells, Q = 1, lower pin fixed, upper pin held by a Grip; springs,
   dipoles with the published 24 mm cutoff, contact; LAMMPS: both pins ``fix rigid`` with
   force and torque off).

For 2 and 3, ``--blocks`` blocks of ``--steps`` calls or steps of each engine alternate, so a change
in the machine's load hits both alike; each ratio is computed per block (CPU time,
``time.process_time``: LAMMPS runs in this process) and reported as median [min-max] over the
blocks, with the wall-clock ratio beside it.

    python benchmarks/bench_backends.py [--markdown] [--repeat 20] [--steps 200] [--blocks 5]
                                        [--chain] [--skip-per-call] [--fixes]
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from magase.calculators import Dipoles, MagnetoMechanical, UniformField  # noqa: E402
from magase.calculators.contact import Contact  # noqa: E402
from magase.calculators.indenter import CylindricalIndenter  # noqa: E402
from magase.calculators.lammps import LammpsCalculator, lammps_status  # noqa: E402
from magase.calculators.lammps_deck import write_lammps_input  # noqa: E402
from magase.calculators.walls import HarmonicWall  # noqa: E402
from magase.io import read_lammps_data  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_native import DAMPING_MS, open_deck  # noqa: E402

REF = Path(os.environ.get("MAGASE_REFERENCE", Path(__file__).resolve().parents[2] / "shared" / "reference"))
DATA = REF / "lammps-data"
FILES = {
    "beam-w2dip-100.0MPa.lam": "beam-w2dip-100.0MPa-rigid-ID.txt",
    "beam-w2dip-gran-100.0MPa.lam": "beam-w2dip-100.0MPa-rigid-ID.txt",
    "cell-lc025.lam": None,
    "square-achiral.lam": None,
    "square-achiral-compact-3x3.lam": None,
}
FIELD = (0.0, 80.0, 0.0)  # mT
CUTOFF_MM = 40.0  # the dipole cutoff of the native comparisons (issue 16: 4 cm)


def load(name):
    ids = FILES.get(name)
    return read_lammps_data(DATA / name, rigid_ids=None if ids is None else DATA / ids)


def terms_for(model, fixes=False, cutoff=None):
    terms = ["springs", Dipoles(cutoff)]
    if (model.radius > 0).any():
        terms.append(Contact(100.0))
    if fixes:
        lo, hi = model.positions.min(0), model.positions.max(0)
        mid = 0.5 * (lo + hi)
        terms += [HarmonicWall((0.0, lo[1] + 0.3), (0, 1), 50.0, velocity=(0.0, 1e-6), name="floor"),
                  CylindricalIndenter((mid[0], lo[1] - 4.0), 5.0, 30.0, velocity=(0.0, 1e-6))]
    return dict(terms=tuple(terms), field=UniformField(FIELD))


def term_names(terms):
    return "+".join(t if isinstance(t, str) else t.name for t in terms) + "+field"


def spread(xs, fmt="{:.2f}"):
    return f"{fmt.format(statistics.median(xs))} [{fmt.format(min(xs))}-{fmt.format(max(xs))}]"


# ------------------------------------------------------------------ 1. per call
def time_calls(model, cls, repeat, seed=0, fixes=False):
    atoms = model.to_atoms()
    atoms.calc = cls(model, **terms_for(model, fixes))
    t0 = time.perf_counter()
    atoms.get_forces()
    first = time.perf_counter() - t0
    rng = np.random.default_rng(seed)
    times = []
    for k in range(repeat):
        atoms.positions[:, :2] += rng.normal(0.0, 1e-6, (len(atoms), 2))
        if fixes:
            atoms.calc.set_time(k + 1.0)
        t0 = time.perf_counter()
        atoms.get_potential_energy()
        atoms.get_forces()
        times.append(time.perf_counter() - t0)
    return first, statistics.median(times), atoms.calc


# ------------------------------------------------------------------ 2. evaluation vs run N
def magase_evaluations(model, kw, seed=0):
    """run(n) -> (wall s, CPU s) of n evaluations as an optimizer pays them: ``set_positions`` (FixRigid
    and FixPlanar adjust the new positions), energy, forces (constraints applied); the positions
    alternate between two 1e-6 mm jiggles of every position."""
    atoms = model.to_atoms()
    atoms.calc = MagnetoMechanical(model, **kw)
    atoms.get_forces()
    jig = np.random.default_rng(seed).normal(0.0, 1e-6, (len(atoms), 3))
    jig[:, 2] = 0.0
    a, b = atoms.get_positions() + jig, atoms.get_positions() - jig

    def run(n):
        wall = cpu = 0.0
        for k in range(n):
            w0, c0 = time.perf_counter(), time.process_time()
            atoms.set_positions(a if k % 2 == 0 else b)
            atoms.get_potential_energy()
            atoms.get_forces()
            wall += time.perf_counter() - w0
            cpu += time.process_time() - c0
        return wall, cpu
    return run


def lammps_nve_runner(model, kw, dt_ms, folder):
    """LAMMPS set up from magase's deck for ``kw``'s terms, ``fix nve`` on all atoms; run(n) -> (wall, CPU) s."""
    from magase import units
    deck = write_lammps_input(model, folder, terms=kw["terms"], field=kw["field"])
    lmp = open_deck(deck, folder)
    lmp.command("fix bench_nve all nve")
    lmp.command(f"timestep {dt_ms / units.factor('s'):.17g}")
    lmp.command("thermo 1000000000")
    lmp.command("run 10")

    def run(n):
        w0, c0 = time.perf_counter(), time.process_time()
        lmp.command(f"run {int(n)} pre no post no")
        return time.perf_counter() - w0, time.process_time() - c0
    return run, lmp


def interleave(runners, steps, blocks):
    """Alternate blocks of each runner; per-block (wall, CPU) seconds per call/step."""
    out = [[] for _ in runners]
    for _ in range(blocks):
        for k, r in enumerate(runners):
            w, c = r(steps)
            out[k].append((w / steps, c / steps))
    return out


def stable_dt(model, kw):
    from magase.solvers import stable_timestep
    probe = model.to_atoms()
    probe.calc = MagnetoMechanical(model, **kw)
    return 0.5 * stable_timestep(probe)


def native_evaluation(name, steps, blocks):
    model = load(name)
    kw = terms_for(model, cutoff=CUTOFF_MM)
    with tempfile.TemporaryDirectory(prefix="magase-bench-") as tmp:
        # a step 1e-3 of the MD step: atoms move about as little as magase's jiggle, so neither
        # engine rebuilds neighbour lists (without fix rigid the magnet sites would drift off)
        run_l, lmp = lammps_nve_runner(model, kw, 1e-3 * stable_dt(model, kw), tmp)
        run_m = magase_evaluations(model, kw)
        m, l_ = interleave([run_m, run_l], steps, blocks)
        lmp.close()
    return model, kw, m, l_


# ------------------------------------------------------------------ 3. MD vs run N
def fused_runner(atoms, dt_ms):
    from magase.solvers.fused import FusedViscousVerlet
    dyn = FusedViscousVerlet(atoms, dt_ms, friction=1.0 / DAMPING_MS)
    dyn.run(10)

    def run(n):
        w0, c0 = time.perf_counter(), time.process_time()
        dyn.run(int(n))
        return time.perf_counter() - w0, time.process_time() - c0
    return run


def timed(run):
    def inner(n):
        w0, c0 = time.perf_counter(), time.process_time()
        run(n)
        return time.perf_counter() - w0, time.process_time() - c0
    return inner


def native_md(model, kw, atoms, steps, blocks, neighbor=None):
    dt = stable_dt(model, kw)
    with tempfile.TemporaryDirectory(prefix="magase-bench-") as tmp:
        run_l, lmp = lammps_md_runner(model, kw, dt, tmp, neighbor)
        run_f = fused_runner(atoms, dt)
        f, l_ = interleave([run_f, timed(run_l)], steps, blocks)
        lmp.close()
    return dt, f, l_


def lammps_md_runner(model, kw, dt_ms, folder, neighbor=None):
    """LAMMPS set up from magase's MD deck (the paper's fixes: fix rigid/nve molecule, fix nve, fix
    langevin at T = 0, fix efield) for ``kw``'s terms, 10 warm-up steps run; run(n) -> seconds."""
    deck = write_lammps_input(model, folder, terms=kw["terms"], field=kw["field"],
                              md={"timestep_ms": dt_ms, "steps": 10, "damping_ms": DAMPING_MS, "thermo": 10**9})
    lmp = open_deck(deck, folder)
    if neighbor:
        lmp.command(f"neighbor {neighbor}")
        lmp.command("run 10")

    def run(n):
        t0 = time.perf_counter()
        lmp.command(f"run {int(n)} pre no post no")
        return time.perf_counter() - t0
    return run, lmp


def md_file(name, steps, blocks):
    model = load(name)
    kw = terms_for(model, cutoff=CUTOFF_MM)
    atoms = model.to_atoms()
    atoms.calc = MagnetoMechanical(model, **kw)
    return (model, kw) + native_md(model, kw, atoms, steps, blocks)


def md_chain(steps, blocks):
    """The S4 chain (Q = 1, published mesh size): lower pin fixed, upper pin held by a Grip (LAMMPS:
    both pins fix rigid with force and torque off). The decks' pins (solid_pins=False), as --solver md
    runs them: the fused driver has no kernel for the solid pins' core."""
    from magase.analysis import rigid_fix
    from magase.grips import Grip
    from magase.scenes.chain_setup import chain_model, chain_terms, contact_stiffness
    model = chain_model(1.0)
    lo, hi = model.info["pins"]
    kw = dict(terms=tuple(chain_terms(model, contact_stiffness(1.0), cutoff=24.0, solid_pins=False)), field=None)
    atoms = model.to_atoms()
    atoms.calc = MagnetoMechanical(model, **kw)
    fix = rigid_fix(atoms)
    fix.set_dof(lo, "fixed")
    b, k = fix.bodies, fix.index_of(hi)
    Grip(b.order[b.starts[k]:b.starts[k + 1]], name="upper pin").attach(atoms)
    model.set_body_dof(lo, "fixed")  # for the deck only (the atoms' constraints are set above)
    model.set_body_dof(hi, "fixed")
    # LAMMPS: the published S4 deck's neighbour skin (0.2 cm; the deck magase writes takes the
    # contact's 0.05 mm skin, which rebuilds the 24 mm dipole lists almost every step: 170-200 ms/step)
    return (model, kw) + native_md(model, kw, atoms, steps, blocks, neighbor="0.2 multi")


# ------------------------------------------------------------------ main
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20, help="evaluations per file for the per-call table")
    ap.add_argument("--steps", type=int, default=200, help="calls or MD steps per block (native tables)")
    ap.add_argument("--blocks", type=int, default=5, help="interleaved blocks per engine")
    ap.add_argument("--markdown", action="store_true", help="print README tables")
    ap.add_argument("--fixes", action="store_true", help="per-call table: add a moving floor wall and indenter")
    ap.add_argument("--chain", action="store_true", help="MD table: add the S4 chain (builds it with gmsh)")
    ap.add_argument("--skip-per-call", action="store_true", help="only the native tables")
    ap.add_argument("--files", nargs="*", default=list(FILES))
    args = ap.parse_args(argv)
    ok, why = lammps_status()
    if not ok:
        raise SystemExit(f"LAMMPS backend unavailable: {why}")
    if not DATA.is_dir():
        raise SystemExit(f"published data files not found at {DATA} (set MAGASE_REFERENCE)")
    print(f"LAMMPS {why}; one core; {os.getloadavg()[0]:.1f} load average at the start")

    if not args.skip_per_call:
        print(f"\n1. One evaluation per call (median of {args.repeat}; LAMMPS through its Python module)\n")
        head = ("file", "atoms", "bonds", "terms", "numba ms", "LAMMPS per call ms", "LAMMPS/numba")
        print("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
        for name in args.files:
            model = load(name)
            _, t_numba, _ = time_calls(model, MagnetoMechanical, args.repeat, fixes=args.fixes)
            _, t_lmp, calc = time_calls(model, LammpsCalculator, args.repeat, fixes=args.fixes)
            calc.engine.close()
            print(f"| {name} | {model.n_atoms} | {len(model.bonds)} | "
                  f"{term_names(terms_for(model, args.fixes)['terms'])} | {t_numba * 1e3:.3f} | "
                  f"{t_lmp * 1e3:.2f} | {t_lmp / t_numba:.1f} |", flush=True)

    print(f"\n2. Evaluation against LAMMPS' native step (fix nve; {args.blocks} interleaved blocks of "
          f"{args.steps}; CPU ms, median [min-max] over blocks)\n")
    head = ("file", "atoms", "terms", "magase ms/eval", "LAMMPS ms/step", "LAMMPS/magase (CPU)",
            "LAMMPS/magase (wall)")
    print("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    for name in args.files:
        model, kw, m, l_ = native_evaluation(name, args.steps, args.blocks)
        print(f"| {name} | {model.n_atoms} | {term_names(kw['terms'])} | "
              f"{spread([c * 1e3 for _, c in m], '{:.3f}')} | {spread([c * 1e3 for _, c in l_], '{:.3f}')} | "
              f"{spread([lc / mc for (_, mc), (_, lc) in zip(m, l_)])} | "
              f"{spread([lw / mw for (mw, _), (lw, _) in zip(m, l_)])} |", flush=True)

    print(f"\n3. Damped rigid-body MD against LAMMPS' native step (the paper's fixes; {args.blocks} "
          f"interleaved blocks of {args.steps} steps; CPU ms per step)\n")
    head = ("scene", "atoms", "terms", "dt ms", "FusedViscousVerlet ms/step", "LAMMPS ms/step",
            "LAMMPS/Fused (CPU)", "LAMMPS/Fused (wall)")
    print("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    jobs = [(n, lambda n=n: md_file(n, args.steps, args.blocks)) for n in args.files
            if n != "beam-w2dip-gran-100.0MPa.lam"]  # the gran file is the plain beam's twin with contact
    if args.chain:
        jobs.append(("S4 chain Q=1 (grip)", lambda: md_chain(args.steps, args.blocks)))
    for label, job in jobs:
        model, kw, dt, f, l_ = job()
        print(f"| {label} | {model.n_atoms} | {term_names(kw['terms']).replace('+field', '' if kw['field'] is None else '+field')} | "
              f"{dt:.3g} | {spread([c * 1e3 for _, c in f], '{:.3f}')} | {spread([c * 1e3 for _, c in l_], '{:.3f}')} | "
              f"{spread([lc / fc for (_, fc), (_, lc) in zip(f, l_)])} | "
              f"{spread([lw / fw for (fw, _), (lw, _) in zip(f, l_)])} |", flush=True)
    print(f"\n{os.getloadavg()[0]:.1f} load average at the end")


if __name__ == "__main__":
    main()
