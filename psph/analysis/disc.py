"""Diagnostics of an accretion disc in a close binary (paper section 6, Figs. 2-5).

Everything is in code units (G (M1 + M2) = 1, separation d = 1, frame
corotating with Omega = 1 about z, primary at the origin, secondary at
(1, 0, 0)); :class:`psph.units.BinaryUnits` converts to cgs.

Definitions (docs/analysis.md, "Disc runs"):

- effective potential  Phi = -M1/|r| - M2/|r - r2| - ((x - x_cm)^2 + y^2)/2,
  x_cm = M2; L1 the root of dPhi/dx on the x axis between the stars.
- Jacobi energy  E_J = v^2/2 + Phi with v the corotating-frame velocity; a
  particle is *bound* when E_J < Phi(L1) (the statistics column ``bound``).
- *disc particle*: bound, |r| < outer_radius and x < x_L1, so it lies inside
  the primary's Roche lobe (Phi(r) <= E_J < Phi(L1)) and cannot cross L1.
- specific angular momentum  j = (r x v_in)_z, v_in = v + Omega x r: the
  inertial-frame value about the primary that the paper plots
  (j = x v_y - y v_x + x^2 + y^2); a circular Keplerian orbit has
  j = sqrt(M1 r_xy).
- latitude  theta = atan(|z| / r_xy) seen from the primary; the *latitudinal
  spread* is 2 theta_90, the full opening angle of the fan, symmetric about
  the orbital plane, that holds 90 % of the disc particles.
- profiles of j and T against the cylindrical radius r_xy, in logarithmic
  bins; slopes d log q / d log r_xy fitted by least squares to the bin means
  inside ``FIT_RANGE``.
"""
from __future__ import annotations

import glob
import math
import os
import re
import tomllib
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from psph.io.snapshot import SnapshotError, read_snapshot
from psph.io.statistics import read_statistics
from psph.units import BinaryUnits

#: r_xy window of the slope fits.  A circular Keplerian orbit is Jacobi-bound
#: only inside r_xy ~ 0.24 (M1 = M2); beyond, the disc-particle cut keeps
#: only the slower gas and biases j low, so the window stops at 0.2.  The
#: inner end keeps clear of the accretion sphere (0.02) and its edge effects.
FIT_RANGE = (0.05, 0.2)
#: fraction of the disc particles inside the latitudinal spread
SPREAD_FRACTION = 0.9
#: default trailing window of the rates: this fraction of the statistics' time span
WINDOW_FRACTION = 0.25
#: logarithmic radial bins per decade of r_xy, and the fewest particles a bin needs
BINS_PER_DECADE = 12
MIN_BIN_COUNT = 10
#: reference slopes of the standard (Shakura-Sunyaev) disc: j ~ r^1/2, T ~ r^-3/4
STANDARD_SLOPES = {"j": 0.5, "temperature": -0.75}
#: cumulative counters a disc run adds to statistics.csv
DISC_COLUMNS = ("injected_count", "accreted_count", "ejected_count", "merged_count", "bound")


def scene_key(scene: dict, section: str, key: str):
    """scene[section][key], or a SnapshotError naming the missing key."""
    try:
        return scene[section][key]
    except (KeyError, TypeError):
        raise SnapshotError(f"the scene has no [{section}] {key}: not a disc scene "
                            "(a disc run's scene sets it)") from None


def is_disc_scene(scene: dict) -> bool:
    """True for a scene with ``[gravity] kind = "binary"``."""
    return isinstance(scene.get("gravity"), dict) and scene["gravity"].get("kind") == "binary"


