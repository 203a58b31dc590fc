"""A scene's default model, chosen from its accuracy study (issue 17, item 3): model no more than it needs.

Each scene with a study declares here which of its options the study's knobs
are (:class:`ModelChoice`), and the paper's own model. The chosen variant is the
cheapest one whose measured error in the study's key number is within the
study's tolerance, read from the study's saved numbers
(:mod:`magase.study.measured`; the run never reruns the study). Where no
variant with a known error is within the tolerance, the study's default stays
and the record says so, with its error (a lower bound where the reference is
only the finest mesh).

Where magnets come close (S1, S3, S4), the magnet model is chosen the same
way from the scene's magnet-model table (``ModelChoice.magnets``: the
``"SCENE:magnets"`` entries of :mod:`magase.study.measured`, point dipoles
against the exact model on the scene's key number, docs/results.md "Default
magnet model per scene"): the cheapest model within its 1 % tolerance. The
finite models are numba terms: with ``--backend lammps`` the chosen model
stays and its term runs in numba beside LAMMPS (as walls and indenters do),
with a one-line notice on stderr and ``model_choice.backend_note`` in
results.json; ``-o model=paper`` (or ``-o magnets=point``) puts the paper's
point dipoles in LAMMPS.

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
    """study: its name in :mod:`magase.study.measured` (None: the scene has only a magnet-model table);
    options: study knob -> scene option (or a function knob value -> {scene option: value}; a knob not
    named here is never chosen: the scene cannot apply it); paper: scene option -> the paper's value;
    magnets: the name of the scene's magnet-model table in measured (its knob: the scene's ``magnets``)."""
    study: str | None
    options: dict
    paper: dict
    notes: str = ""
    extra: dict = field(default_factory=dict)  # scene option -> value the chosen model also sets
    magnets: str | None = None
    covers: Callable | None = None  # (run's options, study settings) -> does the run include the variant

    def scene_values(self, settings):
        """The scene options of a study variant's settings."""
        out = {}
        for knob, opt in self.options.items():
            if knob in settings:
                out.update(opt(settings[knob]) if callable(opt) else {opt: settings[knob]})
        return {**out, **self.extra}

    def knobs(self):
        """The study's knobs the scene takes (None: all; a scene that only records its study's choice)."""
        return set(self.options) or None

    def chosen(self):
        """The scene options of the chosen model: the study's choice, then the magnet model's."""
        out = self.scene_values(choose(self.study, self.knobs())["settings"]) if self.study else {}
        if self.magnets:
            out["magnets"] = choose(self.magnets)["settings"]["magnets"]
        return out


def _table_nodes(model):
    name, _, res = str(model).partition(":")
    return {"table_nodes": int(res) if res else 40} if name == "tabulated" else {}


