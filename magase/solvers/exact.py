"""solver="exact": Newton's method with the exact sparse Hessian, in the generalized coordinates.

The scenes' beams are slender (w/L = 0.02, a few nodes across): bending is
~1e6 times softer than stretching, and first-order optimizers crawl. Newton
with the exact Hessian (:mod:`magase.solvers.hessian`) converges in tens of
steps instead. Each step solves (H + lambda I) p = -g with a sparse symmetric
factorization without pivoting (:mod:`magase.solvers.factor`: CHOLMOD's or QDLDL's LDL^T,
or SuperLU in symmetric mode), whose pivots give the inertia of H + lambda I (Sylvester):
lambda grows until it is positive definite (Levenberg-Marquardt), then a
backtracking line search on the energy.

Where H + lambda I is indefinite at the shift a step starts with, and a term
declares ``step_gauss_newton`` (penalty contact), that step is solved with the
contact's Gauss-Newton Hessian instead (the curvature of its overlaps dropped:
a pressed pair's negative stiffness across its normal, k delta / r), and the
exact H is tried again at ten times the shift the next step. A step that
overshoots into contact makes that curvature, large against the structure's
soft modes: the shift it forced on every coordinate (100 N/mm on the S4 chain,
where the softest mode is 2e-6) then decayed tenfold a step, a dozen crawling
steps each time. Minima and saddles are still judged on the exact H.

It ends with one of these statuses, and only the first is a success:

* ``"minimum"``: generalized fmax below tolerance and H positive definite
  (factorized with a shift below ``1e-9`` of its mean diagonal);
* ``"saddle"``: the gradient vanished where H has a negative eigenvalue and
  stepping along that mode (both signs, growing amplitudes) did not lower the
  energy, or ``escapes`` escapes were used up;
* ``"stall"``: ``stall_limit`` line searches in a row found no decrease:
  forces and energy disagree, or fmax is below the round-off of the forces;
* ``"diverged"``: an atom moved farther than ``diverge_mm`` from the start, two
  magnets' bodies overlap (closer than their radii of gyration: nothing but
  contact keeps point dipoles apart), or the energy became non-finite: a load
  past what the structure can carry;
* ``"budget"``: the step budget ran out while still descending;
* ``"uncertified"``: (the iterative linear algebra of :mod:`~magase.solvers.iterative` only)
  fmax below tolerance, but the eigensolver did not converge, so the state is not called a minimum.
"""
from __future__ import annotations

import numpy as np
from ..errors import CoincidentMagnetsError, NonFiniteError
from .contact_model import ClosingContacts, predicted_step
from .coordinates import Coordinates
from .factor import factor as factor_shifted
from .hessian import HessianAssembler
from .stability import lowest_modes, step_off


def _coincident(atoms):
    """A message naming a bond whose two atoms coincide (length below 1e-9 of its rest length), or ''."""
    model = getattr(atoms.calc, "model", None)
    if model is None or not len(getattr(model, "bonds", ())):
        return ""
    b = model.bonds
    r = np.linalg.norm(atoms.positions[b[:, 0], :2] - atoms.positions[b[:, 1], :2], axis=1)
    k = int(np.argmin(r / np.maximum(model.bond_r0, 1e-300)))
    if r[k] > 1e-9 * model.bond_r0[k]:
        return ""
    return (f"bonded atoms {b[k, 0]} and {b[k, 1]} coincide (bond {k}, rest length {model.bond_r0[k]:.3g} mm): "
            "a load moved one onto the other; apply it in smaller increments")


CONTACT_GAUSS_NEWTON = True  # (False: the shift alone on an indefinite H, for side-by-side runs)


