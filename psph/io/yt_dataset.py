"""A psph snapshot as a yt dataset: :func:`to_yt` (docs/analysis.md, "yt").

yt's own HDF5 frontends do not open psph's files (its SWIFT frontend wants
SWIFT's run-time metadata, and its Gadget one takes the file for Gadget and
fails on the box), so the snapshot is read with
:func:`psph.io.snapshot.read_snapshot` and handed to yt's generic particle
loader, ``yt.load_particles``, as an SPH particle type ``"io"``: positions,
velocities, masses, densities, smoothing lengths, internal energies,
pressures and ids in code units, with the snapshot's ``/Units`` as yt's code
units.  yt then derives its ``("gas", ...)`` fields by SPH smoothing, so that
``yt.ProjectionPlot(ds, "z", ("gas", "density"))`` is the surface density.

yt's smoothing length is the kernel's support radius (its kernels vanish at
r = smoothing_length), psph's is h with a support of ``support`` h: the
smoothing lengths handed to yt are ``support * h``.  The compact kernels have
the same shape in yt (cubic, quintic, Wendland C2 and C4, 3D); the Gaussian
and GASPHER kernels have no yt counterpart and are smoothed with yt's cubic
spline of the same second moment (:func:`yt_kernel`).  yt weighs each
particle by m / rho, so a particle of density 0 (one without neighbours when
the kernel's self term is excluded) is handed to yt with rho = m / H^3, H
its yt smoothing length, the order of its own kernel's density; a density
projection, sum m W, does not depend on it.
"""
from __future__ import annotations

import os

import numpy as np

from psph.io.snapshot import SnapshotError, read_snapshot

#: psph kernel -> yt kernel of the same 3D shape (yt's support = psph's support * h)
YT_KERNELS = {"cubic": "cubic", "quintic": "quintic", "wendland_c2": "wendland2",
              "wendland_c4": "wendland4"}


def _cubic_shape(x):
    """yt's cubic spline shape on [0, 1] (unnormalised): support 1."""
    x = np.asarray(x, dtype=float)
    return np.where(x <= 0.5, 1 - 6 * x * x * (1 - x), np.where(x < 1, 2 * (1 - x) ** 3, 0.0))


def _axis_variance(r, w):
    """Per-axis second moment <x^2> = <r^2> / 3 of a 3D radial kernel sampled at r."""
    return float(np.trapezoid(w * r ** 4, r) / (3.0 * np.trapezoid(w * r ** 2, r)))


def yt_kernel(kernel_section: dict) -> tuple[str, float]:
    """(yt kernel name, yt smoothing length over psph's h) for a scene's ``[kernel]``.

    A compact kernel maps to yt's kernel of the same shape, its support in
    units of h being the factor.  A Gaussian or GASPHER kernel (truncated at
    ``cutoff`` h) maps to yt's cubic spline whose support gives the same
    per-axis second moment, the nearest compact stand-in for yt's
    smoothing; the factor is computed from psph's own kernel.
    """
    from psph.kernels import get_kernel

    name = kernel_section.get("type", "cubic")
    spec = get_kernel(name, 3, float(kernel_section.get("cutoff", 4.0)),
                      kernel_section.get("normalisation", "unit"))
    if name in YT_KERNELS:
        return YT_KERNELS[name], float(spec.support)
    r = np.linspace(0.0, spec.support, 20001)[1:]  # GASPHER's W divides by r at 0
    x = np.linspace(0.0, 1.0, 20001)
    ratio = _axis_variance(r, np.asarray(spec.w(r, 1.0))) / _axis_variance(x, _cubic_shape(x))
    return "cubic", float(np.sqrt(ratio))


