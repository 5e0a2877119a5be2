"""Kick-drift-kick leapfrog (docs/architecture.md section 2).

    v_{1/2} = K(v_n, a_n, dt/2),   u_{1/2} = u_n + (du/dt)_n dt/2
    x_{n+1} = x_n + v_{1/2} dt;  wrap, migrate, boundary pass (sinks, merging, injectors)
    forces at x_{n+1} with the predicted K(v_{1/2}, a_n, dt/2), u_{1/2} + (du/dt)_n dt/2
    v_{n+1} = K(v_{1/2}, a_{n+1}, dt/2),   u_{n+1} = u_{1/2} + (du/dt)_{n+1} dt/2

The kick K(v, a, tau) is v + a tau in an inertial frame.  In the frame
rotating with Omega (the binary's), the Coriolis acceleration -2 Omega x v
depends on the velocity; the kick treats it by the implicit midpoint rule,

    v' = v + tau (a - 2 Omega x (v + v') / 2),

a 2x2 linear solve (a Cayley rotation).  The Coriolis term is then evaluated
at the mean velocity of the kick, to which it is perpendicular, so it does
no work to rounding: the kinetic energy changes by tau a.(v + v')/2 only, and
the Jacobi constant of a ballistic particle is conserved as well as the
leapfrog conserves energy in a static potential (bounded error, O(dt^2), no
drift).  An explicit Coriolis kick would add work of order (Omega tau)^2 |v|^2
each kick.

Fixed (wall) particles keep their position and velocity (:mod:`psph.boundaries.walls`).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from psph.boundaries.walls import wall_impulse


def kick_velocity(v: np.ndarray, a: np.ndarray, omega: float, tau: float) -> np.ndarray:
    """K(v, a, tau): v + tau a, with the Coriolis term of a frame rotating at omega about z.

    ``tau`` is a number or one value per row (block time steps)."""
    if np.ndim(tau):
        tau = np.asarray(tau, dtype=float)
        if omega == 0.0:
            return v + a * tau[:, None]
        # block steps: one loop instead of a dozen array passes (the same expressions,
        # so the same bits)
        return _kick_rows_rotating(np.ascontiguousarray(v, dtype=float),
                                   np.ascontiguousarray(a, dtype=float), float(omega),
                                   np.ascontiguousarray(tau))
    if omega == 0.0:
        return v + a * tau
    b = omega * tau
    cx = v[:, 0] + tau * a[:, 0] + b * v[:, 1]
    cy = v[:, 1] + tau * a[:, 1] - b * v[:, 0]
    out = np.empty_like(v)
    inv = 1.0 / (1.0 + b * b)
    out[:, 0] = (cx + b * cy) * inv
    out[:, 1] = (cy - b * cx) * inv
    out[:, 2] = v[:, 2] + tau * a[:, 2]
    return out


@njit(cache=True)
def _kick_rows_rotating(v, a, omega, tau):
    """:func:`kick_velocity` of a rotating frame with one tau per row, row by row."""
    n = v.shape[0]
    out = np.empty((n, 3))
    for i in range(n):
        t = tau[i]
        b = omega * t
        cx = v[i, 0] + t * a[i, 0] + b * v[i, 1]
        cy = v[i, 1] + t * a[i, 1] - b * v[i, 0]
        inv = 1.0 / (1.0 + b * b)
        out[i, 0] = (cx + b * cy) * inv
        out[i, 1] = (cy - b * cx) * inv
        out[i, 2] = v[i, 2] + t * a[i, 2]
    return out


@njit(cache=True, fastmath=False)
def courant_force_energy_dt(dt, h, vs, acc, fixed, u, du_dt, courant, force, energy):
    """min(dt, C_cour h / v_sig, C_force sqrt(h / |a|) of the particles that move,
    C_u u / |du/dt| of those with u > 0 and du/dt != 0 when C_u > 0), in one pass.

    The criteria of particles with v_sig = 0 or a = 0 are infinite (left out).
    Each value is the expression of the array form it replaces (|a| =
    sqrt(a_x^2 + a_y^2 + a_z^2) summed in that order), and a minimum does not
    depend on its order: the same dt to the bit.
    """
    for i in range(h.size):
        if vs[i] > 0.0:
            dt = min(dt, courant * h[i] / vs[i])
        if not fixed[i]:
            amag = np.sqrt(acc[i, 0] * acc[i, 0] + acc[i, 1] * acc[i, 1] + acc[i, 2] * acc[i, 2])
            if amag > 0.0:
                dt = min(dt, force * np.sqrt(h[i] / amag))
        if energy > 0.0:
            rate = abs(du_dt[i])
            if rate > 0.0 and u[i] > 0.0:
                dt = min(dt, energy * u[i] / rate)
    return dt


def _kick(sim, dt_half, last=False):
    s = sim.store
    move = ~s["fixed"]
    # every rank takes part in the reduction, with or without wall particles
    sim.wall_impulse += sim.domain.sum(wall_impulse(s, dt_half))
    if move.all():
        s["velocity"] = kick_velocity(s["velocity"], s["acceleration"], sim.frame_rotation,
                                      dt_half)
    else:
        s["velocity"][move] = kick_velocity(s["velocity"][move], s["acceleration"][move],
                                            sim.frame_rotation, dt_half)
    sim.kick_internal_energy(dt_half, last)
    if s.has("av_alpha_rate"):
        # the viscosity switch (Morris & Monaghan 1997), kept within [alpha_min, alpha]
        ph = sim.physics
        s["av_alpha"] = np.clip(s["av_alpha"] + s["av_alpha_rate"] * dt_half, ph.alpha_min,
                                ph.alpha)


def kdk_step(sim, dt: float) -> None:
    """One leapfrog step of length dt on ``sim`` (a psph Simulation)."""
    s = sim.store
    half = 0.5 * dt
    _kick(sim, half)
    move = ~s["fixed"]
    # without wall particles (most scenes) the whole arrays, not masked copies: the same
    # arithmetic element by element, without gathering and scattering every row
    if move.all():
        s["position"] += s["velocity"] * dt
    else:
        s["position"][move] += s["velocity"][move] * dt
    sim.domain.wrap(s["position"])
    sim.domain.migrate(s)
    sim.apply_boundaries(half)
    move = ~s["fixed"]
    if move.all():
        v_pred = kick_velocity(s["velocity"], s["acceleration"], sim.frame_rotation, half)
    else:
        v_pred = s["velocity"].copy()
        v_pred[move] = kick_velocity(s["velocity"][move], s["acceleration"][move],
                                     sim.frame_rotation, half)
    u_pred = sim.predict_internal_energy(half)
    sim.drift_dt = dt    # the Cullen & Dehnen switch's d(div v)/dt
    sim.compute_forces(v_pred, u_pred)
    _kick(sim, half, last=True)
    check_internal_energy(sim, sim.time + dt)


def check_internal_energy(sim, t: float) -> None:
    """Stop with the particle named when a kick left an internal energy below zero."""
    from psph.simulation import SimulationError

    s = sim.store
    u = s["internal_energy"]
    if s.n and u.min() < 0.0:
        i = int(np.argmin(u))
        raise SimulationError(
            f"negative internal energy {u[i]:.3g} for particle id {s['ids'][i]} at "
            f"t = {t:.6g}: lower [time] courant (now {sim.physics.courant}) "
            "or check the initial conditions")
