"""Command line: ``magase list``, ``magase run SCENE``, ``magase study accuracy SCENE``, ``magase plot DIR``,
``magase plot-model``.

    magase run beam-relax --out out/beam      # S1 beam, bent by hand, relaxes; writes beam.extxyz
    ase gui out/beam/beam.extxyz
    magase run SCENE --help                   # the scene's options, with units and defaults
    magase run SCENE [--quick] [--solver auto|exact|newton|lbfgs|bfgs|fire|fire2|md]
                     [--backend numba|lammps] [--out DIR] [--NAME VALUE | -o NAME=VALUE ...] [--json]
                     [--jobs N]                # the sweep's independent tasks in N worker processes
    magase plot DIR                           # PNGs of every protocol folder in DIR

Scenes come from ``magase.scenes.SCENES`` plus the main job ``beam-relax``
(:mod:`magase.scenes.main_job`); each declares its options once
(:class:`magase.scenes.options.Option`: name, type, unit, default, quick
default, range), and ``--help``, validation and ``results.json`` use that
declaration. A run prints progress lines on stderr and a short summary on
stdout (``--json``: the full results, as in ``results.json``). Bad input
gives one line ``magase: error: ...`` and exit code 2; ``--debug`` shows
the traceback instead. A run whose relaxations fail exits with 1.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


class UsageError(Exception):
    """A command-line mistake (unknown scene, option or flag): one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def __init__(self, *a, **kw):
        kw.setdefault("allow_abbrev", False)
        super().__init__(*a, **kw)

    def error(self, message):
        raise UsageError(f"{message} (see {self.prog} --help)")


def _registry():
    """name -> Scene: magase.scenes.SCENES and the main job beam-relax."""
    from .scenes import SCENES
    from .scenes.main_job import BEAM_RELAX
    return {BEAM_RELAX.name: BEAM_RELAX, **SCENES}


# ------------------------------------------------------------------ run
def _metavar(opt):
    return {"float": "X", "int": "N", "bool": "true|false", "str": "|".join(opt.choices or ("NAME",)),
            "floats": "X,X,...", "strs": "NAME,..."}[opt.kind]


def _scene_parser(scene):
    from .protocols import BACKENDS, SOLVERS
    from .scenes.options import option_help

    ap = _Parser(prog=f"magase run {scene.name}", description=scene.description,
                 epilog="Scene options can also be given as -o NAME=VALUE. Lists: comma-separated "
                        "(1,10,100) or JSON ([1, 10, 100]). --debug shows tracebacks.")
    ap.add_argument("scene", choices=[scene.name], help=argparse.SUPPRESS)
    ap.add_argument("--out", default=None, help=f"output folder (default out/{scene.name})")
    ap.add_argument("--quick", action="store_true", help="coarse version that finishes in seconds "
                    "(the options' quick defaults)")
    ap.add_argument("--solver", choices=SOLVERS, default=None,
                    help=f"relaxation solver (default {scene.default_solver})")
    ap.add_argument("--backend", choices=BACKENDS, default="numba", help="energy backend (default numba)")
    ap.add_argument("--option", "-o", action="append", default=[], metavar="NAME=VALUE",
                    help="a scene option (see below)")
    ap.add_argument("--json", action="store_true", help="print the full results (JSON) instead of the summary")
    ap.add_argument("--quiet", "-q", action="store_true", help="no progress lines on stderr")
    _jobs_argument(ap)
    grp = ap.add_argument_group(f"options of {scene.name}")
    for opt in scene.params:
        grp.add_argument(f"--{opt.name}", dest=f"opt:{opt.name}", default=None, metavar=_metavar(opt),
                         help=option_help(opt).replace("%", "%%"))
    return ap


def _jobs(text):
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return n


def _jobs_argument(ap):
    ap.add_argument("--jobs", "-j", type=_jobs, default=1, metavar="N",
                    help="worker processes for the independent parts of a sweep (default 1: serial; "
                         "the results are the same)")


