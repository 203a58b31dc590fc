"""Bad files and bad builder parameters: one-line errors naming the file, line, parameter and unit."""
from __future__ import annotations

import math

import pytest

from magase import Mesh, units
from magase.errors import GeometryError, MeshError, ParameterError
from magase.io import LammpsDataError, read_lammps_data, read_rigid_ids, write_lammps_data
from magase.structures import beam_with_magnets
from test_lammps_io import small_model


def one_line(exc_info):
    msg = str(exc_info.value)
    assert "\n" not in msg, msg
    return msg


@pytest.fixture
def data_file(tmp_path):
    return write_lammps_data(small_model(), tmp_path / "m.lam", rigid_ids=True)


def atoms_line(path, k):
    """(1-based line number, text) of the k-th line of the Atoms section."""
    lines = path.read_text().splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith("Atoms"))
    rows = [i for i in range(start + 1, len(lines)) if lines[i].strip()]
    return rows[k] + 1, lines


def test_missing_data_file_is_named(tmp_path):
    with pytest.raises(LammpsDataError) as e:
        read_lammps_data(tmp_path / "absent.lam")
    assert "absent.lam" in one_line(e) and "no such" in str(e.value)


@pytest.mark.parametrize("content", [b"LAMMPS\n\x89PNG\x00\x00\x01", b"\xff\xfe\x00garbage\x93\n"])
def test_binary_data_file_is_named(tmp_path, content):
    p = tmp_path / "image.lam"
    p.write_bytes(content)
    with pytest.raises(LammpsDataError) as e:
        read_lammps_data(p)
    msg = one_line(e)
    assert "image.lam" in msg and "not a text file" in msg and "line " in msg


def test_short_atoms_line_names_its_line(data_file):
    no, lines = atoms_line(data_file, 3)
    lines[no - 1] = " ".join(lines[no - 1].split()[:7])  # 7 of 12 columns
    data_file.write_text("\n".join(lines) + "\n")
    with pytest.raises(LammpsDataError) as e:
        read_lammps_data(data_file)
    msg = one_line(e)
    assert f"m.lam: line {no}:" in msg and "7 columns, expected 12" in msg and "inhomogeneous" not in msg


def test_non_numeric_atoms_value_names_its_line(data_file):
    no, lines = atoms_line(data_file, 5)
    tok = lines[no - 1].split()
    tok[3] = "1.0.0"
    lines[no - 1] = " ".join(tok)
    data_file.write_text("\n".join(lines) + "\n")
    with pytest.raises(LammpsDataError) as e:
        read_lammps_data(data_file)
    assert f"line {no}:" in one_line(e) and "'1.0.0'" in str(e.value)


def test_bad_header_line_names_its_line(data_file):
    lines = data_file.read_text().splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.endswith(" atoms"))
    lines[i] = "many atoms"
    data_file.write_text("\n".join(lines) + "\n")
    with pytest.raises(LammpsDataError) as e:
        read_lammps_data(data_file)
    assert f"line {i + 1}:" in one_line(e)


def test_bad_rigid_id_line_names_its_line(tmp_path):
    p = tmp_path / "r.txt"
    p.write_text("3\n1 0\n2 x\n3 1\n")
    with pytest.raises(LammpsDataError) as e:
        read_rigid_ids(p)
    assert "r.txt: line 3:" in one_line(e)
    with pytest.raises(LammpsDataError) as e:
        read_rigid_ids(tmp_path / "none.txt")
    assert "none.txt" in one_line(e)


@pytest.mark.parametrize("content", ["", "$MeshFormat\n4.1 0 8\n$EndMeshFormat\n"])
def test_empty_mesh_is_quiet_and_named(tmp_path, capfd, content):
    p = tmp_path / "empty.msh"
    p.write_text(content)
    with pytest.raises(MeshError) as e:
        Mesh.from_file(p)
    msg = one_line(e)
    assert "empty.msh" in msg and "SystemExit" not in msg
    out, err = capfd.readouterr()
    assert out == "" and err == ""  # meshio's console complaint is not printed


def test_length_unit_lists_only_lengths(tmp_path):
    p = tmp_path / "m.msh"
    p.write_text("")
    with pytest.raises(ParameterError) as e:
        Mesh.from_file(p, length_unit="inch")
    msg = one_line(e)
    assert "length_unit" in msg and "'inch'" in msg and "m.msh" in msg
    listed = msg.split("expected one of", 1)[1]
    assert "mm" in listed and "cm" in listed
    for other in ("mT", " N", "MPa", "erg"):
        assert other not in listed
    with pytest.raises(ParameterError, match="unknown field unit 'mm'; expected one of mT, T, G"):
        units.factor("mm", "field")
    assert units.factor("cm", "length") == 10.0


@pytest.mark.parametrize("E", [-1.0, 0.0, math.nan, "stiff"])
def test_bad_modulus_is_a_parameter_error_with_unit(E):
    with pytest.raises(ParameterError) as e:
        beam_with_magnets(E=E)
    assert type(e.value) is ParameterError  # not a GeometryError: E is not geometry
    assert one_line(e).startswith("E (MPa): expected a finite number > 0")


def test_bad_geometry_still_names_mm():
    with pytest.raises(GeometryError, match=r"case \(mm\)"):
        beam_with_magnets(case=-15.0)


def test_nan_direction_angle_is_named():
    with pytest.raises(GeometryError) as e:
        beam_with_magnets(directions=(math.nan, 0.0))
    assert one_line(e).startswith("directions[0]:") and "finite angle" in str(e.value)
