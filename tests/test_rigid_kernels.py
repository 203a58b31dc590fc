"""The compiled FixRigid.adjust_positions and in-place moment sync give the step-by-step numpy
results bit for bit (the numpy path is the code they replaced, kept for arrays the kernels refuse)."""
import numpy as np

from magase.constraints import FixRigid


def _bodies_and_state(seed):
    rng = np.random.default_rng(seed)
    n = 60
    body = np.full(n, -1, np.int64)
    body[5:15], body[20:32], body[40:47], body[50:58] = 0, 1, 2, 3
    ref = np.zeros((n, 3))
    ref[:, :2] = rng.normal(0.0, 3.0, (n, 2))
    masses = rng.uniform(0.5, 2.0, n)
    fix = FixRigid(body, ref, masses, dof={0: "free", 1: "x", 2: ((0.6, 0.8), True), 3: "fixed"})
    old = ref.copy()
    fix.bodies.place(old, fix.bodies.poses(ref)[0] + rng.normal(0, 1, (4, 2)), rng.normal(0, 1, 4))
    old[:, 2] = rng.normal(0.0, 1e-3, n)
    new = old + rng.normal(0.0, 0.05, (n, 3))
    mu = np.zeros((n, 3))
    mu[[6, 21, 41, 51]] = rng.normal(0.0, 1e-2, (4, 3))
    ang = rng.normal(0.0, 0.3, n)
    return fix, old, new, mu, ang


class _Atoms:  # what adjust_positions reads: positions and arrays
    def __init__(self, pos, mu, ang):
        self.positions = pos
        self.arrays = {"dipole": mu, "dipole_angle": ang}


def test_compiled_adjust_positions_equals_numpy_path_bit_for_bit():
    for seed in range(5):
        fix, old, new, mu, ang = _bodies_and_state(seed)
        a = _Atoms(old.copy(), mu.copy(), ang.copy())
        got = new.copy()
        fix.adjust_positions(a, got)  # compiled
        want = new.copy()
        turned = fix._adjust_positions_numpy(old.copy(), want)
        assert turned
        ref = {"dipole": mu.copy(), "dipole_angle": ang.copy()}
        _numpy_sync(fix.bodies, ref, want)
        assert np.array_equal(got, want)
        assert np.array_equal(a.arrays["dipole"], ref["dipole"])
        assert np.array_equal(a.arrays["dipole_angle"], ref["dipole_angle"])
        # the loose atoms are left as the caller set them, the bodies rigid, z kept
        loose = fix.bodies.body < 0
        assert np.array_equal(got[loose], new[loose])
        assert np.array_equal(got[~loose, 2], old[~loose, 2])


def _numpy_sync(bodies, arrays, positions):
    """sync_moments' copying path (what the in-place kernel replaced)."""
    from magase.rigid import turn_moments
    mu, ang = arrays["dipole"], arrays["dipole_angle"]
    _, th = bodies.poses(positions)
    out, new = mu.copy(), ang.copy()
    turn_moments(mu, bodies.order, bodies.body_of, th, ang, out, new)
    mu[...] = out
    ang[...] = new


def test_in_place_sync_equals_copying_sync():
    fix, old, new, mu, ang = _bodies_and_state(7)
    b = fix.bodies
    a = {"dipole": mu.copy(), "dipole_angle": ang.copy()}
    r = {"dipole": mu.copy(), "dipole_angle": ang.copy()}
    b.sync_moments(a, new)
    _numpy_sync(b, r, new)
    assert np.array_equal(a["dipole"], r["dipole"]) and np.array_equal(a["dipole_angle"], r["dipole_angle"])
    # a read-only or odd-typed moment array takes the copying path and gives the same
    ro = {"dipole": mu.astype(np.float32).astype(float), "dipole_angle": ang.copy().tolist()}
    ro["dipole_angle"] = np.asarray(ro["dipole_angle"])
    b.sync_moments(ro, new)
    assert np.allclose(ro["dipole"], r["dipole"], rtol=0, atol=1e-9)


def test_odd_position_arrays_take_the_numpy_path():
    fix, old, new, mu, ang = _bodies_and_state(3)
    a = _Atoms(old.copy(), mu.copy(), ang.copy())
    got = new.astype(np.float32)  # the kernel takes float64 only
    fix.adjust_positions(a, got)
    want = new.copy()
    fix._adjust_positions_numpy(old.copy(), want)
    assert np.allclose(got, want, rtol=0, atol=1e-5)


def test_fix_planar_compiled_and_numpy_paths_agree():
    from magase.constraints import FixPlanar
    rng = np.random.default_rng(0)
    old = rng.normal(size=(50, 3))
    fp = FixPlanar()
    a = _Atoms(old, None, None)
    for dtype in (np.float64, np.float32):  # float32: the numpy path
        new = rng.normal(size=(50, 3)).astype(dtype)
        want = new.copy()
        want[:, 2] = old[:, 2]
        fp.adjust_positions(a, new)
        assert np.array_equal(new, want)
        f = rng.normal(size=(50, 3)).astype(dtype)
        want = f.copy()
        want[:, 2] = 0.0
        fp.adjust_forces(a, f)
        assert np.array_equal(f, want)
        fp.adjust_momenta(a, f)
        assert np.array_equal(f, want)
