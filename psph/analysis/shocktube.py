"""Comparison of a shock-tube snapshot (1D, or the 3D tube) with the exact Riemann solution.

What ``psph compare SNAPSHOT`` prints and plots (docs/analysis.md): the L1
errors of density, specific internal energy, pressure and velocity inside a
window around the waves, and the exact and measured position of the shock.

The L1 error of a quantity q is

    L1(q) = sum_i (m_i / rho_i) |q_i - q_exact(x_i)| / ((b - a) <|q_exact|>_[a,b])

over the non-fixed particles with a <= x_i <= b; <|q_exact|> is the mean over
a fine uniform grid across the window, so L1 is a relative error (0.01 means
"1 % of the typical value").  For the 3D tube (``setup.kind = "shock_tube_3d"``,
a periodic square cross-section of area A) the particle volumes m/rho are
divided by A too, i.e. the norm is over the window's volume (b - a) A; its
shock position is located on the density averaged over each lattice layer.
"""
from __future__ import annotations

import math

import os

import numpy as np

from psph.analysis.riemann import RiemannSolution
from psph.io.snapshot import Snapshot, read_snapshot

__all__ = [
    "QUANTITIES",
    "check_shock_tube",
    "exact_for_snapshot",
    "default_window",
    "l1_errors",
    "measured_shock_position",
    "shock_summary",
    "compare_plot",
    "format_report",
    "compare_snapshot",
]

#: The compared quantities, in the order they are printed and plotted.
QUANTITIES = ("density", "internal_energy", "pressure", "velocity")

# Fraction of the tube length added on each side of the waves (default window).
WINDOW_MARGIN = 0.05
# The window keeps this many h, plus the fixed wall particles, from each end,
# where the wall (not the exact infinite-tube solution) shapes the flow.
WALL_CLEARANCE_H = 10.0
# Points of the uniform grid for the window means of |q_exact|.
_MEAN_GRID = 100_001
#: the setups the comparison knows, and their dimension
TUBE_DIMENSION = {"shock_tube": 1, "shock_tube_3d": 3}

_LABELS = {
    "density": r"density $\rho$",
    "internal_energy": r"specific internal energy $e$",
    "pressure": r"pressure $p$",
    "velocity": r"velocity $v$",
}


# -- scene -------------------------------------------------------------------

def check_shock_tube(snap: Snapshot) -> dict:
    """The scene of a shock-tube snapshot (1D tube or 3D tube), checked.

    Returns
    -------
    dict
        The resolved scene (nested dict).

    Raises
    ------
    ValueError
        If the snapshot has no scene, its setup.kind is not 'shock_tube' (1D)
        or 'shock_tube_3d' (3D), or a needed key is missing.
    """
    scene = snap.scene
    if not scene:
        raise ValueError(f"snapshot {snap.path!r} carries no scene: cannot build the exact solution")
    kind = scene.get("setup", {}).get("kind")
    if kind not in TUBE_DIMENSION:
        raise ValueError(
            f"snapshot {snap.path!r} has setup.kind = {kind!r}; the exact comparison "
            "needs setup.kind = 'shock_tube' (1D) or 'shock_tube_3d'")
    if snap.dimension != TUBE_DIMENSION[kind]:
        raise ValueError(
            f"snapshot {snap.path!r} has dimension {snap.dimension}; setup.kind = {kind!r} "
            f"is {TUBE_DIMENSION[kind]}D")
    setup = scene["setup"]
    needed = ("x_min", "x_max", "x_interface", "rho_left", "rho_right", "u_left", "u_right")
    for key in needed + (("n_x", "n_cross") if kind == "shock_tube_3d" else ()):
        if key not in setup:
            raise ValueError(f"snapshot {snap.path!r}: scene has no setup.{key}")
    if "gamma" not in scene.get("eos", {}):
        raise ValueError(f"snapshot {snap.path!r}: scene has no eos.gamma")
    if "h" not in scene.get("kernel", {}):
        raise ValueError(f"snapshot {snap.path!r}: scene has no kernel.h")
    return scene


def exact_for_snapshot(snap: Snapshot) -> RiemannSolution:
    """The exact solution for the scene of a shock-tube snapshot.

    p = (gamma - 1) rho u from the scene's setup.rho_left/right and
    setup.u_left/right, velocities setup.v_left/right (default 0: at rest),
    x0 = setup.x_interface.
    """
    scene = check_shock_tube(snap)
    s, gamma = scene["setup"], float(scene["eos"]["gamma"])
    return RiemannSolution(
        s["rho_left"], s.get("v_left", 0.0), (gamma - 1.0) * s["rho_left"] * s["u_left"],
        s["rho_right"], s.get("v_right", 0.0), (gamma - 1.0) * s["rho_right"] * s["u_right"],
        gamma, x0=s["x_interface"])


