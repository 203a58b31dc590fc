"""Command line: list, run beam-relax --quick, plot."""
from __future__ import annotations

import json

import pytest

import numpy as np

from magase.cli import main
from magase.protocols import FieldRamp, read_trajectory
from protocol_models import pinwheel_atoms


def test_list_shows_beam_relax(capsys):
    assert main(["list"]) == 0
    assert "beam-relax" in capsys.readouterr().out


def test_run_beam_relax_quick(tmp_path, capsys):
    out = tmp_path / "beam"
    assert main(["run", "beam-relax", "--quick", "--out", str(out)]) == 0
    res = json.loads((out / "results.json").read_text())
    assert res["converged"] and res["scene"] == "beam-relax" and res["backend"] == "numba"
    assert res["energy_end_mJ"] < res["energy_start_mJ"]
    frames = read_trajectory(out / "beam.extxyz")
    # the start, a frame every 5 optimizer steps, the end
    assert len(frames) >= 3 and "body" in frames[-1].arrays and "dipole" in frames[-1].arrays
    assert frames[-1].get_potential_energy() == pytest.approx(res["energy_end_mJ"], rel=1e-6)


def test_run_beam_relax_with_lbfgs_budget_failure(tmp_path):
    out = tmp_path / "beam"
    assert main(["run", "beam-relax", "--quick", "--solver", "lbfgs", "--steps", "3", "--out", str(out)]) == 1
    res = json.loads((out / "results.json").read_text())
    assert not res["converged"] and res["failures"]


def test_plot_rebuilds_pngs(tmp_path, capsys):
    _, atoms = pinwheel_atoms()
    FieldRamp(atoms, B_mT=np.linspace(0, 60, 4), angle_deg=90.0, fmax=1e-8).run(tmp_path, plot=False)
    assert not (tmp_path / "magnet_angles.png").exists()
    assert main(["plot", str(tmp_path)]) == 0
    assert (tmp_path / "magnet_angles.png").exists() and (tmp_path / "energy.png").exists()


def test_plot_model_from_the_command_line(tmp_path):
    png = tmp_path / "beam.png"
    assert main(["plot-model", "beam-w2dip", str(png), "--lc", "8"]) == 0
    assert png.stat().st_size > 1000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_closed_pipe_is_not_reported_as_an_error(monkeypatch, capsys):
    """`magase list | head -1` printed "magase: error: [Errno 32] Broken pipe" on stderr: a stdout whose
    reader has gone (a pipe with its read end closed, so every write fails) ends quietly."""
    import os
    import sys
    r, w = os.pipe()
    os.close(r)
    out = os.fdopen(w, "w", buffering=1)
    monkeypatch.setattr(sys, "stdout", out)
    try:
        code = main(["list"])
    finally:
        monkeypatch.undo()
        out.close()
    assert code == 141
    assert "error" not in capsys.readouterr().err
