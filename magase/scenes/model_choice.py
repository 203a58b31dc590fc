"""A scene's default model, chosen from its accuracy study (issue 17, item 3): model no more than it needs.

Each scene with a study declares here which of its options the study's knobs
are (:class:`ModelChoice`), and the paper's own model. The chosen variant is the
cheapest one whose measured error in the study's key number is within the
study's tolerance, read from the study's saved numbers
(:mod:`magase.study.measured`; the run never reruns the study). Where no
variant with a known error is within the tolerance, the study's default stays
and the record says so, with its error (a lower bound where the reference is
only the finest mesh).

``-o model=paper`` gives the paper's model instead (its mesh, spring rule,
point dipoles, rims): those options take the paper's values unless given
explicitly. ``--quick`` keeps its coarser quick values with either model.
``results.json`` records under ``model_choice`` the variant, its measured
error, the tolerance, and whether this run is that variant.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from ..errors import ParameterError
from .options import Option

MODELS = ("chosen", "paper")


@dataclass(frozen=True)
class ModelChoice:
    """study: its name in :mod:`magase.study.measured`; options: study knob -> scene option (or a
    function knob value -> {scene option: value}); paper: scene option -> the paper's value."""
    study: str
    options: dict
    paper: dict
    notes: str = ""
    extra: dict = field(default_factory=dict)  # scene option -> value the chosen model also sets

    def scene_values(self, settings):
        """The scene options of a study variant's settings."""
        out = {}
        for knob, opt in self.options.items():
            if knob in settings:
                out.update(opt(settings[knob]) if callable(opt) else {opt: settings[knob]})
        return {**out, **self.extra}


def _table_nodes(model):
    name, _, res = str(model).partition(":")
    return {"table_nodes": int(res) if res else 40} if name == "tabulated" else {}


CHOICES = {
    "lattice-actuation": ModelChoice(
        "lattice-compact", {"lc_mm": "compact_mesh_mm", "springs": "compact_springs"},
        {"compact_mesh_mm": 0.25, "compact_springs": "regular", "mesh_mm": 0.25},
        "the compact lattice's rotation; the four other lattices have no study (mesh_mm stays)"),
    "beam-unfold": ModelChoice(
        "beam-unfold", {"lc_beam_mm": "lc_beam_mm", "gap_step_mm": "gap_step_mm", "magnets": "magnets"},
        {"lc_beam_mm": 0.2, "gap_step_mm": 0.25, "magnets": "point"}),
    "cell-buckling": ModelChoice(
        "cell-buckling", {"lc_mm": "lc_mm", "current_step_A": "current_step_A"},
        {"lc_mm": 0.25, "hole_rims": "published", "magnets": "point", "stack": 1, "magnet_dipoles": False},
        "the paper's rim rule (inner holes' rims at full stiffness) is not a knob of the study"),
    "magnet-pair-accuracy": ModelChoice(
        "magnet-pair-accuracy", {"model": _table_nodes}, {"models": ("point",)},
        "the scene compares every model; the choice sets the tabulated model's resolution"),
}


def _rows(study):
    from ..study.measured import MEASURED
    m = MEASURED[study]
    ref = m["reference"]
    rows = []
    for v in m["variants"]:
        err = v.get("error")
        if err is None:
            err = abs(v["key"] - ref) / abs(ref) if ref else abs(v["key"])
        rows.append({**v, "error": abs(err), "settings": {**m["default"], v["knob"]: v["value"]},
                     "error_known": v.get("error_known", True)})
    return m, rows


