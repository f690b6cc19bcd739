"""The scheme of Section 5 for an open curve whose ends are fixed, moving or sliding on a wall.

An open curve of ``n = N + 1`` points ``x_0 .. x_N`` has the ``N`` edges ``1..N`` (edge ``i``
joins ``x_{i-1}`` and ``x_i``, as in Section 5) and the same flowing finite volumes as a
closed one at its interior points ``1..N-1``. Its ends, ``x_0`` (the start) and ``x_N`` (the
end), obey a condition each (a row of the ``ends`` array, :mod:`flow.codes`):

``fixed``
    ``x_end`` stays (Dirichlet).
``moving``
    ``x_end = X(t)`` with ``X`` from the law module's ``end_position`` (Dirichlet).
``slide``
    ``x_end`` stays on a line or a circle (the wall) and the curve meets the wall at the
    contact angle ``theta`` (a Neumann condition on the tangent).

What this module does at the ends, and where it differs from the closed scheme:

* **Tangent angle and curvature.** At an interior point ``nu*_i = (nu_i + nu_{i+1}) / 2``.
  At a Dirichlet end ``nu*_0`` is extrapolated linearly in arc length from the first two
  edges, ``nu*_0 = nu_1 - (nu_2 - nu_1) r_1 / (r_1 + r_2)`` (likewise ``nu*_N``); at a
  slide end it is the angle the condition prescribes. Then ``k_i = (nu*_i - nu*_{i-1}) / r_i``
  on every edge, ``k*_i = (k_i + k_{i+1}) / 2`` inside and ``k*_0 = k_1``, ``k*_N = k_N``.
  ``r*_i = (r_i + r_{i+1}) / 2`` inside and ``r*_0 = r_1``, ``r*_N = r_N`` (one-sided).
* **Tangential velocity.** ``alpha`` at an end is what the condition gives: 0 at a fixed
  end, ``V . t*`` at a moving end (``V = X'(t)``), and at a slide end the value that keeps
  the end on the wall, ``alpha = -beta* (n* . q) / (t* . q)`` (``q`` the wall normal on
  the curve's side; 0 for 90 degrees). Inside, (3.3) is integrated from the start with
  ``psi_i = (<f>/<phi> + J / (L <phi>)) phi(k_i) r_i - f_i r_i + (L <phi> / N - phi(k_i) r_i)
  omega`` where ``J = phi(k*_N) alpha_N - phi(k*_0) alpha_0``: the term ``J`` is the
  boundary term ``[phi alpha]`` that the derivation of (3.3) drops on a closed curve, and
  ``sum_i psi_i = J`` exactly, so the sum reaches the prescribed ``alpha_N`` and (3.4) is
  not needed (the start value fixes the constant). The second difference of ``beta`` in
  ``f`` uses ``(d_s* beta)_0 = (d_s* beta)_1`` at a Dirichlet end and ``0`` at a slide
  end (the mirror image, exact for 90 degrees on a line).
* **Linear system.** The interior rows are those of the closed scheme; the end rows are
  ``x_0 = X`` for a Dirichlet end and, for a slide end, the wall constraint plus the
  along-wall component of the finite volume row at ``x_0`` written with a ghost point: the
  mirror image of ``x_1`` in the line through ``x_0`` along the prescribed tangent (for
  90 degrees on a line, the reflection in the wall). Interior rows are scalar, the same for
  both coordinates, and are solved by Thomas' algorithm (no periodic closure) for the
  right-hand side and the two unit end responses; the 2 x 2 end blocks then leave a 4 x 4
  system for ``x_0`` and ``x_N``. A circle wall is linearised at the old end point, and
  the new end point is projected onto the wall.

References
----------
D. Sevcovic, S. Yazaki, Japan J. Indust. Appl. Math. 28 (2011) 413-442, Sections 3 and 5.
M. Kolar, M. Benes, D. Sevcovic, Computational analysis of the conserved curvature driven
flow for open curves in the plane, Math. Comput. Simul. 126 (2016) 1-13 (open curves with
fixed ends; its text was not available to us, see docs/open-curves.md).
K. Mikula, J. Urban, M. Kollar, M. Ambroz et al., Semi-automatic segmentation of NATURA
2000 habitats in Sentinel-2 satellite images by evolving open curves, Discrete Contin.
Dyn. Syst. Ser. S 14 (2021) 1033-1046 (flowing finite volumes with Dirichlet ends).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from flow.codes import (
    ALPHA, BETA, BETA_DUAL, C_INFO, DIAG, E_CONDITION, E_COS, E_D1, E_D2, E_P1, E_P2, E_SIDE,
    E_SIN, E_SLOT, END_FIXED, END_MOVING, END_SLIDE_CIRCLE, END_SLIDE_LINE, F_DUAL, F_TERM,
    FAIL_COLLAPSE, FAIL_NONFINITE, K, K_DUAL, LOWER, NU, NU_DUAL, OUT1, OUT2, PHI, PSI, R, R_DUAL,
    RHS1, RHS2, TANGENTIAL_NONE, TX, TY, UNIT1, UNIT2, UPPER, W_DUAL, WORK_C, WORK_Z,
)
from flow.kernels import factor_tridiagonal, polyline_geometry, solve_factored

from .law import end_position, end_velocity, shape_phi
from .scheme_common import check_finite, normal_velocities, shape_terms, system_rows

# As in flow.scheme: cache only inside a generated package (flow.codegen).
_CACHE = __name__ != "flow.scheme_open"


@njit(cache=_CACHE, error_model="numpy")
def wall_normal(end, p1, p2):
    """``q``, the unit normal of the wall of a slide end at ``(p1, p2)``, on the curve's side."""
    side = end[E_SIDE]
    if end[E_CONDITION] == END_SLIDE_LINE:
        return -side * end[E_D2], side * end[E_D1]
    u1 = p1 - end[E_P1]
    u2 = p2 - end[E_P2]
    norm = math.sqrt(u1 * u1 + u2 * u2)
    return side * u1 / norm, side * u2 / norm


