"""Constrained-path energy scan: prescribe the gap between two rigid bodies, relax the rest.

S1's Fig. 3: the magnets (with their cases) may only translate along x; the
gap between the cases is swept and the total energy and its terms are
recorded against it. Here both bodies are held (FixRigid dof "fixed", or
"rotate" with ``rotate=True``) and placed symmetrically about their
midpoint along ``axis`` at every increment; everything else relaxes.

    GapScan(atoms, ("left", "right"), gaps_mm=np.linspace(0.5, 20, 40)).run("out/scan")

The gap is the smallest distance between the atoms of the two bodies
(``gap_mm``, measured); the target gap sets the centroid separation through
the offset separation - gap of the starting configuration (exact when the
facing sides are perpendicular to ``axis`` and the bodies do not rotate).
``force_<body>_N`` is the force of the rest of the model on each body along
``axis`` (what a slide would have to hold).
"""
from __future__ import annotations

import numpy as np

from .. import analysis
from ..calculators.walls import unit_vector
from ..errors import ParameterError
from .base import Protocol


class GapScan(Protocol):
    """Sweep the gap (mm) between ``bodies`` = (a, b) along ``axis``; see module docstring."""

    name = "gap-scan"
    parameter = "gap_mm"
    plots = [{"x": "gap_mm", "y": ["energy_mJ", "E_*_mJ"], "file": "energy_gap.png", "ylabel": "energy (mJ)"},
             {"x": "gap_mm", "y": ["force_*_N"], "file": "force_gap.png", "ylabel": "axial force (N)"}]

    def __init__(self, atoms, bodies, gaps_mm, axis=(1.0, 0.0), rotate=False, **kw):
        self.fix = analysis.rigid_fix(atoms)
        if self.fix is None or len(bodies) != 2:
            raise ParameterError("GapScan needs atoms with rigid bodies and two body names")
        self.bodies = [self.fix.names[self.fix.index_of(b)] for b in bodies]
        self.axis = unit_vector(axis, "axis")
        self.rotate = bool(rotate)
        for b in self.bodies:
            self.fix.set_dof(b, "rotate" if rotate else "fixed")
        self.c0 = analysis.body_centroids(atoms).copy()
        ka, kb = (self.fix.index_of(b) for b in self.bodies)
        self.ka, self.kb = ka, kb
        sep = float((self.c0[kb] - self.c0[ka]) @ self.axis)
        self.offset = sep - analysis.body_gap(atoms, *self.bodies)
        self.sign = np.sign(sep) or 1.0
        super().__init__(atoms, np.asarray(gaps_mm, float), **kw)

    def set_value(self, gap):
        c = analysis.body_centroids(self.atoms)
        mid = 0.5 * (self.c0[self.ka] + self.c0[self.kb])
        half = 0.5 * self.sign * (float(gap) + self.offset) * self.axis
        # perpendicular to the axis each body keeps its starting line
        perp = lambda k: self.c0[k] - ((self.c0[k] - mid) @ self.axis) * self.axis - mid  # noqa: E731
        for k, target in ((self.ka, mid - half + perp(self.ka)), (self.kb, mid + half + perp(self.kb))):
            self.fix.move_body(self.atoms, k, target - c[k])

    def observe(self):
        a = self.atoms
        f = a.get_forces(apply_constraint=False)
        body = a.arrays["body"]
        row = {"gap_measured_mm": analysis.body_gap(a, *self.bodies)}
        c = analysis.body_centroids(a)
        row["separation_mm"] = float((c[self.kb] - c[self.ka]) @ self.axis)
        for name, k in zip(self.bodies, (self.ka, self.kb)):
            row[f"force_{name}_N"] = float(f[body == k, :2].sum(0) @ self.axis)
        if self.rotate:
            rot = analysis.body_rotations(a)
            row.update({f"rot_{n}_deg": float(rot[k]) for n, k in zip(self.bodies, (self.ka, self.kb))})
        return row

    def parameters(self):
        return {"bodies": self.bodies, "gaps_mm": list(map(float, self.values)), "axis": self.axis.tolist(),
                "rotate": self.rotate}

    def summary(self, rows):
        g = np.array([r["gap_mm"] for r in rows])
        e = np.array([r["energy_mJ"] for r in rows])
        out = {"energy_min_mJ": float(e.min()), "gap_at_energy_min_mm": float(g[e.argmin()]),
               "energy_max_mJ": float(e.max()), "gap_at_energy_max_mm": float(g[e.argmax()])}
        # interior local maxima: the barrier between folded and straight
        order = np.argsort(g)
        es = e[order]
        peaks = [i for i in range(1, len(es) - 1) if es[i] > es[i - 1] and es[i] > es[i + 1]]
        out["local_maxima_gap_mm"] = [float(g[order][i]) for i in peaks]
        return out