def choose(study):
    """The chosen variant of a study from its saved numbers: a dict with its settings, measured error,
    cost, whether it is within the tolerance, and why it was chosen."""
    m, rows = _rows(study)
    tol = m["tolerance"]
    ok = [r for r in rows if r["error_known"] and r["error"] <= tol]
    if ok:
        r = min(ok, key=lambda r: r["cost"])
        why = (f"the cheapest variant within the tolerance {tol:g} ({r['knob']} = {r['value']}, "
               f"error {r['error']:.3g}, cost {r['cost']:.3g})")
        within = True
    else:
        r = next((r for r in rows if r["settings"] == m["default"]), None)
        why = (f"no measured variant with a known error is within the tolerance {tol:g}: the study's "
               "default stays" + ("" if r is None else f" (error {r['error']:.3g}"
                                  f"{', a lower bound: the reference is the finest mesh' if 'finest' in m['reference_how'] else ''})"))
        within = False
    return {"settings": dict(r["settings"]) if r else dict(m["default"]), "error": r["error"] if r else None,
            "cost": r["cost"] if r else None, "within_tolerance": within, "why": why}


def default_value(scene, option, fallback):
    """The chosen model's default of a scene option (``fallback`` where the choice does not set it)."""
    c = CHOICES[scene]
    return c.scene_values(choose(c.study)["settings"]).get(option, fallback)


def model_option():
    return Option("model", "str", "chosen", "", "'chosen': the cheapest variant within the scene's stated "
                  "tolerance in its accuracy study (magase.scenes.model_choice); 'paper': the paper's own "
                  "model (mesh, spring rule, point dipoles); options given explicitly win over either",
                  choices=MODELS)


def resolve(scene, vals, explicit, quick, params):
    """vals with the paper's model's values under model=paper (except options given explicitly, and
    under --quick those with a quick value)."""
    if vals.get("model", "chosen") != "paper":
        return vals
    out = dict(vals)
    for name, v in CHOICES[scene].paper.items():
        o = next((o for o in params if o.name == name), None)
        if o is None:
            raise ParameterError(f"{scene}: the paper model names option {name!r}, which the scene lacks")
        if name not in explicit and not (quick and o.quick is not None):
            out[name] = o.check(v, scene)
    return out


def record(scene, vals):
    """The ``model_choice`` record of results.json: which model, the chosen variant and its measured
    error, the tolerance, and whether this run's options are that variant."""
    from ..study.definitions import STUDIES
    from ..study.measured import MEASURED
    c = CHOICES[scene]
    m, rows = _rows(c.study)
    ch = choose(c.study)
    chosen = c.scene_values(ch["settings"])
    target = chosen if vals.get("model", "chosen") == "chosen" else {k: v for k, v in c.paper.items()}
    run = {k: vals[k] for k in target if k in vals}
    same = all(_same(run.get(k), v) for k, v in target.items())
    this = None  # this run's own measured error, where the study measured exactly these options
    for r in rows:
        sv = c.scene_values(r["settings"])
        if sv and all(_same(vals.get(k), v) for k, v in sv.items()):
            this = r
    st = STUDIES.get(c.study)
    return {"model": vals.get("model", "chosen"), "study": c.study, "key": st.key if st else None,
            "unit": m["unit"], "tolerance": m["tolerance"], "tolerance_why": st.tolerance_why if st else None,
            "chosen_variant": chosen, "chosen_error": ch["error"], "chosen_within_tolerance": ch["within_tolerance"],
            "why": ch["why"], "paper_model": _plain(c.paper), "this_run": _plain(run), "this_run_is_the_model": same,
            "this_run_measured_error": None if this is None else this["error"],
            "this_run_error_known": None if this is None else this["error_known"],
            "reference": m["reference"], "reference_how": m["reference_how"],
            "source": f"magase.study.measured['{c.study}'] ({m['command']}; {m['run']})",
            **({"notes": c.notes} if c.notes else {})}


def _same(a, b):
    if isinstance(a, (tuple, list)) or isinstance(b, (tuple, list)):
        return a is not None and b is not None and tuple(a) == tuple(b)
    if isinstance(a, float) or isinstance(b, float):
        try:
            return abs(float(a) - float(b)) <= 1e-12 * max(1.0, abs(float(b)))
        except (TypeError, ValueError):
            return False
    return a == b


def _plain(d):
    """Tuples as lists: the record reads back from results.json as it was returned."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}
