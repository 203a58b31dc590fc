"""Plane-stress materials as scikit-fem forms: energy density, first Piola stress, tangent.

Units: E in MPa, lengths in mm, so energies (times the thickness, mm) are in mJ.
Plane stress enters through the Lame constant lambda* = 2 lambda mu / (lambda + 2 mu)
= E nu / (1 - nu^2): exact for the linear model; the two finite-strain models are
2D energies with these constants (their small-strain limit is plane stress, the
thickness change at finite strain is left out). What the reference needs from them
is large rotations at moderate strain, where both are frame-invariant and agree
with each other to second order in the strain.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from skfem import BilinearForm, Functional, LinearForm
from skfem.helpers import ddot, det, grad, inv, mul, trace, transpose

from ..errors import ParameterError

MODELS = ("linear", "svk", "neohooke")


def plane_stress_lame(E, nu):
    """(lambda*, mu) in MPa of plane stress for Young's modulus E (MPa) and Poisson ratio nu."""
    if not E > 0:
        raise ParameterError(f"continuum material: E (MPa) must be > 0, got {E!r}")
    if not -1.0 < nu < 0.5:
        raise ParameterError(f"continuum material: Poisson ratio nu must be in (-1, 0.5), got {nu!r}")
    mu = E / (2.0 * (1.0 + nu))
    return E * nu / (1.0 - nu * nu), mu


def _eye(like):
    z = np.zeros_like(like)
    o = np.ones_like(like)
    return np.array([[o, z], [z, o]])


@dataclass(frozen=True)
class Material:
    """E (MPa), nu, thickness (mm); model: "linear" (small strain and small rotation), "svk"
    (St Venant-Kirchhoff) or "neohooke" (compressible, ln J volumetric term)."""
    E: float
    nu: float
    thickness: float
    model: str = "svk"

    def __post_init__(self):
        if self.model not in MODELS:
            raise ParameterError(f"continuum material: model must be one of {', '.join(MODELS)}, got {self.model!r}")
        if not self.thickness > 0:
            raise ParameterError(f"continuum material: thickness (mm) must be > 0, got {self.thickness!r}")
        plane_stress_lame(self.E, self.nu)

    @property
    def lame(self):
        return plane_stress_lame(self.E, self.nu)

    # ------------------------------------------------------------ pointwise
    def energy_density(self, G):
        """W (MJ/mm^3 = MPa) at displacement gradients G (2, 2, ...)."""
        lam, mu = self.lame
        I = _eye(G[0, 0])
        if self.model == "linear":
            eps = 0.5 * (G + transpose(G))
            return 0.5 * lam * trace(eps) ** 2 + mu * ddot(eps, eps)
        F = I + G
        if self.model == "svk":
            Eg = 0.5 * (mul(transpose(F), F) - I)
            return 0.5 * lam * trace(Eg) ** 2 + mu * ddot(Eg, Eg)
        J = det(F)
        if np.any(J <= 0):
            return np.full_like(J, np.inf)  # inverted: infinite energy, the line search backs off
        lnJ = np.log(J)
        return 0.5 * mu * (ddot(F, F) - 2.0 - 2.0 * lnJ) + 0.5 * lam * lnJ ** 2

    def stress(self, G):
        """First Piola stress P (MPa) at displacement gradients G."""
        lam, mu = self.lame
        I = _eye(G[0, 0])
        if self.model == "linear":
            eps = 0.5 * (G + transpose(G))
            return lam * trace(eps) * I + 2.0 * mu * eps
        F = I + G
        if self.model == "svk":
            Eg = 0.5 * (mul(transpose(F), F) - I)
            return mul(F, lam * trace(Eg) * I + 2.0 * mu * Eg)
        Fit = transpose(inv(F))
        lnJ = np.log(np.abs(det(F)))
        return mu * (F - Fit) + lam * lnJ * Fit

    def tangent(self, G, dG):
        """dP: the stress's derivative at G in the direction dG."""
        lam, mu = self.lame
        I = _eye(G[0, 0])
        if self.model == "linear":
            return self.stress(dG)
        F = I + G
        if self.model == "svk":
            Eg = 0.5 * (mul(transpose(F), F) - I)
            S = lam * trace(Eg) * I + 2.0 * mu * Eg
            dE = 0.5 * (mul(transpose(dG), F) + mul(transpose(F), dG))
            dS = lam * trace(dE) * I + 2.0 * mu * dE
            return mul(dG, S) + mul(F, dS)
        Fi = inv(F)
        Fit = transpose(Fi)
        lnJ = np.log(np.abs(det(F)))
        FidG = mul(Fi, dG)
        return (mu * dG + (mu - lam * lnJ) * mul(Fit, mul(transpose(dG), Fit))
                + lam * trace(FidG) * Fit)

    def tangent_tensor(self, G):
        """C (2, 2, 2, 2, ...): dP_iJ = C_iJkL dG_kL, from :meth:`tangent` in the four unit directions."""
        out = np.empty((2, 2, 2, 2) + G.shape[2:])
        for k in range(2):
            for L in range(2):
                e = np.zeros_like(G)
                e[k, L] = 1.0
                out[:, :, k, L] = self.tangent(G, e)
        return out

    # ------------------------------------------------------------ forms (times the thickness)
    def forms(self):
        """(energy Functional, residual LinearForm, tangent BilinearForm). The energy takes w['G'] (the
        displacement gradient at the quadrature points), the residual w['P'] (:meth:`stress` there),
        the tangent w['C'] (:meth:`tangent_tensor` there): each computed once per state, not once per
        pair of basis functions."""
        h = self.thickness

        @Functional
        def energy(w):
            return h * self.energy_density(np.asarray(w["G"]))

        @LinearForm
        def residual(v, w):
            return h * ddot(np.asarray(w["P"]), grad(v))

        @BilinearForm
        def tangent(u, v, w):
            return h * np.einsum("ijkl...,kl...,ij...->...", np.asarray(w["C"]), grad(u), grad(v))

        return energy, residual, tangent
