"""The driver: output cadence, sample times, stopping rules, curves that vanish, breakdown.

:func:`evolve` advances a :class:`~flow.stepper.Stepper` from one output or sample time to
the next and reports through callbacks; it does no file I/O. A run ends with a status,
like SciPy's ``OdeResult``: ``finished`` (end time or a stopping rule), ``stopped`` (by
the caller) or ``failed`` (numerical breakdown), and a message from :data:`MESSAGES`.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from flow import codes
from flow.state import State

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
        A curve with ``A / A0 < stop_area_ratio`` vanishes, and the run ends when none is
        left (0 disables); the rule of Figs. 4-8.
    vanish_area_ratio : float
        The same rule at a threshold that is always on: a curve whose area fell below this
        fraction of its initial area has vanished.
    stop_stationary : float
        Stop when ``|A^t / A^(t - tau) - 1|`` and ``|L^t / L^(t - tau) - 1|`` are below it
        for every curve (0 disables); the rule of Figs. 9-11. For an open curve the area it
        closes with its chord may tend to 0, and ``|A^t - A^(t - tau)| / L^2`` takes the place
        of the area ratio; an open curve never vanishes by ``stop_area_ratio``.
    max_steps : int
        Stop (status ``stopped``, reason ``max-steps``) after this many steps.
    collapse_ratio : float
        An edge shorter than ``collapse_ratio * L / N`` is a breakdown.
    min_step : float
        An adaptive step below this is a breakdown.
    tolerance : float
        > 0: each step is chosen by its local error, the largest normal distance between one
        step and two half steps (step doubling; the result is their Richardson
        extrapolation, second order in time), kept below ``tolerance`` (a length), starting
        from ``step`` (if given); each of the two half steps, which advance the state, is
        bounded by the stability step (5.1) (the whole step by twice it); 0: the fixed or
        adaptive step above.
    """

    step: float | None = None
    lam: float = 1.0
    end: float = math.inf
    stop_area_ratio: float = 0.0
    vanish_area_ratio: float = 1e-6
    stop_stationary: float = 0.0
    max_steps: int = 100_000_000
    collapse_ratio: float = 1e-6
    min_step: float = 1e-14
    tolerance: float = 0.0


