"""Finite-magnet models: forces and torques from their energy, conservation, limits, parity, named errors."""
import numpy as np
import pytest

from magase.calculators.dipoles import dipole_energy_forces
from magase.errors import ParameterError
from magase.magnets import Cuboid, Cylinder, FiniteMagnets, OverlappingMagnetsError, evaluate, pair, pair_term

CYL = Cylinder(10.0, 10.0)  # mm, the paper's A1 magnet
M = 1e6 * 1e-9  # 1e6 A/m in A m^2 / mm^3
COARSE = {"exact_nodes": {"n_phi": 48, "n_z": 8, "n_r": 8}, "charge_nodes": {"n_phi": 24, "n_z": 4, "n_r": 4}}
TABLE = {"table": {"nodes": 12, "components": (0, 1, 2)}, **COARSE}


def _rot(m, t):
    c, s = np.cos(t), np.sin(t)
    return np.array([c * m[0] - s * m[1], s * m[0] + c * m[1], m[2]])


def _case(model, shape_a, shape_b, ma, mb, **kw):
    opts = {**COARSE, **kw}
    if model == "tabulated":
        opts = {**TABLE, **kw}
    return pair_term(shape_a, shape_b, ma, mb, model, **opts)


CASES = [
    ("point", CYL, CYL, [1, 0.3, 0], [-0.2, 1, 0], {}),
    ("distributed", CYL, CYL, [1, 0.3, 0], [-0.2, 1, 0], {"mesh_size": 2.5, "layers": 2}),
    ("distributed", Cuboid(8, 4, 3), Cuboid(6, 5, 2), [1, 0.3, 0], [-0.2, 1, 0.5], {"mesh_size": 2.0}),
    ("charges", CYL, Cylinder(6, 3), [1, 0.3, 0.4], [-0.2, 1, 0], {}),
    ("charges", Cuboid(8, 4, 3), CYL, [1, 0.3, 0], [-0.2, 1, 0], {}),
    ("exact", CYL, Cylinder(6, 3), [1, 0.3, 0.4], [-0.2, 1, 0.3], {}),
    ("exact", Cuboid(8, 4, 3), Cuboid(6, 5, 2), [1, 0.3, 0], [-0.2, 1, 0.5], {}),
    ("exact", Cuboid(8, 4, 3), CYL, [0.2, 1, 0], [1, 0, 0], {}),
    ("tabulated", CYL, CYL, [1, 0.3, 0.2], [-0.2, 1, -0.4], {}),
]


@pytest.mark.parametrize("model,sa,sb,ma,mb,kw", CASES, ids=[f"{c[0]}-{c[1].kind}-{c[2].kind}" for c in CASES])
def test_forces_and_torques_are_minus_the_energy_gradient_and_conserve(model, sa, sb, ma, mb, kw):
    ma = np.array(ma, float) * 0.5
    mb = np.array(mb, float) * 0.3
    term = _case(model, sa, sb, ma, mb, **kw)
    c = np.array([[0.3, -0.2], [9.0, 8.0]])  # 12 mm apart at a slant
    t0 = np.array([0.4, -1.1])  # both turned from rest (the shapes turn with them)

    def energy(c, t):
        return evaluate(term, c, [_rot(ma, t[0]), _rot(mb, t[1])])

    e, f, tau = energy(c, t0)
    h = 1e-5
    for k in range(2):
        for ax in range(2):
            cp, cm = c.copy(), c.copy()
            cp[k, ax] += h
            cm[k, ax] -= h
            fd = -(energy(cp, t0)[0] - energy(cm, t0)[0]) / (2 * h)
            assert fd == pytest.approx(f[k, ax], rel=1e-6, abs=1e-9 * np.abs(f).max())
        tp, tm = t0.copy(), t0.copy()
        tp[k] += h
        tm[k] -= h
        fd = -(energy(c, tp)[0] - energy(c, tm)[0]) / (2 * h)
        assert fd == pytest.approx(tau[k], rel=1e-6, abs=1e-9 * np.abs(tau).max())
    # zero net force and torque about the origin
    assert np.abs(f.sum(0)).max() <= 1e-12 * np.abs(f).max()
    net = tau.sum() + (c[0, 0] * f[0, 1] - c[0, 1] * f[0, 0]) + (c[1, 0] * f[1, 1] - c[1, 1] * f[1, 0])
    assert abs(net) <= 1e-11 * (np.abs(tau).max() + 12 * np.abs(f).max())


