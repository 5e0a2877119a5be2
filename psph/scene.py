"""Scene files: TOML -> validated, frozen configuration (docs/architecture.md section 6).

A scene has the sections ``[scene]``, ``[kernel]``, ``[eos]``, ``[physics]``,
``[time]``, ``[boundaries]``, ``[setup]``, ``[parallel]`` and optional named
presets ``[presets.NAME.SECTION]`` (overrides applied by ``--preset NAME``).
Every key is declared once in ``SCHEMA`` (type, default, accepted values);
the setup's own keys come from its module in ``psph.setups``.  Unknown keys,
wrong types and impossible values raise :class:`SceneError` with a message
that names the key, the value and what is accepted.
"""
from __future__ import annotations

import copy
import math
import os
import tomllib
from dataclasses import dataclass


import numpy as np
import tomli_w

from psph.kernels import KERNELS
from psph.physics.hydro import AV_FORMS

REQUIRED = object()


class SceneError(ValueError):
    """A scene that cannot be run; the message says what to change."""


@dataclass(frozen=True)
class Key:
    """One scene key: its type, default, and accepted values."""

    type: type | tuple
    default: object = REQUIRED
    check: object = None          # callable(value) -> error text or None
    choices: tuple | None = None
    doc: str = ""


def positive(v):
    return None if v > 0 else "must be > 0"


def non_negative(v):
    return None if v >= 0 else "must be >= 0"


def in_range(lo, hi, lo_open=False):
    def check(v):
        ok = (v > lo if lo_open else v >= lo) and v <= hi
        return None if ok else f"must be in {'(' if lo_open else '['}{lo}, {hi}]"
    return check


NUMBER = (int, float)


def _profile_keys(what: str) -> dict:
    """The keys of a disc temperature profile (psph.physics.thermal), for ``what``."""
    return {
        "aspect_ratio": Key(NUMBER, 0.05, in_range(0.0, 1.0, lo_open=True),
                            doc=f"{what}: H/R = c_s / v_K at R = r0 about the primary"),
        "r0": Key(NUMBER, 0.1, positive, doc=f"{what}: the profile's reference radius"),
        "q": Key(NUMBER, 0.375, in_range(-2.0, 2.0),
                 doc=f"{what}: c_s proportional to R^-q (0.375: T ~ R^-3/4)"),
        "centre": Key(str, "primary", choices=("primary", "binary"),
                      doc=f"{what}: R about the primary, or both stars' distances "
                          "(c_s^2 ~ (M1/R1 + M2/R2)^(2q))"),
    }

#: scheme -> the [kernel] keys it sets.  A scheme lives in [kernel] because every
#: key it sets is a [kernel] key (so are the h rules an adaptive scheme will add):
#: the keys that override it sit beside it, in the same table.
#:
#: sph: classical SPH, the cubic spline (eq. 7) with constant h and its self term;
#: gasper: GASPHER (eq. 8) with the density form that reads a uniform gas best, the
#:   Shepard normalisation, or the volume self term where the scene rules Shepard out
#:   (self_term "auto", _resolve_self_term; docs/method.md: the bias of each);
#: gasper_paper: GASPHER exactly as the paper prints it, j = i excluded (eq. A10,
#:   i != j) and eq. 8's 1D factor 2/(sqrt(pi) h) (densities twice the physical
#:   ones in 1D, same dynamics as "unit").
#: asph: adaptive SPH, the cubic spline with h_i from rho_i h_i^d = m_i eta^d (eq. A14/A17)
#:   and the symmetrised kernel W_ij = (W(h_i) + W(h_j)) / 2 (eq. A19), with p_i / rho_i^2
#:   divided by Omega_i (adaptive_form "symmetrised_omega"): A19 alone neglects the h
#:   terms and runs a gas of gamma_eff = 1 + Omega (gamma - 1) (docs/method.md);
#:   adaptive_form = "symmetrised" is the paper's A19 as printed;
#: asph_gradh: the same h, with the conservative grad-h force (eq. A22).
SCHEMES = {
    "sph": {"type": "cubic", "self_term": "include", "normalisation": "unit",
            "smoothing": "constant"},
    "asph": {"type": "cubic", "self_term": "include", "normalisation": "unit",
             "smoothing": "adaptive", "adaptive_form": "symmetrised_omega"},
    "asph_gradh": {"type": "cubic", "self_term": "include", "normalisation": "unit",
                   "smoothing": "adaptive", "adaptive_form": "grad_h"},
    "gasper": {"type": "gasper", "self_term": "auto", "normalisation": "unit",
               "smoothing": "constant"},
    "gasper_paper": {"type": "gasper", "self_term": "exclude", "normalisation": "printed",
                     "smoothing": "constant"},
}

#: the [kernel] keys a scheme sets
SCHEME_KEYS = ("type", "self_term", "normalisation", "smoothing", "adaptive_form")

#: kernels adaptive h accepts: the compact ones (their support is a fixed multiple of h)
ADAPTIVE_KERNELS = ("cubic", "quintic", "wendland_c2", "wendland_c4")

