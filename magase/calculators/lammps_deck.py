"""LAMMPS input decks for a :class:`magase.model.Model` (the paper's styles, ``units cgs``).

The same commands serve the in-process :class:`~magase.calculators.lammps.LammpsCalculator`
(which only needs forces: it runs ``run 0`` on each configuration) and a
standalone deck for ``mpirun -np N lmp -in in.magase`` (which adds damped MD
with ``fix rigid/nve``). Term by term:

==========  ==============================================================
springs     ``bond_style harmonic`` (E = K (r - r0)^2, one bond type per bond)
dipoles     ``lj/cut/dipole/cut`` between magnet sites (type 5) with epsilon 0;
            a moment in erg/G is a "dipole" in statC cm, so in cgs with
            dielectric 1 its energy is exactly the magnetic one
field       uniform part: ``fix efield`` with B in gauss as E in statvolt/cm
            (torque m x B, energy -m.B with ``fix_modify energy yes``);
            point-dipole sources: fixed physical dipoles (type 6) seen through a
            second ``lj/cut/dipole/cut`` (exact energy -m.B, gradient force
            and torque; the paper's Sec. 3.3 trick)
contact     ``pair_style granular`` Hookean normal force between contact sets
            (types 7, 8, ...), bonded pairs and pairs in one body excluded.
            Granular styles tally no energy; it is sum F^2 / 2k over the
            pairs of ``compute pair/local force``, which LAMMPS refuses in a
            hybrid holding ``lj/cut/dipole/cut`` (no ``single()``): a deck
            with dipoles or field sources prints no contact energy (forces
            are exact), and in-process the contact gets its own instance
walls       HarmonicWall: ``fix wall/harmonic`` on an xlo/xhi/ylo/yhi face, or
            ``fix wall/region`` harmonic on a ``region plane`` for an oblique
            normal; SoftWall: ``fix wall/lepton`` with the cosine law on an
            axis-aligned face (no oblique form: ParameterError)
indenter    ``fix indent K cylinder z cx cy R side out`` (``side out``: atoms
            inside the radius are pushed out, F = K (R - r)^2)
==========  ==============================================================

Walls: LAMMPS stops with "Particle on or inside fix wall surface" once an
atom reaches its wall plane, while magase's walls keep pushing however deep
an atom is. So the LAMMPS plane stands a distance D (cm, see
:func:`wall_offset_cm`) behind the magase line, on the far side, with cutoff
c + D: the distance to it is s + D, and eps ((c + D) - (s + D))^2 =
eps (c - s)^2 exactly (round-off of D, ~1e-15 cm). The calculator rebuilds
with a larger D if an atom goes deeper than D / 2. Wall and indenter
positions are equal-style variables (``v_w0p``, ``v_i0x`` ...), re-set on
every in-process call; in the deck they move as position + velocity * time
(a ``path`` callable is frozen at its current point there), and D is fixed:
an atom that gets more than D behind its wall stops the run with LAMMPS'
"Particle on or inside fix wall surface". LAMMPS' ``fix indent`` divides by
r, so an atom exactly on the indenter's axis gets a NaN force (magase: no
force), which the calculator reports as a NonFiniteError.

Geometry: 3D with every atom at z = 0 (``dimension 2`` cannot hold a source
below the plane). In-plane forces and torques about z are exactly the planar
model's; out-of-plane components are discarded in-process and switched off
for the bodies in the deck (``force * on on off torque * off off on``).
"""
from __future__ import annotations

from dataclasses import dataclass, field as _field
from pathlib import Path

import numpy as np

from .. import units
from ..errors import ParameterError
from ..io.lammps_data import MAGNET, SOURCE, write_lammps_data
from .dipoles import Dipoles
from .fields import DipoleSource, ExternalField, FieldSum, UniformField
from .indenter import CylindricalIndenter
from .springs import Springs
from .walls import HarmonicWall, SoftWall

CONTACT_TYPE0 = 7  # first atom type of the contact sets (6 = field sources)


