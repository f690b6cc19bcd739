"""Speed of the compiled time loop on the Table 6 problem, optionally against a C reference.

The problem is the one of Table 6 (Section 6): ``beta = w(nu) k`` with
``w(nu) = a^2 b^2 / (2T (a^2 sin^2 nu + b^2 cos^2 nu))``, ``a = 3``, ``b = 1``, ``T = 1``,
the curvature adjusted tangential velocity with the smoothed shape
``phi(k) = 1 - eps + eps sqrt(1 - eps + eps k^2)``, ``eps = 0.5``, ``kappa1 = kappa2 = 100``,
the fixed step ``tau = 0.1 / N^2`` and the ellipse ``x_i = (3 cos 2 pi i/N, sin 2 pi i/N)``.

:func:`run_benchmark` times :func:`flow.solver.evolve` on it; ``bench/step.c`` at the top of
the repository is a plain C99 version of the same step (see ``bench/README.md``), and
``--c`` compiles it with ``gcc -O3 -march=native``, checks that it ends on the same polygon and reports
both speeds.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from flow import codes, exact, laws
from flow.errors import FlowError
from flow.laws import NormalVelocity
from flow.solver import TimeControl
from flow.state import State
from flow.tangential import Tangential, curvature_adjusted

FloatArray = npt.NDArray[np.float64]

SIZES = (64, 256, 1024, 4096)
REFERENCE = Path(__file__).resolve().parents[1] / "bench" / "step.c"
# The C final vertex must match flow's to this relative tolerance: the same step, to rounding.
AGREEMENT = 1e-9
# tau = 0.1 / N^2 and extinction at T = 1: 5 N^2 steps reach t = 0.5 (the curve at 0.7 scale).
MAX_STEPS_PER_N2 = 5
WORK_PER_SIZE = 2e7  # point-steps per timed run: about 1.5 s at 80 ns


def table6_problem() -> tuple[NormalVelocity, Tangential]:
    """The law and tangential velocity of the Table 6 benchmark (``a = 3, b = 1, T = 1``)."""
    law = laws.anisotropic(exact.weighted_ellipse_weight(3.0, 1.0, 1.0))
    tangential = curvature_adjusted("smoothed", kappa1=100.0, kappa2=100.0, epsilon=0.5)
    return law, tangential


def default_steps(n: int) -> int:
    """Steps timed at size ``n``: ``max(200, 2e7 / N)``, capped at ``5 N^2`` (``t = 0.5 T``)."""
    return max(200, min(int(WORK_PER_SIZE / n), MAX_STEPS_PER_N2 * n * n))


def _ellipses(curves: int, n: int) -> list[FloatArray]:
    """``curves`` copies of the benchmark ellipse with ``n`` points, side by side, disjoint."""
    return [exact.ellipse(n, 3.0, 1.0) + np.array([7.0 * (c % 10), 3.0 * (c // 10)])
            for c in range(curves)]


def time_loop(curves: list[FloatArray], steps: int, repeat: int = 3) -> tuple[float, FloatArray]:
    """Best time of ``steps`` steps of flow's compiled loop on ``curves``, and the final points.

    Only the loop is timed (:meth:`flow.stepper.Stepper.advance`): compiling or loading the
    kernel and setting up the state happen before the clock starts. The step is
    ``0.1 / N^2`` for the largest ``N`` of the curves.
    """
    from flow.stepper import Stepper

    law, tangential = table6_problem()
    n = max(c.shape[0] for c in curves)
    control = TimeControl(step=0.1 / n**2, max_steps=steps, vanish_area_ratio=0.0)
    best = math.inf
    x = None
    for _ in range(max(repeat, 1)):
        stepper = Stepper(State.from_curves(curves), law, tangential, control, loop="inlined")
        started = time.perf_counter()
        status = stepper.advance(math.inf, False, steps)
        seconds = time.perf_counter() - started
        if status != codes.MAX_STEPS or stepper.step != steps:
            raise FlowError(f"benchmark N = {n}, {steps} steps: the loop ended with status "
                            f"{status} after {stepper.step} steps; use fewer steps (at most "
                            f"about {9 * n * n} before extinction)")
        best = min(best, seconds)
        x = stepper.x.copy()
    return best, x


def run_flow(n: int, steps: int, repeat: int = 3) -> tuple[float, FloatArray]:
    """Best time of ``steps`` steps of flow's time loop at size ``n``, and the final polygon."""
    return time_loop(_ellipses(1, n), steps, repeat)


