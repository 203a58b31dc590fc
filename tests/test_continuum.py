"""The continuum (finite-element) reference against closed forms: a plate in tension, a cantilever
(beam theory and the elastica), a rigid disk turned in an annulus; its tangent by finite differences."""
import numpy as np
import pytest

pytest.importorskip("skfem", reason="the continuum reference needs scikit-fem: pip install -e \".[fem]\"")

from skfem import MeshTri  # noqa: E402

from magase.continuum import Body, Material, PlaneProblem  # noqa: E402
from magase.continuum.rigid import field_potential, torque_potential  # noqa: E402
from magase.errors import ParameterError  # noqa: E402

E, NU, H = 3.0, 1.0 / 3.0, 1.5  # MPa, -, mm


def _strip(L, W, nx, ny, model, order=2):
    m = MeshTri.init_tensor(np.linspace(0, L, nx + 1), np.linspace(0, W, ny + 1))
    return PlaneProblem(m.p.T, m.t.T, Material(E, NU, H, model), order=order)


@pytest.mark.parametrize("model", ["linear", "svk", "neohooke"])
def test_plate_in_tension(model):
    """End displaced by 20 % of the length, sides free: the reaction of a uniform uniaxial stress."""
    L, W, e = 10.0, 2.0, 0.2
    P = _strip(L, W, 10, 4, model)
    right = P.dofs_where(lambda x, y: np.isclose(x, L), 0)
    P.fix(P.dofs_where(lambda x, y: np.isclose(x, 0), 0))
    P.fix(right, e * L)
    P.fix(P.dofs_where(lambda x, y: np.isclose(x, 0) & np.isclose(y, 0), 1))
    P.solve(steps=2)
    f = P.reaction(right).sum()
    lam, mu = P.material.lame
    if model == "linear":
        want = E * W * H * e
    elif model == "svk":  # S11 = E E11 under uniaxial stress (plane-stress constants), P11 = F11 S11
        want = E * W * H * (1 + e) * (e + e * e / 2)
    else:  # P22 = 0 fixes the lateral stretch, then P11 = mu (l1 - 1/l1) + lam ln J / l1
        from scipy.optimize import brentq
        l1 = 1 + e
        l2 = brentq(lambda l2: mu * (l2 - 1 / l2) + lam * np.log(l1 * l2) / l2, 0.5, 1.0)
        want = W * H * (mu * (l1 - 1 / l1) + lam * np.log(l1 * l2) / l1)
        assert abs(P.u[P.dofs_where(lambda x, y: np.isclose(x, L) & np.isclose(y, W), 1)][0] - W * (l2 - 1)) < 1e-9
    assert abs(f - want) < 1e-9 * abs(want)


def _tip_loaded(model, load, nx=80):
    """Cantilever L = 10, thickness 0.5 mm, clamped at x = 0, a dead shear load F = load EI / L^2 at the tip
    (a P2-consistent parabola-free uniform traction); returns (tip deflection / L, x shortening / L, F)."""
    L, W = 10.0, 0.5
    P = _strip(L, W, nx, 4, model)
    P.fix(P.dofs_where(lambda x, y: np.isclose(x, 0)))
    EI = E * H * W ** 3 / 12
    F = load * EI / L ** 2
    tip = P.dofs_where(lambda x, y: np.isclose(x, L), 1)
    o = np.argsort(P.doflocs[1, tip])
    tip, y = tip[o], P.doflocs[1, tip[o]]
    w = np.zeros(len(tip))
    for i in range(0, len(tip) - 1, 2):  # Simpson weights: the consistent load of a uniform traction on P2
        dy = y[i + 2] - y[i]
        w[i:i + 3] += np.array([1, 4, 1]) * dy / 6
    P.force[tip] = -F * w / w.sum()
    P.solve(steps=1 if load < 1e-2 else 5)
    mid = lambda c: P.dofs_where(lambda x, y: np.isclose(x, L) & np.isclose(y, W / 2), c)[0]  # noqa: E731
    return -P.u[mid(1)] / L, -P.u[mid(0)] / L, F


def test_cantilever_small_load_is_timoshenko():
    d, _, F = _tip_loaded("linear", 1e-4)
    L, W = 10.0, 0.5
    G = E / (2 * (1 + NU))
    beam = F * L ** 3 / (3 * E * H * W ** 3 / 12) + F * L / (5 / 6 * G * W * H)
    assert abs(d * L / beam - 1) < 3e-3  # the clamped root's 2D stiffening: 0.14 % at L/W = 20


def test_cantilever_large_deflection_is_the_elastica():
    """P L^2 / EI = 1: tip deflection 0.30172 L and shortening 0.05643 L (Bisshopp & Drucker 1945)."""
    d, s, _ = _tip_loaded("svk", 1.0)
    assert abs(d / 0.30172 - 1) < 2e-3
    assert abs(s / 0.05643 - 1) < 5e-3
    dl, _, _ = _tip_loaded("linear", 1.0)
    assert dl > 1.05 * d  # the linear model misses the shortening lever arm: the nonlinearity matters here


