"""Independent tasks in worker processes: ``map_tasks(fn, items, executor)``, results in input order.

A scene's sweep (fields, moduli, Q, a study's variants) is a list of tasks that
share nothing but their inputs. ``executor`` is

* ``None`` -- the one set by :func:`using` (``magase run --jobs N`` sets it), else serial;
* an int ``N`` -- N worker processes of our own (``N = 1``: serial, in this process);
* any object with ``submit(fn, *args) -> Future`` (the ``concurrent.futures`` contract):
  a ``ProcessPoolExecutor`` of your own, or a cluster engine's, e.g. dask.distributed's
  ``Client(...).get_executor()``. Tasks and results must pickle.

Own workers are forked from a forkserver that has imported magase once (no inherited
gmsh or LAMMPS state of this process; "spawn", a fresh interpreter, where there is no
forkserver), with BLAS, OpenMP and numba threads set to 1, so N workers on N cores do
not oversubscribe them; they load numba's compiled kernels from the on-disk cache
(``magase._numba_cache_dir``), compiling only what the cache lacks. Serial or not, BLAS
runs single-threaded (:func:`single_threaded`): the numbers do not depend on the executor.
A worker's progress lines carry its task's label; this process prints one line per
finished task, with the CPU time its worker spent. A failing task stops the sweep: tasks not started are cancelled, and the
exception of the earliest failed item (as a serial run would raise it) is raised with
the item named in a note.
"""
from __future__ import annotations

import os
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from contextlib import contextmanager

from . import _progress
from .errors import ParameterError

# per-worker thread counts; read by OpenBLAS, MKL, OpenMP and numba when they load in a worker
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS",
               "VECLIB_MAXIMUM_THREADS")
PRELOAD = ["magase.scenes", "magase.study", "scipy.sparse.linalg"]  # what the forkserver imports once
_current = {"executor": None}


def check_jobs(jobs, what="jobs"):
    """``jobs`` as given (None, an int >= 1, or an executor); ParameterError otherwise."""
    if jobs is None or hasattr(jobs, "submit"):
        return jobs
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ParameterError(f"{what}: expected an integer >= 1 or an executor with submit(), got {jobs!r}")
    return jobs


def describe(executor):
    """What ran the tasks, for results.json: 1, N, or the executor's class name."""
    executor = _current["executor"] if executor is None else executor
    if executor is None or isinstance(executor, int):
        return executor or 1
    return type(executor).__name__


@contextmanager
def single_threaded():
    """BLAS (numpy's and scipy's OpenBLAS, MKL) at one thread inside the block, as in our workers.

    A thread count changes how OpenBLAS splits its sums, so the last digits of eigenvalues and of
    everything downstream depend on it: one thread everywhere makes a sweep's numbers the same
    whether it runs serially or in workers. (threadpoolctl limits the libraries loaded when it is
    called, so scipy's are loaded first.)"""
    try:
        import scipy.linalg  # noqa: F401 -- loads scipy's own OpenBLAS now, so that it is limited too
        import scipy.sparse.linalg  # noqa: F401
        from threadpoolctl import threadpool_limits
    except ImportError:  # no threadpoolctl: serial and parallel numbers may differ in the last digits
        yield
        return
    with threadpool_limits(1):
        yield


@contextmanager
def using(executor):
    """Make ``executor`` (None, an int or an executor) the default of :func:`map_tasks` inside the block,
    with BLAS single-threaded (:func:`single_threaded`) so the results do not depend on ``executor``."""
    old = _current["executor"]
    _current["executor"] = check_jobs(executor)
    try:
        with single_threaded():
            yield
    finally:
        _current["executor"] = old


@contextmanager
def _single_threaded_children():
    """Thread variables at 1 while our workers start (restored after): they inherit this environment."""
    old = {k: os.environ.get(k) for k in THREAD_VARS}
    os.environ.update({k: "1" for k in THREAD_VARS})
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _context():
    """forkserver where there is one: a server that has imported magase once forks each worker
    (no interpreter start and imports per worker); else spawn."""
    import multiprocessing
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(PRELOAD)
    return ctx


def _label(item):
    text = repr(item)
    return text if len(text) <= 60 else text[:57] + "..."


