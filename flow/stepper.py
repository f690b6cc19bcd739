"""The object that owns a compiled state of several curves and advances it in time.

:class:`Stepper` is to :func:`flow.solver.evolve` what SciPy's ``OdeSolver`` is to
``solve_ivp``: it holds the compiled loop (:mod:`flow.codegen`), the points, the work
arrays and the clock, and :meth:`Stepper.advance` runs the loop up to a target time, a
step budget or a stopping rule. The driver decides the targets (output and sample times),
reports snapshots and events, and turns status codes into results.
"""

from __future__ import annotations

import contextlib
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from flow import codes
from flow.codegen import load_kernel
from flow.geometry import compute_area, compute_length
from flow.state import State, expected_turning

if TYPE_CHECKING:
    from flow.ends import End
    from flow.laws import NormalVelocity
    from flow.solver import TimeControl, TopologyControl
    from flow.tangential import Tangential

FloatArray = npt.NDArray[np.float64]

#: Vertex arrays of a snapshot (one value per point) and edge arrays (one per edge).
POINT_FIELDS = ("curvature", "tangential_velocity", "local_length", "relative_local_length",
                "normal_velocity", "tangent_angle", "normal")
EDGE_FIELDS = ("edge_length", "edge_curvature", "edge_normal_velocity", "edge_tangent_angle")


def _length(state: State, c: int) -> float:
    """The length of curve ``c`` (an open curve without the chord back to its start)."""
    x = state.curve(c)
    if state.closed[c]:
        return compute_length(x)
    return float(np.hypot(*np.diff(x, axis=0).T).sum())


