"""The hard steps of each scene for the stability map (:mod:`.stability`).

Each ``prepare(quick)`` builds the scene small (quick: smaller still), brings
it with the exact solver to the state before the hard step, and returns
``make()``: fresh atoms at the start of the step (positions and load set), so
every solver starts from the same state. Models and starts are cached per
process.

* S1 (``beam-stability``, 100 MPa, the bistable beam): **release after
  indentation** -- the beam indented by the R = 7 mm indenter to 31.5 mm under
  the magnets' wall (exact, in increments), then indenter and wall removed;
  **snap to folded** -- the hairpin opened 2 mm beyond contact with the cases
  side by side, released (the exact solver: it re-closes).
* S2 (``lattice-compression``, the compact 3 x 3 lattice at 0 mT, locked at
  2.4 GPa, frictionless walls): **compression past buckling** -- from the
  relaxed state at half the buckling displacement, the top wall moved to 2.5 x
  it in one increment.
* S3 (``cell-buckling``, builder mesh, halved rims): **the symmetric
  bifurcation** -- from the symmetric equilibrium at half the buckling current
  (the lowest eigenvalue extrapolated to zero), the coil's current raised to
  1.2 x it in one step.
* S4 (``chain-tensile``, Q = 1, three cells, lc 0.5 mm): **the phase snaps** --
  the settled (all closed) chain pulled by 4 mm at its pin in one increment
  (start: the settled state stretched affinely; the exact solver opens the end
  cells), and from the state at 4.5 mm (reached in 1 mm increments) to 5 mm (the middle cell opens).
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from .stability import HardStep


# ------------------------------------------------------------------ S1
@lru_cache(maxsize=None)
def _beam(quick):
    from ..scenes.beam import beam_model
    return beam_model(100.0, lc_beam=0.6 if quick else 0.4)


def _beam_atoms(model, indent=False):
    from ..calculators import MagnetoMechanical
    from ..scenes.beam import beam_terms
    a = model.to_atoms()
    a.calc = MagnetoMechanical(model, terms=beam_terms(model, indent=indent))
    return a


def _beam_fresh(model, positions):
    def make():
        a = _beam_atoms(model)
        a.set_positions(positions, apply_constraint=False)
        return a
    return make


@lru_cache(maxsize=None)
def _indented(quick):
    from ..solvers import relax
    model = _beam(quick)
    a = _beam_atoms(model, indent=True)
    ind = next(t for t in a.calc.terms if t.name == "indenter")
    c0 = np.array(ind.center0, float)
    for h in np.linspace(0.0, 31.5, 10 if quick else 22)[1:]:
        ind.center = c0 + np.array([0.0, h])
        r = relax(a, "exact", fmax=1e-6, steps=500, maxstep=0.5)
        if not r.converged:
            raise RuntimeError(f"S1 stability map: indentation to {h:.3g} mm ended {r.status}: {r.message}")
    return a.get_positions()


def s1_release(quick):
    return _beam_fresh(_beam(quick), _indented(quick))


@lru_cache(maxsize=None)
def _opened(quick, gap):
    from ..calculators import MagnetoMechanical
    from ..scenes import shapes
    from ..scenes.beam import beam_terms
    model = _beam(quick)
    hp = model.to_atoms()
    hp.calc = MagnetoMechanical(model, terms=beam_terms(model, contact=None))
    return shapes.hairpin(hp, [model.info["case_mm"] + 1.5 + gap])


def s1_snap(quick):
    return _beam_fresh(_beam(quick), _opened(quick, 2.0))


def s1_label(atoms):
    from ..scenes.beam import classify
    return classify(atoms)[0]


# ------------------------------------------------------------------ S2
S2_LC = {True: 1.5, False: 1.0}  # mm


@lru_cache(maxsize=None)
def _lattice(quick):
    """(locked model, bottom-wall y, top-wall y) of the compact lattice at 0 mT."""
    from ..calculators import MagnetoMechanical, Springs
    from ..protocols.locking import lock_shape
    from ..scenes.compression import E_LOCKED_MPA
    from ..structures import compact_square_lattice
    model = compact_square_lattice(lc=S2_LC[quick])
    a = model.to_atoms()
    a.calc = MagnetoMechanical(model, terms=[Springs()])
    locked, _ = lock_shape(a, model, E_scale=E_LOCKED_MPA / model.modulus(), calculator=False)
    return locked


def _lattice_atoms(locked, u):
    from ..calculators import MagnetoMechanical, Springs
    from ..scenes.compression import FLAT_K, _pin, walls_for
    a = locked.to_atoms()
    p = a.positions[:, :2]
    bottom, top = walls_for(locked, p, "flat", FLAT_K, float(locked.info.get("thickness_mm", 1.5)))
    top.position = np.asarray(top.position0, float) + np.array([0.0, -float(u)])
    a.calc = MagnetoMechanical(locked, terms=[Springs(), bottom, top])
    _pin(a)
    return a


S2_BUCKLE_STRAIN = 0.009  # the compact lattice at 0 mT buckles near 0.90 % strain (docs/results.md)


@lru_cache(maxsize=None)
def _lattice_start(quick):
    from ..solvers import relax
    locked = _lattice(quick)
    Ly0 = float(np.ptp(locked.positions[:, 1]))
    uc = S2_BUCKLE_STRAIN * Ly0
    a = _lattice_atoms(locked, 0.5 * uc)
    r = relax(a, "exact", fmax=1e-6, steps=500, escape=False)
    if not r.converged:
        raise RuntimeError(f"S2 stability map: the start at {0.5 * uc:.3g} mm ended {r.status}: {r.message}")
    return a.get_positions(), 2.5 * uc


def s2_buckle(quick):
    locked = _lattice(quick)
    pos, u = _lattice_start(quick)

    def make():
        a = _lattice_atoms(locked, u)
        a.set_positions(pos, apply_constraint=False)
        return a
    return make


S2_PATH_INCREMENTS = 20  # from 0.5 to 2.5 x the buckling displacement: 0.1 x each


@lru_cache(maxsize=None)
def s2_path(quick):
    """(positions, energy mJ) at 2.5 x the buckling displacement reached in S2_PATH_INCREMENTS increments
    by the exact solver, each from the last state: the bifurcation is crossed in a small increment, so
    the branch taken is the lowest mode's, as a quasi-static path (or an experiment) takes it."""
    from ..solvers import relax
    locked = _lattice(quick)
    pos, u_end = _lattice_start(quick)
    u0 = u_end / 5.0  # the start's 0.5 x
    for u in np.linspace(u0, u_end, S2_PATH_INCREMENTS + 1)[1:]:
        a = _lattice_atoms(locked, u)
        a.set_positions(pos, apply_constraint=False)
        r = relax(a, "exact", fmax=1e-6, steps=500)
        if not r.converged:
            raise RuntimeError(f"S2 stability map: the path increment to {u:.3g} mm ended {r.status}: {r.message}")
        pos = a.get_positions()
    return pos, float(a.get_potential_energy())


