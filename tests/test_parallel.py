"""magase.parallel.map_tasks: order, failures named, executors of any kind, single-threaded workers."""
from __future__ import annotations

import os
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

from magase import parallel
from magase.cli import main
from magase.errors import ParameterError


def _slow_square(x):
    time.sleep(0.05 * (3 - x))  # the first item finishes last
    return x * x


def _fails_on_two(x):
    if x == 2:
        raise ParameterError(f"bad item {x}")
    return x


def _threads(_):
    from threadpoolctl import threadpool_info
    return os.environ.get("OPENBLAS_NUM_THREADS"), sorted({d["num_threads"] for d in threadpool_info()})


def test_results_in_input_order_with_workers():
    done = []
    got = parallel.map_tasks(_slow_square, [0, 1, 2, 3], 2, on_done=lambda k, r: done.append(k))
    assert got == [0, 1, 4, 9]
    assert sorted(done) == [0, 1, 2, 3]


def test_any_concurrent_futures_executor():
    with ThreadPoolExecutor(2) as ex:
        assert parallel.map_tasks(_slow_square, [0, 1, 2], ex) == [0, 1, 4]
    assert parallel.describe(ThreadPoolExecutor(1)) == "ThreadPoolExecutor"


@pytest.mark.parametrize("jobs", [1, 2])
def test_failure_keeps_its_type_and_names_the_item(jobs):
    with pytest.raises(ParameterError, match="bad item 2") as err:
        parallel.map_tasks(_fails_on_two, [1, 2, 3], jobs, labels=["one", "two", "three"])
    assert err.value.__notes__ == ["(in task 2 of 3: two)"]


def test_workers_and_scene_runs_are_single_threaded():
    pytest.importorskip("threadpoolctl", reason="threadpoolctl limits BLAS threads at run time")
    env, counts = parallel.map_tasks(_threads, [0, 1], 2)[0]
    assert env == "1" and counts == [1]
    with parallel.using(None):
        assert _threads(0)[1] == [1]


def test_using_sets_the_default_executor():
    with parallel.using(2):
        assert parallel.describe(None) == 2
    assert parallel.describe(None) == 1


@pytest.mark.parametrize("bad", [0, -1, 1.5, "2", True])
def test_bad_jobs(bad):
    with pytest.raises(ParameterError, match="jobs: expected an integer >= 1"):
        parallel.check_jobs(bad)


def test_cli_bad_jobs_is_one_line(capsys):
    assert main(["run", "beam-relax", "--quick", "--jobs", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--jobs" in err[0] and "expected an integer >= 1, got '0'" in err[0]


def test_dask_local_cluster_executor():
    distributed = pytest.importorskip("distributed", reason="dask[distributed] (optional) gives the "
                                      "cluster executor this test drives")
    # one worker process (each takes seconds to start), two threads in it: tasks still pickled, out of order
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=True, dashboard_address=None,
                                  silence_logs=40) as cluster, distributed.Client(cluster) as client:
        assert parallel.map_tasks(_slow_square, [0, 1, 2, 3], client.get_executor()) == [0, 1, 4, 9]
        with pytest.raises(ParameterError, match="bad item 2"):
            parallel.map_tasks(_fails_on_two, [1, 2, 3], client.get_executor())


def test_the_command_line_error_names_the_task():
    from magase.cli import _one_line
    with pytest.raises(ParameterError) as err:
        parallel.map_tasks(_fails_on_two, [1, 2], 1, labels=["B0mT-flat", "B20mT-flat"])
    assert _one_line(err.value) == "bad item 2 (in task 2 of 2: B20mT-flat)"