# -- particles ---------------------------------------------------------------

def _walls(scene: dict) -> int:
    """How many of the outermost particles at each end are the walls."""
    s = scene["setup"]
    if s["kind"] == "shock_tube_3d":
        return int(s.get("n_wall", 0)) * int(s["n_cross"]) ** 2
    return int(s.get("n_fixed", 0))


def _cross_section(scene: dict) -> float:
    """The area the particle volumes are spread over: 1 in 1D, the 3D tube's (n_cross dx)^2."""
    s = scene["setup"]
    if s["kind"] == "shock_tube_3d":
        return (s["n_cross"] * (s["x_max"] - s["x_min"]) / s["n_x"]) ** 2
    return 1.0


def _moving_mask(snap: Snapshot, n_fixed: int) -> np.ndarray:
    """True for the particles that move (not wall particles).

    Without a 'fixed' field, the n_fixed outermost particles at each end are
    taken as the walls (how the shock-tube setup places them).
    """
    if "fixed" in snap.fields:
        return ~np.asarray(snap.fields["fixed"], dtype=bool)
    x = snap.fields["position"][:, 0]
    mask = np.ones(len(x), dtype=bool)
    if n_fixed > 0:
        order = np.argsort(x, kind="stable")
        mask[order[:n_fixed]] = False
        mask[order[-n_fixed:]] = False
    return mask


def kernel_weight(scene: dict) -> float:
    """The integral of the run's kernel: 2 for GASPHER's printed 1D normalisation
    (eq. 8 as printed), whose densities and pressures are twice the physical ones
    (the dynamics are the same, docs/method.md); 1 for every other kernel."""
    from psph.kernels import get_kernel

    k = scene.get("kernel", {})
    if k.get("type") != "gasper" or k.get("normalisation", "unit") == "unit":
        return 1.0
    dim = int(scene.get("scene", {}).get("dimension", 1))
    cutoff = float(k.get("cutoff", 4.0))
    return (get_kernel("gasper", dim, cutoff, k["normalisation"]).norm
            / get_kernel("gasper", dim, cutoff, "unit").norm)


def _field(snap: Snapshot, name: str, gamma: float) -> np.ndarray:
    """The physical value of a compared quantity (density and pressure over the
    kernel's weight, :func:`kernel_weight`)."""
    f = snap.fields
    if name == "velocity":
        return f["velocity"][:, 0]
    weight = kernel_weight(snap.scene)
    if name == "pressure" and "pressure" not in f:
        return (gamma - 1.0) * f["density"] * f["internal_energy"] / weight
    if name in ("density", "pressure") and weight != 1.0:
        return f[name] / weight
    return f[name]


def _wall_limits(snap: Snapshot) -> tuple[float, float]:
    """The innermost x the window may reach at each end (see default_window)."""
    scene = check_shock_tube(snap)
    s = scene["setup"]
    h = float(scene["kernel"]["h"])
    if s["kind"] == "shock_tube_3d":
        # walls are the first and last n_wall lattice layers
        n_fixed = int(s.get("n_wall", 0))
        dx_l = dx_r = (s["x_max"] - s["x_min"]) / s["n_x"]
        return (s["x_min"] + WALL_CLEARANCE_H * h + n_fixed * dx_l,
                s["x_max"] - WALL_CLEARANCE_H * h - n_fixed * dx_r)
    n_fixed = int(s.get("n_fixed", 0))
    x = snap.fields["position"][:, 0]
    m = snap.fields["mass"]
    # Wall spacing = particle volume m / rho of the undisturbed end states.
    dx_l = m[np.argmin(x)] / s["rho_left"]
    dx_r = m[np.argmax(x)] / s["rho_right"]
    return (s["x_min"] + WALL_CLEARANCE_H * h + n_fixed * dx_l,
            s["x_max"] - WALL_CLEARANCE_H * h - n_fixed * dx_r)


