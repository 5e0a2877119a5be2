"""Physical (Navier-Stokes shear) viscosity, Flebbe et al. (1994); paper eq. A5-A8.

Velocity gradient (the SPH estimate, gradient pass, after the density):

    G_i^ab = (dv^a/dx^b)_i = (1/rho_i) sum_j m_j (v_j - v_i)^a d_b W_ij

Shear stress, no bulk viscosity (the paper's choice):

    sigma_i = eta_i (G_i + G_i^T - (2/3) tr G_i I),   eta_i = rho_i nu_i

with nu constant (``physics.viscosity = "constant"``, ``nu``) or Shakura &
Sunyaev's nu = alpha_SS c_s H, H = c_s / Omega_K(r_xy) = r_xy c_s / sqrt(M1 / r_xy)
(section 6.1; r_xy the cylindrical radius about the primary).

Momentum and energy (the symmetric, conservative SPH form; force pass):

    dv_i^a/dt += sum_j m_j (sigma_i^ab / rho_i^2 + sigma_j^ab / rho_j^2) d_b W_ij
    du_i/dt   += -(sigma_i^ab / rho_i^2) sum_j m_j (v_i - v_j)^a d_b W_ij = sigma_i : G_i / rho_i

The heating sigma:G / rho = (nu / 2) |G + G^T - (2/3) tr G I|^2 is never
negative, and because it is computed from the same pairs and velocities as
the force, the pair sums of m v.dv/dt and m du/dt cancel: the total energy is
conserved to rounding (tested).  The stress is frame-independent: the
rotation of the corotating frame only adds an antisymmetric part to G.

Stored per particle: ``velocity_gradient`` (9, row-major a, b),
``viscous_stress`` = sigma / rho^2 as (xx, yy, zz, xy, xz, yz) (what the
ghosts carry), ``kinematic_viscosity`` nu.  Time-step limit: C_visc h^2 / (nu s), s
the operator's stiffness (:func:`velocity_gradient`).

A particle with fewer than ``physics.viscosity_min_neighbours`` neighbours
gets nu = 0 (no stress of its own; its neighbours' stresses still act on it,
so momentum and energy stay conserved pair by pair).  With a constant h a
diverging free stream thins out to a few neighbours per particle; there the
SPH gradient is dominated by one or two pairs, and the Shakura-Sunyaev nu,
which grows with c_s^2, turns that noise into a heating runaway (measured:
u from 0.04 to 70 within 0.05 time units at 2 to 8 neighbours, docs/disc.md).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from psph.kernels import GASPHER, get_kernel, kernel_f_rows
# numba inlines kernel_f_rows into these loops but keys their on-disk cache on this file
# alone: after a change to psph/kernels.py, stale *.nbi/*.nbc here keep the old kernel
from psph.neighbours import kept_or_within, walk_buffers
from psph.physics.density import NOTHING_KEPT
from psph.physics.terms import Term

CONSTANT, SHAKURA_SUNYAEV = 0, 1


@njit(cache=True, error_model="numpy")
def velocity_gradient(targets, pos, vel, mass, h, rho_t, cell_coord, cell_start, dims, offsets,
                      code, dim, norm, support, kept_start, kept_rows):
    """G_i = (1/rho_i) sum_j m_j (v_j - v_i) (x) grad_i W_ij for the sorted rows ``targets``.

    ``rho_t`` is the density of each target (target order).  Returns G (n, 9)
    and the stiffness s_i = max(1, (h^2 / (2 rho_i)) sum_j m_j |dW/dr / r|): the
    viscous operator's rate for particle i is about nu_i sum_j (m_j / rho_i)
    |dW/dr / r|, which is 2 nu / h^2 (s = 1) for a well-sampled Gaussian; for
    GASPHER's 1/r^2 singular gradient it is set by the nearest neighbours
    (about 2 nu / r_min^2), so the explicit time-step limit divides by s.
    The third result is the sampling moment c_i = -(1/(d rho_i)) sum_j m_j r^2
    (dW/dr)/r = tr(sum_j V_j (x_j - x_i) (x) grad_i W_ij) / d, 1 where the
    neighbours sample the kernel (the estimate of a linear field is then exact),
    about 2 q^2 / d where they sit in its tail.
    A particle with no neighbour (rho = 0) gets G = 0, s = 1, c = 0.
    ``kept_start``, ``kept_rows``: the density pass's rows (as in
    :func:`direct_viscous_forces`), or empty.
    """
    n = targets.size
    out = np.zeros((n, 9))
    stiff = np.ones(n)
    moment = np.zeros(n)
    runs, cand_row, cand_pos, rows, dist2, state = walk_buffers(pos.shape[0], offsets)
    f_row = np.empty(pos.shape[0])
    g = np.zeros(9)
    for t in range(n):
        i = targets[t]
        hi = h[i]
        m = kept_or_within(t, i, support * hi, pos, cell_coord, cell_start, dims, runs,
                           cand_row, cand_pos, rows, dist2, state, kept_start, kept_rows)
        kernel_f_rows(code, dim, dist2, m, hi, norm, support, f_row)
        for c in range(9):
            g[c] = 0.0
        tr = 0.0
        mom = 0.0
        for k in range(m):
            j = rows[k]
            r2 = dist2[k]
            if j == i or r2 == 0.0:
                continue
            f = mass[j] * f_row[k]
            d0 = pos[i, 0] - pos[j, 0]
            d1 = pos[i, 1] - pos[j, 1]
            d2 = pos[i, 2] - pos[j, 2]
            tr -= f
            mom -= f * r2
            for a in range(3):
                dv = vel[j, a] - vel[i, a]
                g[3 * a] += dv * f * d0
                g[3 * a + 1] += dv * f * d1
                g[3 * a + 2] += dv * f * d2
        if rho_t[t] > 0.0:
            for c in range(9):
                out[t, c] = g[c] / rho_t[t]
            stiff[t] = max(0.5 * hi * hi * tr / rho_t[t], 1.0)
            moment[t] = mom / (dim * rho_t[t])
    return out, stiff, moment


@njit(cache=True)
def stress_and_heating(grad, nu, rho, out_stress, out_dudt):
    """sigma / rho^2 = nu S / rho with S = G + G^T - (2/3) tr G I, and du/dt = nu S:G."""
    for i in range(grad.shape[0]):
        g = grad[i]
        tr = (g[0] + g[4] + g[8]) / 3.0
        sxx = 2.0 * (g[0] - tr)
        syy = 2.0 * (g[4] - tr)
        szz = 2.0 * (g[8] - tr)
        sxy = g[1] + g[3]
        sxz = g[2] + g[6]
        syz = g[5] + g[7]
        heat = sxx * g[0] + syy * g[4] + szz * g[8] + sxy * (g[1] + g[3]) \
            + sxz * (g[2] + g[6]) + syz * (g[5] + g[7])
        out_dudt[i] = nu[i] * heat
        c = nu[i] / rho[i] if rho[i] > 0.0 else 0.0
        out_stress[i, 0] = c * sxx
        out_stress[i, 1] = c * syy
        out_stress[i, 2] = c * szz
        out_stress[i, 3] = c * sxy
        out_stress[i, 4] = c * sxz
        out_stress[i, 5] = c * syz


@njit(cache=True, error_model="numpy")
def viscous_forces(targets, pos, mass, h, stress, cell_coord, cell_start, dims, offsets,
                   code, dim, norm, support, kept_start, kept_rows):
    """a_i = sum_j m_j (S_i + S_j) . grad_i W_ij with S = sigma / rho^2 (packed 6);
    ``kept_start``, ``kept_rows`` as in :func:`direct_viscous_forces`."""
    n = targets.size
    acc = np.zeros((n, 3))
    runs, cand_row, cand_pos, rows, dist2, state = walk_buffers(pos.shape[0], offsets)
    f_row = np.empty(pos.shape[0])
    for t in range(n):
        i = targets[t]
        hi = h[i]
        m = kept_or_within(t, i, support * hi, pos, cell_coord, cell_start, dims, runs,
                           cand_row, cand_pos, rows, dist2, state, kept_start, kept_rows)
        kernel_f_rows(code, dim, dist2, m, hi, norm, support, f_row)
        ax = 0.0
        ay = 0.0
        az = 0.0
        for k in range(m):
            j = rows[k]
            r2 = dist2[k]
            if j == i or r2 == 0.0:
                continue
            f = mass[j] * f_row[k]
            d0 = (pos[i, 0] - pos[j, 0]) * f
            d1 = (pos[i, 1] - pos[j, 1]) * f
            d2 = (pos[i, 2] - pos[j, 2]) * f
            sxx = stress[i, 0] + stress[j, 0]
            syy = stress[i, 1] + stress[j, 1]
            szz = stress[i, 2] + stress[j, 2]
            sxy = stress[i, 3] + stress[j, 3]
            sxz = stress[i, 4] + stress[j, 4]
            syz = stress[i, 5] + stress[j, 5]
            ax += sxx * d0 + sxy * d1 + sxz * d2
            ay += sxy * d0 + syy * d1 + syz * d2
            az += sxz * d0 + syz * d1 + szz * d2
        acc[t, 0] = ax
        acc[t, 1] = ay
        acc[t, 2] = az
    return acc


@njit(cache=True, error_model="numpy")
def direct_viscous_forces(targets, pos, vel, mass, h, rho, nu, cell_coord, cell_start, dims,
                          offsets, code, dim, norm, support, c_shear, c_radial, kept_start,
                          kept_rows):
    """Navier-Stokes shear force from direct second derivatives (Espanol & Revenga 2003).

    With F_ij = -(dW/dr)/r >= 0, K_ij = m_j (eta_i + eta_j) F_ij / (2 rho_i rho_j),
    eta = rho nu, v_ji = v_j - v_i, x_ij = x_i - x_j:

        dv_i/dt = sum_j K_ij (c_s v_ji + c_r (x_ij.v_ji) x_ij / r^2)
        du_i/dt = (1/2) sum_j K_ij (c_s |v_ji|^2 + c_r (x_ij.v_ji)^2 / r^2)

    with c_s = 5/3 and c_r = (d + 2)/3: the moments of the kernel make the sum
    eta (lap v + (1/3) grad div v) / rho, the divergence of the traceless shear
    stress.  Each pair's force is a friction against its relative velocity and
    its heating is >= 0, so a singular kernel gradient (GASPHER's 1/r^(d+1) at
    r -> 0) makes the pair stiff, never unstable.  Returns (acc, du/dt, rate)
    with rate_i = sum_j K_ij: the relative velocity of a pair decays at about
    (c_s + c_r) (K_ij + K_ji), at most ~6.7 rate_i, so the explicit time step
    must stay below about 1 / rate_i (the limit is C_visc / rate; about
    C_visc h^2 / (2 nu) for a well-sampled Gaussian).  rate_i carries the
    neighbours' eta_j: a particle of small or no viscosity of its own (nu = 0
    below viscosity_min_neighbours) next to a hot, viscous one is as stiff as
    its pairs (with block time steps, a limit from nu_i alone let such a
    particle take steps its pairs could not, and its heating ran away).

    ``kept_start``, ``kept_rows``: the density pass's rows of the same targets,
    kernel support and h (:func:`psph.physics.density.density_sum_keep`), read
    instead of selecting them again (the same rows in the same order, so the
    same bits); empty: select them.
    """
    n = targets.size
    acc = np.zeros((n, 3))
    dudt = np.zeros(n)
    rate = np.zeros(n)
    runs, cand_row, cand_pos, rows, dist2, state = walk_buffers(pos.shape[0], offsets)
    f_row = np.empty(pos.shape[0])
    for t in range(n):
        i = targets[t]
        if not rho[i] > 0.0:
            continue
        hi = h[i]
        m = kept_or_within(t, i, support * hi, pos, cell_coord, cell_start, dims, runs,
                           cand_row, cand_pos, rows, dist2, state, kept_start, kept_rows)
        kernel_f_rows(code, dim, dist2, m, hi, norm, support, f_row)
        eta_i = rho[i] * nu[i]
        ax = 0.0
        ay = 0.0
        az = 0.0
        du = 0.0
        sf = 0.0
        for k in range(m):
            j = rows[k]
            r2 = dist2[k]
            if j == i or r2 == 0.0:
                continue
            fm = -mass[j] * f_row[k]
            kk = fm * (eta_i + rho[j] * nu[j]) / (2.0 * rho[i] * rho[j])
            sf += kk
            d0 = pos[i, 0] - pos[j, 0]
            d1 = pos[i, 1] - pos[j, 1]
            d2 = pos[i, 2] - pos[j, 2]
            w0 = vel[j, 0] - vel[i, 0]
            w1 = vel[j, 1] - vel[i, 1]
            w2 = vel[j, 2] - vel[i, 2]
            dw = (d0 * w0 + d1 * w1 + d2 * w2) / r2
            ax += kk * (c_shear * w0 + c_radial * dw * d0)
            ay += kk * (c_shear * w1 + c_radial * dw * d1)
            az += kk * (c_shear * w2 + c_radial * dw * d2)
            du += 0.5 * kk * (c_shear * (w0 * w0 + w1 * w1 + w2 * w2) + c_radial * dw * dw * r2)
        acc[t, 0] = ax
        acc[t, 1] = ay
        acc[t, 2] = az
        dudt[t] = du
        rate[t] = sf
    return acc, dudt, rate


@njit(cache=True, error_model="numpy")
def sampling_moment(targets, pos, mass, h, rho_t, cell_coord, cell_start, dims, offsets,
                    code, dim, norm, support, kept_start, kept_rows):
    """c_i = (1/(d rho_i)) sum_j m_j F_ij r_ij^2, F = -(dW/dr)/r, for the sorted rows
    ``targets`` (``rho_t`` their densities, target order).

    The second moment of the pair weights that the central form's fourth moment
    needs to be 1 (:data:`CENTRAL_DOC`): 1 where the neighbours sample the kernel,
    less where they miss part of it (GASPHER at h = 1.2 spacings holds 0.76 of its
    weight in the lattice sum: a quarter of erf(r/h) lies within the nearest
    spacing), more where the density misses the self term (the printed GASPHER's
    j != i density, 1.57 at 1.2 spacings).  The same sum as the third result of
    :func:`velocity_gradient`; rho = 0 gives c = 0.  ``kept_start``, ``kept_rows``
    as in :func:`direct_viscous_forces`.
    """
    n = targets.size
    moment = np.zeros(n)
    runs, cand_row, cand_pos, rows, dist2, state = walk_buffers(pos.shape[0], offsets)
    f_row = np.empty(pos.shape[0])
    for t in range(n):
        i = targets[t]
        hi = h[i]
        m = kept_or_within(t, i, support * hi, pos, cell_coord, cell_start, dims, runs,
                           cand_row, cand_pos, rows, dist2, state, kept_start, kept_rows)
        kernel_f_rows(code, dim, dist2, m, hi, norm, support, f_row)
        mom = 0.0
        for k in range(m):
            j = rows[k]
            r2 = dist2[k]
            if j == i or r2 == 0.0:
                continue
            mom -= mass[j] * f_row[k] * r2
        if rho_t[t] > 0.0:
            moment[t] = mom / (dim * rho_t[t])
    return moment


@njit(cache=True, error_model="numpy")
def central_viscous_forces(targets, pos, vel, mass, h, rho, nu, moment, cell_coord,
                           cell_start, dims, offsets, code, dim, norm, support, c_radial,
                           kept_start, kept_rows):
    """The central form's viscous force, heating and rate (:data:`CENTRAL_DOC`).

    With F_ij = -(dW/dr)/r >= 0, eta = rho nu, c the sampling moment
    (:func:`sampling_moment`, clipped to MOMENT_RANGE by the caller) and
    K_ij = m_j (eta_i + eta_j) F_ij / ((c_i + c_j) rho_i rho_j):

        dv_i/dt = sum_j K_ij c_r (x_ij . v_ji) x_ij / r^2
        du_i/dt = (1/2) sum_j K_ij c_r (x_ij . v_ji)^2 / r^2

    c_r = 2 (d + 2).  K_ij m_i = K_ji m_j, so the pair forces are equal and
    opposite and along x_ij.  Returns (acc, du/dt, rate), rate_i = sum_j K_ij,
    summed in the order of the rows (the same bits on any rank count).
    ``kept_start``, ``kept_rows`` as in :func:`direct_viscous_forces`.
    """
    n = targets.size
    acc = np.zeros((n, 3))
    dudt = np.zeros(n)
    rate = np.zeros(n)
    runs, cand_row, cand_pos, rows, dist2, state = walk_buffers(pos.shape[0], offsets)
    f_row = np.empty(pos.shape[0])
    for t in range(n):
        i = targets[t]
        if not rho[i] > 0.0:
            continue
        hi = h[i]
        m = kept_or_within(t, i, support * hi, pos, cell_coord, cell_start, dims, runs,
                           cand_row, cand_pos, rows, dist2, state, kept_start, kept_rows)
        kernel_f_rows(code, dim, dist2, m, hi, norm, support, f_row)
        eta_i = rho[i] * nu[i]
        ax = 0.0
        ay = 0.0
        az = 0.0
        du = 0.0
        sf = 0.0
        for k in range(m):
            j = rows[k]
            r2 = dist2[k]
            if j == i or r2 == 0.0:
                continue
            fm = -mass[j] * f_row[k]
            kk = fm * (eta_i + rho[j] * nu[j]) / ((moment[i] + moment[j]) * rho[i] * rho[j])
            sf += kk
            d0 = pos[i, 0] - pos[j, 0]
            d1 = pos[i, 1] - pos[j, 1]
            d2 = pos[i, 2] - pos[j, 2]
            dw = (d0 * (vel[j, 0] - vel[i, 0]) + d1 * (vel[j, 1] - vel[i, 1])
                  + d2 * (vel[j, 2] - vel[i, 2])) / r2
            ax += kk * c_radial * dw * d0
            ay += kk * c_radial * dw * d1
            az += kk * c_radial * dw * d2
            du += 0.5 * kk * c_radial * dw * dw * r2
        acc[t, 0] = ax
        acc[t, 1] = ay
        acc[t, 2] = az
        dudt[t] = du
        rate[t] = sf
    return acc, dudt, rate


#: the central form's sampling moment is clipped to this range before it divides the
#: pair weight: the renormalisation corrects an under- or over-sampled kernel by at
#: most a factor 4, so a thinned neighbourhood (c -> 0 where the neighbours sit at the
#: support's edge) cannot make a pair arbitrarily stiff.  The widest c measured on a
#: lattice is the printed GASPHER's: its j != i density is 0.44 of the true one at
#: h = 1.2 spacings (0.65 at 2 spacings), so c = 2.26 (1.52)
MOMENT_RANGE = (0.25, 4.0)


def _kept(ctx, kernel):
    """The density pass's rows for a pass walking ``kernel``'s support: they serve when
    it is the main kernel or one of the same support (the density pass's radius and h,
    so the same rows in the same order), else none."""
    same = kernel is ctx.kernel or kernel.support == ctx.kernel.support
    return (ctx.kept_start, ctx.kept_rows) if same else NOTHING_KEPT


def shakura_sunyaev_nu(alpha, sound_speed, pos, m1):
    """nu = alpha c_s H, H = r_xy c_s / sqrt(M1 / r_xy) (paper section 6.1)."""
    rxy = np.sqrt(pos[:, 0] ** 2 + pos[:, 1] ** 2)
    return alpha * sound_speed * sound_speed * rxy * np.sqrt(rxy / m1)


def pair_coefficients(form: str, dim: int):
    """(c_s, c_r) of :func:`direct_viscous_forces` for the pairwise form ``form`` in
    ``dim`` dimensions: "direct", Espanol & Revenga's shear operator; "central", the
    pair force along the line of centres (:data:`CENTRAL_DOC`)."""
    if form == "central":
        return 0.0, 2.0 * (dim + 2)
    return 5.0 / 3.0, (dim + 2) / 3.0


CENTRAL_DOC = """The "central" form: the pair force along the line of centres.

