"""The viscous spreading ring (paper App. B4): exact surface density and L1 error.

Lynden-Bell & Pringle (1974) / Frank, King & Raine (2002, sec. 5.2): a ring of
mass M at radius r0 around a point mass, with constant kinematic viscosity
nu, spreads as (eq. B1)

    Sigma(x, tau) = M / (pi r0^2) tau^-1 x^-1/4 exp(-(1 + x^2)/tau) I_1/4(2x/tau),

    x = r / r0,   tau = 12 nu t / r0^2.

It is evaluated with the exponentially scaled ive(1/4, z) = I_1/4(z) e^-z, so

    Sigma = M / (pi r0^2) tau^-1 x^-1/4 exp(-(1 - x)^2/tau) ive(1/4, 2x/tau),

which neither overflows nor loses the narrow ring to 0 * inf at small tau.

Normalisation: Sigma is a surface density; its integral over the plane,
int 2 pi r Sigma dr (the paper writes "2 pi int Sigma dr", missing the r), is
the mass still in the disc,

    M_disc(tau) = M P(1/4, 1/tau)        (P: regularised lower incomplete gamma),

and M - M_disc = M Q(1/4, 1/tau) has been accreted at r = 0: the zero-torque
inner boundary lets mass through the centre.  M_disc / M - 1 is -6e-11 at
tau = 0.05, -4.9e-4 at tau = 0.2 and -6.8e-2 at tau = 1.  (The accretion rate
at the centre is 3 pi nu Sigma(0, tau); integrating it over time gives Q.)

Small tau: I_nu(z) ~ e^z / sqrt(2 pi z) (1 + 3/(32 z)) for nu = 1/4 turns B1 into

    Sigma ~ M / (2 pi r0 * sqrt(2 pi) s) x^-3/4 exp(-(r - r0)^2 / (2 s^2)),  s = r0 sqrt(tau / 2):

the mass M spread along the circle 2 pi r0 with a Gaussian radial profile of
width s, peaking at r = r0 (1 - 3 tau / 8).

The L1 figure of :func:`ring_l1_error` is defined there; :func:`ring_fit_tau` turns
a measured profile into the tau (hence the effective viscosity) it matches.
"""
from __future__ import annotations

import math
import os

import numpy as np

__all__ = [
    "ring_sigma",
    "ring_disc_mass",
    "ring_radial_velocity",
    "ring_sigma_binned",
    "ring_peak",
    "ring_window",
    "tau_of_time",
    "time_of_tau",
    "measure_sigma",
    "ring_l1_error",
    "ring_fit_tau",
]


# scipy.optimize and scipy.special take ~0.5 s of CPU to import, and every psph
# process imports this module (psph.setups.ring): they are imported on first use.
def brentq(*args, **kwargs):
    from scipy.optimize import brentq
    return brentq(*args, **kwargs)


def minimize_scalar(*args, **kwargs):
    from scipy.optimize import minimize_scalar
    return minimize_scalar(*args, **kwargs)


def gamma(x):
    from scipy.special import gamma
    return gamma(x)


def gammainc(a, x):
    from scipy.special import gammainc
    return gammainc(a, x)


def ive(v, z):
    from scipy.special import ive
    return ive(v, z)

#: default share of the peak that bounds the L1 window (ring_l1_error)
WINDOW_FRACTION = 0.01
#: default number of uniform radial bins across the L1 window
N_BINS = 50
# Gauss-Legendre nodes per bin for the exact annulus averages; a bin narrower
# than the ring's width s makes this exact to round-off.
_GL_NODES = 16


def _check_tau(tau):
    if not (np.isfinite(tau) and tau > 0):
        raise ValueError(f"tau = {tau!r}: must be a finite number > 0")