@dataclass
class LammpsSpec:
    """What the LAMMPS side must evaluate, in internal units (translated from magase terms)."""
    springs: str | None = None  # term name
    dipoles: str | None = None
    dipole_cutoff: float | None = None  # mm, None = all pairs
    field: str | None = None
    B: np.ndarray = _field(default_factory=lambda: np.zeros(3))  # mT, the uniform part
    sources: list = _field(default_factory=list)  # [(position (3,) mm relative to the plane, moment (3,) A m^2)]
    contact: object = None  # the Contact term
    walls: list = _field(default_factory=list)  # HarmonicWall / SoftWall terms (fixes w0, w1, ...)
    indenters: list = _field(default_factory=list)  # CylindricalIndenter terms (fixes i0, i1, ...)

    def structure(self):
        """What forces a new LAMMPS instance when it changes (not wall or indenter positions)."""
        return (self.springs, self.dipoles, self.dipole_cutoff, self.field, len(self.sources),
                id(self.contact),
                tuple((id(w), tuple(np.asarray(w.normal, float).tolist()), float(w.strength), float(w.cutoff))
                      for w in self.walls),
                tuple((id(i), float(i.radius), float(i.K)) for i in self.indenters))


def _field_parts(f, spec, z):
    if isinstance(f, UniformField):
        spec.B = spec.B + f.B
    elif isinstance(f, DipoleSource):
        pos = f.position.copy()
        pos[2] -= z  # LAMMPS keeps the magnets at z = 0
        spec.sources.append((pos, f.moment.copy()))
    elif isinstance(f, FieldSum):
        for g in f.fields:
            _field_parts(g, spec, z)
    else:
        raise ParameterError(f"the LAMMPS backend supports UniformField, DipoleSource and FieldSum "
                             f"fields; got {type(f).__name__} (a user callable has no LAMMPS form)")


def spec_from_terms(terms) -> LammpsSpec:
    """Translate bound magase terms into a :class:`LammpsSpec`; unsupported terms raise."""
    from .contact import Contact

    spec = LammpsSpec()
    for t in terms:
        if isinstance(t, Springs):
            spec.springs = t.name
        elif isinstance(t, Dipoles):
            if getattr(t, "taper", None) is not None:
                raise ParameterError(f"{t.name}: the LAMMPS backend's lj/cut/dipole/cut has a hard cutoff only; "
                                     f"got a smooth one (taper {t.taper} mm): use taper=None or the numba backend")
            spec.dipoles, spec.dipole_cutoff = t.name, t.cutoff
        elif isinstance(t, ExternalField):
            spec.field = t.name
            _field_parts(t.field, spec, t.z)
        elif isinstance(t, Contact):
            if spec.contact is not None:
                raise ParameterError("the LAMMPS backend takes one Contact term")
            spec.contact = t
        elif isinstance(t, (HarmonicWall, SoftWall)):
            if isinstance(t, SoftWall) and wall_face(t) is None:
                raise ParameterError(
                    f"{t.name}: a SoftWall with the oblique normal {t.normal.tolist()} has no LAMMPS form: "
                    "its cosine law U = A [1 + cos(pi s / c)] exists only as fix wall/lepton, which takes "
                    "xlo/xhi/ylo/yhi faces, and fix wall/region has no cosine (soft) style; use an "
                    "axis-aligned normal, a HarmonicWall, or MagnetoMechanical")
            spec.walls.append(t)
        elif isinstance(t, CylindricalIndenter):
            spec.indenters.append(t)
        else:
            raise ParameterError(f"term {t.name!r} ({type(t).__name__}) has no LAMMPS form yet; the "
                                 "LAMMPS backend evaluates Springs, Dipoles, ExternalField, Contact, "
                                 "HarmonicWall, SoftWall and CylindricalIndenter")
    return spec


#: face -> (dimension, normal component along it)
_FACES = {"xlo": (0, 1.0), "xhi": (0, -1.0), "ylo": (1, 1.0), "yhi": (1, -1.0)}


def wall_face(wall):
    """The LAMMPS face (xlo, xhi, ylo, yhi) of an axis-aligned wall, None for an oblique one."""
    n = np.asarray(wall.normal, float)
    for face, (dim, sign) in _FACES.items():
        if abs(n[dim] - sign) <= 1e-15 and abs(n[1 - dim]) <= 1e-15:
            return face
    return None


