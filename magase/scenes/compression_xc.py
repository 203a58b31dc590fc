"""S2 compression: the second, independent onset by eigenvalue -- the load where the mode-held
fundamental state x_c(u) loses its stability -- and its cross-check (used by
:func:`magase.scenes.compression_buckling.cross_check`).

x_c(u) is the energy's minimum at the load u with the buckling mode's amplitude held at its value at
the start of the compression (:mod:`magase.solvers.constrained`): the imperfect structure's
fundamental state with the imperfection's growth along the mode removed. Its lowest eigenvalue
(of the unconstrained reduced Hessian) lambda_c(u) crosses zero, from + below to - above, at the
load where that state stops being a minimum: the bifurcation of the mode-held path. For a
perfect structure this is the natural path's onset; for a strongly imperfect one it need not be
the load where the natural path turns fastest into the mode (its eigenvalue's dip), and the two
differ by what the definition of "onset" does.

The search: a bracket [u_lo, u_hi] with lambda_c(u_lo) > 0 > lambda_c(u_hi) is found from the two
seeds (the cross-check's x_c at 0.95 / 1.05 x the natural onset) by secant steps outwards, then
narrowed by regula falsi (each side's step clamped to 10-90 % of the bracket) until it is below
``TOL`` of the load; each point is one constrained minimization from the nearest x_c states
interpolated (or extrapolated) linearly in u. The zero is the linear interpolation in the final
bracket. Where lambda_c does not fall to zero within the travel (it rises, or is still positive
at the travel's end), or is negative down to the first load, there is no such crossing: the
mode-held path does not bifurcate, the curve does not buckle in that sense.
"""
from __future__ import annotations

import numpy as np

TOL = 0.005  # the bracket's width relative to the load at which the search stops
EVALUATIONS = 6  # constrained minimizations the search may add to its two seeds
DELTA = 0.03  # the cross-check of x_c's zero at u* (1 -+ DELTA) where the search has no point
NEAR = (0.01, 0.06)  # ... at the search's nearest points this far (relative) before / past u*


def _lam_xc(prot, m, ref0, u, start):
    """(lambda_c N/mm, |cos| with m, x_c positions, constrained status) at the load u."""
    from .compression_buckling import _constrained_state, _lowest
    a = prot.atoms
    prot.set_value(u)
    a.set_positions(start, apply_constraint=True)
    rc = _constrained_state(prot, m, ref0)
    lam, ov = _lowest(a, m)
    return lam, ov, a.get_positions().copy(), rc.status


def mode_held_onset(prot, m, ref0, seeds, u_max, u_min=None):
    """The load where lambda_c(u) crosses zero (+ to -), see the module's docstring.

    ``m``: the mode (N, 2), largest entry 1; ``ref0``: the start of the compression; ``seeds``:
    [(u, lambda_c, x_c positions, status)], at least two loads; ``u_max`` / ``u_min``: the travel
    (u_min defaults to 5 % of it). Returns a dict: ``found``, ``displacement_mm`` (None where not
    found), ``bracket_mm``, ``evaluations`` [(u, lambda, overlap, status)] in order (the seeds
    first), ``why_not`` where not found; the private key ``_states`` {u: positions}.
    """
    pts = {float(u): (float(lam), pos, st, None) for u, lam, pos, st in seeds}
    order = [float(s[0]) for s in seeds]
    u_min = 0.05 * u_max if u_min is None else u_min
    why = None

    def start_at(x):
        us = sorted(pts)
        lo = [v for v in us if v <= x]
        hi = [v for v in us if v >= x]
        if lo and hi:
            a, b = lo[-1], hi[0]
        elif lo:
            a, b = (us[-2], us[-1]) if len(us) > 1 else (us[-1], us[-1])
        else:
            a, b = us[0], (us[1] if len(us) > 1 else us[0])
        if a == b:
            return pts[a][1]
        f = (x - a) / (b - a)
        return pts[a][1] + f * (pts[b][1] - pts[a][1])

    def ev(x):
        x = float(x)
        lam, ov, pos, st = _lam_xc(prot, m, ref0, x, start_at(x))
        pts[x] = (lam, pos, st, ov)
        order.append(x)

    for _ in range(EVALUATIONS + 1):
        us = sorted(pts)
        lam = [pts[v][0] for v in us]
        br = next((k for k in range(len(us) - 1) if lam[k] > 0 > lam[k + 1]), None)
        if br is not None:
            lo, hi = us[br], us[br + 1]
            if hi - lo <= TOL * hi or len(order) >= EVALUATIONS + len(seeds):
                break
            w = hi - lo
            x = lo + w * lam[br] / (lam[br] - lam[br + 1])
            x = min(max(x, lo + 0.1 * w), hi - 0.1 * w)
        elif lam[0] <= 0:  # unstable at the lowest load tried: the crossing is below it
            if us[0] <= u_min * (1 + 1e-9):
                why = f"x_c is unstable down to {us[0]:.4g} mm (lambda {lam[0]:.3g} N/mm)"
                break
            slope = (lam[1] - lam[0]) / (us[1] - us[0])
            x = us[0] - lam[0] / slope if slope < 0 else us[0] - 2.0 * (us[1] - us[0])
            x = max(u_min, min(x, us[0] - 0.5 * (us[1] - us[0])))
        else:  # stable at every load tried: the crossing is above the highest
            slope = (lam[-1] - lam[-2]) / (us[-1] - us[-2])
            if us[-1] >= u_max * (1 - 1e-9):
                why = f"x_c is still stable at the travel's end {us[-1]:.4g} mm (lambda {lam[-1]:.3g} N/mm)"
                break
            x = us[-1] - lam[-1] / slope if slope < 0 else us[-1] + 2.0 * (us[-1] - us[-2])
            x = min(u_max, max(x, us[-1] + 0.5 * (us[-1] - us[-2])))
        if len(order) >= EVALUATIONS + len(seeds):
            why = why or "no bracket within the search's evaluations"
            break
        ev(x)
    us = sorted(pts)
    lam = [pts[v][0] for v in us]
    br = next((k for k in range(len(us) - 1) if lam[k] > 0 > lam[k + 1]), None)
    out = {"evaluations": [(u, pts[u][0], pts[u][3], pts[u][2]) for u in order],
           "_states": {u: pts[u][1] for u in pts},
           "_points": {u: (pts[u][0], pts[u][3], pts[u][1], pts[u][2]) for u in pts}}
    if br is None:
        out.update(found=False, displacement_mm=None, bracket_mm=None,
                   why_not=why or "lambda_c does not cross zero from + to - at the loads tried")
        return out
    lo, hi = us[br], us[br + 1]
    z = lo + (hi - lo) * lam[br] / (lam[br] - lam[br + 1])
    out.update(found=True, displacement_mm=float(z), bracket_mm=[lo, hi], why_not=None)
    return out
