"""The semi-implicit flowing finite volume scheme of Section 5, compiled, for several curves.

:func:`advance` repeats the step of Section 5 until a target time, a stopping rule, a
curve's extinction or a breakdown, without returning to Python. Every curve of the state
(see :mod:`flow.state`) has its own geometry, averages ``<f>``, ``<phi>``, ``<k beta>``,
relaxation ``omega``, cyclic solve, length and area; the time step is common. Open curves
(``Curves.kind``) take the kernels of :mod:`flow.scheme_open` instead, with the end
conditions of ``Curves.ends``.

This module is a template: it takes the normal velocity law and the shape function from
the module ``law`` of its own package (``from .law import ...``), and the open-curve
kernels from the template ``scheme_open`` next to it. Imported as
``flow.scheme`` it runs the default law of :mod:`flow.law` (curve shortening, uniform
shape function) and is tested as itself; :mod:`flow.codegen` copies this file unchanged
into a generated package next to a generated ``law`` module, so that numba compiles the
loop with direct calls of the law, inlined, and caches it (numba cannot cache a function
that takes compiled functions as arguments, numba issue #2956). The generic loop of
:mod:`flow.codegen` is this template next to a ``law`` module that calls the law's C
functions through ``LawData.fns`` instead: one compiled loop for every law, slower per call.

Inputs are grouped in named records (:data:`Curves`, :data:`Settings`, :data:`LawData`);
the work arrays of curve ``c`` are the ``(NWORK, N_c)`` block
``work[NWORK * a : NWORK * b]`` of one flat buffer, ``a, b = offsets[c], offsets[c + 1]``.

References
----------
D. Sevcovic, S. Yazaki, Evolution of plane curves with a curvature adjusted tangential
velocity, Japan J. Indust. Appl. Math. 28 (2011) 413-442, Section 5.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

from flow.codes import (
    ALPHA, AREA, AREA0, A_PREV, BETA, BETA_DUAL, CONSTRAINT_AREA, CONSTRAINT_LENGTH,
    CONSTRAINT_NONE, C_CURVE, C_DT, C_HAS_PREV, C_HOLD, C_INFO, C_STEP, C_T, C_TRY, DIAG,
    FAIL_COLLAPSE, FAIL_CONSTRAINT, FAIL_CURVATURE, FAIL_NONFINITE, FAIL_SINGULAR, FAIL_STEP,
    FAIL_TURNING, F_TERM, K, KIND_OPEN, K_DUAL, LAMBDA, LENGTH, LENGTH0, LOWER, L_PREV,
    MAX_STEPS, NU, NU_DUAL, NWORK, OMEGA, OUT1, OUT2, PHI, PHI_DUAL, PSI, R, REACHED, RHS1, RHS2,
    R_DUAL, STOP_AREA, STOP_STATIONARY, TANGENTIAL_CRYSTALLINE, TANGENTIAL_NONE, TOPOLOGY, TX, TY,
    UNIT1, UNIT2, UPPER, WORK_C, WORK_Z,
)
from flow.kernels import polygon_geometry, solve_cyclic_tridiagonal

from .law import CONSTRAINED, OPEN_CURVES, STEP_CONTROL, TOPOLOGY_CHANGES, shape_phi
from .scheme_common import (
    adaptive_step, check_finite, normal_velocities, shape_terms, system_rows,
)
from .scheme_open import check_open, compute_velocities_open, semi_implicit_step_open

if TOPOLOGY_CHANGES:  # only then: importing its ~45 compiled functions takes ~30 ms
    from flow.topology import _target_points as target_points
    from flow.topology import track_contacts

# OPEN_CURVES, TOPOLOGY_CHANGES, STEP_CONTROL and CONSTRAINED are constants of the law
# module: where one is False numba prunes its branches before typing them, so that a loop
# compiles only the parts its case uses (flow.codegen.law_source).

# Cache the compiled loop only inside a generated package, whose name is a hash of every
# source it runs (flow.codegen); imported as flow.scheme it compiles afresh, so that it
# can never run a stale cache (numba keys a cache on its own file, not on its callees).
_CACHE = __name__ != "flow.scheme"

#: The curves of the state. ``offsets`` (C + 1,) int64: curve c owns points
#: ``offsets[c]:offsets[c + 1]``; ``closed`` (C,) bool; ``turning`` (C,): the total turning
#: each closed curve must keep (2 pi counter-clockwise, -2 pi clockwise); ``stats``
#: (C, NSTAT) float64, in and out; ``kind`` (C,) int64: ``KIND_CLOSED`` or ``KIND_OPEN``
#: (:mod:`flow.scheme_open`); ``ends`` (C, 2, NEND) float64: the end conditions of open
#: curves (rows of closed curves are not read).
Curves = namedtuple("Curves", ["offsets", "closed", "turning", "stats", "kind", "ends"])

#: Topological changes (flow.topology), looked for before every step when ``enabled``:
#: contacts closer than ``distance`` (a fraction of the shorter edge) that ``split`` a curve
#: or ``merge`` two (0/1), curves with fewer than ``min_points`` points or an area below
#: ``min_area``, and curves whose number of points is off their length / ``spacing`` by
#: more than ``tolerance`` (``spacing`` <= 0: never); ``arc_factor`` and ``skin`` tune the
#: contact search. ``contacts`` is its work record (flow.topology.ContactWork).
Topology = namedtuple("Topology", ["enabled", "split", "merge", "distance", "arc_factor",
                                   "skin", "min_points", "min_area", "spacing", "tolerance",
                                   "contacts"])

#: How the loop steps and when it stops: ``dt_fixed`` (<= 0: the adaptive step (5.1) with
#: ``lam``), the tangential mode and ``kappa1, kappa2`` of ``omega``, the stopping rules
#: ``stop_area_ratio`` (a curve with ``A / A0`` below it vanishes) and ``stop_stationary``
#: (0 disables), the breakdown limits ``collapse_ratio`` and ``dt_floor``, the
#: ``constraint`` of a nonlocal law (``flow.codes.CONSTRAINT_*``), and ``tolerance``: > 0
#: chooses each step by the local error (step doubling, see :func:`advance`), starting from
#: ``dt_fixed`` (if > 0); each of the two half steps that advance the state is bounded by
#: the step (5.1).
Settings = namedtuple("Settings", ["dt_fixed", "lam", "tangential", "kappa1", "kappa2",
                                   "stop_area_ratio", "stop_stationary", "collapse_ratio",
                                   "dt_floor", "constraint", "tolerance"])

#: What the law reads besides the curve: run-time parameters ``prm`` (float64), image
#: channels ``img`` (channels, ny, nx) and the rectangle ``box`` they cover; ``fns``: the
#: law's compiled C functions for the generic loop, whose law module calls them through
#: these pointers (``()`` for a loop compiled with its law, :mod:`flow.codegen`).
LawData = namedtuple("LawData", ["prm", "img", "box", "fns"], defaults=((),))


def make_work(m: int) -> np.ndarray:
    """The flat work buffer for ``m`` points in all."""
    return np.zeros(NWORK * m)


@njit(cache=_CACHE, error_model="numpy")
def block(work, a, b):
    """The ``(NWORK, b - a)`` work block of the curve that owns points ``a:b``."""
    return work[NWORK * a:NWORK * b].reshape((NWORK, b - a))


@njit(cache=_CACHE, error_model="numpy")
def compute_velocities(x, wk, t, settings, law):
    """Geometry, normal and tangential velocities of one closed polygon ``x`` into ``wk``.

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
    k_dual = wk[K_DUAL]
    beta = wk[BETA]
    alpha = wk[ALPHA]
    length, area, turning, i_min = polygon_geometry(
        x, r, wk[TX], wk[TY], wk[NU], wk[NU_DUAL], r_dual, wk[K], k_dual)
    normal_velocities(x, wk, t, length, area, law, 0)
    if CONSTRAINED and settings.constraint != CONSTRAINT_NONE:
        # The multiplier of the continuous law, for the tangential velocity and the output;
        # the step itself takes the one that keeps the constraint exactly (impose_constraint).
        lam = multiplier_estimate(wk, n, turning, length, settings.constraint)
        for i in range(n):
            beta[i] += lam
            wk[BETA_DUAL, i] += lam
    omega = 0.0
    info = -1
    if settings.tangential == TANGENTIAL_NONE:
        for i in range(n):
            alpha[i] = 0.0
    elif settings.tangential == TANGENTIAL_CRYSTALLINE:
        # alpha = -d_s beta / k (Example 3), at vertex i from the edges i and i+1; the
        # curvature must keep the sign of the curve's orientation (convex curves only).
        sense = 1.0 if turning > 0.0 else -1.0
        for i in range(n):
            ip = i + 1 if i < n - 1 else 0
            if not sense * k_dual[i] > 0.0:
                info = i
            alpha[i] = -(beta[ip] - beta[i]) / (r_dual[i] * k_dual[i])
    else:
        phi = wk[PHI]
        psi = wk[PSI]
        f_term = wk[F_TERM]
        # (d_s* beta) at the vertices into PSI, which then takes the partial sums of psi.
        for i in range(n):
            ip = i + 1 if i < n - 1 else 0
            psi[i] = (beta[ip] - beta[i]) / r_dual[i]
        omega, sum_phi, sum_f = shape_terms(wk, n, 0, length, settings, law)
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
        phi_dual = wk[PHI_DUAL]
        for i in range(n):
            phi_dual[i] = shape_phi(k_dual[i], law)
            alpha[i] = (c + psi[i]) / phi_dual[i]
    return length, area, turning, i_min, omega, info


