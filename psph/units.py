"""Code units of a close binary, and the conversions a disc scene needs (docs/architecture.md section 3).

Code units: G (M1 + M2) = 1, separation d = 1, so the orbital angular
velocity is 1 and the period 2 pi.  The gas does not self-gravitate, so its
density scale is free: rho0 is the density at L1 (the paper's 1e-9 g/cm^3),
and the gas mass unit is rho0 d^3.

    velocity        v0 = sqrt(G (M1 + M2) / d)
    time            d / v0
    specific energy v0^2
    temperature     T0 = (gamma - 1) v0^2 m_p / k_B   (u = T / T0, mean molecular weight 1)
    mass rate       rho0 d^2 v0  (the paper's rho0 h^3 d^2 v0 per particle of mass h^3)
"""
from __future__ import annotations

import math
from dataclasses import dataclass

#: cgs constants (CODATA 2018; solar mass IAU nominal G M / G)
G_CGS = 6.67430e-8
MSUN_G = 1.98841e33
M_PROTON_G = 1.67262192e-24
K_BOLTZMANN = 1.380649e-16
KM_S = 1.0e5


@dataclass(frozen=True)
class BinaryUnits:
    """The cgs value of each code unit for a binary of masses m1, m2 (solar) at d (cm)."""

    m1_msun: float
    m2_msun: float
    separation_cm: float
    density_cgs: float
    gamma: float

    @property
    def velocity(self) -> float:
        """v0 in cm/s."""
        return math.sqrt(G_CGS * (self.m1_msun + self.m2_msun) * MSUN_G / self.separation_cm)

    @property
    def time(self) -> float:
        """d / v0 in s (the orbital period is 2 pi of these)."""
        return self.separation_cm / self.velocity

    @property
    def length(self) -> float:
        return self.separation_cm

    @property
    def mass(self) -> float:
        """Gas mass unit rho0 d^3 in g."""
        return self.density_cgs * self.separation_cm ** 3

    @property
    def temperature(self) -> float:
        """T0 = (gamma - 1) v0^2 m_p / k_B in K: u = T / T0."""
        return (self.gamma - 1.0) * self.velocity ** 2 * M_PROTON_G / K_BOLTZMANN

    @property
    def mass_rate(self) -> float:
        """g/s per code unit of mass per code unit of time (rho0 d^2 v0)."""
        return self.mass / self.time

    @property
    def primary_mass(self) -> float:
        """M1 / (M1 + M2): the primary's mass in code units."""
        return self.m1_msun / (self.m1_msun + self.m2_msun)

    def speed_code(self, km_s: float) -> float:
        return km_s * KM_S / self.velocity

    def u_code(self, temperature_k: float) -> float:
        return temperature_k / self.temperature

    def temperature_k(self, u_code):
        return u_code * self.temperature

    def cgs(self) -> dict:
        """The five SWIFT snapshot units (mass, length, time, current, temperature) in cgs.

        The temperature unit is T0: a code temperature of 1 (u = 1 in units
        of v0^2) is T0 kelvin.  psph stores no temperature dataset, so no
        reader applies it; it is there so that the file says what u means.
        """
        return {"system": "binary", "mass": self.mass, "length": self.length,
                "time": self.time, "current": 1.0, "temperature": self.temperature}

    @classmethod
    def from_scene(cls, scene) -> "BinaryUnits | None":
        """The units of a scene with ``[gravity] kind = "binary"`` (Scene or dict); else None."""
        d = scene.to_dict() if hasattr(scene, "to_dict") else scene
        g = d.get("gravity", {})
        if g.get("kind") != "binary":
            return None
        return cls(float(g["m1"]), float(g["m2"]), float(g["separation"]),
                   float(d.get("injection", {}).get("density", 1e-9)),
                   float(d.get("eos", {}).get("gamma", 5.0 / 3.0)))


