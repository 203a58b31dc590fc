"""Warnings where methods fail (issue 17, item 6): each triggered where it should be, silent where not."""
import warnings

import numpy as np
import pytest

from magase.calculators import MagnetoMechanical, Springs, UniformField
from magase.calculators.base import Term
from magase.errors import PointDipoleRangeWarning, SlenderStructureWarning, UncheckedSaddleWarning
from magase.pitfalls import SLENDER, close_point_dipoles, point_dipole_limit, slenderness, warn_slender
from magase.solvers import relax, stable_timestep
from magase.solvers.md import UnstableTimestepError, check_timestep

from protocol_models import clamped_strip, strip_model



# ------------------------------------------------------------------ (i) slender structures
def test_slenderness_of_strips_follows_length_over_width():
    long, block = strip_model(nx=81, ny=3), strip_model(nx=9, ny=9)
    # 80 x 1.73 mm: 2A/P = 80 * 1.73 / (80 + 1.73) ~ 1.69 mm -> 47; a square gives 2 (a / (a / 2))
    assert 40 < slenderness(long) < 55
    assert 2 < slenderness(block) < 3  # the 8.5 x 6.9 mm block


def test_fire_and_lbfgs_on_a_slender_strip_warn_once_naming_the_fix():
    model, atoms, _, right = clamped_strip(nx=81, ny=3)
    right.displacement = np.array([0.0, 0.5])
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("default")  # what a CLI run sees: once per message
        for _ in range(2):
            relax(atoms, "lbfgs", fmax=1e-3, steps=20)
    slender = [w for w in got if issubclass(w.category, SlenderStructureWarning)]
    assert len(slender) == 1
    assert "'lbfgs'" in str(slender[0].message) and "precon-lbfgs" in str(slender[0].message)
    with pytest.warns(SlenderStructureWarning, match="'fire'"):
        warn_slender(model, "fire")


def test_slender_warning_silent_for_good_solvers_and_compact_bodies():
    model, atoms, _, right = clamped_strip(nx=81, ny=3)
    right.displacement = np.array([0.0, 0.5])
    block = strip_model(nx=9, ny=9)
    with warnings.catch_warnings():
        warnings.simplefilter("error", SlenderStructureWarning)
        assert relax(atoms, "exact", fmax=1e-6).converged
        for solver in ("exact", "newton", "precon-lbfgs", "precon-fire", "md"):
            assert not warn_slender(model, solver)
        assert not warn_slender(block, "fire") and not warn_slender(block, "lbfgs")
    assert SLENDER == 20.0


# ------------------------------------------------------------------ (ii) close point dipoles
@pytest.fixture(scope="module")
def beam():
    from magase.structures import beam_with_magnets
    return beam_with_magnets(lc=6.0, lc_beam=0.6)


def _moved_together(model, gap_mm):
    """Rest positions with the right case moved rigidly so that the magnets' centres are gap_mm apart."""
    pos = model.positions.copy()
    i, j = model.magnets
    right = model.body == model.body[j]
    pos[right, 0] -= (pos[j, 0] - pos[i, 0]) - gap_mm
    return pos


def test_point_dipoles_inside_the_20_percent_distance_warn_naming_the_pair(beam):
    from magase.calculators import Dipoles
    from magase.pitfalls import warn_close_dipoles
    d = beam.info["magnet_diameter_mm"]
    i, j = (int(k) for k in beam.magnets)
    hit = close_point_dipoles(beam, _moved_together(beam, 1.1 * d), [Dipoles()])
    assert hit[:2] == (i, j) and hit[2] == pytest.approx(1.1 * d) and hit[3] == point_dipole_limit(d, d)
    atoms = beam.to_atoms()
    atoms.calc = MagnetoMechanical(beam, terms=[Springs(), Dipoles()])
    atoms.set_positions(np.c_[_moved_together(beam, 1.1 * d), np.zeros(len(atoms))], apply_constraint=False)
    with pytest.warns(PointDipoleRangeWarning, match=f"atoms {i} and {j}.*tabulated"):
        warn_close_dipoles(atoms)


