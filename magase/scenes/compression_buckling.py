"""S2 compression: the onset of global buckling from the lowest eigenvalue along the path, its mode
picture, and the cross-check by perturbed relaxations (used by :mod:`magase.scenes.compression`)."""
from __future__ import annotations

import numpy as np

from ..solvers import generalized_fmax, relax

DIP = 0.5  # lambda_min below this fraction of the largest before and after it is a buckling onset
GOLDEN_STEPS = 6
LINEAR_RESIDUAL = 0.01  # the linearized test applies where x_lin is within 1 % of the wall force of equilibrium


def _mode_amplitude(pos, ref, mode):
    """a (mm) of the least-squares fit pos - ref = a mode, the mode scaled to a largest atom entry of 1
    (a is then the largest atom displacement along the mode)."""
    m = np.asarray(mode, float)
    m = (m / np.abs(m).max()).reshape(-1)
    return float((np.asarray(pos)[:, :2] - np.asarray(ref)[:, :2]).reshape(-1) @ m / (m @ m))



def _wall_force(atoms):
    """N: the force the atoms push the bottom wall with (0 where there is none)."""
    r = atoms.calc.results.get("bottom_wall_reaction")
    return 0.0 if r is None else abs(float(np.asarray(r, float)[1]))


def _lowest(atoms, m):
    """(lowest eigenvalue N/mm of the reduced Hessian at the atoms' state, |cos| of its mode with m).

    Shift-invert Lanczos on the sparse symmetric factorization the Newton solver uses
    (:func:`magase.solvers.factor.factor`: CHOLMOD's LDL^T where installed), at the shift
    :func:`~magase.solvers.stability.lowest_modes` takes by default: on the 23,000-coordinate S2
    lattices 0.04 s against 0.7 s with its own SuperLU factorization, the same eigenpair."""
    from ..solvers.coordinates import Coordinates
    from ..solvers.factor import factor
    from ..solvers.hessian import HessianAssembler, missing_hessians
    from ..solvers.stability import analyse, state_stability
    co = Coordinates(atoms)
    st = None
    if not missing_hessians(atoms.calc) and co.m > 0:
        H = HessianAssembler(co, atoms.calc).reduced()
        shift = -1e-6 * (float(np.abs(H.diagonal()).mean()) or 1.0)
        lu, _ = factor(H, -shift)
        if lu is not None:
            st = analyse(co, H, k=1, lu=lu, shift=shift)
    if st is None:  # no Hessian, or H - shift I exactly singular: the general path
        st = state_stability(atoms, modes=1, coords=co)
    lam = float(st.eigenvalues[0]) if st.eigenvalues else float("nan")
    if st.mode is None:
        return lam, None
    v = np.asarray(st.mode, float)[:, :2].reshape(-1)
    return lam, float(abs(v @ m.reshape(-1)) / (np.linalg.norm(v) * np.linalg.norm(m)))


def _constrained_state(prot, m, ref):
    """x_c at the wall's current load from the atoms' current state: the energy's minimum with the
    mode's amplitude d . (x - ref) held at zero (:mod:`magase.solvers.constrained`)."""
    from ..solvers.constrained import AtomsProblem, constrained_minimum
    r = constrained_minimum(AtomsProblem(prot.atoms, m, ref), fmax=prot.fmax, ctol=1e-9,
                            steps=prot.steps, max_step=prot.maxstep)
    return r