SCHEMA = {
    "scene": {
        "name": Key(str, doc="run name; output goes to runs/<name>/ by default"),
        "dimension": Key(int, choices=(1, 2, 3)),
        "end_time": Key(NUMBER, check=positive, doc="simulated end time (code units)"),
        "description": Key(str, ""),
        "snapshot_interval": Key(NUMBER, 0.0, non_negative,
                                 doc="simulated time between snapshots; 0: first and last only"),
        "statistics_every": Key(int, 10, positive, doc="steps between statistics lines"),
    },
    "kernel": {
        "scheme": Key(str, "none", choices=("none",) + tuple(SCHEMES),
                      doc="sets type, self_term, normalisation, smoothing and "
                          "adaptive_form together (SCHEMES); "
                          "keys given beside it override it; none: the keys alone"),
        "type": Key(str, "gasper", choices=tuple(KERNELS)),
        "h": Key(NUMBER, check=positive,
                 doc="smoothing length (constant for SPH and GASPHER; the starting guess "
                     "with smoothing = 'adaptive')"),
        "smoothing": Key(str, "constant", choices=("constant", "adaptive"),
                         doc="constant h, or adaptive h_i from rho_i h_i^d = m_i eta^d "
                             "(eq. A14/A17; compact kernels only)"),
        "eta": Key(NUMBER, 1.2, positive,
                   doc="adaptive h: h_i = eta (m_i / rho_i)^(1/d), h in units of the "
                       "particle's own spacing"),
        "h_tolerance": Key(NUMBER, 1e-8, in_range(0.0, 1e-2, lo_open=True),
                           doc="adaptive h: the Newton solve stops when |dh| <= h_tolerance h"),
        "h_iterations": Key(int, 100, in_range(1, 10_000),
                            doc="adaptive h: iterations of the solve before the run stops"),
        "adaptive_form": Key(str, "symmetrised",
                             choices=("symmetrised", "grad_h", "symmetrised_omega"),
                             doc="adaptive h: symmetrised kernel (eq. A19), the grad-h "
                                 "force (eq. A22), or A19 with p_i / (Omega_i rho_i^2) "
                                 "(docs/method.md)"),
        "cutoff": Key(NUMBER, 4.0, in_range(1.0, 20.0, lo_open=True),
                      doc="truncation radius l in units of h (Gaussian, GASPHER; the compact "
                          "kernels have their own support: cubic, Wendland 2, quintic 3)"),
        "normalisation": Key(str, "unit", choices=("unit", "printed"),
                             doc="GASPHER 1D: unit integral, or eq. 8 as printed (integral 2)"),
        "self_term": Key(str, "auto", choices=("auto", "include", "exclude", "volume",
                                                "shepard"),
                         doc="summation density self term; auto: included, and for "
                             "GASPHER 'shepard' ('volume' with cutoff < 4, block steps, a "
                             "neighbour cap or the printed 2D/3D normalisation; 'exclude' "
                             "with the printed 1D normalisation); "
                             "exclude: the paper's j != i; volume: GASPHER's self-consistent "
                             "self term; shepard: GASPHER's sum over the sum of the "
                             "neighbours' cubic-spline volumes"),
        "cells_per_cutoff": Key(int, 1, in_range(1, 4), doc="neighbour-grid cells per cutoff"),
        "min_neighbours": Key(int, 1, non_negative,
                              doc="a particle with fewer neighbours inside its kernel support "
                                  "(itself not counted) stops the run; with physics."
                                  "isolated_particles = 'ballistic' one with none is exempt; "
                                  "0: off"),
        "neighbour_cap": Key(int, 0, non_negative,
                             doc="sum over each particle's K nearest neighbours inside the "
                                 "cutoff, the pair set symmetrised (the paper's section 5.3: "
                                 "40 in 3D); 0: every neighbour inside the cutoff"),
    },
    "eos": {
        "type": Key(str, "ideal", choices=("ideal", "isothermal", "locally_isothermal"),
                    doc="ideal gas; isothermal: one sound speed; locally_isothermal: "
                        "c_s(x) of the profile below (docs/disc.md)"),
        "gamma": Key(NUMBER, 5.0 / 3.0, in_range(1.0, 10.0, lo_open=True)),
        "sound_speed": Key(NUMBER, 1.0, positive, doc="isothermal sound speed"),
        **_profile_keys("locally_isothermal"),
    },
    "cooling": {
        "kind": Key(str, "none", choices=("none", "beta"),
                    doc="beta: du/dt = -(u - u_eq) Omega_K / beta towards the profile "
                        "below, integrated exactly (docs/disc.md); none: no cooling"),
        "beta": Key(NUMBER, 1.0, positive, doc="cooling time in units of 1 / Omega_K"),
        "target": Key(str, "profile", choices=("profile", "zero"),
                      doc="u_eq of the profile below, or zero (Gammie 2001)"),
        **_profile_keys("beta cooling"),
    },
    "physics": {
        "pressure": Key(bool, True, doc="pressure force on/off (off: AV only, ring test)"),
        "artificial_viscosity": Key(str, "monaghan", choices=tuple(AV_FORMS)),
        "alpha": Key(NUMBER, 1.0, non_negative),
        "beta": Key(NUMBER, 2.0, non_negative),
        "xi": Key(NUMBER, 0.1, positive, doc="softening of mu_ij in units of h"),
        "av_switch": Key(str, "none", choices=("none", "morris_monaghan", "cullen_dehnen"),
                         doc="per-particle alpha_i evolved in time between alpha_min and "
                             "alpha (Morris & Monaghan 1997; Cullen & Dehnen 2010); none: "
                             "alpha everywhere"),
        "alpha_min": Key(NUMBER, 0.1, non_negative,
                         doc="av_switch: the floor alpha_i decays to"),
        "av_decay": Key(NUMBER, 0.1, in_range(0.0, 1.0, lo_open=True),
                        doc="av_switch: alpha_i decays on tau_i = h_i / (av_decay c_i) "
                            "(morris_monaghan) or h_i / (av_decay v_sig,i) (cullen_dehnen)"),
        "conduction": Key(NUMBER, 0.0, non_negative,
                          doc="artificial conduction alpha_u (Price 2008); 0: off"),
        "viscosity": Key(str, "none", choices=("none", "constant", "shakura_sunyaev"),
                         doc="physical shear viscosity (Flebbe et al. 1994, eq. A5-A8)"),
        "nu": Key(NUMBER, 0.0, non_negative, doc="kinematic viscosity for viscosity = constant"),
        "viscosity_form": Key(str, "flebbe", choices=("flebbe", "direct", "central"),
                              doc="flebbe: stress from the SPH velocity gradient (eq. A5-A8); "
                                  "direct: pairwise second derivatives (Espanol & Revenga "
                                  "2003), for constant eta only (docs/disc.md)"),
        "viscosity_consistency": Key(NUMBER, 0.0, non_negative,
                                     doc="flebbe form: no stress for particles whose "
                                         "neighbour moment is off by more than this factor "
                                         "from 1 (an unsampled kernel); 0: off"),
        "alpha_ss": Key(NUMBER, 1.0, in_range(0.0, 10.0),
                        doc="Shakura-Sunyaev alpha (nu = alpha c_s H); 0 switches the term off"),
        "viscosity_min_neighbours": Key(int, 0, non_negative,
                                        doc="particles with fewer neighbours get no physical "
                                            "viscosity (an unresolved gradient); 0: all"),
        "merging": Key(bool, False, doc="merge particles closer than merge_distance h"),
        "merge_distance": Key(NUMBER, 0.1, in_range(0.0, 1.0, lo_open=True),
                              doc="merging distance in units of h"),
        "isolated_particles": Key(str, "error", choices=("error", "ballistic"),
                                  doc="a particle with no neighbour: stop the run, or let it "
                                      "move ballistically (free-edge flows)"),
    },
    "gravity": {
        "kind": Key(str, "none", choices=("none", "binary", "point_mass"),
                    doc="binary: both stars in the frame corotating with them, centred on "
                        "the primary; point_mass: a mass at the origin"),
        "m1": Key(NUMBER, 1.0, positive, doc="primary mass in solar masses (binary)"),
        "m2": Key(NUMBER, 1.0, positive, doc="secondary mass in solar masses (binary)"),
        "separation": Key(NUMBER, 1.0e11, positive, doc="binary separation in cm"),
        "mass": Key(NUMBER, 1.0, positive, doc="point mass in code units (G = 1)"),
    },
    "injection": {
        "enabled": Key(bool, False, doc="gas injected at L1 (binary only)"),
        "mode": Key(str, "cone", choices=("cone", "rate"),
                    doc="cone: the paper's cone of injectors that refill when free; rate: "
                        "a stream at a set mass-transfer rate (docs/disc.md)"),
        "mass_rate": Key(NUMBER, 8.0e16, positive,
                         doc="mode = 'rate': mass-transfer rate, g/s (the paper's 8e16)"),
        "stream_width": Key(NUMBER, 0.01, positive,
                            doc="mode = 'rate': standard deviation of the stream's Gaussian "
                                "cross-section (code units)"),
        "stream_angle": Key(NUMBER, 0.0, in_range(-90.0, 90.0),
                            doc="mode = 'rate': the stream's direction in the orbital plane, "
                                "degrees from the line of centres, positive towards +y (the side "
                                "the Coriolis force turns the stream to)"),
        "offset": Key(NUMBER, 1.0, in_range(0.0, 100.0),
                      doc="mode = 'rate': where particles appear, spacings downstream of L1"),

        "aperture": Key(NUMBER, 57.0, in_range(0.0, 120.0, lo_open=True),
                        doc="full opening angle of the cone, degrees"),
        "length": Key(NUMBER, 0.05, positive, doc="length of the cone from L1 (code units)"),
        "spacing": Key(NUMBER, 1.0, in_range(0.1, 10.0), doc="injector spacing in units of h"),
        "h_min": Key(NUMBER, 1.0, in_range(0.0, 10.0, lo_open=True),
                     doc="an injector fires when no particle is closer than h_min spacings"),
        "velocity": Key(NUMBER, 130.0, non_negative, doc="injection speed, km/s, radial from L1"),
        "temperature": Key(NUMBER, 1.0e4, positive, doc="injection temperature, K"),
        "density": Key(NUMBER, 1.0e-9, positive,
                       doc="density at L1, g/cm^3 (the code's density unit)"),
    },
    "time": {
        "courant": Key(NUMBER, 0.3, in_range(0.0, 1.0, lo_open=True)),
        "force": Key(NUMBER, 0.25, in_range(0.0, 1.0, lo_open=True)),
        "dt_max": Key(NUMBER, math.inf, positive),
        "viscous": Key(NUMBER, 0.125, in_range(0.0, 1.0, lo_open=True),
                       doc="viscous limit dt <= viscous h^2 / nu"),
        "orbital": Key(NUMBER, 0.0, in_range(0.0, 1.0),
                       doc="external gravity: dt <= orbital sqrt(r^3 / M) about each mass; "
                           "0: off"),
        "energy": Key(NUMBER, 0.0, in_range(0.0, 1.0),
                      doc="internal-energy limit dt <= energy u / |du/dt|; 0: off"),
        "block_steps": Key(bool, False,
                           doc="individual time steps on a power-of-two hierarchy "
                               "(docs/timesteps.md); false: one global step"),
        "block_levels": Key(int, 16, in_range(1, 40),
                            doc="block steps: levels below the cycle (finest step = cycle / "
                                "2^levels)"),
        "block_limiter": Key(int, 2, in_range(1, 40),
                             doc="block steps: a particle's level is at most this many levels "
                                 "coarser than any neighbour's (2: steps within a factor 4)"),
        "dt_min": Key(NUMBER, 0.0, non_negative,
                      doc="a time step below this stops the run, naming the particle and "
                          "the criterion that set it, after a checkpoint; 0: off"),
    },
    "boundaries": {
        "periodic": Key(list, [], doc='periodic axes, e.g. ["x", "y"]'),
        "accretion_radius": Key(NUMBER, 0.0, non_negative,
                                doc="particles closer to the primary (origin) are accreted; 0: none"),
        "outer_radius": Key(NUMBER, 0.0, non_negative,
                            doc="particles farther from the origin are ejected; 0: none"),
    },
    "checkpoint": {
        "every_steps": Key(int, 0, non_negative, doc="steps between checkpoints; 0: none"),
        "every_hours": Key(NUMBER, 1.0, non_negative,
                           doc="wall-clock hours between checkpoints (default 1: a long run "
                               "loses at most an hour); 0: none"),
        "keep": Key(int, 3, positive, doc="how many of the newest checkpoints are kept"),
    },
    "guard": {
        "growth": Key(NUMBER, 1.0e3, lambda v: None if v == 0 or 1 < v < math.inf else
                      "must be a factor > 1, or 0 to turn the growth check off",
                      doc="stop when the largest acceleration or specific energy u + v^2/2 "
                          "grows by more than this factor within [guard] window steps "
                          "(docs/stability.md); 0: off"),
        "window": Key(int, 5, in_range(1, 1000),
                      doc="steps over which [guard] growth is measured"),
        "energy_error": Key(NUMBER, 1.0, non_negative,
                            doc="stop when the monitor's |energy error| exceeds this; 0: off"),
    },
    "parallel": {
        "rebalance_threshold": Key(NUMBER, 1.1, in_range(1.0, 100.0, lo_open=True)),
        "reproducibility": Key(str, "bitwise", choices=("bitwise", "fast"),
                               doc="bitwise: the same bits on any rank count; fast: each "
                               "pair once with fastmath sums (docs/performance.md)"),
    },
}