def _scene_options(scene, ns):
    """The options given (--NAME VALUE and -o NAME=VALUE), parsed by their declarations."""
    given = {}
    for opt in scene.params:
        text = getattr(ns, f"opt:{opt.name}")
        if text is not None:
            given[opt.name] = opt.parse(text, scene.name)
    for kv in ns.option:
        name, eq, text = kv.partition("=")
        name = name.strip()
        if not eq or not name:
            raise UsageError(f"-o {kv!r}: expected NAME=VALUE (see magase run {scene.name} --help)")
        opt = scene.option(name)
        if opt is None:
            raise UsageError(f"-o {name}: {scene.name} has no option {name!r}; its options: "
                             f"{', '.join(o.name for o in scene.params)} (see magase run {scene.name} --help)")
        if name in given:
            raise UsageError(f"option {name} given twice")
        given[name] = opt.parse(text, scene.name)
    return given


def _run(argv):
    from . import _progress

    scenes = _registry()
    name = next((a for a in argv if a in scenes), None)
    if name is None:
        stray = next((a for a in argv if not a.startswith("-")), None)
        if stray is not None:
            raise UsageError(f"unknown scene {stray!r}; scenes: {', '.join(scenes)} (magase list)")
        if any(a in ("-h", "--help") for a in argv):
            print("usage: magase run SCENE [--help] [options]\n\nscenes:")
            for k, s in scenes.items():
                print(f"  {k:24s} {s.description}")
            return 0
        raise UsageError(f"missing SCENE; scenes: {', '.join(scenes)} (magase list)")
    scene = scenes[name]
    ns = _scene_parser(scene).parse_args(argv)
    options = _scene_options(scene, ns)
    scene.values(ns.quick, ns.solver, ns.backend, **options)  # every check before anything is written
    out = ns.out or str(Path("out") / scene.name)
    _progress.enable(not ns.quiet)
    _progress.note(f"{scene.name}{' --quick' if ns.quick else ''}: writing into {out}")
    t0 = time.perf_counter()
    try:
        res = scene.run(out, quick=ns.quick, solver=ns.solver, backend=ns.backend, jobs=ns.jobs, **options)
    finally:
        _progress.enable(False)
    if ns.json:
        print(json.dumps(res, indent=2, default=str))
    else:
        print(summary(res, out, time.perf_counter() - t0))
    ok = not (isinstance(res, dict) and (res.get("failures") or res.get("converged") is False))
    return 0 if ok else 1


# ------------------------------------------------------------------ summaries
def _fmt(v):
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def summary(res, out, wall):
    """A few human lines about a finished run (the full record is results.json)."""
    name = res.get("scene", "?")
    head = f"{name}{' (quick)' if res.get('quick') else ''}: finished in {wall:.1f} s, solver {res.get('solver')}, " \
           f"backend {res.get('backend')}"
    lines = [head] + _SUMMARIES.get(name, _generic)(res)
    fails = res.get("failures")
    if fails:
        lines.append(f"  {len(fails)} failure(s): {fails[0] if isinstance(fails[0], str) else json.dumps(fails[0])}")
    lines.append(f"  wrote {out}/ (results.json holds everything; --json prints it; magase plot {out} draws it)")
    return "\n".join(lines)


def _beam_relax_summary(r):
    terms = ", ".join(f"{k} {v:.4g}" for k, v in r.get("term_energies_mJ", {}).items())
    return [f"  {r['atoms']} atoms; {'converged' if r['converged'] else 'NOT converged'} after {r['steps']} steps",
            f"  energy {r['energy_start_mJ']:.4g} -> {r['energy_end_mJ']:.4g} mJ ({terms})",
            f"  magnet distance {r['magnet_distance_mm']:.3f} mm, body angles "
            + ", ".join(f"{a:.1f}" for a in r["body_angles_deg"]) + " deg",
            f"  trajectory: ase gui {r['trajectory']}  (headless: ase gui {r['trajectory']}@-1 -o shot.png)"]