def cross_check(prot, uc, mode, before, eps_mm=0.05, delta=0.05, reference="auto", starts=None,
                mode_held=True, loads_mm=None, given=None):
    """Perturbed relaxations along the buckling mode just before and just past the onset ``uc`` (mm).

    ``before``: (u0, positions0), (u1, positions1)[, (0, positions at the start of the compression)]:
    two stable states before the onset, which define the fundamental (pre-buckling) path's linear
    continuation x_lin(u), and the start, the constrained reference's x_ref. At u = uc (1 -+ delta)
    a reference state x_ref(u) is tested:

    * ``reference`` "linear continuation": x_lin(u), where it is near equilibrium on both sides (its
      residual force ``fmax_linear_N`` within ``LINEAR_RESIDUAL`` of ``wall_force_path_N``, the wall
      force of the last stable state before: a straight pre-buckling path, the linearized-buckling
      test applies; ``wall_force_linear_N``, the wall force at x_lin, is inflated where x_lin presses
      into a wall);
    * ``reference`` "constrained" elsewhere (the curved lattices' beams bend from the first load on:
      a strongly imperfect bifurcation, x_lin 12-1400 % of the wall force from equilibrium past the
      onset): x_c(u), the energy's minimum at the load u with the mode's amplitude held at its value
      at the start of the compression, m . (x - x_start) = 0 (Newton on the bordered system,
      :mod:`magase.solvers.constrained`; ``constraint_force_N``: the force holding it, the
      residual of x_c without the constraint). This is the fundamental state of the structure
      with its imperfection's growth along the mode removed.

    At the reference: ``fmax_fundamental_N``, its residual force (x_c's: the force holding the
    mode), ``lambda_fundamental_N_per_mm``, the lowest eigenvalue of the (unconstrained)
    reduced Hessian, with ``mode_overlap``, |cos| between its mode and the onset's; the reference
    pushed by +eps_mm and -eps_mm (largest atom displacement) along the mode and relaxed (with
    saddle escape): ``amplitudes_mm`` of the results along the mode relative to the reference,
    ``separation_mm`` between them and ``states``, 1 when they ended within eps_mm of each other, 2 else.

    ``confirmed`` when before the onset the reference is a minimum (lambda > 0) and both pushes
    settle on one state, and past it the reference is unstable (lambda < 0) or the pushes settle
    on two distinct minima; with the linear continuation also neither push may die out (both
    leave the fundamental state by more than the push; x_c is no equilibrium, so a push from it
    always moves). ``not_confirmed_because`` says which part failed; ``amplitude_ratio`` (the
    largest amplitude past over before) is kept for reference.

    ``reference`` "constrained" forces x_c (else chosen as above); ``starts``: a callable u ->
    positions the constrained relaxation starts from (default x_lin(u)); ``loads_mm``: the two loads
    (default uc (1 -+ delta)); ``given``: {"before"/"past": (lambda, overlap, x_c positions, status)}
    already found there (the search's own points: not solved again). ``mode_held``: also
    the second onset, x_c's own zero (:func:`magase.scenes.compression_xc.mode_held_onset`,
    seeded with this check's x_c at both loads), and its cross-check at 1 -+ 0.03 x it with x_c
    as the reference: ``mode_held_onset`` (``ratio_to_onset``: its load over ``uc``;
    ``cross_check``: the same rule as above).
    """
    a = prot.atoms
    (u0, p0), (u1, p1) = before[:2]
    ref0 = before[2][1] if len(before) > 2 else None
    m = np.asarray(mode, float)
    m = m / np.abs(m).max()
    out = {"eps_mm": eps_mm, "delta": delta}
    prot.set_value(u1)  # the wall force of the last stable state: x_lin may press into a wall (20 mT: 7 x)
    a.set_positions(p1, apply_constraint=True)
    generalized_fmax(a)
    w_path = _wall_force(a)
    out["wall_force_path_N"] = w_path
    loads = {}
    given = given or {}
    for tag, u in zip(("before", "past"), loads_mm or (uc * (1 - delta), uc * (1 + delta))):
        lin = p1 + (u - u1) / (u1 - u0) * (p1 - p0) if u1 != u0 else p1
        prot.set_value(u)
        a.set_positions(lin, apply_constraint=True)
        fm = float(generalized_fmax(a))
        loads[tag] = (u, lin, fm, _wall_force(a))
    straight = all(fm <= LINEAR_RESIDUAL * w_path for (_, _, fm, w) in loads.values())
    use_c = ref0 is not None and (not straight or reference == "constrained")
    xc = {}
    out["reference"] = "constrained" if use_c else "linear continuation"
    for tag, (u, lin, fm_lin, w_lin) in loads.items():
        prot.set_value(u)
        a.set_positions(lin, apply_constraint=True)
        rec = {"displacement_mm": u, "fmax_linear_N": fm_lin, "wall_force_linear_N": w_lin}
        if use_c and tag in given:
            lam_g, ov_g, pos_g, st_g = given[tag]
            a.set_positions(pos_g, apply_constraint=True)
            rec.update(constrained_status=st_g, constrained_steps=0, constraint_force_N=float(generalized_fmax(a)),
                       constraint_multiplier=None, constrained_ok=st_g in ("minimum", "saddle"),
                       from_search=True)
        elif use_c:
            if starts is not None:
                a.set_positions(starts(u), apply_constraint=True)
            rc = _constrained_state(prot, m, ref0)
            rec.update(constrained_status=rc.status, constrained_steps=rc.steps,
                       constraint_force_N=float(generalized_fmax(a)), constraint_multiplier=rc.multiplier,
                       constrained_ok=rc.status in ("minimum", "saddle"))
        x0 = a.get_positions().copy()
        lam_lin, ov = given[tag][:2] if use_c and tag in given else _lowest(a, m)
        if use_c:
            xc[tag] = (u, lam_lin, x0, rec["constrained_status"])
        fm0 = float(generalized_fmax(a))
        res, ends, walls = [], [], []
        for sgn in (1.0, -1.0):
            pos = x0.copy()
            pos[:, :2] += sgn * eps_mm * m
            a.set_positions(pos, apply_constraint=True)
            r = relax(a, prot.solver, prot.fmax, prot.steps, prot.maxstep, prot.md, escape=True, modes=1)
            ends.append(a.get_positions().copy())
            walls.append(_wall_force(a))
            res.append({"sign": sgn, "amplitude_mm": _mode_amplitude(a.get_positions(), x0, m),
                        "energy_mJ": r.energy_mJ, "converged": r.converged, "status": r.status})
        sep = float(np.linalg.norm(ends[0][:, :2] - ends[1][:, :2], axis=1).max())
        rec.update({"lambda_fundamental_N_per_mm": lam_lin, "mode_overlap": ov,
                    "fmax_fundamental_N": fm0, "wall_force_N": max(walls),
                    "relaxations": res, "amplitudes_mm": [x["amplitude_mm"] for x in res],
                    "largest_amplitude_mm": max(abs(x["amplitude_mm"]) for x in res),
                    "separation_mm": sep, "states": 1 if sep < eps_mm else 2,
                    "converged": all(x["converged"] for x in res)})
        out[tag] = rec
    b, p = out["before"], out["past"]
    out["amplitude_ratio"] = (float(p["largest_amplitude_mm"] / b["largest_amplitude_mm"])
                              if b["largest_amplitude_mm"] > 0 else np.inf)
    why = []
    if not (b["converged"] and p["converged"]):
        why.append("a relaxation did not converge")
    ref = "x_c" if use_c else "the fundamental state"
    if use_c:
        for t, x in (("before", b), ("past", p)):
            if not x["constrained_ok"]:
                why.append(f"the constrained relaxation {t} ended '{x['constrained_status']}'")
    if not b["lambda_fundamental_N_per_mm"] > 0:
        why.append(f"{ref} before is not a minimum (lambda {b['lambda_fundamental_N_per_mm']:.3g} N/mm)")
    if b["states"] != 1:
        why.append(f"the pushes before end {b['separation_mm']:.3g} mm apart (two states before the onset)")
    if not straight and not use_c:
        why.append("the linear continuation is not near equilibrium (residual " + " / ".join(
            f"{loads[t][2]:.3g} N" for t in loads) + ") and no start state was given for x_c")
    if not (p["lambda_fundamental_N_per_mm"] < 0 or p["states"] == 2):
        why.append(f"past it {ref} is still stable (lambda {p['lambda_fundamental_N_per_mm']:.3g} "
                   "N/mm) and both pushes settle on one state")
    if not use_c and not min(abs(x) for x in p["amplitudes_mm"]) > eps_mm:
        why.append("a push past the onset died out")
    out["confirmed"] = not why
    out["not_confirmed_because"] = "; ".join(why) or None
    if mode_held and ref0 is not None:
        out["mode_held_onset"] = _mode_held(prot, uc, m, before, xc, eps_mm)
    return out