@njit(cache=_CACHE, error_model="numpy")
def multiplier_estimate(wk, n, turning, length, constraint):
    """``lambda`` of the continuous nonlocal law: ``-<k>`` (area) or ``-int k^2 / int k`` (length).

    ``sum k_i r_i`` is the total turning exactly, so the area estimate is ``-turning / L``.
    """
    if constraint == CONSTRAINT_AREA:
        return -turning / length
    sum_k2 = 0.0
    sum_k = 0.0
    for i in range(n):
        sum_k2 += wk[K, i] * wk[K, i] * wk[R, i]
        sum_k += wk[K, i] * wk[R, i]
    return -sum_k2 / sum_k


@njit(cache=_CACHE, error_model="numpy")
def polygon_area(a1, a2, b1, b2, n):
    """``(A(a), B(a, b), A(b))``: the signed area of ``a``, of ``b``, and their cross term.

    ``A(a + lambda b) = A(a) + lambda B(a, b) + lambda^2 A(b)`` for polygons given by their
    coordinate rows ``a1, a2`` and ``b1, b2``.
    """
    aa = 0.0
    ab = 0.0
    bb = 0.0
    for i in range(n):
        j = i - 1 if i > 0 else n - 1
        aa += a1[j] * a2[i] - a1[i] * a2[j]
        ab += a1[j] * b2[i] - b1[i] * a2[j] + b1[j] * a2[i] - a1[i] * b2[j]
        bb += b1[j] * b2[i] - b1[i] * b2[j]
    return 0.5 * aa, 0.5 * ab, 0.5 * bb


