"""S4 chain set-up: the model with its magnets pre-stretched, pins, terms, and the settle.

* :func:`chain_model`: :func:`magase.structures.phase_chain` (published or
  builder arrangement) with :func:`~magase.structures.chain.prestretch`: the
  magnets enlarged from the hole's 2.90 mm to their 3.10 mm, the elastomer's
  rest lengths unchanged (the deck pushes the hole's rim out with a soft
  potential, then locks the magnets rigid; here the rigid shapes are
  enlarged and the elastomer relaxes around them).
* :func:`chain_atoms`: the atoms with the lower pin held and the upper pin
  free along the chain (as the deck's relax stage), springs + dipoles +
  frictionless contact between boundary nodes (the deck's normal stiffness).
* :func:`settle`: relax the pre-stretched chain. The settle moves the chain
  far from its meshed shape (the squares rotate under the magnets' torques),
  which on the published mesh took Newton about 200 steps; it is done on a
  coarse mesh first (``coarse_lc``) and carried over
  (:func:`magase.solvers.prolong.prolong`), leaving the fine mesh a short
  correction.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .. import units
from ..calculators import Contact, Dipoles, Springs
from ..calculators.segment_contact import SegmentContact
from ..errors import ParameterError
from ..grips import Grip
from ..jumps import expected as expected_jump
from ..solvers import relax
from ..solvers.prolong import prolong
from ..structures import phase_chain
from ..structures.chain import prestretch
from .solve import make_calc

# the decks' granular normal stiffness kn (dyn/cm): 1e8 for Q = 1, -0.5, -1, 1e7 for Q = 0, 0.5
DECK_KN_DYN_PER_CM = {1.0: 1e8, 0.5: 1e7, 0.0: 1e7, -0.5: 1e8, -1.0: 1e8}
DECK_L0_MM = 113.8  # the decks' end-magnet distance L0 (11.38 cm) in strain = d / L0 - 1
DECK_CUTOFF_MM = 24.0  # the decks' dipole cutoff (2.4 cm; Q = 0 has none: no moments)
GROUPS = ("Magnet 1", "Magnet 2", "Magnet 3", "Magnet 4")  # UR, UL, LL, LR


@dataclass
class Chain:
    """A chain ready to load. magnets: (cells, 4) FixRigid body indices, columns UR, UL, LL, LR."""
    model: object
    atoms: object
    fix: object
    lower: int
    upper: int
    magnets: np.ndarray
    cells: int

    def magnet_centres(self):
        c, th = self.fix.poses(self.atoms)
        return c[self.magnets], th[self.magnets]

    def end_distance(self):
        """Distance (mm) along y between the lowest and the highest magnet centre (the deck's d)."""
        c, _ = self.magnet_centres()
        return float(c[..., 1].max() - c[..., 1].min())

    def pin_distance(self):
        c, _ = self.fix.poses(self.atoms)
        return float(c[self.upper, 1] - c[self.lower, 1])

    def body_atoms(self, k):
        """Atom indices of rigid body k (e.g. ``self.lower``, ``self.upper``: the pins)."""
        b = self.fix.bodies
        return b.order[b.starts[k]:b.starts[k + 1]]


def contact_stiffness(Q):
    """The deck's contact stiffness for Q, in N/mm."""
    return float(units.to_internal(DECK_KN_DYN_PER_CM[float(Q)], "dyn/cm"))


def chain_model(Q, arrangement="published", cells=10, lc=0.2, prestretched=True):
    model = phase_chain(Q=Q, arrangement=arrangement, cells=cells, lc=lc)
    return prestretch(model) if prestretched else model


CONTACTS = ("disks", "segments")


def chain_terms(model, contact_N_per_mm, cutoff=None, taper=None, magnets="point", solid_pins=True,
                area_guard=False, contact="disks"):
    """Springs, the magnets' term and contact. magnets: "point" (Dipoles, optional taper) or a finite
    model of :mod:`magase.magnets` (the 3.10 x 3.18 mm cylinders; no taper). solid_pins: the elastomer
    kept out of the pins (:mod:`.chain_pins`); False as the decks (nothing inside a pin's skin).
    area_guard: the barrier on collapsing elastic triangles (:func:`area_guard_term`); False as the decks.
    contact: "disks" (the decks' boundary nodes as disks) or "segments" (boundary nodes on boundary
    edges, :mod:`magase.calculators.segment_contact`: the same stand-off without the disks' washboard)."""
    if contact not in CONTACTS:
        raise ParameterError(f"chain contact: expected one of {CONTACTS}, got {contact!r}")
    if magnets != "point":
        if taper is not None:
            raise ParameterError(f"magnets={magnets!r}: the smooth cutoff (taper_mm) is for point dipoles only")
        from ..magnets.presets import disk_magnets_term
        dip = disk_magnets_term(model, magnets, cutoff=cutoff)
    else:
        dip = Dipoles(cutoff) if taper is None else Dipoles(cutoff, taper=taper)
    touch = Contact(float(contact_N_per_mm)) if contact == "disks" else SegmentContact(float(contact_N_per_mm))
    terms = [Springs(), dip, touch]
    if solid_pins:
        from .chain_pins import pin_cores
        terms += pin_cores(model)
    if area_guard:
        terms.append(area_guard_term(model))
    return terms


def area_guard_term(model):
    """:class:`~magase.calculators.area_guard.AreaGuard` with kappa = E x thickness of the elastomer
    (its area stiffness scale), acting below half a triangle's rest area."""
    from ..calculators.area_guard import AreaGuard
    el = [m for m in model.materials.values() if getattr(m, "kind", "") == "elastic"]
    if len(el) != 1:
        raise ParameterError(f"area guard: expected one elastic material, got {[m for m in model.materials]}")
    return AreaGuard(float(el[0].E) * float(el[0].thickness))


def chain_atoms(model, terms, backend="numba"):
    """Atoms of ``model`` with the lower pin held, the upper pin on the chain's axis (y only)."""
    atoms = model.to_atoms()
    from ..analysis import rigid_fix
    fix = rigid_fix(atoms)
    pins = model.info.get("pins")
    if not pins or len(pins) != 2:
        raise ParameterError(f"chain: expected two pins (rigid bodies) in model.info['pins'], got {pins!r}")
    for p in pins:
        if p not in fix.names:
            raise ParameterError(f"chain: pin {p!r} is not a rigid body of the model; bodies: {fix.names[:4]}...")
    lo, hi = fix.index_of(pins[0]), fix.index_of(pins[1])
    fix.set_dof(lo, "fixed")
    fix.set_dof(hi, "y")
    cells = int(model.info["cells"])
    mags = np.array([[fix.index_of(f"{g}#{k + 1}") for g in GROUPS] for k in range(cells)], np.int64)
    atoms.calc = make_calc(model, terms, backend)
    return Chain(model, atoms, fix, lo, hi, mags, cells)


def grip_upper(chain):
    """Hold the upper pin where it is (a Grip the loading moves along y); returns the grip."""
    idx = chain.body_atoms(chain.upper)
    chain.fix.set_dof(chain.upper, "free")  # the grip holds it (a "fixed" body would stay put)
    return Grip(idx, name="upper pin").attach(chain.atoms)


def settle(chain, build_coarse=None, fmax=1e-5, steps=500, progress=None):
    """Relax the pre-stretched chain (upper pin free along y); returns a record of the stages.

    build_coarse : None (relax the chain as it is) or a callable returning a coarse Chain of the
        same structure, relaxed first and carried over (module docstring).
    """
    stages = []
    if build_coarse is not None:
        t0 = time.perf_counter()
        coarse = build_coarse()
        with expected_jump():  # the settle snaps the cells closed by design (docs/stability.md)
            r = relax(coarse.atoms, "exact", fmax=fmax, steps=steps, progress=progress)
        stages.append({"stage": "coarse", "atoms": len(coarse.atoms), "status": r.status, "steps": r.steps,
                       "relax_s": r.wall_s, "wall_s": time.perf_counter() - t0, "energy_mJ": r.energy_mJ})
        if not r.converged:
            raise ParameterError(f"chain settle: the coarse relaxation failed: {r.message}")
        t0 = time.perf_counter()
        prolong(coarse.model, coarse.atoms, chain.model, chain.atoms)
        stages.append({"stage": "prolong", "wall_s": time.perf_counter() - t0})
    with expected_jump():
        r = relax(chain.atoms, "exact", fmax=fmax, steps=steps, progress=progress)
    stages.append({"stage": "fine" if build_coarse else "settle", "atoms": len(chain.atoms), "status": r.status,
                   "steps": r.steps, "relax_s": r.wall_s, "energy_mJ": r.energy_mJ,
                   "lambda_min_N_per_mm": r.eigenvalues[0] if r.eigenvalues else None})
    return r, stages


def prestress(chain):
    """What the pre-stretch leaves in the settled chain: spring energy (mJ), bond strains, and
    the hoop stress estimate E * strain (kPa) of the bonds on the magnets' rims."""
    m = chain.model
    p = chain.atoms.positions[:, :2]
    b = m.bonds
    strain = np.linalg.norm(p[b[:, 0]] - p[b[:, 1]], axis=1) / m.bond_r0 - 1.0
    body = m.body
    rim = (body[b[:, 0]] >= 0) ^ (body[b[:, 1]] >= 0)  # bonds from a body's rim into the elastomer
    mags = set(chain.magnets.ravel().tolist())
    rim &= np.isin(np.maximum(body[b[:, 0]], body[b[:, 1]]), list(mags))
    E = float(m.info["E_MPa"])
    el = chain.atoms.calc.results.get("term_energies", {}).get("springs")
    return {"spring_energy_mJ": None if el is None else float(el),
            "bond_strain_max": float(np.abs(strain).max()), "bond_strain_rms": float(np.sqrt((strain ** 2).mean())),
            "rim_bond_strain_mean": float(strain[rim].mean()) if rim.any() else None,
            "rim_stress_kPa_estimate": float(E * strain[rim].mean() * 1e3) if rim.any() else None}


def deepest_overlap(chain):
    """The deepest contact overlap between boundary nodes that are not bonded: (overlap mm,
    (i, j), cell index from 1 by the pair's position along the chain), or None if no pair overlaps.
    Where the chain's contact is node on segment, the overlap is that term's own (a node's stand-off
    from an edge less its distance) and the pair is (node, (edge's ends)): the disks' measure would
    miss a node in the middle of an edge."""
    from scipy.spatial import cKDTree
    from ..calculators.segment_contact import SegmentContact
    from ..solvers.hessian import calculator_terms
    seg = next((t for t in calculator_terms(chain.atoms.calc) if isinstance(t, SegmentContact)), None)
    if seg is not None:
        return _deepest_on_segments(chain, seg)
    m = chain.model
    nodes = np.flatnonzero(m.radius > 0)
    if len(nodes) < 2:
        return None
    p = chain.atoms.positions[nodes, :2]
    r = m.radius[nodes]
    pairs = cKDTree(p).query_pairs(2.0 * float(r.max()), output_type="ndarray")
    if len(pairs) == 0:
        return None
    bonded = {(int(a), int(b)) for a, b in np.sort(m.bonds, axis=1)}
    gi, gj = nodes[pairs[:, 0]], nodes[pairs[:, 1]]
    same_body = (m.body[gi] >= 0) & (m.body[gi] == m.body[gj])  # as Contact: bonded or one body never touch
    keep = np.array([(min(a, b), max(a, b)) not in bonded for a, b in zip(gi, gj)]) & ~same_body
    if not keep.any():
        return None
    pairs, gi, gj = pairs[keep], gi[keep], gj[keep]
    ov = r[pairs[:, 0]] + r[pairs[:, 1]] - np.linalg.norm(p[pairs[:, 0]] - p[pairs[:, 1]], axis=1)
    k = int(np.argmax(ov))
    if ov[k] <= 0:
        return None
    y = 0.5 * (p[pairs[k, 0], 1] + p[pairs[k, 1], 1])
    return float(ov[k]), (int(gi[k]), int(gj[k])), locate(chain, y)


def _deepest_on_segments(chain, term):
    from ..calculators.segment_contact import segment_distances
    pos = chain.atoms.positions[:, :2]
    cq, ca, cb, ch = term._table(pos)[:4]
    if not cq.size:
        return None
    ov = ch - segment_distances(pos, cq, ca, cb)
    k = int(np.argmax(ov))
    if ov[k] <= 0:
        return None
    return float(ov[k]), (int(cq[k]), (int(ca[k]), int(cb[k]))), locate(chain, float(pos[cq[k], 1]))


def locate(chain, y):
    """The unit cell (1 ... cells, from the bottom) at height y (mm) in the current state, 0 for the
    lower end block (the lower pin's) and cells + 1 for the upper one. Cell k reaches from its mean
    magnet height down and up by the distance between its magnet rows (the meshed cell is 2 L tall,
    its rows L apart); beyond the first and last cell's reach is the end block."""
    c, _ = chain.magnet_centres()
    ym = c[..., 1].mean(1)
    h = c[:, :2, 1].mean(1) - c[:, 2:, 1].mean(1)  # upper row minus lower row (UR, UL; LL, LR)
    if y < ym[0] - abs(h[0]):
        return 0
    if y > ym[-1] + abs(h[-1]):
        return chain.cells + 1
    return int(np.argmin(np.abs(ym - y))) + 1


def inverted(chain):
    """Elastic triangles turned inside out now (a spring network's spurious state: the elastomer
    passing through itself or into a rigid part): None, or a dict with their count, the cell of the
    one whose area flipped most (:func:`locate`), its atoms and its centroid (mm)."""
    from ..solvers.inversion import inverted_triangles, signed_areas
    m = chain.model
    p = chain.atoms.positions[:, :2]
    bad = inverted_triangles(m, p)
    if bad.size == 0:
        return None
    t = m.triangles[bad]
    k = int(np.argmax(np.abs(signed_areas(t, p))))
    xy = p[t[k]].mean(0)
    return {"count": int(bad.size), "cell": locate(chain, float(xy[1])), "atoms": [int(a) for a in t[k]],
            "xy_mm": [float(xy[0]), float(xy[1])]}