@njit(cache=_CACHE, error_model="numpy")
def contact_tangent(end, last, p1, p2):
    """The unit tangent (in the direction of traversal) a slide end prescribes at ``(p1, p2)``.

    The tangent pointing into the curve is ``cos theta e + sin theta q``, with ``q`` the wall
    normal on the curve's side and ``e`` the wall direction on the side of the curve's
    normal; at the last point the traversal runs the other way.
    """
    q1, q2 = wall_normal(end, p1, p2)
    c = end[E_COS]
    s = end[E_SIN]
    if last:
        # e = q rotated by -90 degrees; the traversal tangent is minus the inward one.
        return -(c * q2 + s * q1), -(-c * q1 + s * q2)
    return c * -q2 + s * q1, c * q1 + s * q2


@njit(cache=_CACHE, error_model="numpy")
def end_angle(wk, end, last, n, x):
    """``nu*`` at the first (``last`` False) or last point of the curve (module docstring)."""
    i = n - 1 if last else 1  # the end edge
    j = n - 2 if last else 2  # its neighbour
    p = n - 1 if last else 0  # the end point
    cond = end[E_CONDITION]
    if cond == END_SLIDE_LINE or cond == END_SLIDE_CIRCLE:
        d1, d2 = contact_tangent(end, last, x[p, 0], x[p, 1])
        t1 = wk[TX, i]
        t2 = wk[TY, i]
        return wk[NU, i] + math.atan2(t1 * d2 - t2 * d1, t1 * d1 + t2 * d2)
    ri = wk[R, i]
    return wk[NU, i] - (wk[NU, j] - wk[NU, i]) * ri / (ri + wk[R, j])


@njit(cache=_CACHE, error_model="numpy")
def end_motion(wk, end, p, x, t, beta_dual, law):
    """``(alpha, beta)`` of the end point ``p``: its tangential and normal velocity.

    ``beta_dual`` is the law's ``beta*`` there; a Dirichlet end moves as it is told
    (``V = 0`` or ``X'(t)``), a slide end with the law's normal velocity along the wall.
    """
    cond = end[E_CONDITION]
    nud = wk[NU_DUAL, p]
    t1 = math.cos(nud)
    t2 = math.sin(nud)
    if cond == END_FIXED:
        return 0.0, 0.0
    if cond == END_MOVING:
        v1, v2 = end_velocity(int(end[E_SLOT]), t, law)
        return v1 * t1 + v2 * t2, -v1 * t2 + v2 * t1
    q1, q2 = wall_normal(end, x[p, 0], x[p, 1])
    return -beta_dual * (-t2 * q1 + t1 * q2) / (t1 * q1 + t2 * q2), beta_dual