def default_window(snap: Snapshot, sol: RiemannSolution | None = None) -> tuple[float, float]:
    """The window (a, b) around the waves, where the L1 errors are taken.

    From the leftmost wave (rarefaction head) minus a margin to the rightmost
    wave (shock) plus a margin, margin = 5 % of the tube length, clipped to
    stay 10 h plus n_fixed wall spacings away from each end of the tube.

    Raises
    ------
    ValueError
        If nothing is left of the window after the clipping.
    """
    sol = exact_for_snapshot(snap) if sol is None else sol
    s = snap.scene["setup"]
    waves = sol.wave_positions(snap.time).values()
    margin = WINDOW_MARGIN * (s["x_max"] - s["x_min"])
    lo, hi = _wall_limits(snap)
    a, b = max(min(waves) - margin, lo), min(max(waves) + margin, hi)
    if not a < b:
        raise ValueError(
            f"empty comparison window: the waves span [{min(waves):.6g}, {max(waves):.6g}] "
            f"but the walls leave only [{lo:.6g}, {hi:.6g}]")
    return float(a), float(b)


def _check_window(window) -> tuple[float, float]:
    a, b = (float(v) for v in window)
    if not a < b:
        raise ValueError(f"window must satisfy a < b, got ({a!r}, {b!r})")
    return a, b


def l1_errors(snap: Snapshot, window=None, sol: RiemannSolution | None = None) -> dict:
    """Relative L1 errors against the exact solution inside a window.

    L1(q) = sum_i (m_i/rho_i) |q_i - q_exact(x_i)| / ((b - a) <|q_exact|>), the
    sum over the non-fixed particles with a <= x_i <= b.

    Parameters
    ----------
    snap : Snapshot
        A shock-tube snapshot (1D, or the 3D tube).
    window : (float, float), optional
        (a, b); default :func:`default_window`.
    sol : RiemannSolution, optional
        The exact solution; default :func:`exact_for_snapshot`.

    Returns
    -------
    dict
        'density', 'internal_energy', 'pressure', 'velocity' (floats; NaN
        where the exact |q| is zero across the window, e.g. the velocity at
        t = 0), 'window' (a, b) and 'n_particles' (the particles summed).
    """
    scene = check_shock_tube(snap)
    sol = exact_for_snapshot(snap) if sol is None else sol
    a, b = default_window(snap, sol) if window is None else _check_window(window)
    gamma = float(scene["eos"]["gamma"])
    x = snap.fields["position"][:, 0]
    sel = _moving_mask(snap, _walls(scene)) & (x >= a) & (x <= b)
    n = int(np.count_nonzero(sel))
    if n == 0:
        raise ValueError(f"no moving particle lies in the window [{a:.6g}, {b:.6g}]")
    volume = snap.fields["mass"][sel] / _field(snap, "density", gamma)[sel] / _cross_section(scene)
    exact_at = dict(zip(("density", "velocity", "pressure", "internal_energy"),
                        sol.sample(x[sel], snap.time)))
    exact_grid = dict(zip(("density", "velocity", "pressure", "internal_energy"),
                          sol.sample(np.linspace(a, b, _MEAN_GRID), snap.time)))
    out = {}
    for q in QUANTITIES:
        mean = float(np.mean(np.abs(exact_grid[q])))
        err = float(np.sum(volume * np.abs(_field(snap, q, gamma)[sel] - exact_at[q])))
        out[q] = err / ((b - a) * mean) if mean > 0.0 else float("nan")
    out["window"] = (a, b)
    out["n_particles"] = n
    return out


def measured_shock_position(snap: Snapshot, sol: RiemannSolution | None = None) -> float:
    """Where the density profile crosses the half jump of the shock, from the right.

    The threshold is (rho_R + rho*_R) / 2, between the exact pre-shock and
    post-shock densities; the result is the linear interpolation between the
    rightmost moving particle above it and its right neighbour.  Searching
    from the right picks the shock front also in the blast wave, whose
    post-shock shell is thin.

    Raises
    ------
    ValueError
        If the right wave is not a shock, or no particle is above the threshold.
    """
    scene = check_shock_tube(snap)
    sol = exact_for_snapshot(snap) if sol is None else sol
    if sol.right_wave != "shock":
        raise ValueError("the exact solution has no right shock (the right wave is a rarefaction)")
    threshold = 0.5 * (sol.rho_r + sol.rho_star_r)
    moving = _moving_mask(snap, _walls(scene))
    x = snap.fields["position"][moving, 0]
    rho = _field(snap, "density", 0.0)[moving]
    if scene["setup"]["kind"] == "shock_tube_3d":
        x, rho = _layer_profile(scene["setup"], x, rho)
    order = np.argsort(x, kind="stable")
    x, rho = x[order], rho[order]
    above = np.flatnonzero(rho > threshold)
    if above.size == 0:
        raise ValueError(f"no particle has a density above the half jump {threshold:.6g}")
    i = above[-1]
    if i + 1 == len(x):
        return float(x[i])
    frac = (rho[i] - threshold) / (rho[i] - rho[i + 1])
    return float(x[i] + frac * (x[i + 1] - x[i]))