SECTIONS = tuple(SCHEMA) + ("setup",)

#: what ``psph resume --set`` may change: when outputs are written, never the physics
#: (a resumed run continues the same equations; any other key needs a new run)
RESUME_KEYS = ("scene.snapshot_interval", "scene.statistics_every", "checkpoint.every_steps",
               "checkpoint.every_hours", "checkpoint.keep")


def resume_overrides(scene_text: str, overrides, source: str):
    """The checkpoint's scene with ``--set`` overrides of :data:`RESUME_KEYS` applied.

    Returns ``(scene, changes)``, ``changes`` the ``key: old -> new`` lines.  Any
    other key raises :class:`SceneError` naming it and the keys that are allowed.
    """
    raw = stored_scene(scene_text)
    before = resolve(raw, source)
    for text in overrides:
        layer = parse_assignment(text)
        section, = layer
        key, = layer[section]
        if f"{section}.{key}" not in RESUME_KEYS:
            raise SceneError(f"psph resume --set {text!r}: only output cadences can change on "
                             f"resume ({', '.join(RESUME_KEYS)}); a resumed run continues the "
                             "same physics. To change anything else, start a new run with "
                             "psph run")
    after = resolve(raw, source, overrides=overrides)
    changes = []
    for name in RESUME_KEYS:
        section, key = name.split(".")
        old, new = before.to_dict()[section][key], after.to_dict()[section][key]
        if old != new:
            changes.append(f"{name}: {old!r} -> {new!r}")
    return after, changes