@njit(cache=_CACHE, error_model="numpy")
def compute_velocities_open(x, wk, t, settings, law, ends):
    """Geometry, normal and tangential velocities of the open polyline ``x`` (n, 2) into ``wk``.

    ``ends`` (2, NEND) are its end conditions. Returns ``(length, area, turning, i_min,
    omega)``: ``area`` is the signed area closed by the chord, ``turning = nu*_N - nu*_0``.

    Notes
    -----
    The closed scheme's formulas (:func:`flow.scheme.compute_velocities`) inside, with the
    end treatment of the module docstring. Entry 0 of the edge rows (R, TX, TY, NU, K,
    BETA, PHI, F_TERM) is not an edge and holds 0.
    """
    n = x.shape[0]
    m = n - 1  # edges
    r = wk[R]
    r_dual = wk[R_DUAL]
    nu = wk[NU]
    nu_dual = wk[NU_DUAL]
    k = wk[K]
    k_dual = wk[K_DUAL]
    beta = wk[BETA]
    alpha = wk[ALPHA]
    length, area, i_min = polyline_geometry(x, r, wk[TX], wk[TY], nu)
    for i in range(1, m):
        nu_dual[i] = 0.5 * (nu[i] + nu[i + 1])
        r_dual[i] = 0.5 * (r[i] + r[i + 1])
    nu_dual[0] = end_angle(wk, ends[0], False, n, x)
    nu_dual[m] = end_angle(wk, ends[1], True, n, x)
    r_dual[0] = r[1]
    r_dual[m] = r[m]
    turning = nu_dual[m] - nu_dual[0]
    k[0] = 0.0
    for i in range(1, n):
        k[i] = (nu_dual[i] - nu_dual[i - 1]) / r[i]
    for i in range(1, m):
        k_dual[i] = 0.5 * (k[i] + k[i + 1])
    k_dual[0] = k[1]
    k_dual[m] = k[m]
    beta[0] = 0.0
    normal_velocities(x, wk, t, length, area, law, 1)
    alpha0, beta0 = end_motion(wk, ends[0], 0, x, t, wk[BETA_DUAL, 0], law)
    alpha1, beta1 = end_motion(wk, ends[1], m, x, t, wk[BETA_DUAL, m], law)
    wk[BETA_DUAL, 0] = beta0
    wk[BETA_DUAL, m] = beta1
    omega = 0.0
    if settings.tangential == TANGENTIAL_NONE:
        for i in range(1, m):
            alpha[i] = 0.0
    else:
        phi = wk[PHI]
        f_term = wk[F_TERM]
        psi = wk[PSI]
        # (d_s* beta) at the points, into PSI for now: one-sided copies or 0 at the ends.
        for i in range(1, m):
            psi[i] = (beta[i + 1] - beta[i]) / r_dual[i]
        slide0 = ends[0, E_CONDITION] >= END_SLIDE_LINE
        slide1 = ends[1, E_CONDITION] >= END_SLIDE_LINE
        psi[0] = 0.0 if slide0 else psi[1]
        psi[m] = 0.0 if slide1 else psi[m - 1]
        phi[0] = 0.0
        f_term[0] = 0.0
        omega, sum_phi, sum_f = shape_terms(wk, n, 1, length, settings, law)
        start = shape_phi(k_dual[0], law) * alpha0
        jump = shape_phi(k_dual[m], law) * alpha1 - start
        ratio = (sum_f + jump) / sum_phi  # <f>/<phi> + J / (L <phi>)
        mean_phi_r = sum_phi / m  # L <phi> / N
        partial = start
        psi[0] = start
        for i in range(1, m):
            partial += (ratio * phi[i] * r[i] - f_term[i] * r[i]
                        + (mean_phi_r - phi[i] * r[i]) * omega)
            psi[i] = partial
            alpha[i] = partial / shape_phi(k_dual[i], law)
        psi[m] = shape_phi(k_dual[m], law) * alpha1
    alpha[0] = alpha0
    alpha[m] = alpha1
    return length, area, turning, i_min, omega


@njit(cache=_CACHE, error_model="numpy")
def check_open(wk, n, length, i_min, collapse_ratio, clock):
    """The breakdown checks of an open curve after its velocities (no turning check)."""
    if not math.isfinite(length):
        clock[C_INFO] = -1
        return FAIL_NONFINITE
    if wk[R, i_min] < collapse_ratio * length / (n - 1):
        clock[C_INFO] = i_min
        return FAIL_COLLAPSE
    return check_finite(wk, n, clock)


