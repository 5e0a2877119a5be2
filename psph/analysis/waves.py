"""The speed of a linear sound wave on a particle lattice: a kernel's dispersion error.

A standing wave v_x = A sin(2 pi x / L) in a periodic box of uniform gas at
rest (no artificial viscosity; 1D, or a plane wave along x on a 2D/3D lattice) oscillates with period L / c_eff; the first
zero of the velocity's projection on sin(2 pi x / L) comes at a quarter
period.  c_eff / c measures how well the kernel's discrete sums reproduce the
continuum pressure gradient at a given h / dx.
"""
from __future__ import annotations

import numpy as np


def linear_wave_speed(kernel: str, h_over_dx: float, n: int = 100, self_term: str = "auto",
                      cutoff: float = 4.0, amplitude: float = 1e-4, dim: int = 1,
                      normalisation: str = "unit", neighbour_cap: int = 0) -> float:
    """c_eff / c of a standing sound wave of wavelength L = n dx (c = 1, gamma = 5/3).

    ``dim`` = 2 or 3 runs a plane wave along x on a periodic n^dim lattice;
    ``normalisation`` is the kernel's (GASPHER 1D: "unit" or eq. 8's "printed");
    ``neighbour_cap`` the [kernel] key (0: none).
    """
    from psph.scene import resolve
    from psph.simulation import Simulation

    scene = resolve({
        "scene": {"name": "sound_wave", "dimension": dim, "end_time": 1.0},
        "kernel": {"type": kernel, "h": h_over_dx / n, "cutoff": cutoff, "self_term": self_term,
                   "normalisation": normalisation, "neighbour_cap": int(neighbour_cap)},
        "physics": {"artificial_viscosity": "none"},
        "boundaries": {"periodic": ["x", "y", "z"][:dim]},
        "setup": {"kind": "lattice", "n_per_axis": n, "u": 0.9, "rho": 1.0},  # c^2 = 10/9 u
    })
    sim = Simulation(scene)
    mode = lambda: np.sin(2 * np.pi * sim.store["position"][:, 0])  # noqa: E731
    sim.store["velocity"][:, 0] = amplitude * mode()
    sim.compute_forces()
    sim.dt = sim.next_dt()
    t_prev, p_prev = 0.0, amplitude * n**dim / 2
    while sim.time < 1.0:
        sim.step()
        p = float(np.sum(sim.store["velocity"][:, 0] * mode()))
        if p <= 0.0:
            t_zero = t_prev + p_prev * (sim.time - t_prev) / (p_prev - p)
            return 0.25 / t_zero
        t_prev, p_prev = sim.time, p
    raise RuntimeError("the wave did not reach its quarter period by t = 1")