def wall_depth_cm(wall, positions):
    """How far (cm, >= 0) the deepest of the wall's atoms is behind the magase line."""
    s = (np.asarray(positions, float)[wall.idx, :2] - np.asarray(wall.position, float)) @ wall.normal
    return float(_cm(max(0.0, -float(s.min()))))


def wall_offset_cm(wall, positions):
    """D (cm): how far behind the magase line the LAMMPS wall plane stands (see the module docstring)."""
    span = float(_cm(np.ptp(np.asarray(positions, float)[:, :2], axis=0).sum()))
    return max(1.0, span) + 2.0 * wall_depth_cm(wall, positions)


def _group(name, idx):
    """``group name id ...`` with runs of consecutive indices (0-based) as LAMMPS ranges a:b."""
    ids = np.asarray(idx, np.int64) + 1
    if ids.size == 0:
        raise ParameterError(f"group {name}: no atoms")
    cut = np.flatnonzero(np.diff(ids) != 1) + 1
    runs = [(r[0], r[-1]) for r in np.split(ids, cut)]
    return f"group {name} id " + " ".join(f"{a}" if a == b else f"{a}:{b}" for a, b in runs)


def position_commands(spec, offsets, moving=False):
    """``variable ... equal`` lines placing every wall and indenter (cm); moving: + velocity * time."""
    f = ".17g"
    vel = units.factor("cm") / units.factor("s")  # mm/ms per cm/s
    out = []

    def var(name, value, v):
        expr = f"{value:{f}}"
        if moving and v != 0.0:
            expr = f"{value:{f}}+({v / vel:{f}})*time"
        out.append(f"variable {name} equal {expr}")

    for i, w in enumerate(spec.walls):
        D, p, face = offsets[i], _cm(w.position), wall_face(w)
        if face is not None:
            dim, sign = _FACES[face]
            var(f"w{i}p", p[dim] - sign * D, w.velocity[dim])
        else:
            for k, ax in enumerate("xy"):
                var(f"w{i}{ax}", p[k] - D * w.normal[k], w.velocity[k])
    for i, ind in enumerate(spec.indenters):
        c = _cm(ind.center)
        v = ind.velocity if ind.path is None else np.zeros(2)
        var(f"i{i}x", c[0], v[0])
        var(f"i{i}y", c[1], v[1])
    return out


def wall_commands(spec, offsets):
    """Groups and fixes of the walls and indenters (after :func:`position_commands`).

    Returns (commands, energy {term name: [("fix", id)]}, reactions {term name: (fix id, how)})
    where how turns the fix's global vector into the reaction (N) on the wall: ("dim", d, sign)
    or ("xy", 1.0).
    """
    f = ".17g"
    cmds, energy, react = [], {}, {}
    eps_unit = units.factor("dyn/cm")  # k (N/mm) -> epsilon (erg/cm^2)
    for i, w in enumerate(spec.walls):
        D, c, face = offsets[i], float(_cm(w.cutoff)), wall_face(w)
        cmds.append(_group(f"gw{i}", w.idx))
        if isinstance(w, HarmonicWall):
            eps = w.strength / eps_unit
            if face is not None:
                cmds.append(f"fix w{i} gw{i} wall/harmonic {face} v_w{i}p {eps:{f}} 1.0 {c + D:{f}} units box")
                # fix wall/harmonic's vector is already the force on the wall
                react[w.name] = (f"w{i}", ("dim", _FACES[face][0], 1.0))
            else:
                n = w.normal
                cmds += [f"region rw{i} plane v_w{i}x v_w{i}y 0.0 {n[0]:{f}} {n[1]:{f}} 0.0 units box",
                         f"fix w{i} gw{i} wall/region rw{i} harmonic {eps:{f}} 1.0 {c + D:{f}}"]
                react[w.name] = (f"w{i}", ("xy", 1.0))
        else:  # SoftWall: A [1 + cos(pi (r - D) / c)], flat 2 A behind the line (r <= D)
            A = w.strength / units.factor("erg")
            law = f"{A:{f}}*(1+cos({np.pi:{f}}*max(r-{D:{f}},0)/{c:{f}}))"
            cmds.append(f'fix w{i} gw{i} wall/lepton {face} v_w{i}p "{law}" {c + D:{f}} units box')
            # fix wall/lepton's vector is the force on the atoms
            react[w.name] = (f"w{i}", ("dim", _FACES[face][0], -1.0))
        cmds.append(f"fix_modify w{i} energy yes")
        energy[w.name] = [("fix", f"w{i}")]
    K_unit = units.factor("dyn") / units.factor("cm") ** 2  # N/mm^2 per dyn/cm^2
    for i, ind in enumerate(spec.indenters):
        cmds += [_group(f"gi{i}", ind.idx),
                 f"fix i{i} gi{i} indent {ind.K / K_unit:{f}} cylinder z v_i{i}x v_i{i}y "
                 f"{float(_cm(ind.radius)):{f}} side out units box",
                 f"fix_modify i{i} energy yes"]
        energy[ind.name] = [("fix", f"i{i}")]
        react[ind.name] = (f"i{i}", ("xy", 1.0))  # fix indent's vector: the force on the indenter
    return cmds, energy, react


