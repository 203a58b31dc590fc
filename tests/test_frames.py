"""The protocols' fast trajectory writer writes what ASE's extxyz writer writes, byte for byte."""
import numpy as np
from ase.io import read, write

from magase.protocols.base import viewer_frame
from magase.protocols.frames import append_frame, frame_text
from magase.structures import compact_square_lattice


def _frame():
    model = compact_square_lattice(lc=1.5)
    a = viewer_frame(model.to_atoms())
    rng = np.random.default_rng(1)
    a.positions[:, :2] += rng.normal(scale=0.3, size=(len(a), 2))
    a.new_array("forces_raw", rng.normal(size=(len(a), 3)))
    a.info.update({"increment": 3, "displacement_mm": 0.123456789012, "status": "minimum", "converged": 1})
    return a


def test_same_bytes_as_ase(tmp_path):
    a = _frame()
    ref, new = tmp_path / "ase.extxyz", tmp_path / "fast.extxyz"
    for _ in range(2):  # appended frames too
        write(ref, a, format="extxyz", append=True)
        append_frame(new, a)
    assert new.read_bytes() == ref.read_bytes()
    back = read(new, index=-1)
    assert np.allclose(back.positions, a.positions, atol=1e-8)
    assert frame_text(a).startswith(f"{len(a)}\n")


def test_falls_back_to_ase_with_a_calculator(tmp_path):
    from ase.calculators.singlepoint import SinglePointCalculator
    a = _frame()
    a.calc = SinglePointCalculator(a, energy=1.0, forces=np.zeros((len(a), 3)))
    ref, new = tmp_path / "ase.extxyz", tmp_path / "fast.extxyz"
    write(ref, a, format="extxyz", append=True)
    append_frame(new, a)
    assert new.read_bytes() == ref.read_bytes()