@njit(cache=_CACHE, error_model="numpy")
def impose_constraint(x_new, wk, tau, constraint, target, guess):
    """Add ``lambda X1`` to ``x_new`` so that its area (or length) is exactly ``target``.

    ``X1 = A^-1 (tau n*)`` is the response of the step's linear system (its matrix is still in
    ``wk``) to a unit normal force: the new positions are linear in the multiplier. The area
    is quadratic in them, so its ``lambda`` is a root of a quadratic (the one nearest the
    continuous ``guess``); the length is convex in ``lambda`` and Newton's method from
    ``guess`` finds it to round-off. Returns ``lambda``, NaN if there is none.

    References
    ----------
    M. Benes, M. Kimura, S. Yazaki, Second order numerical scheme for motion of polygonal
    curves with constant area speed, Interfaces Free Bound. 11 (2009) 515-536.
    """
    n = x_new.shape[0]
    for i in range(n):
        nud = wk[NU_DUAL, i]
        wk[RHS1, i] = -tau * math.sin(nud)
        wk[RHS2, i] = tau * math.cos(nud)
    solve_cyclic_tridiagonal(wk[LOWER], wk[DIAG], wk[UPPER], wk[RHS1], wk[RHS2],
                             wk[UNIT1], wk[UNIT2], wk[WORK_C], wk[WORK_Z])
    u1 = wk[UNIT1]
    u2 = wk[UNIT2]
    if constraint == CONSTRAINT_AREA:
        a, b, c = polygon_area(x_new[:, 0], x_new[:, 1], u1, u2, n)
        # c lambda^2 + b lambda + (a - target) = 0, the root near the guess, stably.
        c0 = a - target
        if abs(c) <= 1e-300 + 1e-14 * abs(b) * max(abs(guess), 1.0):
            lam = -c0 / b
        else:
            disc = b * b - 4.0 * c * c0
            if not disc >= 0.0:
                return math.nan
            q = -0.5 * (b + math.copysign(math.sqrt(disc), b))
            r1 = q / c
            r2 = c0 / q
            lam = r1 if abs(r1 - guess) < abs(r2 - guess) else r2
    else:
        lam = guess
        for _ in range(60):
            g = -target
            dg = 0.0
            for i in range(n):
                j = i - 1 if i > 0 else n - 1
                d1 = x_new[i, 0] - x_new[j, 0] + lam * (u1[i] - u1[j])
                d2 = x_new[i, 1] - x_new[j, 1] + lam * (u2[i] - u2[j])
                norm = math.sqrt(d1 * d1 + d2 * d2)
                g += norm
                dg += (d1 * (u1[i] - u1[j]) + d2 * (u2[i] - u2[j])) / norm
            change = g / dg
            lam -= change
            if not abs(change) > 1e-15 * (1.0 + abs(lam)):
                break
        if not math.isfinite(lam):
            return math.nan
    for i in range(n):
        x_new[i, 0] += lam * u1[i]
        x_new[i, 1] += lam * u2[i]
    return lam