def _cm(x):
    return np.asarray(x, float) / units.factor("cm")


def setup_commands(model, spec: LammpsSpec, data_file, big_cutoff_cm, contact_energy=True, offsets=None,
                   moving=False):
    """Commands from ``units`` to the computes: everything but time integration.

    offsets: D (cm) of each wall of ``spec.walls`` (default :func:`wall_offset_cm` at the
    model's rest positions); moving: walls and indenters move with their velocity in LAMMPS
    time (the standalone deck) instead of sitting where they are (in-process).

    Returns (commands, energy) where energy maps each term name to a list of
    where its energy is read: ("thermo", "ebond"), ("compute", id) of a
    ``compute pair``, ("fix", id) or ("contact", id) of a ``compute pair/local force``.
    The contact energy needs ``pair/local``, which LAMMPS refuses once a dipole
    style (no ``single()``) is in the hybrid: contact_energy=False leaves it out.
    """
    f = ".17g"
    c = spec.contact
    nsets = len(c.set_names) if c is not None else 0
    cmds = ["units cgs", "dimension 3", "boundary m m m",
            "atom_style hybrid dipole molecular sphere", "atom_modify map array sort 0 0.0",
            "bond_style harmonic",
            f"read_data {Path(data_file).as_posix()} extra/atom/types {1 + nsets}",
            "group magnets type 5", "group rigid molecule > 1"]
    energy = {}
    if spec.springs:
        energy[spec.springs] = [("thermo", "E_bond")]
    elif len(model.bonds):
        cmds.append("bond_coeff * 0.0 0.0")  # springs not asked for: the bonds stay for topology only
    for s, (pos, mom) in enumerate(spec.sources):
        p, m = _cm(pos), np.asarray(mom) / units.factor("emu")
        cmds += [f"create_atoms {SOURCE} single {p[0]:{f}} {p[1]:{f}} {p[2]:{f}} units box",
                 f"set atom {model.n_atoms + s + 1} dipole {m[0]:{f}} {m[1]:{f}} {m[2]:{f}}"]
    cmds += ["group sources type 6", "group mobile subtract all sources"]
    # sub-styles: (style args, [(type pair, coeffs)], term, energy kind)
    subs = []
    if spec.dipoles:
        rc = big_cutoff_cm if spec.dipole_cutoff is None else float(_cm(spec.dipole_cutoff))
        subs.append((f"lj/cut/dipole/cut 0.0 {rc:{f}}", [(f"{MAGNET} {MAGNET}", "0.0 1.0")],
                     spec.dipoles, "compute"))
    if spec.sources:
        subs.append((f"lj/cut/dipole/cut 0.0 {big_cutoff_cm:{f}}", [(f"{MAGNET} {SOURCE}", "0.0 1.0")],
                     spec.field, "compute"))
    if c is not None:
        if np.isin(c.idx, model.magnets).any():
            raise ParameterError(f"{c.name}: magnet site {c.idx[np.isin(c.idx, model.magnets)][0]} is a "
                                 "contact node; the LAMMPS backend keeps magnet sites out of contact")
        ktab = c.kmat / units.factor("dyn/cm")
        pairs = [(f"{CONTACT_TYPE0 + a} {CONTACT_TYPE0 + b}",
                  f"hooke {ktab[a, b]:{f}} 0.0 tangential linear_nohistory 0.0 0.0")
                 for a in range(nsets) for b in range(a, nsets) if ktab[a, b] > 0]
        subs.append(("granular", pairs, c.name, "contact"))
        ids = c.idx + 1
        for a in range(nsets):
            cmds.append(f"group cset{a} id " + " ".join(map(str, ids[c.setid == a])))
            cmds.append(f"set group cset{a} type {CONTACT_TYPE0 + a}")
        cmds.append(f"group contact type {CONTACT_TYPE0}:{CONTACT_TYPE0 + nsets - 1}")
    if subs:
        styles = [s[0].split()[0] for s in subs]
        cmds += ["pair_style hybrid/overlay " + " ".join(s[0] for s in subs), "pair_coeff * * none"]
        for i, (_, coeffs, term, kind) in enumerate(subs):
            # the same style twice needs its index in pair_coeff and compute pair
            label = styles[i] + (f" {styles[:i + 1].count(styles[i])}" if styles.count(styles[i]) > 1 else "")
            cmds += [f"pair_coeff {types} {label} {args}" for types, args in coeffs]
            if kind == "compute":
                cmds.append(f"compute e{i} all pair {label}")
            elif contact_energy:
                cmds.append(f"compute e{i} contact pair/local force")
            else:
                continue
            energy.setdefault(term, []).append((kind, f"e{i}"))
    else:
        cmds.append("pair_style none")
    # only bonded (1-2) pairs are excluded: contact between second neighbours is real
    cmds.append("special_bonds lj/coul 0.0 1.0 1.0")
    # per-type neighbour collections: the long dipole cutoff must not size the bins and
    # ghost shells of the thousands of atoms that only have short-range partners
    cmds += [f"neighbor {neighbor_skin_cm(spec):{f}} multi", "comm_modify mode multi",
             "neigh_modify every 1 delay 0 check yes",
             "neigh_modify exclude type 6 6"]
    if c is not None:
        cmds += ["comm_modify vel yes", "neigh_modify exclude molecule/intra rigid"]
    # bonds reach across processors: ghosts must cover the longest bond (x 1.5 for stretch)
    lmax = float(_cm(np.max(model.bond_r0, initial=0.0)))
    cmds.append(f"comm_modify cutoff/multi * {max(1.5 * lmax, 0.1):{f}}")
    if spec.field:
        B = np.asarray(spec.B) / units.factor("G")
        cmds += [f"fix fB magnets efield {B[0]:{f}} {B[1]:{f}} {B[2]:{f}}", "fix_modify fB energy yes"]
        energy.setdefault(spec.field, []).append(("fix", "fB"))
    if spec.walls or spec.indenters:
        if offsets is None:
            offsets = [wall_offset_cm(w, model.positions) for w in spec.walls]
        wc, we, _ = wall_commands(spec, offsets)
        cmds += position_commands(spec, offsets, moving=moving) + wc
        energy.update(we)
    shown = [f"c_{i}" for v in energy.values() for k, i in v if k == "compute"]
    fixes = [f"f_{i}" for v in energy.values() for k, i in v if k == "fix"]
    cmds += ["thermo_style custom step pe ebond " + " ".join(shown + fixes), "thermo_modify norm no"]
    return cmds, energy