def test_close_dipole_warning_silent_outside_the_distance_and_for_finite_models(beam):
    from magase.calculators import Dipoles
    from magase.magnets import FiniteMagnets
    d = beam.info["magnet_diameter_mm"]
    assert close_point_dipoles(beam, beam.positions, [Dipoles()]) is None  # at rest: 4.5 d apart
    assert close_point_dipoles(beam, _moved_together(beam, 1.01 * point_dipole_limit(d, d)), [Dipoles()]) is None
    near = _moved_together(beam, 1.1 * d)
    assert close_point_dipoles(beam, near, [FiniteMagnets("tabulated")]) is None
    assert close_point_dipoles(beam, near, [FiniteMagnets("exact")]) is None
    assert close_point_dipoles(beam, near, [Springs()]) is None
    flat = beam.copy()  # flat disks (h / d = 0.2) are outside the checked range: no claim, no warning
    flat.info = {**beam.info, "thickness_mm": 0.2 * d}
    assert close_point_dipoles(flat, near, [Dipoles()]) is None


def test_the_20_percent_distance_is_the_a1_measurement_and_depends_on_h_over_d():
    """A1 (docs/results.md): d = h point dipoles head to tail err +20.7 % at 1.2 d, +17.8 % at 1.3 d:
    the 20 % crossing lies between. h / d = 0.8 is near the quadrupole-free sqrt(3/4): never 20 %."""
    assert 1.21 < point_dipole_limit(10.0, 10.0) / 10.0 < 1.235
    assert point_dipole_limit(10.0, 8.0) == 0.0
    assert point_dipole_limit(3.1, 3.18) / 3.1 > point_dipole_limit(10.0, 10.0) / 10.0  # taller: farther


# ------------------------------------------------------------------ (iii) MD step with magnetic stiffness
def test_timestep_limit_includes_the_field_torque_on_a_soft_beam():
    """A 1e-6 MPa beam whose cases' magnets sit in 1 T along their moments: each case is a rotational
    oscillator of stiffness |m| |B| (mJ/rad^2), so omega^2 = |m| |B| / I and the limit is 2 / omega.
    Without the magnet terms the estimate would be 6.9 x too large."""
    from magase.solvers.fused import FusedViscousVerlet
    from magase.solvers.md import BlowUpError
    from magase.structures import beam_with_magnets
    model = beam_with_magnets(E=1e-6, lc=6.0, lc_beam=0.6)
    atoms = model.to_atoms()
    atoms.calc = MagnetoMechanical(model, terms=[Springs()], field=UniformField((1000.0, 0.0, 0.0)))
    bare = model.to_atoms()
    bare.calc = MagnetoMechanical(model, terms=[Springs()])
    m = np.linalg.norm(model.dipole[model.magnets[0]])
    body = model.body == model.body[model.magnets[0]]
    w = model.masses[body]
    c = (w[:, None] * model.positions[body]).sum(0) / w.sum()
    inertia = (w * ((model.positions[body] - c) ** 2).sum(1)).sum()  # g mm^2
    closed_form = 2.0 / np.sqrt(m * 1000.0 / inertia)  # ms
    est = stable_timestep(atoms)
    assert est == pytest.approx(closed_form, rel=0.02)
    assert stable_timestep(bare) > 5 * est
    with pytest.raises(UnstableTimestepError, match="stability limit"):
        check_timestep(atoms, 0.95 * est)

    def blows_up(dt, steps=1500):
        a = model.to_atoms()
        a.calc = MagnetoMechanical(model, terms=[Springs()], field=UniformField((1000.0, 0.0, 0.0)))
        v = np.zeros((len(a), 3))
        v[:, :2] = np.random.default_rng(0).normal(scale=1e-3, size=(len(a), 2))
        a.set_velocities(v)
        e0 = a.get_total_energy()
        try:
            FusedViscousVerlet(a, dt, friction=0.0, logfile=None).run(steps)
        except BlowUpError:
            return True
        return abs(a.get_total_energy() - e0) > 0.5 * (abs(e0) + 1e-12)
    assert not blows_up(0.9 * est)
    assert blows_up(1.3 * est)  # the old (springs-only) estimate allowed 6.9 x this


