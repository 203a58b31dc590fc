"""Progress lines on stderr while a scene runs (switched on by the command line; silent by default).

``note(msg)`` prints ``  [  12.3 s] msg`` to stderr when enabled; ``bars()``
tells protocols whether to draw their tqdm bar (enabled and stderr is a terminal).
"""
from __future__ import annotations

import sys
import time

_state = {"on": False, "t0": time.perf_counter()}


def enable(on=True):
    """Switch progress lines on (or off) and restart the clock."""
    _state["on"] = bool(on)
    _state["t0"] = time.perf_counter()


def enabled():
    return _state["on"]


def note(msg):
    """One progress line on stderr (only when enabled)."""
    if _state["on"]:
        print(f"  [{time.perf_counter() - _state['t0']:6.1f} s] {msg}", file=sys.stderr, flush=True)


def bars():
    """True when protocols should draw a tqdm bar (progress on and stderr a terminal)."""
    return _state["on"] and sys.stderr.isatty()
