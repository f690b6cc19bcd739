"""Running a study on Dask: one task per run (:func:`execute_run`), the cluster, the waits.

:func:`run_study` (``flow study``) runs every pending combination on a
:class:`distributed.LocalCluster` or an existing scheduler, records each as it completes and
writes the outputs (:mod:`flow.study_results`); every wait on the network or on Dask has a
deadline and polls ``should_stop`` every :data:`POLL` seconds.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import socket
import struct
import threading
import time as _time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from flow import exact, measures
from flow.case import apply_overrides, build_case
from flow.errors import CaseError, FlowError
from flow.io.atomic import atomic_write_text
from flow.schema import case_error, display_path, exact_solution_of
from flow.study_results import read_previous, write_outputs
from flow.study_spec import Record, Run, Study, load_study
from flow.study_tables import run_label

EXIT_OK, EXIT_BAD, EXIT_FAILED, EXIT_STOPPED = 0, 2, 3, 130
#: Seconds to connect to a ``--scheduler`` and receive its handshake (each attempt).
CONNECT_TIMEOUT = 10.0
#: Seconds a local cluster may take to start its workers.
STARTUP_TIMEOUT = 120.0
#: Seconds to close the client and the local cluster; after a stop, when the workers are
#: killed first, the cluster gets STOP_CLOSE_TIMEOUT.
CLOSE_TIMEOUT = 2.0
STOP_CLOSE_TIMEOUT = 0.5
#: Seconds the connection to the scheduler may be lost before the study gives up.
LOST_TIMEOUT = 30.0
#: Largest handshake (bytes) a Dask scheduler sends on connect; anything else is not Dask.
MAX_HANDSHAKE_BYTES = 1 << 20
# How often waits poll for a stop (Ctrl-C, SIGTERM), in seconds.
POLL = 0.05

# --------------------------------------------------------------------------------------------
# One run (a Dask task)


def build_measures(options: Mapping[str, dict], case: dict) -> list:
    """The measure objects of one run, from the study's options and the run's resolved case."""
    curve = case["curve"]
    if curve["type"] == "circle":
        a = b = float(curve["radius"])
    else:
        a, b = float(curve.get("a", 1.0)), float(curve.get("b", 1.0))
    center = curve.get("center", [0.0, 0.0])
    out = []
    for name, spec in options.items():
        if name == "errors":
            scale = measures.exact_scale(spec["exact"], a, b)
            out.append(measures.ErrorMeasure(scale, a, b,
                                             measures.sample_times(spec["t_M"], spec["M"]),
                                             center))
        elif name == "discrepancy":
            scale = measures.exact_scale(spec["exact"], a, b, spec["T"])
            out.append(measures.DiscrepancyMeasure(
                scale, exact.ellipse_length(a, b), exact.ellipse_area(a, b),
                measures.sample_times(spec["T"], spec["M"])))
        elif name == "defects":
            out.append(measures.DefectMeasure(exact.ellipse_length(a, b),
                                              exact.ellipse_area(a, b)))
        elif name == "distance":
            out.append(measures.DistanceMeasure(
                exact_solution_of(case), case["time"]["end"], t0=curve.get("t0", 0.0),
                rescale=spec["rescale"], reference_points=spec["points"]))
    return out


def execute_run(document: dict, file: str, where: str, overrides: dict,
                options: dict) -> dict:
    """Run one combination; the Dask task. Returns a plain dict (status, message, measures).

    A bad parameter (:class:`CaseError`) or a numerical breakdown is a ``failed`` run, as is a
    run that ends before its last sample time; other exceptions propagate to the client.
    """
    from flow.runner import run_case

    wall0 = _time.perf_counter()
    out = {"status": "failed", "message": "", "steps": 0, "wall_time": 0.0, "measures": {}}
    try:
        case = build_case(apply_overrides(document, overrides, where=where), Path(file), where)
        taken = build_measures(options, case.resolved)
        result = run_case(file, case=case, write=False, measures=taken)
    except FlowError as err:
        out.update(message=str(err), wall_time=_time.perf_counter() - wall0)
        return out
    out.update(steps=result.steps, wall_time=_time.perf_counter() - wall0)
    if result.status != "finished":
        out["message"] = result.message
        return out
    for m in taken:
        wanted = max(len(m.sample_times), 1)
        if m.reached < wanted:
            out["message"] = (f"{type(m).__name__} saw {m.reached} of {wanted} samples: "
                              f"the run ended first ({result.message})")
            return out
    out.update(status="finished", message=result.message, measures=result.measures)
    return out



# --------------------------------------------------------------------------------------------
# The command


def _priority(study: Study, run: Run) -> int:
    """Expected cost ~ N^3 (N^2 steps of O(N)): long runs first, for a short makespan."""
    n = run.overrides.get("curve.points", study.document.get("curve", {}).get("points", 100))
    try:
        return int(n) ** 3
    except (TypeError, ValueError):
        return 0


class _Stopped(Exception):
    """A stop (SIGINT/SIGTERM) arrived while the study waited for Dask."""


def _wait(function: Callable[[], Any], timeout: float, should_stop: Callable[[], bool] | None,
          what: str, on_abandon: Callable[[Any], None] | None = None) -> Any:
    """``function()`` in a helper thread, waited for at most ``timeout`` seconds.

    The wait polls ``should_stop`` every :data:`POLL` seconds (raising :class:`_Stopped`), so
    a Ctrl-C is honoured while Dask connects or starts; past the deadline it raises
    ``TimeoutError(what)``. A result that arrives after the caller gave up is passed to
    ``on_abandon`` (to close a client or cluster nobody will use).
    """
    box: dict[str, Any] = {}
    abandoned = threading.Event()
    lock = threading.Lock()

    def target() -> None:
        try:
            value = function()
        except BaseException as err:  # noqa: BLE001 - handed to the waiting thread
            box["error"] = err
            return
        with lock:
            box["value"] = value
            late = abandoned.is_set()
        if late and on_abandon is not None:
            with contextlib.suppress(Exception):
                on_abandon(value)

    thread = threading.Thread(target=target, name=f"flow-study: {what}", daemon=True)
    thread.start()
    deadline = _time.monotonic() + timeout
    try:
        while thread.is_alive():
            thread.join(POLL)
            if not thread.is_alive():
                break
            if should_stop is not None and should_stop():
                raise _Stopped(what)
            if _time.monotonic() > deadline:
                raise TimeoutError(what)
    except BaseException:
        with lock:
            abandoned.set()
            value = box.pop("value", None)
        if value is not None and on_abandon is not None:
            with contextlib.suppress(Exception):
                on_abandon(value)
        raise
    if "error" in box:
        raise box["error"]
    return box["value"]


# --scheduler: tcp://HOST:PORT or HOST:PORT; HOST a name, an IPv4 address or [an IPv6 address].
_SCHEDULER = re.compile(r"(?:(?P<scheme>[A-Za-z][A-Za-z0-9+.-]*)://)?"
                        r"(?P<host>\[[^\]]*\]|[^:/\[\]]*):(?P<port>[^:/]*)")
_HOST_LABEL = re.compile(r"[A-Za-z0-9](?:[A-Za-z0-9-]{0,61}[A-Za-z0-9])?")
MAX_ADDRESS_CHARS = 300


def _scheduler_error(value: str, rule: str) -> CaseError:
    shown = value if len(value) <= 80 else value[:77] + "..."
    return case_error("flow study", "--scheduler", shown, rule)


def parse_scheduler(value: str) -> tuple[str, int]:
    """``(host, port)`` of a ``--scheduler`` address ``tcp://HOST:PORT`` (or ``HOST:PORT``).

    Raises
    ------
    CaseError
        Anything else (another scheme, no port, a port out of 1..65535, a malformed host),
        naming ``--scheduler`` and the rule.
    """
    import ipaddress

    rule = "must be tcp://HOST:PORT (e.g. tcp://127.0.0.1:8786), the address of a Dask scheduler"
    if not isinstance(value, str) or len(value) > MAX_ADDRESS_CHARS or not value.isprintable():
        raise _scheduler_error(str(value), rule)
    match = _SCHEDULER.fullmatch(value.strip())
    if match is None:
        raise _scheduler_error(value, rule)
    scheme, host, port = match["scheme"], match["host"], match["port"]
    if scheme is not None and scheme.lower() != "tcp":
        raise _scheduler_error(value, f"{rule}; flow connects to tcp:// schedulers only (not "
                                      f"{scheme}://)")
    if not port.isdigit() or not 1 <= int(port) <= 65535:
        raise _scheduler_error(value, f"{rule}; the port must be a number in 1..65535")
    if host.startswith("["):
        try:
            host = str(ipaddress.IPv6Address(host[1:-1]))
        except ValueError:
            raise _scheduler_error(value, f"{rule}; {host} is not an IPv6 address") from None
    elif not host or len(host) > 253 or not all(_HOST_LABEL.fullmatch(label)
                                                 for label in host.split(".")):
        raise _scheduler_error(value, f"{rule}; {host!r} is not a host name or IP address")
    return host, int(port)


def _receive(sock: socket.socket, size: int, deadline: float) -> bytes:
    data = bytearray()
    while len(data) < size:
        left = deadline - _time.monotonic()
        if left <= 0:
            raise TimeoutError
        sock.settimeout(left)
        chunk = sock.recv(min(size - len(data), 65536))
        if not chunk:
            raise ConnectionError("the connection was closed")
        data += chunk
    return bytes(data)


def probe_scheduler(host: str, port: int, timeout: float = CONNECT_TIMEOUT) -> None:
    """Check that ``host:port`` answers as a Dask scheduler, reading at most a bounded handshake.

    A Dask server sends its handshake first: an 8-byte length, then that many bytes of
    frames (an 8-byte frame count and the frame lengths first). Anything else -- nothing
    within ``timeout``, a length above :data:`MAX_HANDSHAKE_BYTES` (an HTTP proxy's
    ``HTTP/1.1`` read as a length is 3 EiB, which distributed would try to allocate) -- is
    refused before distributed reads from it. A refused connection is retried until
    ``timeout`` (a scheduler that is still starting), as distributed does.

    Raises
    ------
    CaseError
        Naming ``--scheduler``, the address and what happened.
    """
    address = f"tcp://{host}:{port}" if ":" not in host else f"tcp://[{host}]:{port}"
    deadline = _time.monotonic() + timeout
    pause = 0.05
    while True:
        try:
            head, body = _handshake(host, port, deadline)
            break
        except CaseError:
            raise
        except socket.gaierror as err:
            raise _scheduler_error(address, f"cannot resolve the host {host!r}: "
                                            f"{err.strerror}") from None
        except TimeoutError:
            raise _scheduler_error(address, f"no Dask scheduler answered within {timeout:g} s") \
                from None
        except (ConnectionRefusedError, ConnectionResetError) as err:
            if _time.monotonic() + pause >= deadline:
                raise _scheduler_error(address, f"cannot connect: {err.strerror} (for "
                                                f"{timeout:g} s; is a Dask scheduler running "
                                                f"there?)") from None
            _time.sleep(pause)
            pause = min(2 * pause, 1.0)
        except OSError as err:
            reason = err.strerror or str(err) or type(err).__name__
            raise _scheduler_error(address, f"cannot connect: {reason} (is a Dask scheduler "
                                            f"running there?)") from None
    if head is None:
        raise _scheduler_error(address, f"answered, but not as a Dask scheduler (it sent "
                                        f"{body!r})")
    (frames,) = struct.unpack("Q", body[:8])
    if not 1 <= frames <= 64 or 8 + 8 * frames > len(body):
        raise _scheduler_error(address, f"answered, but not as a Dask scheduler (it sent "
                                        f"{(head + body)[:16]!r})")


def _handshake(host: str, port: int, deadline: float) -> tuple[bytes | None, bytes]:
    """The first message of the server: ``(length bytes, body)``, or ``(None, first bytes)``
    when the length is not that of a Dask handshake."""
    left = deadline - _time.monotonic()
    if left <= 0:
        raise TimeoutError
    with socket.create_connection((host, port), timeout=left) as sock:
        head = _receive(sock, 8, deadline)
        (size,) = struct.unpack("Q", head)
        if not 16 <= size <= MAX_HANDSHAKE_BYTES:
            return None, head
        return head, _receive(sock, size, deadline)


def _client(scheduler: str | None, workers: int | None, pending: int,
            should_stop: Callable[[], bool] | None):
    """A Dask client on ``scheduler`` or on a new LocalCluster: ``(client, cluster)``.

    Every wait has a deadline (:data:`CONNECT_TIMEOUT`, :data:`STARTUP_TIMEOUT`) and honours
    ``should_stop`` (raising :class:`_Stopped`).
    """
    from distributed import Client, LocalCluster

    if scheduler is not None:
        host, port = parse_scheduler(scheduler)
        address = f"tcp://[{host}]:{port}" if ":" in host else f"tcp://{host}:{port}"
        _wait(lambda: probe_scheduler(host, port), CONNECT_TIMEOUT + 1, should_stop,
              "connecting to the scheduler")
        try:
            client = _wait(lambda: Client(address, timeout=f"{CONNECT_TIMEOUT}s"),
                           2 * CONNECT_TIMEOUT, should_stop, "connecting to the scheduler",
                           on_abandon=lambda c: c.close(timeout=CLOSE_TIMEOUT))
        except (OSError, TimeoutError) as err:
            reason = str(err) or "no answer"
            raise _scheduler_error(address, f"cannot connect to the Dask scheduler: {reason} "
                                            f"(within {2 * CONNECT_TIMEOUT:g} s)") from None
        return client, None
    workers = max(1, min(workers or os.cpu_count() or 1, pending))
    local = _LocalCluster()
    try:
        # No workers yet: the scheduler starts in a fraction of a second; the workers are
        # added by scale() in the background, so every wait for them is in the polling loop.
        # The scheduler's HTTP server starts even without a dashboard, on port 8787 unless
        # told otherwise (a warning when another cluster holds it): a free port on localhost.
        local.cluster = _wait(lambda: LocalCluster(
            n_workers=0, threads_per_worker=1, processes=True,
            dashboard_address="127.0.0.1:0", host="127.0.0.1"),
            CONNECT_TIMEOUT, should_stop, "starting the local cluster",
            on_abandon=local.adopt_and_close)
        client = _wait(lambda: Client(local.cluster, timeout=f"{CONNECT_TIMEOUT}s"),
                       CONNECT_TIMEOUT, should_stop, "connecting to the local cluster",
                       on_abandon=lambda c: c.close(timeout=CLOSE_TIMEOUT))
        local.cluster.scale(workers)
    except TimeoutError:
        local.close(kill=True)
        raise FlowError(f"flow study: the local Dask cluster did not start within "
                        f"{CONNECT_TIMEOUT:g} s") from None
    except BaseException:
        local.close(kill=True)
        raise
    return client, local


class _LocalCluster:
    """A LocalCluster and the worker processes it started (killed on a stop)."""

    def __init__(self) -> None:
        import multiprocessing

        self.cluster = None
        # The worker processes are children of this process; those that exist now are not.
        self.before = set(multiprocessing.active_children())

    def workers(self) -> int:
        """Workers connected to the scheduler (in this process: no network)."""
        scheduler = getattr(self.cluster, "scheduler", None)
        return len(getattr(scheduler, "workers", ()))

    def adopt_and_close(self, cluster) -> None:
        self.cluster = cluster
        self.close(kill=True)

    def close(self, *, kill: bool) -> None:
        """Close within :data:`CLOSE_TIMEOUT`; with ``kill``, kill the workers first.

        A worker inside a compiled loop cannot be interrupted, and a polite close waits for
        the nannies' timeouts (10 s and more), where a stop must take about a second. The
        processes killed are the children started since this cluster was created (the
        workers, also those still starting, before the cluster knows their pids).
        """
        import logging
        import multiprocessing

        if kill:
            # The nannies log the killed workers as tracebacks: not news after a stop.
            for name in ("distributed", "tornado", "tornado.application"):
                logging.getLogger(name).setLevel(logging.CRITICAL)
            for child in multiprocessing.active_children():
                if child not in self.before and child.pid:
                    with contextlib.suppress(OSError):
                        os.kill(child.pid, signal.SIGKILL)
        cluster = self.cluster
        if cluster is None:
            return
        timeout = STOP_CLOSE_TIMEOUT if kill else CLOSE_TIMEOUT
        with contextlib.suppress(Exception):
            _wait(lambda: cluster.close(timeout=timeout), timeout + 0.25, None,
                  "closing the local cluster")
        if kill:
            # Nothing of it is left to close at exit (distributed would wait up to 10 s).
            cluster.shutdown_on_close = False


def _close(client, local: _LocalCluster | None, *, kill: bool = False) -> None:
    """Close the client and the local cluster, each within :data:`CLOSE_TIMEOUT`."""
    if client is not None:
        with contextlib.suppress(Exception):
            _wait(lambda: client.close(timeout=CLOSE_TIMEOUT), CLOSE_TIMEOUT + 0.5, None,
                  "closing the client")
    if local is not None:
        local.close(kill=kill)


def _lost(client, how_long: str) -> FlowError:
    return FlowError(f"flow study: lost the connection to the Dask scheduler{how_long} (client "
                     f"{client.status}); completed runs are kept, rerun to resume")


def _worker_count(client, local: _LocalCluster | None,
                  should_stop: Callable[[], bool] | None = None) -> int:
    """Workers the cluster has now (asks an external scheduler, with a deadline)."""
    if local is not None:
        return local.workers()
    info = _wait(lambda: client.scheduler_info(n_workers=0), CONNECT_TIMEOUT, should_stop,
                 "asking the scheduler for its workers")
    return int(info.get("n_workers", len(info.get("workers", ()))))


def run_study(path: str | Path, *, workers: int | None = None, scheduler: str | None = None,
              force: bool = False, quiet: bool = False,
              should_stop: Callable[[], bool] | None = None) -> int:
    """Run the pending runs of a study directory (``flow study``) and write its outputs.

    Parameters
    ----------
    path : str or Path
        The study directory (holding ``study.yaml``) or the study file.
    workers : int, optional
        Worker processes of the local cluster (default: one per core, at most one per run).
    scheduler : str, optional
        ``tcp://HOST:PORT`` of an existing Dask scheduler, instead of a local cluster.
    force : bool
        Rerun every run, discarding earlier results.
    quiet : bool
        No progress lines.
    should_stop : callable, optional
        Polled at every wait; True cancels the pending runs (the completed ones are kept).

    Returns
    -------
    int
        0 all runs finished, 3 some failed, 130 (:data:`EXIT_STOPPED`) stopped by
        ``should_stop`` (the CLI exits 143 instead when the stop was a SIGTERM).

    Raises
    ------
    CaseError
        A bad study file or bad arguments, before any run starts (the CLI exits 2).
    """
    if workers is not None and workers < 1:
        raise case_error("flow study", "--workers", workers, "must be >= 1")
    if workers is not None and scheduler is not None:
        raise case_error("flow study", "--workers", workers,
                        "applies to the local cluster only; the --scheduler's cluster has its "
                        "own workers")
    if scheduler is not None:
        parse_scheduler(scheduler)  # a malformed address is refused before any work
    wall0 = _time.perf_counter()
    study = load_study(path)
    say = (lambda text: None) if quiet else (lambda text: print(text, flush=True))
    previous = {} if force else read_previous(study)
    records = [previous.get(run.key) or Record(run) for run in study.runs]
    out = study.output_dir
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "study.json", json.dumps(
        {"fingerprint": study.fingerprint, "study": study.resolved}, indent=1, default=str)
        + "\n")
    write_outputs(study, records)
    pending = [r for r in records if r.status != "finished"]
    skipped = len(records) - len(pending)
    total = len(records)
    if skipped:
        say(f"{study.name}: {skipped} of {total} runs already done, skipped "
            f"(use --force to rerun them)")
    stopped = False
    if pending:
        stopped = _execute(study, scheduler, workers, records, pending, skipped, say,
                           should_stop)
    finished = sum(r.status == "finished" for r in records)
    failed = sum(r.status == "failed" for r in records)
    state = "stopped" if stopped else "done"
    say(f"{study.name}: {state}: {total} runs, {finished} finished, {failed} failed, "
        f"{skipped} skipped, {total - finished - failed} pending; wall time "
        f"{_time.perf_counter() - wall0:.1f} s; wrote {display_path(out)}/results.csv, runs.csv, "
        f"table.md")
    if stopped:
        return EXIT_STOPPED
    return EXIT_FAILED if failed else EXIT_OK


def _execute(study: Study, scheduler: str | None, workers: int | None, records: list[Record],
             pending: list[Record], done: int, say: Callable[[str], None],
             should_stop: Callable[[], bool] | None) -> bool:
    """Submit the pending runs, record them as they complete; True if stopped.

    Every wait on Dask has a deadline: connecting and starting (:func:`_client`), fetching a
    result (:data:`CONNECT_TIMEOUT`), a lost connection (:data:`LOST_TIMEOUT`), closing
    (:data:`CLOSE_TIMEOUT`); a stop is seen within :data:`POLL` seconds at every wait.
    """
    from distributed import as_completed

    def stop(message: str) -> bool:
        write_outputs(study, records)
        say(f"{study.name}: stopped{message}; completed runs are kept, rerun to resume")
        return True

    try:
        client, cluster = _client(scheduler, workers, len(pending), should_stop)
    except _Stopped:
        return stop(" before the cluster was ready")
    stopped = False
    try:
        where = display_path(study.case_file)
        futures = {}
        for record in pending:
            future = client.submit(execute_run, study.document, str(study.case_file), where,
                                   record.run.overrides, study.measures, pure=False,
                                   priority=_priority(study, record.run))
            futures[future] = record
        total = len(records)
        completed = as_completed(list(futures))
        last_seen = started = _time.monotonic()
        has_workers, asked = False, 0.0
        while not completed.is_empty():
            if should_stop is not None and should_stop():
                stopped = True
                with contextlib.suppress(Exception):
                    _wait(lambda: client.cancel([f for f in futures if not f.done()]),
                          CLOSE_TIMEOUT, None, "cancelling")
                return stop("")
            if client.status == "running":
                last_seen = _time.monotonic()
            elif _time.monotonic() - last_seen > LOST_TIMEOUT:
                write_outputs(study, records)
                raise _lost(client, f" for {LOST_TIMEOUT:g} s")
            if not has_workers and _time.monotonic() - asked > 1.0:
                try:
                    has_workers = _worker_count(client, cluster, should_stop) > 0
                except _Stopped:
                    continue  # the stop is taken at the top of the loop
                except (TimeoutError, OSError):
                    has_workers = False
                asked = _time.monotonic()
                if not has_workers and asked - started > STARTUP_TIMEOUT:
                    write_outputs(study, records)
                    raise FlowError(f"flow study: no Dask worker joined within "
                                    f"{STARTUP_TIMEOUT:g} s; completed runs are kept")
            if not completed.has_ready():
                _time.sleep(POLL)
                continue
            for future in completed.next_batch(block=False):
                record = futures[future]
                if future.status == "cancelled":
                    # Not by this study (it returns on a stop): the client lost the
                    # scheduler and gave up, or the cluster cancelled the run.
                    if client.status != "running":
                        write_outputs(study, records)
                        raise _lost(client, "")
                    record.status, record.message = "failed", "cancelled by the Dask cluster"
                try:
                    if future.status == "cancelled":
                        pass
                    elif future.status == "finished":
                        data = future.result(timeout=CONNECT_TIMEOUT)
                        record.status = data["status"]
                        record.message = data["message"]
                        record.steps = int(data["steps"])
                        record.wall_time = float(data["wall_time"])
                        record.measures = dict(data["measures"])
                    else:
                        error = future.exception(timeout=CONNECT_TIMEOUT)
                        record.status = "failed"
                        record.message = f"{type(error).__name__}: {error}"
                except TimeoutError:
                    record.status = "failed"
                    record.message = (f"its result could not be fetched from the cluster "
                                      f"within {CONNECT_TIMEOUT:g} s")
                done += 1
                write_outputs(study, records)
                text = f"[{done}/{total}] {run_label(study, record.run)}: {record.status} in " \
                       f"{record.wall_time:.1f} s"
                if record.status != "finished":
                    text += f": {record.message}"
                say(text)
        return False
    finally:
        _close(client, cluster, kill=stopped)