def s2_label(atoms):
    from .. import analysis
    rot = np.abs(analysis.body_rotations(atoms))
    return "buckled" if rot.max() > 0.5 else "straight"


# ------------------------------------------------------------------ S3
S3_LC = {True: 0.7, False: 0.5}  # mm


@lru_cache(maxsize=None)
def _cell(quick):
    from ..scenes import cell
    return cell.cell_model("builder", S3_LC[quick], "halved")


def _cell_atoms(model, current):
    from .. import analysis
    from ..calculators import Contact, MagnetoMechanical, Springs
    from ..calculators.fields import DipoleSource
    from ..scenes import cell
    a = model.to_atoms()
    coil = DipoleSource((*cell.structure_centre(model), cell.SOURCE_Z_MM), (0, 0, cell.MOMENT_PER_A), float(current))
    a.calc = MagnetoMechanical(model, terms=[Springs(), *cell.magnet_terms(coil),
                                             Contact(cell.CONTACT_N_PER_MM, groups={"e": cell.contact_group(model)})])
    analysis.rigid_fix(a).set_dof(cell.centre_magnet(model), "fixed")
    return a


@lru_cache(maxsize=None)
def _cell_start(quick):
    """(symmetric equilibrium at half the buckling current, the current past it (A)). The buckling current:
    the lowest eigenvalue at 1 and 2 A extrapolated linearly to zero (as :mod:`.cell_jump`)."""
    from ..solvers import relax
    model = _cell(quick)
    lam = []
    for current in (1.0, 2.0):
        a = _cell_atoms(model, current)
        r = relax(a, "exact", fmax=1e-6, steps=500, maxstep=3.0, escape=False)
        if not r.converged:
            raise RuntimeError(f"S3 stability map: the state at {current} A ended {r.status}: {r.message}")
        lam.append(r.eigenvalues[0])
    Ic = 2.0 + lam[1] / (lam[0] - lam[1])
    a = _cell_atoms(model, 0.5 * Ic)
    r = relax(a, "exact", fmax=1e-6, steps=500, maxstep=3.0, escape=False)
    if not r.converged:
        raise RuntimeError(f"S3 stability map: the start at {0.5 * Ic:.3g} A ended {r.status}: {r.message}")
    return a.get_positions(), OVER * Ic


