"""Issue 14 leftovers: error messages that blame the right parameter, plot labels, scene rows.

Each test here failed on the code before its fix.
"""
from __future__ import annotations

import numpy as np
import pytest

from magase.calculators import ExternalField, MagnetoMechanical, UniformField
from magase.errors import ParameterError

from protocol_models import pinwheel_model


# ------------------------------------------------------------------ NaN field angle blames the angle
@pytest.mark.parametrize("angle", [float("nan"), float("inf")])
def test_polar_with_a_non_finite_angle_names_the_angle(angle):
    with pytest.raises(ParameterError, match=r"angle_deg \(deg\).*expected a finite angle") as e:
        UniformField.polar(20.0, angle)
    assert "B (mT)" not in str(e.value)


def test_polar_with_a_non_finite_magnitude_names_the_magnitude():
    with pytest.raises(ParameterError, match=r"magnitude_mT \(mT\).*expected a finite"):
        UniformField.polar(float("nan"), 90.0)


def _field_atoms():
    model = pinwheel_model()
    atoms = model.to_atoms()
    atoms.calc = MagnetoMechanical(model, terms=("springs",), field=ExternalField(UniformField((0.0, 0.0, 0.0))))
    return atoms


@pytest.mark.parametrize("kw, match", [
    ({"B_mT": [10.0, 20.0], "angle_deg": [90.0, float("nan")]}, r"angle_deg \(deg\).*1.*nan.*expected a finite angle"),
    ({"B_mT": 20.0, "angle_deg": float("inf")}, r"angle_deg \(deg\).*inf.*expected a finite angle"),
    ({"B_mT": [10.0, float("nan")], "angle_deg": 90.0}, r"B_mT \(mT\).*1.*nan.*expected a finite"),
])
def test_field_ramp_checks_its_values_up_front(kw, match):
    from magase.protocols import FieldRamp
    with pytest.raises(ParameterError, match=match):
        FieldRamp(_field_atoms(), **kw)


# ------------------------------------------------------------------ lattice ramps start at B = 0
def test_lattice_actuation_ramps_record_the_unloaded_row(tmp_path):
    from magase.scenes import SCENES
    res = SCENES["lattice-actuation"].run(tmp_path, quick=True, lattices=("square-chiral",), compact_fields=(0, 20))
    B = res["lattices"]["square-chiral"]["B_mT"]
    np.testing.assert_allclose(B, [0.0, 40.0, 80.0], atol=1e-9)  # quick: 2 increments to 80 mT, and B = 0
    assert [r["B_mT"] for r in res["compact"]["rotations"]] == [0.0, 20.0]


# ------------------------------------------------------------------ indentation plots say "indenter height"
def test_indentation_plots_against_the_indenter_height(tmp_path):
    from magase.calculators import CylindricalIndenter
    from magase.protocols import Indentation
    from magase.protocols.plots import column_label
    from protocol_models import clamped_strip

    for spec in Indentation.plots:
        assert column_label(spec["x"]) == "indenter height (mm)"
    model, atoms, left, right = clamped_strip()
    ind = CylindricalIndenter(center=(6.0, -2.5), radius=2.0, stiffness=50.0, name="indenter")
    atoms.calc = MagnetoMechanical(model, terms=("springs", ind))
    res = Indentation(atoms, "indenter", heights=[0.5, 1.0], fmax=1e-9, steps=500).run(tmp_path)
    assert [r["height_mm"] for r in res.rows] == [0.5, 1.0, "release"]
    assert (tmp_path / "force_height.png").exists() and not (tmp_path / "force_displacement.png").exists()


# ------------------------------------------------------------------ README's first snippet runs as written
def test_readme_first_snippet_runs_and_prints_what_its_comment_says(tmp_path, monkeypatch, capsys):
    from pathlib import Path
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    code = text.split("```python\n", 1)[1].split("```", 1)[0]
    assert len(code.strip().splitlines()) <= 15
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "README.md", "exec"), {})
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("10 MPa: minimum, {'springs': 1.95, 'dipoles': -9.67") and "3.7 mm apart" in out[0]
    assert out[1].startswith("100 MPa: minimum, {'springs': 0.0, 'dipoles': -0.33") and "57.4 mm apart" in out[1]


# ------------------------------------------------------------------ the published compact input is found, not hard-coded
def test_published_compact_input_follows_magase_reference(tmp_path, monkeypatch):
    from conftest import shared_file
    from magase.scenes import lattice
    shared_file("lammps-data", "square-achiral-compact-3x3.lam")  # skips without ../shared beside the clone
    monkeypatch.delenv("MAGASE_REFERENCE", raising=False)
    beside = lattice.published_input()
    monkeypatch.setenv("MAGASE_REFERENCE", str(beside.parents[1]))
    assert lattice.published_input() == beside
    monkeypatch.setenv("MAGASE_REFERENCE", str(tmp_path))
    with pytest.raises(ParameterError, match=r"MAGASE_REFERENCE=.*compact_source='builder'"):
        lattice.published_input()


def test_plain_ase_read_keeps_the_moments_as_arrays(tmp_path):
    """Frames written by protocols carry the moments under a name ASE keeps as an array (``moment``),
    and their directions as ``initial_magmoms`` (arrows in ase gui); ``ase.io.read`` needs no helper."""
    import numpy as np
    from ase.io import read
    from magase.protocols import FieldRamp
    from protocol_models import MOMENT, pinwheel_atoms
    _, atoms = pinwheel_atoms()
    FieldRamp(atoms, B_mT=[0.0, 40.0], angle_deg=90.0, solver="exact", fmax=1e-9).run(tmp_path)
    frames = read(tmp_path / "trajectory.extxyz", index=":")
    last = frames[-1]
    mu = last.arrays["moment"]
    assert mu.shape == (len(atoms), 3) and np.linalg.norm(mu[4]) == pytest.approx(MOMENT)
    assert "moment" not in getattr(last.calc, "results", {})
    assert np.allclose(mu[4, :2] / MOMENT, atoms.arrays["dipole"][4, :2] / MOMENT, atol=1e-9)  # turned by the field
    arrows = last.get_initial_magnetic_moments()
    assert np.linalg.norm(arrows[4]) == pytest.approx(2.0) and np.allclose(arrows[:4], 0.0)
