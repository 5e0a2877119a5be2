"""PNGs of a disc run like the paper's Figs. 2-5 (``psph plot RUN_DIR``).

From the last snapshot: the XY particle plot with the critical Roche
surface through L1, the r_xy-z plot of the disc particles folded onto one
meridional plane, j(r_xy) and T(r_xy) with their fitted slopes, and a face-on
surface-density map (each particle's mass spread by the column of a Gaussian
kernel of width h); from statistics.csv:
the injection, accretion and ejection rates and the bound count against time.
Definitions are those of :mod:`psph.analysis.disc`.
"""
from __future__ import annotations

import math
import os

import numpy as np

from psph.analysis.disc import (
    FIT_RANGE, MIN_BIN_COUNT, RocheGeometry, cylindrical_radius, disc_structure, inertial_angular_momentum,
    injection_rates, load_disc_run, scene_key, vectors3)
from psph.io.snapshot import SnapshotError
from psph.units import BinaryUnits

PLOTS = ("disc_xy.png", "disc_rz.png", "disc_profiles.png", "disc_rates.png",
         "disc_surface_density.png")


def _figure(size):
    # Figure + Agg canvas without pyplot: no global backend switch, no GUI.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _title(snap, scene, n_disc=None) -> str:
    inj = scene.get("injection", {})
    parts = [str(scene.get("scene", {}).get("name", "")), f"T = {snap.time:.4g}",
             f"N = {snap.n_particles}"]
    if n_disc is not None:
        parts.append(f"N_disc = {n_disc}")
    if "velocity" in inj:
        parts.append(f"v_inj = {float(inj['velocity']):.4g} km/s")
    if "h" in scene.get("kernel", {}):
        parts.append(f"h = {float(scene['kernel']['h']):.3g}")
    return "   ".join(p for p in parts if p)


def _roche_contour(ax, geometry: RocheGeometry, xlim, ylim):
    x = np.linspace(*xlim, 600)
    y = np.linspace(*ylim, 500)
    gx, gy = np.meshgrid(x, y)
    phi = geometry.potential(np.column_stack([gx.ravel(), gy.ravel(),
                                              np.zeros(gx.size)])).reshape(gx.shape)
    # solid: matplotlib dashes negative levels of a one-colour contour by default
    ax.contour(gx, gy, phi, levels=[geometry.l1_potential], colors="k", linewidths=0.8,
               linestyles="solid")
    ax.plot([], [], "k-", lw=0.8, label="critical Roche surface (Phi = Phi(L1))")


def plot_xy(snap, scene, structure, path) -> str:
    """XY particle plot: disc particles, the rest grey, the Roche lobes, L1, the boundaries."""
    geometry = RocheGeometry.from_scene(scene)
    pos = vectors3(snap["position"])
    disc = structure["mask"]
    xlim, ylim = (-0.7, 1.2), (-0.7, 0.7)
    fig = _figure((9.5, 7))
    ax = fig.subplots()
    for sel, color, label in ((~disc, "0.6", "other particles"),
                              (disc, "tab:blue", "disc particles")):
        ax.plot(pos[sel, 0], pos[sel, 1], ".", ms=1.5, color=color)
        ax.plot([], [], ".", ms=6, color=color, label=f"{label} ({np.count_nonzero(sel)})")
    _roche_contour(ax, geometry, xlim, ylim)
    a = np.linspace(0, 2 * np.pi, 400)
    for r, style, label in ((float(scene_key(scene, "boundaries", "outer_radius")), "--",
                             "outer radius"),
                            (float(scene_key(scene, "boundaries", "accretion_radius")), ":",
                             "accretion radius")):
        ax.plot(r * np.cos(a), r * np.sin(a), style, color="tab:red", lw=0.8, label=label)
    ax.plot([0.0, 1.0], [0.0, 0.0], "k*", ms=8, label="primary, secondary")
    ax.plot([geometry.l1_x], [0.0], "kx", ms=7, label=f"L1 (x = {geometry.l1_x:.4g})")
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal")
    ax.set_xlabel("x / d")
    ax.set_ylabel("y / d")
    ax.legend(loc="upper right", fontsize=7)
    ax.set_title(_title(snap, scene, structure["n_disc"]), fontsize=9)
    fig.savefig(path, dpi=110)
    return os.fspath(path)