def ring_sigma(r, tau, r0=1.0, mass=1.0):
    """Exact surface density of the spreading ring, eq. B1.

    Sigma(x, tau) = M / (pi r0^2) tau^-1 x^-1/4 exp(-(1 + x^2)/tau) I_1/4(2x/tau), x = r/r0.

    Parameters
    ----------
    r : float or array_like
        Radii (>= 0).
    tau : float
        Dimensionless time 12 nu t / r0^2 (> 0).
    r0 : float, default 1.0
        Radius of the initial (tau = 0) delta ring.
    mass : float, default 1.0
        Ring mass M: the integral of Sigma over the plane at tau -> 0
        (see :func:`ring_disc_mass` for later tau).

    Returns
    -------
    float or ndarray
        Sigma(r, tau), same shape as r.
    """
    _check_tau(tau)
    x = np.asarray(r, dtype=float) / r0
    if np.any(x < 0) or not np.all(np.isfinite(x)):
        raise ValueError("ring_sigma: radii must be finite and >= 0")
    amp = mass / (math.pi * r0 * r0 * tau)
    with np.errstate(divide="ignore", invalid="ignore"):
        core = x ** -0.25 * np.exp(-((1.0 - x) ** 2) / tau) * ive(0.25, 2.0 * x / tau)
    # x -> 0: x^-1/4 I_1/4(2x/tau) -> tau^-1/4 / Gamma(5/4) (0 * inf in the line above)
    core = np.where(x > 0, core, tau ** -0.25 / gamma(1.25) * math.exp(-1.0 / tau))
    out = amp * core
    return out[()] if out.ndim == 0 else out


def ring_radial_velocity(r, tau, nu, r0=1.0):
    """The radial velocity of the spreading ring (the gas's drift, not a particle's orbit).

    v_r = -3 / (Sigma r^1/2) d(nu Sigma r^1/2)/dr = (6 nu / (r0 tau)) (x - I_-3/4(2x/tau) / I_1/4(2x/tau)),

    using I_1/4'(z) = I_-3/4(z) - I_1/4(z) / (4z); the ratio is taken of the
    scaled ive.  Near the peak v_r ~ (6 nu / (r0 tau)) (x - 1 + tau / (8x)):
    the inner side falls in, the outer side moves out, and v_r / v_K grows
    as 1/tau (about 0.7 at the tau = 0.018 ring's outer sampling edge, r = 1.4,
    for nu = 0.0045), where the thin-disc diffusion behind eq. B1 no longer holds.

    Parameters
    ----------
    r : float or array_like
        Radii (> 0; v_r diverges at r = 0).
    tau, nu, r0 : float
        As in :func:`ring_sigma` and :func:`tau_of_time`.
    """
    _check_tau(tau)
    x = np.asarray(r, dtype=float) / r0
    if np.any(x <= 0) or not np.all(np.isfinite(x)):
        raise ValueError("ring_radial_velocity: radii must be finite and > 0")
    z = 2.0 * x / tau
    out = 6.0 * nu / (r0 * tau) * (x - ive(-0.75, z) / ive(0.25, z))
    return out[()] if out.ndim == 0 else out


def ring_disc_mass(tau, mass=1.0):
    """Mass still in the disc, int 2 pi r Sigma dr = M P(1/4, 1/tau); the rest is accreted at r = 0."""
    _check_tau(tau)
    return mass * float(gammainc(0.25, 1.0 / tau))


def tau_of_time(t, nu, r0=1.0, tau0=0.0):
    """tau = tau0 + 12 nu t / r0^2 (eq. B1); tau0 is the ring's age at t = 0."""
    return tau0 + 12.0 * nu * np.asarray(t, dtype=float) / (r0 * r0)


def time_of_tau(tau, nu, r0=1.0, tau0=0.0):
    """The time t at which the ring, of age tau0 at t = 0, reaches tau (inverse of tau_of_time)."""
    return (np.asarray(tau, dtype=float) - tau0) * r0 * r0 / (12.0 * nu)


def ring_sigma_binned(edges, tau, r0=1.0, mass=1.0):
    """Exact mean of Sigma over each annulus edges[k] <= r < edges[k+1].

    Sigma_k = int_{a}^{b} 2 pi r Sigma dr / (pi (b^2 - a^2)), by Gauss-Legendre
    quadrature (16 nodes per bin): what :func:`measure_sigma` estimates.
    """
    a, b = _edges(edges)
    xg, wg = np.polynomial.legendre.leggauss(_GL_NODES)
    mid, half = 0.5 * (a + b), 0.5 * (b - a)
    r = mid[:, None] + half[:, None] * xg[None, :]
    ring_mass = np.sum(wg * 2.0 * math.pi * r * ring_sigma(r, tau, r0, mass), axis=1) * half
    return ring_mass / (math.pi * (b * b - a * a))