@njit(cache=_CACHE, error_model="numpy")
def semi_implicit_step(x, x_new, wk, tau):
    """One step of Section 5 from the velocities in ``wk``; returns the smallest pivot.

    The rows of :func:`flow.scheme_common.system_rows` at every vertex (indices modulo N),
    solved by :func:`flow.kernels.solve_cyclic_tridiagonal`.
    """
    n = x.shape[0]
    system_rows(x, wk, tau, 0, n)
    pivot = solve_cyclic_tridiagonal(wk[LOWER], wk[DIAG], wk[UPPER], wk[RHS1], wk[RHS2],
                                     wk[OUT1], wk[OUT2], wk[WORK_C], wk[WORK_Z])
    for i in range(n):
        x_new[i, 0] = wk[OUT1, i]
        x_new[i, 1] = wk[OUT2, i]
    return pivot


@njit(cache=_CACHE, error_model="numpy")
def check_curve(wk, n, length, area, turning, i_min, info, expected_turning, collapse_ratio,
                clock):
    """The breakdown checks of one curve after its velocities; a status (REACHED if none)."""
    if not (math.isfinite(length) and math.isfinite(area)):
        clock[C_INFO] = -1
        return FAIL_NONFINITE
    if wk[R, i_min] < collapse_ratio * length / n:
        clock[C_INFO] = i_min
        return FAIL_COLLAPSE
    if abs(turning - expected_turning) > 0.5 * math.pi:
        clock[C_INFO] = turning
        return FAIL_TURNING
    if info >= 0:
        clock[C_INFO] = info
        return FAIL_CURVATURE
    return check_finite(wk, n, clock)


