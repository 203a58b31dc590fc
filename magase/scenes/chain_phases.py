"""S4 chain: the phase of each unit cell from its geometry, transitions, snaps, plots.

The squares of the chain turn as rotating squares do: neighbours in opposite
senses (a checkerboard). A square's *opening* angle phi is its rotation from
the meshed shape with the checkerboard sign s (s = +1 for the upper-left and
lower-right squares of a cell, -1 for the others), so that every square of a
uniformly deformed chain has the same phi: phi > 0 closes the elliptical
pores (the chain shortens), phi < 0 opens them (it lengthens).

Rule (per unit cell, from the mean phi of each of its two rows of squares):
a row is *closed* when its phi > PHI_OPEN_DEG, else *open*; the cell is
``closed`` if both rows are closed, ``open`` if both are open and ``dual`` if
one of each. The chain as a whole is closed or open when all its cells are,
and dual otherwise. The threshold is the meshed shape plus a margin: the settled
chains sit at phi of several degrees (the magnets' torques and attraction
close the pores) and the open ones at phi <= 0.
"""
from __future__ import annotations

import numpy as np

PHI_OPEN_DEG = 1.5  # a row with mean phi above this is closed
SIGN = np.array([-1.0, 1.0, -1.0, 1.0])  # checkerboard sign of UR, UL, LL, LR
PHASES = ("closed", "dual", "open")


def opening_angles(th):
    """phi (deg) of every square, (cells, 4), from body angles th (rad) (cells, 4)."""
    return np.degrees(th) * SIGN


def classify(phi):
    """Phase of each cell ('closed' / 'dual' / 'open') from phi (cells, 4) in degrees."""
    upper = phi[:, :2].mean(1) > PHI_OPEN_DEG
    lower = phi[:, 2:].mean(1) > PHI_OPEN_DEG
    return np.where(upper & lower, "closed", np.where(~upper & ~lower, "open", "dual"))


def row_observables(chain, centres, th):
    phi = opening_angles(th)
    ph = classify(phi)
    row = {"phases": "".join(p[0] for p in ph)}  # c / d / o per cell, bottom first
    for k in range(len(ph)):
        row[f"phi_upper_{k + 1}_deg"] = float(phi[k, :2].mean())
        row[f"phi_lower_{k + 1}_deg"] = float(phi[k, 2:].mean())
    row["n_closed"] = int((ph == "closed").sum())
    row["n_dual"] = int((ph == "dual").sum())
    row["n_open"] = int((ph == "open").sum())
    return row


def transitions(rows, cells):
    """Every change of a cell's phase between consecutive increments: cell, from, to, strain, leg."""
    out = []
    for a, b in zip(rows[:-1], rows[1:]):
        for k in range(cells):
            if a["phases"][k] != b["phases"][k]:
                full = {"c": "closed", "d": "dual", "o": "open"}
                out.append({"cell": k + 1, "from": full[a["phases"][k]], "to": full[b["phases"][k]],
                            "strain_deck": [a["strain_deck"], b["strain_deck"]],
                            "displacement_mm": [a["displacement_mm"], b["displacement_mm"]],
                            "loading": b.get("loading")})
    return out


SNAP_WORK_FRACTION = 0.1  # released energy above this fraction of the increment's work: a snap (trapezoid errors of smooth 1-2 mm steps measured up to 2.3 %)


def energy_balance(rows):
    """Energy released (mJ) by each increment: the grip's work (trapezoid of reaction x displacement)
    minus the change of the stored energy. On a smooth branch it is the trapezoid rule's error
    (third order in the step); a jump to another branch (a snap) dissipates a finite amount."""
    out = [0.0]
    for a, b in zip(rows[:-1], rows[1:]):
        work = 0.5 * (a["reaction_N"] + b["reaction_N"]) * (b["displacement_mm"] - a["displacement_mm"])
        out.append(float(work - (b["energy_mJ"] - a["energy_mJ"])))
    return out


def snaps_by_energy(rows):
    """Increments whose released energy exceeds SNAP_WORK_FRACTION of the work done in them (and the
    round-off of the energies): the snaps, with their energy drop (mJ) and strain bracket."""
    rel = energy_balance(rows)
    snaps = []
    for i in range(1, len(rows)):
        a, b = rows[i - 1], rows[i]
        work = abs(0.5 * (a["reaction_N"] + b["reaction_N"]) * (b["displacement_mm"] - a["displacement_mm"]))
        floor = 1e-9 * max(abs(a["energy_mJ"]), abs(b["energy_mJ"]), 1.0)
        if rel[i] > max(SNAP_WORK_FRACTION * work, floor):
            snaps.append({"increment": i, "loading": b.get("loading"), "energy_release_mJ": rel[i],
                          "work_mJ": work, "strain_deck": [a["strain_deck"], b["strain_deck"]],
                          "displacement_mm": [a["displacement_mm"], b["displacement_mm"]],
                          "stress_kPa": [a["stress_kPa"], b["stress_kPa"]],
                          "phases": [a["phases"], b["phases"]],
                          "lambda_min_before_N_per_mm": a.get("lambda_min_N_per_mm")})
    return snaps


