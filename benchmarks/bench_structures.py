"""Build every scene at its published mesh size: wall time, sizes, and the published mesh beside it.

    python benchmarks/bench_structures.py [--repeat 3] [--figures out/structures] [--json out.json]

Prints, per scene: best build time (gmsh geometry + meshing + Model), nodes,
triangles, atoms, bonds, rigid bodies, and the published mesh's node count
(read from ../shared/reference/meshes when present). ``--figures`` writes a
PNG per scene: the published mesh (left) and the built one (right).
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from magase.mesh import Mesh
from magase.structures import BUILDERS

REF = Path(__file__).resolve().parents[1].parent / "shared" / "reference" / "meshes"
UNIT = {"beam-w2dip": "cm"}


def _draw(ax, mesh, title):
    from matplotlib.collections import PolyCollection

    cmap = __import__("matplotlib.pyplot", fromlist=["get_cmap"]).get_cmap("tab20")
    ids = np.unique(mesh.tri_group)
    colour = {g: cmap(k % 20) for k, g in enumerate(ids)}
    ax.add_collection(PolyCollection(mesh.points[mesh.triangles], linewidths=0.05, edgecolors="0.3",
                                     facecolors=[colour[g] for g in mesh.tri_group]))
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=9)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--figures", help="folder for published-vs-built PNGs")
    ap.add_argument("--json", help="write the table as JSON")
    args = ap.parse_args(argv)
    rows = []
    tmp = Path(os.environ.get("TMPDIR", "/tmp")) / "magase-bench-structures"
    tmp.mkdir(parents=True, exist_ok=True)
    print(f"{'scene':28s} {'time s':>7s} {'nodes':>7s} {'pub.':>7s} {'tris':>7s} {'atoms':>7s} "
          f"{'bonds':>7s} {'bodies':>6s}")
    for name, build in BUILDERS.items():
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            model = build(msh=tmp / f"{name}.msh")
            times.append(time.perf_counter() - t0)
        mesh = Mesh.from_file(tmp / f"{name}.msh")
        ref_path = REF / f"{name}.msh"
        ref = Mesh.from_file(ref_path, length_unit=UNIT.get(name, "mm")) if ref_path.exists() else None
        row = {"scene": name, "time_s": min(times), "nodes": len(mesh.points),
               "published_nodes": len(ref.points) if ref else None, "triangles": len(mesh.triangles),
               "atoms": model.n_atoms, "bonds": len(model.bonds), "bodies": len(model.body_names)}
        rows.append(row)
        print(f"{name:28s} {row['time_s']:7.2f} {row['nodes']:7d} {str(row['published_nodes']):>7s} "
              f"{row['triangles']:7d} {row['atoms']:7d} {row['bonds']:7d} {row['bodies']:6d}")
        if args.figures and ref is not None:
            import matplotlib
            matplotlib.use("Agg")
            import matplotlib.pyplot as plt

            os.makedirs(args.figures, exist_ok=True)
            ext = np.ptp(mesh.points, axis=0)
            tall = ext[1] > 2 * ext[0]
            fig, axs = plt.subplots(1, 2, figsize=(6, 9) if tall else (12, 6 * min(ext[1] / ext[0], 1.2)))
            _draw(axs[0], ref, f"published {name} ({len(ref.points)} nodes)")
            _draw(axs[1], mesh, f"magase ({len(mesh.points)} nodes)")
            fig.savefig(Path(args.figures) / f"{name}.png", dpi=140, bbox_inches="tight")
            plt.close(fig)
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return rows


if __name__ == "__main__":
    main()
