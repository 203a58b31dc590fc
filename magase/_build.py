"""Mesh + materials -> Model arrays (used by :meth:`magase.model.Model.from_mesh`)."""
from __future__ import annotations

import math

import numpy as np

from .errors import MissingGroupError, ModelError
from .model import Elastic, Magnet, Rigid, magnet_moment, members


def _material_table(mesh, materials):
    groups = dict(mesh.groups)
    unknown = [k for k in materials if k not in groups and k not in groups.values()]
    if unknown:
        raise MissingGroupError(f"{mesh.source}: materials given for {unknown}, which the mesh lacks; "
                                f"groups present: {sorted(groups)}")
    by_id = {}
    for key, mat in materials.items():
        gid = groups[key] if key in groups else int(key)
        if not isinstance(mat, (Elastic, Rigid, Magnet)):
            raise ModelError(f"group {key!r}: material must be Elastic, Rigid or Magnet, got {type(mat).__name__}")
        by_id[gid] = (key, mat)
    missing = [n for n, g in groups.items() if g not in by_id and (mesh.tri_group == g).any()]
    if missing:
        raise ModelError(f"{mesh.source}: no material for group(s) {missing}; every 2D group needs one")
    for key, mat in by_id.values():
        for attr in ("thickness", "density") + (("E",) if isinstance(mat, Elastic) else ()):
            v = getattr(mat, attr)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ModelError(f"group {key!r}: {attr} = {v!r} must be a finite number > 0")
    return by_id


