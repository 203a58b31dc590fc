"""The accuracy studies' saved numbers: what a scene's default model is chosen from.

A scene never reruns its study at run time: it reads these. Each entry is one
full ``magase study accuracy STUDY`` run (the command and the date say which),
the same numbers as the tables of docs/accuracy.md. Per study: the study's
default settings, its tolerance (relative), its reference and how it was
obtained, and per variant the knob changed from the default, the value, the
key number and the cost the study charts (its ``cost``). ``error`` is given
where the key number as printed would lose it (A1); otherwise it follows from
``key`` and ``reference``. ``error_known`` is False for the variant that *is*
the reference when the reference is only the finest mesh of a sequence that
has not converged: its own error is unknown, so it can never be chosen as
"within tolerance".

The ``"SCENE:magnets"`` entries are the scenes' magnet-model tables
(docs/results.md, "Default magnet model per scene"): the scene's key number
with point dipoles against the finite magnets (``tabulated``, equal to the
exact q-B model to the stated accuracy: the reference), one knob
(``magnets``), tolerance 1 % of the key number. ``key`` and
``tolerance_why`` are given there (they have no AccuracyStudy).

Update an entry by rerunning the study and copying its results.json numbers.
"""

_MAGNETS_TOL = "1 % of the key number, about the resolution of the measured numbers (docs/results.md)"