def _mode_held(prot, uc, m, before, xc, eps_mm):
    """x_c's own zero (seeded with the check's x_c states, or two new ones) and its cross-check."""
    from .compression_xc import DELTA, NEAR, _lam_xc, mode_held_onset
    ref0 = before[2][1]
    (u0, p0), (u1, p1) = before[:2]
    if len(xc) < 2:
        for tag, u in (("before", uc * 0.95), ("past", uc * 1.05)):
            lin = p1 + (u - u1) / (u1 - u0) * (p1 - p0) if u1 != u0 else p1
            lam, _, pos, st = _lam_xc(prot, m, ref0, u, lin)
            xc[tag] = (u, lam, pos, st)
    seeds = [xc["before"], xc["past"]]
    u_max = float(max(prot.values))
    import time
    c0 = time.process_time()
    res = mode_held_onset(prot, m, ref0, seeds, u_max)
    states, pts = res.pop("_states"), res.pop("_points")
    res["cpu_search_s"] = time.process_time() - c0
    res["ratio_to_onset"] = None if not res["found"] else float(res["displacement_mm"] / uc)
    if res["found"]:
        us = np.array(sorted(states))

        def starts(u):
            k = int(np.clip(np.searchsorted(us, u), 1, len(us) - 1))
            f = (u - us[k - 1]) / (us[k] - us[k - 1])
            return states[us[k - 1]] + f * (states[us[k]] - states[us[k - 1]])
        z = res["displacement_mm"]
        # the search's own points 1-6 % before / past u*, where it has them (else new ones at 1 -+ DELTA)
        lo = [u for u in pts if z * (1 - NEAR[1]) <= u <= z * (1 - NEAR[0]) and pts[u][0] > 0]
        hi = [u for u in pts if z * (1 + NEAR[0]) <= u <= z * (1 + NEAR[1]) and pts[u][0] < 0]
        loads = [max(lo) if lo else z * (1 - DELTA), min(hi) if hi else z * (1 + DELTA)]
        given = {t: pts[u] for t, u, ok in (("before", loads[0], lo), ("past", loads[1], hi)) if ok}
        c0 = time.process_time()
        cc = cross_check(prot, z, m, before, eps_mm=eps_mm, delta=DELTA, reference="constrained",
                         starts=starts, mode_held=False, loads_mm=loads, given=given)
        cc["load_ratios"] = [u / z for u in loads]
        res["cpu_check_s"] = time.process_time() - c0
        res["cross_check"] = cc
    prot.set_value(max(prot.values))
    return res


