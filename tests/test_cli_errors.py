"""The command line on bad input: one line naming the cause, exit code 2, no traceback (--debug: the traceback).

Also: per-scene --help from the option declarations, a short summary (JSON only with --json), progress
on stderr, magase plot on any output folder, no empty folders after a failed run, numba's cache
outside the package.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from magase.cli import main
from magase.errors import ParameterError
from magase.scenes import SCENES


def error_line(capsys, argv):
    """Run the CLI; assert exit 2 and exactly one 'magase: error:' line on stderr; return it."""
    assert main(argv) == 2
    cap = capsys.readouterr()
    lines = [ln for ln in cap.err.splitlines() if ln.strip() and not ln.startswith("  [")]  # not progress
    assert len(lines) == 1 and lines[0].startswith("magase: error: "), cap.err
    assert "Traceback" not in cap.err and cap.out == ""
    return lines[0]


@pytest.mark.parametrize("argv,words", [
    (["run", "beam-relax", "-o", "E=abc"], ["option E (MPa)", "a number > 0", "'abc'"]),
    (["run", "beam-relax", "--E", "-5"], ["option E (MPa)", "> 0", "'-5'"]),
    (["run", "beam-relax", "--steps", "2.5"], ["option steps", "an integer >= 1"]),
    (["run", "beam-relax", "--angle", "nan"], ["option angle (deg)", "'nan'"]),
    (["run", "beam-unfold", "-o", "gap_step_mm=0"], ["option gap_step_mm (mm)", "> 0", "'0'"]),
    (["run", "beam-unfold", "-o", "gap_max_mm=1"], ["gap_max_mm / gap_step_mm", "at least 3 gaps"]),
    (["run", "beam-stability", "-o", "E=5"], ["beam-stability has no option 'E'", "moduli"]),
    (["run", "beam-stability", "--E", "5"], ["unrecognized arguments: --E 5", "magase run beam-stability --help"]),
    (["run", "beam-unfold", "--angle", "5"], ["unrecognized arguments: --angle 5"]),
    (["run", "beam-stability", "--moduli", "1,ten"], ["option moduli (MPa)", "'1,ten'"]),
    (["run", "beam-stability", "-o", "open_threshold=maybe"], ["option open_threshold", "true or false"]),
    (["run", "beam-stability", "-o", "md_steps=100"], ["md_steps", "only with solver 'md'"]),
    (["run", "beam-critical-modulus", "-o", "lo_MPa=500", "-o", "hi_MPa=400"], ["lo_MPa must be below hi_MPa"]),
    (["run", "beam-critical-modulus", "-o", "contact=glue"], ["option contact", "faces, nodes", "'glue'"]),
    (["run", "lattice-actuation", "-o", "lattices=square,hex"], ["option lattices", "square-achiral"]),
    (["run", "lattice-actuation", "-o", "noequals"], ["expected NAME=VALUE"]),
    (["run", "beam-relax", "--solver", "magic"], ["--solver", "invalid choice: 'magic'"]),
    (["run", "no-such-scene"], ["unknown scene 'no-such-scene'", "beam-relax"]),
    (["run"], ["missing SCENE"]),
    (["frobnicate"], ["invalid choice: 'frobnicate'"]),
])
def test_bad_input_is_one_line_exit_2(capsys, tmp_path, argv, words):
    line = error_line(capsys, argv + ["--out", str(tmp_path / "never")] if argv[:1] == ["run"] and len(argv) > 1
                      else argv)
    for w in words:
        assert w in line, line
    assert not (tmp_path / "never").exists()  # validation comes before any folder is made


def test_debug_shows_the_traceback(tmp_path):
    with pytest.raises(ParameterError, match="gap_step_mm"):
        main(["run", "beam-unfold", "-o", "gap_step_mm=0", "--debug", "--out", str(tmp_path / "x")])


def test_library_validates_too(tmp_path):
    with pytest.raises(ParameterError, match=r"option gap_step_mm \(mm\)"):
        SCENES["beam-unfold"].run(tmp_path / "x", gap_step_mm=0)
    with pytest.raises(ParameterError, match="only with solver 'md'"):
        SCENES["beam-unfold"].run(tmp_path / "x", md_steps=10)
    assert not (tmp_path / "x").exists()


def test_failed_run_leaves_no_empty_folder(capsys, tmp_path):
    out = tmp_path / "a" / "b"
    # a beam mesh size above the case mesh size: the builder refuses it after the folder was made
    line = error_line(capsys, ["run", "beam-relax", "--lc_beam_mm", "5", "--out", str(out)])
    assert "lc_beam" in line
    assert not (tmp_path / "a").exists()
    keep = tmp_path / "kept"
    (keep / "old").mkdir(parents=True)
    error_line(capsys, ["run", "beam-relax", "--lc_beam_mm", "5", "--out", str(keep)])
    assert (keep / "old").is_dir()  # folders that were there before stay


def test_scene_help_lists_options_with_units_and_defaults(capsys):
    assert main(["run", "beam-unfold", "--help"]) == 0
    out = capsys.readouterr().out
    flat = " ".join(out.split())  # argparse wraps lines
    # gap_step_mm's default is the chosen model's (magase.scenes.model_choice), 0.5 mm; --quick 0.5 mm
    assert "--gap_step_mm" in out and "[mm]" in out and "gap increment [mm] (default 0.5; --quick: 0.5" in flat
    assert "--E X" in out and "[MPa]" in out and "only with --solver md" in out
    for scene in SCENES.values():  # every declared option appears in its scene's help
        assert main(["run", scene.name, "--help"]) == 0
        text = capsys.readouterr().out
        assert all(f"--{o.name}" in text for o in scene.params)
    assert main(["run", "--help"]) == 0
    assert "beam-relax" in capsys.readouterr().out


def test_run_prints_a_summary_progress_and_json_on_request(capsys, tmp_path):
    out = tmp_path / "beam"
    assert main(["run", "beam-relax", "--quick", "--out", str(out)]) == 0
    cap = capsys.readouterr()
    lines = cap.out.strip().splitlines()
    assert lines[0].startswith("beam-relax (quick): finished in") and len(lines) <= 10
    assert "{" not in cap.out  # no JSON dump
    assert "meshed the beam" in cap.err and "relaxed:" in cap.err  # progress lines on stderr
    res = json.loads((out / "results.json").read_text())
    assert res["options"]["E"] == {"value": 100.0, "unit": "MPa"}
    assert res["options"]["lc_beam_mm"]["value"] == 0.6  # the quick default
    assert main(["run", "beam-relax", "--quick", "--quiet", "--json", "--E", "200", "--out", str(out)]) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["options"]["E"]["value"] == 200.0 and cap.err == ""
    # the main job's folder is plottable
    assert main(["plot", str(out)]) == 0
    assert (out / "energy.png").exists()


def test_plot_recurses_and_says_when_nothing_is_plottable(capsys, tmp_path):
    from magase.protocols import FieldRamp
    from protocol_models import pinwheel_atoms

    _, atoms = pinwheel_atoms()
    sub = tmp_path / "scene" / "ramp-exact-numba"
    FieldRamp(atoms, B_mT=np.linspace(0, 60, 3), angle_deg=90.0, fmax=1e-8).run(sub, plot=False)
    (tmp_path / "scene" / "results.json").write_text(json.dumps({"scene": "x"}))
    assert main(["plot", str(tmp_path / "scene")]) == 0
    assert (sub / "magnet_angles.png").exists()
    capsys.readouterr()
    (tmp_path / "bare").mkdir()
    line = error_line(capsys, ["plot", str(tmp_path / "bare")])
    assert "nothing to plot" in line
    assert "no such folder" in error_line(capsys, ["plot", str(tmp_path / "absent")])


def _python(code, env):
    root = Path(__file__).resolve().parents[1]
    env = {**env, "PYTHONPATH": str(root) + os.pathsep + env.get("PYTHONPATH", "")}
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          check=True).stdout.strip()


def test_numba_cache_goes_to_a_user_folder(tmp_path):
    import magase
    leaf = "magase-src-" + magase._sources_hash()
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "MAGASE_CACHE_DIR")}
    code = "import magase, numba; print(numba.config.CACHE_DIR)"
    got = _python(code, {**env, "MAGASE_CACHE_DIR": str(tmp_path / "c")})
    assert got == str(tmp_path / "c" / "numba" / leaf)
    got = _python(code, {**env, "XDG_CACHE_HOME": str(tmp_path / "xdg")})
    assert got == str(tmp_path / "xdg" / "magase" / "numba" / leaf)
    got = _python(code, {**env, "NUMBA_CACHE_DIR": str(tmp_path / "mine")})  # the user's folder, per version
    assert got == str(tmp_path / "mine" / leaf)
    # a worker inherits the folder unchanged (not nested twice)
    got = _python(code, {**env, "NUMBA_CACHE_DIR": str(tmp_path / "mine" / leaf)})
    assert got == str(tmp_path / "mine" / leaf)
    # numba imported first: still redirected
    got = _python("import numba, magase; print(numba.config.CACHE_DIR)", {**env, "MAGASE_CACHE_DIR": str(tmp_path / "d")})
    assert got == str(tmp_path / "d" / "numba" / leaf)


def test_numba_cache_is_per_version_of_the_sources(tmp_path):
    """numba's cache checks a kernel against its own file only: a cached caller keeps the old code
    of a callee in another module after that module changes (shown first on a bare package). The
    folder named by magase's sources' hash gives changed sources a fresh cache."""
    import shutil
    import magase
    callee = "import numba\n\n@numba.njit(cache=True)\ndef f():\n    return {}\n"
    caller = "import numba\nfrom ._probe_callee import f\n\n@numba.njit(cache=True)\ndef g():\n    return f()\n"
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "MAGASE_CACHE_DIR", "PYTHONPATH")}

    def run(pkg, cache, first):
        code = (first + "; " if first else "") + f"from {pkg}._probe_caller import g; print(g())"
        e = {**env, "PYTHONPATH": str(tmp_path), **cache}
        return subprocess.run([sys.executable, "-c", code], env=e, capture_output=True, text=True, cwd=tmp_path,
                              check=True).stdout.strip()

    bare = tmp_path / "bare"
    bare.mkdir()
    (bare / "__init__.py").write_text("")
    pkg = tmp_path / "magase"
    shutil.copytree(Path(magase.__file__).parent, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    for p in (bare, pkg):
        (p / "_probe_callee.py").write_text(callee.format(1))
        (p / "_probe_caller.py").write_text(caller)
    plain = {"NUMBA_CACHE_DIR": str(tmp_path / "plain")}
    ours = {"MAGASE_CACHE_DIR": str(tmp_path / "cache")}
    assert run("bare", plain, "") == "1" and run("magase", ours, "import magase") == "1"
    for p in (bare, pkg):
        (p / "_probe_callee.py").write_text(callee.format(2))
    assert run("bare", plain, "") == "1"  # numba alone: the caller's cached code is stale
    assert run("magase", ours, "import magase") == "2"
    folders = sorted(p.name for p in (tmp_path / "cache" / "numba").iterdir())
    assert len(folders) == 2 and all(f.startswith("magase-src-") for f in folders)