def plot_rz(snap, scene, structure, path) -> str:
    """r_xy against z of the disc particles, with the latitudinal spread's two rays."""
    pos = vectors3(snap["position"])[structure["mask"]]
    r = cylindrical_radius(pos)
    sp = structure["spread"]
    fig = _figure((9, 5))
    ax = fig.subplots()
    ax.plot(r, pos[:, 2], ".", ms=1.5, color="tab:blue")
    ax.plot([], [], ".", ms=6, color="tab:blue", label=f"disc particles ({len(r)})")
    r_max = 1.05 * float(r.max()) if r.size else 0.5
    z_max = min(r_max, max(0.02 * r_max, 1.1 * float(np.abs(pos[:, 2]).max()) if r.size else 0))
    if math.isfinite(sp["half_deg"]):
        t = math.tan(math.radians(sp["half_deg"]))
        ax.plot([0, r_max], [0, r_max * t], "k--", lw=0.8,
                label=f"spread {sp['full_deg']:.1f} deg ({100 * sp['fraction']:.0f} % inside)")
        ax.plot([0, r_max], [0, -r_max * t], "k--", lw=0.8)
    else:
        ax.text(0.5, 0.5, "no disc particles", transform=ax.transAxes, ha="center")
    ax.set_xlim(0, r_max)
    ax.set_ylim(-z_max, z_max)
    # the panel fills its canvas: z is stretched by the ratio of the two ranges
    stretch = (r_max / 9.0) / (2.0 * z_max / 5.0)
    ax.set_xlabel("r_xy / d")
    ax.set_ylabel(f"z / d   (z axis stretched {stretch:.2g} x)" if stretch > 1.05 else "z / d")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(_title(snap, scene, structure["n_disc"]), fontsize=9)
    fig.savefig(path, dpi=110)
    return os.fspath(path)


def plot_profiles(snap, scene, structure, path) -> str:
    """j(r_xy) and T(r_xy), log-log: particles, bin means, the fits and the standard slopes."""
    from matplotlib.ticker import NullFormatter

    units = BinaryUnits.from_scene(scene)
    mask = structure["mask"]
    pos, vel = vectors3(snap["position"])[mask], vectors3(snap["velocity"])[mask]
    r = cylindrical_radius(pos)
    values = {"j": inertial_angular_momentum(pos, vel),
              "temperature": units.temperature_k(np.asarray(snap["internal_energy"])[mask])}
    labels = {"j": "j = (r x v_inertial)_z  [d v0]", "temperature": "T  [K]"}
    a, b = structure["fit_range"]
    lo = min([a] + [float(r.min())] if r.size else [a]) / 1.1
    hi = max([b] + [float(r.max())] if r.size else [b]) * 1.1
    ticks = [t for t in (0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0) if lo <= t <= hi]
    fig = _figure((11, 5))
    for ax, name in zip(fig.subplots(1, 2), ("j", "temperature")):
        prof = structure["profiles"][name]
        q = values[name]
        pos_q = q > 0
        ax.loglog(r[pos_q], q[pos_q], ".", ms=1, color="0.7")
        ax.plot([], [], ".", ms=5, color="0.7", label="disc particles")
        ax.loglog(prof["r"], prof["mean"], "o", ms=4, color="tab:blue", label="bin means")
        fit = prof["fit"]
        if math.isfinite(fit["slope"]):
            rr = np.geomspace(a, b, 20)
            ax.loglog(rr, 10 ** fit["intercept"] * rr ** fit["slope"], "-", color="tab:red",
                      label=f"fit over {a:g}..{b:g}: slope {fit['slope']:+.3f}")
            # the standard slope through the fit's value at the window's middle
            mid = math.sqrt(a * b)
            q_mid = 10 ** fit["intercept"] * mid ** fit["slope"]
            s0 = prof["standard_slope"]
            ax.loglog(rr, q_mid * (rr / mid) ** s0, "k--", lw=1,
                      label=f"standard disc: slope {s0:+.2f}")
        else:
            ax.text(0.5, 0.5, f"too few particles: {fit['n_bins']} bin(s) with "
                    f"{MIN_BIN_COUNT} or more\nin {a:g} <= r_xy <= {b:g} (a slope needs 2)",
                    transform=ax.transAxes, ha="center", va="center", fontsize=9)
            mid = math.sqrt(a * b)
            s0 = prof["standard_slope"]
            if q[pos_q].size:
                q_mid = float(np.median(q[pos_q]))
                rr = np.geomspace(a, b, 20)
                ax.loglog(rr, q_mid * (rr / mid) ** s0, "k--", lw=1,
                          label=f"standard disc: slope {s0:+.2f}")
        ax.axvspan(a, b, color="tab:red", alpha=0.06, lw=0)
        # plain numbers at 1-2-5 radii: the default minor labels overlap
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
        ax.set_xlim(lo, hi)
        ax.set_xlabel("r_xy / d")
        ax.set_ylabel(labels[name])
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(_title(snap, scene, structure["n_disc"]), fontsize=9)
    fig.savefig(path, dpi=110)
    return os.fspath(path)