def run_task(fn, item, label, progress):
    """Run one task in a worker: its progress lines (if on) prefixed by its label, no bars."""
    if progress is not None:
        _progress.enable(True, since=progress, prefix=f"[{label}] ", bars=False)
    try:
        import numba
        numba.set_num_threads(1)  # an external executor's worker may not have NUMBA_NUM_THREADS=1
    except (ImportError, ValueError):
        pass
    cpu = time.process_time()
    with single_threaded():
        out = fn(item)
    return out, time.process_time() - cpu  # the CPU time says how much of the wall time was waiting


def star(fn, args, **kw):
    """``fn(*args, **kw)``: with ``partial(star, fn, **kw)`` a task whose item is an argument tuple."""
    return fn(*args, **kw)


def _named(exc, label, k, n):
    note = f"(in task {k + 1} of {n}: {label})"
    if note not in getattr(exc, "__notes__", []):
        if hasattr(exc, "add_note"):
            exc.add_note(note)
        else:  # Python 3.10: no add_note; the command line reads __notes__ all the same
            exc.__notes__ = [*getattr(exc, "__notes__", []), note]
    return exc


def map_tasks(fn, items, executor=None, labels=None, what="task", on_done=None):
    """``[fn(item) for item in items]``, each call a task of ``executor`` (see the module docstring).

    labels: a name per item for progress lines and errors (default: its repr).
    on_done(k, result): called here as each task finishes (in finishing order), e.g. a progress line
    or a partial results file. Results come back in the order of ``items`` whatever order the tasks
    finish in.
    """
    items = list(items)
    labels = [_label(x) for x in items] if labels is None else [str(x) for x in labels]
    if len(labels) != len(items):
        raise ValueError(f"map_tasks: {len(items)} items but {len(labels)} labels")
    executor = check_jobs(_current["executor"] if executor is None else executor)
    n = len(items)
    if executor is None or executor == 1 or (isinstance(executor, int) and n <= 1):
        out = []
        with single_threaded():  # as in a worker: the same numbers
            for k, (item, label) in enumerate(zip(items, labels)):
                try:
                    out.append(fn(item))
                except Exception as exc:
                    raise _named(exc, label, k, n)
                if on_done is not None:
                    on_done(k, out[-1])
        return out
    if isinstance(executor, int):
        with _single_threaded_children(), ProcessPoolExecutor(max_workers=min(executor, n),
                                                              mp_context=_context()) as pool:
            return _gather(pool, fn, items, labels, what, on_done, f"{min(executor, n)} worker processes")
    return _gather(executor, fn, items, labels, what, on_done, f"a {type(executor).__name__}")


def _gather(executor, fn, items, labels, what, on_done, name):
    n = len(items)
    progress = _progress.started() if _progress.enabled() else None
    t0 = time.perf_counter()
    futures = [executor.submit(run_task, fn, item, label, progress) for item, label in zip(items, labels)]
    index = {f: k for k, f in enumerate(futures)}
    _progress.note(f"{n} {what}s submitted to {name}")
    pending, done_count = set(futures), 0
    try:
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in sorted(done, key=index.get):
                done_count += 1
                if f.exception() is None:
                    _progress.note(f"{what} {index[f] + 1} of {n} ({labels[index[f]]}) finished, "
                                   f"{f.result()[1]:.1f} s CPU in its worker; {done_count} of {n} done, "
                                   f"{time.perf_counter() - t0:.1f} s")
                    if on_done is not None:
                        on_done(index[f], f.result()[0])
            if any(f.exception() is not None for f in done):
                for f in pending:
                    f.cancel()  # not started: never runs; running ones finish (a serial run would not
                wait(pending)   # have started them, but their folders must not be left half written)
                break
    except BaseException:  # KeyboardInterrupt: cancel what has not started, leave at once
        for f in futures:
            f.cancel()
        raise
    failed = [f for f in futures if f.done() and not f.cancelled() and f.exception() is not None]
    if failed:
        k = min(index[f] for f in failed)
        raise _named(futures[k].exception(), labels[k], k, n)
    return [f.result()[0] for f in futures]