# nogil: the run's output thread writes the last snapshot while this loop steps.
@njit(cache=_CACHE, error_model="numpy", nogil=True)
def advance(x, x_prev, work, curves, settings, law, clock, target, land_on_target, max_steps,
            topology, scratch):
    """Step every curve of ``x`` in place until ``clock[C_T] >= target`` or a rule ends the run.

    Parameters
    ----------
    x : ndarray of shape (M, 2)
        The points of all curves (see :data:`Curves`), overwritten with the new ones.
    x_prev : ndarray of shape (M, 2)
        Receives the last state that passed every check (the state kept on breakdown).
    work : ndarray of shape (NWORK * M,)
        The work buffer (:func:`make_work`).
    curves, settings, law, topology
        The records :data:`Curves`, :data:`Settings`, :data:`LawData`, :data:`Topology`.
    clock : ndarray of shape (NCLOCK,)
        ``t, step, dt, has_prev, info, curve, hold`` in and out (``hold``: do not look for
        topological changes before the first step of this call).
    target : float
        Time to reach; with ``land_on_target`` the last step is shortened to land on it.
    max_steps : int
        Steps this call may take.
    scratch : ndarray of shape (2, M, 2)
        Two more states, for the trial steps of ``settings.tolerance``.

    Returns
    -------
    status : int
        One of the status codes of this module. On a breakdown ``clock[C_CURVE]`` is the
        curve and ``clock[C_INFO]`` the edge or vertex concerned; on ``STOP_AREA`` the
        curve whose ``A / A0`` fell below ``stop_area_ratio`` (the state is the one where
        it did, before any step); on ``TOPOLOGY`` the state needs a topological change
        before its next step.
    """
    offsets = curves.offsets
    stats = curves.stats
    ncurves = offsets.size - 1
    t = clock[C_T]
    step = int(clock[C_STEP])
    has_prev = clock[C_HAS_PREV] > 0.0
    steps_here = 0
    status = REACHED
    # Two buffers swap roles each step: `cur` is the state being checked, `other` the
    # last one that passed every check (kept on breakdown).
    cur = x
    other = x_prev
    hold = clock[C_HOLD] > 0.0  # the topology was just changed: step once before looking
    while True:
        if steps_here > 0 and steps_here >= max_steps and t < target:
            # The budget is spent: return before computing the next state's velocities (the
            # next call computes and checks them first, the same sequence of operations).
            status = MAX_STEPS
            break
        status = REACHED
        for c in range(ncurves):
            a, b = offsets[c], offsets[c + 1]
            wk = block(work, a, b)
            if OPEN_CURVES and curves.kind[c] == KIND_OPEN:
                length, area, turning, i_min, omega = compute_velocities_open(
                    cur[a:b], wk, t, settings, law, curves.ends[c])
                stats[c, LENGTH] = length
                stats[c, AREA] = area
                stats[c, OMEGA] = omega
                if status == REACHED:
                    status = check_open(wk, b - a, length, i_min, settings.collapse_ratio,
                                        clock)
                    if status != REACHED:
                        clock[C_CURVE] = c
                        if not topology.enabled:
                            break
                continue
            length, area, turning, i_min, omega, info = compute_velocities(
                cur[a:b], wk, t, settings, law)
            stats[c, LENGTH] = length
            stats[c, AREA] = area
            stats[c, OMEGA] = omega
            if status == REACHED:  # the first breakdown is the one reported
                status = check_curve(wk, b - a, length, area, turning, i_min, info,
                                     curves.turning[c], settings.collapse_ratio, clock)
                if status != REACHED:
                    clock[C_CURVE] = c
                    if not topology.enabled:
                        break
        # Topological changes first (every curve's length and area are in stats by now): a
        # loop or a pinched neck that breaks a check down is what a change removes.
        if TOPOLOGY_CHANGES and topology.enabled and not hold and topology_changes(
                cur, curves, topology):
            status = TOPOLOGY
            break
        if status != REACHED:
            break
        hold = False
        if has_prev:
            stationary = settings.stop_stationary > 0.0
            for c in range(ncurves):
                if OPEN_CURVES and curves.kind[c] == KIND_OPEN:
                    # An open curve does not vanish by area, and the area it closes with
                    # its chord may tend to 0: its change is measured against L^2.
                    if stationary and not (
                            abs(stats[c, AREA] - stats[c, A_PREV])
                            < settings.stop_stationary * stats[c, L_PREV] * stats[c, L_PREV]
                            and abs(stats[c, LENGTH] / stats[c, L_PREV] - 1.0)
                            < settings.stop_stationary):
                        stationary = False
                    continue
                if (settings.stop_area_ratio > 0.0
                        and stats[c, AREA] / stats[c, AREA0] < settings.stop_area_ratio):
                    status = STOP_AREA
                    clock[C_CURVE] = c
                    break
                if stationary and not (
                        abs(stats[c, AREA] / stats[c, A_PREV] - 1.0) < settings.stop_stationary
                        and abs(stats[c, LENGTH] / stats[c, L_PREV] - 1.0)
                        < settings.stop_stationary):
                    stationary = False
            if status == STOP_AREA:
                break
            if stationary:
                status = STOP_STATIONARY
                break
        if t >= target:
            status = REACHED
            break
        if steps_here >= max_steps:
            status = MAX_STEPS
            break
        controlled = settings.tolerance > 0.0
        if settings.dt_fixed > 0.0 and not (STEP_CONTROL and controlled):
            tau = settings.dt_fixed
        else:
            tau = math.inf
            for c in range(ncurves):
                a, b = offsets[c], offsets[c + 1]
                # An open curve's edges are 1..n-1 (entry 0 is no edge).
                first = 1 if OPEN_CURVES and curves.kind[c] == KIND_OPEN else 0
                tau = min(tau, adaptive_step(block(work, a, b), b - a, settings.lam, first))
            if STEP_CONTROL and controlled:
                # The step the error asked for; the two half steps that advance the
                # state are each bounded by the stability step (5.1).
                if not clock[C_TRY] > 0.0:
                    clock[C_TRY] = settings.dt_fixed if settings.dt_fixed > 0.0 else tau
                tau = min(2.0 * tau, clock[C_TRY])
        if land_on_target and t + tau > target:
            if target - t <= 1e-9 * tau:
                # Rounding in t += tau left a sliver: the target counts as reached.
                t = target
                status = REACHED
                break
            tau = target - t
        if not (tau >= settings.dt_floor and math.isfinite(tau)):
            status = FAIL_STEP
            clock[C_INFO] = tau
            clock[C_CURVE] = -1
            break
        if STEP_CONTROL and controlled:
            # Step doubling: one step of tau (into full) and two of tau / 2 (into other);
            # their difference estimates the local error of the first-order step, and
            # 2 x_half - x_full (Richardson) is second order in time.
            full, half = scratch[0], scratch[1]
            failed = step_curves(cur, full, work, curves, settings, law, tau, t, clock)
            if failed == REACHED:
                failed = step_curves(cur, half, work, curves, settings, law, 0.5 * tau, t,
                                     clock)
            if failed == REACHED:
                velocities(half, work, curves, settings, law, t + 0.5 * tau)
                failed = step_curves(half, other, work, curves, settings, law, 0.5 * tau,
                                     t + 0.5 * tau, clock)
            error = shape_difference(other, full, curves)
            allowed = settings.tolerance
            if failed != REACHED or not error <= allowed:
                # Rejected (a breakdown in a trial counts as a large error): a shorter step,
                # from the same state, whose velocities the loop computes again. The estimate
                # is the first-order step's local error, O(tau^2).
                ratio = allowed / error if error > 0.0 and math.isfinite(error) else 0.0
                clock[C_TRY] = tau * max(0.2, 0.9 * math.sqrt(ratio))
                if not clock[C_TRY] >= settings.dt_floor:
                    status = FAIL_STEP
                    clock[C_INFO] = clock[C_TRY]
                    clock[C_CURVE] = -1
                    break
                continue
            for i in range(cur.shape[0]):
                other[i, 0] = 2.0 * other[i, 0] - full[i, 0]
                other[i, 1] = 2.0 * other[i, 1] - full[i, 1]
            grow = 2.0 if error == 0.0 else min(2.0, 0.9 * math.sqrt(allowed / error))
            clock[C_TRY] = tau * grow
        else:
            failed = step_curves(cur, other, work, curves, settings, law, tau, t, clock)
        cur, other = other, cur
        if failed != REACHED:
            status = failed
            clock[C_INFO] = -1
            break
        if land_on_target and t + tau >= target:
            t = target
        else:
            t += tau
        clock[C_DT] = tau
        step += 1
        steps_here += 1
        for c in range(ncurves):
            stats[c, A_PREV] = stats[c, AREA]
            stats[c, L_PREV] = stats[c, LENGTH]
        has_prev = True
    if steps_here % 2 == 1:
        # `cur` is x_prev's buffer: hand the arrays back in their roles.
        for i in range(x.shape[0]):
            a0 = x[i, 0]
            a1 = x[i, 1]
            x[i, 0] = x_prev[i, 0]
            x[i, 1] = x_prev[i, 1]
            x_prev[i, 0] = a0
            x_prev[i, 1] = a1
    elif steps_here == 0:
        for i in range(x.shape[0]):
            x_prev[i, 0] = x[i, 0]
            x_prev[i, 1] = x[i, 1]
    clock[C_T] = t
    clock[C_STEP] = step
    clock[C_HAS_PREV] = 1.0 if has_prev else 0.0
    clock[C_HOLD] = 0.0
    return status


