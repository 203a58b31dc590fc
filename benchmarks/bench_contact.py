"""Contact evaluation speed: steady state (no list rebuild), rebuild, and the dissipative path.

A cellular-solid-like set of boundary nodes: ``rings`` closed loops of
``per_ring`` nodes (bonded along each loop, so neighbours on a loop are
excluded), contact radius half the node spacing, loops on a square grid
pressed slightly into each other so that neighbouring loops touch.

    /work/venv/bin/python benchmarks/bench_contact.py            # 5,000 nodes
    /work/venv/bin/python benchmarks/bench_contact.py --smoke    # 500 nodes, a second

Each call's positions are the rest positions plus fresh noise (well inside
half the skin), so the steady-state figure includes the skin check and the
force loop but no rebuild. The target (issue #3) is 0.1 ms for 5,000 nodes.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from magase.calculators.base import State  # noqa: E402
from magase.calculators.contact import Contact  # noqa: E402
from magase.calculators.neighbors import brute_force_pairs  # noqa: E402


def rings_model(rings=50, per_ring=100, spacing=0.5, squeeze=0.02, seed=0):
    R = per_ring * spacing / (2 * np.pi)
    side = int(np.ceil(np.sqrt(rings)))
    pitch = 2 * R + spacing * (1.0 - squeeze * 10)  # loops overlap by a fraction of a radius
    th = np.arange(per_ring) * 2 * np.pi / per_ring
    pos, bonds = [], []
    for k in range(rings):
        cx, cy = (k % side) * pitch, (k // side) * pitch
        pos.append(np.stack([cx + R * np.cos(th), cy + R * np.sin(th)], 1))
        i = k * per_ring + np.arange(per_ring)
        bonds.append(np.stack([i, np.roll(i, -1)], 1))
    pos = np.concatenate(pos)
    n = len(pos)
    rng = np.random.default_rng(seed)
    return SimpleNamespace(positions=pos, radius=np.full(n, 0.5 * spacing), body=np.full(n, -1),
                           part=np.zeros(n, int), part_names={0: "ela"}, body_names=[],
                           bonds=np.concatenate(bonds), triangles=np.zeros((0, 3), int),
                           masses=rng.uniform(0.5e-3, 1.5e-3, n), boundary=np.ones(n, bool))


def packed_model(n=5000, spacing=0.5, squeeze=0.02):
    """Worst case: a hexagonal packing of unbonded disks, each overlapping its six neighbours."""
    cols = int(np.sqrt(n))
    k = np.arange(n)
    pos = np.stack([(k % cols) * spacing + 0.5 * spacing * ((k // cols) % 2),
                    (k // cols) * spacing * np.sqrt(3) / 2], 1)
    r = 0.5 * spacing * (1 + squeeze)
    return SimpleNamespace(positions=pos, radius=np.full(n, r), body=np.full(n, -1), part=np.zeros(n, int),
                           part_names={0: "ela"}, body_names=[], bonds=np.zeros((0, 2), int),
                           triangles=np.zeros((0, 3), int), masses=np.full(n, 1e-3), boundary=np.ones(n, bool))


def time_calls(term, configs, n_calls, with_vel=False):
    n = len(configs[0])
    state = State(positions=configs[0], dipoles=np.zeros((n, 3)), velocities=None,
                  forces=np.zeros((n, 2)), torques=np.zeros(n), magnets=np.zeros(0, int))
    vel = np.zeros((n, 2)) if with_vel else None
    for c in configs:  # warm up (compilation, first build)
        state.positions = c
        term.compute(state)
    builds = term.nlist.n_builds
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        for k in range(n_calls):
            state.positions = configs[k % len(configs)]
            state.velocities = vel
            state.forces[:] = 0.0
            term.compute(state)
        best = min(best, (time.perf_counter() - t0) / n_calls)
    return best, term.nlist.n_builds - builds


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--smoke", action="store_true", help="500 nodes, few calls")
    args = ap.parse_args(argv)
    rings, calls = (5, 200) if args.smoke else (50, 2000)
    model = rings_model(rings=rings)
    n = len(model.positions)
    rng = np.random.default_rng(1)
    contact = Contact(10.0)  # default skin: half the largest radius = 0.125 mm
    contact.bind(model)
    skin = contact.nlist.skin
    configs = [np.ascontiguousarray(model.positions + rng.uniform(-0.1, 0.1, (n, 2)) * skin) for _ in range(16)]

    t_steady, rebuilds = time_calls(contact, configs, calls)
    pairs = len(contact.nlist.pairs)
    touching = contact.results()["contact_count"]
    assert rebuilds == 0, "steady state must not rebuild"

    t0 = time.perf_counter()
    for _ in range(20):
        contact.nlist.invalidate()
        contact.nlist.update(configs[0])
    t_build = (time.perf_counter() - t0) / 20

    friction = Contact(10.0, damping=5.0, tangential_stiffness=10.0, friction=0.3)
    friction.bind(model)
    t_fric, _ = time_calls(friction, configs, calls, with_vel=True)

    c = contact
    t0 = time.perf_counter()
    brute = brute_force_pairs(configs[0], c.idx, c.rad, c.setid, c.kmat > 0, c.nlist.body, c.nlist.excl, skin)
    t_brute = time.perf_counter() - t0
    t0 = time.perf_counter()
    brute = brute_force_pairs(configs[0], c.idx, c.rad, c.setid, c.kmat > 0, c.nlist.body, c.nlist.excl, skin)
    t_brute = min(t_brute, time.perf_counter() - t0)
    assert len(brute) == len(contact.nlist.pairs)

    dense = packed_model(n)
    packed = Contact(10.0)
    packed.bind(dense)
    dconf = [np.ascontiguousarray(dense.positions + rng.uniform(-0.1, 0.1, (n, 2)) * packed.nlist.skin)
             for _ in range(16)]
    t_dense, rebuilds = time_calls(packed, dconf, calls)
    assert rebuilds == 0

    print(f"contact nodes: {n}, candidate pairs: {pairs}, touching: {touching}, skin {skin:.3f} mm")
    print(f"steady-state Contact.compute (conservative): {t_steady * 1e3:.4f} ms/call")
    print(f"steady-state Contact.compute (damping + friction): {t_fric * 1e3:.4f} ms/call")
    print(f"neighbour list rebuild (cell list): {t_build * 1e3:.3f} ms")
    print(f"all-pairs search, for comparison: {t_brute * 1e3:.2f} ms")
    print(f"worst case, every node touching six others ({len(packed.nlist.pairs)} pairs, "
          f"{packed.results()['contact_count']} touching): {t_dense * 1e3:.4f} ms/call")
    if not args.smoke:
        print("target <= 0.1 ms steady state:", "met" if t_steady <= 1e-4 else "NOT met")


if __name__ == "__main__":
    main()