@njit(cache=_CACHE, error_model="numpy")
def end_rows(wk, end, last, n, x, tau, t, law, rows, col):
    """The two rows of an end in the 4 x 4 system: ``A x_end + B x_next = c``.

    Writes ``rows[col + a, 0:2] = A[a]``, ``rows[col + a, 2:4] = B[a]`` and ``rows[col + a, 4]
    = c[a]`` for ``a = 0, 1``.
    """
    p = n - 1 if last else 0
    cond = end[E_CONDITION]
    if cond == END_FIXED or cond == END_MOVING:
        if cond == END_FIXED:
            c1 = end[E_P1]
            c2 = end[E_P2]
        else:
            c1, c2 = end_position(int(end[E_SLOT]), t + tau, law)
        rows[col, 0] = 1.0
        rows[col, 1] = 0.0
        rows[col + 1, 0] = 0.0
        rows[col + 1, 1] = 1.0
        for a in range(2):
            rows[col + a, 2] = 0.0
            rows[col + a, 3] = 0.0
        rows[col, 4] = c1
        rows[col + 1, 4] = c2
        return
    # Slide: the wall constraint q . x_end = q . P and the along-wall component of
    # diag x_end - tau a_out ghost - tau a_in x_next = x_end + tau F* n*, with the ghost
    # (I - 2 d d^T) x_next + 2 d d^T x_end (d the prescribed tangent at the old point).
    e = n - 1 if last else 1  # the end edge
    q1, q2 = wall_normal(end, x[p, 0], x[p, 1])
    e1 = -q2
    e2 = q1
    if cond == END_SLIDE_LINE:
        rhs_q = q1 * end[E_P1] + q2 * end[E_P2]
    else:
        rhs_q = q1 * end[E_P1] + q2 * end[E_P2] + end[E_SIDE] * end[E_D1]
    nud = wk[NU_DUAL, p]
    d1 = math.cos(nud)
    d2 = math.sin(nud)
    re = wk[R, e]
    a = wk[ALPHA, p] / (2.0 * re)
    b = wk[W_DUAL, p] / re
    a_before = b / re - a  # the coefficient of the point before (x_{p-1})
    a_after = b / re + a  # and after (x_{p+1})
    # At the start the ghost is before the point, at the end after it.
    a_ghost = a_after if last else a_before
    diag = 1.0 + tau * (a_before + a_after)
    ed = e1 * d1 + e2 * d2
    # e^T (diag I - 2 tau a_ghost d d^T) and e^T (-tau (a_before + a_after) I + 2 tau a_ghost d d^T)
    rows[col, 0] = q1
    rows[col, 1] = q2
    rows[col, 2] = 0.0
    rows[col, 3] = 0.0
    rows[col, 4] = rhs_q
    rows[col + 1, 0] = diag * e1 - 2.0 * tau * a_ghost * ed * d1
    rows[col + 1, 1] = diag * e2 - 2.0 * tau * a_ghost * ed * d2
    rows[col + 1, 2] = -tau * (a_before + a_after) * e1 + 2.0 * tau * a_ghost * ed * d1
    rows[col + 1, 3] = -tau * (a_before + a_after) * e2 + 2.0 * tau * a_ghost * ed * d2
    fn = tau * wk[F_DUAL, p]
    rows[col + 1, 4] = e1 * (x[p, 0] - fn * d2) + e2 * (x[p, 1] + fn * d1)


@njit(cache=_CACHE, error_model="numpy")
def solve4(a, out):
    """Solve ``a[:, :4] y = a[:, 4]`` (4 x 4) in place by partial pivoting; the smallest pivot."""
    min_pivot = math.inf
    for col in range(4):
        best = col
        for row in range(col + 1, 4):
            if abs(a[row, col]) > abs(a[best, col]):
                best = row
        if best != col:
            for j in range(5):
                tmp = a[col, j]
                a[col, j] = a[best, j]
                a[best, j] = tmp
        pivot = a[col, col]
        if abs(pivot) < min_pivot:
            min_pivot = abs(pivot)
        if pivot == 0.0:
            return 0.0
        for row in range(col + 1, 4):
            factor = a[row, col] / pivot
            for j in range(col, 5):
                a[row, j] -= factor * a[col, j]
    for row in range(3, -1, -1):
        value = a[row, 4]
        for j in range(row + 1, 4):
            value -= a[row, j] * out[j]
        out[row] = value / a[row, row]
    return min_pivot