class ExactNewton:
    """Minimize ``atoms`` (calculator and constraints) by exact sparse Newton steps.

    fmax : N, on every row of the generalized force (atom, grip, body).
    max_step : mm, largest move of a row (an atom, or a body's x, y, L theta) per step.
    escape : step off saddles (True) or report them at once.
    diverge_mm : displacement from the start that counts as divergence (default: 10 x the
        structure's size).
    predict_contacts : put the contacts a step would close into its model
        (:mod:`~magase.solvers.contact_model`; the direct linear algebra only). Default (None):
        only where the contact's Gauss-Newton steps are off (``CONTACT_GAUSS_NEWTON``). With them,
        on the S4 chain at lc 0.2 (benchmarks/bench_step_forms.py), the segments' pull took as many
        Newton steps either way (697 with, 686 without); the disks' Q = 1 run 2,005 against 2,214,
        but 543.6 s CPU against 566.9 (1.04x, within the machine's noise).
    """

    linear = "direct"  # the linear algebra, recorded in Relaxation.linear

    def __init__(self, atoms, fmax=1e-6, max_step=0.5, escape=True, escapes=6, stall_limit=4,
                 diverge_mm=None, coords=None, predict_contacts=None):
        self.atoms = atoms
        self.coords = Coordinates(atoms) if coords is None else coords
        self.hess = HessianAssembler(self.coords, atoms.calc)
        self.fmax, self.max_step, self.escape, self.escapes = float(fmax), float(max_step), escape, int(escapes)
        self.stall_limit = int(stall_limit)
        pos = atoms.positions[:, :2]
        span = float(np.ptp(pos, axis=0).max()) if len(pos) else 1.0
        self.diverge_mm = 10.0 * max(span, 1e-9) if diverge_mm is None else float(diverge_mm)
        self.nsteps = self.nevals = 0
        self.status, self.message = "budget", ""
        self.H = self.lu = None
        self.lam = 0.0
        self.energy_now = self.fmax_now = np.nan
        if predict_contacts is None:
            predict_contacts = not CONTACT_GAUSS_NEWTON
        self.contacts = ClosingContacts(atoms.calc) if predict_contacts and self.linear == "direct" else None
        self.predicted = 0  # contact pairs put into step models
        self.gauss_newton_steps = 0  # steps solved with the contact's Gauss-Newton Hessian (_prepare)
        self.lam_memory = 0.0  # the exact H's shift the next step's starts from (_prepare)
        self.lam_gn = 0.0  # the Gauss-Newton form's last shift, relative to the mean diagonal

    # ------------------------------------------------------------ pieces
    def gradient(self, pos):
        """Reduced gradient (m,) = minus the generalized force of the atoms' own calculator."""
        self.nevals += 1
        return -self.coords.generalized_force(self.atoms.get_forces(apply_constraint=False), pos)

    def energy(self, pos3=None):
        if pos3 is not None:
            self.coords.set(pos3)
        self.nevals += 1
        return self.atoms.get_potential_energy()

    @staticmethod
    def factor(H, lam):
        """(factorization of H + lam I with ``.solve``, or None if singular; number of negative pivots):
        :func:`magase.solvers.factor.factor` (CHOLMOD's LDL^T where installed, else QDLDL's, else SuperLU)."""
        return factor_shifted(H, lam)

    def _stop(self, status, message=""):
        self.status, self.message = status, message
        return status == "minimum"

    # ------------------------------------------------------------ the iteration
    def run(self, steps=500, callback=None):
        """Iterate; True only at a verified minimum (``status`` says what happened).

        callback(self) each iteration; returning True stops the run (status "stopped").
        """
        co = self.coords
        start = self.atoms.positions[:, :2].copy()
        lam_rel, fails, escapes = 0.0, 0, 0
        for _ in range(steps + 1):
            pos = co.positions()
            try:
                g = self.gradient(pos)
                e0 = self.energy()
            except (NonFiniteError, CoincidentMagnetsError) as err:
                return self._stop("diverged", f"non-finite result: {err}")
            self.energy_now, self.fmax_now = float(e0), co.fmax(g)
            if callback is not None and callback(self):
                return self._stop("stopped", "stopped by the caller")
            if g.size == 0:  # nothing may move
                return self._stop("minimum")
            hit = co.overlapping_magnets(pos) if self.nsteps else None
            if hit is not None:
                return self._stop("diverged", f"magnets at atoms {hit[0]} and {hit[1]} are {hit[2]:.3g} mm apart: "
                                  "their bodies overlap (the energy fell to {:.6g} mJ); nothing but contact "
                                  "keeps magnets apart".format(e0))
            moved = float(np.sqrt(((pos - start) ** 2).sum(1)).max())
            if moved > self.diverge_mm:
                return self._stop("diverged", f"an atom moved {moved:.3g} mm from its start (limit "
                                  f"{self.diverge_mm:.3g} mm) while the energy fell to {e0:.6g} mJ")
            if self.nsteps >= steps:
                return self._stop("budget", f"fmax {self.fmax_now:.3g} N after {self.nsteps} steps")
            try:
                H = self.hess.reduced(pos)
            except (NonFiniteError, CoincidentMagnetsError) as err:  # finite differences past a contact
                return self._stop("diverged", f"the Hessian cannot be formed here: {err}")
            scale = float(np.abs(H.diagonal()).mean()) or 1.0
            if not scale < 1e100:  # a bond of zero length: its stiffness has no direction (1 / r)
                return self._stop("diverged", _coincident(self.atoms) or
                                  f"the Hessian is not finite (mean diagonal {scale:.3g} N/mm)")
            converged = self.fmax_now < self.fmax
            lam_rel = self._prepare(H, scale, converged, lam_rel)
            lam = self.lam_memory
            if converged:
                definite = self._definite(H, scale)
                if definite is None:
                    return self._stop("uncertified", self.message)
                if definite:
                    return self._stop("minimum")
                if not self.escape or escapes >= self.escapes:
                    return self._stop("saddle", self._saddle_message(H, scale, escapes))
                escapes += 1
                if not self._escape(H, g, pos, e0):
                    return self._stop("saddle", self._saddle_message(H, scale, escapes) +
                                      "; stepping along its mode (both signs) did not lower the energy")
                continue
            p = self._direction(H, g)
            ok, alpha = False, 0.0
            if self.contacts:
                q, added = predicted_step(self, H, g, pos, p, self.contacts)
                if added and g @ q < 0:  # a descent direction of the true energy: try it first
                    self.predicted += added
                    ok, alpha = self._line_search(pos, q, g, e0)
                    if ok and alpha < 1.0:  # backtracked: the model's active branch was wrong somewhere
                        ok, alpha = self._better_of(pos, p, g, e0, alpha)
            if not ok or alpha < 1e-6:  # the prediction was wrong: the plain Newton step
                ok, alpha = self._line_search(pos, p, g, e0)
            self.nsteps += 1
            if ok and alpha < 1e-6:  # accepted only because nothing moved: no progress either
                ok = False
            if not ok:
                co.restore(pos)
                lam_rel = max(lam / scale * 10, 1e-6)
                fails += 1
                if fails >= self.stall_limit:
                    return self._stop("stall", f"{fails} line searches in a row found no lower energy at "
                                      f"fmax {self.fmax_now:.3g} N: the forces are not the gradient of the "
                                      "energy, or fmax is below their round-off")
            else:
                fails = 0
                if alpha == 1.0:
                    lam_rel = lam / scale / 10 if lam / scale > 1e-9 else 0.0
        return self._stop("budget", f"fmax {self.fmax_now:.3g} N after {self.nsteps} steps")

    def _better_of(self, pos, p, g, e0, alpha_q):
        """The predicted step's line search backtracked to ``alpha_q`` (atoms at its trial): search
        the plain step ``p`` too and keep whichever ends lower; returns (True, alpha of the kept).
        (A pair in the model attracts while it is still apart -- its active branch -- and a step
        that is steered by it can be nearly orthogonal to the gradient: measured at lc 0.2 on the
        S4 chain, 55 accepted steps in a row at alpha 1/1024-1/64 that moved nothing.)"""
        at_q, e_q = self.atoms.positions.copy(), self.energy()
        ok, alpha = self._line_search(pos, p, g, e0)
        if ok and alpha >= 1e-6 and self.energy() < e_q:
            return True, alpha
        self.coords.set(at_q)
        return True, alpha_q

    def _line_search(self, pos, p, g, e0):
        """Backtracking (Armijo) along p clipped to max_step; (accepted, alpha), atoms at the trial."""
        co = self.coords
        big = co.fmax(p)
        if big > self.max_step:
            p = p * (self.max_step / big)
        slope = g @ p
        alpha = 1.0
        for _ in range(40):
            try:
                e1 = self.energy(co.move(pos, alpha * p))
            except (NonFiniteError, CoincidentMagnetsError):  # a trial past a singularity
                e1 = np.inf
            if e1 <= e0 + 1e-4 * alpha * slope or (abs(e1 - e0) <= 1e-13 * max(abs(e0), 1.0) and alpha < 1e-3):
                return True, alpha
            alpha *= 0.5
        return False, alpha

    # ------------------------------------------------------------ the linear algebra (iterative.py overrides)
    def _prepare(self, H, scale, converged, lam_rel):
        """Factor H + lam I with lam growing from ``lam_rel`` x ``scale`` until positive definite;
        returns the next step's relative shift."""
        lam = (1e-10 if converged else max(lam_rel, 1e-10)) * scale
        self.lu = None  # let go of the last factors: QDLDL then refactors their solver in place
        if not converged and CONTACT_GAUSS_NEWTON and self.linear == "direct":
            lu, neg = self.factor(H, lam)
            if lu is not None and neg == 0:
                self.H, self.lu, self.lam = H, lu, lam
                self.lam_memory = lam
                return lam_rel
            D = self.hess.gauss_newton_part()
            if D is not None:  # the contact's Gauss-Newton form, from a tenth of its last shift
                self.gauss_newton_steps += 1
                self._factor_ladder(H + D, max(self.lam_gn / 10, 1e-10) * scale, scale)
                self.lam_gn = self.lam / scale
                # the exact H next at ten times this shift: the memory of an accepted step at 100 x
                self.lam_memory = 100.0 * max(lam, 1e-8 * scale)
                return lam_rel
            lam = max(lam * 10.0, 1e-8 * scale)
        self._factor_ladder(H, lam, scale)
        self.lam_memory = self.lam
        if not converged:  # start the next shift where this one ended (fewer factorizations)
            lam_rel = max(lam_rel, self.lam / scale / 10)
        return lam_rel

    def _factor_ladder(self, H, lam, scale):
        """Factor H + lam I, lam growing tenfold (from at least 1e-8 x scale) until positive definite."""
        while True:
            lu, neg = self.factor(H, lam)
            if lu is not None and neg == 0:
                break
            lu = None
            lam = max(lam * 10.0, 1e-8 * scale)
        self.H, self.lu, self.lam = H, lu, lam

    def _definite(self, H, scale):
        """At fmax below tolerance: is H positive definite (None: could not tell)?"""
        return self.lam <= 1e-9 * scale

    def _direction(self, H, g):
        return -self.lu.solve(g)

    def _lowest(self, H):
        """(eigenvalues, vectors) of the lowest mode of H."""
        return lowest_modes(H, k=1, lu=None)

    def _saddle_message(self, H, scale, escapes):
        vals, _ = self._lowest(H)
        lo = f"{vals[0]:.3g} N/mm" if len(vals) else "negative (by the factorization's inertia)"
        return f"gradient below fmax at a saddle: lowest eigenvalue {lo} after {escapes} escape(s)"

    def _escape(self, H, g, pos, e0):
        """Leave a saddle along the most negative curvature direction; True if the energy fell."""
        co = self.coords
        vals, vecs = self._lowest(H)
        if not len(vals) or vals[0] >= 0:
            return False
        v = vecs[:, 0]
        if g @ v > 0:
            v = -v
        if not step_off(co, v, self.max_step, e0):
            return False
        self.nsteps += 1
        return True