def build_model(cls, mesh, materials, springs="regular", keep_interior=False):
    if springs not in ("regular", "area"):
        raise ModelError(f"springs must be 'regular' or 'area', got {springs!r}")
    table = _material_table(mesh, materials)
    P, T = len(mesh.points), len(mesh.triangles)
    tri = mesh.triangles
    gid = mesh.tri_group
    kinds = {g: m.kind for g, (_, m) in table.items()}
    is_el = np.array([kinds[g] == "elastic" for g in gid])
    thick = np.array([table[g][1].thickness for g in gid])
    dens = np.array([table[g][1].density for g in gid])

    tri_body, body_names = _rigid_bodies(mesh, table, is_el)
    node_body = np.full(P, -1, np.int64)
    rt = np.flatnonzero(tri_body >= 0)
    for k in range(3):
        nodes, bodies = tri[rt, k], tri_body[rt]
        clash = (node_body[nodes] >= 0) & (node_body[nodes] != bodies)
        if clash.any():
            j = int(np.flatnonzero(clash)[0])
            raise ModelError(f"mesh node {nodes[j]} belongs to two rigid bodies, "
                             f"{body_names[node_body[nodes[j]]]!r} and {body_names[bodies[j]]!r}; "
                             "join them into one body or separate them with elastic material")
        node_body[nodes] = bodies

    # lumped masses: each triangle's mass split evenly over its nodes
    tmass = mesh.areas * thick * dens
    node_mass = np.bincount(tri.ravel(), weights=np.repeat(tmass / 3.0, 3).reshape(-1, 3).ravel(),
                            minlength=P)
    on_boundary = np.zeros(P, bool)
    on_boundary[mesh.boundary_edges.ravel()] = True
    touches_elastic = np.zeros(P, bool)
    touches_elastic[tri[is_el].ravel()] = True
    keep = np.ones(P, bool) if keep_interior else (node_body < 0) | on_boundary | touches_elastic

    # magnet sites: one new atom per magnet part at its area centroid
    sites = []  # (position, body, dipole, part id, mass placeholder)
    for g, (name, m) in sorted(table.items()):
        if m.kind != "magnet":
            continue
        d = np.asarray(m.direction, float).reshape(-1)
        if d.shape != (3,) or not np.isfinite(d).all() or np.linalg.norm(d) == 0:
            raise ModelError(f"magnet {name!r}: direction {m.direction!r} must be a nonzero 3-vector")
        in_g = np.flatnonzero(gid == g)
        of_body = members(tri_body[in_g], len(body_names))  # one sort, not a mask per magnet
        for b in np.unique(tri_body[in_g]):  # one site per separate magnet of the group
            ts = in_g[of_body[b]]
            area = mesh.areas[ts].sum()
            cent = (mesh.areas[ts, None] * mesh.points[tri[ts]].mean(1)).sum(0) / area
            mom = magnet_moment(m, area, name) * d / np.linalg.norm(d)
            sites.append((cent, int(b), mom, g))

    old = np.flatnonzero(keep)
    new_index = np.full(P, -1, np.int64)
    new_index[old] = np.arange(len(old))
    n_mesh = len(old)
    N = n_mesh + len(sites)
    pos = np.zeros((N, 2))
    pos[:n_mesh] = mesh.points[old]
    body = np.full(N, -1, np.int64)
    body[:n_mesh] = node_body[old]
    dipole = np.zeros((N, 3))
    part = np.zeros(N, np.int64)
    # a node's part: its elastic group if it touches one, else its rigid group
    order = np.argsort(~is_el, kind="stable")[::-1]  # rigid first, elastic overwrite
    node_part = np.zeros(P, np.int64)
    for k in range(3):
        node_part[tri[order, k]] = gid[order]
    part[:n_mesh] = node_part[old]
    masses = np.zeros(N)
    masses[:n_mesh] = node_mass[old]
    for s, (c, b, mom, g) in enumerate(sites):
        pos[n_mesh + s] = c
        body[n_mesh + s] = b
        dipole[n_mesh + s] = mom
        part[n_mesh + s] = g
    if not keep_interior or sites:
        _rigid_masses(masses, pos, body, node_mass, node_body, mesh.points, keep, n_mesh, len(body_names))

    # springs: every elastic triangle adds to each of its edges
    eot = mesh.edge_of_tri[is_el]
    E = np.array([table[g][1].E for g in gid[is_el]])
    h = thick[is_el]
    if springs == "regular":
        contrib = np.repeat((math.sqrt(3.0) / 8.0 * E * h)[:, None], 3, axis=1)
    else:
        elen = np.linalg.norm(mesh.points[mesh.edges[eot][..., 0]] - mesh.points[mesh.edges[eot][..., 1]], axis=-1)
        contrib = (E * h * mesh.areas[is_el])[:, None] / (2.0 * elen**2)
    k_edge = np.bincount(eot.ravel(), weights=contrib.ravel(), minlength=len(mesh.edges))
    ei = np.flatnonzero(k_edge > 0)
    e = mesh.edges[ei]
    nb = node_body[e]
    rigid_pair = (nb[:, 0] >= 0) & (nb[:, 0] == nb[:, 1])  # both ends in one body: constant length
    ei, e = ei[~rigid_pair], e[~rigid_pair]
    bonds = new_index[e]
    r0 = np.linalg.norm(mesh.points[e[:, 0]] - mesh.points[e[:, 1]], axis=1)

    # boundary and contact radius: half the longer incident boundary edge (diameter = edge, as the paper)
    be = mesh.boundary_edges
    blen = np.linalg.norm(mesh.points[be[:, 0]] - mesh.points[be[:, 1]], axis=1)
    longest = np.zeros(P)
    np.maximum.at(longest, be[:, 0], blen)
    np.maximum.at(longest, be[:, 1], blen)
    boundary = np.zeros(N, bool)
    boundary[:n_mesh] = on_boundary[old]
    radius = np.zeros(N)
    radius[:n_mesh] = 0.5 * longest[old]

    tkeep = keep[tri].all(1)
    model = cls(positions=pos, masses=masses, body=body, bonds=bonds, bond_k=k_edge[ei], bond_r0=r0,
                dipole=dipole, part=part, boundary=boundary, radius=radius,
                triangles=new_index[tri[tkeep]], boundary_edges=new_index[be],
                mesh_node=np.concatenate([old, np.full(len(sites), -1)]), body_names=body_names,
                part_names={g: n for g, (n, _) in table.items()}, materials={n: m for n, m in table.values()},
                info={"mesh": mesh.source, "springs": springs, "keep_interior": bool(keep_interior)})
    return model


