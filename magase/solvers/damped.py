"""ViscousVerlet: velocity Verlet with viscous damping, an ASE MD driver for T = 0.

The paper's protocols are damped MD at zero temperature (LAMMPS ``fix
viscous`` / ``fix langevin`` with T = 0). ASE's Langevin does the same job
but draws two Gaussian arrays per step even at T = 0, which for 1e4 atoms
costs more than the forces. Here the friction force -gamma p is integrated
exactly over half steps around a velocity-Verlet kick-drift-kick, a
symmetric splitting (second order, exact for gamma = 0):

    p <- e^{-gamma dt/2} p;  p <- p + dt/2 f;  x <- x + dt p / m;
    f <- f(x);  p <- p + dt/2 f;  p <- e^{-gamma dt/2} p

Constraints act as in ASE's VelocityVerlet (positions through
``adjust_positions``, momenta recomputed from the constrained move, then
``adjust_momenta``), so FixRigid bodies move rigidly.
"""
from __future__ import annotations

import math

from ase.md.md import MolecularDynamics


class ViscousVerlet(MolecularDynamics):
    """Damped velocity Verlet. timestep: ms; friction: 1/ms (1 / damping time)."""

    def __init__(self, atoms, timestep, friction, **kwargs):
        if not (friction >= 0 and math.isfinite(friction)):
            raise ValueError(f"friction: expected a rate >= 0 in 1/ms, got {friction!r}")
        super().__init__(atoms, timestep, **kwargs)
        self.friction = float(friction)

    def todict(self):
        d = super().todict()
        d["friction"] = self.friction
        return d

    def step(self, forces=None):
        atoms = self.atoms
        if forces is None:
            forces = atoms.get_forces(md=True)
        dt = self.dt
        damp = math.exp(-0.5 * self.friction * dt)
        p = atoms.get_momenta() * damp + 0.5 * dt * forces
        masses = atoms.get_masses()[:, None]
        r = atoms.get_positions()
        atoms.set_positions(r + dt * p / masses)
        if atoms.constraints:
            p = (atoms.get_positions() - r) * masses / dt
        atoms.set_momenta(p, apply_constraint=False)
        forces = atoms.get_forces(md=True)
        atoms.set_momenta((atoms.get_momenta() + 0.5 * dt * forces) * damp)
        return forces
