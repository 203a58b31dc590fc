"""LAMMPS data files in the paper's style, to and from a :class:`magase.model.Model`.

The published inputs of Alkuino & Zhang (2024) use ``units cgs``,
``atom_style hybrid dipole molecular sphere`` and ``bond_style harmonic`` with
one bond type per bond (so every bond keeps its own stiffness and rest
length). An Atoms line is::

    id type x y z  q mux muy muz  molecule  diameter density

Atom types, as the paper uses them (and as :func:`write_lammps_data` writes):

====  ==============================================================
1     elastic node
2     elastic boundary node (a sphere of the contact diameter)
3     rigid node
4     rigid boundary node (a sphere of the contact diameter, if any)
5     magnet site: carries the body's dipole; a small sphere so that
      LAMMPS rotates its moment with the body
6     field source (a fixed physical dipole; written by the deck only)
====  ==============================================================

Masses follow LAMMPS' sphere convention: a point atom (diameter 0) has mass
= ``density``; a finite sphere has mass = density * pi d^3 / 6, even in
planar models (the published files are built that way: the nodal masses of
a beam case and magnet add up to area x depth x 7.5 g/cm^3 only with it).

Rigid bodies: the paper groups atoms into bodies with an atomfile (the
"rigid-ID" file: a count, then ``id value`` lines, 0 = not rigid, k = body
k) used as ``fix rigid/nve custom v_body``. Without one, every molecule of
rigid-typed atoms (3, 4, 5) is one body. The writer gives body k molecule
k + 2 (elastic atoms molecule 1), so ``fix rigid/nve molecule`` works too.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import units
from ..errors import MagaseError

#: atom types of the paper's data files
ELASTIC, ELASTIC_BOUNDARY, RIGID, RIGID_BOUNDARY, MAGNET, SOURCE = 1, 2, 3, 4, 5, 6

_SECTIONS = ("Masses", "Bond Coeffs", "Atoms", "Velocities", "Bonds", "Pair Coeffs",
             "Angles", "Angle Coeffs", "Dihedrals", "Impropers")


class LammpsDataError(MagaseError):
    """A LAMMPS data or rigid-ID file is unreadable or not in the supported style."""


@dataclass
class LammpsData:
    """The contents of a data file, in the file's own units (cgs for the paper's files).

    Per atom (N, in file order): ``ids``, ``types``, ``x`` (N, 3) cm,
    ``q``, ``mu`` (N, 3) erg/G, ``molecule``, ``diameter`` cm, ``density``
    (g, or g/cm^3 for finite spheres). Per bond (B): ``bonds`` (B, 2) atom
    *indices* (0-based rows, not IDs), ``bond_k`` dyn/cm (U = K (r - r0)^2),
    ``bond_r0`` cm. ``box`` (3, 2) cm; ``n_atom_types``; ``velocities``
    (N, 3) cm/s or None.
    """

    ids: np.ndarray
    types: np.ndarray
    x: np.ndarray
    q: np.ndarray
    mu: np.ndarray
    molecule: np.ndarray
    diameter: np.ndarray
    density: np.ndarray
    bonds: np.ndarray
    bond_k: np.ndarray
    bond_r0: np.ndarray
    box: np.ndarray
    n_atom_types: int = 5
    velocities: np.ndarray | None = None
    title: str = "LAMMPS DATA FILE"
    extra: dict = field(default_factory=dict)

    @property
    def masses(self) -> np.ndarray:
        """Per-atom masses (g) by LAMMPS' sphere rule (see the module docstring)."""
        return sphere_mass(self.diameter, self.density)


def sphere_mass(diameter, density):
    """Mass of an atom of atom_style sphere: density for d = 0, else density * pi d^3 / 6."""
    d = np.asarray(diameter, float)
    rho = np.asarray(density, float)
    return np.where(d > 0, rho * math.pi / 6.0 * d**3, rho)


def sphere_density(diameter, mass):
    """Inverse of :func:`sphere_mass`: the ``density`` column for a given mass (g)."""
    d = np.asarray(diameter, float)
    m = np.asarray(mass, float)
    vol = math.pi / 6.0 * d**3
    return np.where(d > 0, m / np.where(d > 0, vol, 1.0), m)