@njit(cache=_CACHE, error_model="numpy")
def step_curves(cur, new, work, curves, settings, law, tau, t, clock):
    """One step of ``tau`` of every curve of ``cur`` into ``new``, from the velocities in
    ``work``; returns REACHED, or the breakdown (the curve in ``clock[C_CURVE]``)."""
    offsets = curves.offsets
    stats = curves.stats
    for c in range(offsets.size - 1):
        a, b = offsets[c], offsets[c + 1]
        wk = block(work, a, b)
        if OPEN_CURVES and curves.kind[c] == KIND_OPEN:
            if not semi_implicit_step_open(cur[a:b], new[a:b], wk, tau, t, curves.ends[c],
                                           law) > 0.0:
                clock[C_CURVE] = c
                return FAIL_SINGULAR
            continue
        if not semi_implicit_step(cur[a:b], new[a:b], wk, tau) > 0.0:
            clock[C_CURVE] = c
            return FAIL_SINGULAR
        if CONSTRAINED and settings.constraint != CONSTRAINT_NONE:
            goal = stats[c, AREA0 if settings.constraint == CONSTRAINT_AREA else LENGTH0]
            guess = multiplier_estimate(wk, b - a, curves.turning[c], stats[c, LENGTH],
                                        settings.constraint)
            stats[c, LAMBDA] = impose_constraint(new[a:b], wk, tau, settings.constraint, goal,
                                                 guess)
            if not math.isfinite(stats[c, LAMBDA]):
                clock[C_CURVE] = c
                return FAIL_CONSTRAINT
    return REACHED


