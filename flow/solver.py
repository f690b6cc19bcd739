"""The driver: time-step control, stopping rules, output cadence, breakdown.

:func:`evolve` runs the compiled loop of :mod:`flow.scheme` between output and
sample times and reports through callbacks; it does no file I/O. A run ends
with a status, like SciPy's ``OdeResult``: ``finished`` (end time or a stopping
rule), ``stopped`` (by the caller) or ``failed`` (numerical breakdown).
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from flow import scheme
from flow.codegen import compile_functions
from flow.geometry import compute_area, prepare_polygon
from flow.kernels import find_self_intersection
from flow.laws import NormalVelocity
from flow.tangential import Tangential

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class TimeControl:
    """Time step and stopping rules.

    Attributes
    ----------
    step : float or None
        Fixed time step ``tau``; ``None`` for the adaptive step (5.1).
    lam : float
        ``lambda > 0`` of the adaptive step (5.1).
    end : float
        End time; the last step is shortened to land on it.
    stop_area_ratio : float
        Stop when ``A / A0 < stop_area_ratio`` (0 disables); the rule of Figs. 4-8.
    stop_stationary : float
        Stop when ``|A^t / A^(t - tau) - 1|`` and ``|L^t / L^(t - tau) - 1|`` are both below it
        (0 disables); the rule of Figs. 9-11.
    max_steps : int
        Give up (status ``finished``, message says so) after this many steps.
    collapse_ratio : float
        An edge shorter than ``collapse_ratio * L / N`` is a breakdown.
    min_step : float
        An adaptive step below this is a breakdown.
    """

    step: float | None = None
    lam: float = 1.0
    end: float = math.inf
    stop_area_ratio: float = 0.0
    stop_stationary: float = 0.0
    max_steps: int = 100_000_000
    collapse_ratio: float = 1e-6
    min_step: float = 1e-14


@dataclass(frozen=True)
class Cadence:
    """When :func:`evolve` reports a snapshot: every ``every`` in time, or every ``every_steps`` steps.

    A snapshot is taken at the first step whose time reaches ``n * every`` (the paper's
    ``tau-hat``), so output times are discrete times of the run. The initial and the final
    states are always reported.
    """

    every: float | None = None
    every_steps: int | None = None


@dataclass
class Snapshot:
    """A state of the run: the polygon and everything the scheme computed on it.

    Attributes
    ----------
    t, step, dt : float, int, float
        Time, step count and the last time step taken.
    index : int
        Output index (0 for the initial state); the ``n`` of ``n * every``.
    x : ndarray of shape (N, 2)
    fields : dict
        Vertex arrays ``curvature`` (k*), ``tangential_velocity`` (alpha), ``local_length``
        (g = N r*), ``relative_local_length`` (r_phi), ``normal_velocity`` (beta*),
        ``tangent_angle`` (nu*), ``normal`` (N, 3); edge arrays ``edge_length`` (r),
        ``edge_curvature`` (k), ``edge_normal_velocity`` (beta), ``edge_tangent_angle`` (nu).
    length, area, omega : float
    """

    t: float
    step: int
    dt: float
    index: int
    x: FloatArray
    fields: dict
    length: float
    area: float
    omega: float


@dataclass
class EvolveResult:
    """How a run ended.

    Attributes
    ----------
    status : {"finished", "stopped", "failed"}
    reason : str
        Machine-readable: ``end``, ``area-ratio``, ``stationary``, ``max-steps``, ``user``,
        ``nonfinite``, ``collapse``, ``turning``, ``step``, ``curvature``, ``singular``,
        ``self-intersection``.
    message : str
        What happened, where and when, and what to try.
    final : Snapshot
        The final state; on failure the last good state.
    steps : int
    wall_time : float
        Seconds spent in :func:`evolve`.
    """

    status: str
    reason: str
    message: str
    final: Snapshot
    steps: int
    wall_time: float
    oriented: bool = True
    extras: dict = field(default_factory=dict)


class _Compiled:
    """The compiled law/shape functions and the work arrays of one run."""

    def __init__(self, law: NormalVelocity, tangential: Tangential, n: int) -> None:
        self.module = compile_functions(law.w, law.F, tangential.shape.phi, tangential.shape.dphi)
        self.law = law
        self.tangential = tangential
        self.wk = scheme.make_work(n)
        self.img = np.ascontiguousarray(law.image, dtype=float)
        self.box = np.ascontiguousarray(law.box, dtype=float)
        # Fixed scalar types: each new type combination would be a new compiled signature.
        self.tangential_args = (int(tangential.mode), float(tangential.kappa1),
                                float(tangential.kappa2))

    def velocities(self, x: FloatArray):
        m = self.module
        return m.compute_velocities(x, self.wk, self.img, self.box, *self.tangential_args)


def _fields(compiled: _Compiled, x: FloatArray, computed: bool, omega: float | None = None):
    """Vertex and edge arrays of ``x``; ``computed`` says ``wk`` already holds them."""
    if not computed:
        omega = compiled.velocities(x)[4]
    wk = compiled.wk
    n = x.shape[0]
    r = wk[scheme.R].copy()
    r_dual = wk[scheme.R_DUAL].copy()
    k = wk[scheme.K].copy()
    k_dual = wk[scheme.K_DUAL].copy()
    nu_dual = wk[scheme.NU_DUAL].copy()
    phi = compiled.tangential.shape
    phi_edges = phi(k)
    phi_vertices = phi(k_dual)
    normal = np.zeros((n, 3))
    normal[:, 0] = -np.sin(nu_dual)
    normal[:, 1] = np.cos(nu_dual)
    fields = {
        "curvature": k_dual,
        "tangential_velocity": wk[scheme.ALPHA].copy(),
        "local_length": n * r_dual,
        "relative_local_length": n * r_dual * phi_vertices / float(np.sum(phi_edges * r)),
        "normal_velocity": wk[scheme.BETA_DUAL].copy(),
        "tangent_angle": nu_dual,
        "normal": normal,
        "edge_length": r,
        "edge_curvature": k,
        "edge_normal_velocity": wk[scheme.BETA].copy(),
        "edge_tangent_angle": wk[scheme.NU].copy(),
    }
    return fields, float(omega if omega is not None else 0.0)


def _snapshot(compiled, x, t, step, dt, index, computed, omega=None) -> Snapshot:
    fields, omega = _fields(compiled, x, computed, omega)
    area = compute_area(x)
    return Snapshot(t=t, step=step, dt=dt, index=index, x=x.copy(), fields=fields,
                    length=float(fields["edge_length"].sum()), area=area, omega=omega)


def evaluate_fields(x: FloatArray, law: NormalVelocity, tangential: Tangential) -> Snapshot:
    """Everything the scheme computes on the polygon ``x`` (no time step): a snapshot at t = 0."""
    x = np.ascontiguousarray(x, dtype=float)
    compiled = _Compiled(law, tangential, x.shape[0])
    return _snapshot(compiled, x, 0.0, 0, 0.0, 0, computed=False)


_SELF_INTERSECTION = -100

_FAILURES = {
    scheme.FAIL_NONFINITE: "nonfinite",
    scheme.FAIL_COLLAPSE: "collapse",
    scheme.FAIL_TURNING: "turning",
    scheme.FAIL_STEP: "step",
    scheme.FAIL_CURVATURE: "curvature",
    scheme.FAIL_SINGULAR: "singular",
}


def _failure_message(reason: str, info: float, step: int, t: float, r_min: float) -> str:
    when = f"at step {step}, t = {t:.6g}"
    if reason == "nonfinite":
        where = f" at vertex {int(info)}" if info >= 0 else ""
        return (f"non-finite values{where} {when}: reduce time.step or enable tangential "
                f"redistribution; on a non-convex curve use a shape function with phi(0) > 0 "
                f"(e.g. smoothed with epsilon < 1)")
    if reason == "collapse":
        return (f"edge {int(info)} collapsed (r = {r_min:.3g}) {when}: reduce time.step or "
                f"enable redistribution")
    if reason == "turning":
        return (f"the total turning of the tangent became {info:.4g} instead of 2 pi {when}: "
                f"the curve formed a loop; reduce time.step or increase tangential.kappa1")
    if reason == "step":
        return (f"the adaptive time step fell to {info:.3g} {when}: the curve is degenerating; "
                f"increase curve.points or check the law")
    if reason == "curvature":
        return (f"the crystalline tangential velocity needs a convex curve, but k* <= 0 at "
                f"vertex {int(info)} {when}: use tangential.kind: curvature-adjusted")
    return f"the linear system became singular {when}: reduce time.step"


def evolve(
    x0: FloatArray,
    law: NormalVelocity,
    tangential: Tangential,
    time_control: TimeControl,
    *,
    cadence: Cadence = Cadence(),
    on_output: Callable[[Snapshot], None] | None = None,
    sample_times: Sequence[float] = (),
    on_sample: Callable[[int, Snapshot], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    start: Snapshot | None = None,
    area0: float | None = None,
    check_intersections: bool = True,
    poll_steps: int | None = None,
) -> EvolveResult:
    """Evolve the closed polygon ``x0`` by ``beta n + alpha t`` with the scheme of Section 5.

    Parameters
    ----------
    x0 : ndarray of shape (N, 2)
        Initial vertices; a clockwise polygon is reoriented (``result.oriented`` is False then).
    law, tangential, time_control
        What moves the curve and how time advances.
    cadence : Cadence
        When ``on_output`` is called (always also for the initial and the final state).
    sample_times : sequence of float
        Times ``t_j`` at which ``on_sample(j, snapshot)`` is called with the first discrete
        state whose time reaches ``t_j`` (the sampling protocol of the paper's tables).
    should_stop : callable
        Polled at every output and sample time; returning True ends the run as ``stopped``.
    start : Snapshot
        Resume from this state (``t``, ``step``, ``index``); its output is not repeated.
    area0 : float
        ``A0`` of the stopping rule ``A / A0 < delta`` (the initial area when not resuming).
    check_intersections : bool
        Look for self-intersections (O(N^2)) at every output and sample time.
    poll_steps : int, optional
        Also poll ``should_stop`` every this many steps (the compiled loop returns to Python
        only then); results do not depend on it.

    Returns
    -------
    EvolveResult
    """
    wall0 = _time.perf_counter()
    x, oriented = prepare_polygon(x0)
    n = x.shape[0]
    compiled = _Compiled(law, tangential, n)
    m = compiled.module
    tc = time_control
    dt_fixed = float(tc.step) if tc.step is not None else -1.0
    samples = np.asarray(sorted(float(s) for s in sample_times), dtype=float)
    state = np.zeros(scheme.NSTATE)
    x_prev = x.copy()
    if start is None:
        t, step, index, dt = 0.0, 0, 0, 0.0
    else:
        t, step, index, dt = start.t, start.step, start.index, start.dt
    state[scheme.S_T] = t
    state[scheme.S_STEP] = step
    state[scheme.S_DT] = dt
    if area0 is None:
        area0 = compute_area(x)
    next_sample = int(np.searchsorted(samples, t, side="right")) if start is not None else 0

    def next_output_time(i: int) -> float:
        return (i + 1) * cadence.every if cadence.every else math.inf

    def make_snapshot(computed=True, xs=None, ts=None, steps=None) -> Snapshot:
        omega = float(state[scheme.S_OMEGA]) if computed else None
        return _snapshot(compiled, x if xs is None else xs, t if ts is None else ts,
                         step if steps is None else steps, float(state[scheme.S_DT]), index,
                         computed, omega)

    emitted: list[Snapshot] = []

    def emit(snapshot: Snapshot) -> None:
        emitted[:] = [snapshot]
        if on_output is not None:
            on_output(snapshot)

    if start is None:
        emit(make_snapshot(computed=False))
    status_code = scheme.REACHED
    reason = "end"
    while True:
        target = min(next_output_time(index), tc.end)
        if next_sample < samples.size:
            target = min(target, samples[next_sample])
        land = target == tc.end
        budget = tc.max_steps - step
        limit = "max-steps"
        if cadence.every_steps and cadence.every_steps - step % cadence.every_steps <= budget:
            budget = cadence.every_steps - step % cadence.every_steps
            limit = "output"
        if poll_steps and poll_steps < budget:
            budget = poll_steps
            limit = "poll"
        status_code = m.advance(
            x, x_prev, compiled.wk, state, float(target), bool(land), int(max(budget, 0)),
            dt_fixed, float(tc.lam), *compiled.tangential_args, compiled.img, compiled.box,
            float(area0), float(tc.stop_area_ratio), float(tc.stop_stationary),
            float(tc.collapse_ratio), float(tc.min_step))
        t = float(state[scheme.S_T])
        step = int(state[scheme.S_STEP])
        if status_code < 0:
            break
        if check_intersections:
            i, j = find_self_intersection(x)
            if i >= 0:
                status_code = _SELF_INTERSECTION
                state[scheme.S_INFO] = i * n + j
                break
        while next_sample < samples.size and t >= samples[next_sample]:
            if on_sample is not None:
                on_sample(next_sample, make_snapshot())
            next_sample += 1
        if status_code == scheme.STOP_AREA:
            reason = "area-ratio"
            break
        if status_code == scheme.STOP_STATIONARY:
            reason = "stationary"
            break
        if status_code == scheme.MAX_STEPS and limit == "max-steps":
            reason = "max-steps"
            break
        if t >= tc.end:
            reason = "end"
            break
        if t >= next_output_time(index) or (status_code == scheme.MAX_STEPS and limit == "output"):
            index += 1
            # A step longer than `every` passes several output times: one snapshot for all.
            while t >= next_output_time(index):
                index += 1
            emit(make_snapshot())
        if should_stop is not None and should_stop():
            reason = "user"
            break
    if status_code < 0:
        status = "failed"
        if status_code == _SELF_INTERSECTION:
            i, j = divmod(int(state[scheme.S_INFO]), n)
            reason = "self-intersection"
            message = (f"edges {i} and {j} intersect at step {step}, t = {t:.6g}: the curve "
                       f"self-intersects; reduce time.step or increase curve.points")
            # Intersections are checked at output times: the last snapshot is the last good one.
            final = emitted[0] if emitted else make_snapshot(computed=False)
        else:
            reason = _FAILURES[status_code]
            r_min = float(compiled.wk[scheme.R].min())
            message = _failure_message(reason, float(state[scheme.S_INFO]), step, t, r_min)
            if status_code == scheme.FAIL_STEP or step == 0:
                # The current polygon passed its checks; only the next step could not be taken.
                final = make_snapshot(computed=False)
            else:
                final = make_snapshot(computed=False, xs=x_prev, ts=t - float(state[scheme.S_DT]),
                                      steps=step - 1)
    else:
        status = "stopped" if reason == "user" else "finished"
        final = make_snapshot()
        message = {
            "end": f"reached the end time t = {t:.6g} after {step} steps",
            "area-ratio": (f"A/A0 < {tc.stop_area_ratio:g} at t = {t:.6g} after {step} steps"),
            "stationary": (f"stationary (|A/A_prev - 1|, |L/L_prev - 1| < {tc.stop_stationary:g})"
                           f" at t = {t:.6g} after {step} steps"),
            "max-steps": f"stopped at the maximum of {step} steps, t = {t:.6g}",
            "user": f"stopped by the user at t = {t:.6g} after {step} steps",
        }[reason]
    if not emitted or emitted[0].step != final.step:
        index += 1
        final.index = index
        emit(final)
    else:
        final = emitted[0]
    return EvolveResult(status=status, reason=reason, message=message, final=final, steps=step,
                        wall_time=_time.perf_counter() - wall0, oriented=oriented,
                        extras={"area0": area0})