:func:`central_viscous_forces`: the direct form's loop with c_s = 0 and
c_r = 2 (d + 2), and the pair weight renormalised by the sampling moment,

    dv_i/dt = sum_j K_ij 2 (d + 2) (x_ij . v_ji) x_ij / r^2,
    du_i/dt = (1/2) sum_j K_ij 2 (d + 2) (x_ij . v_ji)^2 / r^2 >= 0,

K_ij = m_j (eta_i + eta_j) F_ij / ((c_i + c_j) rho_i rho_j), c the sampling
moment (:func:`sampling_moment`, 1 for a sampled kernel; with c = 1 this is
the direct form's K_ij): the structure of Monaghan's artificial viscosity,
applied to receding pairs as well as approaching ones (a viscosity linear in
v, with no switch).  For a velocity field with gradient A = grad v and
eta = eta_i + g . (x - x_i), the kernel's fourth moment, sum_j V_j F_ij y^a y^b y^c y^e / r^2 = (d^ab d^ce +
d^ac d^be + d^ae d^bc) / (d + 2), turns the sum into

    (1/rho) [eta (lap v + 2 grad div v) + (A + A^T) g + g tr A]
        = (1/rho) div(eta (A + A^T) + eta tr A I),

times c_i where the neighbours sample the kernel's moments only to c_i (the
fourth moment's radial weight F r^3 is the second's, so both miss the same
share): dividing by the pair's mean moment removes that factor.  The sum is
the divergence of the shear stress eta (A + A^T - (2/3) tr A I) plus a bulk
stress zeta tr A I with zeta = (5/3) eta: with the arithmetic mean eta_ij,
the term grad(eta) . sigma that the direct form misses (its (5/6) (A^T g -
g tr A)) is carried whole, because the central pair sees the symmetric part
of A only.  The bulk viscosity (Monaghan's AV has the same, zeta = 5/3 eta,
Murray 1996) acts on div v alone: zero in a Keplerian shear, and in a thin
viscous disc div v ~ nu / r^2, a fraction 1/Re of the shear rate.

