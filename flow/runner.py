"""Run a case directory: case -> evolve -> a ParaView-ready series on disk.

The output contract (see README.md):

* ``curve.pvd`` -- a ParaView collection, one ``DataSet`` per snapshot with
  ``timestep`` = simulation time, pointing to ``curve_NNNNNN.vtp`` (relative);
* each ``curve_NNNNNN.vtp`` -- the points of all curves (z = 0 in the plane, the surface
  height for the ``surface`` law) with one polyline cell per curve (a closed curve repeats
  its first point id), point data ``curvature``, ``tangential_velocity``,
  ``local_length``, ... ; cell data ``curve_id``, ``curve_closed``, ``curve_length``,
  ``curve_area``, ``curve_points``, ``curve_area0``, ``curve_length0``; field data
  ``TimeValue``, ``time``, ``step``, ``dt``, ``length``, ``area`` (totals), ``curves``, ...;
* ``edges.pvd`` / ``edges_NNNNNN.vtp`` -- the same points with one line cell per edge and
  the edge quantities (``edge_length``, ``edge_curvature``, ...) as cell data;
* ``history.csv`` -- one row per snapshot; ``curves.csv`` -- one row per curve per
  snapshot; ``events.csv`` -- curves that appear, vanish, split or merge;
* ``run.json`` -- status, message, steps, wall time, version, resolved case;
* ``case.yaml`` -- the resolved case (every default filled in); ``surface.vtp`` -- the
  surface patch, for the ``surface`` law.

Every file is written atomically (or appended a complete line at a time), so the series is
valid whenever the process dies; see :mod:`flow.io` for when data is synced to disk.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import os
import re
import secrets
import shutil
import sys
import threading
import time as _time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from flow.case import EDGE_FIELDS, Case, load_case
from flow.errors import CaseError, FlowError
from flow.io import (
    HistoryWriter,
    SeriesWriter,
    curve_lines,
    edge_lines,
    read_run_record,
    read_series,
    write_run_record,
    write_vtp,
)
from flow.io.atomic import atomic_path, atomic_write_text
from flow.io.background import OrderedWorker
from flow.solver import Event, EvolveResult, Snapshot, evolve

HISTORY_COLUMNS = ("time", "step", "dt", "curves", "points", "length", "area", "area_ratio",
                   "min_edge", "max_edge", "min_curvature", "max_curvature", "omega",
                   "wall_time")
CURVES_COLUMNS = ("time", "step", "curve_id", "points", "closed", "length", "area", "area0")
EVENTS_COLUMNS = ("time", "step", "event", "parents", "children", "x1", "x2")

# Keys that may differ between an interrupted run and its --resume.
RESUMABLE_CHANGES = {("time", "end"), ("time", "max_steps")}

EXIT_CODES = {"finished": 0, "failed": 3, "stopped": 130}


@dataclass
class RunResult:
    """What :func:`run_case` did.

    Attributes
    ----------
    status : {"finished", "stopped", "failed"}
    message : str
    steps : int
    wall_time : float
    output_dir : Path or None
    snapshots : int
        Snapshots written by this call.
    measures : dict
        ``name -> value`` from the measures passed to :func:`run_case`.
    result : EvolveResult
    """

    status: str
    reason: str
    message: str
    steps: int
    wall_time: float
    output_dir: Path | None
    snapshots: int = 0
    measures: dict = field(default_factory=dict)
    result: EvolveResult | None = None
    reoriented: bool = False


def flow_version() -> str:
    from flow import __version__

    return __version__


#: What run.json says to mark a directory as a flow output (``--force`` deletes only these).
MARKER = "flow output"
#: The files flow writes in an output directory (and only these are deleted by --force).
OUTPUT_FILES = re.compile(r"(curve|edges)(_\d{6,}\.vtp|\.pvd)|history\.csv|curves\.csv"
                          r"|events\.csv|run\.json|case\.yaml|surface\.vtp"
                          r"|\.(curve|edges|history|curves|events|run|case|surface)[._].*\.tmp"
                          r"|\.flow\.lock")
LOCK_FILE = ".flow.lock"


def _is_flow_output(directory: Path) -> bool:
    """True if ``directory`` carries flow's marker: a run.json that flow wrote."""
    try:
        record = read_run_record(directory / "run.json")
    except (FlowError, OSError, ValueError):
        return False
    return record.get("marker") == MARKER and isinstance(record.get("case"), dict)


#: Where ``--force`` moves the files of the run it replaces (a hidden directory of the output).
REPLACED = re.compile(r"\.flow-replaced-[0-9a-f]{8}")
_DISCARDS: list[threading.Thread] = []


def _is_replaced(path: Path) -> bool:
    """A directory of a replaced run's files (left if a kill came before they were deleted)."""
    return (REPLACED.fullmatch(path.name) is not None and path.is_dir()
            and not path.is_symlink() and not _foreign_files(path))