@dataclass(frozen=True)
class TopologyControl:
    """Topological changes of the curves (:mod:`flow.topology`); all off by default.

    Attributes
    ----------
    split, merge : bool
        A self-contact splits a curve into two; a contact of two curves merges them.
        Swallowtail loops (fronts crossing themselves at concave corners) are cut whenever
        either is on.
    distance : float
        Contact distance, a fraction of the shorter of the two edges.
    min_points, min_area : int, float or None
        A curve with fewer points or a smaller area vanishes (``min_area`` None: half the
        mean edge length squared of the initial state).
    spacing : float or None
        Target edge length: points are inserted (on a local cubic) and removed so that each
        curve keeps about ``L_c / spacing`` points; None keeps the number of points.
    tolerance : float
        Relative deviation of ``N_c`` from ``L_c / spacing`` that triggers resampling.
    arc_factor, skin : float
        Tuning of the contact search (see :func:`flow.topology.track_contacts`).
    """

    split: bool = False
    merge: bool = False
    distance: float = 0.5
    min_points: int = 4
    min_area: float | None = None
    spacing: float | None = None
    tolerance: float = 0.1
    arc_factor: float = 2.0
    skin: float = 4.0

    @property
    def enabled(self) -> bool:
        return bool(self.split or self.merge or self.spacing)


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
    """A state of the run: the curves and everything the scheme computed on them.

    Attributes
    ----------
    t, step, dt : float, int, float
        Time, step count and the last time step taken.
    index : int
        Output index (0 for the initial state); the ``n`` of ``n * every``.
    x : ndarray of shape (M, 2)
        The points of all curves (:mod:`flow.state`).
    fields : dict
        Arrays of length M (see :meth:`flow.stepper.Stepper.fields`).
    length, area, omega : float
        Total length, total signed area, and omega (of the first curve).
    offsets, closed, ids : ndarray
        The curves' layout (:class:`flow.state.State`); one curve by default.
    curve_data : dict
        Per-curve arrays ``length``, ``area``, ``area0``, ``omega``, ``points``.
    next_id : int
        The id the next new curve gets.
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
    offsets: np.ndarray | None = None
    closed: np.ndarray | None = None
    ids: np.ndarray | None = None
    curve_data: dict = field(default_factory=dict)
    next_id: int = 1

    def __post_init__(self) -> None:
        if self.offsets is None:
            self.offsets = np.array([0, self.x.shape[0]], dtype=np.int64)
        if self.closed is None:
            self.closed = np.ones(self.offsets.size - 1, dtype=bool)
        if self.ids is None:
            self.ids = np.arange(self.offsets.size - 1, dtype=np.int64)

    @property
    def state(self) -> State:
        """The curves as a :class:`~flow.state.State` (a copy)."""
        return State(self.x.copy(), self.offsets.copy(), self.closed.copy(), self.ids.copy(),
                     self.next_id)


@dataclass(frozen=True)
class Event:
    """A change of the set of curves: ``kind`` is ``vanish`` (or ``split``, ``merge``, ...).

    Attributes
    ----------
    t, step : float, int
    kind : str
    parents, children : tuple of int
        Curve ids before and after.
    point : tuple of float or None
        Where it happened (a contact point), if anywhere in particular.
    """

    t: float
    step: int
    kind: str
    parents: tuple[int, ...]
    children: tuple[int, ...] = ()
    point: tuple[float, float] | None = None


@dataclass
class EvolveResult:
    """How a run ended.

    Attributes
    ----------
    status : {"finished", "stopped", "failed"}
    reason : str
        Machine-readable: ``end``, ``area-ratio``, ``vanished``, ``stationary``,
        ``max-steps``, ``user``, ``nonfinite``, ``collapse``, ``turning``, ``step``,
        ``curvature``, ``singular``, ``self-intersection`` (the keys of :data:`MESSAGES`).
    message : str
        What happened, where and when, and what to try.
    final : Snapshot
        The final state; on failure the last good state.
    steps : int
    wall_time : float
        Seconds spent in :func:`evolve`.
    oriented : bool
        False if the single input polygon was clockwise and has been reversed.
    events : list of Event
    """

    status: str
    reason: str
    message: str
    final: Snapshot
    steps: int
    wall_time: float
    oriented: bool = True
    extras: dict = field(default_factory=dict)
    events: list = field(default_factory=list)


#: The status and the message template of each reason a run ends for. The templates'
#: fields are ``when`` ("at step S, t = T"), ``what`` (the curve concerned, empty for a single
#: curve), ``info`` (the loop's detail), ``t``, ``step``, ``r_min``, ``ratio``,
#: ``stationary`` and ``vanish``.
MESSAGES: dict[str, tuple[str, str]] = {
    "end": ("finished", "reached the end time t = {t:.6g} after {step} steps"),
    "area-ratio": ("finished", "A/A0 < {ratio:g} at t = {t:.6g} after {step} steps"),
    "vanished": ("finished", "every curve vanished (A/A0 < {vanish:g}) at t = {t:.6g} after "
                 "{step} steps"),
    "stationary": ("finished", "stationary (|A/A_prev - 1|, |L/L_prev - 1| < {stationary:g}{open}) "
                   "at t = {t:.6g} after {step} steps"),
    "max-steps": ("stopped", "stopped at the maximum of {step} steps (time.max_steps), t = "
                  "{t:.6g}: resume with a larger time.max_steps"),
    "user": ("stopped", "stopped by the user at t = {t:.6g} after {step} steps"),
    "nonfinite": ("failed", "non-finite values{what}{where} {when}: reduce time.step or enable "
                  "tangential redistribution; on a non-convex curve use a shape function with "
                  "phi(0) > 0 (e.g. smoothed with epsilon < 1)"),
    "collapse": ("failed", "edge {info:.0f}{what} collapsed (r = {r_min:.3g}) {when}: reduce "
                 "time.step or enable redistribution"),
    "turning": ("failed", "the total turning of the tangent{what} became {info:.4g} instead of "
                "{expected} {when}: the curve formed a loop; reduce time.step or increase "
                "tangential.kappa1"),
    "step": ("failed", "the adaptive time step fell to {info:.3g} {when}: the curve is "
             "degenerating; increase curve.points or check the law"),
    "curvature": ("failed", "the crystalline tangential velocity needs a convex curve, but "
                  "k* <= 0 at vertex {info:.0f}{what} {when}: use tangential.kind: "
                  "curvature-adjusted"),
    "singular": ("failed", "the linear system{what} became singular {when}: reduce time.step"),
    "off-surface": ("failed", "the curve{what} left the domain of the surface {when}: "
                    "{where}; keep it where velocity.z is defined (the last good state is "
                    "written)"),
    "constraint": ("failed", "no multiplier keeps the constraint of the nonlocal law{what} "
                   "{when}: reduce time.step"),
    "self-intersection": ("failed", "{crossing} at step {step}, t = {t:.6g}: the curve "
                          "self-intersects; reduce time.step or increase curve.points"),
}

_FAILURES = {
    codes.FAIL_NONFINITE: "nonfinite",
    codes.FAIL_COLLAPSE: "collapse",
    codes.FAIL_TURNING: "turning",
    codes.FAIL_STEP: "step",
    codes.FAIL_CURVATURE: "curvature",
    codes.FAIL_SINGULAR: "singular",
    codes.FAIL_CONSTRAINT: "constraint",
}


def _message(reason: str, **values) -> tuple[str, str]:
    status, template = MESSAGES[reason]
    return status, template.format(**values)


def _single_curve(x0) -> tuple[State, bool]:
    from flow.geometry import prepare_polygon

    x, oriented = prepare_polygon(x0)
    return State.from_curves([x]), oriented


def evaluate_fields(x: FloatArray | State, law, tangential, ends=None) -> Snapshot:
    """Everything the scheme computes on the polygon ``x`` (no time step): a snapshot at t = 0.

    ``ends``: the end conditions of open curves of a state (see :func:`evolve`).
    """
    from flow.stepper import Stepper

    state = x if isinstance(x, State) else State.from_curves([np.ascontiguousarray(x, float)])
    stepper = Stepper(state, law, tangential, TimeControl(), ends=ends)
    return _snapshot(stepper, stepper.x, 0.0, 0, 0.0, 0)


def _snapshot(stepper, x, t: float, step: int, dt: float, index: int) -> Snapshot:
    fields = stepper.fields(None if x is stepper.x else x)
    curve = stepper.curve_stats(x, fields)
    state = stepper.state
    return Snapshot(t=t, step=step, dt=dt, index=index, x=x.copy(), fields=fields,
                    length=float(curve["length"].sum()), area=float(curve["area"].sum()),
                    omega=float(curve["omega"][0]) if curve["omega"].size else 0.0,
                    offsets=state.offsets.copy(), closed=state.closed.copy(),
                    ids=state.ids.copy(), curve_data=curve, next_id=state.next_id)


def evolve(
    x0: npt.ArrayLike | State,
    law,
    tangential,
    time_control: TimeControl,
    *,
    cadence: Cadence = Cadence(),
    on_output: Callable[[Snapshot], None] | None = None,
    sample_times: Sequence[float] = (),
    on_sample: Callable[[int, Snapshot], None] | None = None,
    on_event: Callable[[Event], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
    start: Snapshot | None = None,
    start_written: bool = True,
    area0: float | npt.ArrayLike | None = None,
    length0: float | npt.ArrayLike | None = None,
    check_intersections: bool = True,
    poll_seconds: float = 0.1,
    poll_steps: int | None = None,
    turning: npt.ArrayLike | None = None,
    on_progress: Callable[[float, int, float], None] | None = None,
    topology: TopologyControl | None = None,
    ends=None,
    on_start: Callable[[], None] | None = None,
) -> EvolveResult:
    """Evolve curves by ``beta n + alpha t`` with the scheme of Section 5.

    Parameters
    ----------
    x0 : ndarray of shape (N, 2), or State
        One closed polygon (checked; a clockwise polygon is reversed and ``result.oriented``
        is False), or a :class:`~flow.state.State` of several curves, disjoint, the closed
        ones oriented by nesting (:func:`flow.state.orient_by_nesting`), used as given.
    law, tangential, time_control
        What moves the curves and how time advances.
    cadence : Cadence
        When ``on_output`` is called (always also for the initial and the final state).
    sample_times : sequence of float
        Times ``t_j`` at which ``on_sample(j, snapshot)`` is called with the first discrete
        state whose time reaches ``t_j`` (the sampling protocol of the paper's tables).
    on_event : callable
        Called with an :class:`Event` when a curve vanishes.
    should_stop : callable
        Polled at every output and sample time and about every ``poll_seconds`` of wall
        time; returning True ends the run as ``stopped``.
    start : Snapshot
        Resume from this state (``t``, ``step``, ``index``, curves); its output is not
        repeated.
    start_written : bool
        Whether ``start`` is in the output. False when a resume dropped it (a state written
        out of cadence, e.g. at a kill): it is then written again if the run ends there.
    area0 : float or array_like of shape (C,)
        Each curve's ``A0`` of the rule ``A / A0 < delta`` and of an area constraint (its area
        now when not given).
    length0 : float or array_like of shape (C,)
        Each curve's ``L0`` of a length constraint (its length now when not given).
    check_intersections : bool
        Look for crossings of the curves in every state reported (output and sample times,
        the end).
    poll_seconds : float
        The compiled loop returns to Python about this often (results do not depend on it).
    poll_steps : int, optional
        Return to Python every this many steps instead (a fixed chunk).
    turning : array_like of shape (C,), optional
        The total turning each curve keeps (default ``+-2 pi`` by its orientation).
    on_progress : callable, optional
        ``on_progress(t, step, ratio)`` whenever the loop returns (about every
        ``poll_seconds``), ``ratio`` the largest ``A / A0`` of the curves.
    topology : TopologyControl, optional
        Splits, merges, swallowtail cuts, vanishing of small curves and resampling, looked
        for before every step; each change is an :class:`Event` (``on_event``).
    on_start : callable, optional
        Called once, when the first call of the compiled loop has returned: the loop is
        loaded (or compiled) and its first steps, up to the first output time or poll, are
        done (``run.json``'s ``first_step_at``).
    ends : mapping or sequence, optional
        The end conditions of the open curves: ``(start, end)`` pairs of
        :class:`flow.ends.End` by curve id, or in the order of the curves (None for a
        closed one); an open curve without them has two fixed ends.

    Returns
    -------
    EvolveResult
    """
    wall0 = _time.perf_counter()
    oriented = True
    if start is not None:
        state = start.state
    elif isinstance(x0, State):
        state = x0
    else:
        state, oriented = _single_curve(x0)
    run = _Loop(state, law, tangential, time_control, cadence=cadence, start=start,
                start_written=start_written, area0=area0, length0=length0, turning=turning,
                topology=topology, ends=ends, sample_times=sample_times, on_output=on_output,
                on_sample=on_sample, on_event=on_event, should_stop=should_stop,
                on_progress=on_progress, check_intersections=check_intersections,
                poll_seconds=poll_seconds, poll_steps=poll_steps)
    going = run.advance()
    if on_start is not None:
        on_start()
    while going:
        going = run.advance()
    status, message, final = run.finish()
    stepper = run.stepper
    return EvolveResult(status=status, reason=run.reason, message=message, final=final,
                        steps=stepper.step, wall_time=_time.perf_counter() - wall0,
                        oriented=oriented,
                        extras={"area0": stepper.area0,
                                "length0": stepper.curves.stats[:, codes.LENGTH0].copy(),
                                "loops": list(stepper.loops), "loop_time": run.loop_time},
                        events=run.events)


class _Loop:
    """The driver's state between returns from the compiled loop (:meth:`advance` once each).

    It owns the :class:`~flow.stepper.Stepper` and decides, after each return, what the run
    does: report a sample or a snapshot, change the topology, drop a vanished curve, look for
    crossings, or end (with the reason that :meth:`finish` turns into status and message).
    """

    def __init__(self, state: State, law, tangential, tc: TimeControl, *, cadence: Cadence,
                 start: Snapshot | None, start_written: bool, area0, length0, turning,
                 topology, ends, sample_times, on_output, on_sample, on_event, should_stop,
                 on_progress, check_intersections: bool, poll_seconds: float,
                 poll_steps: int | None) -> None:
        from flow.kernels import find_intersection_of
        from flow.stepper import Stepper

        self.find_intersection = find_intersection_of
        self.vanish = max(float(tc.stop_area_ratio), float(tc.vanish_area_ratio))
        loop_control = TimeControl(**{**tc.__dict__, "stop_area_ratio": self.vanish})
        if area0 is not None:
            area0 = np.broadcast_to(np.asarray(area0, dtype=float), (state.curves,))
        if length0 is not None:
            length0 = np.broadcast_to(np.asarray(length0, dtype=float), (state.curves,))
        t, step, self.index, dt = (0.0, 0, 0, 0.0) if start is None else (
            start.t, start.step, start.index, start.dt)
        self.stepper = Stepper(state, law, tangential, loop_control, t=t, step=step, dt=dt,
                               area0=area0, length0=length0, turning=turning,
                               topology=topology, ends=ends)
        self.law, self.tc, self.cadence = law, tc, cadence
        self.samples = np.asarray(sorted(float(s) for s in sample_times), dtype=float)
        self.next_sample = (int(np.searchsorted(self.samples, t, side="right"))
                            if start is not None else 0)
        self.on_output, self.on_sample, self.on_event = on_output, on_sample, on_event
        self.should_stop, self.on_progress = should_stop, on_progress
        self.check_intersections = check_intersections
        self.poll_seconds, self.poll_steps = poll_seconds, poll_steps
        self.events: list[Event] = []
        # A resumed run starts from a snapshot already written: never write it again.
        self.emitted: list[Snapshot] = [start] if start is not None and start_written else []
        self.code, self.reason, self.crossing = codes.REACHED, "end", None
        self.chunk = poll_steps or 1
        self.loop_time = 0.0  # seconds in the calls of the compiled loop
        if start is None:
            self.emit(self.snapshot())

    def next_output_time(self, i: int) -> float:
        return (i + 1) * self.cadence.every if self.cadence.every else math.inf

    def snapshot(self, x=None, ts=None, steps=None) -> Snapshot:
        stepper = self.stepper
        return _snapshot(stepper, stepper.x if x is None else x, stepper.t if ts is None else ts,
                         stepper.step if steps is None else steps, stepper.dt, self.index)

    def emit(self, s: Snapshot) -> None:
        self.emitted[:] = [s]
        if self.on_output is not None:
            self.on_output(s)

    def advance(self) -> bool:
        """Run the compiled loop to the next target and act on why it returned; False: end."""
        stepper, tc, samples = self.stepper, self.tc, self.samples
        target = min(self.next_output_time(self.index), tc.end)
        if self.next_sample < samples.size:
            target = min(target, samples[self.next_sample])
        land = target == tc.end
        budget = tc.max_steps - stepper.step
        limit = "max-steps"
        every_steps = self.cadence.every_steps
        if every_steps and every_steps - stepper.step % every_steps <= budget:
            budget = every_steps - stepper.step % every_steps
            limit = "output"
        if self.chunk < budget:
            budget = self.chunk
            limit = "poll"
        started = _time.perf_counter()
        code = self.code = stepper.advance(target, land, budget)
        # Return to Python about every poll_seconds: grow or shrink the chunk of steps.
        spent = _time.perf_counter() - started
        self.loop_time += spent
        if limit == "poll" and not self.poll_steps:
            self.chunk = max(1, int(self.chunk * min(4.0, self.poll_seconds / max(spent, 1e-9))))
        if code < 0:
            return False
        if code == codes.TOPOLOGY:
            changed = _change_topology(stepper, self.on_event, self.events)
            if stepper.state.curves == 0:
                self.code, self.reason = codes.STOP_AREA, "vanished"
                stepper.set_state(changed)  # the last curves, for the final snapshot
                return False
            return True
        if self.on_progress is not None:
            stats = stepper.curves.stats
            self.on_progress(stepper.t, stepper.step,
                             float(np.max(stats[:, codes.AREA] / stats[:, codes.AREA0])))
        # Crossings are looked for in every state that is reported (a sample, a snapshot,
        # the end), not at every return to Python: a search costs about as much as a step.
        reported = (code in (codes.STOP_AREA, codes.STOP_STATIONARY)
                    or (code == codes.MAX_STEPS and limit != "poll")
                    or stepper.t >= tc.end or stepper.t >= self.next_output_time(self.index)
                    or (self.next_sample < samples.size
                        and stepper.t >= samples[self.next_sample]))
        if self.check_intersections and reported:
            i, j = self.find_intersection(stepper.x, stepper.state.offsets,
                                          stepper.state.closed)
            if i >= 0:
                self.code = -100
                self.crossing = (i, j)
                return False
        while self.next_sample < samples.size and stepper.t >= samples[self.next_sample]:
            if self.on_sample is not None:
                self.on_sample(self.next_sample, self.snapshot())
            self.next_sample += 1
        if code == codes.STOP_AREA:
            c = stepper.failure[0]
            if stepper.state.curves > 1:
                event = Event(stepper.t, stepper.step, "vanish", (int(stepper.state.ids[c]),))
                self.events.append(event)
                if self.on_event is not None:
                    self.on_event(event)
                stepper.remove([c])
                return True
            self.reason = "area-ratio" if tc.stop_area_ratio >= self.vanish else "vanished"
            return False
        if code == codes.STOP_STATIONARY:
            self.reason = "stationary"
            return False
        if code == codes.MAX_STEPS and limit == "max-steps":
            self.reason = "max-steps"
            return False
        if stepper.t >= tc.end:
            self.reason = "end"
            return False
        if stepper.t >= self.next_output_time(self.index) or (code == codes.MAX_STEPS
                                                              and limit == "output"):
            self.index += 1
            # A step longer than `every` passes several output times: one snapshot for all.
            while stepper.t >= self.next_output_time(self.index):
                self.index += 1
            self.emit(self.snapshot())
        if self.should_stop is not None and self.should_stop():
            self.reason = "user"
            return False
        return True

    def finish(self) -> tuple[str, str, Snapshot]:
        """Status, message and final snapshot of the run (written unless it already was)."""
        stepper, tc, code = self.stepper, self.tc, self.code
        t, step = stepper.t, stepper.step
        values = dict(t=t, step=step, ratio=tc.stop_area_ratio, vanish=self.vanish,
                      stationary=tc.stop_stationary, when=f"at step {step}, t = {t:.6g}",
                      open="" if np.all(stepper.state.closed) else
                      "; of an open curve |A - A_prev| / L^2")
        if code < 0:
            if code == -100:
                self.reason = "self-intersection"
                # Crossings are checked at output times: the last snapshot is the last good one.
                final = self.emitted[0] if self.emitted else self.snapshot()
                values["crossing"] = _crossing(stepper.state, *self.crossing)
            else:
                self.reason = _FAILURES[code]
                curve, info = stepper.failure
                values.update(info=info, what=_which(stepper.state, curve), where="",
                              r_min=float(stepper.row(codes.R).min()),
                              expected=_expected(stepper, curve))
                if self.reason == "nonfinite" and info >= 0:
                    values["where"] = f" at vertex {int(info)}"
                left = _off_the_surface(self.law, stepper)
                if self.reason == "nonfinite" and left is not None:
                    self.reason = "off-surface"
                    values["where"] = left
                if code == codes.FAIL_STEP or step == 0:
                    # The current state passed its checks; only the next step could not be taken.
                    final = self.snapshot()
                else:
                    final = self.snapshot(x=stepper.x_prev, ts=t - stepper.dt, steps=step - 1)
        elif self.emitted and self.emitted[0].step == step:
            final = self.emitted[0]  # written already
        else:
            # The last snapshot is written or queued: this loop lets go of its arrays before
            # the final state's are made, which may then reuse their memory (1e6 points:
            # 0.1 GB that is not faulted in afresh).
            self.emitted.clear()
            final = self.snapshot()
        status, message = _message(self.reason, **values)
        if not self.emitted or self.emitted[0].step != final.step:
            self.index += 1
            final.index = self.index
            self.emit(final)
        else:
            final = self.emitted[0]
        return status, message, final


def _off_the_surface(law, stepper) -> str | None:
    """Where a surface law's surface stopped being defined along the current curves, if so."""
    surface = getattr(law, "surface", None)
    if surface is None:
        return None
    from flow.surfaces import first_undefined

    for c in range(stepper.state.curves):
        bad = first_undefined(surface, stepper.state.curve(c))
        if bad is not None:
            what, x1, x2, value = bad
            return f"{what} = {value!r} at (x1, x2) = ({x1:.6g}, {x2:.6g})"
    return None


def _change_topology(stepper, on_event, events: list) -> State:
    """Reconnect, resample or drop curves as :func:`flow.topology.update_topology` finds.

    Returns the state before the change (to show the last curves if none is left).
    """
    from flow.topology import update_topology

    tp = stepper.topology_control
    before = stepper.state.copy()
    x, offsets, closed, ids, next_id, found, stepper.contacts = update_topology(
        stepper.x.copy(), before.offsets, before.closed, before.ids, before.next_id,
        stepper.contacts, spacing=tp.spacing, tolerance=tp.tolerance, distance=tp.distance,
        arc_factor=tp.arc_factor, split=tp.split, merge=tp.merge, min_points=tp.min_points,
        min_area=stepper.topology.min_area, skin=tp.skin)
    if offsets.size == 1:
        stepper.state = State(np.zeros((0, 2)), offsets, closed, ids, next_id)
    else:
        stepper.replace(State(x, offsets, closed, ids, next_id))
    for change in found:
        event = Event(stepper.t, stepper.step, change.kind, change.parents, change.children,
                      change.point)
        events.append(event)
        if on_event is not None:
            on_event(event)
    return before


def _which(state: State, curve: int) -> str:
    """`` of curve 3`` (its id) when there are several curves, else nothing."""
    if state.curves <= 1 or curve < 0:
        return ""
    return f" of curve {int(state.ids[curve])}"


def _expected(stepper, curve: int) -> str:
    if curve < 0:
        return "2 pi"
    turning = float(stepper.curves.turning[curve])
    m = turning / (2.0 * math.pi)
    return "2 pi" if m == 1.0 else f"{turning:.4g}"


def _crossing(state: State, i: int, j: int) -> str:
    """``edges i and j intersect`` (local edge numbers, with curve ids if there are several)."""
    offsets = state.offsets
    ci = int(np.searchsorted(offsets, i, side="right") - 1)
    cj = int(np.searchsorted(offsets, j, side="right") - 1)
    if state.curves == 1:
        return f"edges {i} and {j} intersect"
    return (f"edge {i - offsets[ci]} of curve {int(state.ids[ci])} and edge {j - offsets[cj]} "
            f"of curve {int(state.ids[cj])} intersect")
