"""S3 buckling current against mesh size, for both rim-stiffness rules of the builder.

For each mesh size lc and rule (``halved``: every boundary bond at half stiffness;
``published``: the inner holes' rims at full stiffness, as the authors' data file),
the current is raised in ``--step`` A increments from 0 (exact Newton, centre magnet
held, the decks' coil and contact), relaxing after each, until the structure jumps
(twist of the outer magnets > 5 deg). Reported per row: atoms, the jump bracket
[last unbuckled, first buckled] (A), the critical current from the lowest
eigenvalue of the last two unbuckled states extrapolated linearly to zero (A),
lambda_min at 0 A (N/mm), and the wall time. The jumped state is relaxed with a
step budget only (``--jump-steps``): it only has to show the jump.

    python benchmarks/bench_cell_convergence.py --lc 0.5,0.25,0.177,0.125 --step 0.1
    python benchmarks/bench_cell_convergence.py --source published --lc 0.25 --rules file --top 10 \
        --step 0.2 --stack 5 --stack-base bottom --dipoles      # S3 item (a)+(b) on the authors' file
"""
from __future__ import annotations

import argparse
import time

from magase.scenes import cell
from magase.study.cell_jump import up_until_jump


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--lc", default="0.5,0.25,0.177,0.125")
    ap.add_argument("--rules", default="halved,published")
    ap.add_argument("--step", type=float, default=0.1)
    ap.add_argument("--jump-steps", type=int, default=40)
    ap.add_argument("--top", type=float, default=6.0, help="highest current tried (A)")
    ap.add_argument("--source", default="builder", choices=("builder", "published"))
    ap.add_argument("--stack", type=int, default=1, help="sub-magnets through the thickness (1: planar)")
    ap.add_argument("--stack-base", default="mid", choices=("mid", "bottom"))
    ap.add_argument("--dipoles", action="store_true", help="magnet-magnet interaction")
    args = ap.parse_args()
    print("| lc (mm) | rim rule | atoms | jump bracket (A) | eigenvalue I_c (A) | lambda_min at 0 A (N/mm) | wall (s) |")
    print("|---|---|---|---|---|---|---|")
    for lc in map(float, args.lc.split(",")):
        for rule in args.rules.split(","):
            t0 = time.perf_counter()
            model = cell.cell_model(args.source, lc, rule)
            r = up_until_jump(model, args.step, args.top, args.jump_steps, args.stack, args.stack_base, args.dipoles)
            lo, hi = r["bracket"]
            br = f"{lo:.2f}-{hi:.2f}" if hi is not None else f"no jump up to {lo:g}"
            eig = f"{r['eigen']:.3f}" if r["eigen"] is not None else "-"
            print(f"| {lc:g} | {rule} | {model.n_atoms} | {br} | {eig} | {r['lambda0']:.3e} | "
                  f"{time.perf_counter() - t0:.0f} |", flush=True)


if __name__ == "__main__":
    main()
