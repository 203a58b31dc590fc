"""Tiny models for the protocol, solver and CLI tests (no gmsh: built from arrays)."""
from __future__ import annotations

import numpy as np

from magase import Elastic, Grip, Mesh, Model
from magase.calculators import MagnetoMechanical, UniformField

# pinwheel: a magnet body (4 atoms + site) turns about its fixed centre, held by 4
# springs tangent to the body running to a fixed frame: a torsional spring.
BODY = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
ANCHOR = np.array([[1.0, -2.0], [2.0, 1.0], [-1.0, 2.0], [-2.0, -1.0]])
K_SPRING = 0.1  # N/mm
MOMENT = 0.01  # A m^2, along +x at rest


def pinwheel_model():
    pos = np.vstack([BODY, [[0.0, 0.0]], ANCHOR])
    n = len(pos)
    body = np.array([0] * 5 + [1] * 4)
    dip = np.zeros((n, 3))
    dip[4, 0] = MOMENT
    bonds = np.array([[i, 5 + i] for i in range(4)])
    r0 = np.linalg.norm(BODY - ANCHOR, axis=1)
    return Model(positions=pos, masses=np.full(n, 1e-3), body=body, bonds=bonds,
                 bond_k=np.full(4, K_SPRING), bond_r0=r0, dipole=dip, body_names=["magnet", "frame"],
                 body_dof={"magnet": "rotate", "frame": "fixed"})


def pinwheel_atoms(B=(0.0, 0.0, 0.0)):
    model = pinwheel_model()
    atoms = model.to_atoms()
    atoms.calc = MagnetoMechanical(model, terms=("springs",), field=UniformField(B))
    return model, atoms


def pinwheel_energy(theta, B_mT, field_deg=90.0):
    """Independent energy (mJ) of the pinwheel at body angle theta (rad): springs - m.B."""
    c, s = np.cos(theta), np.sin(theta)
    p = BODY @ np.array([[c, s], [-s, c]])
    r = np.linalg.norm(p - ANCHOR, axis=1)
    r0 = np.linalg.norm(BODY - ANCHOR, axis=1)
    phi = np.radians(field_deg)
    return K_SPRING * ((r - r0) ** 2).sum() - MOMENT * B_mT * np.cos(theta - phi)


def pinwheel_angle(B_mT, field_deg=90.0, start_deg=0.0):
    """Equilibrium angle (deg) of the independent energy: the local minimum reached from ``start_deg``."""
    from scipy.optimize import minimize
    res = minimize(lambda t: pinwheel_energy(t[0], B_mT, field_deg), [np.radians(start_deg)], method="BFGS",
                   options={"gtol": 1e-14})
    return float(np.degrees(res.x[0]))


def strip_arrays(nx=13, ny=3, dx=1.0):
    """(points (nx ny, 2), triangles) of a regular triangulated strip along x, spacing dx mm."""
    x, y = np.meshgrid(np.arange(nx) * dx, np.arange(ny) * dx * np.sqrt(3) / 2)
    x = x + (np.arange(ny)[:, None] % 2) * dx / 2
    tri = []
    for j in range(ny - 1):
        for i in range(nx - 1):
            a, b, c, d = j * nx + i, j * nx + i + 1, (j + 1) * nx + i, (j + 1) * nx + i + 1
            tri += [[a, b, c], [b, d, c]] if j % 2 == 0 else [[a, b, d], [a, d, c]]
    return np.c_[x.ravel(), y.ravel()], np.array(tri)


def strip_model(nx=13, ny=3, dx=1.0, E=10.0, h=1.0):
    """Regular triangulated strip (nx x ny nodes, spacing dx mm), elastic only, along x."""
    pts, tri = strip_arrays(nx, ny, dx)
    mesh = Mesh.from_arrays(pts, tri, groups={"ela": 1})
    return Model.from_mesh(mesh, {"ela": Elastic(E=E, thickness=h)})


def clamped_strip(direction=None, **kw):
    """Strip with its left end clamped and its right end gripped (moved by the protocols)."""
    model = strip_model(**kw)
    atoms = model.to_atoms()
    x = model.positions[:, 0]
    left = Grip(np.flatnonzero(x < x.min() + 0.6), name="left").attach(atoms)
    right = Grip(np.flatnonzero(x > x.max() - 0.6), name="right", direction=direction).attach(atoms)
    atoms.calc = MagnetoMechanical(model, terms=("springs",))
    return model, atoms, left, right


def condensed_stiffness(atoms, held, moved, direction, h=1e-6):
    """Independent linear stiffness (N/mm) of the network when the ``moved`` nodes translate along
    ``direction`` and the ``held`` ones are clamped: central finite differences of the
    calculator's forces, then static condensation of the free nodes."""
    n = len(atoms)
    free = np.setdiff1d(np.arange(n), np.r_[held, moved])
    x0 = atoms.positions.copy()

    def f_of(dx):
        a = atoms.copy()
        a.set_constraint()
        a.calc = atoms.calc
        a.positions = x0 + dx
        return a.get_forces(apply_constraint=False)[:, :2].ravel()

    cols = [2 * i + c for i in free for c in (0, 1)]
    d = np.zeros((n, 3))
    u = np.zeros((n, 3))
    u[moved, :2] = direction
    Kff = np.zeros((len(cols), len(cols)))
    for k, col in enumerate(cols):
        d[:] = 0
        d[col // 2, col % 2] = h
        Kff[:, k] = -(f_of(d) - f_of(-d))[cols] / (2 * h)
    Kfu = -(f_of(h * u) - f_of(-h * u)) / (2 * h)
    uf = np.linalg.solve(Kff, -Kfu[cols])
    dd = u.copy()
    dd[free, :2] += uf.reshape(-1, 2)
    f = -(f_of(h * dd) - f_of(-h * dd)) / (2 * h)
    # reaction the grip applies = force needed on the moved nodes, along direction
    return float((f.reshape(-1, 2)[moved] @ np.asarray(direction, float)).sum())


def record_start_kinds(monkeypatch):
    """Wrap PathFollower._start; the list returned fills with each start's kind (secant, linear,
    stretch or plain) as the follower makes them."""
    from magase.protocols import branches
    kinds = []
    real = branches.PathFollower._start

    def start(self, value, e_moved, base=None):
        got = real(self, value, e_moved, base)
        kinds.append(got[1][0])
        return got
    monkeypatch.setattr(branches.PathFollower, "_start", start)
    return kinds
