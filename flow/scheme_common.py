"""The formulas of Section 5 that the closed and the open scheme share, point by point.

A closed curve of ``N`` points has the edges ``0..N-1`` (edge 0 joins ``x_{N-1}`` and
``x_0``); an open curve of ``n = N + 1`` points has the edges ``1..N`` (entry 0 of its edge
rows is not an edge). The functions below take the first edge, ``first`` (0 closed, 1
open), and otherwise read the same rows of the work block ``wk`` (:mod:`flow.codes`):
the normal velocity of the law on the edges and at the points, the shape terms of the
tangential velocity (3.3), the interior rows of the linear system, the time step (5.1) and
the check that every velocity is finite. :mod:`flow.scheme` and :mod:`flow.scheme_open`
differ only around them: the closure of a closed curve, the end conditions of an open one.

This module is a template, like :mod:`flow.scheme`: it calls the law of the module ``law``
of its own package, and :mod:`flow.codegen` copies it unchanged into each generated package.

References
----------
D. Sevcovic, S. Yazaki, Evolution of plane curves with a curvature adjusted tangential
velocity, Japan J. Indust. Appl. Math. 28 (2011) 413-442, Section 5.
"""

from __future__ import annotations

import math

from numba import njit

from flow.codes import (
    ALPHA, BETA, BETA_DUAL, C_INFO, DIAG, F_DUAL, F_TERM, FAIL_NONFINITE, K, K_DUAL, LOWER, NU,
    NU_DUAL, PHI, PSI, R, R_DUAL, REACHED, RHS1, RHS2, UPPER, W_DUAL,
)

from .law import law_f, law_w, shape_dphi, shape_phi

# As in flow.scheme: cache only inside a generated package (flow.codegen).
_CACHE = __name__ != "flow.scheme_common"


@njit(cache=_CACHE, error_model="numpy")
def normal_velocities(x, wk, t, length, area, law, first):
    """The law's normal velocity on the edges ``first..n-1`` and at every point, into ``wk``.

    Notes
    -----
    ``beta_i = w(x*_i, nu_i, k_i) k_i + F(x*_i, nu_i)`` on edge ``i`` (midpoint ``x*_i`` of
    ``x_{i-1}`` and ``x_i``, cyclically); ``w*_i = w(x_i, nu*_i, k*_i)``,
    ``F*_i = F(x_i, nu*_i)`` and ``beta*_i = w*_i k*_i + F*_i`` at point ``i``.
    """
    n = x.shape[0]
    for i in range(n):
        if i >= first:
            j = i - 1 if i > 0 else n - 1
            xm1 = 0.5 * (x[j, 0] + x[i, 0])
            xm2 = 0.5 * (x[j, 1] + x[i, 1])
            nu, k = wk[NU, i], wk[K, i]
            wk[BETA, i] = (law_w(xm1, xm2, nu, k, t, length, area, law) * k
                           + law_f(xm1, xm2, nu, t, length, area, law))
        nu_dual, k_dual = wk[NU_DUAL, i], wk[K_DUAL, i]
        wd = law_w(x[i, 0], x[i, 1], nu_dual, k_dual, t, length, area, law)
        fd = law_f(x[i, 0], x[i, 1], nu_dual, t, length, area, law)
        wk[W_DUAL, i] = wd
        wk[F_DUAL, i] = fd
        wk[BETA_DUAL, i] = wd * k_dual + fd


@njit(cache=_CACHE, error_model="numpy")
def shape_terms(wk, n, first, length, settings, law):
    """``phi(k_i)`` and ``f_i`` on the edges ``first..n-1`` into ``wk``, and ``omega``.

    Returns ``(omega, sum_i phi(k_i) r_i, sum_i f_i r_i)``. The row PSI must hold
    ``(d_s* beta)`` at the points (it is left as it is).

    Notes
    -----
    ``(d_s d_s* beta)_i = ((d_s* beta)_i - (d_s* beta)_{i-1}) / r_i``,
    ``f_i = ((d_s d_s* beta)_i + k_i^2 beta_i) phi'(k_i) - k_i beta_i phi(k_i)`` and
    ``omega = kappa1 + kappa2 <k beta>``, ``<k beta> = sum_i k_i beta_i r_i / L``.
    """
    sum_kbeta = 0.0
    sum_phi = 0.0
    sum_f = 0.0
    for i in range(first, n):
        im = i - 1 if i > 0 else n - 1
        r, k = wk[R, i], wk[K, i]
        d2beta = (wk[PSI, i] - wk[PSI, im]) / r
        ph = shape_phi(k, law)
        kb = k * wk[BETA, i]
        f = (d2beta + k * kb) * shape_dphi(k, law) - kb * ph
        wk[PHI, i] = ph
        wk[F_TERM, i] = f
        sum_kbeta += kb * r
        sum_phi += ph * r
        sum_f += f * r
    omega = settings.kappa1 + settings.kappa2 * sum_kbeta / length
    return omega, sum_phi, sum_f


