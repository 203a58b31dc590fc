"""Progress lines on stderr while a scene runs (switched on by the command line; silent by default).

``note(msg)`` prints ``  [  12.3 s] msg`` to stderr when enabled; ``bars()``
tells protocols whether to draw their tqdm bar (enabled and stderr is a terminal).
A worker process (:mod:`magase.parallel`) keeps its parent's clock (``since``), puts
its task's label before each line and draws no bars (they would overwrite each other).
"""
from __future__ import annotations

import sys
import time

_state = {"on": False, "t0": time.perf_counter(), "prefix": "", "bars": True}


def enable(on=True, since=None, prefix="", bars=True):
    """Switch progress lines on (or off) and restart the clock (``since``: a ``started()`` value to go on
    from); ``prefix`` goes before every line; ``bars=False``: no tqdm bars."""
    _state.update(on=bool(on), prefix=str(prefix), bars=bool(bars),
                  t0=time.perf_counter() - (0.0 if since is None else time.time() - since))


def enabled():
    return _state["on"]


def started():
    """The wall-clock time (time.time()) at which the clock started, for a worker's ``enable(since=...)``."""
    return time.time() - (time.perf_counter() - _state["t0"])


def note(msg):
    """One progress line on stderr (only when enabled)."""
    if _state["on"]:
        print(f"  [{time.perf_counter() - _state['t0']:6.1f} s] {_state['prefix']}{msg}", file=sys.stderr, flush=True)


def bars():
    """True when protocols should draw a tqdm bar (progress on, bars allowed and stderr a terminal)."""
    return _state["on"] and _state["bars"] and sys.stderr.isatty()