@njit(cache=_CACHE, error_model="numpy")
def semi_implicit_step_open(x, x_new, wk, tau, t, ends, law):
    """One step of Section 5 for an open curve from the velocities in ``wk``; the smallest pivot.

    Notes
    -----
    Interior rows of :func:`flow.scheme_common.system_rows`. With the interior solved as
    ``x_i = p_i + g_i x_0 + h_i x_N`` (``p`` for the right-hand side with zero ends, ``g``
    and ``h`` the responses to unit end values; one factorisation), the end rows
    ``A_0 x_0 + B_0 x_1 = c_0`` and ``A_N x_N + B_N x_{N-1} = c_N`` become a 4 x 4 system.
    """
    n = x.shape[0]
    m = n - 1
    system_rows(x, wk, tau, 1, m)
    pivot = factor_tridiagonal(wk[LOWER], wk[DIAG], wk[UPPER], 1, m - 1, wk[WORK_C], wk[WORK_Z])
    lower = wk[LOWER]
    solve_factored(lower, wk[WORK_C], wk[WORK_Z], 1, m - 1, wk[RHS1], wk[OUT1])
    solve_factored(lower, wk[WORK_C], wk[WORK_Z], 1, m - 1, wk[RHS2], wk[OUT2])
    # Unit responses: row 1 sees x_0 through lower[1], row N-1 sees x_N through upper[N-1].
    g = wk[UNIT1]
    h = wk[UNIT2]
    for i in range(1, m):
        wk[RHS1, i] = 0.0
        wk[RHS2, i] = 0.0
    wk[RHS1, 1] = -wk[LOWER, 1]
    wk[RHS2, m - 1] = -wk[UPPER, m - 1]
    solve_factored(lower, wk[WORK_C], wk[WORK_Z], 1, m - 1, wk[RHS1], g)
    solve_factored(lower, wk[WORK_C], wk[WORK_Z], 1, m - 1, wk[RHS2], h)
    rows = np.empty((4, 5))
    end_rows(wk, ends[0], False, n, x, tau, t, law, rows, 0)
    end_rows(wk, ends[1], True, n, x, tau, t, law, rows, 2)
    # Substitute x_1 = p_1 + g_1 x_0 + h_1 x_N into the start rows, x_{N-1} likewise into
    # the end rows: columns 0-1 of the system are x_0, columns 2-3 x_N.
    system = np.zeros((4, 5))
    for row in range(4):
        i = 1 if row < 2 else m - 1  # the neighbour of this row's end
        own = 0 if row < 2 else 2
        b1 = rows[row, 2]
        b2 = rows[row, 3]
        system[row, own] = rows[row, 0]
        system[row, own + 1] = rows[row, 1]
        system[row, 0] += g[i] * b1
        system[row, 1] += g[i] * b2
        system[row, 2] += h[i] * b1
        system[row, 3] += h[i] * b2
        system[row, 4] = rows[row, 4] - b1 * wk[OUT1, i] - b2 * wk[OUT2, i]
    ends_x = np.empty(4)
    pivot = min(pivot, solve4(system, ends_x))
    # A Dirichlet end is exactly its value (pivoting may have mixed its rows).
    for side in range(2):
        if ends[side, E_CONDITION] <= END_MOVING:
            ends_x[2 * side] = rows[2 * side, 4]
            ends_x[2 * side + 1] = rows[2 * side + 1, 4]
    x_new[0, 0] = ends_x[0]
    x_new[0, 1] = ends_x[1]
    x_new[m, 0] = ends_x[2]
    x_new[m, 1] = ends_x[3]
    for i in range(1, m):
        x_new[i, 0] = wk[OUT1, i] + g[i] * ends_x[0] + h[i] * ends_x[2]
        x_new[i, 1] = wk[OUT2, i] + g[i] * ends_x[1] + h[i] * ends_x[3]
    for side in range(2):
        p = 0 if side == 0 else m
        end = ends[side]
        if end[E_CONDITION] == END_SLIDE_LINE:
            # Back onto the line exactly (the constraint row holds it to rounding).
            q1, q2 = wall_normal(end, 0.0, 0.0)
            off = (x_new[p, 0] - end[E_P1]) * q1 + (x_new[p, 1] - end[E_P2]) * q2
            x_new[p, 0] -= off * q1
            x_new[p, 1] -= off * q2
        elif end[E_CONDITION] == END_SLIDE_CIRCLE:
            u1 = x_new[p, 0] - end[E_P1]
            u2 = x_new[p, 1] - end[E_P2]
            scale = end[E_D1] / math.sqrt(u1 * u1 + u2 * u2)
            x_new[p, 0] = end[E_P1] + scale * u1
            x_new[p, 1] = end[E_P2] + scale * u2
    return pivot