def _rigid_bodies(mesh, table, is_el):
    """Body index of each triangle (-1 elastic) and the body names.

    Rigid triangles with the same body name form one body per connected piece:
    a group that holds nine separate magnets gives nine bodies, named
    ``name#1`` ... ``name#9`` by centroid (y, then x). Pieces that touch (a
    magnet in its case) share a body.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    tri, gid = mesh.triangles, mesh.tri_group
    rt = np.flatnonzero(~is_el)
    names = []
    for _, (_, m) in sorted(table.items()):
        if m.kind != "elastic" and m.body not in names:
            names.append(m.body)
    tri_name = np.full(len(tri), -1, np.int64)
    for t in rt:
        tri_name[t] = names.index(table[gid[t]][1].body)
    tri_body = np.full(len(tri), -1, np.int64)
    body_names = []
    if len(rt) == 0:
        return tri_body, body_names
    P = len(mesh.points)
    for k, name in enumerate(names):
        ts = rt[tri_name[rt] == k]
        t = tri[ts]
        g = coo_matrix((np.ones(2 * len(ts)), (np.r_[t[:, 0], t[:, 1]], np.r_[t[:, 1], t[:, 2]])),
                       shape=(P, P))
        _, lab = connected_components(g, directed=False)
        comp = lab[t[:, 0]]
        pieces = np.unique(comp)
        if len(pieces) == 1:
            tri_body[ts] = len(body_names)
            body_names.append(name)
            continue
        cents = []
        for c in pieces:
            sel = comp == c
            a = mesh.areas[ts[sel]]
            cent = (a[:, None] * mesh.points[t[sel]].mean(1)).sum(0) / a.sum()
            cents.append((round(cent[1], 6), round(cent[0], 6), c))
        for j, (_, _, c) in enumerate(sorted(cents), start=1):
            tri_body[ts[comp == c]] = len(body_names)
            body_names.append(f"{name}#{j}")
    return tri_body, body_names


def _rigid_masses(masses, pos, body, node_mass, node_body, points, keep, n_mesh, K):
    """Give each body's kept atoms its full lumped mass M and moment of inertia I.

    The dropped interior mass would otherwise vanish. Kept mesh nodes are
    scaled by s and the magnet sites get mass mu each, solving
    s A + mu n = M and s B + mu D = I (A, B: mass and inertia of the kept
    nodes; n, D: count and sum of squared distances of the sites). Without
    sites, or where that has no positive solution, only M is matched.
    """
    # each body's members, ascending (as a mask would select them), found once: a mask per body
    # was O(K x N), an hour for 1e4 magnets in 1e6 nodes
    full_of, mine_of = members(node_body, K), members(body, K)
    for k in range(K):
        full = full_of[k]
        M = node_mass[full].sum()
        c = (node_mass[full, None] * points[full]).sum(0) / M
        I = (node_mass[full] * ((points[full] - c) ** 2).sum(1)).sum()
        mine = mine_of[k]
        nodes = mine[mine < n_mesh]
        sites = mine[mine >= n_mesh]
        A = masses[nodes].sum()
        Bm = (masses[nodes] * ((pos[nodes] - c) ** 2).sum(1)).sum()
        n = len(sites)
        D = ((pos[sites] - c) ** 2).sum()
        s = mu = -1.0
        if n and A > 0:
            det = A * D - n * Bm
            if det != 0:
                s = (M * D - n * I) / det
                mu = (A * I - Bm * M) / det
        if not (s > 0 and mu > 0):
            if n == 0:
                s, mu = (M / A if A > 0 else 1.0), 0.0
            else:  # sites near the rim or no nodes: keep M, give the sites a fair share
                mu = M / (n + len(nodes))
                s = (M - n * mu) / A if A > 0 else 0.0
        masses[nodes] *= s
        masses[sites] = mu