#: a scene whose snapshot_interval would write more snapshots than this is refused
#: (1e5 files fill a directory listing and a quota long before the science needs them)
MAX_SNAPSHOTS = 100_000




class FrozenSection:
    """Read-only attribute and item access to one validated section."""

    __slots__ = ("_d",)

    def __init__(self, d: dict):
        object.__setattr__(self, "_d", dict(d))

    def __getattr__(self, k):
        try:
            return self._d[k]
        except KeyError:
            raise AttributeError(k) from None

    def __getitem__(self, k):
        return self._d[k]

    def __setattr__(self, k, v):
        raise AttributeError("scene sections are frozen")

    def get(self, k, default=None):
        return self._d.get(k, default)

    def to_dict(self):
        return copy.deepcopy(self._d)

    def __repr__(self):
        return f"FrozenSection({self._d!r})"


class Scene:
    """A validated scene: ``scene.kernel.h``, ``scene.setup.kind``, ..."""

    def __init__(self, data: dict, source: str = "<scene>"):
        object.__setattr__(self, "_data", data)
        object.__setattr__(self, "source", source)
        for s in SECTIONS:
            object.__setattr__(self, s, FrozenSection(data[s]))

    def __setattr__(self, k, v):
        raise AttributeError("a Scene is frozen; build a new one with overrides")

    @property
    def name(self) -> str:
        return self._data["scene"]["name"]

    @property
    def dim(self) -> int:
        return self._data["scene"]["dimension"]

    def to_dict(self) -> dict:
        return copy.deepcopy(self._data)

    def to_toml(self) -> str:
        d = self.to_dict()
        if d["time"]["dt_max"] == math.inf:
            d["time"]["dt_max"] = 1e300  # TOML has inf, tomli_w writes it; keep it portable
        return tomli_w.dumps(d)


def _type_name(t):
    if isinstance(t, tuple):
        return "a number"
    return {str: "a string", int: "an integer", bool: "true or false", list: "a list",
            float: "a number"}.get(t, t.__name__)


def _validate_value(where: str, key: str, spec: Key, value):
    t = spec.type
    ok = isinstance(value, t) and not (isinstance(value, bool) and t in (int, NUMBER))
    if t is bool:
        ok = isinstance(value, bool)
    if not ok:
        raise SceneError(f"{where} {key} = {value!r} ({type(value).__name__}): expected {_type_name(t)}")
    if t == NUMBER:
        value = float(value)
        if not math.isfinite(value) and spec.default != math.inf:
            raise SceneError(f"{where} {key} = {value!r}: must be a finite number")
    if spec.choices is not None and value not in spec.choices:
        raise SceneError(f"{where} {key} = {value!r}: accepted values are "
                         + ", ".join(repr(c) for c in spec.choices))
    if spec.check is not None:
        msg = spec.check(value)
        if msg:
            raise SceneError(f"{where} {key} = {value!r}: {msg}")
    return value


def validate_section(where: str, raw: dict, schema: dict) -> dict:
    """Check one table against its schema; fill defaults. Raises SceneError."""
    if not isinstance(raw, dict):
        raise SceneError(f"{where} must be a table, got {raw!r}")
    unknown = sorted(set(raw) - set(schema))
    if unknown:
        raise SceneError(f"{where} unknown key {unknown[0]!r}; accepted keys: {', '.join(schema)}")
    out = {}
    for key, spec in schema.items():
        if key in raw:
            out[key] = _validate_value(where, key, spec, raw[key])
        elif spec.default is REQUIRED:
            raise SceneError(f"{where} missing required key {key!r} ({spec.doc or _type_name(spec.type)})")
        else:
            out[key] = copy.deepcopy(spec.default)
    return out