def test_timestep_limit_unchanged_where_the_springs_dominate(beam):
    from magase.calculators import Dipoles
    atoms = beam.to_atoms()
    atoms.calc = MagnetoMechanical(beam, terms=[Springs(), Dipoles()])
    bare = beam.to_atoms()
    bare.calc = MagnetoMechanical(beam, terms=[Springs()])
    assert stable_timestep(atoms) == pytest.approx(stable_timestep(bare), rel=1e-9)


# ------------------------------------------------------------------ (iv) saddles without a Hessian
class Opaque(Term):
    """A term that declares no Hessian (as dissipative contact): the closed-form check cannot run."""
    name = "opaque"

    def compute(self, state):
        return 0.0


def _compressed(u):
    model, atoms, left, right = clamped_strip(nx=61, ny=5)
    atoms.calc = MagnetoMechanical(model, terms=[Springs(), Opaque()])
    atoms.set_positions(atoms.positions)
    x = model.positions[:, 0]
    pos = atoms.positions.copy()
    pos[:, 0] = x - u * (x - x.min()) / np.ptp(x)
    atoms.set_positions(pos, apply_constraint=False)
    right.displacement = np.array([-u, 0.0])
    return model, atoms


def test_a_symmetric_bifurcation_passed_without_a_hessian_is_a_saddle_and_warns():
    from magase.solvers.coordinates import Coordinates
    from magase.solvers.hessian import HessianAssembler
    from magase.solvers.stability import analyse
    _, atoms = _compressed(3.0)
    with pytest.warns(UncheckedSaddleWarning, match="saddle"):
        r = relax(atoms, "newton", fmax=1e-8, steps=3000, escape=False)
    assert r.status == "saddle" and not r.converged
    # the probe's eigenvalue is the closed-form Hessian's (springs alone: the opaque term adds nothing)
    atoms.calc = MagnetoMechanical(atoms.calc.model, terms=[Springs()])
    co = Coordinates(atoms)
    exact = analyse(co, HessianAssembler(co, atoms.calc).reduced(), k=1).eigenvalues[0]
    assert exact < 0 and r.stability.eigenvalues[0] == pytest.approx(exact, rel=1e-3)


def test_unbuckled_state_without_a_hessian_is_a_minimum_silently():
    _, atoms = _compressed(0.1)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UncheckedSaddleWarning)
        r = relax(atoms, "newton", fmax=1e-8, steps=3000)
    assert r.converged and r.status == "minimum" and r.stability.eigenvalues[0] > 0


def _md_hold(u, tmp_path):
    """One dynamic (MD) increment holding the strip compressed by u mm, from the straight equilibrium
    (exact Newton kept on the straight branch: a saddle past buckling)."""
    from magase.protocols import MDSettings
    from magase.protocols.loading import DisplacementLoading
    model, atoms, left, right = clamped_strip(nx=61, ny=5)
    atoms.set_positions(atoms.positions)
    x = model.positions[:, 0]
    pos = atoms.positions.copy()
    pos[:, 0] = x - u * (x - x.min()) / np.ptp(x)
    atoms.set_positions(pos, apply_constraint=False)
    right.displacement = np.array([-u, 0.0])
    relax(atoms, "exact", fmax=1e-9, steps=200, escape=False)
    md = MDSettings(timestep=0.5 * stable_timestep(atoms), friction=1.0, steps=200, check_every=20)
    return DisplacementLoading(atoms, right, [0.0], solver="md", md=md, dynamic=True, fmax=1e-6).run(tmp_path, plot=False)


def test_md_increment_ending_on_a_saddle_is_flagged_and_warns(tmp_path):
    """MD at T = 0 holds the symmetric (straight) strip past buckling: zero force, yet a saddle."""
    with pytest.warns(UncheckedSaddleWarning, match="md-dynamic"):
        res = _md_hold(3.0, tmp_path)
    row = res.rows[-1]
    assert row["status"] == "saddle" and row["converged"] == 0 and row["lambda_min_N_per_mm"] < 0


