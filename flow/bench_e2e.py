"""``flow bench --end-to-end``: what a user pays for a whole ``flow run``, not only the loop.

Each figure is the wall time of a fresh ``flow run`` process (warm kernel cache: every case
is run once first), measured from the moment the process is started:

* ``fig4a``: ``cases/fig4a-curvature-left`` (N = 100, 353 snapshots) against the same run
  with 2 snapshots, each into an empty output directory; the time to the first step
  (``run.json``'s ``first_step_at``: the first call of the compiled loop has returned), the
  share of the compiled loop (timed in process, the same run), the cost of one snapshot,
  and the 353 snapshots once more over an earlier run's output (``--force`` first deletes
  its 706 files);
* ``large``: a circle of 1e6 points, 10 steps, the initial and final snapshots, the fastest
  of three processes; the share of the stepping in that process (its ``run.json``'s
  ``loop_time``) and in the run, timed in this process once more (no import, no start-up);
* ``ellipse``: curve shortening of the ellipse a = 2, b = 1 to t = 0.5 with the step chosen
  by accuracy (``time.tolerance``), at the N and tolerance that reach a relative area error
  (against the exact ``A = 2 pi - 2 pi t``) of 2e-4 and of 1e-6;
* ``new_law``: the first run of fig4a with a law of a new structure, in the generic loop
  while its own loop compiles in the background, against the same with the own loop
  compiled first (``FLOW_LOOP=inlined``), in a kernel cache of their own.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FIG4A = ROOT / "cases" / "fig4a-curvature-left"

#: The environment of a warm-up run: the case's own loop compiled there and then, not a start
#: in the generic loop with a compile in the background that the timed runs would share
#: the machine with (flow.codegen.load_kernel).
WARM = {"FLOW_LOOP": "inlined"}

#: (target relative area error, N, tolerance, lambda) of the ellipse problem; measured here.
ELLIPSE_RUNS = ((2e-4, 64, 1e-6, 1.0), (1e-6, 850, 1e-8, 0.1))


def _flow(*args: str, env: dict | None = None
          ) -> tuple[float, subprocess.CompletedProcess[str], float]:
    """Run ``flow`` in a fresh process: (wall seconds, the process, epoch at its start)."""
    command = [sys.executable, "-c", "from flow.cli import entry; entry()",
               *args]
    started_epoch = time.time()
    started = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, check=False,
                          env=None if env is None else {**os.environ, **env})
    seconds = time.perf_counter() - started
    if done.returncode != 0:
        raise RuntimeError(f"flow {' '.join(args)} failed: {done.stderr.strip()}")
    return seconds, done, started_epoch


def _loop_share(case: Path, overrides: list[str]) -> tuple[float, float, int]:
    """(run seconds, seconds in the compiled loop, snapshots) of one run in this process."""
    from flow.runner import run_case
    from flow.stepper import Stepper

    spent = [0.0]
    advance = Stepper.advance

    def timed(self, *args, **kwargs):
        started = time.perf_counter()
        try:
            return advance(self, *args, **kwargs)
        finally:
            spent[0] += time.perf_counter() - started

    with tempfile.TemporaryDirectory() as out:
        Stepper.advance = timed
        try:
            started = time.perf_counter()
            result = run_case(case, overrides, output=Path(out) / "o", force=True)
            total = time.perf_counter() - started
        finally:
            Stepper.advance = advance
    return total, spent[0], result.snapshots


def _case(directory: Path, text: str) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "case.yaml").write_text(text)
    return directory


def fig4a(repeat: int = 5) -> dict:
    """The fig4a rows: each timed process writes into an empty output directory; the 353
    snapshots once more over the output of an earlier run (``--force``, which first moves
    that run's 706 files aside and deletes them)."""
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        runs = itertools.count()
        for name, extra in (("353 snapshots", []), ("2 snapshots", ["--set", "output.every=1"])):
            def args(out: Path, extra=extra) -> list[str]:
                return ["run", str(FIG4A), "--output", str(out), "--quiet", *extra]

            _flow(*args(Path(tmp) / f"o{next(runs)}"), env=WARM)
            best, first = math.inf, math.inf
            for _ in range(repeat):
                out = Path(tmp) / f"o{next(runs)}"
                seconds, _, epoch = _flow(*args(out))
                record = json.loads((out / "run.json").read_text())
                best = min(best, seconds)
                first = min(first, record["first_step_at"] - epoch)
            # In process, after a first run: the second pays no import and no kernel load.
            _loop_share(FIG4A, extra[1:] if extra else [])
            total, loop, snapshots = _loop_share(FIG4A, extra[1:] if extra else [])
            rows[name] = {"process_s": best, "first_step_s": first, "run_s": total,
                          "loop_s": loop, "loop_share": loop / total, "snapshots": snapshots}
        replaced = Path(tmp) / "replaced"
        _flow("run", str(FIG4A), "--output", str(replaced), "--quiet")
        over = min(_flow("run", str(FIG4A), "--output", str(replaced), "--quiet", "--force")[0]
                   for _ in range(repeat))
    many, few = rows["353 snapshots"], rows["2 snapshots"]
    return {"runs": rows, "ratio": many["process_s"] / few["process_s"],
            "per_snapshot_ms": 1e3 * (many["run_s"] - few["run_s"]) / (
                many["snapshots"] - few["snapshots"]),
            "over_earlier_s": over}


def large(points: int = 1_000_000, steps: int = 10, repeat: int = 3) -> dict:
    """The circle's row: of ``repeat`` processes the fastest, and its own ``loop_time``
    (the machine's noise between runs is ~10 % here, more than most changes)."""
    with tempfile.TemporaryDirectory() as tmp:
        tau = 1e-9
        case = _case(Path(tmp) / "big", f"curve: {{type: circle, radius: 1, points: {points}}}\n"
                     f"time: {{step: {tau}, end: {steps * tau}}}\n")
        args = ["run", str(case), "--force", "--quiet"]
        _flow(*args, env=WARM)
        runs = []
        for _ in range(repeat):
            seconds, _, epoch = _flow(*args)
            record = json.loads((case / "output" / "run.json").read_text())
            runs.append((seconds, record["first_step_at"] - epoch, record["loop_time"]))
        seconds, first_step, loop_time = min(runs)
        total, loop, snapshots = _loop_share(case, [])
    return {"points": points, "steps": steps, "process_s": seconds, "first_step_s": first_step,
            "process_loop_s": loop_time, "process_loop_share": loop_time / seconds,
            "processes_s": [run[0] for run in runs], "run_s": total, "loop_s": loop,
            "loop_share": loop / total, "snapshots": snapshots}


def ellipse() -> list[dict]:
    from flow.io import read_series

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for target, n, tol, lam in ELLIPSE_RUNS:
            case = _case(Path(tmp) / f"e{n}", f"curve: {{type: ellipse, a: 2, b: 1, points: {n}}}\n"
                         f"time: {{step: adaptive, tolerance: {tol}, lambda: {lam}, end: 0.5}}\n"
                         "output: {every: 1}\n")
            args = ["run", str(case), "--force", "--quiet"]
            _flow(*args, env=WARM)
            seconds = min(_flow(*args)[0] for _ in range(3))
            area = float(read_series(case).field(-1, "area"))
            error = abs(area / math.pi - 1.0)
            rows.append({"target": target, "N": n, "tolerance": tol, "lambda": lam,
                         "process_s": seconds, "area_error": error,
                         "steps": int(read_series(case).field(-1, "step"))})
    return rows


#: Two laws of structures that no kernel cache holds yet: fig4a with ``w(nu)`` of these.
NEW_LAWS = ("1 + 0.25*cos(3*nu)*sin(nu)**2", "1 + 0.25*sin(3*nu)*cos(nu)**2")


def new_law(timeout: float = 300.0) -> dict:
    """The first run of a law of a new structure (fig4a with ``w(nu)`` of :data:`NEW_LAWS`)
    in a kernel cache of its own, where the generic loop has been compiled (``flow warm``
    compiles it): the time to the first step, the whole process, when the process in the
    background has compiled the law's own loop (from the start of the run), and the next
    run of the law (in its own loop). Then another new law with ``FLOW_LOOP=inlined``: its
    own loop compiled before the first step, as flow did before it had the generic loop.
    """
    from flow.codegen import COMPILED

    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(tmp) / "cache"
        runs = itertools.count()

        def run(w: str | None, loop: str) -> tuple[float, float, float]:
            out = Path(tmp) / f"o{next(runs)}"
            law = ["--set", "velocity.law=anisotropic", "--set", f"velocity.w={w}"] if w else []
            seconds, _, epoch = _flow("run", str(FIG4A), "--output", str(out), "--quiet", *law,
                                      env={"FLOW_CACHE_DIR": str(cache), "FLOW_LOOP": loop})
            first = json.loads((out / "run.json").read_text())["first_step_at"] - epoch
            return seconds, first, epoch

        run(None, "generic")  # compiles the generic loop of fig4a's parts
        before = set(cache.glob(f"kernels/*/{COMPILED}"))
        seconds, first, epoch = run(NEW_LAWS[0], "auto")
        deadline = time.monotonic() + timeout
        while not (done := set(cache.glob(f"kernels/*/{COMPILED}")) - before):
            if time.monotonic() > deadline:
                raise RuntimeError(f"no loop compiled in the background within {timeout} s")
            time.sleep(0.05)
        ready = done.pop().stat().st_mtime - epoch
        following, following_first, _ = run(NEW_LAWS[0], "auto")
        inlined, inlined_first, _ = run(NEW_LAWS[1], "inlined")
    return {"generic": {"w": NEW_LAWS[0], "process_s": seconds, "first_step_s": first,
                        "own_loop_ready_s": ready, "next_run_s": following,
                        "next_first_step_s": following_first},
            "inlined": {"w": NEW_LAWS[1], "process_s": inlined, "first_step_s": inlined_first}}


def _bytecode() -> None:
    """Compile flow's modules to bytecode first, as an installed package has them: where
    ``PYTHONDONTWRITEBYTECODE`` is set (or the tree is read-only) every process would
    otherwise compile each edited module from source again (~5-15 ms each)."""
    import compileall

    compileall.compile_dir(str(ROOT / "flow"), quiet=1)


def run() -> dict:
    _bytecode()
    return {"fig4a": fig4a(), "large": large(), "ellipse": ellipse(), "new_law": new_law()}


def report(figures: dict) -> str:
    f = figures["fig4a"]
    lines = ["fig4a (N = 100), whole process, warm cache:"]
    for name, row in f["runs"].items():
        lines.append(f"  {name:>14}: {row['process_s']:.2f} s, first step after "
                     f"{row['first_step_s']:.2f} s, loop {100 * row['loop_share']:.0f} % of the run")
    lines.append(f"  353 / 2 snapshots: {f['ratio']:.2f}x; one snapshot {f['per_snapshot_ms']:.2f} ms")
    if "over_earlier_s" in f:
        lines.append(f"  353 snapshots over an earlier run's output (--force): "
                     f"{f['over_earlier_s']:.2f} s")
    g = figures["large"]
    lines.append(f"circle of {g['points']} points, {g['steps']} steps, {g['snapshots']} snapshots: "
                 f"{g['process_s']:.2f} s, stepping {100 * g['process_loop_share']:.0f} % of "
                 f"the process, {100 * g['loop_share']:.0f} % of the run in process "
                 f"({g['run_s']:.2f} s); the fastest of "
                 f"{', '.join(f'{s:.2f}' for s in g['processes_s'])} s")
    lines.append("ellipse a = 2, b = 1, curve shortening to t = 0.5, time.tolerance:")
    for row in figures["ellipse"]:
        lines.append(f"  area error {row['area_error']:.2e} (target {row['target']:.0e}): "
                     f"N = {row['N']}, tolerance {row['tolerance']:.0e}, lambda "
                     f"{row['lambda']}, {row['steps']} steps, whole process {row['process_s']:.2f} s")
    if "new_law" in figures:
        g, i = figures["new_law"]["generic"], figures["new_law"]["inlined"]
        lines += ["fig4a with a law of a new structure (w(nu)), its first run, the generic "
                  "loop compiled before:",
                  f"  in the generic loop: first step after {g['first_step_s']:.2f} s, whole "
                  f"process {g['process_s']:.2f} s; its own loop compiled in the background "
                  f"{g['own_loop_ready_s']:.1f} s after the start",
                  f"  the next run, in its own loop: first step after "
                  f"{g['next_first_step_s']:.2f} s, whole process {g['next_run_s']:.2f} s",
                  f"  another new law with FLOW_LOOP=inlined (its own loop compiled first): "
                  f"first step after {i['first_step_s']:.2f} s, whole process "
                  f"{i['process_s']:.2f} s"]
    return "\n".join(lines)
