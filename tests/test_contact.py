"""Contact between boundary nodes: forces, neighbour lists, dynamics, dissipation, bad inputs."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from magase.calculators.base import State
from magase.calculators.contact import Contact
from magase.calculators.neighbors import VerletList, brute_force_pairs, cell_list_pairs
from magase.calculators.walls import HarmonicWall
from magase.errors import MissingGroupError, NonFiniteError, ParameterError


def disks(pos, radius, body=None, part=None, part_names=None, bonds=(), triangles=(), masses=None):
    """A stand-in for magase.model.Model with what contact reads (docs/contract.md)."""
    n = len(pos)
    return SimpleNamespace(
        positions=np.asarray(pos, float), radius=np.broadcast_to(np.asarray(radius, float), (n,)).copy(),
        body=np.full(n, -1) if body is None else np.asarray(body), boundary=np.ones(n, bool),
        part=np.zeros(n, int) if part is None else np.asarray(part),
        part_names={0: "ela"} if part_names is None else part_names, body_names=[],
        bonds=np.asarray(bonds, int).reshape(-1, 2), triangles=np.asarray(triangles, int).reshape(-1, 3),
        masses=np.full(n, 1e-3) if masses is None else np.asarray(masses, float))


def evaluate(terms, pos, vel=None):
    pos = np.ascontiguousarray(pos, float)
    state = State(positions=pos, dipoles=np.zeros((len(pos), 3)), velocities=vel,
                  forces=np.zeros((len(pos), 2)), torques=np.zeros(len(pos)), magnets=np.zeros(0, int))
    e = sum(t.compute(state) for t in terms)
    return e, state.forces


def fd_forces(terms, pos, h=1e-6):
    out = np.zeros_like(pos)
    for i in range(len(pos)):
        for k in range(2):
            p = pos.copy()
            p[i, k] += h
            ep = evaluate(terms, p)[0]
            p[i, k] -= 2 * h
            em = evaluate(terms, p)[0]
            out[i, k] = -(ep - em) / (2 * h)
    return out


def cluster(n=30, box=4.0, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(0, box, (n, 2)), rng.uniform(0.3, 0.6, n)


# ---------------------------------------------------------------- forces
def test_forces_are_minus_energy_gradient():
    pos, rad = cluster()
    c = Contact(7.0)
    c.bind(disks(pos, rad))
    e, f = evaluate([c], pos)
    assert c.results()["contact_count"] > 20  # many overlaps, so the check means something
    assert np.abs(f - fd_forces([c], pos)).max() < 1e-6 * np.abs(f).max()
    assert np.abs(f.sum(0)).max() < 1e-12 * np.abs(f).max()  # internal: no net force


def test_closed_form_pair():
    c = Contact(4.0)
    c.bind(disks([[0, 0], [0.7, 0]], [0.5, 0.4]))
    e, f = evaluate([c], np.array([[0.0, 0.0], [0.7, 0.0]]))
    assert e == pytest.approx(0.5 * 4.0 * 0.2**2, rel=1e-12)
    assert f[0] == pytest.approx([-4.0 * 0.2, 0.0], rel=1e-12)
    assert f[1] == pytest.approx([4.0 * 0.2, 0.0], rel=1e-12)


@pytest.mark.parametrize("eps", [1e-3, 1e-5, 1e-7])
def test_continuous_at_contact_onset(eps):
    k, s = 9.0, 1.0
    c = Contact(k)
    c.bind(disks([[0, 0], [1, 0]], 0.5))
    for d, touching in ((s - eps, True), (s + eps, False)):
        e, f = evaluate([c], np.array([[0.0, 0.0], [d, 0.0]]))
        assert np.hypot(*f[1]) == pytest.approx(k * eps if touching else 0.0, rel=1e-6, abs=1e-300)
        assert e == pytest.approx(0.5 * k * eps**2 if touching else 0.0, rel=1e-6, abs=1e-300)
    # central differences straddling the onset match the force to O(k h)
    h = 1e-4
    for d in (s - h / 2, s, s + h / 2):
        pos = np.array([[0.0, 0.0], [d, 0.0]])
        f = evaluate([c], pos)[1]
        assert abs(f[1, 0] - fd_forces([c], pos, h)[1, 0]) < k * h


def test_exclusions_body_bond_triangle_and_sets():
    # six overlapping nodes: 0-1 bonded, 2-3 share a triangle, 4-5 one rigid body
    pos = np.array([[0, 0], [0.5, 0], [0, 3], [0.5, 3], [0, 6], [0.5, 6]], float)
    m = disks(pos, 0.5, body=[-1, -1, -1, -1, 0, 0], bonds=[[0, 1]], triangles=[[2, 3, 4]])
    c = Contact(5.0)
    c.bind(m)
    e, f = evaluate([c], pos)
    assert e == 0.0 and not f.any()
    # the same nodes with nothing shared do touch (the exclusions above are what stopped them)
    c2 = Contact(5.0)
    c2.bind(disks(pos, 0.5))
    assert evaluate([c2], pos)[0] > 0 and c2.results()["contact_count"] == 3


def test_only_listed_sets_touch():
    # nodes 0, 1 of part "C1"; 2 of part "ela" overlaps both; only case-case counts (S1)
    pos = np.array([[0, 0], [0.6, 0], [0.3, 0.3]], float)
    m = disks(pos, 0.5, part=[1, 2, 0], part_names={0: "ela", 1: "C1", 2: "C2"})
    c = Contact({("case", "case"): 3.0}, groups={"case": ["C1", "C2"], "ela": "ela"})
    c.bind(m)
    e, f = evaluate([c], pos)
    assert c.results()["contact_count"] == 1
    assert e == pytest.approx(0.5 * 3.0 * 0.4**2) and f[2].tolist() == [0.0, 0.0]
    # stiffness per pair of sets
    c = Contact({("case", "case"): 3.0, ("case", "ela"): 30.0}, groups={"case": ["C1", "C2"], "ela": [2]})
    c.bind(m)
    e = evaluate([c], pos)[0]
    d = np.hypot(0.3, 0.3)
    assert e == pytest.approx(0.5 * 3.0 * 0.4**2 + 2 * 0.5 * 30.0 * (1 - d) ** 2, rel=1e-12)


# ---------------------------------------------------------------- neighbour search
@settings(derandomize=True, max_examples=60, deadline=None)
@given(st.integers(0, 2**31), st.integers(0, 150), st.floats(0.5, 20.0), st.integers(1, 3),
       st.floats(0.0, 0.5), st.booleans())
def test_cell_list_equals_brute_force(seed, m, box, nsets, skin, outlier):
    rng = np.random.default_rng(seed)
    n = m + 5
    pos = rng.uniform(0, box, (n, 2))
    if outlier and m:
        pos[rng.integers(n)] = [1e4, -3e3]  # a node far away must not make a huge grid
    idx = np.sort(rng.choice(n, m, replace=False)).astype(np.int64)
    rad = rng.uniform(0.05, 0.6, m)
    setid = rng.integers(0, nsets, m).astype(np.int64)
    allow = rng.random((nsets, nsets)) < 0.7
    allow = allow | allow.T
    body = np.where(rng.random(m) < 0.3, rng.integers(0, 3, m), -1).astype(np.int64)
    excl_pairs = rng.integers(0, max(m, 1), (m // 2, 2))
    vl = VerletList(idx, rad, setid, allow, body, excl_pairs, skin=skin + 1e-3)
    args = (pos, idx, rad, setid, allow, body, vl.excl, skin + 1e-3)
    fast, slow = cell_list_pairs(*args), brute_force_pairs(*args)
    key = lambda p: sorted(map(tuple, p.tolist()))  # noqa: E731
    assert key(fast) == key(slow)
    assert (fast[:, 0] < fast[:, 1]).all()


def test_verlet_list_never_misses_a_contact():
    # a random walk: at every step the skin list gives exactly the brute-force contact forces
    pos, rad = cluster(60, 6.0, seed=4)
    m = disks(pos, rad)
    c = Contact(2.0, skin=0.1)
    c.bind(m)
    ref = Contact(2.0)
    ref.bind(m)
    rng = np.random.default_rng(5)
    x = pos.copy()
    for _ in range(200):
        x += rng.normal(0, 0.01, x.shape)
        e, f = evaluate([c], x)
        ref.nlist.pairs = brute_force_pairs(x, ref.idx, ref.rad, ref.setid, ref.kmat > 0,
                                            ref.nlist.body, ref.nlist.excl, 0.0)
        ref.nlist._ref = x[ref.idx].copy()  # keep it from rebuilding: its pairs are exact
        e0, f0 = evaluate([ref], x)
        assert e == pytest.approx(e0, rel=1e-12, abs=1e-300) and np.allclose(f, f0, rtol=0, atol=1e-14)
    assert 3 <= c.nlist.n_builds < 100  # rebuilt on its own, but not every step


def test_rebuild_after_half_skin():
    c = Contact(1.0, skin=0.2)
    pos = np.array([[0.0, 0.0], [3.0, 0.0]])
    c.bind(disks(pos, 0.5))
    evaluate([c], pos)
    evaluate([c], pos + [[0.099, 0.0], [0.0, 0.0]])
    assert c.nlist.n_builds == 1
    evaluate([c], pos + [[0.101, 0.0], [0.0, 0.0]])
    assert c.nlist.n_builds == 2


# ---------------------------------------------------------------- dynamics
def _box_of_disks(seed=3, n=4):
    rng = np.random.default_rng(seed)
    g = np.stack(np.meshgrid(np.arange(n), np.arange(n)), -1).reshape(-1, 2) * 1.2 + 0.6
    pos = g + rng.uniform(-0.05, 0.05, g.shape)
    rad = rng.uniform(0.4, 0.55, len(g))
    L = n * 1.2
    walls = [HarmonicWall((0, 0), (1, 0), 10.0, name="w1"), HarmonicWall((L, 0), (-1, 0), 10.0, name="w2"),
             HarmonicWall((0, 0), (0, 1), 10.0, name="w3"), HarmonicWall((0, L), (0, -1), 10.0, name="w4")]
    return pos, rad, rng.normal(0, 1.0, pos.shape), walls


def velocity_verlet(terms, pos, vel, mass, dt, steps, with_vel=False):
    x, v = pos.copy(), vel.copy()
    e, f = evaluate(terms, x, v if with_vel else None)
    energies, contacts = [], 0
    for _ in range(steps):
        v += 0.5 * dt * f / mass[:, None]
        x += dt * v
        e, f = evaluate(terms, x, v if with_vel else None)
        v += 0.5 * dt * f / mass[:, None]
        energies.append(e + 0.5 * (mass[:, None] * v * v).sum())
        contacts += terms[0].results()["contact_count"]
    return x, v, np.array(energies), contacts


def test_velocity_verlet_conserves_energy_with_conservative_contact():
    pos, rad, vel, walls = _box_of_disks()
    mass = np.full(len(pos), 1e-3)
    drift = []
    for dt in (1e-3, 5e-4, 2.5e-4):  # contact time pi sqrt(m_eff / k) = 0.022 ms
        c = Contact(10.0)
        for t in [c] + walls:
            t.bind(disks(pos, rad, masses=mass))
        _, _, E, contacts = velocity_verlet([c] + walls, pos, vel, mass, dt, int(round(0.5 / dt)))
        assert contacts * dt > 0.05  # disks spent real time in contact
        drift.append(np.abs(E - E[0]).max() / E[0])
    # second order: halving dt cuts the error about fourfold
    assert drift[0] / drift[1] > 2.5 and drift[1] / drift[2] > 2.5
    assert drift[2] < 1e-4


def _collide(offset, **kw):
    """Two disks meeting at 2 mm/ms, centres ``offset`` mm apart across the line of motion."""
    pos = np.array([[0.0, 0.0], [1.2, offset]])
    vel = np.array([[1.0, 0.0], [-1.0, 0.0]])
    mass = np.array([1e-3, 1e-3])
    c = Contact(10.0, **kw)
    c.bind(disks(pos, 0.5, masses=mass))
    x, v, E, contacts = velocity_verlet([c], pos, vel, mass, 2e-4, 2500, with_vel=True)
    assert contacts > 0 and c.results()["contact_count"] == 0  # they hit and separated
    return v, 0.5 * (mass[:, None] * vel**2).sum(), 0.5 * (mass[:, None] * v**2).sum(), mass


def test_normal_damping_dissipates():
    _, ke0, ke1, _ = _collide(0.0)
    assert ke1 == pytest.approx(ke0, rel=1e-3)  # no damping: elastic
    v, ke0, ke1, mass = _collide(0.0, damping=20.0)
    # 7 % of critical damping: restitution^2 = exp(-2 pi z / sqrt(1 - z^2)) = 0.64 for a linear
    # damper; the never-attractive normal force ends the contact a little early (0.656)
    assert 0.62 < ke1 / ke0 < 0.70
    assert np.abs((mass[:, None] * v).sum(0)).max() < 1e-12  # momentum is still conserved


def test_friction_dissipates_tangential_motion():
    v_free, ke0, ke_free, _ = _collide(0.6)
    v, ke0, ke1, mass = _collide(0.6, tangential_stiffness=10.0, friction=0.5)
    assert ke_free == pytest.approx(ke0, rel=1e-3)
    assert ke1 < 0.9 * ke0
    assert np.abs((mass[:, None] * v).sum(0)).max() < 1e-12
    # friction turned the pair: the y velocities differ from the frictionless bounce
    assert abs(v[0, 1] - v_free[0, 1]) > 1e-3


def test_friction_stick_slip_and_history():
    k, kt, mu = 10.0, 4.0, 0.3
    c = Contact(k, tangential_stiffness=kt, friction=mu)
    pos = np.array([[0.0, 0.0], [0.0, 0.9]])  # overlap 0.1, normal along y
    c.bind(disks(pos, 0.5))
    evaluate([c], pos)  # starts the contact: no history yet
    fn = k * 0.1
    # stick: a small tangential shift of node 1 is resisted by the spring k_t u
    u = 0.2 * mu * fn / kt
    p = pos + [[0, 0], [u, 0]]
    f = evaluate([c], p)[1]
    d = np.hypot(u, 0.9)
    t = np.array([0.9, -u]) / d  # the contact's tangent, perpendicular to the line of centres
    assert f[1] @ t == pytest.approx(-kt * u * 0.9 / d, rel=1e-9)  # opposes the shift
    # the same positions again: no new history, the same forces
    assert np.array_equal(evaluate([c], p)[1], f)
    # the history survives a rebuild of the neighbour list
    c.nlist.invalidate()
    assert np.allclose(evaluate([c], p)[1], f, rtol=1e-14, atol=0)
    # slip: a large shift is capped at mu F_n
    p2 = pos + [[0, 0], [5 * mu * fn / kt, 0]]
    f2 = evaluate([c], p2)[1]
    dd = np.linalg.norm(p2[1] - p2[0])
    n = (p2[1] - p2[0]) / dd
    fn2 = k * (1 - dd)
    assert np.hypot(*(f2[1] - (f2[1] @ n) * n)) == pytest.approx(mu * fn2, rel=1e-9)
    # and the contact opening resets the history
    evaluate([c], pos + [[0, 0], [0, 0.5]])
    f3 = evaluate([c], pos)[1]
    assert abs(f3[1, 0]) < 1e-15


def test_dissipation_off_for_minimization_is_conservative():
    pos, rad = cluster(seed=2)
    c = Contact(7.0, damping=5.0, tangential_stiffness=7.0, friction=0.5)
    c.bind(disks(pos, rad))
    assert c.needs_velocities
    c.dissipative = False
    assert not c.needs_velocities and c.parameters()["dissipative"] is False
    f = evaluate([c], pos)[1]
    assert np.abs(f - fd_forces([c], pos)).max() < 1e-6 * np.abs(f).max()


# ---------------------------------------------------------------- bad inputs
def test_bad_inputs_raise_named_errors():
    m = disks([[0, 0], [1, 0], [2, 0]], [0.5, 0.0, 0.5])
    with pytest.raises(ParameterError, match=r"stiffness.*-1"):
        Contact(-1.0)
    with pytest.raises(ParameterError, match=r"\('a', 'b'\)"):
        Contact({("a", "b"): -2.0})
    with pytest.raises(ParameterError, match="friction"):
        Contact(1.0, friction=-0.1)
    with pytest.raises(ParameterError, match=r"node 1 .*radius 0\.0"):
        Contact(1.0, groups={"x": [0, 1]}).bind(m)
    with pytest.raises(ParameterError, match=r"node 2 has contact radius -1"):
        Contact(1.0, radius=np.array([0.5, 0.5, -1.0])).bind(m)
    with pytest.raises(ParameterError, match="no node has a contact radius"):
        Contact(1.0, radius=0.0).bind(m)
    with pytest.raises(ParameterError, match=r"node 0 is in sets 'a'.*'b'"):
        Contact(1.0, groups={"a": [0], "b": [0, 2]}).bind(m)
    with pytest.raises(ParameterError, match=r"set 'c'"):
        Contact({("a", "c"): 1.0}, groups={"a": [0], "b": [2]}).bind(m)
    with pytest.raises(MissingGroupError, match="ela"):
        Contact(1.0, groups={"a": "case"}).bind(m)
    c = Contact(1.0)
    c.bind(m)
    with pytest.raises(NonFiniteError, match="atom 2"):
        evaluate([c], np.array([[0, 0], [1, 0], [np.nan, 0]]))


# ---------------------------------------------------------------- with the core model
def _two_frames(side=5.0, hole=1.6, gap=1.2, magnet_d=1.2, lc=0.7):
    """Two soft square frames (a hole each, a disk magnet each) side by side along x."""
    gmsh = pytest.importorskip("gmsh", reason="gmsh (a core dependency) is not importable")
    from magase import Mesh

    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        occ = gmsh.model.occ
        for x0 in (-gap / 2 - side, gap / 2):
            sq = occ.addRectangle(x0, -side / 2, 0, side, side)
            occ.cut([(2, sq)], [(2, occ.addDisk(x0 + side / 2, side / 4, 0, hole / 2, hole / 2))])
            sq = occ.getEntities(2)[-1][1]
            occ.fragment([(2, sq)], [(2, occ.addDisk(x0 + side / 2, -side / 4, 0, magnet_d / 2, magnet_d / 2))])
        occ.synchronize()
        groups = {"ela1": [], "ela2": [], "M1": [], "M2": []}
        for _, tag in gmsh.model.getEntities(2):
            x = occ.getCenterOfMass(2, tag)[0]
            magnet = abs(occ.getMass(2, tag) - np.pi * magnet_d**2 / 4) < 1e-6
            groups[("M" if magnet else "ela") + ("1" if x < 0 else "2")].append(tag)
        for k, (name, tags) in enumerate(groups.items()):
            gmsh.model.addPhysicalGroup(2, tags, k + 1, name=name)
        gmsh.option.setNumber("Mesh.MeshSizeMax", lc)
        gmsh.option.setNumber("Mesh.MeshSizeMin", lc / 3)
        gmsh.model.mesh.generate(2)
        return Mesh.from_gmsh()
    finally:
        gmsh.finalize()


def _inside(points, pos, tris):
    """Which points lie strictly inside any of the triangles (positions pos)."""
    a, b, c = pos[tris[:, 0]], pos[tris[:, 1]], pos[tris[:, 2]]

    def cross(o, p, q):
        return (p[..., 0] - o[..., 0]) * (q[..., 1] - o[..., 1]) - (p[..., 1] - o[..., 1]) * (q[..., 0] - o[..., 0])

    x = points[:, None, :]
    s1, s2, s3 = cross(a, b, x), cross(b, c, x), cross(c, a, x)
    return (((s1 > 0) & (s2 > 0) & (s3 > 0)) | ((s1 < 0) & (s2 < 0) & (s3 < 0))).any(1)


def test_two_frames_attract_and_rest_in_contact():
    from ase.optimize import LBFGS

    from magase import Elastic, Magnet, Model
    from magase.calculators import MagnetoMechanical

    mats = {"ela1": Elastic(E=3.0, thickness=1.5), "ela2": Elastic(E=3.0, thickness=1.5),
            "M1": Magnet("left", 1.5, moment=5e-3), "M2": Magnet("right", 1.5, moment=5e-3)}
    model = Model.from_mesh(_two_frames(), mats)
    contact = Contact({("a", "b"): 20.0}, groups={"a": "ela1", "b": "ela2"})
    atoms = model.to_atoms()
    atoms.calc = MagnetoMechanical(model, terms=("springs", "dipoles", contact))
    side = {name: np.flatnonzero(np.isin(model.part, [i for i, n in model.part_names.items() if n == name]))
            for name in ("ela1", "ela2")}
    gap0 = atoms.positions[side["ela2"], 0].min() - atoms.positions[side["ela1"], 0].max()
    assert LBFGS(atoms, maxstep=0.05, alpha=10.0, logfile=None).run(fmax=1e-5, steps=1000)
    pos = atoms.positions[:, :2]
    gap = pos[side["ela2"], 0].min() - pos[side["ela1"], 0].max()
    assert gap < gap0 - 0.4  # the magnets pulled the frames together ...
    res = atoms.calc.results
    assert res["contact_count"] >= 2 and res["term_energies"]["contact"] > 0  # ... into contact
    assert res["contact_max_overlap"] < 0.01 * model.radius.max()
    # at rest: the net force on each frame vanishes (contact balances the attraction)
    f = atoms.get_forces(apply_constraint=False)[:, :2]
    for name in side:
        body = np.isin(np.arange(len(pos)), side[name]) | (model.body == (0 if name == "ela1" else 1))
        assert np.abs(f[body].sum(0)).max() < 1e-4
    # no boundary node of one frame inside the other's triangles
    for me, other in (("ela1", "ela2"), ("ela2", "ela1")):
        mine = side[me][model.boundary[side[me]]]
        tris = model.triangles[np.isin(model.triangles, side[other]).all(1)]
        assert len(tris) > 50 and not _inside(pos[mine], pos, tris).any()
        # the detector does see nodes pushed 0.2 mm into the other frame
        shifted = pos[mine] + (gap + 0.2) * np.array([1.0 if me == "ela1" else -1.0, 0.0])
        assert _inside(shifted, pos, tris).any()