def _read_lines(path, what="LAMMPS data file"):
    """The text lines of ``path``; a missing, unreadable or binary file is a LammpsDataError naming it."""
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except FileNotFoundError:
        raise LammpsDataError(f"{path}: no such {what}") from None
    except IsADirectoryError:
        raise LammpsDataError(f"{path}: is a folder, not a {what}") from None
    except UnicodeDecodeError as exc:
        line = exc.object[:exc.start].count(b"\n") + 1
        raise LammpsDataError(f"{path}: line {line}: not a text file (undecodable byte 0x{exc.object[exc.start]:02x}); "
                              f"expected a {what}") from None
    except OSError as exc:
        raise LammpsDataError(f"{path}: cannot read the {what} ({exc.strerror or exc})") from None
    if "\x00" in text:
        line = text[:text.index("\x00")].count("\n") + 1
        raise LammpsDataError(f"{path}: line {line}: not a text file (a NUL byte); expected a {what}")
    return text.splitlines()


def _split_sections(path):
    """Title, header [(line number, text)] and {section name: [(line number, text)]} (comments stripped)."""
    lines = _read_lines(path)
    if not lines:
        raise LammpsDataError(f"{path}: the file is empty; expected a LAMMPS data file")
    header, sections, current = [], {}, None
    title = lines[0].strip()
    for no, raw in enumerate(lines[1:], start=2):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        name = next((s for s in _SECTIONS if line == s), None)
        if name is not None:
            current = sections.setdefault(name, [])
        elif current is None:
            header.append((no, line))
        else:
            current.append((no, line))
    return title, header, sections


_COLUMNS = {"Atoms": "id type x y z q mux muy muz molecule diameter density", "Velocities": "id vx vy vz",
            "Bond Coeffs": "type K r0", "Bonds": "id type atom1 atom2"}


def _table(lines, ncol, what, path):
    """(rows, ncol) floats from [(line number, text)]; a short or non-numeric row names its line."""
    arr = np.empty((len(lines), ncol))
    cols = _COLUMNS.get(what, f"{ncol} numbers")
    for r, (no, text) in enumerate(lines):
        tok = text.split()
        if len(tok) < ncol:
            raise LammpsDataError(f"{path}: line {no}: {what} line has {len(tok)} columns, expected {ncol} "
                                  f"({cols}): {text[:80]!r}")
        try:
            arr[r] = [float(t) for t in tok[:ncol]]
        except ValueError:
            bad = next(t for t in tok[:ncol] if not _is_number(t))
            raise LammpsDataError(f"{path}: line {no}: {what} line has a non-numeric value {bad!r} "
                                  f"({cols}): {text[:80]!r}") from None
    return arr


def _is_number(t):
    try:
        float(t)
        return True
    except ValueError:
        return False