@njit(cache=_CACHE, error_model="numpy")
def shape_difference(x, y, curves):
    """The largest distance of the points of ``x`` from the polygons ``y`` along the normal.

    ``max_i |(x_i - y_i) . n_i|`` with ``n_i`` the unit normal of ``y`` at its point ``i`` (of
    the chord ``y_{i+1} - y_{i-1}``): the shape error of a step, not the motion of the points
    along the curve, which the tangential velocity chooses freely.
    """
    offsets = curves.offsets
    worst = 0.0
    for c in range(offsets.size - 1):
        a, b = offsets[c], offsets[c + 1]
        n = b - a
        is_open = OPEN_CURVES and curves.kind[c] == KIND_OPEN
        for i in range(n):
            if is_open:
                ip, im = min(i + 1, n - 1), max(i - 1, 0)
            else:
                ip, im = (i + 1) % n, (i - 1) % n
            t1 = y[a + ip, 0] - y[a + im, 0]
            t2 = y[a + ip, 1] - y[a + im, 1]
            norm = math.sqrt(t1 * t1 + t2 * t2)
            d = ((x[a + i, 1] - y[a + i, 1]) * t1 - (x[a + i, 0] - y[a + i, 0]) * t2) / norm
            if not abs(d) <= worst:
                worst = abs(d)  # NaN stays: a failed trial
    return worst