@dataclass(frozen=True)
class RocheGeometry:
    """The binary's effective potential and L1 in code units.

    Parameters
    ----------
    primary_mass : float
        M1 / (M1 + M2).
    """

    primary_mass: float

    @classmethod
    def from_scene(cls, scene: dict) -> "RocheGeometry":
        m1 = float(scene_key(scene, "gravity", "m1"))
        m2 = float(scene_key(scene, "gravity", "m2"))
        return cls(m1 / (m1 + m2))

    @property
    def secondary_mass(self) -> float:
        return 1.0 - self.primary_mass

    def potential(self, position: np.ndarray) -> np.ndarray:
        """Phi = -M1/|r| - M2/|r - r2| - ((x - x_cm)^2 + y^2)/2, x_cm = M2, r2 = (1, 0, 0)."""
        p = np.atleast_2d(position)
        x, y, z = p[:, 0], p[:, 1], p[:, 2]
        m1, m2 = self.primary_mass, self.secondary_mass
        with np.errstate(divide="ignore"):
            return (-m1 / np.sqrt(x * x + y * y + z * z)
                    - m2 / np.sqrt((x - 1.0) ** 2 + y * y + z * z)
                    - 0.5 * ((x - m2) ** 2 + y * y))

    @cached_property
    def l1_x(self) -> float:
        """x of L1: dPhi/dx = M1/x^2 - M2/(1 - x)^2 - (x - x_cm) = 0 on 0 < x < 1."""
        from scipy.optimize import brentq

        m1, m2 = self.primary_mass, self.secondary_mass
        return float(brentq(lambda x: m1 / x ** 2 - m2 / (1.0 - x) ** 2 - (x - m2),
                            1e-9, 1.0 - 1e-9, xtol=1e-15, rtol=1e-15))

    @cached_property
    def l1_potential(self) -> float:
        return float(self.potential(np.array([[self.l1_x, 0.0, 0.0]]))[0])

    def jacobi_energy(self, position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """E_J = v^2/2 + Phi (v in the corotating frame)."""
        return 0.5 * np.einsum("ij,ij->i", velocity, velocity) + self.potential(position)


def vectors3(a: np.ndarray) -> np.ndarray:
    """(n, 3) float copy of (n,), (n, 1), (n, 2) or (n, 3) vectors (missing components 0)."""
    a = np.asarray(a, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    if a.shape[1] == 3:
        return a
    out = np.zeros((a.shape[0], 3))
    out[:, : a.shape[1]] = a
    return out


def bound_mask(position, velocity, geometry: RocheGeometry) -> np.ndarray:
    """E_J < Phi(L1): the particles the statistics column ``bound`` counts."""
    return geometry.jacobi_energy(vectors3(position), vectors3(velocity)) < geometry.l1_potential


def disc_mask(position, velocity, scene: dict) -> np.ndarray:
    """Disc particles: bound, |r| < outer_radius and x < x_L1 (module docstring)."""
    geometry = RocheGeometry.from_scene(scene)
    pos = vectors3(position)
    r_out = float(scene_key(scene, "boundaries", "outer_radius"))
    return (bound_mask(pos, velocity, geometry) & (np.linalg.norm(pos, axis=1) < r_out)
            & (pos[:, 0] < geometry.l1_x))


def inertial_angular_momentum(position, velocity) -> np.ndarray:
    """j = (r x v_in)_z, v_in = v + Omega x r, Omega = z: x v_y - y v_x + x^2 + y^2."""
    p, v = vectors3(position), vectors3(velocity)
    x, y = p[:, 0], p[:, 1]
    return x * v[:, 1] - y * v[:, 0] + x * x + y * y


def cylindrical_radius(position) -> np.ndarray:
    p = vectors3(position)
    return np.hypot(p[:, 0], p[:, 1])


def latitude(position) -> np.ndarray:
    """theta = atan(|z| / r_xy) in radians, seen from the primary."""
    p = vectors3(position)
    return np.arctan2(np.abs(p[:, 2]), np.hypot(p[:, 0], p[:, 1]))


def latitudinal_spread(position, fraction: float = SPREAD_FRACTION) -> dict:
    """The fan about the orbital plane that holds ``fraction`` of the particles.

    Returns
    -------
    dict
        ``half_deg``: theta_f, the ``fraction`` quantile of atan(|z| / r_xy);
        ``full_deg``: 2 theta_f, the spread the report quotes (the paper's
        r-z plots show the fan on both sides of the plane); NaN without particles.
    """
    theta = latitude(position)
    if theta.size == 0:
        return {"half_deg": float("nan"), "full_deg": float("nan"), "fraction": fraction}
    half = math.degrees(float(np.quantile(theta, fraction)))
    return {"half_deg": half, "full_deg": 2.0 * half, "fraction": fraction}


def radial_bins(r_min: float, r_max: float, per_decade: int = BINS_PER_DECADE) -> np.ndarray:
    """Logarithmic bin edges from r_min to r_max, ``per_decade`` bins a decade (at least 1)."""
    n = max(1, int(math.ceil(per_decade * math.log10(r_max / r_min))))
    return np.geomspace(r_min, r_max, n + 1)


def radial_profile(r, q, edges, min_count: int = MIN_BIN_COUNT) -> dict:
    """Bin means of q against r.

    A bin's radius is the geometric mean of its particles' r, its value the
    arithmetic mean of their q; bins with fewer than ``min_count`` particles
    are dropped.

    Returns
    -------
    dict of arrays ``r``, ``mean``, ``count``.
    """
    r, q = np.asarray(r, dtype=float), np.asarray(q, dtype=float)
    idx = np.digitize(r, edges) - 1
    inside = (idx >= 0) & (idx < len(edges) - 1)
    n_bins = len(edges) - 1
    count = np.bincount(idx[inside], minlength=n_bins)
    logr = np.bincount(idx[inside], weights=np.log(r[inside]), minlength=n_bins)
    qsum = np.bincount(idx[inside], weights=q[inside], minlength=n_bins)
    keep = count >= max(1, min_count)
    return {"r": np.exp(logr[keep] / count[keep]), "mean": qsum[keep] / count[keep],
            "count": count[keep]}


def fit_slope(r_bins, q_bins, fit_range=FIT_RANGE) -> dict:
    """Least-squares fit log10 q = a + s log10 r over the bins with r in ``fit_range``.

    Returns
    -------
    dict
        ``slope`` s, ``intercept`` a, ``n_bins`` used; slope NaN with fewer than
        two usable bins (q <= 0 is unusable).
    """
    r, q = np.asarray(r_bins, dtype=float), np.asarray(q_bins, dtype=float)
    use = (r >= fit_range[0]) & (r <= fit_range[1]) & (q > 0)
    n = int(np.count_nonzero(use))
    if n < 2:
        return {"slope": float("nan"), "intercept": float("nan"), "n_bins": n,
                "range": tuple(fit_range)}
    s, a = np.polyfit(np.log10(r[use]), np.log10(q[use]), 1)
    return {"slope": float(s), "intercept": float(a), "n_bins": n, "range": tuple(fit_range)}


def circularity(position, velocity, fit_range=FIT_RANGE) -> dict:
    """Median |v_r| / v_phi about the primary of the particles with r_xy in ``fit_range``
    (inertial-frame v_phi = j / r_xy; v_r is the same in both frames): 0 for circular
    orbits, about 1 or more for gas falling through.  NaN without particles there."""
    p, v = vectors3(position), vectors3(velocity)
    r = cylindrical_radius(p)
    use = (r >= fit_range[0]) & (r <= fit_range[1])
    if not use.any():
        return {"median": float("nan"), "n": 0}
    rr = r[use]
    v_r = (p[use, 0] * v[use, 0] + p[use, 1] * v[use, 1]) / rr
    v_phi = inertial_angular_momentum(p[use], v[use]) / rr
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.abs(v_r) / np.abs(v_phi)
    return {"median": float(np.median(ratio)), "n": int(use.sum())}


def energy_budget(stats: dict) -> dict:
    """The open system's energy per channel at the last statistics line.

    For each channel (injected, accreted, ejected: cumulative; present: the gas
    now) its mass, energy E = sum m (v^2/2 + u + Phi) and mean specific energy
    E / mass; the radiated energy (what the disc thermodynamics removed, no
    mass); E0, the closure E - E0 - (E_in - E_acc - E_ej - E_rad) and the
    monitor's energy error, that closure over |E0| + |E_in|.
    """
    last = {k: float(v[-1]) for k, v in stats.items() if len(v)}
    e0 = float(stats["total"][0]) if "total" in stats and len(stats["total"]) else 0.0

    def channel(mass, energy):
        return {"mass": mass, "energy": energy,
                "specific": energy / mass if mass > 0 else float("nan")}

    out = {name: channel(last.get(f"{name}_mass", 0.0), last.get(f"{name}_energy", 0.0))
           for name in ("injected", "accreted", "ejected")}
    out["present"] = channel(last.get("mass", 0.0), last.get("total", 0.0))
    out["radiated"] = {"energy": last.get("radiated_energy", 0.0)}
    e_out = sum(out[k]["energy"] for k in ("accreted", "ejected", "radiated"))
    closure = out["present"]["energy"] - e0 - (out["injected"]["energy"] - e_out)
    scale = abs(e0) + abs(out["injected"]["energy"])
    out["initial"] = e0
    out["closure"] = closure
    out["closure_relative"] = closure / scale if scale else 0.0
    out["energy_error"] = last.get("energy_error", float("nan"))
    return out


def disc_structure(fields: dict, scene: dict, fit_range=FIT_RANGE,
                   fraction: float = SPREAD_FRACTION) -> dict:
    """The snapshot part of the disc report.

    Parameters
    ----------
    fields : dict
        ``position``, ``velocity`` (corotating frame) and ``internal_energy``
        arrays, code units (a Snapshot's ``fields``).
    scene : dict
        The run's scene (``[gravity]``, ``[boundaries]``, ``[eos]``, ``[injection]``).
    fit_range : (float, float), default FIT_RANGE
        r_xy window of the slope fits.
    fraction : float, default SPREAD_FRACTION
        Fraction of the disc particles inside the latitudinal spread.

    Returns
    -------
    dict
        Counts (``n_particles``, ``n_disc``, ``n_bound``), ``spread``, the binned
        ``profiles`` ('j' and 'temperature' in K, each with its ``fit``), the
        Roche geometry (``l1_x``, ``l1_potential``) and the disc ``mask``.
    """
    geometry = RocheGeometry.from_scene(scene)
    units = BinaryUnits.from_scene(scene)
    pos, vel = vectors3(fields["position"]), vectors3(fields["velocity"])
    disc = disc_mask(pos, vel, scene)
    r_xy = cylindrical_radius(pos[disc])
    quantities = {"j": inertial_angular_momentum(pos[disc], vel[disc]),
                  "temperature": units.temperature_k(np.asarray(fields["internal_energy"])[disc])}
    r_in = float(scene_key(scene, "boundaries", "accretion_radius"))
    r_out = min(float(scene_key(scene, "boundaries", "outer_radius")), geometry.l1_x)
    edges = radial_bins(r_in, r_out)
    profiles = {}
    for name, q in quantities.items():
        prof = radial_profile(r_xy, q, edges)
        prof["fit"] = fit_slope(prof["r"], prof["mean"], fit_range)
        prof["standard_slope"] = STANDARD_SLOPES[name]
        profiles[name] = prof
    return {
        "n_particles": int(len(pos)),
        "n_disc": int(np.count_nonzero(disc)),
        "n_bound": int(np.count_nonzero(bound_mask(pos, vel, geometry))),
        "spread": latitudinal_spread(pos[disc], fraction),
        "circularity": circularity(pos[disc], vel[disc], fit_range),
        "profiles": profiles,
        "fit_range": tuple(fit_range),
        "l1_x": geometry.l1_x,
        "l1_potential": geometry.l1_potential,
        "mask": disc,
    }


def _window_rows(time: np.ndarray, window: float | None) -> np.ndarray:
    """Indices of the rows in the trailing window [t_last - window, t_last]."""
    t_last = time[-1]
    if window is None:
        window = WINDOW_FRACTION * (t_last - time[0])
    rows = np.flatnonzero(time >= t_last - window * (1 + 1e-12))
    if len(rows) < 2 and len(time) >= 2:  # a window shorter than one line: the last interval
        rows = np.arange(len(time) - 2, len(time))
    return rows


def injection_rates(stats: dict, scene: dict, window: float | None = None) -> dict:
    """Rates, fractions, bound count and EEPR over the trailing window of statistics.csv.

    Rate of X = (count_X(t1) - count_X(t0)) / (t1 - t0), with t0 the first and
    t1 the last statistics line in the window (particles per code time).  In
    g/s: rate * m * mass_rate, m the injected particle mass
    (injected_mass / injected_count; h^3 before any injection) and mass_rate
    = rho0 d^2 v0, so m * mass_rate is the paper's rho0 h^3 d^2 v0.

    Parameters
    ----------
    stats : dict
        :func:`psph.io.statistics.read_statistics` output with the disc columns.
    scene : dict
    window : float, optional
        Length of the window in code time; default WINDOW_FRACTION of the
        statistics' time span.

    Returns
    -------
    dict
    """
    missing = [c for c in ("time", "energy_error_rate") + DISC_COLUMNS if c not in stats]
    if missing:
        raise SnapshotError(f"statistics.csv lacks the column(s) {', '.join(missing)}: "
                            "not written by a psph disc run")
    time = np.asarray(stats["time"], dtype=float)
    if len(time) == 0:
        raise SnapshotError("statistics.csv has no lines: the run wrote no statistics")
    if window is not None and not (window > 0 and math.isfinite(window)):
        raise SnapshotError(f"the rate window must be a positive time, got {window}")
    rows = _window_rows(time, window)
    t0, t1 = float(time[rows[0]]), float(time[rows[-1]])
    span = t1 - t0
    count = {c: np.asarray(stats[c], dtype=float) for c in DISC_COLUMNS}
    delta = {c: float(count[c][rows[-1]] - count[c][rows[0]]) for c in DISC_COLUMNS}
    units = BinaryUnits.from_scene(scene)
    n_inj = count["injected_count"][-1]
    if n_inj > 0 and "injected_mass" in stats:
        particle_mass = float(stats["injected_mass"][-1]) / float(n_inj)
    else:  # m = rho_L1 (h d)^3 in units of rho0 d^3
        particle_mass = float(scene_key(scene, "kernel", "h")) ** 3
    per_particle = particle_mass * units.mass_rate
    out = {"window": (t0, t1), "lines": int(len(rows)), "particle_mass": particle_mass,
           "g_s_per_particle_rate": per_particle}
    for name, col in (("injection", "injected_count"), ("accretion", "accreted_count"),
                      ("ejection", "ejected_count"), ("merging", "merged_count")):
        rate = delta[col] / span if span > 0 else float("nan")
        out[f"{name}_rate"] = rate
        out[f"{name}_rate_g_s"] = rate * per_particle
    inj = delta["injected_count"]
    out["accreted_fraction"] = delta["accreted_count"] / inj if inj > 0 else float("nan")
    out["ejected_fraction"] = delta["ejected_count"] / inj if inj > 0 else float("nan")
    out["bound"] = int(count["bound"][-1])
    out["bound_time"] = float(time[-1])
    eepr = np.asarray(stats["energy_error_rate"], dtype=float)[rows]
    out["eepr_median"] = float(np.median(eepr))
    out["eepr_abs_median"] = float(np.median(np.abs(eepr)))
    return out


# -- run directories ----------------------------------------------------------

_SNAPSHOT = re.compile(r"snapshot_(\d+)\.h5$")


def run_snapshots(run_dir) -> list[str]:
    """The run's ``snapshot_NNNN.h5`` files in output order.

    Raises
    ------
    SnapshotError
        If run_dir is not a directory or holds no snapshot.
    """
    run_dir = os.fspath(run_dir)
    if not os.path.isdir(run_dir):
        raise SnapshotError(f"{run_dir!r} is not a directory: give a run directory "
                            "(the --out of psph run)")
    paths = [p for p in glob.glob(os.path.join(glob.escape(run_dir), "snapshot_*.h5"))
             if _SNAPSHOT.search(os.path.basename(p))]
    if not paths:
        raise SnapshotError(f"{run_dir!r} has no snapshot_NNNN.h5: not a psph run directory "
                            "(give the --out directory of psph run)")
    return sorted(paths, key=lambda p: int(_SNAPSHOT.search(os.path.basename(p)).group(1)))


def run_scene_dict(run_dir, snap=None) -> dict:
    """The run's resolved scene: from the snapshot, else RUN_DIR/scene.toml."""
    if snap is not None and snap.scene_text:
        return snap.scene
    path = os.path.join(os.fspath(run_dir), "scene.toml")
    if not os.path.exists(path):
        raise SnapshotError(f"neither the snapshot nor {path!r} holds the run's scene: "
                            "not a psph run directory")
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as exc:
        raise SnapshotError(f"{path!r} is not valid TOML ({exc})") from None


def load_disc_run(run_dir):
    """(last Snapshot, scene dict, statistics dict) of a disc run directory."""
    snap = read_snapshot(run_snapshots(run_dir)[-1])
    scene = run_scene_dict(run_dir, snap)
    if not is_disc_scene(scene):
        raise SnapshotError(f"{os.fspath(run_dir)!r} is not a disc run (its scene has no "
                            '[gravity] kind = "binary"); '
                            "for a shock-tube snapshot use psph compare SNAPSHOT")
    stats_path = os.path.join(os.fspath(run_dir), "statistics.csv")
    if not os.path.exists(stats_path):
        raise SnapshotError(f"{stats_path!r} does not exist: the run wrote no statistics")
    try:
        stats = read_statistics(stats_path)
    except ValueError as exc:
        raise SnapshotError(f"{stats_path!r} is not a psph statistics file ({exc})") from None
    return snap, scene, stats


def disc_report(run_dir, window: float | None = None, fit_range=FIT_RANGE) -> dict:
    """Everything ``psph report`` prints for a disc run, from its last snapshot and statistics.

    Parameters
    ----------
    run_dir : str or path
    window : float, optional
        Rate window in code time (default WINDOW_FRACTION of the run).
    fit_range : (float, float), default FIT_RANGE

    Returns
    -------
    dict
        JSON-ready: snapshot numbers (:func:`disc_structure`, profiles as
        lists, no mask), ``rates`` (:func:`injection_rates`) and the run's
        identification and units.
    """
    snap, scene, stats = load_disc_run(run_dir)
    structure = disc_structure(snap.fields, scene, fit_range)
    structure.pop("mask")
    units = BinaryUnits.from_scene(scene)
    for prof in structure["profiles"].values():
        for k in ("r", "mean", "count"):
            prof[k] = prof[k].tolist()
    return {
        "run_dir": os.fspath(run_dir),
        "snapshot": snap.path,
        "scene_name": scene.get("scene", {}).get("name", ""),
        "time": snap.time,
        "orbits": snap.time / (2.0 * math.pi),
        "time_s": snap.time * units.time,
        "step": snap.step,
        "m1_msun": units.m1_msun,
        "m2_msun": units.m2_msun,
        "separation_cm": units.separation_cm,
        "h": float(scene.get("kernel", {}).get("h", float("nan"))),
        **structure,
        "rates": injection_rates(stats, scene, window),
        "energy": energy_budget(stats),
    }


def format_disc_report(rep: dict) -> str:
    """The text ``psph report`` prints for a disc run."""
    sp, rt = rep["spread"], rep["rates"]
    a, b = rep["fit_range"]
    lines = [
        f"run        {rep['run_dir']}  (scene {rep['scene_name'] or '?'})",
        f"snapshot   {os.path.basename(rep['snapshot'])}: t = {rep['time']:.6g} "
        f"({rep['orbits']:.4g} orbits, {rep['time_s']:.4g} s), step {rep['step']}",
        f"binary     M1 = {rep['m1_msun']:.4g} Msun, M2 = {rep['m2_msun']:.4g} Msun, "
        f"d = {rep['separation_cm']:.4g} cm; x_L1 = {rep['l1_x']:.6g}, "
        f"Phi(L1) = {rep['l1_potential']:.6g}",
        f"particles  {rep['n_particles']} in all, {rep['n_disc']} in the disc "
        f"(E_J < Phi(L1), |r| < outer radius, x < x_L1), {rep['n_bound']} bound",
        f"spread     {sp['full_deg']:.2f} deg full opening: {100 * sp['fraction']:.0f} % of the "
        f"disc particles within +-{sp['half_deg']:.2f} deg of the orbital plane",
    ]
    for name, label in (("j", "j(r_xy)"), ("temperature", "T(r_xy)")):
        prof = rep["profiles"][name]
        fit = prof["fit"]
        std = f"standard disc {prof['standard_slope']:+.2f}"
        if fit["n_bins"] < 2:
            lines.append(f"{label:<10s} too few particles: {fit['n_bins']} bin(s) of "
                         f"{MIN_BIN_COUNT} or more in {a:g} <= r_xy <= {b:g} (a slope needs "
                         f"2; {std})")
        else:
            lines.append(f"{label:<10s} slope {fit['slope']:+.3f} over {a:g} <= r_xy <= {b:g} "
                         f"({fit['n_bins']} bins of {MIN_BIN_COUNT} or more; {std})")
    circ = rep.get("circularity")
    if circ is not None:
        lines.append(f"orbits     median |v_r| / v_phi {circ['median']:.3f} over {a:g} <= r_xy "
                     f"<= {b:g} ({circ['n']} disc particles; 0 for circular orbits)"
                     if circ["n"] else f"orbits     no disc particle in {a:g} <= r_xy <= {b:g}")
    t0, t1 = rt["window"]
    lines += [
        f"rates      over t = {t0:.6g} .. {t1:.6g} ({rt['lines']} statistics lines), "
        f"particles per code time and g/s (x {rt['g_s_per_particle_rate']:.4g} g/s per "
        "particle/time)",
        f"  injection  {rt['injection_rate']:10.4g}  {rt['injection_rate_g_s']:.4g} g/s",
        f"  accretion  {rt['accretion_rate']:10.4g}  {rt['accretion_rate_g_s']:.4g} g/s   "
        f"accreted/injected {rt['accreted_fraction']:.4f}",
        f"  ejection   {rt['ejection_rate']:10.4g}  {rt['ejection_rate_g_s']:.4g} g/s   "
        f"ejected/injected  {rt['ejected_fraction']:.4f}",
        f"  merging    {rt['merging_rate']:10.4g}",
        f"bound      {rt['bound']} at t = {rt['bound_time']:.6g} (statistics.csv)",
        f"EEPR       median (dE/dt)/E = {rt['eepr_median']:.4g} per code time over the window "
        f"(median |EEPR| {rt['eepr_abs_median']:.4g})",
    ]
    en = rep.get("energy")
    if en is not None:
        lines.append("energy     budget per channel (mass, energy m (v^2/2 + u + Phi), mean "
                     "specific energy; code units)")
        for name in ("injected", "accreted", "ejected", "present"):
            c = en[name]
            spec = f"{c['specific']:+10.4g}" if c["mass"] > 0 else f"{'-':>10s}"
            lines.append(f"  {name:<9s} {c['mass']:10.4g} {c['energy']:+11.4g} {spec}")
        lines.append(f"  radiated  {'':10s} {en['radiated']['energy']:+11.4g}   (removed by "
                     "the disc thermodynamics; negative: added)")
        lines.append(f"  closure   E - E0 - (E_in - E_acc - E_ej - E_rad) = {en['closure']:+.3g} "
                     f"(E0 = {en['initial']:+.4g}); energy error {en['energy_error']:+.3e} of "
                     "|E0| + |E_in| (the monitor's)")
    return "\n".join(lines)


def _jsonable(v):
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return None  # strict JSON has no NaN
    return v


def write_report_json(rep: dict, path) -> str:
    """Write :func:`disc_report`'s dict as JSON (NaN as null); returns the path."""
    import json

    try:
        with open(path, "w") as f:
            json.dump(_jsonable(rep), f, indent=1)
            f.write("\n")
    except OSError as exc:
        raise SnapshotError(f"cannot write {os.fspath(path)!r} ({exc.strerror})") from None
    return os.fspath(path)