def md_commands(model, spec, timestep_ms, steps, damping_ms=None, thermo=100, dump=None, seed=12345):
    """Damped MD after :func:`setup_commands`: bodies by ``fix rigid/nve``, the rest by ``fix nve``.

    timestep_ms, damping_ms: ms (Langevin at T = 0, i.e. drag m v / damping); dump: a
    file for ``dump custom`` (id x y mux muy fx fy) every ``thermo`` steps, and at the end.
    """
    f = ".17g"
    s = units.factor("s")
    cmds = ["group elastic subtract mobile rigid", f"timestep {timestep_ms / s:{f}}"]
    nb = int(model.body.max(initial=-1)) + 1
    if nb:
        cmds.append("fix rb rigid rigid/nve molecule force * on on off torque * off off on")
        for name, dof in model.body_dof.items():
            k = model.body_index(name) + 1
            tr, rot = {"fixed": ("off off off", "off"), "translate": ("on on off", "off"),
                       "rotate": ("off off off", "on"), "x": ("on off off", "off"),
                       "y": ("off on off", "off"), "free": ("on on off", "on")}.get(dof, (None, None))
            if tr is None:
                raise ParameterError(f"body {name!r}: dof {dof!r} has no fix rigid form (x, y, free, "
                                     "fixed, translate, rotate)")
            cmds[-1] += f" force {k} {tr} torque {k} off off {rot}"
    cmds.append("fix nv elastic nve")
    if damping_ms:
        cmds.append(f"fix damp mobile langevin 0.0 0.0 {damping_ms / s:{f}} {seed}")
    cmds.append(f"thermo {thermo}")
    if dump:
        cmds += [f"dump d mobile custom {thermo} {dump} id x y mux muy fx fy",
                 "dump_modify d sort id format float %.17g"]
    cmds.append(f"run {int(steps)}")
    return cmds