def _stability_summary(r):
    lines = [f"  {r['parameters']['atoms']} atoms"]
    for E, row in r["outcomes"].items():
        lines.append(f"  E = {E:>5s} MPa: {row['outcome']:16s} (straight -> {row['straight']}, indented -> "
                     f"{row['indented']}, fold -> {row['folded']}, opened -> {row['opened']})")
    lines.append("  paper: " + "; ".join(f"{k} MPa {v}" if k.isdigit() else f"{k.replace('_', ' ')}: {v}"
                                       for k, v in r["paper"].items()))
    if r.get("open_threshold_100MPa"):
        lines.append(f"  100 MPa fold straightens when opened by {r['open_threshold_100MPa']['bracket_mm']} mm")
    return lines


def _unfold_summary(r):
    return [f"  {r['parameters']['atoms']} atoms, {len(r['gap_mm'])} gaps",
            f"  energy maximum at a gap of {r['energy_max_gap_mm']:.2f} mm (paper "
            f"{r['paper']['energy_max_gap_mm']} mm); minimum at contact: {r['minimum_at_contact']}"]


def _critical_summary(r):
    lo, hi = r["critical_modulus_MPa"]
    return [f"  {r['parameters']['atoms']} atoms, {len(r['trials'])} trials",
            f"  critical modulus {lo:.1f}-{hi:.1f} MPa (paper {r['paper']['critical_modulus_MPa'][0]:g}-"
            f"{r['paper']['critical_modulus_MPa'][1]:g}); one-state linear estimate "
            f"{r['linear_estimate']['critical_modulus_MPa']:.1f} MPa"]


def _lattice_summary(r):
    lines = []
    for k, v in r["lattices"].items():
        lines.append(f"  {k:19s} {v['atoms']:5d} atoms: turns {v['lattice_turn_deg']:6.1f} deg as a whole, "
                     f"magnets {v['rotation_rel_mean_deg']:.1f} deg relative to it ({v['png']})")
    c = r["compact"]
    paper = r["paper"]["compact_rotation_deg"]
    rows = ", ".join(f"{row['B_mT']:g} mT {row['inner_deg']:.2f}"
                     + (f" (paper {paper[int(row['B_mT'])]})" if int(row["B_mT"]) in paper and row["B_mT"] else "")
                     for row in c["rotations"])
    lines.append(f"  compact 3x3 ({c['source']}, {c['atoms']} atoms), inner magnets turn (deg): {rows}")
    return lines


def _generic(r):
    return [f"  {k}: {_fmt(v)}" for k, v in r.items()
            if isinstance(v, (int, float, str, bool)) and k not in ("scene", "quick", "solver", "backend")]


_SUMMARIES = {"beam-relax": _beam_relax_summary, "beam-stability": _stability_summary,
              "beam-unfold": _unfold_summary, "beam-critical-modulus": _critical_summary,
              "lattice-actuation": _lattice_summary}


# ------------------------------------------------------------------ plot
def _plot(folder):
    """PNGs of every folder at or below ``folder`` that holds results (recursively)."""
    from .protocols.plots import plot_folder

    root = Path(folder)
    if not root.is_dir():
        raise UsageError(f"{folder}: no such folder")
    found = sorted({p.parent for p in root.rglob("results.json")} | {p.parent for p in root.rglob("observables.csv")})
    written = []
    for d in found:
        try:
            written += plot_folder(d)
        except (ValueError, OSError, KeyError) as exc:  # one bad folder does not stop the others
            print(f"magase: skipped {d}: {type(exc).__name__}: {exc}", file=sys.stderr)
    if not written:
        what = "no results.json or observables.csv" if not found else "none of its results has observables to plot"
        raise UsageError(f"{folder}: nothing to plot ({what} in {len(found)} folder(s) at or below it)")
    for p in written:
        print(p)
    return 0


