"""Acceptance numbers of the finite-magnet models (issue 13): the exact model against an independent
reference, the point dipole's excess, the tabulated model against the exact one."""
import numpy as np
import pytest

from magase.magnets import Cylinder, pair
from magase.magnets.reference import mst_force
from magase.magnets.tabulated import table_for

CYL = Cylinder(10.0, 10.0)  # d = h = 1 cm
M = 1e6 * 1e-9  # 1e6 A/m in A m^2 / mm^3
m = M * CYL.volume


@pytest.mark.parametrize("moment,sign", [((m, 0, 0), -1), ((0, m, 0), 1)], ids=["head-to-tail", "side-by-side"])
def test_exact_force_at_1p1_d_matches_the_maxwell_stress_reference(moment, sign):
    """Acceptance: within 0.5 % of an independent reference; it agrees to better than 1e-5."""
    ref = mst_force(CYL, np.array(moment) / m * M, 11.0, n=12)
    ref_fine = mst_force(CYL, np.array(moment) / m * M, 11.0, n=16, fine=0.01)
    assert ref == pytest.approx(ref_fine, rel=1e-7)  # the reference is converged
    e, f, _ = pair(CYL, CYL, moment, moment, [11.0, 0.0], "exact")
    assert np.sign(f[1, 0]) == sign
    assert f[1, 0] == pytest.approx(ref, rel=1e-5)
    point = pair(CYL, CYL, moment, moment, [11.0, 0.0], "point")[1][1, 0]
    excess = point / ref - 1
    # the point dipole pulls 23.7 % too hard head to tail (paper: "around 25 %"), pushes 11.5 % too hard side by side
    assert excess == pytest.approx(0.2368 if sign < 0 else 0.1153, abs=5e-4)


def test_tabulated_within_one_percent_of_exact_outside_contact():
    table = table_for(CYL, nodes=24, components=(0, 1))
    assert max(v["force"] for v in table.error.values()) < 1e-3
    rng = np.random.default_rng(11)
    worst = 0.0
    for r in (10.02, 10.1, 10.5, 11.0, 13.0, 17.0, 25.0, 40.0):
        for _ in range(2):
            a, b, bearing = rng.uniform(0, 2 * np.pi, 3)
            ma = (m * np.cos(a), m * np.sin(a), 0.0)
            mb = (m * np.cos(b), m * np.sin(b), 0.0)
            rv = [r * np.cos(bearing), r * np.sin(bearing)]
            ex = pair(CYL, CYL, ma, mb, rv, "exact")
            tb = pair(CYL, CYL, ma, mb, rv, "tabulated", table={"nodes": 24, "components": (0, 1)})
            scale = np.abs(ex[1]).max()
            worst = max(worst, np.abs(tb[1] - ex[1]).max() / scale, abs(tb[0] - ex[0]) / abs(ex[0]),
                        np.abs(tb[2] - ex[2]).max() / max(np.abs(ex[2]).max(), 1e-3 * scale * r))
    assert worst < 0.01