def describe_units(scene) -> str:
    """The physical inputs of a binary scene and their code values (run summaries); else ''."""
    units = BinaryUnits.from_scene(scene)
    if units is None:
        return ""
    d = scene.to_dict() if hasattr(scene, "to_dict") else scene
    inj = d.get("injection", {})
    h = d["kernel"]["h"]
    lines = [
        f"  units: M1 = {units.m1_msun:g} Msun, M2 = {units.m2_msun:g} Msun, d = "
        f"{units.separation_cm:g} cm -> v0 = {units.velocity / KM_S:.4g} km/s, time unit "
        f"{units.time:.4g} s (period {2 * math.pi * units.time / 3600:.4g} h), T0 = "
        f"{units.temperature:.4g} K, rho0 = {units.density_cgs:g} g/cm^3, "
        f"mass rate unit {units.mass_rate:.4g} g/s"]
    if inj.get("enabled"):
        m = (inj["spacing"] * h) ** int(d["scene"]["dimension"])
        lines.append(
            f"  injection: {inj['velocity']:g} km/s = {units.speed_code(inj['velocity']):.4g}, "
            f"{inj['temperature']:g} K = u {units.u_code(inj['temperature']):.4g}, particle "
            f"mass {m:.4g} = {m * units.mass:.4g} g")
        if inj.get("mode") == "rate":
            rate = inj["mass_rate"] / units.mass_rate
            lines.append(f"  stream: {inj['mass_rate']:g} g/s = {rate:.4g} (code), "
                         f"{rate / m:.4g} particles per time unit "
                         f"({2 * math.pi * rate / m:.4g} per orbit), width "
                         f"{inj['stream_width']:g}")
    for sec, what in (("eos", "locally isothermal"), ("cooling", "beta cooling")):
        s = d.get(sec, {})
        on = s.get("type") == "locally_isothermal" if sec == "eos" else s.get("kind") == "beta"
        if on and "aspect_ratio" in s:
            cs2 = s["aspect_ratio"] ** 2 * units.primary_mass / s["r0"]
            t_k = units.temperature_k(cs2 / (units.gamma - 1.0))
            extra = f", beta = {s['beta']:g}" if sec == "cooling" else ""
            lines.append(f"  {what}: H/R = {s['aspect_ratio']:g} at R = {s['r0']:g} "
                         f"(T = {t_k:.3g} K), c_s ~ R^-{s['q']:g} about the "
                         f"{s['centre']}{extra}")
    return "\n".join(lines)


#: the /Units values of a scene without a physical scale (shock tubes, boxes, lattices)
DIMENSIONLESS = {"system": "dimensionless", "mass": 1.0, "length": 1.0, "time": 1.0,
                 "current": 1.0, "temperature": 1.0}


def snapshot_units(scene) -> dict:
    """The unit system of a scene's snapshots: ``system`` and the five units in cgs.

    A binary scene (``[gravity] kind = "binary"``) is in :class:`BinaryUnits`:
    length d, mass rho0 d^3, time d / v0, temperature T0 (``system =
    "binary"``).  Every other scene has no physical scale: ``system =
    "dimensionless"`` and 1 for each unit, which readers that need a number
    (swiftsimio, yt) show as cm, g, s although the values are pure numbers.
    ``scene`` is a Scene, a dict, or TOML text ('' or None: dimensionless).
    """
    if isinstance(scene, str):
        import tomllib

        scene = tomllib.loads(scene) if scene else {}
    units = BinaryUnits.from_scene(scene if scene is not None else {})
    return units.cgs() if units is not None else dict(DIMENSIONLESS)


def describe_snapshot_units(units: dict) -> str:
    """One line for ``psph info``: the unit system and each unit's cgs value."""
    if units.get("system") == "dimensionless":
        return ("units: dimensionless (the scene has no physical scale; the /Units values of 1 "
                "are not cgs)")
    velocity = units["length"] / units["time"]
    return (f"units: {units.get('system', 'given')}: length {units['length']:.6g} cm, mass "
            f"{units['mass']:.6g} g, time {units['time']:.6g} s, velocity {velocity:.6g} cm/s, "
            f"temperature {units['temperature']:.6g} K")
