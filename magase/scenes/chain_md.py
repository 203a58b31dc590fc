"""S4 chain pulled by damped dynamics, as the decks do it (``chain-tensile --solver md``).

The decks (``published-inputs/phase-transforming-chain/Q*/in.deform``), after
their pre-stretch and relax stages: the lower pin held (``setforce 0 0 0``,
its force is the recorded load), the upper pin moved at constant velocity
(``fix move linear``: 1 mm/s for Q = 1, 0.1 mm/s for the others) until the
end-magnet strain passes 0.4, held 20 s, moved back until the strain is
below the settled one; Langevin at T = 0 with damping time 0.1 s on every
atom (a viscous force -m v / 0.1 s), time step 1e-5 s (Q = 1) or 1e-4 s,
densities scaled by 1e4. Force and strain printed every 1e4 steps (0.1 mm).

Here: the same, from the quasi-static settled state (:func:`.chain_setup.settle`),
with :func:`magase.solvers.run_md` (viscous velocity Verlet, T = 0, fused
when the terms allow). The upper pin moves at a constant velocity *smoothly*,
as ``fix move`` does: it is a body free along y with a mass 1e9 times the
chain's (so the chain's force changes its velocity by nothing measurable) whose
velocity is reset, and position put back on the prescribed u(t), every
``CHECK_EVERY`` steps (a Grip would move it in jumps and, being no fused
constraint, run the slow driver). Stress, as the deck records it: the lower
pin's force / (2 L x thickness); the upper pin's is kept too (it differs by
the damping force on the moving chain).
"""
from __future__ import annotations

import time

import numpy as np

from .._progress import note
from ..solvers import run_md

DECK_DAMPING_MS = 100.0  # fix langevin ... 0.1 (s)
DECK_RATE_MM_S = {1.0: 1.0}  # fix move linear 0 0.1 0 (cm/s) for Q = 1; 0.01 cm/s for the others
DECK_TIMESTEP_MS = {1.0: 0.01}  # timestep 1e-5 s for Q = 1; 1e-4 s for the others
DECK_RECORD_MM = 0.1  # fix print every 1e4 steps
DECK_HOLD_MS = 20000.0  # the relax between stretch and compress (runtime 20 s)
CHECK_EVERY = 20  # steps between resets of the pin's velocity and position
PIN_MASS_FACTOR = 1e9  # the driven pin's mass / the rest of the chain's


def deck_rate(Q):
    """The deck's pin speed (mm/s) for Q."""
    return DECK_RATE_MM_S.get(float(Q), 0.1)


def deck_timestep(Q):
    """The deck's time step (ms) for Q."""
    return DECK_TIMESTEP_MS.get(float(Q), 0.1)


def heavy_pin(model, name, factor=PIN_MASS_FACTOR):
    """Make body ``name`` (the driven pin) ``factor`` times heavier than the rest of the model."""
    k = model.body_names.index(name)
    on = model.body == k
    m = model.masses.copy()
    m[on] *= factor * m[~on].sum() / m[on].sum()
    model.masses = m
    return model


def drag_stress_kPa(chain, area, rate_mm_s, friction):
    """The damping's share of the lower pin's stress (kPa) in a uniform pull: a bar of mass M whose
    velocity grows linearly from 0 at the held end to v at the pulled one, under a drag -gamma m v
    per atom, carries at the held end the quasi-static force minus gamma M v / 6 (and at the pulled
    end plus gamma M v / 3). The chain's mass without the two pins."""
    m = chain.model.masses
    pins = np.isin(chain.model.body, [chain.model.body_names.index(p) for p in chain.model.info["pins"]])
    M = float(m[~pins].sum())  # g
    return friction * M * rate_mm_s * 1e-3 / 6.0 / area * 1e3


class _Stop(Exception):
    """Raised by the observer to end a leg where the deck's strain test ends it."""