def parse_lammps_data(path) -> LammpsData:
    """Read a data file of ``atom_style hybrid dipole molecular sphere`` with harmonic bonds."""
    path = Path(path)
    title, header, sec = _split_sections(path)
    counts, box = {}, np.array([[-1.0, 1.0]] * 3)
    for no, line in header:
        tok = line.split()
        try:
            if len(tok) >= 4 and tok[2] + tok[3] in ("xloxhi", "yloyhi", "zlozhi"):
                box["xyz".index(tok[2][0])] = float(tok[0]), float(tok[1])
            elif len(tok) >= 2:
                counts[" ".join(tok[1:])] = int(tok[0])
            else:
                raise ValueError(line)
        except ValueError:
            raise LammpsDataError(f"{path}: line {no}: header line {line[:80]!r} is not 'COUNT atoms', "
                                  "'COUNT bond types', 'LO HI xlo xhi' ...") from None
    n, nb = counts.get("atoms", 0), counts.get("bonds", 0)
    if "Atoms" not in sec or len(sec["Atoms"]) != n:
        raise LammpsDataError(f"{path}: header says {n} atoms, Atoms section has "
                              f"{len(sec.get('Atoms', []))} lines")
    a = _table(sec["Atoms"], 12, "Atoms", path)
    ids = a[:, 0].astype(np.int64)
    order = np.argsort(ids, kind="stable")  # keep IDs ascending: rows = atoms in ID order
    a, ids = a[order], ids[order]
    row_of = {int(i): r for r, i in enumerate(ids)}
    vel = None
    if "Velocities" in sec:
        v = _table(sec["Velocities"], 4, "Velocities", path)
        vel = np.zeros((n, 3))
        try:
            vel[[row_of[int(i)] for i in v[:, 0]]] = v[:, 1:4]
        except KeyError as exc:
            raise LammpsDataError(f"{path}: Velocities section refers to unknown atom ID {exc}") from None
    coeff = {}
    if nb:
        c = _table(sec.get("Bond Coeffs", []), 3, "Bond Coeffs", path)
        coeff = {int(t): (k, r0) for t, k, r0 in c}
    b = _table(sec.get("Bonds", []), 4, "Bonds", path) if nb else np.zeros((0, 4))
    if len(b) != nb:
        raise LammpsDataError(f"{path}: header says {nb} bonds, Bonds section has {len(b)} lines")
    try:
        bonds = np.array([[row_of[int(i)], row_of[int(j)]] for i, j in b[:, 2:4]], np.int64).reshape(-1, 2)
        kr = np.array([coeff[int(t)] for t in b[:, 1]], float).reshape(-1, 2)
    except KeyError as exc:
        raise LammpsDataError(f"{path}: Bonds section refers to unknown atom ID or bond type {exc}") from None
    return LammpsData(
        ids=ids, types=a[:, 1].astype(np.int64), x=a[:, 2:5].copy(), q=a[:, 5].copy(),
        mu=a[:, 6:9].copy(), molecule=a[:, 9].astype(np.int64), diameter=a[:, 10].copy(),
        density=a[:, 11].copy(), bonds=bonds, bond_k=kr[:, 0].copy(), bond_r0=kr[:, 1].copy(),
        box=box, n_atom_types=counts.get("atom types", int(a[:, 1].max())), velocities=vel,
        title=title)


def write_data(data: LammpsData, path) -> Path:
    """Write ``data`` as a data file that ``read_data`` (and :func:`parse_lammps_data`) reads.

    Every bond gets its own bond type (the paper's layout) so that per-bond
    K and r0 need no extra machinery; 17 significant digits keep the round
    trip exact.
    """
    path = Path(path)
    n, nb = len(data.ids), len(data.bonds)
    f = ".17g"
    out = [f"{data.title}\n", f"{n} atoms", f"{nb} bonds", "",
           f"{data.n_atom_types} atom types", f"{max(nb, 1)} bond types", ""]
    out += [f"{lo:{f}} {hi:{f}} {ax}lo {ax}hi" for (lo, hi), ax in zip(data.box, "xyz")]
    out += ["", "Bond Coeffs  # harmonic", ""]
    out += [f"{t + 1} {k:{f}} {r0:{f}}" for t, (k, r0) in enumerate(zip(data.bond_k, data.bond_r0))]
    if nb == 0:
        out.append("1 0 1")
    out += ["", "Atoms  # hybrid dipole molecular sphere", ""]
    cols = np.column_stack([data.x, data.q, data.mu, data.diameter, data.density])
    for i, t, m, c in zip(data.ids, data.types, data.molecule, cols):
        x, q, mu, dd = c[0:3], c[3], c[4:7], c[7:9]
        out.append(f"{i} {t} {x[0]:{f}} {x[1]:{f}} {x[2]:{f}} {q:{f}} {mu[0]:{f}} {mu[1]:{f}} "
                   f"{mu[2]:{f}} {m} {dd[0]:{f}} {dd[1]:{f}}")
    if data.velocities is not None:
        out += ["", "Velocities", ""]
        out += [f"{i} {v[0]:{f}} {v[1]:{f}} {v[2]:{f}} 0 0 0" for i, v in zip(data.ids, data.velocities)]
    if nb:
        out += ["", "Bonds", ""]
        ids = data.ids
        out += [f"{b + 1} {b + 1} {ids[i]} {ids[j]}" for b, (i, j) in enumerate(data.bonds)]
    path.write_text("\n".join(out) + "\n")
    return path