def deep_merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def parse_assignment(text: str) -> dict:
    """``section.key=value`` -> nested override dict (value parsed as TOML, else a string)."""
    if "=" not in text:
        raise SceneError(f"--set {text!r}: expected section.key=value, e.g. kernel.type=cubic")
    path, value = text.split("=", 1)
    parts = [p.strip() for p in path.strip().split(".")]
    if len(parts) < 2 or not all(parts):
        raise SceneError(f"--set {text!r}: expected section.key=value, e.g. kernel.h=0.05")
    try:
        parsed = tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value.strip()
    d = parsed
    for p in reversed(parts):
        d = {p: d}
    return d


def validate(raw: dict, source: str = "<scene>") -> Scene:
    """Validate a raw scene dict (presets already applied) into a Scene."""
    from psph.setups import SETUPS

    unknown = sorted(set(raw) - set(SECTIONS) - {"presets"})
    if unknown:
        raise SceneError(f"{source}: unknown section [{unknown[0]}]; accepted: "
                         + ", ".join(f"[{s}]" for s in SECTIONS + ("presets",)))
    data = {}
    for sec, schema in SCHEMA.items():
        data[sec] = validate_section(f"{source}: [{sec}]", raw.get(sec, {}), schema)
    _apply_scheme(data["kernel"], raw.get("kernel", {}), source)
    setup = raw.get("setup")
    if not isinstance(setup, dict) or "kind" not in setup:
        raise SceneError(f"{source}: [setup] needs kind = one of {', '.join(map(repr, SETUPS))}")
    kind = setup["kind"]
    if not isinstance(kind, str) or kind not in SETUPS:  # a list or a table cannot be looked up
        raise SceneError(f"{source}: [setup] kind = {kind!r}: accepted values are "
                         + ", ".join(map(repr, SETUPS)))
    module = SETUPS[kind]
    schema = {"kind": Key(str)} | module.SCHEMA
    data["setup"] = validate_section(f"{source}: [setup] (kind {kind!r})", setup, schema)
    _cross_checks(data, source)
    _disc_checks(data, source)
    if hasattr(module, "check"):
        msg = module.check(data)
        if msg:
            raise SceneError(f"{source}: [setup] {msg}")
    return Scene(data, source)


def _apply_scheme(kernel: dict, given: dict, source: str) -> None:
    """Fill the keys the scheme sets that ``given`` (the raw table) leaves out; refuse
    an explicit key that contradicts what the scheme is."""
    name = kernel["scheme"]
    if name == "none":
        return
    for key, value in SCHEMES[name].items():
        if key not in given:
            kernel[key] = value
    where = f"{source}: [kernel] scheme = {name!r}"
    if name == "sph" and kernel["type"] == "gasper":
        raise SceneError(f"{where} and type = 'gasper' contradict (sph is constant-h SPH "
                         "with a kernel that has its self term): use scheme = 'gasper' or "
                         "'gasper_paper', or drop type")
    if name == "sph" and kernel["self_term"] == "volume":
        raise SceneError(f"{where} and self_term = 'volume' contradict (the volume self term "
                         "is GASPHER's): use scheme = 'gasper', or drop self_term")
    if name.startswith("gasper") and kernel["type"] != "gasper":
        raise SceneError(f"{where} and type = {kernel['type']!r} contradict (the scheme is "
                         "the GASPHER kernel): use scheme = 'sph' for another kernel, or "
                         "drop type")
    if name == "gasper_paper" and kernel["self_term"] not in ("exclude", "auto"):
        raise SceneError(f"{where} and self_term = {kernel['self_term']!r} contradict (the "
                         "paper excludes j = i): use scheme = 'gasper' for the volume self "
                         "term, or drop self_term")


def _adaptive_checks(d: dict, source: str) -> None:
    """Adaptive h: a compact kernel with its self term, eta above the self-term floor,
    one global time step."""
    k = d["kernel"]
    if k["smoothing"] != "adaptive":
        return
    dim = d["scene"]["dimension"]
    if k["type"] not in ADAPTIVE_KERNELS:
        raise SceneError(f"{source}: [kernel] smoothing = 'adaptive' with type = "
                         f"{k['type']!r}: adaptive h needs a compact kernel, one of "
                         f"{', '.join(map(repr, ADAPTIVE_KERNELS))} (scheme = 'asph' sets "
                         "the cubic spline)")
    if k["self_term"] not in ("auto", "include"):
        raise SceneError(f"{source}: [kernel] smoothing = 'adaptive' with self_term = "
                         f"{k['self_term']!r}: rho h^d = m eta^d is solved with the self "
                         "term included; use self_term = 'auto' or 'include'")
    w0 = float(KERNELS[k["type"]](dim).w(np.zeros(1), 1.0)[0])
    eta_min = w0 ** (1.0 / dim)
    if not k["eta"] > eta_min:
        raise SceneError(f"{source}: [kernel] eta = {k['eta']!r}: with kernel {k['type']!r} "
                         f"in {dim}D eta must exceed {eta_min:.4g} (below it the self term "
                         "alone holds rho h^d > m eta^d and h has no solution); about 1.2 is "
                         "usual")
    if d["time"]["block_steps"]:
        raise SceneError(f"{source}: [kernel] smoothing = 'adaptive' with [time] block_steps "
                         "= true: adaptive h runs with one global time step; set "
                         "time.block_steps = false")
    if d["physics"]["viscosity"] != "none":
        # its pair terms take particle i's h: under adaptive h the pair force would not
        # be antisymmetric (momentum off by 0.5 % of the force scale on a 0.4 dx jittered
        # lattice, docs/method.md)
        raise SceneError(f"{source}: [kernel] smoothing = 'adaptive' with [physics] viscosity "
                         f"= {d['physics']['viscosity']!r}: the physical viscosity runs with "
                         "constant h only (its pair terms are not symmetrised in h); use a "
                         "constant-h scheme (sph, gasper) or set physics.viscosity = 'none'")