def pull(chain, area, L0, strain_max, strain_back, *, rate_mm_s, timestep, friction, record_mm=DECK_RECORD_MM,
         hold_ms=DECK_HOLD_MS, observe=None, progress=None, max_travel_mm=None):
    """Pull the upper pin at rate_mm_s (mm/s) until the deck strain reaches strain_max, hold hold_ms,
    return until the strain is below strain_back (or the pin is back where it started).

    timestep (ms), friction (1/ms). observe(atoms) -> dict of extra row entries. Returns (rows,
    record) with one row every record_mm of pin travel (and at each leg's end)."""
    atoms, fix = chain.atoms, chain.fix
    up, lo = chain.body_atoms(chain.upper), chain.body_atoms(chain.lower)
    fix.set_dof(chain.upper, "y")
    m_up = atoms.get_masses()[up]
    ref = atoms.positions[up].copy()
    v = rate_mm_s * 1e-3  # mm/ms
    state = {"u": 0.0, "vel": 0.0, "t": 0.0, "next": record_mm}
    rows = []
    from ..errors import ParameterError
    from ..solvers.fused import FusedViscousVerlet
    try:  # which driver run_md will take (it falls back quietly), and why
        FusedViscousVerlet(atoms, timestep, friction=friction, logfile=None)
        driver = "FusedViscousVerlet"
    except ParameterError as err:
        driver = f"ViscousVerlet ({err})"
    if max_travel_mm is None:
        max_travel_mm = 3.0 * (1.0 + strain_max) * L0

    def place(u, vel):
        p = atoms.get_positions()
        p[up] = ref
        p[up, 1] += u
        atoms.set_positions(p, apply_constraint=False)
        mom = atoms.get_momenta()
        mom[up] = 0.0
        mom[up, 1] = m_up * vel
        atoms.set_momenta(mom, apply_constraint=False)

    def row(leg, kind):
        f = atoms.get_forces(apply_constraint=False)
        F_lo, F_up = float(f[lo, 1].sum()), float(f[up, 1].sum())
        p = atoms.get_momenta()
        ke = 0.5 * float((np.delete(p, up, 0) ** 2).sum(1) @ (1.0 / np.delete(atoms.get_masses(), up)))
        d = chain.end_distance()
        r = {"increment": len(rows), "time_ms": state["t"], "displacement_mm": state["u"], "strain_deck": d / L0 - 1.0,
             "end_distance_mm": d, "reaction_N": F_lo, "stress_kPa": F_lo / area * 1e3,
             "stress_upper_kPa": -F_up / area * 1e3, "energy_mJ": float(atoms.get_potential_energy()),
             "kinetic_mJ": ke, "loading": kind, "leg": leg, "status": "md", "steps": 0, "relax_s": 0.0}
        if observe is not None:
            r.update(observe(atoms))
        rows.append(r)
        return r

    def leg(name, kind, direction, until, travel):
        """Move the pin by up to ``travel`` mm in ``direction`` (+1 up, -1 down, 0 hold for travel ms)."""
        u0, t0 = state["u"], state["t"]
        vel = direction * v
        duration = travel / v if direction else travel  # ms
        steps = max(1, int(round(duration / timestep)))
        state["next"] = record_mm if direction else np.inf

        def load(frac):
            state["t"] = t0 + frac * steps * timestep
            state["u"] = u0 + vel * (state["t"] - t0)
            place(state["u"], vel)

        def observer():
            if abs(state["u"] - u0) + 1e-12 >= state["next"]:
                state["next"] += record_mm
                r = row(name, kind)
                if progress is not None:
                    progress(r)
                if until is not None and until(r):
                    raise _Stop

        place(u0, vel)
        t = time.process_time()
        try:
            run_md(atoms, timestep, steps, friction, check_every=CHECK_EVERY, load=load, observer=observer)
            stopped = False
        except _Stop:
            stopped = True
        r = rows[-1] if stopped else row(name, kind)
        return {"leg": name, "cpu_s": time.process_time() - t, "travel_mm": abs(state["u"] - u0),
                "time_ms": state["t"] - t0, "steps": int(round((state["t"] - t0) / timestep)),
                "ended_at_strain": r["strain_deck"], "ended_by": "strain" if stopped else "travel"}

    row("start", "settled")
    legs = [leg("load", "load", +1, lambda r: r["strain_deck"] >= strain_max, max_travel_mm)]
    if hold_ms > 0:
        legs.append(leg("hold", "hold", 0, None, hold_ms))
    legs.append(leg("unload", "unload", -1, lambda r: r["strain_deck"] < strain_back or r["displacement_mm"] <= 1e-9,
                    state["u"]))
    place(state["u"], 0.0)
    note("MD: " + ", ".join(f"{x['leg']} {x['steps']} steps {x['cpu_s']:.0f} s CPU" for x in legs))
    return rows, {"legs": legs, "driver": driver, "rate_mm_s": rate_mm_s, "timestep_ms": timestep,
                  "friction_per_ms": friction,
                  "damping_ms": 1.0 / friction if friction > 0 else None, "record_mm": record_mm,
                  "hold_ms": hold_ms, "check_every": CHECK_EVERY, "pin_mass_factor": PIN_MASS_FACTOR,
                  "drag_estimate_kPa": drag_stress_kPa(chain, area, rate_mm_s, friction)}


