"""Node-on-segment contact (magase.calculators.segment_contact): derivatives, exclusions, no washboard."""
from __future__ import annotations

import numpy as np
import pytest

from magase.calculators.contact import Contact
from magase.calculators.segment_contact import SegmentContact, _grad_hess

from test_contact import disks, evaluate, fd_forces


def faces(n_lower=30, n_upper=20, s=0.2, gap=0.19, offset=0.0, bonded=True):
    """Two straight rows of boundary nodes (spacing s, contact radius s / 2) facing each other
    ``gap`` apart: the lower one longer by 5 spacings each side; edges between neighbours."""
    lower = np.c_[np.arange(n_lower) * s, np.zeros(n_lower)]
    upper = np.c_[(np.arange(n_upper) + 5) * s + offset, np.full(n_upper, gap)]
    pos = np.r_[lower, upper]
    edges = np.r_[np.c_[np.arange(n_lower - 1), np.arange(1, n_lower)],
                  n_lower + np.c_[np.arange(n_upper - 1), np.arange(1, n_upper)]]
    m = disks(pos, s / 2, bonds=edges if bonded else ())
    m.boundary_edges = edges
    return m, pos


def fd_hessian(term, pos, h=1e-6):
    n = len(pos)
    H = np.zeros((2 * n, 2 * n))
    for i in range(n):
        for k in range(2):
            p = pos.copy()
            p[i, k] += h
            fp = evaluate([term], p)[1]
            p[i, k] -= 2 * h
            fm = evaluate([term], p)[1]
            H[:, 2 * i + k] = -(fp - fm).ravel() / (2 * h)
    return H


def dense(term, pos, gauss_newton=False):
    from magase.calculators.base import State
    st = State(positions=np.ascontiguousarray(pos), dipoles=np.zeros((len(pos), 3)), velocities=None,
               forces=np.zeros((len(pos), 2)), torques=np.zeros(len(pos)), magnets=np.zeros(0, int))
    r, c, v = term.hessian(st, gauss_newton=gauss_newton)
    H = np.zeros((2 * len(pos), 2 * len(pos)))
    np.add.at(H, (r, c), v)
    return H


def test_distance_derivatives_in_every_branch():
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(300):
        pos = rng.normal(size=(3, 2))
        d, g, H = _grad_hess(pos, 0, 1, 2, True)
        e = pos[2] - pos[1]
        t = (pos[0] - pos[1]) @ e / (e @ e)
        seen.add("a" if t <= 0 else "b" if t >= 1 else "interior")
        x = pos.ravel()
        gn, Hn = np.zeros(6), np.zeros((6, 6))
        for i in range(6):
            dx = np.zeros(6)
            dx[i] = 1e-6
            dp, gp, _ = _grad_hess((x + dx).reshape(3, 2), 0, 1, 2, False)
            dm, gm, _ = _grad_hess((x - dx).reshape(3, 2), 0, 1, 2, False)
            gn[i], Hn[:, i] = (dp - dm) / 2e-6, (gp - gm) / 2e-6
        assert abs(d - min(np.linalg.norm(pos[0] - (pos[1] + np.clip(t, 0, 1) * e)), 1e300)) < 1e-12
        assert np.abs(g - gn).max() < 1e-6 and np.abs(H - Hn).max() < 1e-4 * max(1.0, np.abs(H).max())
    assert seen == {"a", "b", "interior"}


@pytest.mark.parametrize("offset", [0.0, 0.037, 0.1])
def test_forces_and_hessian_are_the_energy_derivatives(offset):
    m, pos = faces(gap=0.185, offset=offset)
    pos[:, 1] += 0.004 * np.sin(7.0 * pos[:, 0])  # uneven: nodes over edges and over vertices
    c = SegmentContact(50.0)
    c.bind(m)
    e, f = evaluate([c], pos)
    assert c.results()["contact_count"] > 30 and e > 0
    assert np.abs(f - fd_forces([c], pos)).max() < 1e-6 * np.abs(f).max()
    assert np.abs(f.sum(0)).max() < 1e-12 * np.abs(f).max()  # internal: no net force
    H = dense(c, pos)
    assert np.abs(H - fd_hessian(c, pos)).max() < 1e-5 * np.abs(H).max()


def test_no_washboard_where_disks_have_one():
    """Faces sliding over each other at a fixed gap: the disks' energy comes and goes with the
    registry, the segments' stays (only the upper face's ends change what they overlap)."""
    def energies(term):
        out = []
        for offset in np.linspace(0, 0.2, 21):
            m, pos = faces(gap=0.19, offset=offset)
            t = term()
            t.bind(m)
            out.append(evaluate([t], pos)[0])
        return np.array(out)
    seg, disk = energies(lambda: SegmentContact(50.0)), energies(lambda: Contact(50.0))
    assert disk.min() < 0.2 * disk.max()  # out of registry the disks hardly touch
    assert seg.min() > 0 and np.ptp(seg) < 0.06 * seg.mean()  # one node's worth of 39, at the ends
    # two faces in registry carry what the disks carry: each node pair k delta, shared by both nodes
    m, pos = faces(gap=0.19)
    s, d = SegmentContact(50.0), Contact(50.0)
    s.bind(m)
    d.bind(m)
    f_seg, f_disk = evaluate([s], pos)[1], evaluate([d], pos)[1]
    upper = slice(30, 50)
    assert abs(f_seg[upper, 1].sum() - f_disk[upper, 1].sum()) < 0.1 * f_disk[upper, 1].sum()