def plot_rates(stats, scene, path, window=None) -> str:
    """Injection, accretion, ejection rates (particles per code time, g/s) and bound count.

    The rates are count differences over about 1/60 of the run's time span,
    so the curve is not dominated by single-line noise.
    """
    rates = injection_rates(stats, scene, window)
    t = np.asarray(stats["time"], dtype=float)
    # lines nearest 61 evenly spaced times: statistics lines are evenly spaced in
    # steps, not in time, and the run's last line may follow the one before closely
    grid = np.linspace(t[0], t[-1], 61)
    idx = np.unique(np.minimum(np.searchsorted(t, grid), len(t) - 1))
    fig = _figure((10, 7))
    top, bottom = fig.subplots(2, 1, sharex=True)
    if len(idx) >= 2:
        dt = np.diff(t[idx])
        tm = 0.5 * (t[idx][1:] + t[idx][:-1])
        for col, label, color in (("injected_count", "injection", "tab:blue"),
                                  ("accreted_count", "accretion", "tab:orange"),
                                  ("ejected_count", "ejection", "tab:green")):
            c = np.asarray(stats[col], dtype=float)[idx]
            with np.errstate(divide="ignore", invalid="ignore"):
                top.plot(tm, np.diff(c) / dt, "-", color=color,
                         label=f"{label} ({rates[label + '_rate']:.4g} over the window)")
    f = rates["g_s_per_particle_rate"]
    sec = top.secondary_yaxis("right", functions=(lambda x: x * f, lambda y: y / f))
    sec.set_ylabel("g/s")
    top.set_ylabel("particles per code time")
    top.legend(loc="best", fontsize=8)
    bottom.plot(t, stats["bound"], "-", color="k", label="bound (E_J < Phi(L1))")
    if "n" in stats:
        bottom.plot(t, stats["n"], "-", color="0.6", label="all particles")
    bottom.set_ylabel("particles")
    bottom.set_xlabel("t  [code time; orbital period 2 pi]")
    bottom.legend(loc="best", fontsize=8)
    t0, t1 = rates["window"]
    for ax in (top, bottom):
        ax.axvspan(t0, t1, color="tab:red", alpha=0.06, lw=0)
    fig.suptitle(f"{scene.get('scene', {}).get('name', '')}   rate window "
                 f"t = {t0:.4g}..{t1:.4g} shaded", fontsize=9)
    fig.savefig(path, dpi=110)
    return os.fspath(path)


def surface_density_map(position, mass, h, half_width: float, resolution: int = 256):
    """Face-on Sigma in code units (rho0 d) on [-w, w]^2: each particle's mass spread by
    the column of a Gaussian kernel of width h, exp(-R^2 / h^2) / (pi h^2) (GASPHER's
    kernel integrated along z), so the map is a continuous field wherever the
    particles are closer than about h.

    Computed as the mass per pixel convolved with that Gaussian (standard deviation
    h / sqrt(2)); mass beyond the map is dropped.  Returns an array indexed [x, y].
    """
    from scipy.ndimage import gaussian_filter

    pos = vectors3(position)
    edges = np.linspace(-half_width, half_width, resolution + 1)
    pixel = edges[1] - edges[0]
    grid, _, _ = np.histogram2d(pos[:, 0], pos[:, 1], bins=(edges, edges),
                                weights=np.asarray(mass, dtype=float))
    sigma_px = float(h) / math.sqrt(2.0) / pixel
    return gaussian_filter(grid, sigma_px, mode="constant", truncate=4.0) / pixel ** 2