def test_point_model_is_the_dipoles_kernel():
    rng = np.random.default_rng(3)
    pos = rng.uniform(-20, 20, (4, 2))
    mu = rng.normal(size=(4, 3))
    term = FiniteMagnets("point")
    term.setup(np.arange(4), [None] * 4, mu)
    e, f, t = _state(term, pos, mu)
    f2, t2 = np.zeros((4, 2)), np.zeros(4)
    e2 = dipole_energy_forces(np.ascontiguousarray(pos), mu, np.arange(4), np.inf, f2, t2)
    assert e == pytest.approx(e2, rel=1e-13)
    np.testing.assert_allclose(f, f2, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(t, t2, rtol=1e-12, atol=1e-15)


def _state(term, pos, mu):
    from magase.calculators.base import State
    n = len(pos)
    st = State(positions=np.ascontiguousarray(pos), dipoles=np.ascontiguousarray(mu), velocities=None,
               forces=np.zeros((n, 2)), torques=np.zeros(n), magnets=np.arange(n))
    return term.compute(st), st.forces, st.torques


@pytest.mark.parametrize("model,kw", [("distributed", {"mesh_size": 2.0, "layers": 3}), ("charges", {}),
                                      ("exact", {}), ("tabulated", {})])
def test_every_model_tends_to_the_point_dipole_far_away(model, kw):
    """Relative difference to the point dipole falls like (d / r)^2 (no quadrupole in a cylinder)."""
    m = M * CYL.volume
    diffs = []
    for r in (40.0, 80.0):
        e0 = pair(CYL, CYL, [m, 0, 0], [m, 0, 0], [r, 0], "point")[1][1, 0]
        e1 = pair(CYL, CYL, [m, 0, 0], [m, 0, 0], [r, 0], model, **{**TABLE, **kw})[1][1, 0]
        diffs.append(abs(e1 / e0 - 1))
    assert diffs[0] < 0.02
    assert diffs[1] < 0.4 * diffs[0] or diffs[1] < 1e-6


def test_charges_agree_with_exact_where_both_are_converged():
    m = M * CYL.volume
    ex = pair(CYL, CYL, [m, 0, 0], [m, 0, 0], [15.0, 0], "exact")
    qq = pair(CYL, CYL, [m, 0, 0], [m, 0, 0], [15.0, 0], "charges", charge_nodes={"n_phi": 64, "n_z": 10})
    assert qq[0] == pytest.approx(ex[0], rel=1e-6)
    assert qq[1][1, 0] == pytest.approx(ex[1][1, 0], rel=1e-6)


@pytest.mark.parametrize("sa,sb,ma,mb,r", [
    (Cuboid(8, 4, 3), Cuboid(6, 5, 2), (0.1, 0.05, 0), (-0.02, 0.1, 0.04), (9.0, 6.0)),
    (Cylinder(2.5, 14.0), Cylinder(2.5, 14.0), (0, 0, 0.07), (0, 0, 0.07), (5.0, 0.0)),  # S3-like stacks
])
def test_charges_and_exact_agree_for_cuboids_and_axial_cylinders(sa, sb, ma, mb, r):
    """q-q (own Coulomb sums, no magpylib) against q-B (magpylib's fields): two independent routes."""
    nodes = {"n_phi": 64, "n_z": 16, "n_r": 16}
    ex = pair(sa, sb, ma, mb, r, "exact", exact_nodes=nodes)
    qq = pair(sa, sb, ma, mb, r, "charges", charge_nodes=nodes)
    assert qq[0] == pytest.approx(ex[0], rel=1e-5)
    np.testing.assert_allclose(qq[1], ex[1], rtol=1e-5, atol=1e-6 * np.abs(ex[1]).max())
    np.testing.assert_allclose(qq[2], ex[2], rtol=1e-4, atol=1e-5 * np.abs(ex[2]).max() + 1e-12)


def test_pair_models_pick_a_model_per_pair():
    m = M * CYL.volume
    mu = np.array([[m, 0, 0], [m, 0, 0], [0, m, 0]])
    pos = np.array([[0.0, 0], [11.0, 0], [0, 30.0]])
    term = FiniteMagnets("point", shapes=CYL, pair_models={(0, 1): "exact"}, **COARSE)
    term.setup(np.arange(3), [CYL] * 3, mu)
    e, f, _ = _state(term, pos, mu)
    e01 = pair(CYL, CYL, mu[0], mu[1], pos[1], "exact", **COARSE)[0]
    e02 = pair(CYL, CYL, mu[0], mu[2], pos[2], "point")[0]
    e12 = pair(CYL, CYL, mu[1], mu[2], pos[2] - pos[1], "point")[0]
    assert e == pytest.approx(e01 + e02 + e12, rel=1e-12)


# ---------------------------------------------------------------- named errors
def test_overlapping_magnets_name_the_pair():
    m = M * CYL.volume
    for model in ("distributed", "charges", "exact", "tabulated"):
        with pytest.raises(OverlappingMagnetsError, match=r"magnet a \(atom 0\) and magnet b \(atom 1\) overlap"):
            pair(CYL, CYL, [m, 0, 0], [m, 0, 0], [9.9, 0.5], model, **TABLE)
    # cuboids by the separating-axis test: 8 x 4 boxes 5 mm apart overlap along x, not turned across
    with pytest.raises(OverlappingMagnetsError, match="overlap"):
        pair(Cuboid(8, 4, 3), Cuboid(8, 4, 3), [m, 0, 0], [m, 0, 0], [7.9, 0], "exact")
    pair(Cuboid(8, 4, 3), Cuboid(8, 4, 3), [m, 0, 0], [m, 0, 0], [0, 4.1], "exact", **COARSE)  # side by side: fine
    assert pair(CYL, CYL, [m, 0, 0], [m, 0, 0], [9.9, 0.5], "point")[0] < 0  # a point dipole has no size


def test_finite_model_of_a_magnet_without_shape_names_it():
    term = FiniteMagnets("exact")
    with pytest.raises(ParameterError, match=r"needs the shape of magnet at atom 7"):
        term.setup([3, 7], [CYL, None], [[1, 0, 0], [1, 0, 0]])
    FiniteMagnets("point").setup([3, 7], [CYL, None], [[1, 0, 0], [1, 0, 0]])  # point needs none


def test_bad_options_are_named():
    with pytest.raises(ParameterError, match="model must be one of"):
        FiniteMagnets("multipole")
    with pytest.raises(ParameterError, match="cuboid with its moment along z"):
        FiniteMagnets("exact").setup([0, 1], [Cuboid(1, 2, 3), CYL], [[0, 0, 1], [1, 0, 0]])
    with pytest.raises(ParameterError, match="tabulated model needs identical cylinders"):
        FiniteMagnets("tabulated").setup([0, 1], [Cylinder(1, 2), CYL], [[1, 0, 0], [1, 0, 0]])
    with pytest.raises(ParameterError, match="positive length"):
        Cylinder(-1, 2)
