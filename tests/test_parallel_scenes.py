"""A scene's sweep in worker processes gives the serial numbers exactly, and resumes after an interrupt.

The sweep: lattice-compression's curves at 0 and 20 mT on a coarse mesh (each curve actuates, locks
and compresses the lattice; the curves share nothing). This module is the suite's slower parallel
test: about 10 s serial + 12 s with two workers + the interrupted run on an idle 2-core machine.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from _same_results import differences, results
from magase.cli import main
from magase.scenes import SCENES

OPTIONS = {"fields": (0.0, 20.0), "mesh_mm": 1.0, "travel_mm": 1.0, "increments": 2}
ARGS = ["--quick", "--fields", "0,20", "--mesh_mm", "1", "--travel_mm", "1", "--increments", "2"]


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial") / "run"
    res = SCENES["lattice-compression"].run(out, quick=True, jobs=1, **OPTIONS)
    assert res["jobs"] == 1 and len(res["curves"]) == 2
    return out


def test_two_workers_give_the_serial_numbers(serial, tmp_path):
    out = tmp_path / "run"
    res = SCENES["lattice-compression"].run(out, quick=True, jobs=2, **OPTIONS)
    assert res["jobs"] == 2
    a, b = results(serial), results(out)
    assert len(a) == 5  # the scene's results.json and each curve's actuation and compression
    assert differences(a, b) == []


def _checkpoints(out):
    return list(Path(out).glob("*/compression/checkpoint.npz"))


def test_interrupted_parallel_run_resumes_to_the_serial_numbers(serial, tmp_path):
    out = tmp_path / "run"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(__file__).parents[1]),
                                                         os.environ.get("PYTHONPATH", "")])}
    cmd = [sys.executable, "-m", "magase.cli", "run", "lattice-compression", *ARGS, "--jobs", "2", "--out",
           str(out), "-q"]
    proc = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    t0 = time.time()
    while not _checkpoints(out) and proc.poll() is None and time.time() - t0 < 120:
        time.sleep(0.05)
    interrupted = proc.poll() is None
    if interrupted:  # Ctrl-C to the run and its workers, as at a terminal
        os.killpg(proc.pid, signal.SIGINT)
    err = proc.communicate(timeout=120)[1].decode()
    assert interrupted, f"the run finished before any checkpoint was seen: {err[-500:]}"
    assert proc.returncode == 130, err[-2000:]
    assert not (out / "results.json").exists()  # the scene did not finish
    assert main(["run", "lattice-compression", *ARGS, "--jobs", "2", "--out", str(out), "-q"]) == 0
    assert differences(results(serial), results(out)) == []
