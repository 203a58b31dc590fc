"""Scene options, declared once: name, type, unit, default, quick default, range, help.

The same :class:`Option` list drives ``magase run SCENE --help``, the
validation of values given on the command line (``--NAME VALUE`` or ``-o
NAME=VALUE``, strings) or from Python (``Scene.run(out, **options)``), and the
``options`` record (value and unit of each) in ``results.json``. A bad value
raises :class:`magase.errors.ParameterError` naming the scene, the option, its
unit and what it accepts.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass

from ..errors import ParameterError

_KINDS = ("float", "int", "bool", "str", "floats", "strs")
_TRUE, _FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


@dataclass(frozen=True)
class Option:
    """One scene option.

    kind: "float", "int", "bool", "str", "floats" (a list of numbers) or "strs" (a list of names).
    lo / hi: bounds of a number (or of every number of a list); ``lo_open``: lo itself excluded.
    choices: the accepted names of a "str" / "strs" option.
    quick: default under ``--quick`` (None: the same as ``default``).
    solver: the option applies only with this solver (e.g. "md"): giving it otherwise is an error.
    """
    name: str
    kind: str
    default: object
    unit: str = ""
    help: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    choices: tuple | None = None
    quick: object = None
    solver: str | None = None

    def __post_init__(self):
        assert self.kind in _KINDS, self.kind

    # ---------------------------------------------------------------- text
    def accepts(self):
        """What the option accepts, in words (for help and error messages)."""
        if self.kind == "bool":
            return "true or false"
        if self.kind in ("str", "strs"):
            names = ", ".join(map(str, self.choices or ()))
            one = f"one of {names}" if self.choices else "a name"
            return one if self.kind == "str" else f"a comma-separated list, each {one}"
        what = "an integer" if self.kind == "int" else "a number"
        bounds = []
        if self.lo is not None:
            bounds.append(f"{'>' if self.lo_open else '>='} {self.lo:g}")
        if self.hi is not None:
            bounds.append(f"<= {self.hi:g}")
        one = f"{what} {' and '.join(bounds)}".strip() if bounds else what
        return one if self.kind != "floats" else f"a comma-separated list of numbers{(' ' + ' and '.join(bounds)) if bounds else ''}"

    def label(self, scene=""):
        unit = f" ({self.unit})" if self.unit else ""
        return f"{scene + ': ' if scene else ''}option {self.name}{unit}"

    def show(self, value):
        """A value as it is written on the command line."""
        if self.kind in ("floats", "strs"):
            return ",".join(f"{v:g}" if isinstance(v, float) else str(v) for v in value)
        if self.kind == "bool":
            return "true" if value else "false"
        return f"{value:g}" if isinstance(value, float) else str(value)

    # ---------------------------------------------------------------- values
    def parse(self, text, scene=""):
        """The value of a command-line string (validated); errors quote the text as given."""
        s = str(text).strip()
        if len(s) >= 2 and s[0] == s[-1] and s[0] in "\"'":  # a JSON / shell-quoted string
            s = s[1:-1]
        bad = ParameterError(f"{self.label(scene)}: expected {self.accepts()}, got {s!r}")
        try:
            value = self._convert(s)
        except (TypeError, ValueError, json.JSONDecodeError):
            raise bad from None
        try:
            return self.check(value, scene)
        except ParameterError:
            raise bad from None

    def _convert(self, s):
        if self.kind == "bool":
            if s.lower() in _TRUE + _FALSE:
                return s.lower() in _TRUE
            raise ValueError(s)
        if self.kind in ("floats", "strs"):
            items = json.loads(s) if s.startswith("[") else [t.strip() for t in s.split(",") if t.strip()]
            if not isinstance(items, list):
                raise ValueError(s)
            return [float(t) for t in items] if self.kind == "floats" else [str(t) for t in items]
        if self.kind == "float":
            return float(s)
        if self.kind == "int":
            return int(s)
        return s

    def check(self, value, scene=""):
        """``value`` (Python) checked and normalized: float, int, bool, str, tuple."""
        bad = ParameterError(f"{self.label(scene)}: expected {self.accepts()}, got {value!r}")
        if self.kind in ("floats", "strs"):
            if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
                raise bad
            items = list(value)
            if not items:
                raise ParameterError(f"{self.label(scene)}: expected {self.accepts()}, got an empty list")
            one = Option(self.name, self.kind[:-1], None, self.unit, lo=self.lo, hi=self.hi,
                         lo_open=self.lo_open, choices=self.choices)
            try:
                return tuple(one.check(v) for v in items)
            except ParameterError:
                raise bad from None
        if self.kind == "bool":
            if isinstance(value, bool):
                return value
            raise bad
        if self.kind == "str":
            if not isinstance(value, str) or (self.choices and value not in self.choices):
                raise bad
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)) and not hasattr(value, "__float__"):
            raise bad
        if self.kind == "int":
            if isinstance(value, float) and not value.is_integer() or not math.isfinite(float(value)):
                raise bad
            v = int(value)
        else:
            v = float(value)
            if not math.isfinite(v):
                raise bad
        if self.lo is not None and (v < self.lo or (self.lo_open and v == self.lo)):
            raise bad
        if self.hi is not None and v > self.hi:
            raise bad
        return v


def option_help(opt):
    """One line of ``--help`` for an option: help, unit, default and quick default."""
    unit = f" [{opt.unit}]" if opt.unit else ""
    quick = f"; --quick: {opt.show(opt.quick)}" if opt.quick is not None else ""
    only = f"; only with --solver {opt.solver}" if opt.solver else ""
    return f"{opt.help}{unit} (default {opt.show(opt.default)}{quick}{only}; {opt.accepts()})"
