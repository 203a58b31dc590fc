"""Plots a scientist would publish: labels in words, unwrapped angles, stable magnet numbers,
legends off the data, named bisection classes, extxyz frames drawn with triangles and arrows.

Synthetic output folders (no solver runs): fast and deterministic.
"""
from __future__ import annotations

import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402
from matplotlib.quiver import Quiver  # noqa: E402

from magase.analysis import rows_to_csv  # noqa: E402
from magase.protocols import FieldRamp  # noqa: E402
from magase.protocols.plots import class_names, column_label, plot_folder, unwrap_deg  # noqa: E402


def _folder(tmp_path, rows, plots, protocol="field-ramp", parameter="B_mT", csv="observables.csv", **extra):
    tmp_path.mkdir(parents=True, exist_ok=True)
    (tmp_path / csv).write_text(rows_to_csv(rows))
    res = {"protocol": protocol, "parameter": parameter, "status": "complete", "plots": plots,
           "files": {"trajectory": "trajectory.extxyz", "observables": csv}, **extra}
    (tmp_path / "results.json").write_text(json.dumps(res))
    return tmp_path


def _ramp_rows(n_mag=2, wrap=True):
    """B = 0..80 mT; magnet 0 turns from 170 deg through 180 to 214 deg (recorded wrapped), magnet 1 -x."""
    B = np.linspace(0.0, 80.0, 9)
    rows = []
    for b in B:
        turn = 170.0 + 0.55 * b
        row = {"increment": int(b // 10), "B_mT": float(b), "energy_mJ": -b / 100, "E_springs_mJ": b / 200,
               "E_field_mJ": -b / 66}
        for k in range(n_mag):
            a = turn if k == 0 else (-180.0 + 0.1 * b * (k % 3 - 1))
            row[f"magnet{k}_deg"] = float((a + 180.0) % 360.0 - 180.0) if wrap else a
        for k in range(n_mag):
            row[f"rot_Magnet#{k + 1}_deg"] = float(((turn - 170.0) * (1 if k % 2 else -1) + 180) % 360 - 180)
        row["rot_mean_abs_deg"] = float(np.mean([abs(row[f"rot_Magnet#{k + 1}_deg"]) for k in range(n_mag)]))
        row["rot_max_abs_deg"] = float(np.max([abs(row[f"rot_Magnet#{k + 1}_deg"]) for k in range(n_mag)]))
        rows.append(row)
    return rows


def _figs(folder):
    figs = plot_folder(folder, figures=True)
    assert isinstance(figs, dict) and figs
    return {p.name: f for p, f in figs.items()}


def test_label_table_maps_known_columns_and_falls_back_readably():
    assert column_label("B_mT") == "magnetic field B (mT)"
    assert column_label("strain") == "strain"
    assert column_label("stress_MPa") == "nominal stress (MPa)"
    assert column_label("energy_mJ") == "energy (mJ)"
    assert column_label("E_springs_mJ") == "elastic energy (mJ)"
    assert column_label("E_MPa") == "Young's modulus E (MPa)"
    assert "rot_" not in column_label("rot_mean_abs_deg") and column_label("rot_mean_abs_deg").endswith("(deg)")
    assert column_label("gap_mm") == "gap (mm)"
    assert column_label("tip_height_mm") == "tip height (mm)"  # fallback: x_unit -> "x (unit)"
    assert column_label("moment_Am2") == "moment (A m$^2$)"
    assert column_label("order") == "order"


def test_axes_of_the_written_plots_are_in_words(tmp_path):
    figs = _figs(_folder(tmp_path, _ramp_rows(), FieldRamp.plots))
    for name, fig in figs.items():
        ax = fig.axes[0]
        assert ax.get_xlabel() == "magnetic field B (mT)", name
        assert "_" not in ax.get_ylabel() and "(" in ax.get_ylabel(), (name, ax.get_ylabel())
        plt.close(fig)


def test_unwrap_deg_makes_a_turn_through_180_continuous():
    wrapped = (np.array([170.0, 176.0, 182.0, 190.0, 200.0]) + 180.0) % 360.0 - 180.0
    assert np.ptp(wrapped) > 300  # the raw series jumps
    un = unwrap_deg(wrapped)
    np.testing.assert_allclose(un, [170.0, 176.0, 182.0, 190.0, 200.0])
    # -180 and +180 are one direction: a -x moment starts at +180 whichever way it was recorded
    assert unwrap_deg([-180.0, -178.0])[0] == pytest.approx(180.0)
    np.testing.assert_allclose(unwrap_deg([np.nan, 179.0, -179.0]), [np.nan, 179.0, 181.0])


def test_magnet_angle_lines_are_unwrapped_and_include_zero_field(tmp_path):
    figs = _figs(_folder(tmp_path, _ramp_rows(), FieldRamp.plots))
    for name in ("magnet_angles.png", "body_rotations.png"):
        ax = figs[name].axes[0]
        lines = [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 1]
        assert lines
        for ln in lines:
            y = np.asarray(ln.get_ydata(), float)
            assert np.abs(np.diff(y)).max() < 30.0, (name, ln.get_label(), y)  # no +-360 jump
            assert np.asarray(ln.get_xdata(), float)[0] == 0.0  # the B = 0 point is drawn
        assert ax.get_xlim()[0] <= 0.0
    y0 = figs["magnet_angles.png"].axes[0].get_lines()[0].get_ydata()
    assert y0[-1] == pytest.approx(170.0 + 0.55 * 80.0)  # 214 deg, not -146
    for f in figs.values():
        plt.close(f)


def _legend_clear_of_axes(fig):
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    ax = fig.axes[0]
    leg = ax.get_legend()
    if leg is None:
        return True
    a, b = ax.get_window_extent(r), leg.get_window_extent(r)
    return not a.overlaps(b)


@pytest.mark.parametrize("n_mag", [2, 16])
def test_legends_do_not_cover_the_data(tmp_path, n_mag):
    figs = _figs(_folder(tmp_path, _ramp_rows(n_mag), FieldRamp.plots))
    for name, fig in figs.items():
        assert _legend_clear_of_axes(fig), name
        leg = fig.axes[0].get_legend()
        if name == "magnet_angles.png":
            assert leg is not None and len(leg.get_texts()) == n_mag
            if n_mag > 12:
                assert leg._ncols > 1  # compact: several columns
        plt.close(fig)


def _two_magnet_frame(block_model):
    """A protocol-style extxyz frame of the two-block model (arrays body, dipole, part, boundary)."""
    a = block_model.to_atoms()
    a.set_constraint()
    return a


def test_magnets_numbered_by_body_in_legend_and_picture(tmp_path, block_model):
    from ase.io import write

    from magase.plot import body_colours, magnet_numbers, plot_model

    a = _two_magnet_frame(block_model)
    dip = np.array(a.arrays["dipole"])
    body = np.array(a.arrays["body"])
    mags = np.flatnonzero(np.abs(dip).sum(1) > 0)
    nums = magnet_numbers(body, dip)
    assert sorted(nums) == [1, 2] and list(nums) == [int(body[i]) + 1 for i in mags]
    write(tmp_path / "trajectory.extxyz", a, format="extxyz")
    figs = _figs(_folder(tmp_path, _ramp_rows(2), FieldRamp.plots))
    ax = figs["magnet_angles.png"].axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == [str(n) for n in nums]
    cols = body_colours(2)
    for ln, n in zip(ax.get_lines(), nums):
        assert matplotlib.colors.same_color(ln.get_color(), cols[n - 1])
    for f in figs.values():
        plt.close(f)
    fig = plot_model(a, model=block_model)
    texts = sorted(t.get_text() for t in fig.axes[0].texts)
    assert texts == ["1", "2"]
    plt.close(fig)


def test_bisect_classes_are_named(tmp_path):
    rows = [{"trial": 0, "gap_mm": 2.0, "class": 0, "state": "folded", "converged": True},
            {"trial": 1, "gap_mm": 18.0, "class": 1, "state": "straight", "converged": True},
            {"trial": 2, "gap_mm": 10.0, "class": 1, "state": "straight", "converged": False},
            {"trial": 3, "gap_mm": 6.0, "class": 0, "state": "folded", "converged": True}]
    spec = [{"x": "gap_mm", "y": ["class"], "file": "bisect.png", "ylabel": "class", "csv": "bisect.csv",
             "style": "o"}]
    folder = _folder(tmp_path, rows, spec, protocol="bisect", parameter="gap_mm", csv="bisect.csv",
                     critical=[6.0, 10.0], evaluation={"function": "f.<locals>.straightens"})
    fig = _figs(folder)["bisect.png"]
    ax = fig.axes[0]
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "folded" in legend and "straight" in legend
    assert not {"0", "1", "True", "False"} & set(legend)
    assert ax.get_xlabel() == "gap (mm)" and ax.get_ylabel() != "class"
    assert _legend_clear_of_axes(fig)
    plt.close(fig)
    # without a text column: the evaluating function's name
    cols = {"class": np.array([0.0, 1.0]), "converged": np.array(["True", "False"], dtype=object)}
    assert class_names(cols, {"evaluation": {"function": "critical_modulus.<locals>.opens"}}) == \
        {1: "opens", 0: "does not open"}


def test_plot_model_from_extxyz_draws_triangles_and_every_magnet(tmp_path, block_model):
    from ase.io import read, write

    from magase.plot import main, plot_model, read_frame, triangulate

    a = _two_magnet_frame(block_model)
    path = tmp_path / "frames.extxyz"
    write(path, a, format="extxyz")
    n_mag = len(block_model.magnets)
    elastic_tri = block_model.triangles[(block_model.body[block_model.triangles] < 0).any(1)]
    for frame in (read_frame(path), read(path, format="extxyz")):  # ASE's reader files dipole under calc
        fig = plot_model(frame)
        ax = fig.axes[0]
        polys = [c for c in ax.collections if isinstance(c, PolyCollection)]
        assert polys, "no triangles drawn"
        n_tri = sum(len(c.get_paths()) for c in polys)
        assert 0.9 * len(elastic_tri) <= n_tri <= 1.15 * len(elastic_tri)
        quivers = [c for c in ax.collections if isinstance(c, Quiver)]
        assert sum(q.N for q in quivers) == n_mag
        plt.close(fig)
    # the rebuilt triangles are the mesh's (a trimmed Delaunay of the nodes), save small fillets in
    # the re-entrant corners where the strip meets a block (no boundary edges in the frame to tell)
    got = set(map(tuple, np.sort(triangulate(a.positions, a.arrays["body"]), 1)))
    want = set(map(tuple, np.sort(elastic_tri, 1)))
    assert len(got & want) >= 0.95 * len(want) and len(got - want) <= 0.1 * len(want)
    # the command line, and a model.npz beside the frame giving the exact triangles
    png = tmp_path / "frame.png"
    assert main([str(path), str(png)]) == 0 and png.stat().st_size > 5000
    block_model.save(tmp_path / "model.npz")
    fig = plot_model(read_frame(path), model=block_model)
    assert sum(len(c.get_paths()) for c in fig.axes[0].collections if isinstance(c, PolyCollection)) == \
        len(elastic_tri)
    plt.close(fig)
    assert main([str(path), str(png)]) == 0