def test_md_increment_at_a_minimum_is_silent(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error", UncheckedSaddleWarning)
        res = _md_hold(0.1, tmp_path)
    row = res.rows[-1]
    assert row["status"] == "minimum" and row["converged"] == 1 and row["lambda_min_N_per_mm"] > 0


# ------------------------------------------------------------------ (i b) ASE optimizers run by hand
def test_ase_fire_and_lbfgs_by_hand_on_a_slender_strip_warn_as_relax_does():
    from ase.optimize import FIRE, LBFGS
    from magase.optimize import RigidBodyFilter
    _, atoms, _, right = clamped_strip(nx=81, ny=3)
    right.displacement = np.array([0.0, 0.5])
    for opt, name in ((FIRE, "'fire'"), (LBFGS, "'lbfgs'")):
        with pytest.warns(SlenderStructureWarning, match=name):
            opt(RigidBodyFilter(atoms), logfile=None).run(fmax=1e-3, steps=2)


def test_ase_optimizers_by_hand_silent_for_preconditioned_and_compact():
    from ase.optimize import FIRE
    from ase.optimize.precon import PreconLBFGS
    from magase.optimize import RigidBodyFilter
    from magase.solvers import SpringPrecon
    _, atoms, _, right = clamped_strip(nx=81, ny=3)
    right.displacement = np.array([0.0, 0.5])
    block = strip_model(nx=9, ny=9)
    b = block.to_atoms()
    b.calc = MagnetoMechanical(block, terms=[Springs()])
    with warnings.catch_warnings():
        warnings.simplefilter("error", SlenderStructureWarning)
        PreconLBFGS(RigidBodyFilter(atoms), precon=SpringPrecon(), logfile=None).run(fmax=1e-3, steps=2)
        FIRE(RigidBodyFilter(b), logfile=None).run(fmax=1e-3, steps=2)


# ------------------------------------------------------------------ (ii b) cuboid magnets (S2 lattices)
def test_cuboid_point_dipoles_close_together_warn_and_at_rest_do_not():
    from magase.calculators import Dipoles
    from magase.pitfalls import magnet_shape, warn_close_dipoles
    from magase.structures import compact_square_lattice
    model = compact_square_lattice(lc=1.5)
    kind, a, h = magnet_shape(model)
    assert (kind, a, h) == ("cuboid", 3.0, 1.5)
    limit = point_dipole_limit(a, h, kind="cuboid")
    assert 1.3 * a < limit < 1.7 * a  # measured: 1.48 a for the 3 x 3 x 1.5 mm magnets
    assert close_point_dipoles(model, model.positions, [Dipoles()]) is None  # 4.5 a apart at rest
    i, j = (int(k) for k in model.magnets[:2])
    pos = model.positions.copy()
    moved = model.body == model.body[j]
    pos[moved, :2] += (pos[i, :2] - pos[j, :2]) * (1.0 - 1.2 * a / np.linalg.norm(pos[i, :2] - pos[j, :2]))
    hit = close_point_dipoles(model, pos, [Dipoles()])
    assert hit is not None and {hit[0], hit[1]} == {i, j} and hit[2] == pytest.approx(1.2 * a)
    atoms = model.to_atoms()
    atoms.calc = MagnetoMechanical(model, terms=[Springs(), Dipoles()])
    atoms.set_positions(np.c_[pos[:, :2], np.zeros(len(atoms))], apply_constraint=False)
    with pytest.warns(PointDipoleRangeWarning, match="cuboids 3 x 3 x 1.5 mm"):
        warn_close_dipoles(atoms)


def test_five_percent_distance_of_the_a1_cylinders():
    # docs/stability.md: the point-dipole force error passes 5 % at 2.28 d (d = h) and 20 % at 1.22 d
    d = 10.0
    assert point_dipole_limit(d, d, 0.05) == pytest.approx(2.275 * d, rel=0.01)
    assert point_dipole_limit(d, d, 0.05) > point_dipole_limit(d, d) > d


# ------------------------------------------------------------------ (ii c) S3: magnets along z, planar or stacked
@pytest.fixture(scope="module")
def cell():
    from magase.scenes.cell import cell_model
    return cell_model("builder", 0.9, "halved")


def test_axial_point_dipoles_warn_at_the_cells_rest_spacing_and_stacks_only_close(cell):
    from magase.calculators import Dipoles
    from magase.calculators.stacks import StackedDipoles, stack_heights
    from magase.pitfalls import axial_limit, magnet_shape, warn_close_dipoles
    kind, d, h = magnet_shape(cell)
    assert kind == "axial" and h / d > 2  # S3: d 2.5 x 15 mm, moments along z
    stacks = StackedDipoles(stack_heights(h, 5))
    # one point per magnet: the side-by-side force is 4x too large at the 10 mm spacing; five sub-magnets: 1.6 %
    assert axial_limit(d, h, 1) > 10.0 > axial_limit(d, h, 5) > 1.5 * d
    atoms = cell.to_atoms()
    atoms.calc = MagnetoMechanical(cell, terms=[Springs(), Dipoles()])
    with pytest.warns(PointDipoleRangeWarning, match="1 per magnet.*along their axes"):
        warn_close_dipoles(atoms)
    assert close_point_dipoles(cell, cell.positions, [stacks]) is None
    i, j = (int(k) for k in cell.magnets[:2])
    pos = cell.positions.copy()
    moved = cell.body == cell.body[j]
    pos[moved, :2] += (pos[i, :2] - pos[j, :2]) * (1.0 - 1.5 * d / np.linalg.norm(pos[i, :2] - pos[j, :2]))
    hit = close_point_dipoles(cell, pos, [stacks])
    assert hit is not None and {hit[0], hit[1]} == {i, j} and hit[3] == axial_limit(d, h, 5)


def test_stack_force_reduces_to_the_point_dipole_pair_and_converges():
    from magase.pitfalls import stack_force
    from magase.units import MU0_4PI
    L, m = 7.0, 0.02
    assert stack_force(2.5, 15.0, 1, L, m) == pytest.approx(3 * MU0_4PI * m * m / L ** 4, rel=1e-12)
    f = [stack_force(2.5, 15.0, n, L, m) for n in (5, 20, 80)]
    assert abs(f[2] - f[1]) < 0.1 * abs(f[1] - f[0])


def _compressed_strip(d):
    """The 40 x 1.7 mm strip, clamped at both ends, its right end pushed d mm inwards and relaxed
    on its straight branch (escape=False keeps it straight: symmetric, no transverse force)."""
    from protocol_models import clamped_strip
    _, atoms, _, right = clamped_strip(nx=41, ny=3)
    right.displacement = np.array([-d, 0.0])
    r = relax(atoms, "exact", fmax=1e-8, escape=False)
    return atoms, r


def test_a_descent_solver_started_past_a_bifurcation_is_warned():
    """Past Euler buckling (0.4 mm: the straight state a saddle) precon-lbfgs picks a side by its first
    steps; the stability map saw it land on another branch than the exact solver's on S2."""
    from magase.errors import UnstableStartWarning
    atoms, r = _compressed_strip(0.4)
    assert r.status == "saddle"  # the independent check: the start really is unstable
    with pytest.warns(UnstableStartWarning, match="precon-lbfgs.*curves downward"):
        relax(atoms, "precon-lbfgs", fmax=1e-6, steps=3000)


@pytest.mark.parametrize("d, solver", [(0.2, "precon-lbfgs"), (0.4, "exact")])
def test_no_unstable_start_warning_before_buckling_or_for_exact(d, solver):
    """Silent before buckling (0.2 mm: a minimum) and for the exact solver, which follows the lowest mode."""
    from magase.errors import UnstableStartWarning
    atoms, r = _compressed_strip(d)
    assert r.status == ("minimum" if d < 0.3 else "saddle")
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnstableStartWarning)
        assert relax(atoms, solver, fmax=1e-6, steps=3000).converged