def test_a_nodes_own_edges_and_its_neighbours_do_not_push_it():
    """A corner of 75 degrees: node 0 is 0.97 of its stand-off from the edge (1, 2) beyond its
    neighbour 1 (no disk of 2 reaches it), which does not push it while 0 and 1 are bonded."""
    s, a = 0.2, np.radians(75)
    u = np.array([np.cos(a), np.sin(a)])
    pos = np.array([[s, 0.0], [0.0, 0.0], s * u, 2 * s * u])
    edges = np.c_[np.arange(3), np.arange(1, 4)]
    for bonded, touching in ((True, False), (False, True)):
        m = disks(pos, s / 2, bonds=edges if bonded else ())
        m.boundary_edges = edges
        c, d = SegmentContact(50.0), Contact(50.0)
        c.bind(m)
        d.bind(m)
        assert (evaluate([c], pos)[0] > 0) == touching
        assert evaluate([d], pos)[0] == 0  # the disks never reach across the corner


def test_bad_input_names_what_is_missing():
    from magase.errors import ParameterError
    m, _ = faces()
    m.boundary_edges = np.zeros((0, 2), int)
    with pytest.raises(ParameterError, match="boundary edges"):
        SegmentContact(50.0).bind(m)


@pytest.mark.parametrize("where", ["wedge", "edge"])
def test_a_convex_vertex_counts_once(where):
    """A node over a face bent by 20 degrees (convex): both edges at the vertex reach it, the
    vertex's subtraction leaves one overlap, to the nearest point of the face."""
    s, bend = 0.2, np.radians(20)
    left = np.array([-np.cos(bend / 2), -np.sin(bend / 2)])  # the face falls away either side of (0, 0)
    right = np.array([np.cos(bend / 2), -np.sin(bend / 2)])
    face = np.array([2 * s * left, s * left, [0.0, 0.0], s * right, 2 * s * right])
    node = np.array([0.0, 0.19]) if where == "wedge" else 0.03 * right + 0.19 * np.array([-right[1], right[0]])
    pos = np.r_[face, [node]]
    m = disks(pos, s / 2, bonds=np.c_[np.arange(4), np.arange(1, 5)])
    m.boundary_edges = np.c_[np.arange(4), np.arange(1, 5)]
    c = SegmentContact(50.0)
    c.bind(m)
    e, _ = evaluate([c], pos)
    d = np.linalg.norm(node) if where == "wedge" else 0.19
    assert e == pytest.approx(0.5 * 25.0 * (0.2 - d) ** 2, rel=1e-9)


def test_step_prediction_sees_node_edge_contacts_about_to_close():
    """The Newton step's contact prediction (solvers.contact_model) lists a node and an edge apart now
    but overlapping at the trial, with the gap and the distance's rate of the linearization."""
    from types import SimpleNamespace

    from magase.solvers.contact_model import ClosingContacts
    m, now = faces(gap=0.23)
    c = SegmentContact(50.0)
    c.bind(m)
    assert evaluate([c], now)[0] == 0  # apart now
    trial = now.copy()
    trial[30:, 1] -= 0.05  # the upper face 0.02 mm into contact
    got = ClosingContacts(SimpleNamespace(terms=[c])).closing(now, trial, set())
    assert len(got) >= 39  # each node of both faces against an edge (its nearest, at least)
    for key, k, gap, rows, rate in got:
        assert k == 25.0 and gap == pytest.approx(0.2 - 0.23)
        q = key[0]
        assert rows[:2] == [2 * q, 2 * q + 1] and abs(abs(rate[1]) - 1.0) < 1e-12  # the faces' normal
    assert not ClosingContacts(SimpleNamespace(terms=[c])).closing(now, trial, {g[0] for g in got})


@pytest.mark.parametrize("term", [Contact, SegmentContact])
def test_gauss_newton_part_is_positive_semidefinite(term):
    """Pressed faces (uneven: nodes over edges and over vertices): the Gauss-Newton Hessian the
    Newton step falls back on where H is indefinite (solvers/exact.py) is positive semidefinite,
    and differs from H here. For the disks what it drops is negative semidefinite (a pressed pair's
    stiffness across its normal); for the segments it is indefinite (an edge's distance curves with
    the edge's ends, a vertex's subtracted term curves the other way)."""
    m, pos = faces(gap=0.17, offset=0.037)
    pos[:, 1] += 0.004 * np.sin(7.0 * pos[:, 0])
    c = term(50.0)
    c.bind(m)
    evaluate([c], pos)
    H, G = dense(c, pos), dense(c, pos, gauss_newton=True)
    scale = np.abs(H).max()
    assert np.linalg.eigvalsh(G).min() > -1e-9 * scale
    dropped = np.linalg.eigvalsh(H - G)
    assert dropped.min() < -1e-3 * scale
    if term is Contact:
        assert dropped.max() < 1e-9 * scale
