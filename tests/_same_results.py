"""Compare two results.json trees number for number, leaving out what is not a result (timings, folders)."""
from __future__ import annotations

import json
from pathlib import Path

TIMING_KEYS = ("wall", "_s", "jobs", "time")  # wall_time_s, relax_s, trial_s, build_s, jobs, ...


def _timing(key):
    k = str(key)
    return k == "jobs" or k.startswith("wall") or k.endswith("_s") or "time" in k


def strip(value, roots):
    """``value`` without timing keys, every output folder in ``roots`` written as '<out>'."""
    if isinstance(value, dict):
        return {k: strip(v, roots) for k, v in value.items() if not _timing(k)}
    if isinstance(value, list):
        return [strip(v, roots) for v in value]
    if isinstance(value, str):
        for r in roots:
            value = value.replace(str(r), "<out>")
    return value


def results(out):
    """Every results.json at or below ``out`` by relative path, stripped."""
    out = Path(out)
    return {str(p.relative_to(out)): strip(json.loads(p.read_text()), [out])
            for p in sorted(out.rglob("results.json"))}


def differences(a, b, path=""):
    """Where two stripped values differ (exactly: floats compared with ==), as 'path: a != b' lines."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = [f"{path}/{k}: only in one" for k in sorted(set(a) ^ set(b))]
        for k in sorted(set(a) & set(b)):
            out += differences(a[k], b[k], f"{path}/{k}")
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: {len(a)} items != {len(b)}"]
        return [d for k, (x, y) in enumerate(zip(a, b)) for d in differences(x, y, f"{path}[{k}]")]
    return [] if a == b or (a != a and b != b) else [f"{path}: {a!r} != {b!r}"]