def test_precon_lbfgs_line_search_failure_is_a_stall_not_a_crash():
    """ASE's PreconLBFGS raises RuntimeError when its Armijo line search gives up (the S2 cell of the
    stability map, one jump past buckling); relax() never raises on non-convergence: status 'stall'."""
    from magase.study.stability_steps import s2_buckle
    atoms = s2_buckle(True)()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = relax(atoms, "precon-lbfgs", fmax=1e-6, steps=3000)
    assert r.status == "stall" and not r.converged
    assert "line search gave up" in r.message and np.isfinite(r.fmax_N)


def _strut_at(d0):
    """The clamped 40 x 1.7 mm strip relaxed at d0 mm of end shortening (stable, straight below 0.35 mm)."""
    from protocol_models import clamped_strip
    _, atoms, _, right = clamped_strip(nx=41, ny=3)
    right.displacement = np.array([-d0, 0.0])
    assert relax(atoms, "exact", fmax=1e-8).status == "minimum"
    return atoms, right


def test_one_big_load_step_across_buckling_is_warned():
    """From the straight strip at 0.2 mm (stable; Euler buckling near 0.37 mm) to 1 mm in one relaxation:
    the move crosses the instability (the segment from start to end has a negative eigenvalue)."""
    from magase.errors import BranchJumpWarning
    atoms, right = _strut_at(0.2)
    right.displacement = np.array([-1.0, 0.0])
    with pytest.warns(BranchJumpWarning, match=r"exact.*negative eigenvalue, -[0-9.e-]+ N/mm.*smaller increments"):
        r = relax(atoms, "exact", fmax=1e-8)
    assert r.status == "minimum"


