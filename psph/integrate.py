"""Kick-drift-kick leapfrog (DESIGN.md section 2).

    v_{1/2} = v_n + a_n dt/2,   u_{1/2} = u_n + (du/dt)_n dt/2
    x_{n+1} = x_n + v_{1/2} dt
    forces at x_{n+1} with the predicted v_{1/2} + a_n dt/2, u_{1/2} + (du/dt)_n dt/2
    v_{n+1} = v_{1/2} + a_{n+1} dt/2,   u_{n+1} = u_{1/2} + (du/dt)_{n+1} dt/2

Fixed (wall) particles keep their position and velocity; the momentum they
would have taken is accumulated in ``wall_impulse`` so that gas momentum plus
wall impulse is the conserved total.  Their internal energy evolves, so the
heat exchanged with the gas stays in the energy budget.
"""
from __future__ import annotations

import numpy as np


def _kick(sim, dt_half):
    s = sim.store
    move = ~s["fixed"]
    acc = s["acceleration"]
    s["velocity"][move] += acc[move] * dt_half
    # every rank takes part in the reduction, with or without wall particles
    m = s["mass"][~move]
    sim.wall_impulse += sim.domain.sum((m[:, None] * acc[~move]).sum(axis=0) * dt_half)
    s["internal_energy"] += s["du_dt"] * dt_half


def kdk_step(sim, dt: float) -> None:
    """One leapfrog step of length dt on ``sim`` (a psph Simulation)."""
    from psph.simulation import SimulationError

    s = sim.store
    half = 0.5 * dt
    _kick(sim, half)
    move = ~s["fixed"]
    s["position"][move] += s["velocity"][move] * dt
    sim.domain.wrap(s["position"])
    sim.domain.migrate(s)
    move = ~s["fixed"]
    v_pred = s["velocity"].copy()
    v_pred[move] += s["acceleration"][move] * half
    u_pred = s["internal_energy"] + s["du_dt"] * half
    sim.compute_forces(v_pred, u_pred)
    _kick(sim, half)
    u = s["internal_energy"]
    if s.n and u.min() < 0.0:
        i = int(np.argmin(u))
        raise SimulationError(
            f"negative internal energy {u[i]:.3g} for particle id {s['ids'][i]} at "
            f"t = {sim.time + dt:.6g}: lower [time] courant (now {sim.physics.courant}) "
            "or check the initial conditions")