def warm_up() -> None:
    """Compile (or load from the cache) the time loop for the benchmark problem."""
    time_loop(_ellipses(1, 16), 2, 1)


def compile_reference(directory: Path, source: Path = REFERENCE) -> Path:
    """Compile ``bench/step.c`` with ``gcc -std=c99 -O3 -march=native``; return the program.

    numba compiles for the host CPU as well, so both sides use the same instruction set.

    Raises
    ------
    FlowError
        When gcc is not on the PATH, the source is missing, or it does not compile.
    """
    gcc = shutil.which("gcc")
    if gcc is None:
        raise FlowError("gcc not found on the PATH: cannot build the C reference bench/step.c")
    if not source.is_file():
        raise FlowError(f"the C reference {source} is missing: it lives in the bench/ directory "
                        f"of the source repository, which an installed package does not include")
    program = Path(directory) / "step"
    done = subprocess.run([gcc, "-std=c99", "-O3", "-march=native", "-o", str(program),
                           str(source), "-lm"],
                          capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise FlowError(f"gcc could not compile {source}:\n{done.stderr.strip()}")
    return program


def run_reference(program: Path, n: int, steps: int, repeat: int = 3) -> tuple[float, FloatArray]:
    """Best time of the C reference over ``repeat`` runs, and its final first vertex."""
    best = math.inf
    x0 = None
    for _ in range(max(repeat, 1)):
        done = subprocess.run([str(program), str(n), str(steps)], capture_output=True,
                              text=True, check=False)
        if done.returncode != 0:
            raise FlowError(f"the C reference failed for N = {n}, {steps} steps: "
                            f"{done.stderr.strip()}")
        row = json.loads(done.stdout)
        best = min(best, float(row["seconds"]))
        x0 = np.asarray(row["x0"], dtype=float)
    return best, x0


def check_agreement(n: int, steps: int, x_flow: FloatArray, x_c: FloatArray) -> float:
    """Relative difference of the first vertex; raises FlowError above :data:`AGREEMENT`."""
    difference = float(np.linalg.norm(x_c - x_flow) / np.linalg.norm(x_flow))
    if not difference <= AGREEMENT:
        raise FlowError(f"N = {n}, {steps} steps: the C reference ends at {x_c.tolist()}, flow at "
                        f"{x_flow.tolist()} (relative difference {difference:.3g} > {AGREEMENT:g}): "
                        f"bench/step.c no longer computes the same step as flow/scheme.py")
    return difference


def run_benchmark(sizes=SIZES, steps: int | None = None, repeat: int = 3, c: bool = False,
                  notify=None) -> list[dict]:
    """Time flow's scheme on the Table 6 problem at each size (and the C reference with ``c``).

    Parameters
    ----------
    sizes : sequence of int
        Numbers of points ``N``.
    steps : int or None
        Steps per timed run; ``None`` for :func:`default_steps` of each ``N``.
    repeat : int
        Timed runs per size; the best is reported.
    c : bool
        Also build and time ``bench/step.c``; its final first vertex must agree with flow's
        to :data:`AGREEMENT`, which shows it is the same step.
    notify : callable or None
        Receives a line of text when the C comparison cannot be made (no gcc, no source);
        without it that is an error.

    Returns
    -------
    list of dict
        ``N, steps, seconds, ns_per_point_step, us_per_step`` per size, and with ``c`` also
        ``c_seconds, c_ns_per_point_step, ratio`` (flow time / C time).
    """
    warm_up()
    with tempfile.TemporaryDirectory(prefix="flow-bench-") as directory:
        program = None
        if c:
            try:
                program = compile_reference(Path(directory))
            except FlowError as error:
                if notify is None:
                    raise
                notify(f"{error}; the C comparison is skipped")
        rows = []
        for n in sizes:
            n = int(n)
            count = default_steps(n) if steps is None else int(steps)
            seconds, x = run_flow(n, count, repeat)
            row = {"N": n, "steps": count, "seconds": seconds,
                   "ns_per_point_step": seconds * 1e9 / (n * count),
                   "us_per_step": seconds * 1e6 / count}
            if program is not None:
                c_seconds, c_x0 = run_reference(program, n, count, repeat)
                check_agreement(n, count, x[0], c_x0)
                row["c_seconds"] = c_seconds
                row["c_ns_per_point_step"] = c_seconds * 1e9 / (n * count)
                row["ratio"] = seconds / c_seconds if c_seconds > 0.0 else math.inf
            rows.append(row)
    return rows


def run_curves_benchmark(curves: int, sizes=SIZES, steps: int | None = None,
                         repeat: int = 3) -> list[dict]:
    """Several curves against one: ``curves`` ellipses of ``N`` points, and one of ``curves * N``.

    Returns per size ``N``, ``curves``, ``steps``, ``ns_per_point_step`` (several curves),
    ``one_curve_ns_per_point_step`` (one curve of as many points) and ``ratio`` (several / one).
    """
    warm_up()
    rows = []
    for n in sizes:
        n = int(n)
        total = curves * n
        count = default_steps(total) if steps is None else int(steps)
        many, _ = time_loop(_ellipses(curves, n), count, repeat)
        one, _ = time_loop(_ellipses(1, total), count, repeat)
        rows.append({"N": n, "curves": curves, "steps": count,
                     "ns_per_point_step": many * 1e9 / (total * count),
                     "one_curve_ns_per_point_step": one * 1e9 / (total * count),
                     "ratio": many / one})
    return rows


def run_topology_benchmark(points: int = 2000, steps: int = 300, repeat: int = 3,
                           cfl: tuple[float, ...] = (8.0, 25.0, 100.0)) -> list[dict]:
    """The cost of looking for topological changes before every step.

    Two disks of ``points / 2`` points each, expanding at unit speed (``beta = -1``, the
    ``topology-two-disks-merge`` problem, spacing ``h = 2 pi / (points / 2)``), run for
    ``steps`` steps before they touch, with the contact search, the small-curve and the
    resampling checks on and off (resampling included when it triggers); the difference is
    the price of the checks, per step of the loop (CPU time). The contact search keeps a
    neighbour list valid while no point has moved more than an eighth of an edge, so the
    price depends on how far the fronts move per step: one row per time step
    ``tau = h / cfl``. The last row times a run through the merge (its reconnection and
    swallowtail cuts included) against the same run without topology.
    """
    from flow.solver import Cadence, TopologyControl, _change_topology, evolve
    from flow.stepper import Stepper
    from flow.tangential import curvature_adjusted

    half = points // 2
    spacing = 2 * math.pi / half
    law = laws.expression(w="0", F="-1")
    tangential = curvature_adjusted("uniform", kappa1=100.0, kappa2=0.0)
    on = TopologyControl(split=True, merge=True, spacing=spacing)

    def state() -> State:
        return State.from_curves([exact.circle(half, 1.0, (c, 0.0)) for c in (-1.25, 1.25)])

    def loop(control: TimeControl, topology: TopologyControl, count: int) -> float:
        best = math.inf
        for _ in range(max(repeat, 1)):
            stepper = Stepper(state(), law, tangential, control, topology=topology,
                              loop="inlined")
            stepper.advance(math.inf, False, 2)  # compiled, contacts listed once
            first = stepper.step
            started = time.process_time()
            while stepper.step < first + count:
                status = stepper.advance(math.inf, False, first + count - stepper.step)
                if status == codes.TOPOLOGY:  # resampling as the fronts grow: part of the cost
                    _change_topology(stepper, None, [])
                elif status != codes.MAX_STEPS:
                    raise FlowError(f"topology benchmark: the loop stopped with status {status}")
            best = min(best, time.process_time() - started)
        return best

    warm = TimeControl(step=spacing / 8, vanish_area_ratio=0.0, end=0.26)
    for topology in (on, TopologyControl()):  # compile (or load) both loops before timing
        evolve(state(), law, tangential, warm, topology=topology, check_intersections=False)
    rows = []
    for factor in cfl:
        control = TimeControl(step=spacing / factor, vanish_area_ratio=0.0)
        count = min(steps, int(0.2 / control.step))  # before the contact at t = 0.25
        off_time = loop(control, TopologyControl(), count)
        on_time = loop(control, on, count)
        rows.append({"points": 2 * half, "tau": f"h/{factor:g}", "steps": count,
                     "step_ns_per_point": 1e9 * off_time / (count * 2 * half),
                     "check_ns_per_point": 1e9 * (on_time - off_time) / (count * 2 * half),
                     "share": (on_time - off_time) / off_time})
    control = TimeControl(step=spacing / 25, end=0.35, vanish_area_ratio=0.0)
    timed = {}
    for name, topology in (("off", TopologyControl()), ("on", on)):
        events: list = []
        started = time.process_time()
        result = evolve(state(), law, tangential, control, topology=topology,
                        on_event=events.append, cadence=Cadence(), check_intersections=False)
        timed[name] = (time.process_time() - started, result.steps, len(events))
    rows.append({"points": 2 * half, "tau": "h/25, through the merge", "steps": timed["on"][1],
                 "events": timed["on"][2], "run_s": timed["on"][0],
                 "run_without_topology_s": timed["off"][0],
                 "share": timed["on"][0] / timed["off"][0] - 1.0})
    return rows


def _table(rows: list[dict]) -> str:
    with_c = any("c_ns_per_point_step" in row for row in rows)
    header = f"{'N':>6} {'steps':>8} {'us/step':>10} {'ns/point/step':>14}"
    if with_c:
        header += f" {'C ns/point/step':>16} {'flow/C':>7}"
    lines = [header]
    for row in rows:
        line = (f"{row['N']:>6} {row['steps']:>8} {row['us_per_step']:>10.2f} "
                f"{row['ns_per_point_step']:>14.1f}")
        if "c_ns_per_point_step" in row:
            line += f" {row['c_ns_per_point_step']:>16.1f} {row['ratio']:>7.2f}"
        lines.append(line)
    return "\n".join(lines)


def run_bench(sizes: Sequence[int] = SIZES, steps: int | None = None, repeat: int = 3, *,
              as_json: bool = False, curves: int | None = None, end_to_end: bool = False,
              topology: bool = False, c: bool = False) -> int:
    """``flow bench``: time the scheme on the Table 6 problem and print the table (or JSON).

    Parameters
    ----------
    sizes : sequence of int
        Numbers of points.
    steps : int, optional
        Steps per timed run (default: max(200, 2e7/N), at most 5 N^2).
    repeat : int
        Timed runs per size; the best is reported.
    as_json : bool
        Print one JSON list on stdout and nothing else.
    curves : int, optional
        Time this many curves of N points each against one curve of ``curves * N`` points.
    end_to_end : bool
        Whole ``flow run`` processes (:mod:`flow.bench_e2e`).
    topology : bool
        The cost of the topology checks per step.
    c : bool
        Also build ``bench/step.c``, check it ends on the same polygon and time it.

    Returns
    -------
    int
        0, or 1 when a benchmark could not run.
    """
    def notify(text: str) -> None:
        print(f"flow bench: {text}", file=sys.stderr)

    if end_to_end:
        from flow import bench_e2e

        figures = bench_e2e.run()
        print(json.dumps(figures, indent=1) if as_json else bench_e2e.report(figures))
        return 0
    if topology:
        rows = run_topology_benchmark(repeat=repeat)
        if as_json:
            print(json.dumps(rows))
            return 0
        print(f"{'points':>6} {'tau':>24} {'steps':>6} {'step ns/pt':>11} {'checks ns/pt':>13} "
              f"{'checks/step':>12}")
        for row in rows:
            if "run_s" in row:
                print(f"{row['points']:>6} {row['tau']:>24} {row['steps']:>6} run "
                      f"{row['run_s']:.3f} s with topology ({row['events']} events), "
                      f"{row['run_without_topology_s']:.3f} s without: "
                      f"{100 * row['share']:+.0f} %")
            else:
                print(f"{row['points']:>6} {row['tau']:>24} {row['steps']:>6} "
                      f"{row['step_ns_per_point']:>11.1f} {row['check_ns_per_point']:>13.1f} "
                      f"{100 * row['share']:>11.0f} %")
        return 0
    try:
        if curves is not None:
            rows = run_curves_benchmark(curves, tuple(sizes), steps, repeat)
        else:
            rows = run_benchmark(tuple(sizes), steps, repeat, c=c, notify=notify)
    except FlowError as error:
        print(f"flow bench: {error}", file=sys.stderr)
        return 1
    if curves is not None:
        if as_json:
            print(json.dumps(rows))
        else:
            print(f"{'curves':>6} {'N':>6} {'steps':>8} {'ns/point/step':>14} "
                  f"{'one curve of C*N':>17} {'ratio':>6}")
            for row in rows:
                print(f"{row['curves']:>6} {row['N']:>6} {row['steps']:>8} "
                      f"{row['ns_per_point_step']:>14.1f} "
                      f"{row['one_curve_ns_per_point_step']:>17.1f} {row['ratio']:>6.2f}")
        return 0
    if as_json:
        keys = ("N", "steps", "seconds", "ns_per_point_step", "c_ns_per_point_step", "ratio")
        print(json.dumps([{key: row[key] for key in keys if key in row} for row in rows]))
    else:
        print(_table(rows))
    return 0