@njit(cache=_CACHE, error_model="numpy")
def system_rows(x, wk, tau, first, stop):
    """The rows ``first..stop-1`` of the step's linear system (Section 5) into ``wk``.

    Notes
    -----
    ``-a_- tau x_{i-1} + (1 - a_0 tau) x_i - a_+ tau x_{i+1} = x_i + tau F*_i n*_i`` with
    ``a_- = b / r_i - a``, ``a_+ = b / r_{i+1} + a``, ``a_0 = -(a_- + a_+)``,
    ``a = alpha_i / (2 r*_i)``, ``b = w*_i / r*_i``, ``n*_i = (-sin nu*_i, cos nu*_i)``
    (indices modulo the number of points).
    """
    n = x.shape[0]
    for i in range(first, stop):
        ip = i + 1 if i < n - 1 else 0
        rd = wk[R_DUAL, i]
        a = wk[ALPHA, i] / (2.0 * rd)
        b = wk[W_DUAL, i] / rd
        a_minus = b / wk[R, i] - a
        a_plus = b / wk[R, ip] + a
        wk[LOWER, i] = -tau * a_minus
        wk[UPPER, i] = -tau * a_plus
        wk[DIAG, i] = 1.0 + tau * (a_minus + a_plus)
        fn = tau * wk[F_DUAL, i]
        if fn != 0.0:
            nud = wk[NU_DUAL, i]
            wk[RHS1, i] = x[i, 0] - fn * math.sin(nud)
            wk[RHS2, i] = x[i, 1] + fn * math.cos(nud)
        else:
            # No forcing: spare the sine and cosine of nu* (a third of the step's trigonometry).
            wk[RHS1, i] = x[i, 0]
            wk[RHS2, i] = x[i, 1]


@njit(cache=_CACHE, error_model="numpy")
def adaptive_step(wk, n, lam, first):
    """The time step (5.1): ``r_min / (4 (1 + lambda)) (w*_max / r_min + |alpha|_max / 2)^-1``.

    ``r_min`` over the edges ``first..n-1``, the maxima over all ``n`` points.
    """
    r_min = wk[R, first]
    for i in range(first + 1, n):
        if wk[R, i] < r_min:
            r_min = wk[R, i]
    w_max = wk[W_DUAL, 0]
    a_max = abs(wk[ALPHA, 0])
    for i in range(1, n):
        if wk[W_DUAL, i] > w_max:
            w_max = wk[W_DUAL, i]
        if abs(wk[ALPHA, i]) > a_max:
            a_max = abs(wk[ALPHA, i])
    return r_min / (4.0 * (1.0 + lam)) / (w_max / r_min + 0.5 * a_max)


@njit(cache=_CACHE, error_model="numpy")
def check_finite(wk, n, clock):
    """REACHED if ``alpha``, ``beta``, ``w*`` and ``F*`` are finite at all ``n`` points, else
    FAIL_NONFINITE with the first point where one is not in ``clock[C_INFO]``."""
    # One sum is finite only if every term is; look for the culprit only then.
    total = 0.0
    for i in range(n):
        total += (abs(wk[ALPHA, i]) + abs(wk[BETA, i]) + abs(wk[W_DUAL, i])
                  + abs(wk[F_DUAL, i]))
    if not math.isfinite(total):
        bad = 0
        for i in range(n):
            if not (math.isfinite(wk[ALPHA, i]) and math.isfinite(wk[BETA, i])
                    and math.isfinite(wk[W_DUAL, i]) and math.isfinite(wk[F_DUAL, i])):
                bad = i
                break
        clock[C_INFO] = bad
        return FAIL_NONFINITE
    return REACHED