@njit(cache=_CACHE, error_model="numpy")
def velocities(x, work, curves, settings, law, t):
    """The velocities of every curve of ``x`` into ``work`` (no checks, no statistics)."""
    offsets = curves.offsets
    for c in range(offsets.size - 1):
        a, b = offsets[c], offsets[c + 1]
        if OPEN_CURVES and curves.kind[c] == KIND_OPEN:
            compute_velocities_open(x[a:b], block(work, a, b), t, settings, law,
                                    curves.ends[c])
        else:
            compute_velocities(x[a:b], block(work, a, b), t, settings, law)


@njit(cache=_CACHE, error_model="numpy")
def topology_changes(x, curves, topology):
    """True if a contact, a curve too small, or a curve to resample calls for a change.

    The contact search is :func:`flow.topology.track_contacts`; the size rules read the
    curves' lengths and areas from ``curves.stats`` (computed with the velocities), the
    same tests as :func:`flow.topology.count_small_curves` and the point-count rule of
    :func:`flow.topology.count_resampling`, at no extra pass over the points.
    """
    offsets, closed, stats = curves.offsets, curves.closed, curves.stats
    count = track_contacts(x, offsets, closed, topology.distance, topology.arc_factor,
                           topology.split > 0, topology.merge > 0, topology.skin,
                           topology.contacts)
    if count != 0:  # contacts, or -1: the work record is too small for the state
        return True
    for c in range(offsets.size - 1):
        if not closed[c]:
            continue
        n = offsets[c + 1] - offsets[c]
        if n < topology.min_points or abs(stats[c, AREA]) < topology.min_area:
            return True
        if topology.spacing > 0.0 and target_points(stats[c, LENGTH], 0.0, n,
                                                    topology.spacing, topology.tolerance)[1]:
            return True
    return False


@njit(cache=_CACHE, error_model="numpy")
def evaluate(x, work, curves, settings, law, t):
    """Velocities of every curve of ``x`` into ``work`` and ``curves.stats`` (no step).

    Returns the index of a curve whose crystalline velocity met ``k* <= 0``, or -1.
    """
    offsets = curves.offsets
    bad = -1
    for c in range(offsets.size - 1):
        a, b = offsets[c], offsets[c + 1]
        if OPEN_CURVES and curves.kind[c] == KIND_OPEN:
            length, area, turning, i_min, omega = compute_velocities_open(
                x[a:b], block(work, a, b), t, settings, law, curves.ends[c])
            curves.stats[c, LENGTH] = length
            curves.stats[c, AREA] = area
            curves.stats[c, OMEGA] = omega
            continue
        length, area, turning, i_min, omega, info = compute_velocities(
            x[a:b], block(work, a, b), t, settings, law)
        curves.stats[c, LENGTH] = length
        curves.stats[c, AREA] = area
        curves.stats[c, OMEGA] = omega
        if info >= 0:
            bad = c
    return bad