def test_small_load_steps_across_buckling_are_not_warned():
    """The same 0.2 -> 1 mm in 0.05 mm increments: silent (no increment moves a node by 2 bond lengths),
    and the same buckled state as the one jump's (both mode 1: the jump's warning says 'may')."""
    from magase.errors import BranchJumpWarning
    atoms, right = _strut_at(0.2)
    with warnings.catch_warnings():
        warnings.simplefilter("error", BranchJumpWarning)
        for d in np.arange(0.25, 1.0 + 1e-9, 0.05):
            right.displacement = np.array([-d, 0.0])
            r = relax(atoms, "exact", fmax=1e-8)
            assert r.status == "minimum"
    jump, right2 = _strut_at(0.2)
    right2.displacement = np.array([-1.0, 0.0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BranchJumpWarning)
        assert relax(jump, "exact", fmax=1e-8).energy_mJ == pytest.approx(r.energy_mJ, rel=1e-6)


def test_s2_jump_to_the_wrong_buckled_branch_is_warned_and_its_path_is_not():
    """The stability map's S2 cell (quick lattice): the exact solver's one jump from 0.5 to 2.5 x the
    buckling displacement lands on a buckled minimum above the path's (20 increments): warned; the path
    increments are silent."""
    from magase.errors import BranchJumpWarning
    from magase.study.stability_steps import s2_buckle, s2_path
    atoms = s2_buckle(True)()
    with pytest.warns(BranchJumpWarning, match="across an instability"):
        r = relax(atoms, "exact", fmax=1e-6, steps=500)
    with warnings.catch_warnings():
        warnings.simplefilter("error", BranchJumpWarning)
        _, e_path = s2_path(True)
    assert r.status == "minimum" and r.energy_mJ - e_path > 0.1  # 0.235 mJ: another branch


def test_leaving_a_saddle_at_equilibrium_is_not_a_branch_jump():
    """The straight strip at 0.8 mm held on its saddle (escape=False), then released (escape=True): the
    exact solver steps off along the lowest mode -- the protocols' branch choice at a bifurcation -- and
    moves nodes by more than 2 bond lengths; a start at equilibrium is not checked: silent."""
    from magase.errors import BranchJumpWarning
    from magase.jumps import JUMP_BONDS, largest_move
    atoms, r = _compressed_strip(0.8)
    assert r.status == "saddle"
    start = atoms.get_positions()
    with warnings.catch_warnings():
        warnings.simplefilter("error", BranchJumpWarning)
        assert relax(atoms, "exact", fmax=1e-8).status == "minimum"
    move, bond = largest_move(atoms.calc.model, start, atoms.positions)
    assert move > JUMP_BONDS * bond  # it was a big move: the check's gate was passed, the start's rule held
