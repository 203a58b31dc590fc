"""S2 published magnet patterns: the builders' table against the authors' data files; chiral lattices deform."""
from __future__ import annotations

import numpy as np
import pytest

from magase.errors import GeometryError, MagaseError
from magase.structures import compact_square_lattice, square_lattice, triangular_lattice
from magase.structures.lattices import PUBLISHED_PATTERNS

BUILDERS = {"square-achiral": lambda **k: square_lattice(**k),
            "square-chiral": lambda **k: square_lattice(chiral=True, **k),
            "triangular-achiral": lambda **k: triangular_lattice(**k),
            "triangular-chiral": lambda **k: triangular_lattice(chiral=True, **k),
            "square-achiral-compact-3x3": lambda **k: compact_square_lattice(**k)}


def _sites(model):
    d = np.asarray(model.dipole)
    s = np.flatnonzero(np.abs(d).sum(1))
    return np.asarray(model.positions)[s, :2], d[s, :2]


@pytest.mark.parametrize("name", list(BUILDERS))
def test_published_pattern_table_matches_the_authors_data_file(name):
    from conftest import shared_file
    from magase.io import read_lammps_data
    lam = read_lammps_data(shared_file("lammps-data", f"{name}.lam"))
    p, mu = _sites(lam)
    assert np.allclose(mu[:, 1], 0.0) and np.allclose(np.abs(mu[:, 0]), np.abs(mu[:, 0]).max())  # all +x or -x
    model = BUILDERS[name](lc=2.0)
    c = np.array(model.info["magnet_centres_mm"])  # the order of Magnet#1, #2, ...
    c, p = c - c.mean(0), p - p.mean(0)
    d = np.hypot(*(c[:, None, :] - p[None]).transpose(2, 0, 1))
    match = d.argmin(1)
    assert len(set(match)) == len(c) == len(p) and d.min(1).max() < 0.5  # mm: one authors' magnet per case
    theirs = "".join("+" if m > 0 else "-" for m in mu[match, 0])
    assert PUBLISHED_PATTERNS[name] == theirs
    _, ours = _sites(model)
    assert "".join("+" if m > 0 else "-" for m in ours[:, 0]) == theirs and model.info["pattern"] == "published"


def test_published_pattern_refused_where_there_is_none():
    with pytest.raises(MagaseError, match="no published pattern"):
        square_lattice(cells=(1, 2), pattern="published", lc=2.0)
    assert square_lattice(cells=(1, 2), lc=2.0).info["pattern"] == "checkerboard"  # stated default elsewhere


def test_chiral_lattice_deforms_under_80_mT_with_the_published_pattern(tmp_path):
    from magase.scenes.lattice import LATTICES, _ramp, neighbour_rotation
    from magase import analysis
    model = square_lattice(chiral=True, lc=1.5)
    a, _, res = _ramp(model, [0.0, 40.0, 80.0], LATTICES["square-chiral"][1], tmp_path / "r", "exact", "numba", None)
    assert not res.failures
    mean, mx, pairs = neighbour_rotation(a, analysis.body_rotations(a))
    assert pairs == 24 and mean > 10.0  # deg: corners and mid-beam magnets turn opposite ways
    uniform = square_lattice(chiral=True, pattern="uniform", lc=1.5)
    b, _, _ = _ramp(uniform, [0.0, 40.0, 80.0], 100.0, tmp_path / "u", "exact", "numba", None)
    assert neighbour_rotation(b, analysis.body_rotations(b))[0] < 0.1 * mean  # the old pattern only turns