class Stepper:
    """A state of curves, the compiled loop for its law, and the clock.

    Parameters
    ----------
    state : State
        The curves, already checked: closed ones oriented by nesting, open ones running from
        their start to their end (:mod:`flow.ends`).
    law, tangential, time_control
        What moves the curves and how time advances (:mod:`flow.laws`,
        :mod:`flow.tangential`, :class:`flow.solver.TimeControl`).
    t, step, dt : float, int, float
        The clock to start from (a resumed run continues its own).
    area0 : array_like of shape (C,), optional
        Each curve's ``A0`` of the rule ``A / A0 < stop_area_ratio`` and of the area
        constraint (default: its area now).
    length0 : array_like of shape (C,), optional
        Each curve's ``L0`` of the length constraint (default: its length now).
    turning : array_like of shape (C,), optional
        The total turning each closed curve keeps (default ``+-2 pi`` by its orientation).
    topology : TopologyControl, optional
        Splits, merges, vanishing and resampling (off by default).
    ends : mapping or sequence, optional
        The end conditions of the open curves (:class:`flow.ends.End` pairs ``(start,
        end)``), by curve id or in the order of the curves (:func:`flow.ends.ends_by_curve`);
        an open curve without them has two fixed ends. Each must hold at time ``t`` (a
        ``ValueError`` says which does not); the end points are then put exactly onto
        their conditions.
    loop : {"auto", "inlined", "generic"}, optional
        Which compiled loop runs the law (:func:`flow.codegen.load_kernel`; default
        ``$FLOW_LOOP``, else ``"auto"``). With ``"auto"`` a new law starts in the generic
        loop while a process in the background compiles its own, which the stepper takes
        over between two calls of the loop once it is ready; the numbers are the same.

    Raises
    ------
    ValueError
        For an open curve with fewer than 2 edges, an end that misses its condition, or a
        law or tangential velocity that open curves do not support (a nonlocal constraint,
        the crystalline velocity).
    """

    def __init__(self, state: State, law: NormalVelocity, tangential: Tangential,
                 time_control: TimeControl, *, t: float = 0.0, step: int = 0, dt: float = 0.0,
                 area0: npt.ArrayLike | None = None, turning: npt.ArrayLike | None = None,
                 length0: npt.ArrayLike | None = None,
                 topology: TopologyControl | None = None,
                 ends: Mapping[int, Sequence[End]] | Sequence | None = None,
                 loop: str | None = None) -> None:
        from flow.ends import ends_by_curve

        self.law = law
        self.tangential = tangential
        conditions = ends_by_curve(state, ends)
        if not np.all(state.closed):
            if law.constraint != "none":
                raise ValueError(f"the nonlocal constraint {law.constraint!r} applies to closed "
                                 "curves only")
            if tangential.kind == "crystalline":
                raise ValueError("the crystalline tangential velocity applies to closed curves "
                                 "only")
        # The moving ends by curve id and side; each gets a slot of the law module.
        self.ends = {int(state.ids[c]): pair for c, pair in enumerate(conditions)
                     if pair is not None}
        moving = [e for pair in self.ends.values() for e in pair if e.condition == "moving"]
        self._slots = {id(e): s for s, e in enumerate(moving)}
        self._moving = [(e.x1, e.x2) for e in moving]
        self._time_control = time_control
        self._loop = loop
        #: ``(first step, "own" or "generic", kernel package)`` of each loop that ran.
        self.loops: list[tuple[int, str, str]] = []
        from flow.solver import TopologyControl
        from flow.topology_work import default_min_area, make_contact_work

        self.topology_control = topology if topology is not None else TopologyControl()
        tp = self.topology_control
        self.clock = np.zeros(codes.NCLOCK)
        self.clock[codes.C_T] = t
        self.clock[codes.C_STEP] = step
        self.clock[codes.C_DT] = dt
        self._load(not np.all(state.closed))
        min_area = tp.min_area if tp.min_area is not None else (
            default_min_area(state.x, state.offsets) if tp.enabled else 0.0)  # unused if off
        self._topology = (int(tp.enabled), int(tp.split), int(tp.merge), float(tp.distance),
                          float(tp.arc_factor), float(tp.skin), int(tp.min_points),
                          float(min_area), float(tp.spacing or 0.0), float(tp.tolerance))
        size = (2 * state.x.shape[0], 2 * state.curves) if tp.enabled else (1, 1)
        self.contacts = make_contact_work(*size)
        self.set_state(self._placed(state, t), area0, turning, length0)

    def _load(self, open_curves: bool) -> None:
        """Load the loop and build its records: for closed curves only, or also open ones.

        The loop has only the parts this run uses (open curves, topological changes, the
        step chosen by accuracy, a nonlocal constraint): it compiles faster without the
        others (:func:`flow.codegen.law_source`).
        """
        law, tangential, tc = self.law, self.tangential, self._time_control
        self.kernel = load_kernel(law.w, law.F, tangential.shape.phi, tangential.shape.dphi,
                                  ends=self._moving, open_curves=open_curves,
                                  topology=bool(self.topology_control.enabled),
                                  step_control=tc.tolerance > 0.0,
                                  constrained=law.constraint != "none", loop=self._loop)
        self._marked = self.kernel.ready
        self._own_started = False
        self._note_loop()
        self.open_curves = open_curves
        loop = self.kernel.module
        # Fixed scalar types: each new type combination would be a new compiled signature.
        self.settings = loop.Settings(
            float(tc.step) if tc.step is not None else -1.0, float(tc.lam),
            int(tangential.mode), float(tangential.kappa1), float(tangential.kappa2),
            float(tc.stop_area_ratio), float(tc.stop_stationary), float(tc.collapse_ratio),
            float(tc.min_step), int(codes.CONSTRAINTS[law.constraint]), float(tc.tolerance))
        self.law_data = loop.LawData(np.ascontiguousarray(self.kernel.parameters, dtype=float),
                                     np.ascontiguousarray(law.image, dtype=float),
                                     np.ascontiguousarray(law.box, dtype=float),
                                     self.kernel.pointers)

    def _records(self, module) -> tuple:
        """``(curves, settings, law_data, topology)`` of this state for another loop module
        (the same arrays in that module's record types; no pointers for a law's own loop)."""
        law = module.LawData(*self.law_data[:3])
        return (module.Curves(*self.curves), module.Settings(*self.settings), law,
                module.Topology(*self.topology))

    def _start_own_loop(self) -> None:
        """Have a process in the background compile the law's own loop (the generic one runs)."""
        import numba

        from flow.codegen import compile_in_background, own_kernel

        own = own_kernel(self.kernel)
        curves, settings, law, topology = self._records(own.module)
        typeof = numba.typeof
        compile_in_background(self.kernel, {
            "evaluate": tuple(typeof(a) for a in (self.x, self.work, curves, settings, law,
                                                   0.0)),
            "advance": tuple(typeof(a) for a in (self.x, self.x_prev, self.work, curves,
                                                  settings, law, self.clock, 0.0, True, 0,
                                                  topology, self.scratch)),
        })
        self._own_started = True

    def _take_own_loop(self) -> None:
        """Run the law's own loop from now on, if its background compile has finished."""
        from flow.codegen import is_compiled, own_kernel

        kernel = self.kernel
        if not is_compiled(kernel.directory, kernel.pending):
            return
        own = own_kernel(kernel)
        self.curves, self.settings, self.law_data, self.topology = self._records(own.module)
        self.kernel = own
        self._marked = True
        self._note_loop()

    def _note_loop(self) -> None:
        """Add the current loop to :attr:`loops` (from the current step)."""
        step = self.step
        kind = "generic" if self.kernel.pointers else "own"
        if self.loops and self.loops[-1][0] == step:
            self.loops.pop()  # replaced before it took a step
        if not self.loops or self.loops[-1][1:] != (kind, self.kernel.name):
            self.loops.append((step, kind, self.kernel.name))

    def _placed(self, state: State, t: float) -> State:
        """``state`` with each open curve checked and its end points exactly on their conditions."""
        from flow.ends import snap, violation

        state = state.copy()
        for c in range(state.curves):
            if state.closed[c]:
                continue
            x = state.curve(c)
            curve_id = int(state.ids[c])
            if x.shape[0] < 3:
                raise ValueError(f"open curve {curve_id} has {x.shape[0] - 1} edge(s): it "
                                 "needs at least 2")
            for side, end in enumerate(self.ends[curve_id]):
                problem = violation(end, x, bool(side), t)
                if problem is not None:
                    name = "end" if side else "start"
                    raise ValueError(f"open curve {curve_id}, {name}: {problem}")
                x[-1 if side else 0] = snap(end, x[-1 if side else 0], t)
        return state

    # -- the state

    def set_state(self, state: State, area0: npt.ArrayLike | None = None,
                  turning: npt.ArrayLike | None = None,
                  length0: npt.ArrayLike | None = None) -> None:
        """Replace the curves (after a curve vanished or the topology changed).

        A new open curve without end conditions gets two fixed ends.
        """
        from flow.ends import fixed

        if not np.all(state.closed) and not self.open_curves:
            self._load(True)
        for c in range(state.curves):
            if not state.closed[c]:
                self.ends.setdefault(int(state.ids[c]), (fixed(), fixed()))
        self.state = state.copy()
        self.x = self.state.x
        self.x_prev = self.x.copy()
        self.work = np.zeros(codes.NWORK * self.x.shape[0])
        self.scratch = np.zeros((2, *self.x.shape)) if self._time_control.tolerance > 0 else (
            np.zeros((2, 0, 2)))
        stats = np.zeros((state.curves, codes.NSTAT))
        stats[:, codes.AREA0] = ([compute_area(state.curve(c)) for c in range(state.curves)]
                                 if area0 is None else np.asarray(area0, dtype=float))
        stats[:, codes.LENGTH0] = ([_length(state, c) for c in range(state.curves)]
                                   if length0 is None else np.asarray(length0, dtype=float))
        turns = expected_turning(state) if turning is None else np.asarray(turning, float)
        from flow.ends import end_table

        conditions = [None if self.state.closed[c] else self.ends[int(self.state.ids[c])]
                      for c in range(self.state.curves)]
        kind = np.where(self.state.closed, codes.KIND_CLOSED, codes.KIND_OPEN).astype(np.int64)
        self.curves = self.kernel.module.Curves(
            self.state.offsets, self.state.closed, np.ascontiguousarray(turns), stats, kind,
            end_table(self.state, conditions, self._slots))
        if self.topology_control.enabled:
            from flow.topology import contact_work_fits, make_contact_work

            if not contact_work_fits(self.contacts, self.x.shape[0], state.curves):
                self.contacts = make_contact_work(2 * self.x.shape[0], 2 * state.curves,
                                                  self.contacts.pairs.shape[0])
        self.topology = self.kernel.module.Topology(*self._topology, self.contacts)
        if self.kernel.pending is not None and not self._own_started:
            self._start_own_loop()
        # Stationarity compares with the previous step of the same curves.
        self.clock[codes.C_HAS_PREV] = 0.0
        self._evaluated = False

    def replace(self, state: State) -> None:
        """Take the curves of ``state`` (after a topological change): a curve whose id was
        here keeps its A0, L0 and turning; a new one starts with its own area and length."""
        stats, turning = self.curves.stats, self.curves.turning
        row = {int(i): c for c, i in enumerate(self.state.ids)}
        own = [compute_area(state.curve(c)) for c in range(state.curves)]
        lengths = [compute_length(state.curve(c)) for c in range(state.curves)]
        fresh = expected_turning(state)
        keep = [row.get(int(i)) for i in state.ids]
        self.set_state(
            state,
            [stats[k, codes.AREA0] if k is not None else a for k, a in zip(keep, own,
                                                                            strict=True)],
            [turning[k] if k is not None else f for k, f in zip(keep, fresh, strict=True)],
            [stats[k, codes.LENGTH0] if k is not None else v for k, v in zip(keep, lengths,
                                                                              strict=True)])
        self.clock[codes.C_HOLD] = 1.0  # step once before looking for changes again

    def remove(self, curves: Sequence[int]) -> None:
        """Drop the curves with the given indices; the others keep their A0, ends and clock."""
        keep = [c for c in range(self.state.curves) if c not in set(curves)]
        stats = self.curves.stats
        has_prev = self.clock[codes.C_HAS_PREV]
        self.set_state(self.state.select(keep), stats[keep, codes.AREA0],
                       self.curves.turning[keep], stats[keep, codes.LENGTH0])
        self.curves.stats[:, codes.A_PREV] = stats[keep, codes.A_PREV]
        self.curves.stats[:, codes.L_PREV] = stats[keep, codes.L_PREV]
        self.clock[codes.C_HAS_PREV] = has_prev

    @property
    def t(self) -> float:
        return float(self.clock[codes.C_T])

    @property
    def step(self) -> int:
        return int(self.clock[codes.C_STEP])

    @property
    def dt(self) -> float:
        return float(self.clock[codes.C_DT])

    @property
    def area0(self) -> FloatArray:
        return self.curves.stats[:, codes.AREA0].copy()

    # -- stepping

    def advance(self, target: float, land: bool, max_steps: int) -> int:
        """Run the loop until ``target``, ``max_steps`` steps or a rule; return the status code.

        On a breakdown the last good state is in :attr:`x_prev`; :attr:`failure` says where.
        """
        first = self.step
        budget = int(max(max_steps, 0))
        while True:
            if self.kernel.pending is not None:
                self._take_own_loop()
            left = budget - (self.step - first)
            # The generic loop runs in chunks of ~1e6 point steps (~0.3 s), so that the
            # law's own loop takes over soon after its compile ends.
            chunk = left if self.kernel.pending is None else min(
                left, max(1, 1_000_000 // max(self.x.shape[0], 1)))
            with self._calls():
                status = self.kernel.module.advance(
                    self.x, self.x_prev, self.work, self.curves, self.settings,
                    self.law_data, self.clock, float(target), bool(land), chunk,
                    self.topology, self.scratch)
            if not (status == codes.MAX_STEPS and chunk < left):
                break
        if not self._marked:
            self._mark()
        # After the budget of steps the loop returns before the new state's velocities.
        self._evaluated = not (status == codes.MAX_STEPS and self.step > first)
        return int(status)

    @property
    def failure(self) -> tuple[int, float]:
        """``(curve, info)`` of the last breakdown or stop (the loop's clock entries)."""
        return int(self.clock[codes.C_CURVE]), float(self.clock[codes.C_INFO])

    def evaluate(self, x: FloatArray | None = None) -> None:
        """Compute the velocities of the current state (or of ``x``) into the work arrays."""
        x = self.x if x is None else np.ascontiguousarray(x)
        with self._calls():
            self.kernel.module.evaluate(x, self.work, self.curves, self.settings,
                                        self.law_data, self.t)
        self._evaluated = x is self.x
        if not self._marked:
            self._mark()

    def _calls(self):
        """The context of a call of the loop (quiet about the generic loop's pointers)."""
        if not self.kernel.pointers:
            return contextlib.nullcontext()
        from flow.codegen import pointer_calls

        return pointer_calls()

    def _mark(self) -> None:
        """Mark the loop's package compiled once both its functions have run here."""
        from flow.codegen import mark_compiled

        self._marked = mark_compiled(self.kernel)

    # -- what a snapshot shows

    def row(self, r: int) -> FloatArray:
        """Row ``r`` of every curve's work block (:mod:`flow.codes`), one value per point (a copy)."""
        offsets = self.state.offsets
        if self.state.curves == 1:
            n = int(offsets[1])
            return self.work[r * n:(r + 1) * n].copy()
        parts = [self.work[codes.NWORK * a + r * (b - a):codes.NWORK * a + (r + 1) * (b - a)]
                 for a, b in zip(offsets[:-1], offsets[1:], strict=True)]
        return np.concatenate(parts) if parts else np.zeros(0)

    def fields(self, x: FloatArray | None = None) -> dict[str, FloatArray]:
        """Vertex and edge arrays of the current state (or ``x``), each of length M.

        ``curvature`` (k*), ``tangential_velocity`` (alpha), ``local_length`` (g = N_c r*),
        ``relative_local_length`` (r_phi of the curve's shape function), ``normal_velocity``
        (beta*), ``tangent_angle`` (nu*), ``normal`` (M, 3); edge arrays ``edge_length``
        (r), ``edge_curvature`` (k), ``edge_normal_velocity`` (beta), ``edge_tangent_angle``
        (nu), where entry i is the edge ending at point i; at the first point of an open
        curve no edge ends, and the edge arrays hold NaN there. For an open curve of ``N``
        edges ``g = N r*`` with the one-sided ``r*`` of its end points (the length of the
        end edge), and at its ends ``tangential_velocity`` and ``normal_velocity`` are the
        velocities the end conditions give (0 at a fixed end).
        """
        if x is not None or not self._evaluated:
            self.evaluate(x)
        row = self.row
        edges = self.state.sizes - np.where(self.state.closed, 0, 1)
        n = np.repeat(edges, self.state.sizes)
        r = row(codes.R)
        r_dual = row(codes.R_DUAL)
        k = row(codes.K)
        k_dual = row(codes.K_DUAL)
        nu_dual = row(codes.NU_DUAL)
        starts = self.state.offsets[:-1]
        if self.tangential.mode == codes.TANGENTIAL_ADJUSTED and np.all(self.state.closed):
            # The loop stored phi(k_i) and phi(k*_i) with the tangential velocity.
            phi_edges, phi_vertices = row(codes.PHI), row(codes.PHI_DUAL)
        else:
            phi = self.tangential.shape
            phi_edges, phi_vertices = phi(k), phi(k_dual)
        # r_phi = N_c r*_i phi(k*_i) / sum_j phi(k_j) r_j, per curve.
        weight = np.repeat(np.add.reduceat(phi_edges * r, starts), self.state.sizes)
        normal = np.zeros((r.size, 3))
        normal[:, 0] = -np.sin(nu_dual)
        normal[:, 1] = np.cos(nu_dual)
        out = {
            "curvature": k_dual,
            "tangential_velocity": row(codes.ALPHA),
            "local_length": n * r_dual,
            "relative_local_length": n * r_dual * phi_vertices / weight,
            "normal_velocity": row(codes.BETA_DUAL),
            "tangent_angle": nu_dual,
            "normal": normal,
            "edge_length": r,
            "edge_curvature": k,
            "edge_normal_velocity": row(codes.BETA),
            "edge_tangent_angle": row(codes.NU),
        }
        first = starts[~self.state.closed]
        if first.size:
            for name in EDGE_FIELDS:
                out[name][first] = np.nan
        return out

    def curve_stats(self, x: FloatArray, fields: dict[str, FloatArray]) -> dict[str, FloatArray]:
        """Per-curve ``length``, ``area`` (signed), ``area0``, ``omega``, ``points`` of ``x``."""
        offsets = self.state.offsets
        r = fields["edge_length"]
        # An open curve's first entry is no edge.
        length = np.array([float(r[a + (0 if closed else 1):b].sum()) for a, b, closed in zip(
            offsets[:-1], offsets[1:], self.state.closed, strict=True)])
        area = np.array([compute_area(x[a:b]) for a, b in zip(offsets[:-1], offsets[1:],
                                                             strict=True)])
        stats = self.curves.stats
        return {"length": length, "area": area, "area0": self.area0,
                "length0": stats[:, codes.LENGTH0].copy(), "omega": stats[:, codes.OMEGA].copy(),
                "multiplier": stats[:, codes.LAMBDA].copy(), "points": np.diff(offsets)}