def _switch_checks(d: dict, source: str) -> None:
    """The viscosity switch and conduction: what they need to run."""
    ph = d["physics"]
    if ph["av_switch"] != "none":
        if ph["artificial_viscosity"] == "none":
            raise SceneError(f"{source}: [physics] av_switch = {ph['av_switch']!r} with "
                             "artificial_viscosity = 'none': a switch needs a viscosity to "
                             "switch; set artificial_viscosity = 'monaghan'")
        if not ph["alpha_min"] <= ph["alpha"]:
            raise SceneError(f"{source}: [physics] alpha_min = {ph['alpha_min']!r} exceeds "
                             f"alpha = {ph['alpha']!r} (the switch's ceiling): lower alpha_min")
    if (ph["av_switch"] != "none" or ph["conduction"] > 0) and d["time"]["block_steps"]:
        raise SceneError(f"{source}: [physics] av_switch / conduction with [time] block_steps "
                         "= true: they run with one global time step; set "
                         "time.block_steps = false")


def _cap_checks(d: dict, source: str) -> None:
    """The neighbour cap runs with the constant-h hydro loops only."""
    cap = d["kernel"]["neighbour_cap"]
    if not cap:
        return
    ph = d["physics"]
    clashes = [(d["kernel"]["smoothing"] == "adaptive", "kernel.smoothing = 'adaptive'"),
               (ph["av_switch"] != "none", f"physics.av_switch = {ph['av_switch']!r}"),
               (ph["conduction"] > 0, "physics.conduction > 0"),
               (ph["viscosity"] != "none", f"physics.viscosity = {ph['viscosity']!r}"),
               (d["time"]["block_steps"], "time.block_steps = true")]
    for clash, what in clashes:
        if clash:
            raise SceneError(f"{source}: [kernel] neighbour_cap = {cap} with {what}: the cap "
                             "runs with constant h, the constant-alpha viscosity, no physical "
                             "viscosity and one global time step; drop one of the two")


def _fast_checks(d: dict, source: str) -> None:
    """The fast mode replaces the constant-h density and force loops only."""
    if d["parallel"]["reproducibility"] != "fast":
        return
    ph = d["physics"]
    clashes = [(d["kernel"]["smoothing"] == "adaptive", "kernel.smoothing = 'adaptive'"),
               (d["kernel"]["neighbour_cap"] > 0, "kernel.neighbour_cap > 0"),
               (ph["av_switch"] != "none", f"physics.av_switch = {ph['av_switch']!r}"),
               (ph["conduction"] > 0, "physics.conduction > 0"),
               (d["time"]["block_steps"], "time.block_steps = true")]
    for clash, what in clashes:
        if clash:
            raise SceneError(f"{source}: [parallel] reproducibility = 'fast' with {what}: the "
                             "fast mode runs the constant-h, constant-alpha loops with one "
                             "global time step; set parallel.reproducibility = 'bitwise' or "
                             "drop the other setting")


def _resolve_self_term(d: dict) -> None:
    """Make ``[kernel] self_term = "auto"`` concrete, so that the resolved scene (written
    into every snapshot and checkpoint) names the density form the run uses.

    The compact kernels and the Gaussian include their self term.  GASPHER gets the
    form that reads a uniform gas best among those the scene allows (docs/method.md):
    the Shepard normalisation; the volume self term where Shepard cannot run (a
    cutoff below 4 h, where the cubic spline's volumes at 2 h do not fit, block time
    steps, a neighbour cap, the printed normalisation in 2D/3D); the paper's exclusion
    with the printed 1D normalisation, whose kernel neither correction assumes.
    """
    k = d["kernel"]
    if k["self_term"] != "auto":
        return
    if k["type"] != "gasper":
        k["self_term"] = "include"
    elif k["normalisation"] == "printed" and d["scene"]["dimension"] == 1:
        k["self_term"] = "exclude"
    elif k["cutoff"] < 4.0 or d["time"]["block_steps"] or k["neighbour_cap"] \
            or k["normalisation"] == "printed":
        k["self_term"] = "volume"
    else:
        k["self_term"] = "shepard"


#: what ``self_term = "auto"`` meant for GASPHER in scenes stored before it was made
#: concrete at resolution (psph 0.x up to 2026-12-13): the paper's exclusion of j = i
LEGACY_GASPHER_AUTO = "exclude"


def stored_scene(scene_text: str) -> dict:
    """The raw scene of a snapshot or checkpoint, with the meaning it had when written.

    Scenes resolved before ``self_term = "auto"`` was made concrete store "auto",
    which for GASPHER meant the paper's form; a resumed run must keep it.
    """
    raw = tomllib.loads(scene_text)
    kernel = raw.get("kernel", {})
    if kernel.get("type", "gasper") == "gasper" and kernel.get("self_term", "auto") == "auto":
        kernel["self_term"] = LEGACY_GASPHER_AUTO
        raw["kernel"] = kernel
    return raw


def _cross_checks(d: dict, source: str) -> None:
    _resolve_self_term(d)
    _unstable_checks(d, source)
    dim = d["scene"]["dimension"]
    _adaptive_checks(d, source)
    _switch_checks(d, source)
    _cap_checks(d, source)
    _fast_checks(d, source)
    axes = ("x", "y", "z")[:dim]
    for a in d["boundaries"]["periodic"]:
        if a not in axes:
            raise SceneError(f"{source}: [boundaries] periodic = {d['boundaries']['periodic']!r}: "
                             f"entries must be axis names among {list(axes)} for a {dim}D scene")
    st = d["kernel"]["self_term"]
    if st in ("volume", "shepard") and d["kernel"]["type"] != "gasper":
        raise SceneError(f"{source}: [kernel] self_term = {st!r} is a GASPHER density "
                         f"correction; kernel type {d['kernel']['type']!r} includes its self term "
                         "already (use 'auto')")
    if st == "shepard":
        k = d["kernel"]
        clashes = [(k["cutoff"] < 4.0, f"cutoff = {k['cutoff']:g} (the volumes come from "
                    "the cubic spline at 2 h, whose support is 4 h: set kernel.cutoff >= 4)"),
                   (k["normalisation"] != "unit", "normalisation = 'printed'"),
                   (d["time"]["block_steps"], "time.block_steps = true")]
        for clash, what in clashes:
            if clash:
                raise SceneError(f"{source}: [kernel] self_term = 'shepard' with {what}: use "
                                 "self_term = 'volume', or drop the other setting")
    if d["kernel"]["self_term"] == "volume" and d["kernel"]["normalisation"] == "printed" \
            and dim == 1:
        # the volume self term adds erf(R/h) of a unit-weight kernel; the printed 1D
        # kernel weighs 2, so the density would be neither the printed nor the unit one
        raise SceneError(f"{source}: [kernel] self_term = 'volume' needs normalisation = "
                         "'unit': the volume self term assumes a kernel of unit integral and "
                         "the printed 1D GASPHER kernel integrates to 2")
    sc = d["scene"]
    if sc["snapshot_interval"] > 0 and sc["end_time"] / sc["snapshot_interval"] > MAX_SNAPSHOTS:
        raise SceneError(f"{source}: [scene] snapshot_interval = {sc['snapshot_interval']!r} "
                         f"with end_time = {sc['end_time']!r} would write "
                         f"{sc['end_time'] / sc['snapshot_interval']:.3g} snapshots (more than "
                         f"{MAX_SNAPSHOTS}): raise snapshot_interval to at least "
                         f"{sc['end_time'] / MAX_SNAPSHOTS:.3g} (0: first and last only)")
    if d["kernel"]["type"] == "gasper" and d["kernel"]["self_term"] == "include" and dim > 1:
        raise SceneError(f"{source}: [kernel] self_term = 'include': the GASPHER kernel is "
                         "singular at r = 0 in 2D/3D; use 'auto' or 'exclude'")


