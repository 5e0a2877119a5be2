"""The initial density check: does the summation density read the setup's density?

After the first force evaluation, ``rho_i / (w rho_setup(x_i))`` for every moving
particle whose setup states a density (a setup module with
``initial_density(setup, position)``: the shock tubes, each particle's own initial
state; the lattice), w the kernel's weight (2 for eq. 8's printed 1D form, whose
densities are twice the physical ones; 1 otherwise).  Fixed (wall) particles
are left out; particles near free edges and the tubes' diaphragm are what the
5th-95th percentile band leaves out.  The median and the band come from two
levels of histograms summed over the ranks (no particle is gathered; the counts
add exactly, so the figures are the same on any rank count), within 1.3e-9 of
the exact order statistics (nearest rank) for ratios below 4.  A run whose
median or band edge is more than ``THRESHOLD`` off 1 says so at its start
(rank 0) and in its summary; ``density_check.txt`` in the run directory keeps
the line.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from psph.kernels import get_kernel

#: a run warns when rho / rho_setup is more than this far from 1
THRESHOLD = 0.05
#: the quantiles are found in histograms of BINS bins, first on [0, RANGE) (values
#: beyond are counted in the end bins), then inside the bin that holds the quantile
BINS = 40000
RANGE = 4.0
#: the file in the run directory that keeps the check's line
FILENAME = "density_check.txt"


def kernel_weight(scene) -> float:
    """The integral of the scene's kernel over space: 2 for GASPHER's printed 1D
    normalisation (eq. 8 as printed), 1 for every other kernel."""
    k = scene.kernel
    spec = get_kernel(k.type, scene.dim, k.cutoff, k.normalisation)
    return spec.norm / get_kernel(k.type, scene.dim, k.cutoff, "unit").norm


def describe_scheme(scene) -> str:
    k = scene.kernel
    kernel = f"kernel {k.type}, self_term {k.self_term!r}"
    return f"scheme {k.scheme!r} ({kernel})" if k.scheme != "none" else kernel


def suggested_fix(scene) -> str:
    k = scene.kernel
    if k.type == "gasper" and k.self_term in ("auto", "exclude"):
        return "use kernel.scheme = 'gasper' (the Shepard density) or kernel.self_term = 'shepard'"
    if k.type != "gasper" and k.self_term == "exclude":
        return "set kernel.self_term = 'auto' (the kernel's own self term)"
    fix = ("raise kernel.h against the particle spacing (docs/method.md gives each "
           "scheme's lattice density by h/dx)")
    if k.type == "gasper" and k.self_term == "volume":
        return fix + (", use kernel.self_term = 'shepard' (with kernel.cutoff >= 4 and the "
                      "global time step) or kernel.scheme = 'sph'")
    return fix + " or use kernel.scheme = 'sph'" if k.type == "gasper" else fix


@dataclass(frozen=True)
class DensityCheck:
    """rho / rho_setup after the first force evaluation, over the checked particles."""

    n: int
    median: float
    p5: float
    p95: float
    scheme: str
    fix: str

    @property
    def worst(self) -> float:
        """The band edge (or median) farthest from 1."""
        return max((self.p5, self.median, self.p95), key=lambda r: abs(r - 1.0))

    @property
    def off(self) -> bool:
        return abs(self.worst - 1.0) > THRESHOLD

    def warning(self) -> str:
        return (f"psph: warning: the initial summation density is {self.median:.4f} of the "
                f"setup's (median; worst {self.worst:.4f}, 5th-95th percentile "
                f"{self.p5:.4f}-{self.p95:.4f}) with {self.scheme}: more than "
                f"{THRESHOLD:.0%} off, so pressures and wave speeds are off too; {self.fix}")

    def line(self) -> str:
        verdict = (f"more than {THRESHOLD:.0%} off; {self.fix}" if self.off else
                   f"within {THRESHOLD:.0%}")
        return (f"initial density: rho / rho_setup median {self.median:.4f}, 5th-95th "
                f"percentile {self.p5:.4f}-{self.p95:.4f} over {self.n} particles with "
                f"{self.scheme}: {verdict}")


def initial_density_check(sim):
    """The check of ``sim``'s current densities against its setup (collective under MPI).

    Returns a :class:`DensityCheck`, or None when the setup states no density.
    """
    from psph.setups import SETUPS

    scene = sim.scene
    target_of = getattr(SETUPS[scene.setup.kind], "initial_density", None)
    if target_of is None:
        return None
    s = sim.store
    moving = ~s["fixed"]
    target = target_of(scene.setup, s["position"][moving]) * kernel_weight(scene)
    ratio = s["density"][moving] / target
    ratio = ratio[np.isfinite(ratio)]
    n = int(round(sim.domain.sum(np.array([float(ratio.size)]))[0]))
    if n == 0:
        return None
    median, p5, p95 = quantiles(ratio, (0.5, 0.05, 0.95), n, sim.domain)
    return DensityCheck(n, median, p5, p95,
                        describe_scheme(scene), suggested_fix(scene))


def quantiles(values, qs, n, domain):
    """Nearest-rank quantiles (the ceil(q n)-th smallest of the n values on all ranks),
    each to within RANGE / BINS^2 / 2, from two rounds of one reduction each."""
    rank = np.array([max(1, math.ceil(q * n)) for q in qs], dtype=float)
    lo = np.zeros(len(qs))
    below = np.zeros(len(qs))     # values in bins below the current range
    width = RANGE
    for level in range(2):
        width /= BINS
        counts = np.zeros((len(qs), BINS))
        for i in range(len(qs)):
            idx = np.floor((values - lo[i]) / width)
            if level == 0:
                idx = np.clip(idx, 0, BINS - 1)
            idx = idx[(idx >= 0) & (idx < BINS)].astype(np.int64)
            counts[i] = np.bincount(idx, minlength=BINS)
        counts = domain.sum(counts.ravel()).reshape(len(qs), BINS)
        for i in range(len(qs)):
            cumulative = below[i] + np.cumsum(counts[i])
            j = min(int(np.searchsorted(cumulative, rank[i] - 0.5)), BINS - 1)
            below[i] = cumulative[j - 1] if j > 0 else below[i]
            lo[i] += j * width
    return tuple(float(v) for v in lo + 0.5 * width)


def not_checked_line(scene) -> str:
    return (f"initial density: not checked (setup kind {scene.setup.kind!r} states no "
            "density to compare with)")
