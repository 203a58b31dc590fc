"""Where a path-following run's CPU goes, by PathFollower phase (issue 12's profile).

Runs any ``magase run`` command with the PathFollower's phases timed (process CPU, nested: an
increment includes its snap test and bifurcation bracketing) and prints one table at the end:
calls and CPU seconds of every increment, suspected snap (``_snap``: its bisection and follow-backs),
bifurcation, bisection, trial, follow-back (``_landed_on``) and refinement.

    python benchmarks/bench_chain_phases.py run chain-tensile -o Q=1 -o magnets=point --out out/phases

Measured on the S4 chain at lc 0.2 (docs/results.md, S4, stop 25): 624 s user in all; 135 increments
562 s, of which 25 suspected snaps (none confirmed) 205 s and 2 bifurcations 58 s.
"""
from __future__ import annotations

import atexit
import sys
import time

from bench_chain_settle import CALLS, SECONDS, _timed  # noqa: E402 (this folder is on sys.path)

from magase.cli import main
from magase.protocols import branches, refine

PHASES = ("increment", "_step", "_snap", "_bifurcation", "_bisect", "_trial", "_landed_on")


def report():
    print(f"\n{'phase':14s} {'calls':>6s} {'CPU s':>9s}   (process CPU {time.process_time():.1f} s)", file=sys.stderr)
    for name in PHASES + ("refine",):
        if CALLS[name]:
            print(f"{name:14s} {CALLS[name]:6d} {SECONDS[name]:9.1f}", file=sys.stderr)


if __name__ == "__main__":
    for name in PHASES:
        setattr(branches.PathFollower, name, _timed(name, getattr(branches.PathFollower, name), time.process_time))
    refine.refine_increment = _timed("refine", refine.refine_increment, time.process_time)  # imported at each call
    atexit.register(report)
    sys.argv = ["magase"] + sys.argv[1:]
    sys.exit(main())