def ring_peak(tau, r0=1.0, mass=1.0):
    """(r_peak, Sigma_peak): where the exact profile is largest, and its value there."""
    _check_tau(tau)
    r = np.linspace(0.0, _r_search(tau, r0), 4001)
    k = int(np.argmax(ring_sigma(r, tau, r0, mass)))
    if k == 0:  # spread so far that the centre is highest (tau of several)
        return 0.0, float(ring_sigma(0.0, tau, r0, mass))
    lo, hi = r[k - 1], r[min(k + 1, r.size - 1)]
    res = minimize_scalar(lambda q: -ring_sigma(q, tau, r0, mass), bounds=(lo, hi),
                          method="bounded", options={"xatol": 1e-12 * r0})
    return float(res.x), float(-res.fun)


def ring_window(tau, r0=1.0, fraction=WINDOW_FRACTION):
    """(r_lo, r_hi): the radii where the exact Sigma falls to ``fraction`` of its peak.

    r_lo is 0 when Sigma(0) is above that level already.
    """
    if not 0 < fraction < 1:
        raise ValueError(f"fraction = {fraction!r}: must be in (0, 1)")
    r_pk, s_pk = ring_peak(tau, r0)
    level = fraction * s_pk
    f = lambda q: ring_sigma(q, tau, r0) - level  # noqa: E731
    r_lo = 0.0 if f(0.0) >= 0 else brentq(f, 0.0, r_pk, xtol=1e-14 * r0)
    r_hi = brentq(f, r_pk, _r_search(tau, r0), xtol=1e-14 * r0)
    return float(r_lo), float(r_hi)


def _r_search(tau, r0):
    # beyond x = 1 + 12 sqrt(tau) the profile is below exp(-144) of its peak
    return r0 * (1.0 + 12.0 * math.sqrt(tau))


def _edges(edges):
    e = np.asarray(edges, dtype=float)
    if e.ndim != 1 or e.size < 2 or np.any(np.diff(e) <= 0) or e[0] < 0:
        raise ValueError("bins must be increasing radii >= 0 (at least two edges)")
    return e[:-1], e[1:]


def measure_sigma(positions, masses, bins, centre=(0.0, 0.0)):
    """Surface density of particles binned in annuli about ``centre`` (2D).

    Sigma_k = sum_{i: a_k <= r_i < b_k} m_i / (pi (b_k^2 - a_k^2)),  r_i = |x_i - centre|
    in the x-y plane (a third coordinate, if any, is ignored).

    Parameters
    ----------
    positions : (n, 2) or (n, 3) array
    masses : (n,) array
    bins : array_like
        Increasing annulus edges a_0 < a_1 < ... (radii); bin k's centre is
        (a_k + a_{k+1}) / 2.  Particles outside [a_0, a_last) are not counted.
    centre : (2,) array_like, default (0, 0)

    Returns
    -------
    ndarray, shape (len(bins) - 1,)
    """
    a, b = _edges(bins)
    pos = np.asarray(positions, dtype=float)
    m = np.asarray(masses, dtype=float)
    if pos.ndim != 2 or pos.shape[1] < 2 or m.shape != (pos.shape[0],):
        raise ValueError("positions must be (n, 2) or (n, 3) and masses (n,)")
    c = np.asarray(centre, dtype=float)[:2]
    r = np.hypot(pos[:, 0] - c[0], pos[:, 1] - c[1])
    edges = np.append(a, b[-1])
    binned, _ = np.histogram(r, bins=edges, weights=m)
    return binned / (math.pi * (b * b - a * a))


def _ring_source(source, tau, r0, mass):
    """positions, masses, tau, r0, M from a Snapshot, a snapshot path or (positions, masses)."""
    from psph.io.snapshot import Snapshot, read_snapshot

    if isinstance(source, (str, os.PathLike)):
        source = read_snapshot(source)
    if isinstance(source, Snapshot):
        scene = source.scene
        s = scene.get("setup", {})
        if s.get("kind") != "ring":
            raise ValueError(f"snapshot {source.path!r} has setup.kind = {s.get('kind')!r}; "
                             "the ring solution needs setup.kind = 'ring'")
        r0 = s["r0"] if r0 is None else r0
        mass = s["ring_mass"] if mass is None else mass
        if tau is None:
            tau = float(tau_of_time(source.time, s["nu"], s["r0"], s["tau0"]))
        return source["position"], source["mass"], tau, r0, mass
    try:
        positions, masses = source
    except (TypeError, ValueError):
        raise TypeError("ring_l1_error needs a Snapshot, a snapshot path or "
                        "(positions, masses)") from None
    if tau is None:
        raise ValueError("ring_l1_error(positions, masses): tau is required "
                         "(only a snapshot carries its own time and scene)")
    masses = np.asarray(masses, dtype=float)
    return (positions, masses, tau, 1.0 if r0 is None else r0,
            float(masses.sum()) if mass is None else mass)