def read_rigid_ids(path, ids=None) -> np.ndarray:
    """Body value (0 = not rigid, k >= 1 = body k) per atom from a rigid-ID atomfile.

    The file is LAMMPS' ``variable atomfile`` format: a count line, then
    ``id value`` lines. With ``ids`` (the data file's atom IDs) the result is
    in that order and every atom must be listed.
    """
    rows = [(no, ln.split("#", 1)[0].split()) for no, ln in enumerate(_read_lines(path, "rigid-ID file"), 1)]
    rows = [(no, r) for no, r in rows if r]
    if not rows or len(rows[0][1]) != 1 or not rows[0][1][0].isdigit():
        got = " ".join(rows[0][1]) if rows else "an empty file"
        raise LammpsDataError(f"{path}: line {rows[0][0] if rows else 1}: expected the atom count alone on the "
                              f"first line of a rigid-ID file, got {got!r}")
    count = int(rows[0][1][0])
    body = {}
    for no, r in rows[1:count + 1]:
        try:
            if len(r) < 2:
                raise ValueError
            body[int(r[0])] = int(round(float(r[1])))
        except ValueError:
            raise LammpsDataError(f"{path}: line {no}: expected 'atom-ID body' (two numbers), got "
                                  f"{' '.join(r)[:80]!r}") from None
    if len(body) != count:
        raise LammpsDataError(f"{path}: count line says {count} atoms, found {len(body)}")
    if ids is None:
        return np.array([body[i] for i in sorted(body)], np.int64)
    missing = [int(i) for i in ids if int(i) not in body]
    if missing:
        raise LammpsDataError(f"{path}: atom IDs {missing[:5]} of the data file are not listed")
    return np.array([body[int(i)] for i in ids], np.int64)


def write_rigid_ids(path, ids, body) -> Path:
    """Write a rigid-ID atomfile: body value 0 for non-rigid atoms, k + 1 for body k."""
    path = Path(path)
    lines = [str(len(ids))] + [f"{i} {b + 1 if b >= 0 else 0}" for i, b in zip(ids, body)]
    path.write_text("\n".join(lines) + "\n")
    return path


# ---------------------------------------------------------------- Model <-> data

_PART_NAMES = {ELASTIC: "elastic", ELASTIC_BOUNDARY: "elastic_boundary", RIGID: "rigid",
               RIGID_BOUNDARY: "rigid_boundary", MAGNET: "magnet"}


def read_lammps_data(path, rigid_ids=None):
    """A :class:`magase.model.Model` from a paper-style LAMMPS data file (``units cgs``).

    path: the data file; rigid_ids: optional rigid-ID atomfile (see the module
    docstring) grouping atoms into bodies; without it each molecule of
    rigid-typed atoms (types 3-5) is a body. Converted to internal units:
    positions cm -> mm, bond K dyn/cm -> N/mm (U = K (r - r0)^2 in both),
    r0 cm -> mm, moments erg/G -> A m^2, masses g. Contact radius = half the
    diameter of types 2 and 4 (the magnet site's diameter only sets its
    inertia in LAMMPS and is not a contact radius). ``part`` is the atom type
    (names in ``part_names``); the model has no triangles.
    """
    from ..model import Model

    d = parse_lammps_data(path)
    if np.abs(d.x[:, 2]).max(initial=0.0) > 0:
        i = int(np.argmax(np.abs(d.x[:, 2])))
        raise LammpsDataError(f"{path}: atom ID {d.ids[i]} has z = {d.x[i, 2]}; expected a planar model (z = 0)")
    unknown = sorted(set(d.types.tolist()) - set(_PART_NAMES))
    if unknown:
        raise LammpsDataError(f"{path}: atom types {unknown} are not among the paper's types 1-5")
    if rigid_ids is not None:
        val = read_rigid_ids(rigid_ids, d.ids)
        rigid = val > 0
    else:
        rigid = d.types >= RIGID
        val = np.where(rigid, d.molecule, 0)
    body = np.full(len(d.ids), -1, np.int64)
    if rigid.any():
        _, body[rigid] = np.unique(val[rigid], return_inverse=True)
    loose = np.flatnonzero((d.types >= RIGID) & ~rigid)
    if len(loose):
        raise LammpsDataError(f"{path}: atom ID {d.ids[loose[0]]} has rigid type {d.types[loose[0]]} "
                              f"but body 0 in {rigid_ids}")
    boundary = np.isin(d.types, (ELASTIC_BOUNDARY, RIGID_BOUNDARY))
    cm, dyn_cm, emu = units.factor("cm"), units.factor("dyn/cm"), units.factor("emu")
    model = Model(
        positions=d.x[:, :2] * cm, masses=d.masses * units.factor("g"), body=body,
        bonds=d.bonds, bond_k=d.bond_k * dyn_cm, bond_r0=d.bond_r0 * cm, dipole=d.mu * emu,
        part=d.types, boundary=boundary, radius=np.where(boundary, 0.5 * d.diameter * cm, 0.0),
        part_names={t: n for t, n in _PART_NAMES.items() if (d.types == t).any()},
        info={"source": str(path), "rigid_ids": None if rigid_ids is None else str(rigid_ids)})
    return model


