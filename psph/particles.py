"""Structure-of-arrays particle store.

Each field is one contiguous numpy array; vectors are always stored with
three components (unused ones zero in 1D/2D) so the Numba loops have one
memory layout for every dimension.  Only the fields a scene needs exist
("model only what a scene requires"): a field is created by :meth:`add_field`
when the physics list asks for it.  Rows ``[0, n)`` are the particles this
rank owns; capacity beyond ``n`` lets injection grow the set without a copy
per new particle.
"""
from __future__ import annotations

import numpy as np

#: field name -> (dtype, components)
FIELD_TYPES = {
    "position": (np.float64, 3),
    "velocity": (np.float64, 3),
    "acceleration": (np.float64, 3),
    "mass": (np.float64, 1),
    "internal_energy": (np.float64, 1),
    "du_dt": (np.float64, 1),
    "smoothing_length": (np.float64, 1),
    "density": (np.float64, 1),
    "pressure": (np.float64, 1),
    "sound_speed": (np.float64, 1),
    "signal_speed": (np.float64, 1),
    "neighbours": (np.int64, 1),
    "ids": (np.int64, 1),
    "fixed": (np.bool_, 1),
    # physical viscosity (psph.physics.viscosity): dv^a/dx^b row-major, the
    # stress sigma / rho^2 as (xx, yy, zz, xy, xz, yz), the kinematic viscosity
    "velocity_gradient": (np.float64, 9),
    "viscous_stress": (np.float64, 6),
    "kinematic_viscosity": (np.float64, 1),
    # the central form's sampling moment c_i (psph.physics.viscosity.sampling_moment)
    "viscous_moment": (np.float64, 1),
    # block time steps (psph.blocksteps): level, the ticks where the particle's
    # step began and ends, its own time-step limit, its neighbours' finest level
    "time_level": (np.int64, 1),
    "tick_start": (np.int64, 1),
    "tick_end": (np.int64, 1),
    "dt_limit": (np.float64, 1),
    "neighbour_level": (np.int64, 1),
    "density_rate": (np.float64, 1),
    # adaptive h, grad-h form (psph.physics.asph): Omega_i of eq. A22
    "omega": (np.float64, 1),
    # artificial-viscosity switch (Morris & Monaghan 1997): alpha_i and d alpha_i / dt
    "av_alpha": (np.float64, 1),
    "av_alpha_rate": (np.float64, 1),
    # Cullen & Dehnen (2010) switch: div v of the last force evaluation
    "div_v": (np.float64, 1),
    # disc thermodynamics (psph.physics.thermal): the hydro and viscosity heating du/dt
    # of the last force evaluation, which the locally isothermal gas or cooling acts on
    "heating": (np.float64, 1),
}

#: fields every run has
BASE_FIELDS = ("position", "velocity", "acceleration", "mass", "internal_energy", "du_dt",
               "smoothing_length", "density", "pressure", "sound_speed", "signal_speed",
               "neighbours", "ids", "fixed")


class ParticleStore:
    """The particles one rank owns, one numpy array per field.

    Parameters
    ----------
    n : int
        Number of particles.
    fields : iterable of str
        Field names (keys of ``FIELD_TYPES``); defaults to ``BASE_FIELDS``.
    capacity : int, optional
        Rows to allocate (>= n); defaults to n.
    """

    def __init__(self, n: int, fields=BASE_FIELDS, capacity: int | None = None):
        self.n = int(n)
        self._capacity = max(int(capacity or n), self.n)
        self._data: dict[str, np.ndarray] = {}
        for name in fields:
            self.add_field(name)

    @classmethod
    def from_arrays(cls, arrays: dict, fields=BASE_FIELDS) -> "ParticleStore":
        """A store holding copies of ``arrays`` (field name -> rows)."""
        store = cls(len(arrays["ids"]), fields)
        for name, a in arrays.items():
            store.add_field(name)
            store[name] = a
        return store

    def add_field(self, name: str) -> None:
        """Create a zero-filled field (no-op if it exists)."""
        if name in self._data:
            return
        if name not in FIELD_TYPES:
            raise KeyError(f"unknown particle field {name!r}")
        dtype, ncomp = FIELD_TYPES[name]
        shape = (self._capacity, ncomp) if ncomp > 1 else (self._capacity,)
        self._data[name] = np.zeros(shape, dtype=dtype)

    def has(self, name: str) -> bool:
        return name in self._data

    @property
    def field_names(self):
        return tuple(self._data)

    def active(self, name: str) -> np.ndarray:
        """View of the owned rows of a field."""
        return self._data[name][: self.n]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.active(name)

    def __setitem__(self, name: str, value) -> None:
        self.active(name)[...] = value

    def resize(self, n: int) -> None:
        """Set the particle count, growing capacity geometrically when needed."""
        if n > self._capacity:
            cap = max(n, int(self._capacity * 1.5) + 16)
            for name, a in self._data.items():
                new = np.zeros((cap,) + a.shape[1:], dtype=a.dtype)
                new[: self.n] = a[: self.n]
                self._data[name] = new
            self._capacity = cap
        self.n = int(n)

    def replace(self, arrays: dict) -> None:
        """Replace the owned set by new arrays (e.g. after migration)."""
        n = len(next(iter(arrays.values()))) if arrays else 0
        self.n = 0
        self.resize(n)
        for name, a in arrays.items():
            self._data[name][:n] = a

    def remove(self, mask) -> int:
        """Drop the owned rows where ``mask`` is true (order of the rest kept); returns how many."""
        mask = np.asarray(mask, dtype=bool)
        k = int(mask.sum())
        if k:
            keep = ~mask
            m = self.n - k
            for name, a in self._data.items():
                a[:m] = a[: self.n][keep]
            self.n = m
        return k

    def append(self, arrays: dict) -> None:
        """Add rows after the owned ones; fields not given are zero."""
        k = len(arrays["ids"])
        if not k:
            return
        n0 = self.n
        self.resize(n0 + k)
        for name, a in self._data.items():
            a[n0:n0 + k] = arrays[name] if name in arrays else 0

    def take(self, index) -> dict:
        """Copies of every field's rows ``index`` (for sends and reordering)."""
        return {name: a[: self.n][index] for name, a in self._data.items()}

    def reorder(self, order) -> None:
        """Permute the owned rows (e.g. to sort by id or by cell)."""
        for name, a in self._data.items():
            a[: self.n] = a[: self.n][order]