Each pair's force lies along x_ij and is antisymmetric, so linear and angular
momentum are conserved pair by pair (r_i x F_ij + r_j x F_ji = x_ij x F_ij =
0); the heating is a square, so never negative; and x_ij . v_ji is unchanged
by a rotation of the frame (x_ij . (Omega x x_ij) = 0), so the force is
frame-independent pair by pair (the direct form's c_s v_ji term is not, where
eta varies).  The pair's relative velocity along x_ij decays at c_r (K_ij +
K_ji), c_r / (5/3 + (d + 2) / 3) = 6 (d + 2) / (d + 7) times the direct
form's (c_s + c_r): the time-step rate is rate_i times that factor, for the
same margin.
"""


class PhysicalViscosity(Term):
    """``physics.viscosity = "constant" | "shakura_sunyaev"`` (with alpha_ss > 0).

    ``form = "direct"``: the pairwise second-derivative force of
    :func:`direct_viscous_forces` (Espanol & Revenga); ``form = "central"``: the
    same loop with the pair force along the line of centres (:data:`CENTRAL_DOC`:
    carries the grad(eta) . sigma torque, conserves angular momentum pair by
    pair); ``form = "flebbe"``: the stress tensor from the SPH velocity gradient
    (:func:`velocity_gradient`, paper eq. A5-A8).
    """

    name = "viscosity"
    passes = ("gradient", "force", "timestep")

    def __init__(self, kind: str, nu: float, alpha: float, m1: float, courant: float,
                 min_neighbours: int = 0, form: str = "flebbe", kernel=None,
                 consistency: float = 0.0):
        super().__init__()
        self.consistency = float(consistency)
        self.form = form
        #: the kernel of the viscous sums (None: the scene's); its support must not
        #: exceed the scene kernel's, whose cell grid the loops walk
        self.kernel = kernel
        if form == "flebbe":
            self.fields = ("velocity_gradient", "viscous_stress", "kinematic_viscosity")
            self.ghost_fields = ("viscous_stress",)
        elif form == "central":
            self.fields = ("kinematic_viscosity", "viscous_moment")
            self.ghost_fields = ("kinematic_viscosity", "viscous_moment")
        else:
            self.fields = ("kinematic_viscosity",)
            self.ghost_fields = ("kinematic_viscosity",)
        self.min_neighbours = int(min_neighbours)
        self._dt = math.inf
        self._gauss = None
        self.kind = SHAKURA_SUNYAEV if kind == "shakura_sunyaev" else CONSTANT
        self.nu = float(nu)
        self.alpha = float(alpha)
        self.m1 = float(m1)
        self.courant = float(courant)

    def _pair_kernel(self, ctx):
        """The kernel of the viscous sums: ``kernel`` or the scene's; for the central
        form with GASPHER, the Gaussian of the same h and cutoff.

        GASPHER's F = -(dW/dr)/r grows as 1/r^(d+1) at r -> 0, and a pairwise
        friction's rate is its largest F: in the spreading ring (random sampling,
        10 000 particles) the central form with GASPHER's own F held the step at
        1.4e-7, 3000 steps for 4e-4 of the 10 time units.  GASPHER is the Gaussian
        times h / r^(d-1): the Gaussian's F has the same support, is bounded, and the
        sampling moment renormalises the pair weight to the scene's GASPHER density
        (tests/test_viscous_torque.py: the torque within 5 % with either GASPHER
        density).
        """
        k = self.kernel or ctx.kernel
        if self.form == "central" and k.code == GASPHER:
            if self._gauss is None or self._gauss.dim != k.dim:
                self._gauss = get_kernel("gaussian", k.dim, k.support)
            return self._gauss
        return k

    def _set_nu(self, store) -> None:
        if self.kind == CONSTANT:
            store["kinematic_viscosity"] = self.nu
        else:
            store["kinematic_viscosity"] = shakura_sunyaev_nu(
                self.alpha, store["sound_speed"], store["position"], self.m1)
        if self.min_neighbours:
            # an SPH estimate from a handful of neighbours is noise, and nu ~ c_s^2
            # heats on it without bound: such particles get no viscosity of their own
            store["kinematic_viscosity"][store["neighbours"] < self.min_neighbours] = 0.0

    def _limit(self, store, ctx, stiff) -> None:
        nu = store["kinematic_viscosity"]
        s = np.zeros(store.n)  # rows outside ctx (inactive, block steps): no limit
        s[ctx.perm] = stiff
        with np.errstate(divide="ignore"):
            self.particle_dt = np.where(nu > 0, self.courant * store["smoothing_length"] ** 2
                                        / (nu * s), math.inf)
        self._dt = float(self.particle_dt.min()) if store.n else math.inf

    def gradient(self, store, ctx, vel_sorted, du_dt):
        """nu of the owned particles; for the Flebbe form also G, sigma / rho^2 and the heating."""
        self.count("gradient")
        self._set_nu(store)
        k = self._pair_kernel(ctx)
        if self.form == "central":
            c = sampling_moment(ctx.targets, ctx.pos, ctx.mass, ctx.h,
                                store["density"][ctx.perm], ctx.cell_coord, ctx.cell_start,
                                ctx.dims, ctx.offsets, k.code, k.dim, k.norm, k.support,
                                *_kept(ctx, k))
            store["viscous_moment"][ctx.perm] = np.clip(c, *MOMENT_RANGE)
            return
        if self.form != "flebbe":
            return
        grad, stiff, moment = velocity_gradient(ctx.targets, ctx.pos, vel_sorted, ctx.mass,
                                                ctx.h, store["density"][ctx.perm],
                                                ctx.cell_coord, ctx.cell_start, ctx.dims,
                                                ctx.offsets, k.code, k.dim, k.norm, k.support,
                                                *_kept(ctx, k))
        store["velocity_gradient"][ctx.perm] = grad
        if self.consistency > 0:
            # no stress where the neighbours do not sample the kernel: there the
            # gradient is off by the moment's factor and nu ~ c_s^2 heats on it
            bad = (moment > self.consistency) | (moment < 1.0 / self.consistency)
            store["kinematic_viscosity"][ctx.perm[bad]] = 0.0
        self._limit(store, ctx, stiff)
        heat = np.empty(store.n)
        stress_and_heating(store["velocity_gradient"], store["kinematic_viscosity"],
                           store["density"], store["viscous_stress"], heat)
        du_dt += heat

    def force(self, store, ctx, ghosts, acc, du_dt):
        """Add the viscous acceleration (and, direct form, heating) of the owned particles."""
        self.count("force")
        k = self._pair_kernel(ctx)
        if self.form == "flebbe":
            stress = np.concatenate((store["viscous_stress"], ghosts["viscous_stress"]))
            a = viscous_forces(ctx.targets, ctx.pos, ctx.mass, ctx.h,
                               np.ascontiguousarray(stress[ctx.order]), ctx.cell_coord,
                               ctx.cell_start, ctx.dims, ctx.offsets, k.code, k.dim, k.norm,
                               k.support, *_kept(ctx, k))
            acc[ctx.perm] += a
            return
        rho = np.concatenate((store["density"], ghosts["density"]))[ctx.order]
        nu = np.concatenate((store["kinematic_viscosity"],
                             ghosts["kinematic_viscosity"]))[ctx.order]
        c_shear, c_radial = pair_coefficients(self.form, k.dim)
        if self.form == "central":
            moment = np.concatenate((store["viscous_moment"],
                                     ghosts["viscous_moment"]))[ctx.order]
            a, heat, rate = central_viscous_forces(
                ctx.targets, ctx.pos, ctx.vel, ctx.mass, ctx.h, rho, nu, moment,
                ctx.cell_coord, ctx.cell_start, ctx.dims, ctx.offsets, k.code, k.dim, k.norm,
                k.support, c_radial, *_kept(ctx, k))
            # the pair's decay rate relative to the direct form's (CENTRAL_DOC)
            rate = rate * (c_radial / (5.0 / 3.0 + (k.dim + 2) / 3.0))
        else:
            a, heat, rate = direct_viscous_forces(
                ctx.targets, ctx.pos, ctx.vel, ctx.mass, ctx.h, rho, nu, ctx.cell_coord,
                ctx.cell_start, ctx.dims, ctx.offsets, k.code, k.dim, k.norm, k.support,
                c_shear, c_radial, *_kept(ctx, k))
        acc[ctx.perm] += a
        du_dt[ctx.perm] += heat
        busy = np.zeros(store.n)
        busy[ctx.perm] = rate
        with np.errstate(divide="ignore"):
            #: each owned particle's viscous limit (inf where nu = 0), store order
            self.particle_dt = np.where(busy > 0, self.courant / busy, math.inf)
        self._dt = float(self.particle_dt.min()) if store.n else math.inf

    def timestep(self, store) -> float:
        """The viscous limit of the last evaluation: direct, min C_visc / rate;
        flebbe, min C_visc h^2 / (nu s)."""
        self.count("timestep")
        return self._dt