#: a binary whose mass ratio lies outside [1 / this, this] is refused (L1 within 1e-9 of a star)
MASS_RATIO_MAX = 1e12

#: a cone of injectors whose lattice may hold more points than this (injector_bound, about
#: 4x the true count in 3D) is refused at validation: cone_points would take minutes
MAX_INJECTORS = 10_000_000


def injector_bound(aperture_deg: float, length: float, spacing: float, dim: int) -> float:
    """An upper bound on the points of :func:`psph.boundaries.injection.cone_points`."""
    if not length / spacing <= MAX_INJECTORS:
        return math.inf  # no floor(inf), no float power to overflow
    layers = max(math.floor(length / spacing + 1e-9), 1)
    across = 2.0 * math.floor(layers * math.tan(math.radians(aperture_deg) / 2.0) + 1e-9) + 1.0
    return layers * across ** (dim - 1)


def kernel_radius(d: dict) -> float:
    """The interaction radius of a scene dict's kernel: support h (2 h cubic, cutoff h else)."""
    k = d["kernel"]
    return KERNELS[k["type"]](d["scene"]["dimension"], k["cutoff"]).support * k["h"]


def _unstable_checks(d: dict, source: str) -> None:
    """Combinations that diverge, refused before they spend an allocation (docs/stability.md).

    The Flebbe stress with GASPHER's Shepard density (``scheme = "gasper"``):
    GASPHER's gradient is singular at r -> 0, and with the Shepard density the
    stress of the closest random pairs throws them apart; the quick ring's
    largest acceleration grows tenfold per step from the first step and its
    energy error passes 1 at step 6.  The same ring with the excluded
    (``gasper_paper``) or volume self term, or with the direct form, does not
    grow (docs/stability.md gives the figures).
    """
    ph, k = d["physics"], d["kernel"]
    viscous = ph["viscosity"] == "constant" or (ph["viscosity"] == "shakura_sunyaev"
                                                 and ph["alpha_ss"] > 0)
    if viscous and ph["viscosity_form"] == "flebbe" and k["type"] == "gasper" \
            and k["self_term"] == "shepard":
        raise SceneError(f"{source}: [physics] viscosity_form = 'flebbe' with kernel type "
                         "'gasper' and self_term 'shepard' (scheme 'gasper') diverges: "
                         "GASPHER's singular gradient and the Shepard density throw close "
                         "pairs apart; set physics.viscosity_form = 'direct', or "
                         "kernel.self_term = 'volume' (or kernel.scheme = 'gasper_paper' or "
                         "'sph') for the Flebbe stress")