def buckling_onset(prot, rows, start, folder):
    """Onset of global buckling from the lowest eigenvalue of the stiffness along the path.

    * a bifurcation event of the path follower (the eigenvalue crosses zero: a symmetric,
      perfect structure) gives it directly;
    * otherwise the lowest eigenvalue may dip towards zero and rise again (an imperfect
      bifurcation: the mesh or the curved shape is not symmetric, so the path bends smoothly
      into the buckled shape). The onset is where the straight line through the eigenvalues
      of the (up to four) increments before the dip reaches zero (the perfect structure's
      critical load), when that lies between the dip's neighbouring increments; else the
      dip's bottom by a golden-section search of lambda_min(u), each trial relaxed on the
      path from the nearest state below it. A dip counts when the smallest lambda_min of the rows is below ``DIP`` times
      the largest before it and the largest after it (a V, not the wiggles of contacts coming and
      going, nor a steady fall to the end of the travel).
    Returns None when neither happens (no global buckling in the travel).
    """
    lam = np.array([r.get("lambda_min_N_per_mm", np.nan) for r in rows], float)
    u = np.array([r["displacement_mm"] for r in rows], float)
    ev = [e for e in (prot.follower.events if prot.follower else []) if e["kind"] == "bifurcation"]
    states, read = getattr(prot, "states", {}), {}

    def positions(k):
        """Row k's relaxed state: kept by the protocol (:class:`~magase.scenes.compression.Compression`),
        else read back from the trajectory (a resumed run), once."""
        if k < 0:
            return start
        if k in states:
            return states[k]
        if k not in read:
            read[k] = _frame_positions(folder, k, start)
        return read[k]
    if ev:
        e = ev[0]
        k = int(e["increment"])
        return {"kind": "bifurcation", "displacement_mm": float(e["critical"]), "bracket_mm": e["bracket"],
                "eigenvalues_stable_end_N_per_mm": e.get("eigenvalues_stable_end_N_per_mm"),
                "eigenvalues_unstable_end_N_per_mm": e.get("eigenvalues_unstable_end_N_per_mm"),
                "mode": e["mode"], "state": positions(k - 1),
                "before": ((u[k - 2] if k >= 2 else 0.0, positions(k - 2)), (u[k - 1] if k >= 1 else 0.0,
                                                                             positions(k - 1)), (0.0, start))}
    ok = np.isfinite(lam)
    if ok.sum() < 3:
        return None
    i = int(np.nanargmin(lam))
    if not (0 < i < len(lam) - 1 and lam[i] < DIP * np.nanmax(lam[:i]) and lam[i] < DIP * np.nanmax(lam[i + 1:])):
        return None
    p_prev = positions(i - 1)
    a = prot.atoms
    cache = {}

    path = {float(u[k]): positions(k) for k in (i - 1, i, i + 1)}  # the path's relaxed states around the dip

    def start_at(x):
        """The relaxed states nearest below and above x (the rows', the searches' own) interpolated
        linearly: a start on the branch a few Newton steps from its state at x."""
        pts = {**path, **{v: c[2] for v, c in cache.items()}}
        lo_v = max((v for v in pts if v <= x), default=None)
        hi_v = min((v for v in pts if v >= x), default=None)
        if lo_v is None or hi_v is None or hi_v == lo_v:
            return pts[hi_v if lo_v is None else lo_v]
        f = (x - lo_v) / (hi_v - lo_v)
        return pts[lo_v] + f * (pts[hi_v] - pts[lo_v])

    def lam_at(x):
        if x not in cache:
            x0 = start_at(x)
            a.set_positions(x0, apply_constraint=True)
            if x in path:  # a row's own relaxed state: set again, so the bodies' poses are its own (the rigid
                a.set_positions(x0, apply_constraint=True)  # bodies follow a far move only approximately)
            prot.set_value(x)
            r = relax(a, prot.solver, prot.fmax, prot.steps, prot.maxstep, prot.md, escape=False, modes=1)
            st = r.stability
            cache[x] = (st.eigenvalues[0] if st is not None and st.eigenvalues else np.inf,
                        None if st is None else st.mode, a.get_positions().copy())
        return cache[x][0]

    lo, hi = float(u[i - 1]), float(u[i + 1])
    # the fundamental path's lowest eigenvalue falls about linearly: its zero from the increments before
    # the dip is the perfect structure's critical load; where it lies inside the dip's bracket it is the
    # onset (one relaxation there gives the mode), else a golden-section search finds the dip's bottom
    j0 = max(0, i - 4)
    ideal = None
    if i - j0 >= 2:
        slope, icpt = np.polyfit(u[j0:i], lam[j0:i], 1)
        ideal = float(-icpt / slope) if slope < 0 else None
    # the extrapolated zero stands only if the state there is as soft as the dip row (else the path is not
    # the straight line the extrapolation assumed: the authors' 100 mT lattice had 0.87 of its first
    # eigenvalue there against 0.13 at the dip row)
    if ideal is not None and lo < ideal < hi and lam_at(ideal) <= 2.0 * lam[i]:
        best, how = ideal, "zero of the eigenvalue's linear extrapolation from the increments before the dip"
    else:
        lam_at(float(u[i]))  # the dip row itself is a candidate (the search may land on another branch)
        g = (np.sqrt(5) - 1) / 2
        c, d = hi - g * (hi - lo), lo + g * (hi - lo)
        for _ in range(GOLDEN_STEPS):
            if lam_at(c) < lam_at(d):
                hi, d = d, c
                c = hi - g * (hi - lo)
            else:
                lo, c = c, d
                d = lo + g * (hi - lo)
        best = min(cache, key=lambda x: cache[x][0])
        how = "bottom of the dip (golden-section search)"
    prot.set_value(u[-1])
    return {"kind": "imperfect bifurcation (lowest eigenvalue dips to about zero, does not cross)",
            "located_by": how, "displacement_mm": float(best), "bracket_mm": [float(u[i - 1]), float(u[i + 1])],
            "lambda_min_at_onset_N_per_mm": float(cache[best][0]), "lambda_min_first_N_per_mm": float(lam[0]),
            "lambda_min_dip_row_N_per_mm": float(lam[i]),
            "ideal_displacement_mm": ideal, "mode": cache[best][1], "state": cache[best][2],
            "before": ((u[i - 2] if i >= 2 else 0.0, positions(i - 2)), (u[i - 1], p_prev), (0.0, start))}


def plot_mode(path, atoms_frame, mode, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    p = atoms_frame.positions[:, :2]
    m = np.asarray(mode, float)
    m = m / np.abs(m).max()
    amp = 0.05 * float(np.ptp(p[:, 1]))
    q = p + amp * m
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    ax.scatter(p[:, 0], p[:, 1], s=0.3, c="0.75", label="critical state")
    sc = ax.scatter(q[:, 0], q[:, 1], s=0.6, c=np.hypot(*m.T), cmap="viridis", label=f"+ mode x {amp:.2g} mm")
    fig.colorbar(sc, ax=ax, shrink=0.7, label="|mode| (largest = 1)")
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=10)
    ax.legend(loc="upper right", fontsize=8, markerscale=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return str(path)



def _frame_positions(folder, k, default):
    from ase.io import read
    try:
        return read(folder / "trajectory.extxyz", index=k).positions
    except Exception:  # noqa: BLE001 -- no frame: the start
        return default
