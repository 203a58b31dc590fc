"""Energy + forces timing of the core terms, side by side in one run.

    python benchmarks/bench_core.py            # 1e3 .. 1e6 nodes, and the S2-sized lattice
    python benchmarks/bench_core.py --quick    # small sizes only (CI smoke)

Prints ns per bond (springs kernel alone), microseconds per magnet pair
(dipole kernel), and the full ASE path (``atoms.get_forces()`` after a
position change) for a lattice of ~18,000 nodes, ~40,000 bonds and 21
magnets in a uniform field: the S2 size, where LAMMPS takes 0.61 ms on this
machine for the same terms.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from magase import Elastic, Magnet, Mesh, Model
from magase.calculators import MagnetoMechanical, UniformField
from magase.calculators.dipoles import dipole_energy_forces
from magase.calculators.springs import spring_energy_forces


def grid_mesh(nx, ny, a=0.5, magnets=0, patch=2):
    """Triangulated nx x ny grid (spacing a mm); ``magnets`` square patches become magnet groups."""
    x, y = np.meshgrid(np.arange(nx) * a, np.arange(ny) * a * np.sqrt(3) / 2)
    x = x + (np.arange(ny)[:, None] % 2) * a / 2
    pts = np.c_[x.ravel(), y.ravel()]
    idx = np.arange(nx * ny).reshape(ny, nx)
    tris = []
    for j in range(ny - 1):
        a0, a1 = idx[j, :-1], idx[j, 1:]
        b0, b1 = idx[j + 1, :-1], idx[j + 1, 1:]
        if j % 2 == 0:
            tris += [np.c_[a0, a1, b0], np.c_[a1, b1, b0]]
        else:
            tris += [np.c_[a0, b1, b0], np.c_[a0, a1, b1]]
    tris = np.concatenate(tris)
    group = np.ones(len(tris), np.int64)
    groups = {"ela": 1}
    if magnets:
        cent = pts[tris].mean(1)
        # spread the patches on a coarse grid so that no two touch
        side = int(np.ceil(np.sqrt(magnets)))
        lo, hi = pts.min(0), pts.max(0)
        gx, gy = np.meshgrid(*(np.linspace(lo[d], hi[d], side + 2)[1:-1] for d in range(2)))
        spots = np.c_[gx.ravel(), gy.ravel()][:magnets]
        for k, s in enumerate(spots):
            sel = np.abs(cent - s).max(1) < patch * a
            group[sel] = k + 2
            groups[f"M{k}"] = k + 2
    return Mesh.from_arrays(pts, tris, group, groups)


def lattice_model(n_nodes, magnets=0):
    nx = int(np.sqrt(n_nodes * 2 / np.sqrt(3)))
    ny = max(2, int(n_nodes / nx))
    mesh = grid_mesh(nx, ny, magnets=magnets)
    mats = {"ela": Elastic(3.0, 1.5)}
    for k in range(magnets):
        mats[f"M{k}"] = Magnet(f"b{k}", 1.5, moment=5.67e-3, direction=(np.cos(k), np.sin(k), 0))
    return Model.from_mesh(mesh, mats)


def best(fn, repeat=7, number=None):
    fn()
    if number is None:
        t = time.perf_counter()
        fn()
        number = max(1, int(0.05 / max(time.perf_counter() - t, 1e-7)))
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t) / number)
    return min(times)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    sizes = [1e3, 1e4] if args.quick else [1e3, 1e4, 1e5, 1e6]
    print(f"{'nodes':>9} {'bonds':>9} {'springs ns/bond':>16}")
    for n in sizes:
        m = lattice_model(int(n))
        pos = m.positions * 1.001
        f = np.zeros_like(pos)
        bi, bj = (np.ascontiguousarray(m.bonds[:, c], dtype=np.int32) for c in (0, 1))
        t = best(lambda: spring_energy_forces(pos, bi, bj, m.bond_k, m.bond_r0, f))
        print(f"{m.n_atoms:9d} {len(m.bonds):9d} {t / len(m.bonds) * 1e9:16.2f}")
    print(f"\n{'magnets':>9} {'pairs':>9} {'dipoles us/pair':>16}")
    for nm in [10, 40, 200] if args.quick else [10, 40, 200, 1000]:
        rng = np.random.default_rng(1)
        pos = rng.uniform(0, 100, (nm, 2))
        mu = rng.normal(size=(nm, 3)) * 1e-2
        f, tq = np.zeros((nm, 2)), np.zeros(nm)
        idx = np.arange(nm)
        t = best(lambda: dipole_energy_forces(pos, mu, idx, np.inf, f, tq))
        pairs = nm * (nm - 1) // 2
        print(f"{nm:9d} {pairs:9d} {t / pairs * 1e6:16.4f}")
    print("\nS2-sized lattice, full ASE path (springs + dipoles + uniform field):")
    m = lattice_model(4000 if args.quick else 18000, magnets=21)
    atoms = m.to_atoms()
    atoms.calc = MagnetoMechanical(m, terms=("springs",), field=UniformField.polar(80, 270))
    rng = np.random.default_rng(2)
    base = atoms.positions.copy()

    def step():
        p = base.copy()
        p[:, :2] += rng.normal(scale=1e-4, size=(len(p), 2))
        atoms.set_positions(p, apply_constraint=False)
        atoms.get_forces(apply_constraint=False)

    def step_constrained():
        atoms.set_positions(base + rng.normal(scale=1e-4, size=base.shape))
        atoms.get_forces()

    t_calc = best(step, repeat=5)
    t_cons = best(step_constrained, repeat=5)
    print(f"  {m.n_atoms} atoms, {len(m.bonds)} bonds, {len(m.magnets)} magnets (springs + field):"
          f" {t_calc * 1e3:.3f} ms per set_positions + get_forces; with FixRigid/FixPlanar applied:"
          f" {t_cons * 1e3:.3f} ms")
    atoms.calc = MagnetoMechanical(m, terms=("springs", "dipoles"), field=UniformField.polar(80, 270))
    print(f"  + dipoles: {best(step, repeat=5) * 1e3:.3f} ms")


if __name__ == "__main__":
    main()
