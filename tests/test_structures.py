"""The structure builders against the published meshes and data files, and their contracts."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from magase import units
from magase.errors import GeometryError
from magase.mesh import Mesh
from magase.structures import (BUILDERS, Q_ARRANGEMENTS, beam_with_magnets, cellular_solid,
                               compact_square_lattice, phase_chain, square_lattice,
                               triangular_lattice)

REF = Path(__file__).resolve().parents[1].parent / "shared" / "reference"
MESHES, DATA = REF / "meshes", REF / "lammps-data"

# published mesh -> (its length unit, number of rigid bodies in the scene)
PUBLISHED = {
    "beam-w2dip": ("cm", 2),
    "square-achiral": ("mm", 9),
    "square-chiral": ("mm", 21),
    "triangular-achiral": ("mm", 7),
    "triangular-chiral": ("mm", 19),
    "square-achiral-compact-3x3": ("mm", 16),
    "cell-lc025": ("mm", 9),
    "meta-chain-w13-r17-lc02": ("mm", 42),
}


def _published(name):
    path = MESHES / f"{name}.msh"
    if not path.exists():
        pytest.skip(reason=f"published mesh {path} is not available")
    return Mesh.from_file(path, length_unit=PUBLISHED[name][0])


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """Every scene at its published mesh size, with its .msh (built once per module)."""
    out = {}
    tmp = tmp_path_factory.mktemp("msh")

    def get(name):
        if name not in out:
            path = tmp / f"{name}.msh"
            model = BUILDERS[name](msh=path)
            out[name] = (model, Mesh.from_file(path))
        return out[name]
    return get


def _areas(mesh):
    """2D group name -> area; files without names give 'surface<k>' groups."""
    return {g: mesh.group_area(g) for g in mesh.groups if len(mesh.triangles_of(g))}


def _centroid(mesh, g):
    t = mesh.triangles_of(g)
    c = (mesh.areas[t, None] * mesh.points[mesh.triangles[t]].mean(1)).sum(0) / mesh.areas[t].sum()
    return c - (mesh.points.min(0) + mesh.points.max(0)) / 2


@pytest.mark.parametrize("name", list(PUBLISHED))
def test_matches_published_mesh(name, built):
    ref = _published(name)
    model, mesh = built(name)
    ra, ma = _areas(ref), _areas(mesh)
    if any(g.startswith("surface") for g in ra):  # lattices: the published file has no names
        ref_el = max(ra.values())
        ref_mag = sorted(v for v in ra.values() if v != ref_el)
        assert len(ref_mag) == len(model.magnets)
        assert ma["Elastic"] == pytest.approx(ref_el, rel=0.01)
        assert ma["Magnet"] == pytest.approx(sum(ref_mag), rel=0.01)
    else:
        assert set(mesh.groups) == set(ref.groups)
        assert set(mesh.node_groups) == set(ref.node_groups)
        size = np.ptp(ref.points, axis=0).max()
        for g in ra:
            assert ma[g] == pytest.approx(ra[g], rel=0.01), g
            # each group sits where the published one does (frames aligned on the bounding box)
            assert np.allclose(_centroid(mesh, g), _centroid(ref, g), atol=1e-3 * size), g
    assert len(mesh.points) == pytest.approx(len(ref.points), rel=0.25)
    assert len(model.body_names) == PUBLISHED[name][1]
    assert len(mesh.loops) == len(ref.loops)  # same outer boundary and holes


def _lammps_bonds(path):
    """(k N/mm, r0 mm) of every bond in a published LAMMPS data file (cgs: dyn/cm, cm)."""
    lines = path.read_text().splitlines()
    nb = int(next(l for l in lines if l.strip().endswith("bonds")).split()[0])
    i = next(k for k, l in enumerate(lines) if l.strip() == "Bond Coeffs")
    c = np.array([l.split()[1:3] for l in lines[i + 2:i + 2 + nb]], float)
    return c[:, 0] * units.factor("dyn/cm"), c[:, 1] * units.cm


@pytest.mark.parametrize("name,data", [("beam-w2dip", "beam-w2dip-100.0MPa.lam"),
                                       ("cell-lc025", "cell-lc025.lam")])
def test_bonds_match_published_data(name, data, built):
    path = DATA / data
    if not path.exists():
        pytest.skip(reason=f"published data file {path} is not available")
    k_ref, r0_ref = _lammps_bonds(path)
    model, _ = built(name)
    assert np.median(model.bond_k) == pytest.approx(np.median(k_ref), rel=0.05)
    assert np.median(model.bond_r0) == pytest.approx(np.median(r0_ref), rel=0.05)
    # boundary bonds get half the stiffness, as in the published files
    assert set(np.round(model.bond_k / model.bond_k.max(), 9)) == {0.5, 1.0}
    assert len(model.bonds) == pytest.approx(len(k_ref), rel=0.1)


def test_moments_are_magnetization_times_volume():
    lat = square_lattice(cells=(1, 1), lc=1.0)
    assert np.allclose(np.linalg.norm(lat.dipole[lat.magnets], axis=1), 945e3 * 6.0e-9)
    ch = phase_chain(cells=1, lc=0.6)
    m = units.magnetization_from_remanence(1.25) * math.pi * 3.10**2 * 3.18 / 4 * 1e-9
    assert np.allclose(np.linalg.norm(ch.dipole[ch.magnets], axis=1), m)
    assert len(ch.magnets) == 4
    b = beam_with_magnets(magnetization=1e6, lc=8.0, lc_beam=1.0)
    assert np.allclose(np.linalg.norm(b.dipole[b.magnets], axis=1), 1e6 * math.pi * 10.0**2 / 4 * 10.0 * 1e-9)
    assert np.allclose(np.linalg.norm(beam_with_magnets(lc=8.0, lc_beam=1.0).dipole, axis=1).max(), 0.784855)
    cell = cellular_solid(lc=1.0)
    assert np.allclose(cell.dipole[cell.magnets], [0.0, 0.0, 0.07])


@pytest.mark.parametrize("Q", sorted(Q_ARRANGEMENTS))
def test_chain_Q_from_dipoles(Q):
    model = phase_chain(Q=Q, cells=2, lc=0.6)
    sites = model.magnets
    m = model.dipole[sites] / np.linalg.norm(model.dipole[sites], axis=1)[:, None]
    names = [model.part_names[p].split("#")[0] for p in model.part[sites]]
    up = np.array([n in ("Magnet 1", "Magnet 3") for n in names])
    # the two sublattices form a checkerboard: nearest neighbours are in opposite ones
    pos = model.positions[sites]
    d = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    nn = np.isclose(d, d.min())
    assert (up[:, None] != up[None])[nn].all()
    cos_up = m[up, 1]
    cos_down = -m[~up, 1]
    assert np.ptp(cos_up) < 1e-12 and np.ptp(cos_down) < 1e-12
    assert cos_up.mean() * cos_down.mean() == pytest.approx(Q, abs=1e-12)
    assert model.info["Q"] == pytest.approx(Q, abs=1e-12)


def test_lattice_patterns():
    ach = square_lattice(lc=1.0)  # corners alternate, as the published square-achiral input
    d = ach.dipole[ach.magnets]
    assert np.allclose(np.abs(d[:, 0]), 5.67e-3) and (d[:, 0] > 0).sum() == 5
    ch = square_lattice(chiral=True, lc=1.0)  # published: corners +x, mid-beam magnets -x
    assert len(ch.magnets) == 21 and np.allclose(np.abs(ch.dipole[ch.magnets]), [5.67e-3, 0, 0])
    assert (ch.dipole[ch.magnets][:, 0] > 0).sum() == 9
    uni = square_lattice(chiral=True, pattern="uniform", lc=1.0)
    assert np.allclose(uni.dipole[uni.magnets], [5.67e-3, 0, 0])
    tri = triangular_lattice(pattern=[90.0] * 7, lc=1.0)
    assert np.allclose(tri.dipole[tri.magnets][:, :2], [0.0, 5.67e-3])
    with pytest.raises(GeometryError, match="one per magnet"):
        triangular_lattice(pattern=[0.0] * 3, lc=1.0)


@pytest.fixture
def no_gmsh(monkeypatch):
    """Fail loudly if a builder reaches gmsh: the checks must come first."""
    from magase.structures import _gmsh

    def boom(*a, **k):
        raise AssertionError("gmsh was started before the parameters were checked")
    monkeypatch.setattr(_gmsh, "session", boom)


@pytest.mark.parametrize("build,kw,match", [
    (phase_chain, {"w_over_L": 0.0}, "hinge width"),
    (phase_chain, {"w_over_L": -0.1}, "hinge width"),
    (phase_chain, {"magnet_diameter": 3.6}, "max_prestretch"),
    (phase_chain, {"magnet_hole_radius": 2.6, "magnet_diameter": 5.3}, "overlaps"),
    (cellular_solid, {"hole_diameter": 10.5}, "ligament"),
    (cellular_solid, {"magnet_diameter": 5.0}, "overlap"),
    (square_lattice, {"magnet_size": 5.0}, "smaller than the case"),
    (triangular_lattice, {"beam_width": 0.0}, "beam_width"),
    (beam_with_magnets, {"w_over_L": 0.0}, "w_over_L"),
    (beam_with_magnets, {"magnet_diameter": 16.0}, "smaller than the case"),
    (beam_with_magnets, {"lc": -1.0}, "lc"),
    (beam_with_magnets, {"lc_beam": -0.2}, "lc_beam"),
    (square_lattice, {"lc": -0.25}, "lc"),
    (compact_square_lattice, {"lc": 0.0}, "lc"),
    (triangular_lattice, {"lc": -1.0}, "lc"),
    (cellular_solid, {"lc": -0.25}, "lc"),
    (phase_chain, {"lc": -0.2}, "lc"),
    (phase_chain, {"Q": 0.3}, "Q"),
])
def test_bad_geometry_raises_before_gmsh(no_gmsh, build, kw, match):
    with pytest.raises(GeometryError, match=match):
        build(**kw)


@pytest.mark.parametrize("build,kw", [
    (beam_with_magnets, {"lc": 6.0, "lc_beam": 0.6}),
    (triangular_lattice, {"lc": 0.8, "chiral": True}),
    (cellular_solid, {"lc": 0.8}),
    (phase_chain, {"lc": 0.6, "cells": 2}),
])
def test_meshing_is_deterministic(build, kw):
    a, b = build(**kw), build(**kw)
    assert np.array_equal(a.positions, b.positions)
    assert np.array_equal(a.bonds, b.bonds)
    assert np.array_equal(a.triangles, b.triangles)
    assert a.body_names == b.body_names


def test_builder_leaves_a_users_gmsh_alone():
    import gmsh

    gmsh.initialize()
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("mine")
        gmsh.model.occ.addRectangle(0, 0, 0, 1, 1)
        gmsh.model.occ.synchronize()
        alg = gmsh.option.getNumber("Mesh.Algorithm")
        model = cellular_solid(lc=1.0)
        assert gmsh.isInitialized()
        assert gmsh.model.getCurrent() == "mine"
        assert gmsh.model.getEntities(2) == [(2, 1)]
        assert gmsh.option.getNumber("Mesh.Algorithm") == alg
    finally:
        gmsh.finalize()
    assert np.array_equal(model.positions, cellular_solid(lc=1.0).positions)


def test_msh_round_trip(tmp_path):
    path = tmp_path / "chain.msh"
    model = phase_chain(cells=1, lc=0.6, msh=path)
    mesh = Mesh.from_file(path)
    assert set(mesh.groups) == {"Elastic", "Magnet 1", "Magnet 2", "Magnet 3", "Magnet 4", "Pins"}
    assert "elastic boundary" in mesh.node_groups
    assert len(model.body_names) == 6  # four magnets and two pins, each its own body
    assert model.info["pins"] == ["Pins#1", "Pins#2"]


def test_beam_parameters():
    m = beam_with_magnets(L=40.0, w_over_L=0.05, lc=6.0, lc_beam=0.5, E=10.0, thickness=15.0)
    assert m.info["w_mm"] == pytest.approx(2.0)
    assert np.max(m.bond_k) == pytest.approx(math.sqrt(3) / 4 * 10.0 * 15.0)
    x = m.positions[np.unique(m.bonds), 0]  # the beam's end nodes belong to the cases
    assert x.min() == pytest.approx(-20.0) and x.max() == pytest.approx(20.0)
    assert m.body_names == ["left", "right"]
    default = beam_with_magnets(lc=6.0, lc_beam=0.6)
    assert default.info["L_mm"] == pytest.approx(57.37, abs=0.01)


def test_plot_model_and_cli(tmp_path):
    from magase.plot import main, plot_model

    model = cellular_solid(lc=1.0)
    out = tmp_path / "cell.png"
    plot_model(model, out)
    assert out.stat().st_size > 10_000
    atoms_png = tmp_path / "atoms.png"
    plot_model(model.to_atoms(), atoms_png, model=model)
    assert atoms_png.stat().st_size > 10_000
    cli_png = tmp_path / "cli.png"
    assert main(["cell-lc025", str(cli_png), "--lc", "1.0"]) == 0
    assert cli_png.stat().st_size > 10_000


def test_meshing_leaves_python_ignoring_sigpipe():
    """gmsh's library sets SIGPIPE to the default action when it finalizes, so after meshing a write to a
    closed pipe killed the process (exit 141, no message: CI's pytest died so) instead of raising
    BrokenPipeError. Run in a subprocess: in this one a regression would kill pytest itself."""
    import subprocess
    import sys
    code = ("import os\n"
            "from magase.structures import beam_with_magnets\n"
            "beam_with_magnets(lc_beam=1.0)\n"
            "r, w = os.pipe(); os.close(r)\n"
            "try:\n    os.write(w, b'x')\nexcept BrokenPipeError:\n    print('raised')\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0 and p.stdout.strip() == "raised", (p.returncode, p.stderr[-500:])