def _foreign_files(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir()
                  if not (OUTPUT_FILES.fullmatch(p.name) or _is_replaced(p)))


def _discard(directory: Path, paths: Sequence[Path]) -> None:
    """Delete a replaced run's files (flow's own): moved aside at once, deleted by a thread.

    Deleting costs up to half a millisecond a file on some file systems (0.3 s for the 700
    files of fig4a here); the new run need not wait for it. :func:`_wait_for_discards` joins
    the thread before the run lets go of its output; a kill before that leaves the hidden
    directory, which the next ``--force`` deletes.
    """
    trash = directory / f".flow-replaced-{secrets.token_hex(4)}"
    try:
        trash.mkdir()
        for path in paths:
            path.rename(trash / path.name)
    except OSError:
        for path in [*paths, trash]:  # moving failed: delete them here, as before
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path)
            else:
                path.unlink(missing_ok=True)
        return
    thread = threading.Thread(target=shutil.rmtree, args=(trash,), kwargs={"ignore_errors": True},
                              name="flow-discard", daemon=True)
    thread.start()
    _DISCARDS.append(thread)


def _wait_for_discards() -> None:
    while _DISCARDS:
        _DISCARDS.pop().join()


class OutputLock:
    """An exclusive lock on an output directory (``fcntl.flock`` on ``.flow.lock``), held for
    the whole run: a second flow run on the same output fails at once, before it touches any
    file. The lock dies with the process (even with kill -9)."""

    def __init__(self, directory: Path, where: str) -> None:
        import fcntl

        self.created = not directory.exists()
        self.directory = directory
        directory.mkdir(parents=True, exist_ok=True)
        self.path = directory / LOCK_FILE
        self.handle = open(self.path, "a+")  # noqa: SIM115 - held for the run
        try:
            fcntl.flock(self.handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self.handle.seek(0)
            holder = self.handle.read().strip() or "another process"
            self.handle.close()
            raise CaseError(where, "output", str(directory),
                            f"is in use by another flow run ({holder}): wait for it to end, or "
                            "choose another --output") from None

    def claim(self) -> None:
        """Write this process's id into the lock file (once the run starts: a refused run
        leaves the output exactly as it was)."""
        self.handle.seek(0)
        self.handle.truncate()
        self.handle.write(f"pid {os.getpid()}\n")
        self.handle.flush()

    def release(self, refused: bool = False) -> None:
        """Let go of the lock; ``refused``: the run did not start, so a directory this lock
        created is removed again (the lock file of an existing output stays: removing it
        while another process waits on it would let two runs own the output)."""
        if not self.handle.closed:
            if refused and self.created:
                self.path.unlink(missing_ok=True)
                if not any(self.directory.iterdir()):
                    self.directory.rmdir()
            self.handle.close()


def _check_output_place(directory: Path, case_dir: Path, where: str) -> None:
    """The output directory must not be (or contain) the case directory: --force deletes it."""
    out, base = directory.resolve(), case_dir.resolve()
    if out == base or out in base.parents:
        raise CaseError(where, "output", str(directory),
                        "is the case directory or contains it: choose a separate directory")
    if out.exists() and not out.is_dir():
        raise CaseError(where, "output", str(directory), "exists and is not a directory")


def prepare_output(directory: Path, *, force: bool, resume: bool, where: str) -> bool:
    """Make sure a run never silently mixes with an earlier run's files.

    Returns True when the run continues an earlier one (``resume`` and a snapshot to start
    from); a ``resume`` of a run that died before its first snapshot starts afresh.
    """
    if resume:
        if (directory / "curve.pvd").exists():
            return True
        if not (directory / "run.json").exists():
            raise CaseError(where, "output", str(directory),
                            "has no earlier run to resume (no curve.pvd): run without --resume")
        force = True  # an earlier run that died before its first snapshot: start again
    present = [p for p in directory.iterdir() if p.name != LOCK_FILE] if directory.exists() else []
    if present:
        if not force:
            raise CaseError(where, "output", str(directory),
                            "already holds a run: use --force to replace it or --resume to "
                            "continue it")
        if not _is_flow_output(directory):
            raise CaseError(where, "output", str(directory),
                            "is not empty and holds no flow run record (run.json written by "
                            "flow): refusing to delete anything in it, even with --force")
        foreign = _foreign_files(directory)
        if foreign:
            shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
            raise CaseError(where, "output", str(directory),
                            f"holds files flow did not write ({shown}): refusing to replace "
                            "it even with --force; move them or choose another --output")
        _discard(directory, present)  # only flow's own files: the lock file stays (we hold it)
    directory.mkdir(parents=True, exist_ok=True)
    return False


#: Snapshots of at least this many points write their curve and edge files at once, in
#: two threads (the writing and compressing release the GIL); below, the thread costs more
#: than it saves.
_PARALLEL_FILES = 100_000


class Output:
    """The files of a run's output directory, written snapshot by snapshot (see the module
    docstring): the curve and edge series, the history, curves and events tables.

    Parameters
    ----------
    directory : Path
    case : Case
    resume : bool
        Continue the files of an interrupted run (after :meth:`truncate_after`).
    area0 : float
        The total area of the initial state (the history's ``area_ratio``).
    background : bool, default True
        Write snapshots and events in a thread of their own, in order, while the loop steps
        (:mod:`flow.io.background`); False writes them in the caller's thread. An error of a
        write is raised by the next :meth:`write`, :meth:`event`, :meth:`drain` or
        :meth:`close`; :attr:`written` and :attr:`last_step` count what was written.
    """

    def __init__(self, directory: Path, case: Case, *, resume: bool, area0: float | None,
                 background: bool = True) -> None:
        self.case = case
        self.area0 = area0
        compression = case.resolved["output"]["compression"]
        self.history = HistoryWriter(directory / "history.csv", HISTORY_COLUMNS, resume=resume)
        self.curve_table = HistoryWriter(directory / "curves.csv", CURVES_COLUMNS, resume=resume)
        self.events = HistoryWriter(directory / "events.csv", EVENTS_COLUMNS, resume=resume)
        tables = (self.history, self.curve_table, self.events)

        def flush_tables() -> None:
            for table in tables:
                table.flush()

        self.series = SeriesWriter(directory, "curve", resume=resume, compression=compression,
                                   before_index=flush_tables)
        self.edges = (SeriesWriter(directory, "edges", resume=resume, compression=compression)
                      if case.resolved["output"]["edges"] else None)
        self.surface = getattr(case.law, "surface", None)
        self._layout = None
        self.written = 0
        self.last_step = 0
        self._worker = OrderedWorker("flow-output") if background else None

    def truncate_after(self, time: float, state_time: float | None = None) -> None:
        """Drop everything later than ``time`` (resuming from the snapshot at ``time``).

        A resume from a state whose snapshot is dropped (``state_time`` > ``time``) keeps the
        events up to that state: the run continues after them and does not meet them again.
        """
        self.drain()
        self.series.truncate_after(time)
        if self.edges is not None:
            self.edges.truncate_after(time)
        for table in (self.history, self.curve_table):
            table.truncate_after(time)
        self.events.truncate_after(time if state_time is None else max(time, state_time))

    def points(self, snapshot: Snapshot) -> np.ndarray:
        """The VTP points: z = 0 in the plane, the surface height for a surface law."""
        if self.surface is not None:
            from flow.surfaces import lift

            return lift(snapshot.x, self.surface)
        xyz = np.zeros((snapshot.x.shape[0], 3))
        xyz[:, :2] = snapshot.x
        return xyz

    def _cells(self, snapshot: Snapshot):
        """The curve polylines and the edge cells of the snapshot's curves (kept while the
        curves keep their sizes: between topology changes and refinements)."""
        key = (snapshot.offsets.tobytes(), snapshot.closed.tobytes())
        if self._layout is None or self._layout[0] != key:
            edges = edge_lines(snapshot.offsets, snapshot.closed) if self.edges is not None else None
            self._layout = (key, curve_lines(snapshot.offsets, snapshot.closed), edges)
        return self._layout[1], self._layout[2]

    def write(self, snapshot: Snapshot, wall: float) -> None:
        """One snapshot: its history row and curve rows first, then the VTP files.

        The rows come first: after a kill between the two, resume drops rows that have no
        snapshot, whereas a snapshot without its rows could not be repaired. ``snapshot``
        must not change afterwards (the solver's snapshots own their arrays).
        """
        if self._worker is None:
            self._write(snapshot, wall)
        else:
            nbytes = snapshot.x.nbytes + sum(a.nbytes for a in snapshot.fields.values())
            self._worker.submit(self._write, snapshot, wall, nbytes=nbytes)

    def event(self, event: Event) -> None:
        """One row of ``events.csv`` (after the snapshots written before it)."""
        if self._worker is None:
            self._event(event)
        else:
            self._worker.submit(self._event, event)

    def poll(self) -> None:
        """Rewrite the series index if it is due (when no write is pending)."""
        if self._worker is None:
            self.series.poll()
        elif self._worker.idle:
            self._worker.submit(self.series.poll)

    def drain(self) -> None:
        """Wait for the pending writes; raise the first error of one."""
        if self._worker is not None:
            self._worker.drain()

    def _write(self, snapshot: Snapshot, wall: float) -> None:
        if self.area0 is None:
            self.area0 = snapshot.area
        curves = snapshot.curve_data
        ids = snapshot.ids
        closed = snapshot.closed.astype(np.int64)
        self.history.append(self._history_row(snapshot, wall))
        for c in range(ids.size):
            self.curve_table.append({
                "time": snapshot.t, "step": snapshot.step, "curve_id": int(ids[c]),
                "points": int(curves["points"][c]), "closed": int(closed[c]),
                "length": float(curves["length"][c]), "area": float(curves["area"][c]),
                "area0": float(curves["area0"][c])})
        xyz = self.points(snapshot)
        point_data = {name: snapshot.fields[name] for name in self.case.fields}
        if self.surface is not None:
            from flow.surfaces import geodesic_curvature, surface_normal

            projection = np.zeros_like(xyz)
            projection[:, :2] = snapshot.x
            point_data.update(
                projection=projection,
                geodesic_curvature=geodesic_curvature(snapshot.x, self.surface,
                                                      snapshot.offsets, snapshot.closed),
                surface_normal=surface_normal(snapshot.x, self.surface))
        cell_data = {"curve_id": ids, "curve_closed": closed,
                     "curve_length": curves["length"], "curve_area": curves["area"],
                     "curve_points": curves["points"].astype(np.int64),
                     "curve_area0": curves["area0"], "curve_length0": curves["length0"]}
        if self.case.law.constraint != "none":
            cell_data["curve_multiplier"] = curves["multiplier"]
        field_data = {"dt": snapshot.dt, "output_index": snapshot.index,
                      "length": snapshot.length, "area": snapshot.area, "area0": self.area0,
                      "omega": snapshot.omega, "curves": int(ids.size),
                      "next_curve_id": int(snapshot.next_id)}
        lines, cells = self._cells(snapshot)
        # Large snapshots: the edge file in a thread of its own meanwhile; leaving the block
        # waits for it (an error of the curve file is raised first, then one of the edges').
        aside = None
        if self.edges is not None and xyz.shape[0] >= _PARALLEL_FILES:
            from concurrent.futures import ThreadPoolExecutor

            aside = ThreadPoolExecutor(1, thread_name_prefix="flow-output-edges")
        with aside or contextlib.nullcontext():
            edges = aside.submit(self._write_edges, snapshot, xyz, ids, cells) if aside else None
            self.series.write(snapshot.t, snapshot.step, xyz, lines=lines,
                              point_data=point_data, cell_data=cell_data,
                              field_data=field_data)
            if edges is not None:
                edges.result()
            elif self.edges is not None:
                self._write_edges(snapshot, xyz, ids, cells)
        self.written += 1
        self.last_step = snapshot.step

    def _write_edges(self, snapshot: Snapshot, xyz: np.ndarray, ids: np.ndarray,
                     cells) -> None:
        """The snapshot's ``edges_*.vtp``: one line cell per edge, the edge arrays."""
        # Closed curves have an edge at every point (cells.edge is 0..M-1): the arrays as
        # they are, without a copy (1e6 points: 4 arrays of 8 MB).
        every = cells.edge.size == snapshot.x.shape[0]
        edge_data = {name: (snapshot.fields[name] if every
                            else snapshot.fields[name][cells.edge]) for name in EDGE_FIELDS}
        edge_data["curve_id"] = ids[cells.curve]
        self.edges.write(snapshot.t, snapshot.step, xyz, lines=cells.lines,
                         cell_data=edge_data, field_data={"output_index": snapshot.index})

    def _history_row(self, snapshot: Snapshot, wall: float) -> dict[str, Any]:
        r = snapshot.fields["edge_length"]
        k = snapshot.fields["curvature"]
        # An open curve has no edge at its first point (NaN there) and may close no area.
        return {"time": snapshot.t, "step": snapshot.step, "dt": snapshot.dt,
                "curves": int(snapshot.ids.size), "points": int(snapshot.x.shape[0]),
                "length": snapshot.length, "area": snapshot.area,
                "area_ratio": snapshot.area / self.area0 if self.area0 else math.nan,
                "min_edge": float(np.nanmin(r)), "max_edge": float(np.nanmax(r)),
                "min_curvature": float(k.min()), "max_curvature": float(k.max()),
                "omega": snapshot.omega, "wall_time": wall}

    def _event(self, event: Event) -> None:
        x1, x2 = event.point if event.point is not None else ("", "")
        self.events.append({"time": event.t, "step": event.step, "event": event.kind,
                            "parents": ";".join(str(i) for i in event.parents),
                            "children": ";".join(str(i) for i in event.children),
                            "x1": x1, "x2": x2})

    def write_surface(self, directory: Path, x: np.ndarray) -> None:
        """``surface.vtp``: a triangulated patch of the surface over the curves' range."""
        from flow.surfaces import patch_box, surface_patch, surface_normal

        self.drain()
        points, triangles = surface_patch(self.surface, patch_box(x, 0.25), max_slope=20.0)
        offsets = np.arange(0, 3 * triangles.shape[0] + 1, 3, dtype=np.int64)
        normal = surface_normal(np.ascontiguousarray(points[:, :2]), self.surface)
        with atomic_path(directory / "surface.vtp") as tmp:
            write_vtp(tmp, points, polys=(triangles.reshape(-1), offsets),
                      point_data={"height": points[:, 2].copy(), "surface_normal": normal},
                      compression=self.series.compression)

    def close(self) -> None:
        """Write what is pending, then flush and close every file (the index lists every
        snapshot written); raise the first error of a pending write."""
        try:
            if self._worker is not None:
                self._worker.close()
        finally:
            self.series.close()
            if self.edges is not None:
                self.edges.close()
            for table in (self.history, self.curve_table, self.events):
                table.close()


def _differences(a: Any, b: Any, prefix: tuple = ()) -> list[tuple]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in sorted(set(a) | set(b)):
            out += _differences(a.get(key), b.get(key), prefix + (key,))
        return out
    return [] if a == b else [prefix]


class Progress:
    """Progress of a run on stderr: a bar redrawn in place on a terminal, else a line now and then.

    The fraction done is that of the rule that will end the run: ``time.end``, or, when the
    end is absent (or farther), the area rule ``A / A0 < delta`` of the curve that lasts
    longest (the area of a curve shrinking by curvature falls about linearly in time).
    Without either (a stationarity rule) only the time and the step are shown.

    Parameters
    ----------
    end : float
        ``time.end`` (inf if absent).
    area_ratio : float
        The area threshold ``delta`` of the stop rule (0 if none).
    enabled : bool
        False: nothing is written (``--quiet``).
    interactive : bool
        A terminal: redraw one line every 0.2 s; otherwise one line every ``interval`` seconds.
    """

    def __init__(self, end: float, area_ratio: float, enabled: bool, interactive: bool,
                 interval: float = 5.0) -> None:
        self.end = end
        self.area_ratio = area_ratio
        self.enabled = enabled
        self.interactive = interactive
        self.interval = 0.2 if interactive else interval
        self.start = _time.perf_counter()
        self.last = self.start if not interactive else 0.0
        self.drawn = False
        # (wall time, fraction) when progress was first seen: the ETA is the rate since then
        # (not since the start, which includes loading and any compile).
        self.origin: tuple[float, float] | None = None

    def fraction(self, t: float, ratio: float) -> float | None:
        """The fraction of the run done, or None when no rule predicts the end."""
        by_time = t / self.end if math.isfinite(self.end) and self.end > 0 else None
        by_area = None
        if 0.0 < self.area_ratio < 1.0 and math.isfinite(ratio):
            by_area = (1.0 - ratio) / (1.0 - self.area_ratio)
        known = [f for f in (by_time, by_area) if f is not None]
        return min(max(max(known), 0.0), 1.0) if known else None

    def update(self, t: float, step: int, ratio: float = math.nan, force: bool = False) -> None:
        if not self.enabled:
            return
        now = _time.perf_counter()
        if not force and now - self.last < self.interval:
            return
        self.last = now
        elapsed = now - self.start
        done = self.fraction(t, ratio)
        if done is not None and done > 0.0:
            if self.origin is None:
                self.origin = (now, done)
            since, first = self.origin
            # An ETA once 1 % more is done: before that the rate says nothing yet.
            eta = (f"  ETA {(now - since) * (1.0 - done) / (done - first):6.1f} s"
                   if done - first >= 0.01 else "")
            text = (f"t = {t:.6g}  step {step}  {100 * done:5.1f} %{eta}"
                    if not self.interactive else
                    f"[{'#' * int(30 * done):<30}] t = {t:.6g}  step {step}{eta}")
        else:
            text = f"t = {t:.6g}  step {step}  {elapsed:6.1f} s"
        if self.interactive:
            sys.stderr.write("\r\x1b[K" + text)  # carriage return, then clear the line
            self.drawn = True
        else:
            sys.stderr.write(f"flow: {text}\n")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled and self.interactive and self.drawn:
            sys.stderr.write("\n")
            sys.stderr.flush()


def run_case(
    path: str | Path,
    overrides: Sequence[str] | Mapping[str, Any] = (),
    *,
    output: str | Path | None = None,
    force: bool = False,
    resume: bool = False,
    quiet: bool = True,
    write: bool = True,
    measures: Sequence[Any] = (),
    should_stop: Callable[[], bool] | None = None,
    case: Case | None = None,
    poll_steps: int | None = None,
) -> RunResult:
    """Validate and run a case directory, writing the series (the CLI's ``flow run``).

    Parameters
    ----------
    path : str or Path
        Case directory (or its ``case.yaml``).
    overrides : sequence of ``'key=value'`` or mapping
        Values replacing the file's for this run.
    output : str or Path, optional
        Output directory instead of ``CASE_DIR/output``.
    force, resume : bool
        Replace an existing output, or continue it from its last snapshot.
    quiet : bool
        No progress bar (it only shows on a terminal anyway).
    write : bool
        False: run without writing any file (studies).
    measures : sequence
        Objects with ``sample_times``, ``on_sample(j, snapshot)``, optional
        ``on_output(snapshot)`` and ``results() -> dict``; computed while the run runs.
    should_stop : callable, optional
        Polled during the run; True ends it as ``stopped`` with the current state written.
    poll_steps : int, optional
        Poll ``should_stop`` every this many steps (default: about every 0.1 s of wall time).

    Raises
    ------
    CaseError
        A bad case or output directory; raised before anything is written.
    """
    if case is None:
        case = load_case(path, overrides, output=output)
    where = str(case.file)
    out = case.output_dir
    start: Snapshot | None = None
    plan: _ResumePlan | None = None
    record0: dict = {}
    lock = None
    if write:
        _check_output_place(out, case.directory, where)
        # Before any file changes: the kernel cache must be usable, then the output locked.
        from flow.codegen import cache_dir

        cache_dir()
        lock = OutputLock(out, where)
        try:
            if resume:
                # Checked before anything on disk changes.
                plan = _resume_plan(case, out, where) if (out / "curve.pvd").exists() else None
                if plan is not None and plan.done is not None:
                    lock.release(refused=True)
                    return RunResult(status="finished", reason="resumed-finished",
                                     message=plan.done, steps=plan.start.step, wall_time=0.0,
                                     output_dir=out)
            resume = prepare_output(out, force=force, resume=resume, where=where)
        except BaseException:
            lock.release(refused=True)
            raise
        lock.claim()
        if resume:
            start, record0 = plan.start, plan.record
    files = Output(out, case, resume=resume,
                   area0=plan.total_area0 if resume else None) if write else None
    if files is not None and start is not None:
        files.truncate_after(plan.keep_until, plan.start.t)
    version = flow_version()
    started = _time.strftime("%Y-%m-%dT%H:%M:%S%z")
    wall0 = _time.perf_counter()
    wall_before = float(record0.get("wall_time", 0.0)) if resume else 0.0
    progress = Progress(case.time.end, case.time.stop_area_ratio, enabled=not quiet,
                        interactive=sys.stderr.isatty(), interval=_progress_interval())

    def record(status: str, message: str, reason: str, steps: int, extra: dict | None = None):
        data = {"status": status, "reason": reason, "message": message, "steps": steps,
                "wall_time": wall_before + _time.perf_counter() - wall0,
                "flow_version": version, "started": record0.get("started", started),
                "updated": _time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "case_file": str(case.file),
                "snapshots": len(files.series.entries) if files else 0,
                "area0": files.area0 if files else None, "case": case.resolved,
                "inputs": inputs, "marker": MARKER}
        if extra:
            data.update(extra)
        write_run_record(out / "run.json", data)

    inputs = input_digests(case)
    if write:
        atomic_write_text(out / "case.yaml", "# resolved by flow " + version + "\n"
                          + yaml.safe_dump(case.resolved, sort_keys=False))
        record("running", "the run is in progress", "running", start.step if start else 0)
        if files.surface is not None and start is None:
            files.write_surface(out, case.state.x)

    started_stepping: list[float] = []  # wall clock (epoch) of the first step
    sample_times = sorted({float(t) for m in measures for t in getattr(m, "sample_times", ())})
    owners = [(m, {float(t) for t in getattr(m, "sample_times", ())}) for m in measures]

    def on_output(snapshot: Snapshot) -> None:
        for m in measures:
            hook = getattr(m, "on_output", None)
            if hook is not None:
                hook(snapshot)
        if files is not None:
            files.write(snapshot, wall_before + _time.perf_counter() - wall0)
        progress.update(snapshot.t, snapshot.step, _lasting_ratio(snapshot.curve_data))

    def on_sample(j: int, snapshot: Snapshot) -> None:
        t_j = sample_times[j]
        for m, times in owners:
            if t_j in times:
                m.on_sample(sorted(times).index(t_j), snapshot)

    def stop() -> bool:
        if files is not None:
            files.poll()  # the index follows the snapshots even when they are rare
        return bool(should_stop and should_stop())

    try:
        result = evolve(case.state, case.law, case.tangential, case.time, cadence=case.cadence,
                        on_output=on_output, sample_times=sample_times, on_sample=on_sample,
                        on_event=files.event if files is not None else None, should_stop=stop,
                        start=start,
                        start_written=plan is None or plan.start_written,
                        area0=plan.start.curve_data["area0"] if start else None,
                        length0=plan.start.curve_data["length0"] if start else None,
                        poll_steps=poll_steps, turning=_turning(case, start),
                        on_progress=progress.update, topology=case.topology,
                        check_intersections=all(case.embedded), ends=case.ends,
                        on_start=lambda: started_stepping.append(_time.time()))
        if files is not None:
            files.drain()  # a write error of the last snapshots is handled below
    except BaseException as err:
        if files is not None:
            try:
                files.close()
            except OSError:
                pass  # the disk is full or gone: the index on disk is the last one written
            if isinstance(err, OSError):
                # Not the run's fault (a full disk, a lost directory): resumable once fixed.
                status, reason = "stopped", "write-error"
                message = (f"could not write the output: {err}; the last snapshot is at step "
                           f"{files.last_step}: free space (or fix the directory), then "
                           "flow run --resume")
            else:
                status, reason = ("stopped" if isinstance(err, KeyboardInterrupt)
                                  else "failed"), "error"
                what = "a second interrupt" if isinstance(err, KeyboardInterrupt) else (
                    f"{type(err).__name__}: {err}")
                message = (f"interrupted by {what}; the last snapshot is at step "
                           f"{files.last_step}")
            try:
                record(status, message, reason, files.last_step)
            except OSError:
                pass
            if isinstance(err, OSError):
                raise OSError(err.errno, message) from None
        raise
    finally:
        progress.close()
        _wait_for_discards()
        if lock is not None:
            lock.release()
    values: dict = {}
    for m in measures:
        values.update(m.results())
    if files is not None:
        files.close()
        record(result.status, result.message, result.reason, result.steps,
               {"first_step_at": started_stepping[0] if started_stepping else None,
                "loop_time": result.extras.get("loop_time"),
                "loops": [{"from_step": step, "loop": kind, "kernel": name}
                          for step, kind, name in result.extras.get("loops", [])],
                "reoriented_input": case.reoriented,
                "reversed_curves": [i for i, r in enumerate(case.reversed_curves) if r]})
    return RunResult(status=result.status, reason=result.reason, message=result.message,
                     steps=result.steps, wall_time=_time.perf_counter() - wall0,
                     output_dir=out if write else None,
                     snapshots=files.written if files else 0, measures=values,
                     result=result, reoriented=case.reoriented)


def _progress_interval() -> float:
    """Seconds between progress lines when stderr is not a terminal: 5, or
    ``$FLOW_PROGRESS_SECONDS`` (a positive number)."""
    try:
        value = float(os.environ.get("FLOW_PROGRESS_SECONDS", "5"))
    except ValueError:
        return 5.0
    return value if value > 0 and math.isfinite(value) else 5.0


def input_digests(case: Case) -> dict[str, str]:
    """``key -> sha256`` of every input file of a case (images, curve files)."""
    from flow.case import curve_sections

    out = {}
    files = [(f"{name}.file", section.get("file")) for name, section in
             curve_sections(case.resolved) if section.get("type") == "file"]
    files.append(("velocity.image", case.resolved["velocity"].get("image")))
    for key, given in files:
        if given:
            path = case.directory / given
            out[key] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out


def _first_line(err: BaseException) -> str:
    return str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__


def _lasting_ratio(curve_data: dict) -> float:
    """``A / A0`` of the curve that lasts longest (the largest), NaN when unknown."""
    area, area0 = curve_data.get("area"), curve_data.get("area0")
    if area is None or area0 is None or not len(area):
        return math.nan
    return float(np.max(np.asarray(area) / np.asarray(area0)))


def _turning(case: Case, start: Snapshot | None) -> np.ndarray | None:
    """The total turning each curve keeps: the case's, when the curves are the case's own."""
    if start is not None and not np.array_equal(start.ids, np.arange(len(case.turning))):
        return None  # curves changed since t = 0: each keeps its orientation's +-2 pi
    return np.asarray(case.turning, dtype=float)


@dataclass
class _ResumePlan:
    """Where ``--resume`` starts: the state, the snapshots kept, or why there is nothing to do."""

    start: Snapshot
    total_area0: float
    record: dict
    keep_until: float
    done: str | None = None

    @property
    def start_written(self) -> bool:
        """Whether the start's snapshot stays in the output (False: an out-of-cadence state
        that the resume drops, written again if the run ends there)."""
        return self.keep_until >= self.start.t


def _is_cadence_snapshot(case: Case, t: float, step: int, index: int) -> bool:
    """Whether a snapshot is one the cadence asked for (not a final, stop or failure state).

    The solver writes snapshot ``index`` at the first step with ``t >= index * every`` (or at
    ``step = index * every_steps``); a stop, failure or end state written in between gets the
    next index although its time has not come.
    """
    every, every_steps = case.cadence.every, case.cadence.every_steps
    if index == 0:
        return step == 0
    if every:
        return t >= index * every
    if every_steps:
        return step % every_steps == 0
    return False


def _read_state(series, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """Points, offsets, closed flags and per-curve cell data of snapshot ``i``, bit for bit."""
    curves = series.curves(i)
    offsets = np.concatenate([[0], np.cumsum([c.shape[0] for c in curves])]).astype(np.int64)
    x = np.ascontiguousarray(np.concatenate(curves)) if curves else np.zeros((0, 2))
    cells = {name: series.cell_array(i, name) for name in
             ("curve_id", "curve_closed", "curve_area0", "curve_length0")}
    return x, offsets, cells["curve_closed"].astype(bool), cells


def _resume_plan(case: Case, out: Path, where: str) -> _ResumePlan:
    """The last snapshot of an earlier run, as the start of ``--resume``.

    A cadence snapshot is kept and the run continues after it. A state written out of
    cadence (the current state written at Ctrl-C / SIGTERM) is where the run continues, but
    the snapshot itself is dropped and its output index handed back, so that the resumed
    series has exactly the snapshots of an uninterrupted run.
    """
    try:
        record0 = read_run_record(out / "run.json")
    except (FlowError, OSError, ValueError) as err:
        raise CaseError(where, "output", str(out), f"cannot be resumed: its run record is "
                        f"missing or damaged ({_first_line(err)}); use --force for a new run"
                        ) from None
    if record0.get("marker") != MARKER or not isinstance(record0.get("case"), dict):
        raise CaseError(where, "output", str(out), "cannot be resumed: its run.json is not a "
                        "flow run record; use --force for a new run")
    recorded = record0.get("inputs") or {}
    for name, digest in input_digests(case).items():
        if recorded.get(name) != digest:
            raise CaseError(where, name, ..., "differs from the file of the run being resumed "
                            "(its contents changed): restore it, or use --force for a new run")
    previous = record0.get("case")
    if previous is not None:
        changed = [d for d in _differences(previous, case.resolved)
                   if tuple(d[:2]) not in RESUMABLE_CHANGES]
        if changed:
            key = ".".join(str(p) for p in changed[0])
            old, new = _lookup(previous, changed[0]), _lookup(case.resolved, changed[0])
            raise CaseError(where, key, new, f"differs from the run being resumed ({old!r}); "
                            "only time.end and time.max_steps may change: pass the same --set "
                            "options, or use --force for a new run")
    series = read_series(out / "curve.pvd")
    if len(series) == 0:
        raise CaseError(where, "output", str(out), "has no snapshot to resume from: run with "
                        "--force to start again")
    i = len(series) - 1
    try:
        x, offsets, closed, cells = _read_state(series, i)
        t, step = float(series.field(i, "time")), int(series.field(i, "step"))
        dt, index = float(series.field(i, "dt")), int(series.field(i, "output_index"))
        area0 = float(series.field(i, "area0"))
        next_id = int(series.field(i, "next_curve_id"))
    except FlowError as err:
        raise CaseError(where, "output", str(out), f"cannot be resumed: {err}") from None
    keep_until = t
    status, reason = record0.get("status"), record0.get("reason")
    done = None
    if case.time.end < t:
        raise CaseError(where, "time.end", case.time.end, f"is before the last snapshot of the run "
                        f"being resumed (t = {t:.6g}): a resume continues forward; use --force "
                        "for a new run")
    if case.time.max_steps < step:
        raise CaseError(where, "time.max_steps", case.time.max_steps, f"is below the steps "
                        f"already taken ({step}): a resume continues forward")
    if status == "stopped" and reason == "max-steps" and case.time.max_steps <= step:
        raise CaseError(where, "time.max_steps", case.time.max_steps, f"was reached at step "
                        f"{step}: resume with a larger time.max_steps (--set time.max_steps=...)")
    if status == "finished" and not (
            (reason == "end" and case.time.end > t)
            or (reason == "max-steps" and case.time.max_steps > step)):
        done = (f"nothing to resume: the run in {out} already finished ({record0.get('message')}"
                "); raise time.end to continue it, or use --force for a new run")
    elif status == "stopped" and reason == "write-error":
        pass  # the disk filled up: continue from the last snapshot written
    elif status == "failed":
        raise CaseError(where, "output", str(out), f"holds a run that failed "
                        f"({record0.get('message')}): resuming would fail again; change the "
                        "case and use --force")
    elif not _is_cadence_snapshot(case, t, step, index) and i > 0:
        keep_until = float(series.times[i - 1])
        index -= 1
    snapshot = Snapshot(t=t, step=step, dt=dt, index=index, x=x, fields={}, length=0.0,
                        area=0.0, omega=0.0, offsets=offsets, closed=closed,
                        ids=cells["curve_id"].astype(np.int64),
                        curve_data={"area0": cells["curve_area0"],
                                    "length0": cells["curve_length0"]}, next_id=next_id)
    return _ResumePlan(snapshot, area0, record0, keep_until, done)


def _lookup(document: Any, path: tuple) -> Any:
    for part in path:
        if not isinstance(document, dict):
            return None
        document = document.get(part)
    return document