OVER = 1.2  # the hard step ends at 1.2 x the buckling current


def s3_bifurcation(quick):
    model, (pos, current) = _cell(quick), _cell_start(quick)

    def make():
        a = _cell_atoms(model, current)
        a.set_positions(pos, apply_constraint=False)
        return a
    return make


def s3_label(atoms):
    from ..scenes import cell
    return cell.classify(cell.state_twist(atoms.positions, atoms.calc.model))


# ------------------------------------------------------------------ S4
@lru_cache(maxsize=None)
def _chain_model():
    from ..scenes.chain_setup import chain_model
    return chain_model(1.0, "published", 3, 0.5)


def _chain_build():
    from ..scenes.chain_setup import chain_atoms, chain_terms, contact_stiffness
    model = _chain_model()
    return chain_atoms(model, chain_terms(model, contact_stiffness(1.0)))


@lru_cache(maxsize=None)
def _chain_settled():
    from ..scenes.chain_setup import settle
    ch = _chain_build()
    r, _ = settle(ch)
    if not r.converged:
        raise RuntimeError(f"S4 stability map: the settle ended {r.status}: {r.message}")
    c, _ = ch.fix.poses(ch.atoms)
    return ch.atoms.get_positions(), float(c[ch.lower, 1]), float(c[ch.upper, 1])


def _chain(u, positions, u0):
    """Fresh chain with the upper pin's grip at u mm, started from ``positions`` (relaxed at u0 mm)
    stretched affinely about the lower pin by the extra pull."""
    from ..scenes.chain_setup import grip_upper
    settled, ylo, yhi = _chain_settled()
    ch = _chain_build()
    ch.atoms.set_positions(settled, apply_constraint=False)
    g = grip_upper(ch)
    g.take_reference(ch.atoms)  # held where the settle left it (taken now, not at first use); displacement: the pull
    g.displacement = np.array([0.0, float(u)])
    p = np.array(positions, float)
    p[:, 1] = ylo + (p[:, 1] - ylo) * (1.0 + (u - u0) / (yhi + u0 - ylo))
    ch.atoms.set_positions(p, apply_constraint=False)
    ch.atoms.info["chain"] = ch
    return ch.atoms


@lru_cache(maxsize=None)
def _chain_at(u):
    """The chain relaxed at pin travel u (mm) along the path: 1 mm increments from the settled state."""
    from ..solvers import relax
    pos, _, _ = _chain_settled()
    u0 = 0.0
    for v in [*np.arange(1.0, u, 1.0), u]:
        a = _chain(float(v), pos, u0)
        r = relax(a, "exact", fmax=1e-5, steps=500)
        if not r.converged:
            raise RuntimeError(f"S4 stability map: the pull to {v} mm ended {r.status}: {r.message}")
        pos, u0 = a.get_positions(), float(v)
    return pos


def s4_first(quick):
    pos, _, _ = _chain_settled()
    return lambda: _chain(4.0, pos, 0.0)


def s4_last(quick):
    pos = _chain_at(4.5)
    return lambda: _chain(5.0, pos, 4.5)


def s4_label(atoms):
    from ..scenes import chain_phases as phases
    ch = atoms.info["chain"]
    c, th = ch.magnet_centres()
    return phases.row_observables(ch, c, th)["phases"]


STEPS = {
    "beam-stability": [
        HardStep("beam-stability", "release after indentation",
                 "100 MPa beam indented to 31.5 mm under the magnets' wall, indenter and wall removed", s1_release,
                 s1_label, in_quick=False),
        HardStep("beam-stability", "snap to folded", "100 MPa hairpin opened 2 mm beyond contact, released",
                 s1_snap, s1_label)],
    "lattice-compression": [
        HardStep("lattice-compression", "compression past buckling",
                 "compact 3 x 3 lattice at 0 mT, locked, top wall from 0.5 to 2.5 x the buckling displacement",
                 s2_buckle, s2_label, path=s2_path)],
    "cell-buckling": [
        HardStep("cell-buckling", "symmetric bifurcation",
                 "builder cell, halved rims, the current from 0.5 to 1.2 x the buckling current (the symmetric state)", s3_bifurcation,
                 s3_label)],
    "chain-tensile": [
        HardStep("chain-tensile", "first phase snap", "3-cell Q = 1 chain, settled (closed), pin pulled 0 -> 4 mm",
                 s4_first, s4_label, in_quick=False),
        HardStep("chain-tensile", "last phase snap", "3-cell Q = 1 chain, pin pulled 4.5 -> 5 mm", s4_last,
                 s4_label)],
}
STEPS["beam-unfold"] = STEPS["beam-stability"]
