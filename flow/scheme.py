"""The semi-implicit flowing finite volume scheme of Section 5, compiled.

:func:`advance` repeats the step of Section 5 until a target time, a stopping
rule or a breakdown, without returning to Python: the normal velocity law and
the shape function come in as compiled functions (see :mod:`flow.codegen`).

The functions here are the one source of the time loop. :mod:`flow.codegen`
copies them (see :data:`LOOP_FUNCTIONS`) into each generated kernel module,
next to the law they run, and compiles them there with ``cache=True``: numba's
on-disk cache cannot hold one function specialised for functions from other,
generated modules (numba issue #2956), but it can hold a module's own.

Work arrays live in one ``(NWORK, N)`` float64 array, rows named below.

References
----------
D. Sevcovic, S. Yazaki, Evolution of plane curves with a curvature adjusted
tangential velocity, Japan J. Indust. Appl. Math. 28 (2011) 413-442, Section 5.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from flow.kernels import TWO_PI, polygon_geometry, solve_cyclic_tridiagonal

# Rows of the work array.
R, TX, TY, NU, NU_DUAL, R_DUAL, K, K_DUAL = 0, 1, 2, 3, 4, 5, 6, 7
BETA, W_DUAL, F_DUAL, ALPHA, PHI, DPHI, F_TERM, PSI = 8, 9, 10, 11, 12, 13, 14, 15
LOWER, DIAG, UPPER, RHS1, RHS2, OUT1, OUT2, WORK_C, WORK_Z = 16, 17, 18, 19, 20, 21, 22, 23, 24
PHI_DUAL, BETA_DUAL = 25, 26
NWORK = 27

# Tangential modes.
TANGENTIAL_NONE, TANGENTIAL_ADJUSTED, TANGENTIAL_CRYSTALLINE = 0, 1, 2

# Status codes returned by advance(); >= 0 is a regular end, < 0 a breakdown.
REACHED, STOP_AREA, STOP_STATIONARY, MAX_STEPS = 0, 1, 2, 3
FAIL_NONFINITE, FAIL_COLLAPSE, FAIL_TURNING, FAIL_STEP, FAIL_CURVATURE, FAIL_SINGULAR = (
    -1, -2, -3, -4, -5, -6,
)

# Indices of the state vector passed in and out of advance().
S_T, S_STEP, S_A_PREV, S_L_PREV, S_HAS_PREV, S_DT, S_INFO, S_LENGTH, S_AREA, S_OMEGA = range(10)
NSTATE = 10


# Module constants the copied loop refers to (imported by the generated modules).
CONSTANT_NAMES = (
    "R", "TX", "TY", "NU", "NU_DUAL", "R_DUAL", "K", "K_DUAL", "BETA", "W_DUAL", "F_DUAL",
    "ALPHA", "PHI", "DPHI", "F_TERM", "PSI", "LOWER", "DIAG", "UPPER", "RHS1", "RHS2", "OUT1",
    "OUT2", "WORK_C", "WORK_Z", "PHI_DUAL", "BETA_DUAL", "NWORK", "TANGENTIAL_NONE",
    "TANGENTIAL_ADJUSTED", "TANGENTIAL_CRYSTALLINE", "REACHED", "STOP_AREA", "STOP_STATIONARY",
    "MAX_STEPS", "FAIL_NONFINITE", "FAIL_COLLAPSE", "FAIL_TURNING", "FAIL_STEP",
    "FAIL_CURVATURE", "FAIL_SINGULAR", "S_T", "S_STEP", "S_A_PREV", "S_L_PREV", "S_HAS_PREV",
    "S_DT", "S_INFO", "S_LENGTH", "S_AREA", "S_OMEGA", "NSTATE",
)


def make_work(n: int) -> np.ndarray:
    """Allocate the work array for a polygon of ``n`` vertices."""
    return np.zeros((NWORK, n))


@njit(error_model="numpy")
def compute_velocities(x, wk, law_w, law_f, shape_phi, shape_dphi, img, box,
                       tangential, kappa1, kappa2):
    """Geometry, normal and tangential velocities of the polygon ``x`` into ``wk``.

    Returns ``(length, area, turning, i_min, omega, info)`` where ``info`` is -1, or
    the vertex where the crystalline velocity met ``k* <= 0``.

    Notes
    -----
    ``beta_i = w(x*_i, nu_i, k_i) k_i + F(x*_i, nu_i)`` on edges (midpoint ``x*_i``);
    ``w*_i = w(x_i, nu*_i, k*_i)`` and ``F*_i = F(x_i, nu*_i)`` at vertices.
    ``f_i = ((d_s d_s* beta)_i + k_i^2 beta_i) phi'(k_i) - k_i beta_i phi(k_i)``,
    ``psi_i = <f>/<phi> phi(k_i) r_i - f_i r_i + (L <phi> / N - phi(k_i) r_i) omega``,
    ``phi(k*_i) alpha_i = c + sum_{l=1}^{i} psi_l`` with ``c`` from ``<phi alpha> = 0``.
    """
    n = x.shape[0]
    r = wk[R]
    r_dual = wk[R_DUAL]
    nu = wk[NU]
    nu_dual = wk[NU_DUAL]
    k = wk[K]
    k_dual = wk[K_DUAL]
    beta = wk[BETA]
    alpha = wk[ALPHA]
    length, area, turning, i_min = polygon_geometry(
        x, r, wk[TX], wk[TY], nu, nu_dual, r_dual, k, k_dual)
    for i in range(n):
        j = i - 1 if i > 0 else n - 1
        xm1 = 0.5 * (x[j, 0] + x[i, 0])
        xm2 = 0.5 * (x[j, 1] + x[i, 1])
        beta[i] = law_w(xm1, xm2, nu[i], k[i], img, box) * k[i] + law_f(xm1, xm2, nu[i], img, box)
        wd = law_w(x[i, 0], x[i, 1], nu_dual[i], k_dual[i], img, box)
        fd = law_f(x[i, 0], x[i, 1], nu_dual[i], img, box)
        wk[W_DUAL, i] = wd
        wk[F_DUAL, i] = fd
        wk[BETA_DUAL, i] = wd * k_dual[i] + fd
    omega = 0.0
    info = -1
    if tangential == TANGENTIAL_NONE:
        for i in range(n):
            alpha[i] = 0.0
    elif tangential == TANGENTIAL_CRYSTALLINE:
        # alpha = -d_s beta / k (Example 3), at vertex i from the edges i and i+1.
        for i in range(n):
            ip = i + 1 if i < n - 1 else 0
            if not k_dual[i] > 0.0:
                info = i
            alpha[i] = -(beta[ip] - beta[i]) / (r_dual[i] * k_dual[i])
    else:
        phi = wk[PHI]
        f_term = wk[F_TERM]
        psi = wk[PSI]
        sum_kbeta = 0.0
        sum_phi = 0.0
        sum_f = 0.0
        for i in range(n):
            im = i - 1 if i > 0 else n - 1
            ip = i + 1 if i < n - 1 else 0
            ds_plus = (beta[ip] - beta[i]) / r_dual[i]
            ds_minus = (beta[i] - beta[im]) / r_dual[im]
            d2beta = (ds_plus - ds_minus) / r[i]
            ph = shape_phi(k[i])
            phi[i] = ph
            kb = k[i] * beta[i]
            f_term[i] = (d2beta + k[i] * kb) * shape_dphi(k[i]) - kb * ph
            sum_kbeta += kb * r[i]
            sum_phi += ph * r[i]
            sum_f += f_term[i] * r[i]
        omega = kappa1 + kappa2 * sum_kbeta / length
        ratio = sum_f / sum_phi  # <f> / <phi>
        mean_phi_r = sum_phi / n  # L <phi> / N
        partial = 0.0
        weighted = 0.0
        for i in range(1, n):
            psi_i = ratio * phi[i] * r[i] - f_term[i] * r[i] + (mean_phi_r - phi[i] * r[i]) * omega
            partial += psi_i
            psi[i] = partial
            weighted += partial * r_dual[i]
        psi[0] = 0.0
        c = -weighted / length
        for i in range(n):
            alpha[i] = (c + psi[i]) / shape_phi(k_dual[i])
    return length, area, turning, i_min, omega, info


@njit(error_model="numpy")
def adaptive_step(wk, n, lam):
    """The time step (5.1): ``r_min / (4 (1 + lambda)) (w*_max / r_min + |alpha|_max / 2)^-1``."""
    r_min = wk[R, 0]
    w_max = wk[W_DUAL, 0]
    a_max = abs(wk[ALPHA, 0])
    for i in range(1, n):
        if wk[R, i] < r_min:
            r_min = wk[R, i]
        if wk[W_DUAL, i] > w_max:
            w_max = wk[W_DUAL, i]
        if abs(wk[ALPHA, i]) > a_max:
            a_max = abs(wk[ALPHA, i])
    return r_min / (4.0 * (1.0 + lam)) / (w_max / r_min + 0.5 * a_max)


@njit(error_model="numpy")
def semi_implicit_step(x, x_new, wk, tau):
    """One step of Section 5 from the velocities in ``wk``; returns the smallest pivot.

    Notes
    -----
    ``-a_- tau x_{i-1} + (1 - a_0 tau) x_i - a_+ tau x_{i+1} = x_i + tau F*_i n*_i`` with
    ``a_- = b / r_i - a``, ``a_+ = b / r_{i+1} + a``, ``a_0 = -(a_- + a_+)``,
    ``a = alpha_i / (2 r*_i)``, ``b = w*_i / r*_i``, ``n*_i = (-sin nu*_i, cos nu*_i)``.
    """
    n = x.shape[0]
    for i in range(n):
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
    pivot = solve_cyclic_tridiagonal(wk[LOWER], wk[DIAG], wk[UPPER], wk[RHS1], wk[RHS2],
                                     wk[OUT1], wk[OUT2], wk[WORK_C], wk[WORK_Z])
    for i in range(n):
        x_new[i, 0] = wk[OUT1, i]
        x_new[i, 1] = wk[OUT2, i]
    return pivot


@njit(error_model="numpy")
def advance(x, x_prev, wk, state, target, land_on_target, max_steps,
            dt_fixed, lam, tangential, kappa1, kappa2,
            law_w, law_f, shape_phi, shape_dphi, img, box,
            area0, stop_area_ratio, stop_stationary, collapse_ratio, dt_floor):
    """Step the polygon ``x`` in place until ``state[S_T] >= target`` or a rule ends the run.

    Parameters
    ----------
    x : ndarray of shape (N, 2)
        The current polygon, overwritten with the new one.
    x_prev : ndarray of shape (N, 2)
        Receives the last polygon that passed every check (the state kept on breakdown).
    state : ndarray of shape (NSTATE,)
        ``t, step, A_prev, L_prev, has_prev, dt, info, L, A, omega`` in and out.
    target : float
        Time to reach; with ``land_on_target`` the last step is shortened to land on it.
    dt_fixed : float
        The fixed time step, or ``<= 0`` for the adaptive step (5.1) with ``lam``.
    stop_area_ratio, stop_stationary : float
        ``A / A0 < stop_area_ratio`` and ``|A/A_prev - 1|, |L/L_prev - 1| < stop_stationary``
        end the run (0 disables).
    collapse_ratio : float
        An edge shorter than ``collapse_ratio * L / N`` is a breakdown.

    Returns
    -------
    status : int
        One of the status codes of this module; ``state[S_INFO]`` holds the edge or vertex
        concerned by a breakdown.
    """
    n = x.shape[0]
    t = state[S_T]
    step = int(state[S_STEP])
    a_prev = state[S_A_PREV]
    l_prev = state[S_L_PREV]
    has_prev = state[S_HAS_PREV] > 0.0
    steps_here = 0
    status = REACHED
    # Two buffers swap roles each step: `cur` is the polygon being checked, `other` the
    # last one that passed every check (kept on breakdown).
    cur = x
    other = x_prev
    while True:
        length, area, turning, i_min, omega, info = compute_velocities(
            cur, wk, law_w, law_f, shape_phi, shape_dphi, img, box, tangential, kappa1, kappa2)
        state[S_LENGTH] = length
        state[S_AREA] = area
        state[S_OMEGA] = omega
        if not (math.isfinite(length) and math.isfinite(area)):
            status = FAIL_NONFINITE
            state[S_INFO] = -1
            break
        if wk[R, i_min] < collapse_ratio * length / n:
            status = FAIL_COLLAPSE
            state[S_INFO] = i_min
            break
        if abs(turning - TWO_PI) > 0.5 * math.pi:
            status = FAIL_TURNING
            state[S_INFO] = turning
            break
        if info >= 0:
            status = FAIL_CURVATURE
            state[S_INFO] = info
            break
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
            status = FAIL_NONFINITE
            state[S_INFO] = bad
            break
        if has_prev:
            if stop_area_ratio > 0.0 and area / area0 < stop_area_ratio:
                status = STOP_AREA
                break
            if (stop_stationary > 0.0 and abs(area / a_prev - 1.0) < stop_stationary
                    and abs(length / l_prev - 1.0) < stop_stationary):
                status = STOP_STATIONARY
                break
        if t >= target:
            status = REACHED
            break
        if steps_here >= max_steps:
            status = MAX_STEPS
            break
        if dt_fixed > 0.0:
            tau = dt_fixed
        else:
            tau = adaptive_step(wk, n, lam)
        if land_on_target and t + tau > target:
            if target - t <= 1e-9 * tau:
                # Rounding in t += tau left a sliver: the target counts as reached.
                t = target
                status = REACHED
                break
            tau = target - t
        if not (tau >= dt_floor and math.isfinite(tau)):
            status = FAIL_STEP
            state[S_INFO] = tau
            break
        pivot = semi_implicit_step(cur, other, wk, tau)
        cur, other = other, cur
        if not pivot > 0.0:
            status = FAIL_SINGULAR
            state[S_INFO] = -1
            break
        if land_on_target and t + tau >= target:
            t = target
        else:
            t += tau
        state[S_DT] = tau
        step += 1
        steps_here += 1
        a_prev = area
        l_prev = length
        has_prev = True
    if steps_here % 2 == 1:
        # `cur` is x_prev's buffer: hand the arrays back in their roles.
        for i in range(n):
            a0 = x[i, 0]
            a1 = x[i, 1]
            x[i, 0] = x_prev[i, 0]
            x[i, 1] = x_prev[i, 1]
            x_prev[i, 0] = a0
            x_prev[i, 1] = a1
    elif steps_here == 0:
        for i in range(n):
            x_prev[i, 0] = x[i, 0]
            x_prev[i, 1] = x[i, 1]
    state[S_T] = t
    state[S_STEP] = step
    state[S_A_PREV] = a_prev
    state[S_L_PREV] = l_prev
    state[S_HAS_PREV] = 1.0 if has_prev else 0.0
    return status


# The loop, in call order; flow.codegen copies their source into each kernel module.
LOOP_FUNCTIONS = (compute_velocities, adaptive_step, semi_implicit_step, advance)