def to_yt(path, bbox=None):
    """Load a 3D psph snapshot into yt (``yt.load_particles``); returns the dataset.

    Parameters
    ----------
    path : str
        A ``snapshot_NNNN.h5`` written by psph.
    bbox : (3, 2) array, optional
        The domain in code units.  Default: the scene's box (``/Header``
        ``BoxLow`` and ``BoxSize``; a disc scene's [-0.6, 0.6]^3 about the
        primary), on non-periodic axes widened where a particle's kernel
        support reaches past it; in a file without ``BoxLow``, the particles'
        extent widened by the largest smoothing length handed to yt.

    Raises
    ------
    SnapshotError
        A file that is not a psph snapshot, or a 1D or 2D one.
    ImportError
        yt is missing (``pip install -e '.[analysis]'``; jobs/setup.sh installs it).
    """
    snap = read_snapshot(path)
    if snap.dimension != 3:
        raise SnapshotError(f"{snap.path!r} is a {snap.dimension}D snapshot: psph.io.to_yt loads "
                            "3D snapshots only (read 1D and 2D ones with "
                            "psph.io.snapshot.read_snapshot)")
    try:
        import yt
    except ImportError as exc:
        raise ImportError("psph.io.to_yt needs yt: pip install -e '.[analysis]' "
                          "(jobs/setup.sh installs it)") from exc
    from psph.units import snapshot_units

    scene = snap.scene
    units = snap.units or snapshot_units(scene)
    kernel_name, factor = yt_kernel(scene.get("kernel", {}))
    pos, vel = snap["position"], snap["velocity"]
    hsml = factor * snap["smoothing_length"]
    data = {("io", f"particle_position_{a}"): (pos[:, i], "code_length") for i, a in enumerate("xyz")}
    data.update({("io", f"particle_velocity_{a}"): (vel[:, i], "code_velocity")
                 for i, a in enumerate("xyz")})
    data[("io", "particle_mass")] = (snap["mass"], "code_mass")
    # yt's SPH smoothing weighs by m / rho: a particle without neighbours (density 0 when
    # the kernel's self term is excluded) would make every pixel it covers NaN
    rho = snap["density"]
    lonely = rho <= 0
    if lonely.any():
        rho = rho.copy()
        rho[lonely] = snap["mass"][lonely] / hsml[lonely] ** 3
    data[("io", "density")] = (rho, "code_mass/code_length**3")
    data[("io", "smoothing_length")] = (hsml, "code_length")
    data[("io", "particle_index")] = (snap["ids"].astype(np.int64), "")
    if "internal_energy" in snap.fields:
        data[("io", "specific_thermal_energy")] = (snap["internal_energy"], "code_velocity**2")
    if "pressure" in snap.fields:
        data[("io", "pressure")] = (snap["pressure"], "code_mass/(code_length*code_time**2)")
    periodic = [a in scene.get("boundaries", {}).get("periodic", []) for a in "xyz"]
    if bbox is None:
        low = np.min(pos, axis=0) - hsml.max()
        high = np.max(pos, axis=0) + hsml.max()
        if snap.box_low is not None:  # the scene's box, widened to the particles' supports
            box_low, box_high = snap.box_low, snap.box_low + snap.box_size
            low = np.where(periodic, box_low, np.minimum(low, box_low))
            high = np.where(periodic, box_high, np.maximum(high, box_high))
        bbox = np.column_stack([low, high])
    length, mass, time = units["length"], units["mass"], units["time"]
    ds = yt.load_particles(
        data, length_unit=(length, "cm"), mass_unit=(mass, "g"), time_unit=(time, "s"),
        velocity_unit=(length / time, "cm/s"), bbox=np.asarray(bbox, dtype=float),
        sim_time=snap.time, periodicity=tuple(periodic),
        dataset_name=os.path.splitext(os.path.basename(snap.path))[0],
        parameters={"psph_unit_system": units.get("system", ""), "psph_step": snap.step,
                    "psph_kernel": scene.get("kernel", {}).get("type", "")})
    ds.kernel_name = kernel_name  # yt's SPH smoothing (projections, slices) reads this
    ds.gamma = float(scene.get("eos", {}).get("gamma", ds.gamma))
    return ds
