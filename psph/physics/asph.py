"""Adaptive smoothing lengths (ASPH) and the variable-h pair terms.

Smoothing lengths (eq. A14/A17 integrated: rho_i h_i^d = const).  Each
particle's h_i solves, together with its gather summation density,

    f(h) = rho_i(h) - m_i (eta / h)^d = 0,   rho_i(h) = sum_j m_j W(r_ij, h)   (eq. A10)

(the self term j = i included), so that h_i = eta (m_i / rho_i)^(1/d): eta is
the smoothing length in units of the particle's own spacing.  The solve is a
safeguarded Newton iteration per particle (:func:`_solve_one`), with

    f'(h) = sum_j m_j dW_ij/dh + d m_i eta^d / h^(d+1),
    dW/dh = -(d W + r dW/dr) / h,

from the previous step's h; f < 0 at small h (only the self term,
W(0) h^d < eta^d for every registered kernel with eta >= 1) and f > 0 once
enough neighbours lie inside the support, so the iteration keeps a bracket
[lo, hi] (f(lo) < 0 < f(hi)) and bisects whenever Newton's step leaves it or
the slope is not positive.  It stops when |dh| <= tol h, and rho_i is then
evaluated at the final h.  A particle whose h would outgrow the neighbour
search's reach (cutoff / support) reports it; the simulation widens the
cutoff (ghost margin included) and solves again.

Pair terms for variable h (the loops here are used only when h is adaptive;
constant-h runs keep :mod:`psph.physics.density` and :mod:`psph.physics.hydro`):

* symmetrised (eq. A19): W_ij = (W(r, h_i) + W(r, h_j)) / 2 and its gradient in
  density and forces; the artificial viscosity's mu_ij uses
  h_ij = (h_i + h_j) / 2 (and xi h_ij), so every pair term is antisymmetric
  and momentum and energy are conserved pair by pair;
* grad-h (eq. A22, Springel & Hernquist 2002; Price 2012): the density is the
  gather density of the solve, Omega_i = 1 + h_i / (d rho_i) sum_j m_j dW_ij/dh_i
  (eq. A23), and

      dv_i/dt = -sum_j m_j [p_i / (Omega_i rho_i^2) grad W(h_i)
                            + p_j / (Omega_j rho_j^2) grad W(h_j) + Pi_ij grad Wbar_ij],
      du_i/dt = sum_j m_j [p_i / (Omega_i rho_i^2) grad W(h_i) + Pi_ij / 2 grad Wbar_ij] . v_ij,

  with Wbar_ij the symmetrised kernel of eq. A19 for the viscosity;
* symmetrised with Omega (``symmetrised_omega``): eq. A19 everywhere (density,
  forces, viscosity) with p_i / rho_i^2 replaced by p_i / (Omega_i rho_i^2),
  Omega_i of the gather density as in the grad-h form.  A19 alone takes its
  forces and du/dt from grad W at fixed h while the density it reads also
  follows h: a uniform compression changes rho 1/Omega as much as the fixed-h
  sums say, so du/dt is Omega times p/rho^2 drho/dt and the scheme is a gas of
  gamma_eff = 1 + Omega (gamma - 1) (Omega = 1.020 on the 1D cubic lattice at
  eta = 1.2: Sod A's shock 6 h ahead; docs/method.md).  Dividing by Omega puts
  the adiabat back; the pair terms stay antisymmetric, so momentum and energy
  are still conserved pair by pair.

The general force loop also carries what constant-h runs need when the
scene asks for it (they then run this loop with their one h, the symmetrised
form): a per-particle alpha (viscosity switch, alpha_ij = (alpha_i + alpha_j)/2)
and artificial conduction (Price 2008),

    du_i/dt += sum_j m_j alpha_u v_sig,ij^u (u_i - u_j) / rhobar_ij dWbar_ij/dr,
    v_sig,ij^u = sqrt(|p_i - p_j| / rhobar_ij),

antisymmetric in i, j, so energy stays conserved pair by pair.

The neighbour search scales with each particle's own support: the grid's
cells are sized by a typical support (the same on every rank), a target walks
the cells its own radius reaches (:func:`psph.neighbours.neighbours_reaching`),
and the symmetric loops add the rows whose larger support reaches it
(:func:`symmetric_pairs`), so a few particles with a large h (a thinned free
front) no longer make every particle scan the whole set.  Every sum runs over
its rows in ascending sorted row, i.e. by global cell and then id, so the
results do not depend on the rank layout.  Each loop has an O(N^2) twin
(``*_brute``) for the tests.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from psph.kernels import kernel_f, kernel_w
from psph.neighbours import (SELECT_MARGIN, merge_scatter, neighbours_reaching, reach_buffers,
                             scatter_neighbours)
from psph.physics.hydro import MONAGHAN, PRESSURE_MULTIPLIED, signal_speed

#: status of one particle's solve
CONVERGED, OUTGREW, NOT_CONVERGED = 0, 1, 2

#: the symmetrised (A19) and grad-h (A22) forms, and A19 with the grad-h form's Omega
SYMMETRISED, GRAD_H, SYMMETRISED_OMEGA = 0, 1, 2
FORMS = {"symmetrised": SYMMETRISED, "grad_h": GRAD_H, "symmetrised_omega": SYMMETRISED_OMEGA}


@njit(inline="always", error_model="numpy")
def _sums(code, dim, i, h, norm, support, m, rows, dist2, mass):
    """(rho(h), sum_j m_j dW_ij/dh, neighbours j != i inside the support) over rows[:m]."""
    rho = 0.0
    drho = 0.0
    cnt = 0
    cut2 = (support * h) * (support * h)
    for k in range(m):
        r2 = dist2[k]
        if r2 >= cut2:
            continue
        j = rows[k]
        w = kernel_w(code, dim, r2, h, norm, support)
        f = kernel_f(code, dim, r2, h, norm, support)
        rho += mass[j] * w
        drho -= mass[j] * (dim * w + r2 * f) / h
        cnt += j != i
    return rho, drho, cnt


@njit(inline="always", error_model="numpy")
def _solve_one(code, dim, i, h0, hcap, mi, eta_d, norm, support, tol, maxiter, m, rows, dist2,
               mass):
    """Safeguarded Newton for f(h) = rho(h) - m (eta/h)^d; returns
    (h, rho, drho/dh, neighbours, status, iterations, capped).

    ``capped``: h0 or an iterate reached ``hcap`` (the iteration then depends on it)."""
    capped = h0 >= hcap
    h = min(h0, hcap)
    lo = 0.0
    hi = np.inf
    status = NOT_CONVERGED
    it = 0
    while it < maxiter:
        it += 1
        rho, drho, cnt = _sums(code, dim, i, h, norm, support, m, rows, dist2, mass)
        hd = h ** dim
        f = rho - mi * eta_d / hd
        fp = drho + dim * mi * eta_d / (hd * h)
        if f == 0.0:
            status = CONVERGED
            break
        if f < 0.0:
            lo = h
        else:
            hi = h
        new = h - f / fp if fp > 0.0 else -1.0
        if new >= hcap:
            capped = True
        if new > 0.0 and new < hcap and abs(new - h) <= tol * h:
            h = new            # a Newton step below tolerance (it may touch the bracket)
            status = CONVERGED
            break
        if not (new > lo and new < hi):
            # Newton left the bracket (or no slope): bisect, or grow until bracketed
            new = 0.5 * (lo + hi) if hi < np.inf else 2.0 * h
        if new >= hcap:
            capped = True
            if h >= hcap and f < 0.0:
                status = OUTGREW
                break
            new = hcap
        if abs(new - h) <= tol * h:
            h = new
            status = CONVERGED
            break
        h = new
    rho, drho, cnt = _sums(code, dim, i, h, norm, support, m, rows, dist2, mass)
    return h, rho, drho, cnt, status, it, capped


#: the solve first walks this factor beyond a particle's support at its starting h
#: (h changes little within a step); one whose iteration reaches that walks twice as far
#: and solves again, up to the cutoff
SOLVE_REACH = 1.25


@njit(cache=True, error_model="numpy")
def solve_smoothing_lengths(targets, pos, mass, h, cell_coord, cell_start, dims, cell_size,
                            code, dim, norm, support, cutoff, eta, tol, maxiter):
    """h_i, rho_i from rho_i h_i^d = m_i eta^d for the sorted rows ``targets``.

    ``h`` holds the starting guesses (the previous step's h); ``cutoff`` is the
    reach of the neighbour search (the ghost margin), so h is capped at
    cutoff / support.  Each target walks SOLVE_REACH times its starting support
    and solves with h capped there; a solve that reaches that cap is redone from
    the start with twice the reach (the cutoff at most), so every accepted
    iteration is the one the cap cutoff / support gives.  Returns, in target
    order, h, rho, drho/dh (eq. A23), the neighbour count (inside support h_i,
    self excluded), the status (CONVERGED, OUTGREW, NOT_CONVERGED) and the
    iterations taken (of the accepted solve).
    """
    n = targets.size
    h_out = np.empty(n)
    rho = np.empty(n)
    drho = np.empty(n)
    nngb = np.zeros(n, dtype=np.int64)
    status = np.zeros(n, dtype=np.int64)
    iters = np.zeros(n, dtype=np.int64)
    cand_row, cand_pos, rows, dist2, state, reach = reach_buffers(pos.shape[0])
    eta_d = eta ** dim
    hcap = cutoff / support
    for t in range(n):
        i = targets[t]
        walk = SOLVE_REACH * support * h[i]
        while True:
            last = not walk < cutoff
            cap = hcap if last else walk / support
            m = neighbours_reaching(i, (cutoff if last else walk) * SELECT_MARGIN, cell_size,
                                    pos, cell_coord, cell_start, dims, cand_row, cand_pos,
                                    rows, dist2, state, reach)
            h_out[t], rho[t], drho[t], nngb[t], status[t], iters[t], capped = _solve_one(
                code, dim, i, h[i], cap, mass[i], eta_d, norm, support, tol, maxiter, m,
                rows, dist2, mass)
            if last or not capped:
                break
            walk *= 2.0
    return h_out, rho, drho, nngb, status, iters


@njit(cache=True, error_model="numpy")
def solve_smoothing_lengths_brute(targets, pos, mass, h, code, dim, norm, support, cutoff,
                                  eta, tol, maxiter):
    """O(N^2) twin of :func:`solve_smoothing_lengths` (tests only): every j, no cells."""
    n = targets.size
    npart = pos.shape[0]
    h_out = np.empty(n)
    rho = np.empty(n)
    drho = np.empty(n)
    status = np.zeros(n, dtype=np.int64)
    rows = np.empty(npart, dtype=np.int64)
    dist2 = np.empty(npart)
    cut2 = cutoff * cutoff
    for t in range(n):
        i = targets[t]
        m = 0
        for j in range(npart):
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            dz = pos[i, 2] - pos[j, 2]
            r2 = dx * dx + dy * dy + dz * dz
            if r2 < cut2:
                rows[m] = j
                dist2[m] = r2
                m += 1
        h_out[t], rho[t], drho[t], _, status[t], _, _ = _solve_one(
            code, dim, i, h[i], cutoff / support, mass[i], eta ** dim, norm, support, tol,
            maxiter, m, rows, dist2, mass)
    return h_out, rho, drho, status


@njit(inline="always", error_model="numpy")
def _sym_density_row(code, dim, i, hi, h, norm, support, m, rows, dist2, mass):
    acc = 0.0
    for k in range(m):
        j = rows[k]
        r2 = dist2[k]
        acc += mass[j] * 0.5 * (kernel_w(code, dim, r2, hi, norm, support)
                                + kernel_w(code, dim, r2, h[j], norm, support))
    return acc


def symmetric_pairs(targets, pos, h, support, cell_size, cell_coord, cell_start, dims):
    """What the symmetric loops need beyond each target's own walk (A19/A22 pairs).

    Those loops sum over the rows j with r_ij < max(support h_i, support h_j).  A
    target walks its own support, or a cell if that is longer (the walk visits
    the cells around its own in either case), which finds every row whose support
    is at most a cell; :func:`psph.neighbours.scatter_neighbours` adds the rows
    with larger supports that reach beyond that walk.  The rows the walk finds
    outside both supports have W = grad W = 0 and add nothing.  Returns (walk,
    start, rows, dist2): every sorted row's walk radius and, per target, its extra
    rows (CSR, ascending).  Computed once per evaluation, for the density and the
    force loops.
    """
    radius = support * h * SELECT_MARGIN
    walk = np.maximum(radius, cell_size)
    target_of_row = np.full(pos.shape[0], -1, dtype=np.int64)
    target_of_row[targets] = np.arange(targets.size)
    start, rows, dist2 = scatter_neighbours(target_of_row, radius, walk, cell_size, pos,
                                            cell_coord, cell_start, dims)
    return walk, start, rows, dist2


def density_symmetrised(targets, pos, mass, h, cell_coord, cell_start, dims, cell_size, code,
                        dim, norm, support, pairs=None):
    """rho_i = sum_j m_j (W(r_ij, h_i) + W(r_ij, h_j)) / 2 (eq. A10 with A19), self included.

    ``pairs``: :func:`symmetric_pairs` of this set (computed when not given).
    """
    if pairs is None:
        pairs = symmetric_pairs(targets, pos, h, support, cell_size, cell_coord, cell_start,
                                dims)
    return _density_symmetrised(targets, pos, mass, h, cell_coord, cell_start, dims, cell_size,
                                code, dim, norm, support, *pairs)


@njit(cache=True, error_model="numpy")
def _density_symmetrised(targets, pos, mass, h, cell_coord, cell_start, dims, cell_size, code,
                         dim, norm, support, walk, sc_start, sc_rows, sc_d2):
    n = targets.size
    rho = np.empty(n)
    cand_row, cand_pos, rows, dist2, state, reach = reach_buffers(pos.shape[0])
    for t in range(n):
        i = targets[t]
        m = neighbours_reaching(i, walk[i], cell_size, pos, cell_coord, cell_start, dims,
                                cand_row, cand_pos, rows, dist2, state, reach)
        m = merge_scatter(m, rows, dist2, sc_start[t], sc_start[t + 1], sc_rows, sc_d2)
        rho[t] = _sym_density_row(code, dim, i, h[i], h, norm, support, m, rows, dist2, mass)
    return rho


@njit(cache=True, error_model="numpy")
def density_symmetrised_brute(targets, pos, mass, h, code, dim, norm, support):
    """O(N^2) twin of :func:`density_symmetrised` (tests only)."""
    n = targets.size
    npart = pos.shape[0]
    rho = np.empty(n)
    rows = np.arange(npart)
    dist2 = np.empty(npart)
    for t in range(n):
        i = targets[t]
        for j in range(npart):
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            dz = pos[i, 2] - pos[j, 2]
            dist2[j] = dx * dx + dy * dy + dz * dz
        rho[t] = _sym_density_row(code, dim, i, h[i], h, norm, support, npart, rows, dist2,
                                  mass)
    return rho


@njit(inline="always", error_model="numpy")
def _viscosity(av, alpha, beta, xi, hij, ci, cj, rhoi, rhoj, vdotx, r2):
    """(Pi_ij, pressure multiplier 1 + eta_ij, |mu_ij|) with h_ij for one pair (eq. A11-A13)."""
    if vdotx >= 0.0:
        return 0.0, 1.0, 0.0
    xi2 = (xi * hij) * (xi * hij)
    if av == PRESSURE_MULTIPLIED:
        mu = 2.0 * hij * vdotx / ((ci + cj) * (r2 + xi2))
        return 0.0, 1.0 - alpha * mu + beta * mu * mu, abs(mu) * 0.5 * (ci + cj)
    mu = hij * vdotx / (r2 + xi2)
    if av == MONAGHAN:
        return ((-alpha * 0.5 * (ci + cj) * mu + beta * mu * mu) / (0.5 * (rhoi + rhoj)), 1.0,
                abs(mu))
    return 0.0, 1.0, abs(mu)


@njit(inline="always", error_model="numpy")
def _force_row(code, dim, form, i, pos, vel, mass, h, p_r, cs, rho, norm, support, av, alpha,
               beta, xi, m, rows, dist2, out, switch, alpha_p, alpha_u, u, pres):
    """Acceleration, du/dt, max |mu| and (div v) rho_i of row i over rows[:m] into out[0:6].

    ``switch``: the viscosity of each pair is alpha_ij = (alpha_i + alpha_j) / 2 from
    ``alpha_p`` and beta_ij = (beta / alpha) alpha_ij; ``alpha_u`` > 0 adds artificial
    conduction (Price 2008) with the signal speed sqrt(|p_i - p_j| / rhobar_ij)."""
    hi = h[i]
    ax = 0.0
    ay = 0.0
    az = 0.0
    du = 0.0
    mumax = 0.0
    divv = 0.0
    pi_r = p_r[i]
    a_ij = alpha
    b_ij = beta
    for k in range(m):
        r2 = dist2[k]
        if r2 == 0.0:
            continue
        j = rows[k]
        hj = h[j]
        fi = kernel_f(code, dim, r2, hi, norm, support)
        fj = kernel_f(code, dim, r2, hj, norm, support)
        if fi == 0.0 and fj == 0.0:
            continue
        fbar = 0.5 * (fi + fj)
        dx = pos[i, 0] - pos[j, 0]
        dy = pos[i, 1] - pos[j, 1]
        dz = pos[i, 2] - pos[j, 2]
        vdotx = ((vel[i, 0] - vel[j, 0]) * dx + (vel[i, 1] - vel[j, 1]) * dy
                 + (vel[i, 2] - vel[j, 2]) * dz)
        if switch:
            a_ij = 0.5 * (alpha_p[i] + alpha_p[j])
            b_ij = beta / alpha * a_ij if alpha > 0.0 else 0.0
        visc, mult, mu = _viscosity(av, a_ij, b_ij, xi, 0.5 * (hi + hj), cs[i], cs[j], rho[i],
                                    rho[j], vdotx, r2)
        divv -= mass[j] * vdotx * fi
        if alpha_u > 0.0:
            rbar = 0.5 * (rho[i] + rho[j])
            vu = np.sqrt(abs(pres[i] - pres[j]) / rbar)
            # dW/dr of the symmetrised kernel is fbar r; (u_i - u_j) dW/dr < 0 when i is hotter
            du += mass[j] * alpha_u * vu * (u[i] - u[j]) / rbar * fbar * np.sqrt(r2)
        if form == GRAD_H:
            own = pi_r * mult * fi
            fmom = own + p_r[j] * mult * fj + visc * fbar
            fen = own + 0.5 * visc * fbar
        else:
            fmom = (pi_r * mult + p_r[j] * mult + visc) * fbar
            fen = (pi_r * mult + 0.5 * visc) * fbar
        s = mass[j] * fmom
        ax -= s * dx
        ay -= s * dy
        az -= s * dz
        du += mass[j] * fen * vdotx
        if mu > mumax:
            mumax = mu
    out[0] = ax
    out[1] = ay
    out[2] = az
    out[3] = du
    out[4] = mumax
    out[5] = divv


@njit(cache=True, error_model="numpy")
def _p_over_rho2(pres, rho, omega, form):
    """p / rho^2, divided by Omega for the grad-h form and A19 with Omega."""
    out = np.empty(pres.size)
    for j in range(pres.size):
        out[j] = pres[j] / (rho[j] * rho[j])
        if form == GRAD_H or form == SYMMETRISED_OMEGA:
            out[j] = out[j] / omega[j]
    return out


def hydro_forces_variable_h(targets, pos, vel, mass, h, rho, pres, cs, omega, cell_coord,
                            cell_start, dims, cell_size, code, dim, norm, support, form,
                            av, alpha, beta, xi, switch=False, alpha_p=None, alpha_u=0.0,
                            u=None, pairs=None):
    """Accelerations, du/dt, signal speeds and div v with per-particle h (A19 or A22 form).

    ``omega`` is read by the grad-h form and A19 with Omega only.  The signal speed is
    c_i + 1.2 (alpha c_i + beta max_j |mu_ij|), as in :func:`psph.physics.hydro.hydro_forces`
    (with ``switch``, alpha_i and (beta / alpha) alpha_i).  ``alpha_p`` (per-particle
    alpha, with ``switch``) and ``u`` (with ``alpha_u`` > 0) are sorted-row arrays.
    div v_i = -(1/rho_i) sum_j m_j v_ij . grad_i W(h_i) is the fourth value returned.
    ``pairs``: :func:`symmetric_pairs` of this set (computed when not given).
    """
    if pairs is None:
        pairs = symmetric_pairs(targets, pos, h, support, cell_size, cell_coord, cell_start,
                                dims)
    return _hydro_forces_variable_h(
        targets, pos, vel, mass, h, rho, pres, cs, omega, cell_coord, cell_start, dims,
        cell_size, code, dim, norm, support, form, av, alpha, beta, xi, bool(switch),
        np.zeros(1) if alpha_p is None else alpha_p, float(alpha_u),
        np.zeros(1) if u is None else u, *pairs)


@njit(cache=True, error_model="numpy")
def _hydro_forces_variable_h(targets, pos, vel, mass, h, rho, pres, cs, omega, cell_coord,
                             cell_start, dims, cell_size, code, dim, norm, support, form,
                             av, alpha, beta, xi, switch, alpha_p, alpha_u, u, walk,
                             sc_start, sc_rows, sc_d2):
    n = targets.size
    acc = np.zeros((n, 3))
    dudt = np.zeros(n)
    vsig = np.zeros(n)
    divv = np.zeros(n)
    p_r = _p_over_rho2(pres, rho, omega, form)
    cand_row, cand_pos, rows, dist2, state, reach = reach_buffers(pos.shape[0])
    out = np.empty(6)
    for t in range(n):
        i = targets[t]
        m = neighbours_reaching(i, walk[i], cell_size, pos, cell_coord, cell_start, dims,
                                cand_row, cand_pos, rows, dist2, state, reach)
        m = merge_scatter(m, rows, dist2, sc_start[t], sc_start[t + 1], sc_rows, sc_d2)
        _force_row(code, dim, form, i, pos, vel, mass, h, p_r, cs, rho, norm, support, av,
                   alpha, beta, xi, m, rows, dist2, out, switch, alpha_p, alpha_u, u, pres)
        acc[t, 0] = out[0]
        acc[t, 1] = out[1]
        acc[t, 2] = out[2]
        dudt[t] = out[3]
        # a particle with no neighbour (density 0) has no velocity divergence
        divv[t] = out[5] / rho[i] if rho[i] > 0.0 else 0.0
        a_i = alpha_p[i] if switch else alpha
        b_i = (beta / alpha * a_i if alpha > 0.0 else 0.0) if switch else beta
        vsig[t] = signal_speed(av, a_i, b_i, cs[i], out[4])
    return acc, dudt, vsig, divv


def hydro_forces_variable_h_brute(targets, pos, vel, mass, h, rho, pres, cs, omega, code, dim,
                                  norm, support, form, av, alpha, beta, xi, switch=False,
                                  alpha_p=None, alpha_u=0.0, u=None):
    """O(N^2) twin of :func:`hydro_forces_variable_h` (tests only)."""
    return _hydro_forces_variable_h_brute(
        targets, pos, vel, mass, h, rho, pres, cs, omega, code, dim, norm, support, form, av,
        alpha, beta, xi, bool(switch), np.zeros(1) if alpha_p is None else alpha_p,
        float(alpha_u), np.zeros(1) if u is None else u)


@njit(cache=True, error_model="numpy")
def _hydro_forces_variable_h_brute(targets, pos, vel, mass, h, rho, pres, cs, omega, code, dim,
                                   norm, support, form, av, alpha, beta, xi, switch, alpha_p,
                                   alpha_u, u):
    n = targets.size
    npart = pos.shape[0]
    acc = np.zeros((n, 3))
    dudt = np.zeros(n)
    p_r = _p_over_rho2(pres, rho, omega, form)
    rows = np.arange(npart)
    dist2 = np.empty(npart)
    out = np.empty(6)
    for t in range(n):
        i = targets[t]
        for j in range(npart):
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            dz = pos[i, 2] - pos[j, 2]
            dist2[j] = dx * dx + dy * dy + dz * dz
        _force_row(code, dim, form, i, pos, vel, mass, h, p_r, cs, rho, norm, support, av,
                   alpha, beta, xi, npart, rows, dist2, out, switch, alpha_p, alpha_u, u, pres)
        acc[t, 0] = out[0]
        acc[t, 1] = out[1]
        acc[t, 2] = out[2]
        dudt[t] = out[3]
    return acc, dudt


def omega_grad_h(h, rho, drho_dh, dim):
    """Omega_i = 1 + h_i / (d rho_i) drho_i/dh_i (eq. A22-A23)."""
    return 1.0 + h / (dim * rho) * drho_dh


@njit(cache=True, error_model="numpy")
def cullen_dehnen_sums(targets, pos, vel, mass, h, rho, cs, div_prev, cell_coord, cell_start,
                       dims, cell_size, code, dim, norm, support):
    """What the Cullen & Dehnen (2010) switch needs of each target's neighbours.

    Returns, in target order, the velocity gradient
    V_ab = -(1/rho_i) sum_j m_j (v_i - v_j)_a grad_b W(r_ij, h_i) (row-major, its trace
    is div v_i), R_i = (1/rho_i) sum_j sign(div v_j) m_j W(r_ij, h_i) with the
    neighbours' div v of the previous evaluation (``div_prev``, sorted rows), and the
    signal speed max_j [(c_i + c_j)/2 - min(0, v_ij . x_ij / r_ij)], each over the
    rows within the target's own support (a gather).
    """
    n = targets.size
    grad = np.zeros((n, 9))
    r_out = np.zeros(n)
    vs_out = np.zeros(n)
    cand_row, cand_pos, rows, dist2, state, reach = reach_buffers(pos.shape[0])
    for t in range(n):
        i = targets[t]
        m = neighbours_reaching(i, support * h[i] * SELECT_MARGIN, cell_size, pos, cell_coord,
                                cell_start, dims, cand_row, cand_pos, rows, dist2, state, reach)
        hi = h[i]
        g = np.zeros(9)
        rr = 0.0
        vs = cs[i]
        for k in range(m):
            j = rows[k]
            r2 = dist2[k]
            w = kernel_w(code, dim, r2, hi, norm, support)
            if div_prev[j] > 0.0:
                rr += mass[j] * w
            elif div_prev[j] < 0.0:
                rr -= mass[j] * w
            if r2 == 0.0:
                continue
            f = kernel_f(code, dim, r2, hi, norm, support)
            d0 = pos[i, 0] - pos[j, 0]
            d1 = pos[i, 1] - pos[j, 1]
            d2 = pos[i, 2] - pos[j, 2]
            v0 = vel[i, 0] - vel[j, 0]
            v1 = vel[i, 1] - vel[j, 1]
            v2 = vel[i, 2] - vel[j, 2]
            if f != 0.0:
                s = -mass[j] * f
                g[0] += s * v0 * d0
                g[1] += s * v0 * d1
                g[2] += s * v0 * d2
                g[3] += s * v1 * d0
                g[4] += s * v1 * d1
                g[5] += s * v1 * d2
                g[6] += s * v2 * d0
                g[7] += s * v2 * d1
                g[8] += s * v2 * d2
                w_ij = (v0 * d0 + v1 * d1 + v2 * d2) / np.sqrt(r2)
                c = 0.5 * (cs[i] + cs[j]) - min(0.0, w_ij)
                if c > vs:
                    vs = c
        # a particle with no neighbour (density 0): no gradient, no R (the sums are 0)
        inv = 1.0 / rho[i] if rho[i] > 0.0 else 0.0
        for a in range(9):
            grad[t, a] = g[a] * inv
        r_out[t] = rr * inv
        vs_out[t] = vs
    return grad, r_out, vs_out


def cullen_dehnen_alpha(alpha_old, div_new, div_old, grad, r_sign, vsig, h, dt, dim,
                        alpha_max, alpha_min, ell=0.05):
    """The new alpha_i of the Cullen & Dehnen (2010) switch (their eq. 12-16).

    A_i = xi_i max(-d(div v_i)/dt, 0), d(div v)/dt from two evaluations dt apart,
    xi_i = |2 (1 - R_i)^4 div v_i|^2 / (|2 (1 - R_i)^4 div v_i|^2 + S_i:S_i) with S the
    traceless symmetric velocity gradient, alpha_loc = alpha_max h^2 A / (v_sig^2 + h^2 A);
    alpha_i jumps to alpha_loc when that is larger, else decays towards it on
    tau_i = h_i / (2 ell v_sig,i); never below alpha_min.
    """
    g = grad.reshape(-1, 3, 3)[:, :dim, :dim]
    sym = 0.5 * (g + np.transpose(g, (0, 2, 1)))
    trace = np.trace(sym, axis1=1, axis2=2)
    shear = sym - trace[:, None, None] / dim * np.eye(dim)
    ss = np.sum(shear * shear, axis=(1, 2))
    lim = (2.0 * (1.0 - r_sign) ** 4 * div_new) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        xi = np.where(lim + ss > 0, lim / (lim + ss), 0.0)
        ddiv = (div_new - div_old) / dt if dt > 0 else np.zeros_like(div_new)
        a_src = xi * np.maximum(-ddiv, 0.0)
        h2a = h * h * a_src
        loc = np.where(h2a > 0, alpha_max * h2a / (vsig * vsig + h2a), 0.0)
        tau = np.where(vsig > 0, h / (2.0 * ell * vsig), np.inf)
        decayed = loc + (alpha_old - loc) * np.exp(-dt / tau)
    new = np.where(alpha_old < loc, loc, decayed)
    return np.clip(new, alpha_min, alpha_max)