# ------------------------------------------------------------------ main
def _top_parser(scenes):
    ap = _Parser(prog="magase", description="magneto-mechanical metamaterials on ASE",
                 epilog="magase run SCENE --help lists a scene's options. --debug shows tracebacks.")
    sub = ap.add_subparsers(dest="cmd", required=True, parser_class=_Parser)
    sub.add_parser("list", help="list the scenes")
    sub.add_parser("run", help="run a scene: magase run SCENE [--quick] [...] (magase run SCENE --help)",
                   add_help=False)
    plot = sub.add_parser("plot", help="draw the PNG plots of an output folder (and its subfolders)")
    plot.add_argument("dir")
    study = sub.add_parser("study", help="magase study accuracy SCENE [--quick] [--out DIR]: error against "
                           "wall time for each fidelity knob, a chart and results.json; magase study stability "
                           "SCENE: every solver on the scene's hard steps (docs/stability.md)")
    study.add_argument("kind", choices=["accuracy", "stability"])
    study.add_argument("scene")
    study.add_argument("--quick", action="store_true", help="the knobs' quick values (for CI)")
    study.add_argument("--out", default=None, help="output folder (default out/study-SCENE)")
    _jobs_argument(study)
    sub.add_parser("plot-model", add_help=False,
                   help="picture of a model: magase plot-model NAME|model.npz|frame.extxyz OUT.png")
    return ap


def _main(argv):
    if argv and argv[0] == "run":
        return _run(argv[1:])
    if argv and argv[0] == "plot-model":  # its own parser: magase.plot.main
        from .plot import main as plot_main
        return plot_main(argv[1:])
    scenes = _registry()
    args = _top_parser(scenes).parse_args(argv)
    if args.cmd == "list":
        for k, s in scenes.items():
            print(f"{k:24s} {s.description}")
        return 0
    if args.cmd == "study":
        return _study(args)
    return _plot(args.dir)


def _study(args):
    if args.kind == "stability":  # issue 17 item 4: every solver on the scene's hard steps
        from .study.stability import run
        res = run(args.scene, Path(args.out or f"out/stability-{args.scene}"), quick=args.quick,
                  progress=lambda m: print(m, file=sys.stderr))
        print(f"{args.scene}: stability map {res['table']}, chart {res['chart']} ({res['cpu_s']:.0f} s CPU)")
        return 0
    from .study import STUDIES
    if args.scene not in STUDIES:
        raise UsageError(f"no accuracy study for {args.scene!r}; studies: {', '.join(STUDIES)}")
    st = STUDIES[args.scene]
    out = Path(args.out or f"out/study-{args.scene}")
    res = st.run(out, quick=args.quick, progress=lambda m: print(m, file=sys.stderr), jobs=args.jobs)
    print(f"{st.scene}: reference {res['reference']:.6g} {st.unit} ({res['reference_how']}); default "
          f"{res['default']} error {res['default_error']:.3g} (tolerance {st.tolerance:g}: "
          f"{'within' if res['default_within_tolerance'] else 'NOT within'}); chart {res['chart']}")
    return 0


def _one_line(exc):
    text = " ".join([str(exc).strip() or type(exc).__name__, *getattr(exc, "__notes__", [])])  # notes: a task named
    return " ".join(part.strip() for part in text.splitlines() if part.strip())


def main(argv=None):
    """Entry point; returns the exit code (0 ok, 1 a relaxation failed, 2 bad input)."""
    from .errors import MagaseError

    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]
    try:
        return _main(argv)
    except SystemExit as exc:  # --help, or a sub-parser that exits
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    except KeyboardInterrupt:
        if debug:
            raise
        print("magase: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader closed the pipe (`magase list | head`): quiet, as Unix tools
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error at exit's flush
        return 141  # 128 + SIGPIPE, the shell's code for a writer whose reader left
    except (UsageError, MagaseError, OSError) as exc:
        if debug:
            raise
        print(f"magase: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except Exception as exc:  # a bug, not bad input: still one line, the traceback with --debug
        if debug:
            raise
        print(f"magase: internal error: {type(exc).__name__}: {_one_line(exc)} "
              "(run again with --debug for the traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
