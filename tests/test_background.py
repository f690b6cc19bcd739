"""Snapshots written by a thread while the loop steps (``flow.io.background``, issue 12).

The thread changes when each file is written, not what or in which order: the files are the
same as a synchronous writer's, byte for byte; an error of a write reaches the caller; the
compiled loop lets the thread run meanwhile (it releases the GIL).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest

from flow.case import load_case
from flow.io.background import OrderedWorker
from flow.runner import Output
from flow.solver import evolve

ROOT = Path(__file__).resolve().parents[1]


def test_calls_run_in_order_in_one_other_thread():
    worker = OrderedWorker("test-worker", depth=1)
    seen = []
    for i in range(50):
        worker.submit(lambda i=i: seen.append((i, threading.current_thread().name)))
    worker.drain()
    assert worker.idle
    assert [i for i, _ in seen] == list(range(50))
    assert {name for _, name in seen} == {"test-worker"}
    worker.close()
    with pytest.raises(ValueError, match="test-worker: the worker is closed"):
        worker.submit(print)


def test_the_first_error_reaches_the_caller_once_and_later_calls_are_dropped():
    worker = OrderedWorker("test-worker")
    ran = []

    def fail():
        raise OSError(28, "No space left on device")

    worker.submit(ran.append, 1)
    worker.submit(fail)
    worker.submit(ran.append, 2)  # queued behind the failing call: dropped
    with pytest.raises(OSError, match="No space left on device"):
        worker.drain()
    worker.submit(ran.append, 3)  # after the error: dropped too (the files are uncertain)
    worker.close()  # the error was raised once already
    assert ran == [1]


@pytest.mark.parametrize(("nbytes", "most"), [(10, 3), (80, 1)])
def test_calls_wait_for_room_by_count_and_by_bytes(nbytes, most):
    """At most `depth` unfinished calls, and no more than fit the byte budget (but one)."""
    worker = OrderedWorker("test-worker", depth=3, budget=100)
    pending = []
    gate = threading.Event()

    def call():
        gate.wait(0.05)  # slow calls: the caller runs ahead and has to wait for room
        pending.append(worker._pending)  # this call and those waiting behind it

    for _ in range(12):
        worker.submit(call, nbytes=nbytes)
    gate.set()
    worker.close()
    assert len(pending) == 12
    assert max(pending) == most


def test_a_worker_never_used_starts_no_thread():
    before = threading.active_count()
    worker = OrderedWorker("test-worker")
    assert threading.active_count() == before
    worker.close()


def _calls(case_dir: Path, overrides: list[str]):
    """The case and what a run hands its output, in order: ("write", snapshot), ("event", e)."""
    case = load_case(case_dir, overrides)
    calls = []
    evolve(case.state, case.law, case.tangential, case.time, cadence=case.cadence,
           topology=case.topology, on_output=lambda s: calls.append(("write", s)),
           on_event=lambda e: calls.append(("event", e)))
    return case, calls


@pytest.mark.parametrize(("case_name", "overrides"), [
    ("fig4a-curvature-left", ["time.stop_area_ratio=0.5"]),
    # the number of curves changes, with events between the snapshots
    ("topology-two-disks-merge", ["time.end=0.3", "output.every=0.01"]),
])
def test_background_and_synchronous_outputs_are_the_same_bytes(tmp_path, case_name,
                                                               overrides):
    case, calls = _calls(ROOT / "cases" / case_name, overrides)
    snapshots = [c for kind, c in calls if kind == "write"]
    assert len(snapshots) > 10
    assert case_name.startswith("fig4a") or any(kind == "event" for kind, _ in calls)
    for background in (False, True):
        out = Output(tmp_path / str(background), case, resume=False, area0=None,
                     background=background)
        for kind, item in calls:
            if kind == "write":
                out.write(item, 0.0)
            else:
                out.event(item)
        out.close()
    sync, threaded = tmp_path / "False", tmp_path / "True"
    names = sorted(p.name for p in sync.iterdir())
    assert names == sorted(p.name for p in threaded.iterdir())
    assert sum(name.endswith(".vtp") for name in names) >= 2 * len(snapshots)
    for name in names:
        assert (sync / name).read_bytes() == (threaded / name).read_bytes(), name


def test_the_compiled_loop_lets_other_threads_run():
    """While one long call of the loop steps, a Python thread counts at its full rate (with
    the GIL held for the call it would count only between switch intervals: a few ms)."""
    from flow.solver import TimeControl
    from flow.stepper import Stepper

    case = load_case(ROOT / "cases" / "fig4a-curvature-left")
    stepper = Stepper(case.state, case.law, case.tangential, TimeControl(step=1e-6, end=1.0))
    stepper.advance(1e-5, True, 10)  # compiled or loaded before the timing
    counts = [0]
    done = threading.Event()

    def count():
        while not done.is_set():
            counts[0] += 1

    thread = threading.Thread(target=count)
    thread.start()
    time.sleep(0.2)  # the counter's rate alone (this thread sleeps without the GIL)
    c0 = counts[0]
    time.sleep(0.2)
    rate = (counts[0] - c0) / 0.2
    before = counts[0]
    started = time.perf_counter()
    stepper.advance(1.0, True, 300_000)
    seconds = time.perf_counter() - started
    during = counts[0] - before
    done.set()
    thread.join()
    assert seconds > 0.2, seconds  # long against a switch interval (5 ms)
    assert during > 0.25 * rate * seconds, (during, rate, seconds)
    assert np.all(np.isfinite(stepper.x))