def away_from_snaps(qs_rows, snaps, window):
    """Mask of the quasi-static rows that are away from snaps: farther than ``window`` in strain
    from every snap's strain bracket (its two ends) on the same loading direction."""
    keep = np.ones(len(qs_rows), bool)
    for i, r in enumerate(qs_rows):
        for s in snaps:
            lo, hi = sorted(s["strain_deck"])
            if s.get("loading") == r.get("loading") and lo - window <= r["strain_deck"] <= hi + window:
                keep[i] = False
    return keep


def snap_window(qs_rows, L0, rate_mm_s, friction):
    """The strain window around a snap that "away from snaps" leaves out: one quasi-static increment's
    strain (the snap is known to an increment) plus the strain the pin adds in three damping times
    (what the released energy takes to ring down to 5 %, exp(-3))."""
    e = np.array([r["strain_deck"] for r in qs_rows if r.get("loading") == "load"])
    inc = float(np.median(np.abs(np.diff(e)))) if len(e) > 2 else 0.0
    ring = 3.0 / friction * rate_mm_s * 1e-3 / L0 if friction > 0 else np.inf
    return inc + ring


def compare(qs_rows, md_rows, snaps, window):
    """Largest |stress_MD - stress_QS| (kPa) at the quasi-static strains away from snaps, the MD curve
    (same loading direction) interpolated linearly in strain; per direction and overall."""
    out = {"window_strain": window}
    worst = []
    for kind, legs in (("load", ("settled", "load")), ("unload", ("unload",))):
        q = [r for r in qs_rows if r.get("loading") in legs]
        m = [r for r in md_rows if r.get("loading") in legs]
        if len(q) < 2 or len(m) < 2:
            out[kind] = None
            continue
        keep = away_from_snaps(q, snaps, window)
        e = np.array([r["strain_deck"] for r in m])
        s = np.array([r["stress_kPa"] for r in m])
        o = np.argsort(e)
        e, s = e[o], s[o]
        eq = np.array([r["strain_deck"] for r in q])
        sq = np.array([r["stress_kPa"] for r in q])
        inside = keep & (eq >= e[0]) & (eq <= e[-1])
        if not inside.any():
            out[kind] = None
            continue
        d = np.interp(eq[inside], e, s) - sq[inside]
        k = int(np.argmax(np.abs(d)))
        out[kind] = {"max_abs_difference_kPa": float(abs(d[k])), "at_strain": float(eq[inside][k]),
                     "mean_difference_kPa": float(d.mean()), "points": int(inside.sum()),
                     "left_out_near_snaps": int((~keep).sum())}
        worst.append(abs(d[k]))
    out["max_abs_difference_kPa"] = float(max(worst)) if worst else None
    return out


def plot(path, qs_rows, md_rows, title, snaps=(), zoom_strain=0.1):
    """Both curves, load solid and unload dashed, snaps shaded: the whole pull, and strains below
    zoom_strain (the plateau) on a finer stress scale."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    for ax, zoom in zip(axes, (False, True)):
        for rows, name, col in ((qs_rows, "quasi-static", "C0"), (md_rows, "MD (deck)", "C3")):
            for legs, ls in ((("settled", "load"), "-"), (("unload",), "--")):
                rr = [r for r in rows if r.get("loading") in legs and (not zoom or r["strain_deck"] <= zoom_strain)]
                ax.plot([r["strain_deck"] for r in rr], [r["stress_kPa"] for r in rr], ls, color=col, lw=1.1,
                        marker="o" if rows is qs_rows else None, ms=2.5, label=f"{name} {legs[-1]}")
        for s in snaps:
            lo, hi = sorted(s["strain_deck"])
            if not zoom or lo <= zoom_strain:
                ax.axvspan(lo, hi, color="grey", alpha=0.25, lw=0)
        ax.set_xlabel("strain (end magnets)")
        ax.set_ylabel("nominal stress (kPa)")
    axes[1].set_title(f"strain below {zoom_strain:g}", fontsize=9)
    axes[0].legend(fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