def plot_surface_density(snap, scene, structure, path, resolution: int = 256) -> str:
    """Face-on surface density (g/cm^2, log colour, white where there is no gas), with
    the critical Roche surface, the primary, the secondary and L1 marked."""
    from matplotlib import colormaps
    from matplotlib.colors import LogNorm

    units = BinaryUnits.from_scene(scene)
    w = float(scene_key(scene, "boundaries", "outer_radius"))
    h = float(scene_key(scene, "kernel", "h"))
    sigma = surface_density_map(snap["position"], snap["mass"], h, w, resolution) \
        * units.density_cgs * units.length
    fig = _figure((7.5, 6.5))
    ax = fig.subplots()
    positive = sigma[sigma > 0]
    vmax = float(positive.max()) if positive.size else 1.0
    norm = LogNorm(vmin=vmax * 1e-3, vmax=vmax)
    cmap = colormaps["magma_r"].with_extremes(under="white", bad="white")
    im = ax.imshow(np.where(sigma > 0, sigma, np.nan).T, origin="lower",
                   extent=(-w, w, -w, w), norm=norm, cmap=cmap)
    fig.colorbar(im, ax=ax, label="Sigma  [g/cm^2]", extend="min")
    geometry = RocheGeometry.from_scene(scene)
    _roche_contour(ax, geometry, (-w, w), (-w, w))
    ax.plot([0.0], [0.0], "*", color="tab:blue", ms=10, mec="k", label="primary")
    ax.plot([geometry.l1_x], [0.0], "x", color="tab:green", ms=8, mew=2,
            label=f"L1 (x = {geometry.l1_x:.3g})")
    ax.set_xlim(-w, w)
    ax.set_ylim(-w, w)
    ax.set_aspect("equal")
    ax.set_xlabel("x / d")
    ax.set_ylabel("y / d")
    ax.legend(loc="lower left", fontsize=7)
    ax.set_title(f"surface density (Gaussian column of width h = {h:g})\n"
                 + _title(snap, scene), fontsize=9)
    fig.savefig(path, dpi=110)
    return os.fspath(path)


def plot_disc_run(run_dir, out_dir=None, window=None, fit_range=FIT_RANGE) -> list[str]:
    """Write the five PNGs of a disc run's last snapshot and statistics.

    Parameters
    ----------
    run_dir : str or path
    out_dir : str or path, optional
        Default RUN_DIR/plots/ (created).
    window : float, optional
        Rate window in code time (the shaded band), as :func:`psph.analysis.disc.disc_report`.
    fit_range : (float, float), default FIT_RANGE

    Returns
    -------
    list of str
        The PNG paths, in the order of ``PLOTS``.
    """
    snap, scene, stats = load_disc_run(run_dir)
    injection_rates(stats, scene, window)  # refuses a bad statistics file before any PNG
    out_dir = os.fspath(out_dir) if out_dir else os.path.join(os.fspath(run_dir), "plots")
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as exc:
        raise SnapshotError(f"cannot create the plot directory {out_dir!r} ({exc.strerror})") \
            from None
    structure = disc_structure(snap.fields, scene, fit_range)
    p = [os.path.join(out_dir, name) for name in PLOTS]
    return [plot_xy(snap, scene, structure, p[0]), plot_rz(snap, scene, structure, p[1]),
            plot_profiles(snap, scene, structure, p[2]), plot_rates(stats, scene, p[3], window),
            plot_surface_density(snap, scene, structure, p[4])]


def plot_run(run_dir, window=None) -> list[str]:
    """``psph plot RUN_DIR``: the disc PNGs, or a shock tube's comparison plot.

    A disc run (scene ``[gravity] kind = "binary"``) gets :func:`plot_disc_run`;
    any other run the ``psph compare`` plot of its last snapshot, written to
    RUN_DIR/plots/<snapshot>_compare.png (a run that is not a shock tube is
    refused, as by ``psph compare``).
    """
    from psph.analysis.disc import is_disc_scene, run_scene_dict, run_snapshots
    from psph.analysis.shocktube import compare_snapshot
    from psph.io.snapshot import read_snapshot

    last = run_snapshots(run_dir)[-1]
    if is_disc_scene(run_scene_dict(run_dir, read_snapshot(last))):
        return plot_disc_run(run_dir, window=window)
    out_dir = os.path.join(os.fspath(run_dir), "plots")
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as exc:
        raise SnapshotError(f"cannot create the plot directory {out_dir!r} ({exc.strerror})") \
            from None
    png = os.path.join(out_dir, os.path.splitext(os.path.basename(last))[0] + "_compare.png")
    try:
        _, errors = compare_snapshot(last, png)
    except ValueError as exc:  # neither a disc nor a shock tube
        raise SnapshotError(f"cannot plot {os.fspath(run_dir)!r}: {exc}") from None
    return [errors["png"]]