def _layer_profile(setup: dict, x, rho):
    """Mean x and density of the particles in each lattice layer (bins of width dx)."""
    dx = (setup["x_max"] - setup["x_min"]) / setup["n_x"]
    layer = np.floor((x - setup["x_min"]) / dx).astype(np.int64)
    used, inverse, count = np.unique(layer, return_inverse=True, return_counts=True)
    return (np.bincount(inverse, weights=x) / count, np.bincount(inverse, weights=rho) / count)


def shock_summary(snap: Snapshot, sol: RiemannSolution | None = None) -> dict | None:
    """Exact and measured shock position and their difference in units of h.

    Returns
    -------
    dict or None
        {'exact', 'measured', 'offset_h'}; None if there is no right shock.
    """
    sol = exact_for_snapshot(snap) if sol is None else sol
    if sol.right_wave != "shock":
        return None
    exact = sol.shock_position(snap.time)
    try:
        measured = measured_shock_position(snap, sol)
    except ValueError:
        # no density crosses the half jump (e.g. a density far below the exact one)
        return {"exact": exact, "measured": float("nan"), "offset_h": float("nan")}
    h = float(snap.scene["kernel"]["h"])
    return {"exact": exact, "measured": measured, "offset_h": (measured - exact) / h}


# -- output ------------------------------------------------------------------

def _describe(snap: Snapshot) -> tuple[str, str]:
    scene = snap.scene
    name = scene.get("scene", {}).get("name") or os.path.basename(snap.path)
    kernel = scene.get("kernel", {}).get("type", "?")
    return str(name), str(kernel)


def compare_plot(snap: Snapshot, png_path, sol: RiemannSolution | None = None,
                 window=None, title: str | None = None, errors: dict | None = None) -> str:
    """Write a 2x2 PNG of the particles over the exact solution.

    Density, specific internal energy, pressure and velocity against x;
    particles as dots (wall particles grey), exact solution as lines, the
    window shaded, each panel's L1 error in its legend.

    Parameters
    ----------
    snap : Snapshot
    png_path : str or path
        Where the PNG goes.
    sol : RiemannSolution, optional
        Default :func:`exact_for_snapshot`.
    window : (float, float), optional
        Default :func:`default_window`.
    title : str, optional
        Default: scene name, kernel type and time.
    errors : dict, optional
        Output of :func:`l1_errors` for this window (computed if omitted).

    Returns
    -------
    str
        png_path.
    """
    # Figure + Agg canvas without pyplot: no global backend switch, no GUI.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    scene = check_shock_tube(snap)
    sol = exact_for_snapshot(snap) if sol is None else sol
    window = default_window(snap, sol) if window is None else _check_window(window)
    errors = l1_errors(snap, window, sol) if errors is None else errors
    gamma = float(scene["eos"]["gamma"])
    s = scene["setup"]
    x = snap.fields["position"][:, 0]
    moving = _moving_mask(snap, _walls(scene))
    lo, hi = min(s["x_min"], x.min()), max(s["x_max"], x.max())
    # Nodes just either side of each wave keep the exact jumps vertical.
    waves = np.array(list(sol.wave_positions(snap.time).values()))
    eps = 1e-9 * (hi - lo)
    grid = np.sort(np.concatenate([np.linspace(lo, hi, 4001), waves - eps, waves + eps]))
    grid = grid[(grid >= lo) & (grid <= hi)]
    exact = dict(zip(("density", "velocity", "pressure", "internal_energy"),
                     sol.sample(grid, snap.time)))
    if title is None:
        name, kernel = _describe(snap)
        title = f"{name}   kernel {kernel}   t = {snap.time:.6g}"

    fig = Figure(figsize=(11, 8), layout="constrained")
    FigureCanvasAgg(fig)
    for ax, q in zip(fig.subplots(2, 2).ravel(), QUANTITIES):
        vals = _field(snap, q, gamma)
        ax.axvspan(window[0], window[1], color="tab:blue", alpha=0.08, lw=0,
                   label="L1 window")
        ax.plot(grid, exact[q], "k-", lw=1.2, label="exact")
        ax.plot(x[moving], vals[moving], ".", ms=2.5, color="tab:red",
                label=f"particles, L1 = {errors[q]:.3e}")
        if not moving.all():
            ax.plot(x[~moving], vals[~moving], ".", ms=2.5, color="0.6", label="fixed")
        # The blast wave spans four decades in p and e: linear axes hide the
        # right state entirely.
        if q != "velocity" and exact[q].min() > 0 and exact[q].max() > 100 * exact[q].min():
            ax.set_yscale("log")
        ax.set_xlabel("x")
        ax.set_ylabel(_LABELS[q])
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(title)
    fig.savefig(png_path, dpi=110)
    return os.fspath(png_path)


