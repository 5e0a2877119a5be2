"""Exact Riemann solver for the 1D Euler equations of an ideal gas.

The method of Toro (2009), *Riemann Solvers and Numerical Methods for Fluid
Dynamics*, chapter 4: the star pressure p* is the root of

    f(p) = f_L(p) + f_R(p) + (u_R - u_L) = 0,

with, for K = L, R (A_K = 2 / ((gamma+1) rho_K), B_K = (gamma-1)/(gamma+1) p_K),

    f_K(p) = (p - p_K) sqrt(A_K / (p + B_K))                      if p > p_K (shock)
    f_K(p) = 2 c_K / (gamma-1) ((p / p_K)^((gamma-1)/(2 gamma)) - 1)  otherwise (rarefaction)

and u* = (u_L + u_R)/2 + (f_R(p*) - f_L(p*))/2.  f is monotone increasing
and concave, so Newton-Raphson, guarded by a bracket, always converges.

This is the reference for the Sod (B1) and blast-wave (B2) tests of the paper.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["RiemannSolution"]

# Newton stops when the relative change of p* is below this; f is smooth and
# the iteration quadratic, so reaching round-off costs only a few more steps.
_P_TOL = 1e-14
_MAX_ITER = 200


class RiemannSolution:
    """Exact solution of the Riemann problem with states L (x < x0) and R (x > x0).

    Parameters
    ----------
    rho_l, u_l, p_l : float
        Density, velocity and pressure left of the discontinuity.
    rho_r, u_r, p_r : float
        The same right of it.
    gamma : float
        Ratio of specific heats, > 1.
    x0 : float, optional
        Position of the initial discontinuity at t = 0 (default 0.0).

    Attributes
    ----------
    p_star, u_star : float
        Pressure and velocity of the star region between the two outer waves.
    rho_star_l, rho_star_r : float
        Density left and right of the contact discontinuity.
    left_wave, right_wave : str
        ``'shock'`` or ``'rarefaction'``.
    iterations : int
        Newton iterations used for p*.

    Raises
    ------
    ValueError
        If gamma <= 1, a density or pressure is not positive, or the states
        would generate a vacuum (2 (c_L + c_R) / (gamma - 1) <= u_R - u_L).
    """

    def __init__(self, rho_l, u_l, p_l, rho_r, u_r, p_r, gamma, x0=0.0):
        self.rho_l, self.u_l, self.p_l = float(rho_l), float(u_l), float(p_l)
        self.rho_r, self.u_r, self.p_r = float(rho_r), float(u_r), float(p_r)
        self.gamma = float(gamma)
        self.x0 = float(x0)
        if not self.gamma > 1.0:
            raise ValueError(f"gamma must be > 1, got {gamma!r}")
        for name, v in (("rho_l", self.rho_l), ("p_l", self.p_l),
                        ("rho_r", self.rho_r), ("p_r", self.p_r)):
            if not (v > 0.0 and math.isfinite(v)):
                raise ValueError(f"{name} must be positive and finite, got {v!r}")
        g = self.gamma
        self.c_l = math.sqrt(g * self.p_l / self.rho_l)
        self.c_r = math.sqrt(g * self.p_r / self.rho_r)
        du = self.u_r - self.u_l
        critical = 2.0 * (self.c_l + self.c_r) / (g - 1.0)
        if not critical > du:
            raise ValueError(
                "the states generate a vacuum: the pressure-positivity condition "
                f"2 (c_L + c_R) / (gamma - 1) > u_R - u_L fails "
                f"({critical:.6g} <= {du:.6g})")

        self.p_star, self.iterations = self._solve_star_pressure()
        f_l, _ = self._pressure_function(self.p_star, self.rho_l, self.p_l, self.c_l)
        f_r, _ = self._pressure_function(self.p_star, self.rho_r, self.p_r, self.c_r)
        self.u_star = 0.5 * (self.u_l + self.u_r) + 0.5 * (f_r - f_l)

        g6 = (g - 1.0) / (g + 1.0)
        # Left wave (Toro 4.4.1): shock if p* > p_L, else rarefaction.
        ratio = self.p_star / self.p_l
        if ratio > 1.0:
            self.left_wave = "shock"
            self.rho_star_l = self.rho_l * (ratio + g6) / (g6 * ratio + 1.0)
            self._s_l = self.u_l - self.c_l * math.sqrt(
                (g + 1.0) / (2.0 * g) * ratio + (g - 1.0) / (2.0 * g))
        else:
            self.left_wave = "rarefaction"
            self.rho_star_l = self.rho_l * ratio ** (1.0 / g)
            c_star_l = self.c_l * ratio ** ((g - 1.0) / (2.0 * g))
            self._head_l = self.u_l - self.c_l
            self._tail_l = self.u_star - c_star_l
        ratio = self.p_star / self.p_r
        if ratio > 1.0:
            self.right_wave = "shock"
            self.rho_star_r = self.rho_r * (ratio + g6) / (g6 * ratio + 1.0)
            self._s_r = self.u_r + self.c_r * math.sqrt(
                (g + 1.0) / (2.0 * g) * ratio + (g - 1.0) / (2.0 * g))
        else:
            self.right_wave = "rarefaction"
            self.rho_star_r = self.rho_r * ratio ** (1.0 / g)
            c_star_r = self.c_r * ratio ** ((g - 1.0) / (2.0 * g))
            self._head_r = self.u_r + self.c_r
            self._tail_r = self.u_star + c_star_r

    # -- star pressure ---------------------------------------------------------

    def _pressure_function(self, p, rho_k, p_k, c_k):
        """f_K(p) and its derivative (Toro eq. 4.6-4.7, 4.37)."""
        g = self.gamma
        if p > p_k:
            a = 2.0 / ((g + 1.0) * rho_k)
            b = (g - 1.0) / (g + 1.0) * p_k
            q = math.sqrt(a / (p + b))
            return (p - p_k) * q, q * (1.0 - 0.5 * (p - p_k) / (b + p))
        r = p / p_k
        # r^z - 1 by expm1: as gamma -> 1 the prefactor 2 c / (gamma - 1) grows like
        # 1/(gamma - 1) and r^z - 1 cancels (gamma = 1.001: f noisy at 1e-13 relative,
        # so Newton never met _P_TOL)
        f = 2.0 * c_k / (g - 1.0) * math.expm1((g - 1.0) / (2.0 * g) * math.log(r))
        df = r ** (-(g + 1.0) / (2.0 * g)) / (rho_k * c_k)
        return f, df

    def _f(self, p):
        fl, dfl = self._pressure_function(p, self.rho_l, self.p_l, self.c_l)
        fr, dfr = self._pressure_function(p, self.rho_r, self.p_r, self.c_r)
        return fl + fr + (self.u_r - self.u_l), dfl + dfr

    def _solve_star_pressure(self):
        g = self.gamma
        z = (g - 1.0) / (2.0 * g)
        # Two-rarefaction guess (Toro eq. 4.46): exact when both waves are
        # rarefactions, positive whenever no vacuum forms.
        num = self.c_l + self.c_r - 0.5 * (g - 1.0) * (self.u_r - self.u_l)
        den = self.c_l / self.p_l ** z + self.c_r / self.p_r ** z
        p = (num / den) ** (1.0 / z)
        # Bracket [lo, hi] with f(lo) < 0 < f(hi): f(0+) < 0 by the vacuum
        # check, so lo = 0 works; a Newton step leaving the bracket (possible
        # on the first step from above, where the tangent overshoots towards
        # p < 0) is replaced by bisection.
        lo, hi = 0.0, math.inf
        for it in range(1, _MAX_ITER + 1):
            f, df = self._f(p)
            if f == 0.0:
                return p, it
            if f < 0.0:
                lo = p
            else:
                hi = p
            p_new = p - f / df
            if abs(p_new - p) <= _P_TOL * p:
                return p_new, it
            if not (lo < p_new < hi):
                p_new = 0.5 * (lo + hi) if math.isfinite(hi) else 2.0 * p
            p = p_new
        raise RuntimeError(f"star pressure did not converge in {_MAX_ITER} iterations")

    # -- waves -----------------------------------------------------------------

    def wave_speeds(self) -> dict:
        """Speeds of the waves: the keys of :meth:`wave_positions`."""
        out = {}
        if self.left_wave == "shock":
            out["left_shock"] = self._s_l
        else:
            out["left_head"] = self._head_l
            out["left_tail"] = self._tail_l
        out["contact"] = self.u_star
        if self.right_wave == "shock":
            out["right_shock"] = self._s_r
        else:
            out["right_tail"] = self._tail_r
            out["right_head"] = self._head_r
        return out

    def wave_positions(self, t) -> dict:
        """Positions of the waves at time t, ordered left to right.

        Keys: ``'left_shock'`` or ``'left_head'`` and ``'left_tail'`` (the
        rarefaction's head, which moves into the undisturbed left state, and
        its tail, next to the star region); ``'contact'``; ``'right_shock'``
        or ``'right_tail'`` and ``'right_head'``.
        """
        return {k: self.x0 + s * float(t) for k, s in self.wave_speeds().items()}

    def shock_position(self, t) -> float:
        """Position at time t of the right-facing shock (the right wave).

        Raises
        ------
        ValueError
            If the right wave is a rarefaction (p* <= p_R).
        """
        if self.right_wave != "shock":
            raise ValueError(
                f"no right shock: the right wave is a rarefaction (p* = {self.p_star:.6g} "
                f"<= p_R = {self.p_r:.6g})")
        return self.x0 + self._s_r * float(t)

    # -- sampling --------------------------------------------------------------

    def sample(self, x, t):
        """The solution at positions x and time t (Toro section 4.5).

        Parameters
        ----------
        x : array_like
            Positions.
        t : float
            Time, >= 0; at t = 0 the initial states are returned.

        Returns
        -------
        rho, u, p, e : numpy.ndarray
            Density, velocity, pressure and specific internal energy
            e = p / ((gamma - 1) rho), each of the shape of x.
        """
        x = np.asarray(x, dtype=np.float64)
        t = float(t)
        if t < 0.0:
            raise ValueError(f"t must be >= 0, got {t!r}")
        g = self.gamma
        rho = np.empty_like(x)
        u = np.empty_like(x)
        p = np.empty_like(x)
        if t == 0.0:
            left = x < self.x0
            rho[...] = np.where(left, self.rho_l, self.rho_r)
            u[...] = np.where(left, self.u_l, self.u_r)
            p[...] = np.where(left, self.p_l, self.p_r)
            return rho, u, p, p / ((g - 1.0) * rho)
        s = (x - self.x0) / t

        def fill(mask, r, v, q):
            rho[mask], u[mask], p[mask] = r, v, q

        left_of_contact = s <= self.u_star
        # Left of the contact.
        if self.left_wave == "shock":
            fill(left_of_contact & (s <= self._s_l), self.rho_l, self.u_l, self.p_l)
            fill(left_of_contact & (s > self._s_l), self.rho_star_l, self.u_star, self.p_star)
        else:
            fill(left_of_contact & (s <= self._head_l), self.rho_l, self.u_l, self.p_l)
            fill(left_of_contact & (s > self._tail_l), self.rho_star_l, self.u_star, self.p_star)
            fan = left_of_contact & (s > self._head_l) & (s <= self._tail_l)
            w = 2.0 / (g + 1.0) + (g - 1.0) / ((g + 1.0) * self.c_l) * (self.u_l - s[fan])
            fill(fan, self.rho_l * w ** (2.0 / (g - 1.0)),
                 2.0 / (g + 1.0) * (self.c_l + 0.5 * (g - 1.0) * self.u_l + s[fan]),
                 self.p_l * w ** (2.0 * g / (g - 1.0)))
        # Right of the contact.
        right = ~left_of_contact
        if self.right_wave == "shock":
            fill(right & (s >= self._s_r), self.rho_r, self.u_r, self.p_r)
            fill(right & (s < self._s_r), self.rho_star_r, self.u_star, self.p_star)
        else:
            fill(right & (s >= self._head_r), self.rho_r, self.u_r, self.p_r)
            fill(right & (s < self._tail_r), self.rho_star_r, self.u_star, self.p_star)
            fan = right & (s >= self._tail_r) & (s < self._head_r)
            w = 2.0 / (g + 1.0) - (g - 1.0) / ((g + 1.0) * self.c_r) * (self.u_r - s[fan])
            fill(fan, self.rho_r * w ** (2.0 / (g - 1.0)),
                 2.0 / (g + 1.0) * (-self.c_r + 0.5 * (g - 1.0) * self.u_r + s[fan]),
                 self.p_r * w ** (2.0 * g / (g - 1.0)))
        return rho, u, p, p / ((g - 1.0) * rho)

    def __repr__(self):
        return (f"RiemannSolution(p*={self.p_star:.6g}, u*={self.u_star:.6g}, "
                f"rho*L={self.rho_star_l:.6g}, rho*R={self.rho_star_r:.6g}, "
                f"{self.left_wave}|contact|{self.right_wave}, gamma={self.gamma:g})")