def ring_l1_error(source, tau=None, r0=None, mass=None, bins=N_BINS,
                  window_fraction=WINDOW_FRACTION):
    """L1 error of the particles' Sigma(r) against eq. B1, relative to the exact peak.

    With K uniform annuli k = 1..K spanning the window [r_lo, r_hi] where the
    exact Sigma(r, tau) exceeds ``window_fraction`` of its peak,

        L1 = (1/K) sum_k |Sigma_k^sph - Sigma_k^exact| / max_k Sigma_k^exact,

    Sigma_k^sph from :func:`measure_sigma`, Sigma_k^exact the exact annulus
    mean (:func:`ring_sigma_binned`).  L1 = 0.1 means the profile is off by,
    on average across the ring, 10 % of the ring's peak density (the paper's
    acceptance figure at tau = 0.05).  The ring as it starts, tau = 0.018,
    scores 0.200 against tau = 0.05.  Counting noise alone gives
    L1 ~ sqrt(2/pi) mean_k (sqrt(N_k) / A_k) / max_k (N_k / A_k) (N_k particles
    in bin k of area A_k): 0.032 for 4000 and 0.010 for 40 000 particles at
    tau = 0.018 in 50 bins.

    Parameters
    ----------
    source : Snapshot, path, or (positions, masses)
        A snapshot of a ``setup.kind = "ring"`` run supplies tau (from its time,
        ``tau0 + 12 nu t / r0^2``), r0 and the ring mass from its scene.
    tau : float, optional
        Required with arrays; overrides the snapshot's.
    r0 : float, optional
        Default: the scene's ``setup.r0``; 1.0 with arrays.
    mass : float, optional
        Ring mass M of eq. B1.  Default: the scene's ``setup.ring_mass``; the
        particles' total mass with arrays.
    bins : int or array_like, default 50
        Number of uniform bins across the window, or explicit annulus edges.
    window_fraction : float, default 0.01
        Bounds the window (ignored when ``bins`` are explicit edges).

    Returns
    -------
    float
    """
    positions, masses, tau, r0, mass = _ring_source(source, tau, r0, mass)
    edges = _l1_edges(bins, tau, r0, window_fraction)
    measured = measure_sigma(positions, masses, edges)
    return _l1(measured, edges, tau, r0, mass)


def _l1_edges(bins, tau, r0, window_fraction):
    if np.ndim(bins) == 0:
        if int(bins) < 1:
            raise ValueError(f"bins = {bins!r}: need at least one bin")
        return np.linspace(*ring_window(tau, r0, window_fraction), int(bins) + 1)
    return np.asarray(bins, dtype=float)


def _l1(measured, edges, tau, r0, mass):
    exact = ring_sigma_binned(edges, tau, r0, mass)
    return float(np.mean(np.abs(measured - exact)) / np.max(exact))


def ring_fit_tau(source, tau=None, r0=None, mass=None, bins=N_BINS,
                 window_fraction=WINDOW_FRACTION):
    """The tau whose exact profile is closest to the particles' Sigma(r), in the L1 of ring_l1_error.

    The bins are those of :func:`ring_l1_error` at the nominal ``tau`` (the
    snapshot's, or given); the fit searches tau' in [tau / 10, 10 tau].  A run
    whose ring spread with an effective viscosity nu_eff gives
    tau_fit = tau0 + 12 nu_eff t / r0^2, so nu_eff = (tau_fit - tau0) r0^2 / (12 t):
    a sharper figure than the L1 error, which stays below 0.1 at tau = 0.05
    for any tau' in [0.030, 0.084] (nu_eff / nu from 0.38 to 2.1 when tau0 = 0.018).

    Parameters and ``source`` as :func:`ring_l1_error`.

    Returns
    -------
    float
    """
    positions, masses, tau, r0, mass = _ring_source(source, tau, r0, mass)
    edges = _l1_edges(bins, tau, r0, window_fraction)
    measured = measure_sigma(positions, masses, edges)
    res = minimize_scalar(lambda lt: _l1(measured, edges, math.exp(lt), r0, mass),
                          bounds=(math.log(tau / 10), math.log(tau * 10)), method="bounded",
                          options={"xatol": 1e-6})
    return float(math.exp(res.x))