def write_lammps_input(model, directory, terms=("springs", "dipoles"), field=None, dipole_cutoff=None,
                       extra_terms=(), md=None, name="magase"):
    """Write ``<name>.lam`` (+ rigid-ID file) and ``in.<name>`` into ``directory``.

    terms / field / dipole_cutoff / extra_terms: as for
    :class:`~magase.calculators.MagnetoMechanical`. md: None (the deck ends
    with ``run 0`` and prints the energies) or a dict of :func:`md_commands`
    keywords (timestep_ms, steps, damping_ms, thermo, dump). Walls and indenters start
    where they are now and move with their ``velocity`` in LAMMPS time. Run it with
    ``lmp -in in.<name>`` or ``mpirun -np N lmp -in in.<name>`` inside
    ``directory``. Returns the deck's path.
    """
    from .magneto import MagnetoMechanical

    calc = MagnetoMechanical(model, terms=terms, field=field, dipole_cutoff=dipole_cutoff,
                             extra_terms=extra_terms)
    spec = spec_from_terms(calc.terms)
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    data = write_lammps_data(model, directory / f"{name}.lam", rigid_ids=True,
                             box=deck_box(model, spec))
    cmds, _ = setup_commands(model, spec, data.name, big_cutoff(model, spec),
                             contact_energy=not (spec.dipoles or spec.sources), moving=True)
    body = [f"# magase deck for {model!r}", "# units cgs: cm, g, s, dyn, erg, G; run with: lmp -in "
            f"in.{name}"] + cmds
    body += ["run 0"] if md is None else md_commands(model, spec, **md)
    path = directory / f"in.{name}"
    path.write_text("\n".join(body) + "\n")
    return path


def neighbor_skin_cm(spec):
    """LAMMPS' neighbour skin (cm): the contact term's Verlet skin, else LAMMPS' cgs default."""
    c = spec.contact
    return 0.1 if c is None else float(_cm(max(c.nlist.skin, 1e-6)))


def deck_box(model, spec, pad_cm=0.5):
    """Initial box (3, 2) cm holding the atoms and every field source."""
    pts = np.zeros((model.n_atoms, 3))
    pts[:, :2] = model.positions
    if spec.sources:
        pts = np.vstack([pts] + [p[None] for p, _ in spec.sources])
    x = _cm(pts)
    return np.column_stack([x.min(0) - pad_cm, x.max(0) + pad_cm])


def big_cutoff(model, spec):
    """A dipole cutoff (cm) beyond every pair, for "all pairs": twice the span of atoms and sources."""
    box = deck_box(model, spec)
    return 2.0 * float(np.linalg.norm(box[:, 1] - box[:, 0]))