def _annulus(a, b, nr, nt):
    r = np.linspace(a, b, nr + 1)
    th = np.linspace(0, 2 * np.pi, nt, endpoint=False)
    R, T = np.meshgrid(r, th, indexing="ij")
    p = np.stack([R.ravel() * np.cos(T.ravel()), R.ravel() * np.sin(T.ravel())], 1)
    idx = np.arange(len(p)).reshape(nr + 1, nt)
    t = []
    for i in range(nr):
        for j in range(nt):
            a0, a1, b0, b1 = idx[i, j], idx[i, (j + 1) % nt], idx[i + 1, j], idx[i + 1, (j + 1) % nt]
            t += [[a0, a1, b1], [a0, b1, b0]]
    return p, np.array(t)


def _disk(model, theta, nr, nt, a=1.0, b=4.0, steps=1):
    """A rigid disk (radius a) in an annulus held at r = b, under the torque that turns it by theta in the
    elasticity solution u_theta = A r + B / r: T = 4 pi mu h theta a^2 b^2 / (b^2 - a^2)."""
    p, t = _annulus(a, b, nr, nt)
    P = PlaneProblem(p, t, Material(E, NU, H, model), order=2)
    r = np.hypot(*P.doflocs)
    P.fix(np.flatnonzero(r > b - 1e-9))
    mu = P.material.lame[1]
    T = 4 * np.pi * mu * H * theta * a * a * b * b / (b * b - a * a)
    P.add_body(Body("disk", np.flatnonzero(r < a + 1e-9), np.zeros(2), torque_potential(T)))
    P.solve(steps=steps)
    return P.poses[0]


def test_rigid_disk_turned_in_a_plate_converges_to_the_elasticity_solution():
    errs = [abs(_disk("linear", 1e-3, nr, nt)[2] / 1e-3 - 1) for nr, nt in ((8, 32), (16, 64))]
    assert errs[1] < 0.5 * errs[0] and errs[1] < 5e-3  # 1.0 % and 0.40 %: the polygonal disk's error
    pose = _disk("svk", 1e-3, 16, 64)
    assert abs(pose[:2]).max() < 1e-12  # a pure torque does not move the centre
    assert abs(pose[2] / _disk("linear", 1e-3, 16, 64)[2] - 1) < 1e-4  # SVK -> linear at small rotation


def test_tangent_is_the_derivative_of_the_gradient():
    rng = np.random.default_rng(0)
    m = MeshTri.init_tensor(np.linspace(0, 4, 5), np.linspace(0, 2, 3))
    for model in ("linear", "svk", "neohooke"):
        P = PlaneProblem(m.p.T, m.t.T, Material(E, 0.3, H, model), order=2)
        P.fix(P.dofs_where(lambda x, y: np.isclose(x, 0)))
        P.add_body(Body("b", P.dofs_where(lambda x, y: np.isclose(x, 4)), np.array([4.0, 1.0]),
                        field_potential([0.1, 0.02, 0.0], [3.0, 40.0])))
        P._layout()
        q = 0.05 * rng.standard_normal(len(P.free) + 3)
        q[-1] = 0.4
        g, Hs = P._grad_hess(q, 0.7)
        d, eps = rng.standard_normal(len(q)), 1e-6
        fd = (P.total_energy(q + eps * d, 0.7) - P.total_energy(q - eps * d, 0.7)) / (2 * eps)
        assert abs(fd - g @ d) < 1e-7 * max(1.0, abs(fd))
        gp, _ = P._grad_hess(q + eps * d, 0.7, hessian=False)
        gm, _ = P._grad_hess(q - eps * d, 0.7, hessian=False)
        assert np.abs((gp - gm) / (2 * eps) - Hs @ d).max() < 1e-6 * np.abs(Hs @ d).max()


def test_bad_input_is_named():
    m = MeshTri.init_tensor(np.linspace(0, 2, 3), np.linspace(0, 1, 2))
    with pytest.raises(ParameterError, match="Poisson ratio"):
        Material(E, 0.5, H)
    with pytest.raises(ParameterError, match="model must be one of"):
        Material(E, NU, H, "hookean")
    P = PlaneProblem(m.p.T, m.t.T, Material(E, NU, H), order=1)
    d = P.dofs_where(lambda x, y: np.isclose(x, 2))
    P.add_body(Body("a", d, np.array([2.0, 0.5])))
    P.add_body(Body("b", d[:1], np.array([2.0, 0.5])))
    with pytest.raises(ParameterError, match=f"dof {d[0]} belongs to two rigid inclusions"):
        P.solve()


def test_compact_lattice_continuum_is_symmetric():
    """The continuum lattice (lc 1 mm, P1: a smoke run; P1 triangles lock in bending, 18.6 deg here against
    26.7 deg for P2 on a finer mesh) keeps the checkerboard's symmetry to the mesh's asymmetry: the four
    inner magnets turn by the same amount, neighbours opposite ways, and less than the others."""
    from magase.continuum.lattice import compact_rotation
    v, rec = compact_rotation(lc=1.0, order=1, steps=4)
    th = np.array(rec["rotations_deg"])
    inner = th[rec["inner"]]
    assert np.allclose(np.abs(inner), v, rtol=1e-3) and 10.0 < v < 30.0
    assert (np.sign(inner) > 0).sum() == 2  # two +, two -
    others = np.delete(np.abs(th), rec["inner"])
    assert np.abs(inner).max() < others.min()