MEASURED = {
    "lattice-compact": {
        "command": "magase study accuracy lattice-compact",
        "run": "2026-12-18 on wip-fem: 11.4 min wall, 256 s CPU under load (the reference: the FE run of "
               "magase.continuum.compare inside it)",
        "unit": "deg", "tolerance": 0.004, "cost": "wall time of the relaxation (s), loaded machine",
        "default": {"lc_mm": 0.25, "springs": "regular", "solver": "exact", "fmax_N": 1e-6, "B_mT": 80.0},
        "reference": 26.9248,
        "reference_how": "continuum: Richardson limit of FE P2 (svk) on the lc 0.75 mm mesh refined [0, 1, 2]x "
                         "(order 1.25; 26.713, 26.836, 26.887 deg), python -m magase.continuum.compare",
        "variants": [  # the study run above (wall s of the relaxation, loaded machine)
            {"knob": "lc_mm", "value": 0.75, "key": 21.0271, "cost": 1.8},
            {"knob": "lc_mm", "value": 0.5, "key": 22.4842, "cost": 1.2},
            {"knob": "lc_mm", "value": 0.35, "key": 23.0941, "cost": 3.6},
            {"knob": "lc_mm", "value": 0.25, "key": 24.4493, "cost": 7.5},
            {"knob": "lc_mm", "value": 0.18, "key": 25.1263, "cost": 28.6},
            {"knob": "lc_mm", "value": 0.13, "key": 26.3884, "cost": 34.5},
            {"knob": "springs", "value": "area", "key": 26.1252, "cost": 4.9},
            {"knob": "solver", "value": "lbfgs", "key": 0.6348, "cost": 123.9},
            {"knob": "solver", "value": "newton", "key": 24.4493, "cost": 5.6},
            {"knob": "fmax_N", "value": 0.001, "key": 24.4467, "cost": 3.6},
            {"knob": "fmax_N", "value": 0.0001, "key": 24.4493, "cost": 4.6},
            {"knob": "fmax_N", "value": 1e-05, "key": 24.4493, "cost": 4.5},
            {"knob": "fmax_N", "value": 1e-08, "key": 24.4493, "cost": 4.0},
        ],
    },
    "beam-unfold": {
        "command": "magase study accuracy beam-unfold",
        "run": "docs/accuracy.md S1 table (lead's run)",
        "unit": "mm", "tolerance": 0.013, "cost": "CPU time of the scan (s)",
        "default": {"lc_beam_mm": 0.4, "gap_step_mm": 0.5, "solver": "exact", "magnets": "point"},
        "reference": 7.647, "reference_how": "finest lc_beam_mm = 0.2 (not converging: its own error unknown)",
        "variants": [
            {"knob": "lc_beam_mm", "value": 0.8, "key": 4.053, "cost": 4.2},
            {"knob": "lc_beam_mm", "value": 0.6, "key": 5.883, "cost": 4.3},
            {"knob": "lc_beam_mm", "value": 0.4, "key": 6.358, "cost": 2.7},
            {"knob": "lc_beam_mm", "value": 0.3, "key": 8.071, "cost": 5.2},
            {"knob": "lc_beam_mm", "value": 0.25, "key": 7.666, "cost": 7.8},
            {"knob": "lc_beam_mm", "value": 0.2, "key": 7.647, "cost": 11.6, "error_known": False},
            {"knob": "gap_step_mm", "value": 1.0, "key": 6.470, "cost": 2.3},
            {"knob": "solver", "value": "newton", "key": 6.358, "cost": 2.7},
            {"knob": "magnets", "value": "tabulated", "key": 6.161, "cost": 4.3},
        ],
    },
    "cell-buckling": {
        "command": "magase study accuracy cell-buckling",
        "run": "docs/accuracy.md S3 table (lead's run)",
        "unit": "A", "tolerance": 0.04, "cost": "CPU time of the up-sweep (s)",
        "default": {"lc_mm": 0.25, "current_step_A": 0.1},
        "reference": 1.432, "reference_how": "finest lc_mm = 0.125 (not converging: its own error unknown)",
        "variants": [
            {"knob": "lc_mm", "value": 0.7, "key": 3.927, "cost": 3.5},
            {"knob": "lc_mm", "value": 0.5, "key": 2.805, "cost": 3.4},
            {"knob": "lc_mm", "value": 0.35, "key": 2.010, "cost": 4.9},
            {"knob": "lc_mm", "value": 0.25, "key": 1.594, "cost": 7.4},
            {"knob": "lc_mm", "value": 0.177, "key": 1.514, "cost": 18.7},
            {"knob": "lc_mm", "value": 0.125, "key": 1.432, "cost": 33.5, "error_known": False},
            {"knob": "current_step_A", "value": 0.2, "key": 1.603, "cost": 4.7},
            {"knob": "current_step_A", "value": 0.05, "key": 1.592, "cost": 10.3},
        ],
    },
    "magnet-pair-accuracy": {
        "command": "magase study accuracy magnet-pair-accuracy",
        "run": "docs/accuracy.md A1 table (lead's run)",
        "unit": "N", "tolerance": 0.005, "cost": "time per pair and evaluation (s)",
        "default": {"model": "tabulated"},
        "reference": -20.4398, "reference_how": "Maxwell stress of magpylib's total field (magase.magnets.reference)",
        "variants": [
            {"knob": "model", "value": "point", "key": -25.279, "error": 0.237, "cost": 2.3e-8},
            {"knob": "model", "value": "tabulated:8", "key": -20.4412, "error": 6.9e-5, "cost": 4.3e-8},
            {"knob": "model", "value": "tabulated:16", "key": -20.4399, "error": 5.8e-6, "cost": 4.3e-8},
            {"knob": "model", "value": "tabulated:24", "key": -20.4397, "error": 2.6e-6, "cost": 4.1e-8},
            {"knob": "model", "value": "tabulated", "key": -20.4398, "error": 7.7e-8, "cost": 4.0e-8},
            {"knob": "model", "value": "distributed:5/1", "key": -38.88, "error": 0.90, "cost": 3.3e-6},
            {"knob": "model", "value": "distributed:2.5/2", "key": -29.49, "error": 0.44, "cost": 5.1e-4},
            {"knob": "model", "value": "distributed:2/5", "key": -21.14, "error": 0.034, "cost": 1.4e-2},
            {"knob": "model", "value": "charges:24/3", "key": -28.62, "error": 0.40, "cost": 4.7e-4},
            {"knob": "model", "value": "charges", "key": -21.72, "error": 0.063, "cost": 5.4e-3},
            {"knob": "model", "value": "exact:48/6", "key": -20.4369, "error": 1.4e-4, "cost": 3.5e-2},
            {"knob": "model", "value": "exact", "key": -20.4398, "error": 2.5e-7, "cost": 0.15},
        ],
    },
    "distributed-dipoles": {
        "command": "magase study accuracy distributed-dipoles",
        "run": "docs/accuracy.md A2 table (100 s CPU, 246 s wall, loaded machine)",
        "unit": "N", "tolerance": 0.005, "cost": "time per pair and evaluation (s), many magnets",
        "default": {"size_mm": 1.25, "layers": 4, "family": "polar"},
        "reference": -2.32684, "reference_how": "exact q-B force (magpylib's field, 192 x 16 x 16 charge quadrature)",
        "variants": [  # errors as the table prints them (the keys were not saved)
            {"knob": "size_mm", "value": 5.0, "key": None, "error": 0.37, "cost": 1.7e-5},
            {"knob": "size_mm", "value": 2.5, "key": None, "error": 0.130, "cost": 6.4e-4},
            {"knob": "size_mm", "value": 1.7, "key": None, "error": 0.062, "cost": 2.9e-3},
            {"knob": "size_mm", "value": 1.25, "key": None, "error": 0.034, "cost": 9.2e-3},
            {"knob": "size_mm", "value": 0.85, "key": None, "error": 0.011, "cost": 4.2e-2},
            {"knob": "size_mm", "value": 0.63, "key": None, "error": 0.0024, "cost": 0.13},
            {"knob": "size_mm", "value": 0.42, "key": None, "error": 0.0043, "cost": 0.65},
            {"knob": "layers", "value": 1, "key": None, "error": 0.178, "cost": 5.7e-4},
            {"knob": "layers", "value": 2, "key": None, "error": 0.0060, "cost": 2.0e-3},
            {"knob": "layers", "value": 8, "key": None, "error": 0.040, "cost": 3.2e-2},
            {"knob": "family", "value": "gmsh-frontal", "key": None, "error": 0.029, "cost": 1.9e-2},
            {"knob": "family", "value": "gmsh-meshadapt", "key": None, "error": 0.032, "cost": 1.6e-2},
        ],
    },
    "chain-tensile": {
        "command": "magase study accuracy chain-tensile",
        "run": "docs/accuracy.md S4 table (77 s CPU, 216 s wall, loaded machine)",
        "unit": "kPa", "tolerance": 0.033, "cost": "CPU time of build, settle and pull (s)",
        "default": {"lc_mm": 0.5, "cutoff_mm": 0.0, "magnets": "point", "fmax_N": 1e-5},
        "reference": 11.26, "reference_how": "Richardson limit of lc 0.5 / 0.4 / 0.3 mm (order 2.4; fragile: "
                                             "the path is not monotone)",
        "variants": [
            {"knob": "lc_mm", "value": 0.8, "key": 13.26, "cost": 1.4},
            {"knob": "lc_mm", "value": 0.6, "key": 12.54, "cost": 2.7},
            {"knob": "lc_mm", "value": 0.5, "key": 12.58, "cost": 5.7},
            {"knob": "lc_mm", "value": 0.4, "key": 12.03, "cost": 11.8},
            {"knob": "lc_mm", "value": 0.3, "key": 11.65, "cost": 25.8},
            {"knob": "cutoff_mm", "value": 12.0, "key": 10.82, "cost": 4.6},
            {"knob": "cutoff_mm", "value": 24.0, "key": 12.50, "cost": 5.9},
            {"knob": "magnets", "value": "tabulated", "key": 11.73, "cost": 10.1},
            {"knob": "fmax_N", "value": 1e-3, "key": 14.18, "cost": 1.5},
            {"knob": "fmax_N", "value": 1e-4, "key": 12.56, "cost": 5.4},
            {"knob": "fmax_N", "value": 1e-6, "key": 12.58, "cost": 5.5},
        ],
    },
    # ------------------------------------------------ the scenes' magnet-model tables
    "beam-unfold:magnets": {
        "command": "magase run beam-unfold -o model=paper [-o magnets=tabulated]",
        "run": "docs/results.md, Magnet models in the scenes (S1); costs: the beam-unfold study's lc 0.4 rows",
        "key": "gap of the energy maximum (Fig. 3, 100 MPa)", "tolerance_why": _MAGNETS_TOL,
        "unit": "mm", "tolerance": 0.01, "cost": "CPU time of the scan at lc_beam 0.4 (s; the table's build in it)",
        "default": {"magnets": "point"},
        "reference": 7.42, "reference_how": "tabulated magnets at lc_beam 0.2, 0.25 mm steps (= exact q-B to 1e-5 in S1)",
        "variants": [
            {"knob": "magnets", "value": "point", "key": 7.61, "cost": 2.7},
            {"knob": "magnets", "value": "tabulated", "key": 7.42, "error": 1e-5, "cost": 4.3},
        ],
    },
    "beam-critical-modulus:magnets": {
        "command": "magase run beam-critical-modulus -o model=paper [-o magnets=tabulated]",
        "run": "docs/results.md, Magnet models in the scenes (S1; brackets' midpoints); costs: --quick runs "
               "2026-12-22 (wip-models), user + sys CPU of the whole run",
        "key": "critical modulus, builder mesh, faces meet", "tolerance_why": _MAGNETS_TOL,
        "unit": "MPa", "tolerance": 0.01, "cost": "CPU time of the --quick run (s; the table's build in it)",
        "default": {"magnets": "point"},
        "reference": 346.25, "reference_how": "tabulated magnets, bracket 346.0-346.5 MPa (= exact q-B to 1e-5 in S1)",
        "variants": [
            {"knob": "magnets", "value": "point", "key": 366.75, "cost": 3.7},
            {"knob": "magnets", "value": "tabulated", "key": 346.25, "error": 1e-5, "cost": 6.1},
        ],
    },
    "cell-buckling:magnets": {
        "command": "magase run cell-buckling [-o magnets=exact]",
        "run": "docs/results.md, Magnet models in the scenes (S3, builder lc 0.25); costs: the same runs' "
               "up-and-down sweeps, wall s under a load of 12-15",
        "key": "buckling current (jump, bisected), builder lc 0.25", "tolerance_why": _MAGNETS_TOL,
        "unit": "A", "tolerance": 0.01, "cost": "wall time of the sweep (s), loaded machine",
        "default": {"magnets": "point"},
        "reference": 1.541, "reference_how": "the coil's field over the magnets' volume (FiniteField, the same "
                                             "for every finite model name; energy within 7e-9, force 2e-7 of "
                                             "a 32 x 32 x 8 quadrature)",
        "variants": [
            {"knob": "magnets", "value": "point", "key": 1.584, "cost": 592.0},
            {"knob": "magnets", "value": "tabulated", "key": 1.541, "error": 2e-7, "cost": 852.0},
        ],
    },
    "chain-tensile:magnets": {
        "command": "magase run chain-tensile -o lc_mm=0.5 -o Q=1 [-o magnets=tabulated]",
        "run": "docs/results.md, Default magnet model per scene (S4, ten cells, lc 0.5 mm, Q = 1); costs: "
               "the chain-tensile study's lc 0.5 rows (3 cells)",
        "key": "plateau stress (median while cells of both phases coexist, loading), ten cells",
        "tolerance_why": _MAGNETS_TOL,
        "unit": "kPa", "tolerance": 0.01, "cost": "CPU time of build, settle and pull, 3 cells (s)",
        "default": {"magnets": "point"},
        "reference": 13.58, "reference_how": "tabulated magnets (the 3.10 x 3.18 mm cylinders: the table's own "
                                             "check against exact q-B, forces within 2.7e-5, energies 6e-7)",
        "variants": [
            {"knob": "magnets", "value": "point", "key": 14.8, "cost": 5.7},
            {"knob": "magnets", "value": "tabulated", "key": 13.58, "error": 3e-5, "cost": 10.1},
        ],
    },
}