def model_to_data(model, positions=None, dipoles=None, box=None, n_atom_types=5) -> LammpsData:
    """The :class:`LammpsData` (cgs) of ``model`` (optionally at other positions / moments).

    positions: (N, 2) mm, default the rest positions; dipoles: (N, 3) A m^2,
    default the rest moments; box: (3, 2) cm, default the bounding box with a
    margin. A magnet site gets the diameter of the shortest bond (the paper's
    choice: a sphere so that LAMMPS rotates its moment, too small to matter
    for the body's inertia); contact nodes the diameter 2 x radius.
    """
    cm, emu = units.factor("cm"), units.factor("emu")
    n = model.n_atoms
    pos = np.asarray(model.positions if positions is None else positions, float)[:, :2] / cm
    mu = np.asarray(model.dipole if dipoles is None else dipoles, float) / emu
    magnet = np.abs(model.dipole).sum(1) > 0
    rigid = model.body >= 0
    contact = model.radius > 0
    types = np.where(rigid, np.where(contact | model.boundary, RIGID_BOUNDARY, RIGID),
                     np.where(contact | model.boundary, ELASTIC_BOUNDARY, ELASTIC))
    types[magnet] = MAGNET
    diameter = 2.0 * model.radius / cm
    if magnet.any():
        lengths = np.asarray(model.bond_r0, float)
        lengths = lengths[lengths > 0]
        span = np.ptp(model.positions, axis=0).max() if n > 1 else 1.0
        dmag = lengths.min() / cm if lengths.size else 1e-3 * max(span, 1.0) / cm
        diameter[magnet & ~contact] = dmag
    x = np.zeros((n, 3))
    x[:, :2] = pos
    if box is None:
        lo, hi = x.min(0), x.max(0)
        pad = 0.05 * max(float((hi - lo).max()), 1e-3) + 0.1
        box = np.column_stack([lo - pad, hi + pad])
    return LammpsData(
        ids=np.arange(1, n + 1), types=types.astype(np.int64), x=x, q=np.zeros(n), mu=mu,
        molecule=np.where(rigid, model.body + 2, 1), diameter=diameter,
        density=sphere_density(diameter, model.masses / units.factor("g")), bonds=model.bonds.copy(),
        bond_k=model.bond_k / units.factor("dyn/cm"), bond_r0=model.bond_r0 / cm,
        box=np.asarray(box, float), n_atom_types=max(int(n_atom_types), int(types.max(initial=1))),
        title=f"LAMMPS data file written by magase: {model!r}")


def write_lammps_data(model, path, rigid_ids=False, **kw) -> Path:
    """Write ``model`` as a paper-style data file (cgs); see :func:`model_to_data` for ``kw``.

    rigid_ids: also write the rigid-ID atomfile ``<stem>-rigid-ID.txt`` beside it.
    Returns the data file's path.
    """
    data = model_to_data(model, **kw)
    path = write_data(data, path)
    if rigid_ids:
        write_rigid_ids(path.with_name(path.stem + "-rigid-ID.txt"), data.ids, model.body)
    return path