def _disc_checks(d: dict, source: str) -> None:
    """Open boundaries, gravity and viscosity settings that cannot work together."""
    g, b, inj, ph = d["gravity"], d["boundaries"], d["injection"], d["physics"]
    dim = d["scene"]["dimension"]
    if g["kind"] != "none" and dim == 1:
        raise SceneError(f"{source}: [gravity] kind = {g['kind']!r} needs dimension 2 or 3")
    if ph["viscosity"] == "constant" and not ph["nu"] > 0:
        raise SceneError(f"{source}: [physics] viscosity = 'constant' needs nu > 0 "
                         f"(got nu = {ph['nu']!r})")
    if ph["viscosity"] == "shakura_sunyaev" and g["kind"] == "none":
        raise SceneError(f"{source}: [physics] viscosity = 'shakura_sunyaev' needs a central "
                         "mass for H = c_s / Omega_K: set [gravity] kind = 'binary' or 'point_mass'")
    thermal = [(d["eos"]["type"] == "locally_isothermal", "[eos] type = 'locally_isothermal'"),
               (d["cooling"]["kind"] != "none", f"[cooling] kind = {d['cooling']['kind']!r}")]
    for on, what in thermal:
        if on and g["kind"] == "none":
            raise SceneError(f"{source}: {what} needs a central mass for its profile and "
                             "Omega_K: set [gravity] kind = 'binary' or 'point_mass'")
        if on and d["time"]["block_steps"]:
            raise SceneError(f"{source}: {what} with [time] block_steps = true: the disc "
                             "thermodynamics runs with one global time step; set "
                             "time.block_steps = false")
        for sec in ("eos", "cooling"):
            if on and d[sec]["centre"] == "binary" and g["kind"] != "binary" \
                    and what.startswith(f"[{sec}]"):
                raise SceneError(f"{source}: [{sec}] centre = 'binary' needs [gravity] kind "
                                 "= 'binary'; use centre = 'primary'")
    if d["cooling"]["kind"] != "none" and d["eos"]["type"] != "ideal":
        raise SceneError(f"{source}: [cooling] kind = {d['cooling']['kind']!r} with [eos] type "
                         f"= {d['eos']['type']!r}: cooling acts on an ideal gas's internal "
                         "energy; set eos.type = 'ideal' (or cooling.kind = 'none': the "
                         "locally isothermal gas is cooling's beta -> 0 limit)")
    if inj["enabled"] and g["kind"] != "binary":
        raise SceneError(f"{source}: [injection] enabled = true needs [gravity] kind = 'binary' "
                         "(the injectors sit at L1)")
    if b["outer_radius"] and b["accretion_radius"] >= b["outer_radius"]:
        raise SceneError(f"{source}: [boundaries] accretion_radius = {b['accretion_radius']!r} "
                         f"must be < outer_radius = {b['outer_radius']!r}")
    if g["kind"] != "binary":
        return
    from psph.physics.gravity import lagrange_l1, roche_potential

    ratio = g["m1"] / g["m2"]
    if not (MASS_RATIO_MAX ** -1 <= ratio <= MASS_RATIO_MAX and math.isfinite(g["m1"] + g["m2"])):
        # L1 is then closer to a star than the root finder's bracket (1e-9 of the separation)
        raise SceneError(f"{source}: [gravity] m1 = {g['m1']!r}, m2 = {g['m2']!r}: the mass ratio "
                         f"m1/m2 = {ratio:.3g} must be within [{MASS_RATIO_MAX ** -1:g}, "
                         f"{MASS_RATIO_MAX:g}] and m1 + m2 finite")
    m1 = g["m1"] / (g["m1"] + g["m2"])
    x_l1 = lagrange_l1(m1)
    if b["accretion_radius"] >= x_l1:
        raise SceneError(f"{source}: [boundaries] accretion_radius = {b['accretion_radius']!r}: "
                         f"must be in [0, {x_l1:.4g}) (inside the primary's Roche lobe, which "
                         f"reaches L1 at x = {x_l1:.4g} for m1/m2 = {g['m1'] / g['m2']:.4g})")
    if b["outer_radius"] >= 1.0:
        raise SceneError(f"{source}: [boundaries] outer_radius = {b['outer_radius']!r}: must be "
                         "in (0, 1): the secondary sits at distance 1 (the separation) from the "
                         "primary")
    if inj["enabled"] and inj["mode"] == "rate":
        if inj["offset"] * inj["spacing"] * d["kernel"]["h"] >= x_l1 - b["accretion_radius"]:
            raise SceneError(f"{source}: [injection] offset = {inj['offset']!r} spacings puts "
                             "the stream's start beyond the accretion sphere; lower it")
    elif inj["enabled"]:
        from psph.boundaries.injection import cone_points

        if inj["length"] >= x_l1 - b["accretion_radius"]:
            raise SceneError(f"{source}: [injection] length = {inj['length']!r}: must be < "
                             f"{x_l1 - b['accretion_radius']:.4g} (from L1 at x = {x_l1:.4g} to "
                             "the accretion sphere)")
        spacing = inj["spacing"] * d["kernel"]["h"]
        n_bound = injector_bound(inj["aperture"], inj["length"], spacing, dim)
        if n_bound > MAX_INJECTORS:
            # cone_points is a Python loop over the cone's lattice: minutes, then memory
            raise SceneError(f"{source}: [injection] length = {inj['length']!r} with spacing = "
                             f"{inj['spacing']!r} h (kernel.h = {d['kernel']['h']!r}) puts up "
                             f"to {n_bound:.3g} injectors in the cone (more than "
                             f"{MAX_INJECTORS:g}): raise kernel.h or injection.spacing, or "
                             "shorten injection.length")
        pts = cone_points((x_l1, 0.0, 0.0), inj["aperture"], inj["length"], spacing, dim)
        phi_l1 = float(roche_potential(np.array([[x_l1, 0.0, 0.0]]), m1)[0])
        if len(pts) and roche_potential(pts, m1).max() > phi_l1:
            raise SceneError(f"{source}: [injection] aperture = {inj['aperture']!r}, length = "
                             f"{inj['length']!r}: the cone of injectors reaches outside the "
                             "primary's Roche lobe (Phi_eff above its value at L1); use a "
                             "smaller aperture or length")


def load_scene(path, preset: str | None = None, overrides=()) -> Scene:
    """Read, apply a preset and ``--set`` overrides, validate.

    Parameters
    ----------
    path : str or path-like
        The TOML scene file.
    preset : str, optional
        Name of a ``[presets.NAME]`` table to apply.
    overrides : iterable of str
        ``section.key=value`` assignments, applied after the preset.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise SceneError(f"scene file {path!r} not found (give the path to a .toml scene, "
                         "e.g. jobs/sod_a.toml)")
    try:
        with open(path, "rb") as f:
            raw = tomllib.load(f)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{path}: not valid TOML ({exc})") from None
    return resolve(raw, path, preset, overrides)


def _merge_layer(raw: dict, layer: dict) -> dict:
    """Merge a preset or ``--set`` layer; a layer that names a scheme drops the
    scheme's keys set below it (the file, an earlier layer), so that
    ``--set kernel.scheme=sph`` runs SPH on a scene whose file says type = "gasper".
    Keys the layer sets itself, or later layers set, still override the scheme."""
    kernel = layer.get("kernel")
    if isinstance(kernel, dict) and "scheme" in kernel and isinstance(raw.get("kernel"), dict):
        raw = dict(raw)
        raw["kernel"] = {k: v for k, v in raw["kernel"].items() if k not in SCHEME_KEYS}
    return deep_merge(raw, layer)


def resolve(raw: dict, source: str = "<scene>", preset=None, overrides=()) -> Scene:
    """Apply a preset and overrides to a raw scene dict and validate it."""
    presets = raw.get("presets", {})
    if preset is not None:
        if preset not in presets:
            names = ", ".join(presets) or "none defined"
            raise SceneError(f"{source}: no preset {preset!r} (presets: {names})")
        raw = _merge_layer(raw, presets[preset])
    for text in overrides:
        raw = _merge_layer(raw, parse_assignment(text))
    raw = {k: v for k, v in raw.items() if k != "presets"}
    return validate(raw, source)
