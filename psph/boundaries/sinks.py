"""The accretion sphere and the outer sphere (paper section 6.1, a and b).

Particles inside ``accretion_radius`` of the primary (the origin) are accreted,
particles beyond ``outer_radius`` of it are ejected: both are removed and
counted, with the mass and the energy m (v^2/2 + u + Phi) they carry out of
the system (the monitor's open-system budget).  The internal energy counted is
the one predicted for the end of the step; with one global step the mechanical
energy is centred on the step's middle (:meth:`Sinks.centred_energy`), with
block steps it is the end-of-step prediction.
"""
from __future__ import annotations

import numpy as np

from psph.physics.terms import Term


class Sinks(Term):
    """``[boundaries] accretion_radius`` and ``outer_radius`` (0: none)."""

    name = "sinks"
    passes = ("boundary",)

    def __init__(self, accretion_radius: float, outer_radius: float):
        super().__init__()
        self.r_acc = float(accretion_radius)
        self.r_out = float(outer_radius)

    @staticmethod
    def centred_energy(sim, pos, v_half, tau) -> np.ndarray:
        """v^2/2 + Phi of particles removed after the drift, centred on the step's middle:
        |v_{n+1/2}|^2 / 2 + (Phi(x_n) + Phi(x_{n+1})) / 2, with x_n = x_{n+1} - v_{n+1/2} dt.

        A particle crossing into the accretion sphere is at the fastest part of its
        orbit, where the leapfrog's own energy is off by about (Omega dt)^2; the
        end-of-step prediction v_{n+1/2} + a_n tau adds a first-order error in the
        change of a.  The centred value is second order and, measured on ballistic
        infall in the binary at [time] orbital = 0.02, 13 times closer to the orbit's
        conserved energy (median 4.9e-4 against 6.7e-3 of v0^2)."""
        old = pos - v_half * (2.0 * tau)
        return 0.5 * np.sum(v_half * v_half, axis=1) + 0.5 * (sim.potential(old)
                                                              + sim.potential(pos))

    def boundary(self, sim, dt_half: float) -> None:
        """Remove and count the particles inside the accretion or beyond the outer sphere."""
        self.count("boundary")
        s = sim.store
        pos = s["position"]
        r2 = np.sum(pos * pos, axis=1)
        acc = r2 < self.r_acc * self.r_acc if self.r_acc > 0 else np.zeros(s.n, bool)
        out = ~acc & (r2 > self.r_out * self.r_out) if self.r_out > 0 else np.zeros(s.n, bool)
        gone = acc | out
        local = np.zeros(6)
        if gone.any():
            m = s["mass"]
            tau = sim.predict_tau(dt_half)  # one per particle with block steps
            u = s["internal_energy"] + s["du_dt"] * tau
            if np.ndim(tau):
                vel = s["velocity"] + s["acceleration"] * np.reshape(tau, (-1, 1))
                e = m * (0.5 * np.sum(vel * vel, axis=1) + u + sim.potential(pos))
            else:
                e = np.zeros(s.n)
                e[gone] = m[gone] * (u[gone] + self.centred_energy(sim, pos[gone],
                                                                   s["velocity"][gone], tau))
            local[:] = (acc.sum(), m[acc].sum(), e[acc].sum(),
                        out.sum(), m[out].sum(), e[out].sum())
        g = sim.domain.sum(local)
        c = sim.counters
        for k, (key, val) in enumerate(zip(
                ("accreted_count", "accreted_mass", "accreted_energy",
                 "ejected_count", "ejected_mass", "ejected_energy"), g)):
            c[key] = (int(c.get(key, 0)) + int(round(val))) if k % 3 == 0 else \
                float(c.get(key, 0.0)) + float(val)
        s.remove(gone)