def summarize(rows, events, cells):
    """Transitions, snaps (with energy drop), plateau and hysteresis numbers from the rows."""
    tr = transitions(rows, cells)
    by = {}
    for t in tr:
        key = f"{t['loading']}: {t['from']}->{t['to']}"
        by.setdefault(key, []).append(round(float(np.mean(t["strain_deck"])), 4))
    for r, e in zip(rows, energy_balance(rows)):
        r["released_mJ"] = e
    snaps = snaps_by_energy(rows)
    follower_snaps = [{k: v for k, v in e.items() if k != "mode"} for e in events if e.get("kind") == "snap"]
    bif = [{k: v for k, v in e.items() if k not in ("mode",)} for e in events if e.get("kind") == "bifurcation"]
    load = [r for r in rows if r.get("loading") in ("settled", "load")]
    unload = [r for r in rows if r.get("loading") == "unload"]
    out = {"transitions": tr, "transitions_summary": {k: v for k, v in by.items()},
           "snaps": snaps, "follower_snaps": follower_snaps, "bifurcations": bif,
           "phases_first": rows[0]["phases"] if rows else None,
           "phases_at_max": load[-1]["phases"] if load else None,
           "phases_last": rows[-1]["phases"] if rows else None}
    mixed = [r["stress_kPa"] for r in load if r.get("loading") == "load" and len(set(r["phases"])) > 1 or
             "d" in r["phases"] and r.get("loading") == "load"]
    if mixed:  # the chain dual: closed and open cells (or dual cells) side by side, on loading
        out["plateau_stress_kPa_median_while_transforming"] = float(np.median(mixed))
        out["plateau_stress_kPa_range_while_transforming"] = [float(min(mixed)), float(max(mixed))]
    if load and unload:
        # hysteresis: the loop's area in stress-strain (kPa, loading minus unloading)
        e = np.array([r["strain_deck"] for r in load + unload])
        s = np.array([r["stress_kPa"] for r in load + unload])
        out["hysteresis_kPa"] = float(abs(np.sum((e[1:] - e[:-1]) * (s[1:] + s[:-1]) / 2)))
    return out


def plot_all(out, runs):
    """stress_strain.png (all Q, load solid, unload dashed, snaps marked) and phase_map.png."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for k, (name, r) in enumerate(runs.items()):
        col = f"C{k}"
        for leg, ls in ((("settled", "load"), "-"), (("unload",), "--")):
            rr = [x for x in r["rows"] if x.get("loading") in leg]
            ax.plot([x["strain_deck"] for x in rr], [x["stress_kPa"] for x in rr], ls, color=col,
                    label=f"{name} {leg[-1]}", lw=1.2)
        sn = r.get("snaps", [])
        ax.plot([x["strain_deck"][1] for x in sn], [x["stress_kPa"][1] for x in sn], "x", color=col, ms=5)
    ax.axhline(15.0, color="grey", lw=0.6, ls=":")
    ax.set_xlabel("strain (end magnets, L0 = 113.8 mm)")
    ax.set_ylabel("nominal stress (kPa)")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out / "stress_strain.png", dpi=120)
    plt.close(fig)
    n = len(runs)
    fig, axes = plt.subplots(n, 1, figsize=(7, 1.6 + 1.4 * n), squeeze=False)
    cmap = ListedColormap(["tab:blue", "tab:orange", "tab:green"])
    code = {"c": 0, "d": 1, "o": 2}
    for ax, (name, r) in zip(axes[:, 0], runs.items()):
        rows = r["rows"]
        grid = np.array([[code[c] for c in x["phases"]] for x in rows]).T
        ax.imshow(grid, aspect="auto", cmap=cmap, vmin=0, vmax=2, origin="lower", interpolation="nearest",
                  extent=(-0.5, len(rows) - 0.5, 0.5, grid.shape[0] + 0.5))
        ax.set_ylabel(f"{name}\ncell")
        ticks = np.linspace(0, len(rows) - 1, min(8, len(rows))).astype(int)
        ax.set_xticks(ticks)
        ax.set_xticklabels([f"{rows[t]['strain_deck']:.2f}" for t in ticks], fontsize=7)
    axes[-1, 0].set_xlabel("increment (labelled by strain; load then unload); blue closed, orange dual, green open")
    fig.tight_layout()
    fig.savefig(out / "phase_map.png", dpi=120)
    plt.close(fig)