def _adaptive_h(snap: Snapshot) -> str:
    """For adaptive h: the scene's h is the initial one; say so and give the snapshot's."""
    if snap.scene.get("kernel", {}).get("smoothing", "constant") != "adaptive":
        return ""
    h = snap.fields["smoothing_length"][_moving_mask(snap, _walls(snap.scene))]
    return (f" initially (adaptive; now {float(np.min(h)):.6g} to {float(np.max(h)):.6g}, "
            f"median {float(np.median(h)):.6g}; shock offsets below in the initial h)")


def format_report(snap: Snapshot, errors: dict, shock: dict | None) -> str:
    """The text ``psph compare`` prints.

    Parameters
    ----------
    snap : Snapshot
    errors : dict
        Output of :func:`l1_errors`.
    shock : dict or None
        Output of :func:`shock_summary` (None: no right shock).
    """
    scene = check_shock_tube(snap)
    name, kernel = _describe(snap)
    h = float(scene["kernel"]["h"])
    a, b = errors["window"]
    n_moving = int(np.count_nonzero(_moving_mask(snap, _walls(scene))))
    norm = ("window length" if scene["setup"]["kind"] == "shock_tube"
            else "window volume")
    lines = [
        f"snapshot   {snap.path}",
        f"scene      {name}  ({scene['setup']['kind']}, gamma = "
        f"{float(scene['eos']['gamma']):.6g})",
        f"kernel     {kernel}, h = {h:.6g}" + _adaptive_h(snap),
        f"time       t = {snap.time:.6g}  (step {snap.step})",
        f"particles  {snap.n_particles} ({n_moving} moving), {errors['n_particles']} in the window",
        f"window     [{a:.6g}, {b:.6g}]  (length {b - a:.6g})",
        f"L1 errors  sum (m/rho)|q - q_exact| / ({norm} * mean |q_exact|)",
    ]
    lines += [f"  {q:<16s} {errors[q]:.4e}" for q in QUANTITIES]
    if kernel_weight(scene) != 1.0:
        lines.append(f"note       densities and pressures compared at 1/{kernel_weight(scene):g} "
                     "of the stored ones (GASPHER's printed 1D normalisation stores "
                     f"{kernel_weight(scene):g} times the physical values)")
    if shock is None:
        lines.append("shock      none (the right wave is a rarefaction)")
    elif not math.isfinite(shock["measured"]):
        lines.append(f"shock      exact x = {shock['exact']:.6g}; no shock found in the "
                     "snapshot (no density jump to locate)")
    else:
        lines.append(f"shock      exact x = {shock['exact']:.6g}, measured x = "
                     f"{shock['measured']:.6g}, difference = {shock['offset_h']:+.3f} h")
    lo, hi = _wall_limits(snap)
    waves = exact_for_snapshot(snap).wave_positions(snap.time).values()
    if min(waves) < lo or max(waves) > hi:
        lines.append("warning    the waves have reached the walls' clearance zone: the exact "
                     "(infinite-tube) solution does not hold there; window clipped")
    return "\n".join(lines)


def compare_snapshot(path, png_path=None, window=None) -> tuple[str, dict]:
    """Read a shock-tube snapshot, compare it with the exact solution, plot it.

    Parameters
    ----------
    path : str or path
        The snapshot.
    png_path : str or path, optional
        The PNG; default next to the snapshot, ``<name>_compare.png``.
    window : (float, float), optional
        Default :func:`default_window`.

    Returns
    -------
    report : str
        What ``psph compare`` prints (:func:`format_report`).
    errors : dict
        :func:`l1_errors` plus 'shock' (:func:`shock_summary`) and 'png'.
    """
    snap = read_snapshot(path)
    sol = exact_for_snapshot(snap)
    window = default_window(snap, sol) if window is None else _check_window(window)
    errors = l1_errors(snap, window, sol)
    shock = shock_summary(snap, sol)
    if png_path is None:
        png_path = os.path.splitext(os.fspath(path))[0] + "_compare.png"
    compare_plot(snap, png_path, sol=sol, window=window, errors=errors)
    report = format_report(snap, errors, shock) + f"\nplot       {os.fspath(png_path)}"
    errors = dict(errors, shock=shock, png=os.fspath(png_path))
    return report, errors
