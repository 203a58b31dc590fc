"""Shared fixtures: small models meshed by gmsh at test time, and paths to shared reference data."""
from __future__ import annotations

import os

# One BLAS thread: on a loaded 2-core machine a multi-threaded dense eigensolver ran 400 x slower
# (12 s against 30 ms), and results do not then depend on the thread count. Set before numpy loads.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from magase import Elastic, Magnet, Mesh, Model, Rigid  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "reference"


def shared_file(*parts):
    """Path to a file of the paper authors' reference data, or skip with the reason."""
    p = SHARED.joinpath(*parts)
    if not p.exists():
        pytest.skip(reason=f"reference data {p} is absent (it lives in ../shared beside the clone)")
    return p


def gmsh_two_blocks(L=12.0, w=1.0, block=3.0, magnet_d=1.6, lc=0.6, hole=None):
    """Elastic strip of length L and width w (mm) between two rigid square blocks, each with a disk magnet.

    Groups: "ela" (strip), "C1"/"C2" (blocks), "M1"/"M2" (disks). ``hole`` = radius of a
    circular hole in the middle of the strip (tests boundary loops).
    """
    import gmsh

    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.model.add("two_blocks")
        occ = gmsh.model.occ
        strip = occ.addRectangle(-L / 2, -w / 2, 0, L, w)
        if hole:
            c = occ.addDisk(0, 0, 0, hole, hole)
            occ.cut([(2, strip)], [(2, c)])
            strip = occ.getEntities(2)[-1][1]
        b1 = occ.addRectangle(-L / 2 - block, -block / 2, 0, block, block)
        b2 = occ.addRectangle(L / 2, -block / 2, 0, block, block)
        d1 = occ.addDisk(-L / 2 - block / 2, 0, 0, magnet_d / 2, magnet_d / 2)
        d2 = occ.addDisk(L / 2 + block / 2, 0, 0, magnet_d / 2, magnet_d / 2)
        occ.fragment([(2, strip), (2, b1), (2, b2)], [(2, d1), (2, d2)])
        occ.synchronize()
        groups = {"ela": [], "C1": [], "C2": [], "M1": [], "M2": []}
        for _, tag in gmsh.model.getEntities(2):
            x, y, _ = occ.getCenterOfMass(2, tag)
            area = occ.getMass(2, tag)
            if abs(x) < L / 2:
                groups["ela"].append(tag)
            elif abs(area - np.pi * magnet_d**2 / 4) < 1e-6:
                groups["M1" if x < 0 else "M2"].append(tag)
            else:
                groups["C1" if x < 0 else "C2"].append(tag)
        for k, (name, tags) in enumerate(groups.items()):
            gmsh.model.addPhysicalGroup(2, tags, k + 1, name=name)
        gmsh.option.setNumber("Mesh.MeshSizeMax", lc)
        gmsh.option.setNumber("Mesh.MeshSizeMin", lc / 3)
        gmsh.option.setNumber("Mesh.Algorithm", 6)
        gmsh.model.mesh.generate(2)
        return Mesh.from_gmsh()
    finally:
        gmsh.finalize()


def two_block_materials(E=3.0, h=1.5, m=5e-3, dirs=((1, 0, 0), (1, 0, 0))):
    return {"ela": Elastic(E=E, thickness=h, density=1.25e-3),
            "C1": Rigid("left", h), "C2": Rigid("right", h),
            "M1": Magnet("left", h, moment=m, direction=dirs[0]),
            "M2": Magnet("right", h, moment=m, direction=dirs[1])}


@pytest.fixture(scope="session")
def block_mesh():
    return gmsh_two_blocks()


@pytest.fixture
def block_model(block_mesh):
    return Model.from_mesh(block_mesh, two_block_materials())


def perturbed(atoms, scale=0.05, seed=0):
    """Copy-free random perturbation of elastic atoms and random rigid moves of bodies."""
    rng = np.random.default_rng(seed)
    from magase.constraints import FixRigid

    pos = atoms.positions.copy()
    free = atoms.arrays["body"] < 0
    pos[free, :2] += rng.normal(scale=scale, size=(free.sum(), 2))
    atoms.set_positions(pos, apply_constraint=False)
    for c in atoms.constraints:
        if isinstance(c, FixRigid):
            for k in range(c.bodies.n_bodies):
                c.move_body(atoms, k, rng.normal(scale=scale, size=2), rng.normal(scale=0.1))
    return atoms