CHOICES = {
    "lattice-actuation": ModelChoice(
        "lattice-compact", {"lc_mm": "compact_mesh_mm", "springs": "compact_springs"},
        {"compact_mesh_mm": 0.25, "compact_springs": "regular", "mesh_mm": 0.25},
        "the compact lattice's rotation; the four other lattices have no study (mesh_mm stays)"),
    "beam-unfold": ModelChoice(
        "beam-unfold", {"lc_beam_mm": "lc_beam_mm", "gap_step_mm": "gap_step_mm"},
        {"lc_beam_mm": 0.2, "gap_step_mm": 0.25, "magnets": "point"},
        "the magnet model from the scene's magnet-model table (its study's tabulated row is at lc 0.4 "
        "against a point-dipole reference)", magnets="beam-unfold:magnets"),
    "beam-critical-modulus": ModelChoice(
        None, {}, {"magnets": "point"}, "no accuracy study of the mesh: the magnet model alone is chosen",
        magnets="beam-critical-modulus:magnets"),
    "cell-buckling": ModelChoice(
        "cell-buckling", {"lc_mm": "lc_mm", "current_step_A": "current_step_A"},
        {"lc_mm": 0.25, "hole_rims": "published", "magnets": "point", "stack": 1, "magnet_dipoles": False},
        "the paper's rim rule (inner holes' rims at full stiffness) is not a knob of the study; a finite "
        "model's coil field is the same term for every finite name (tabulated: its table only with "
        "magnet_dipoles)", magnets="cell-buckling:magnets"),
    "chain-tensile": ModelChoice(
        "chain-tensile", {"cutoff_mm": "cutoff_mm"},
        {"lc_mm": 0.2, "cutoff_mm": 24.0, "magnets": "point", "area_guard": "no"},
        "the study's meshes (3 cells, 0.8-0.3 mm, none within tolerance) are coarser than the scene's "
        "published 0.2 mm, which stays; the study's fmax is the scene's (1e-5 N)", magnets="chain-tensile:magnets"),
    "distributed-dipoles": ModelChoice(
        "distributed-dipoles", {}, {"layers": (1,), "families": ("gmsh-frontal",)},
        "the scene sweeps element sizes, layers and families; the choice is recorded (the distributed "
        "model's cheapest discretization within 0.5 % of exact), the sweep's defaults include it",
        covers=lambda v, s: (any(_same(x, s["size_mm"]) for x in v["sizes_mm"])
                             and any(_same(x, s["layers"]) for x in v["layers"]) and s["family"] in v["families"])),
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


def choose(study, knobs=None):
    """The chosen variant of a study from its saved numbers: a dict with its settings, measured error,
    cost, whether it is within the tolerance, and why it was chosen. knobs: the knobs that may be
    chosen (None: all)."""
    m, rows = _rows(study)
    tol = m["tolerance"]
    ok = [r for r in rows if r["error_known"] and r["error"] <= tol and (knobs is None or r["knob"] in knobs)]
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
    return CHOICES[scene].chosen().get(option, fallback)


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


def record(scene, vals, backend="numba"):
    """The ``model_choice`` record of results.json: which model, the chosen variant and its measured
    error, the tolerance, and whether this run's options are that variant. Where the scene has both a
    study and a magnet-model table, the study's numbers are at the top level and the table's under
    ``magnet_model``; a scene with only the table has the table's at the top level."""
    c = CHOICES[scene]
    chosen = c.chosen()
    target = chosen if vals.get("model", "chosen") == "chosen" else dict(c.paper)
    run = {k: vals[k] for k in target if k in vals}
    out = {"model": vals.get("model", "chosen"), "chosen_variant": _plain(chosen), "paper_model": _plain(c.paper),
           "this_run": _plain(run), "this_run_is_the_model": all(_same(run.get(k), v) for k, v in target.items())}
    if c.study:
        out.update(_study_record(c.study, vals, c.scene_values, c.knobs()))
        if c.covers is not None:
            out["this_run_includes_the_chosen_variant"] = bool(c.covers(vals, choose(c.study)["settings"]))
        if c.magnets:
            out["magnet_model"] = _study_record(c.magnets, vals, _magnets_of, None)
    else:
        out.update(_study_record(c.magnets, vals, _magnets_of, None))
    note = backend_note(scene, vals, backend)
    if note:
        out["backend_note"] = note
    return {**out, **({"notes": c.notes} if c.notes else {})}


def _magnets_of(settings):
    return {"magnets": settings["magnets"]}


def _study_record(study, vals, to_scene, knobs):
    """One study's (or magnet-model table's) part of the record: its choice and this run's own
    measured error, where the study measured exactly this run's options."""
    from ..study.definitions import STUDIES
    m, rows = _rows(study)
    ch = choose(study, knobs)
    this = None
    for r in rows:
        if knobs is not None and r["knob"] not in knobs:
            continue  # a knob the scene does not take from this study
        sv = to_scene(r["settings"])
        if sv and all(_same(vals.get(k), v) for k, v in sv.items()):
            this = r
    st = STUDIES.get(study)
    return {"study": study, "key": st.key if st else m.get("key"), "unit": m["unit"], "tolerance": m["tolerance"],
            "tolerance_why": st.tolerance_why if st else m.get("tolerance_why"),
            "chosen_settings": _plain(to_scene(ch["settings"]) or ch["settings"]), "chosen_error": ch["error"],
            "chosen_within_tolerance": ch["within_tolerance"], "why": ch["why"],
            "this_run_measured_error": None if this is None else this["error"],
            "this_run_error_known": None if this is None else this["error_known"],
            "reference": m["reference"], "reference_how": m["reference_how"],
            "source": f"magase.study.measured['{study}'] ({m['command']}; {m['run']})"}


def backend_note(scene, vals, backend):
    """The one-line notice of a run whose finite magnet model has no LAMMPS term (None otherwise)."""
    mag = vals.get("magnets", "point")
    if backend != "lammps" or mag == "point":
        return None
    return (f"{scene}: magnets={mag} has no LAMMPS term: it runs in numba beside LAMMPS (springs, contact "
            "and point terms in LAMMPS); -o model=paper or -o magnets=point for the paper's point dipoles "
            "in LAMMPS")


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
