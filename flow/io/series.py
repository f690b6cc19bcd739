"""Time series of plane curves as VTK XML PolyData snapshots plus a ParaView PVD index.

Layout of one series ``name`` in ``directory`` (several series may share a directory, e.g.
``curve`` and ``edges``)::

    directory/name.pvd            # the index: one <DataSet timestep=... file=.../> per snapshot
    directory/name_000000.vtp     # snapshot 0
    directory/name_000001.vtp     # snapshot 1, ...

A snapshot holds M points (float64, z = 0 for plane curves) and line cells: one polyline per
curve (:func:`curve_lines`: a closed curve's cell repeats its first point id at its end, the
point list never does) or one 2-point line per edge (:func:`edge_lines`). Point data are (M,)
or (M, 3) arrays, cell data one row per cell, field data the time (``TimeValue``, ``time``),
the ``step`` and any scalars or 1D float64 arrays. The files are written by :mod:`flow.io.vtp`,
without VTK.

Crash guarantees and their cost
-------------------------------
- Each snapshot is written to a temporary file and renamed into place, so a listed file is
  always complete. A killed process (``kill -9``) loses nothing the kernel has accepted: the page
  cache survives the process, so no ``fsync`` is needed for that.
- The index is rewritten (temporary file + rename) at the first snapshot, then at most once per
  ``index_interval`` seconds of wall time, and on :meth:`SeriesWriter.flush`,
  :meth:`~SeriesWriter.close`, the end of a ``with`` block and interpreter exit. Only at these
  moments are the new snapshot files, the directory and the index synced to disk (one
  ``syncfs`` on Linux, else an ``fsync`` per file), the files before the index that lists
  them: after a power loss the index on disk lists only durable files.
- A kill between two index rewrites leaves complete snapshot files that the index does not list
  yet; the series still opens (it just ends earlier), and ``resume=True`` deletes them.

Open the ``.pvd`` in ParaView, or the ``name_*.vtp`` file group (its times come from
``TimeValue``), or read the series back with :func:`read_series`.
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import re
import secrets
import sys
import time as _clock
import weakref
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, NamedTuple, Self
from xml.sax.saxutils import quoteattr

import numpy as np
import numpy.typing as npt

from flow.errors import FlowError
from flow.io.atomic import atomic_write_text, fsync_directory, linux_libc
from flow.io.vtp import (
    COMPRESSIONS,
    DEFAULT_COMPRESSION,
    TIME_FIELD,
    Lines,
    PolyData,
    VtpFormatError,
    read_vtp,
    write_vtp,
)

if TYPE_CHECKING:  # pragma: no cover - for annotations only; pyvista is imported when used
    import pyvista as pv

__all__ = [
    "DEFAULT_INDEX_INTERVAL",
    "EdgeCells",
    "Series",
    "SeriesError",
    "SeriesWriter",
    "curve_lines",
    "edge_lines",
    "read_series",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]
FieldValue = float | int | str | npt.NDArray[Any]

#: File name of the curve series inside an output directory, and of the output directory in a case.
DEFAULT_NAME = "curve"
EDGES_NAME = "edges"
OUTPUT_DIRECTORY = "output"
#: Seconds of wall time between two rewrites of the index while snapshots keep coming.
DEFAULT_INDEX_INTERVAL = 0.5

_PVD_HEAD = (
    '<?xml version="1.0"?>\n'
    '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n'
    "  <Collection>\n"
)
_PVD_TAIL = "  </Collection>\n</VTKFile>\n"
#: Written from the arguments of :meth:`SeriesWriter.write`, never from ``field_data``.
_RESERVED_FIELDS = ("time", "step", TIME_FIELD)


class SeriesError(FlowError, OSError):
    """A missing or broken output file: series index, snapshot, history table or run record.

    The message names the file and says what is wrong with it.
    """


# --------------------------------------------------------------------------- cells


def _curve_layout(offsets: Any, closed: Any) -> tuple[IntArray, BoolArray]:
    off = np.asarray(offsets)
    flags = np.asarray(closed)
    if off.ndim != 1 or off.size < 1 or (off.dtype.kind not in "iu"):
        raise ValueError(f"offsets: shape {off.shape}, dtype {off.dtype}: must be (C + 1,) int")
    off = off.astype(np.int64, copy=False)
    if flags.shape != (off.size - 1,) or flags.dtype.kind not in "bi":
        raise ValueError(
            f"closed: shape {flags.shape}, dtype {flags.dtype}: must be ({off.size - 1},) bool"
        )
    sizes = np.diff(off)
    if off[0] != 0 or np.any(sizes < 2):
        raise ValueError(
            f"offsets {off.tolist() if off.size <= 8 else off}: must start at 0 and give every "
            "curve at least 2 points"
        )
    return off, flags.astype(bool, copy=False)


def curve_lines(offsets: IntArray, closed: BoolArray) -> Lines:
    """One polyline cell per curve, for :meth:`SeriesWriter.write`.

    Parameters
    ----------
    offsets : ndarray of shape (C + 1,), int
        Curve ``c`` owns the points ``offsets[c]:offsets[c + 1]`` (at least 2).
    closed : ndarray of shape (C,), bool
        A closed curve's cell is ``a, a+1, ..., b-1, a`` (first id repeated), an open curve's
        ``a, ..., b-1``.

    Returns
    -------
    Lines
        ``connectivity`` of length ``M + closed.sum()`` and ``offsets`` of shape (C + 1,).
    """
    off, flags = _curve_layout(offsets, closed)
    starts, ends = off[:-1], off[1:]
    # np.insert before index b = after the last point of the curve that ends at b.
    connectivity = np.insert(np.arange(off[-1], dtype=np.int64), ends[flags], starts[flags])
    cell_offsets = np.concatenate([[0], ends + np.cumsum(flags)]).astype(np.int64)
    return _frozen(Lines(connectivity, cell_offsets))


def _frozen(lines: Lines) -> Lines:
    """``lines`` with read-only arrays: writers check them once, not at every snapshot."""
    lines.connectivity.flags.writeable = False
    lines.offsets.flags.writeable = False
    return lines


class EdgeCells(NamedTuple):
    """One 2-point line cell per edge (see :func:`edge_lines`).

    Attributes
    ----------
    lines : Lines
        E cells; cell ``j`` joins points ``connectivity[2j]`` and ``connectivity[2j + 1]``.
    edge : ndarray of shape (E,), int64
        Global edge index of each cell (``offsets[c]`` + local edge index): take per-edge
        arrays indexed by global edge, ``r[edge]``, as cell data.
    curve : ndarray of shape (E,), int64
        Index ``c`` of the curve that owns each cell (``ids[curve]`` gives the curve ids).
    """

    lines: Lines
    edge: IntArray
    curve: IntArray


def edge_lines(offsets: IntArray, closed: BoolArray) -> EdgeCells:
    """One 2-point line cell per edge, numbered as in Section 5 of Sevcovic & Yazaki (2011).

    Local edge ``i`` of a curve joins its local points ``i - 1`` and ``i``. A closed curve of
    ``N_c`` points has the edges ``0..N_c-1`` (edge 0 joins point ``N_c - 1`` and point 0); an
    open curve has the edges ``1..N_c-1`` (there is no edge 0). Cells are in global edge order.

    Parameters
    ----------
    offsets : ndarray of shape (C + 1,), int
        Curve ``c`` owns the points ``offsets[c]:offsets[c + 1]`` (at least 2).
    closed : ndarray of shape (C,), bool

    Returns
    -------
    EdgeCells
        ``E = M - (~closed).sum()`` cells, with their global edge indices and curve indices.
    """
    off, flags = _curve_layout(offsets, closed)
    m = int(off[-1])
    starts, ends = off[:-1], off[1:]
    point = np.arange(m, dtype=np.int64)
    previous = point - 1
    previous[starts[flags]] = ends[flags] - 1  # edge 0 of a closed curve wraps around
    keep = np.ones(m, dtype=bool)
    keep[starts[~flags]] = False  # an open curve has no edge 0
    edge = point[keep]
    connectivity = np.column_stack([previous[keep], edge]).reshape(-1).copy()  # owns its data
    cell_offsets = np.arange(0, 2 * edge.size + 1, 2, dtype=np.int64)
    curve = np.repeat(np.arange(off.size - 1, dtype=np.int64), np.diff(off))[keep]
    return EdgeCells(_frozen(Lines(connectivity, cell_offsets)), edge, curve)


# --------------------------------------------------------------------------- writing


def _check_name(name: str) -> str:
    if not name or name != Path(name).name or name.startswith("."):
        raise ValueError(
            f"series name {name!r}: must be a plain file name without '/' or a leading '.'"
        )
    return name


def _pvd_line(time: float, file: str) -> str:
    return f'    <DataSet timestep="{time!r}" group="" part="0" file={quoteattr(file)}/>\n'


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_BINARY", 0))
    try:
        # fdatasync suffices: the size is data for it, the name is the directory's business.
        getattr(os, "fdatasync", os.fsync)(fd)
    finally:
        os.close(fd)


def _syncfs() -> Callable[[int], int] | None:
    """Linux's ``syncfs(fd)`` from the C library, or None where there is none."""
    return linux_libc("syncfs")


def _sync_files(paths: list[Path], directory: Path) -> None:
    """Make the files ``paths`` in ``directory`` and their names there durable.

    One ``fsync`` costs a journal commit (2-4 ms on this machine's ext4), whatever the file's
    size; a hundred snapshots of a fast run would cost as much as their writing. Linux's
    ``syncfs`` on the directory writes back the whole file system once (1-20 ms for a hundred
    files here) and covers the renames too. Elsewhere each file is synced, then the directory.
    """
    syncfs = _syncfs()
    if syncfs is not None:
        fd = os.open(directory, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
        try:
            if syncfs(fd) == 0:
                return
        finally:
            os.close(fd)
        # A failing syncfs (an old kernel, a file system without it): sync file by file.
    for path in paths:
        _fsync_file(path)
    fsync_directory(directory)


class _Index:
    """The entries of a series and the state of its index on disk.

    Kept apart from :class:`SeriesWriter` so that the exit-time finalizer can flush it without
    keeping the writer alive.
    """

    def __init__(self, pvd_path: Path, clock: Callable[[], float]) -> None:
        self.pvd_path = pvd_path
        self.clock = clock
        self.entries: list[tuple[float, str]] = []
        self.lines: list[str] = []
        self.listed = 0  # entries[:listed] are in the index on disk
        self.dirty = False  # the index on disk differs from entries
        self.unsynced: list[Path] = []  # snapshot files not fsync-ed yet
        self.last_rewrite = -math.inf
        self.before_index: Callable[[], object] | None = None

    def append(self, time: float, file: str, path: Path) -> None:
        self.entries.append((time, file))
        self.lines.append(_pvd_line(time, file))
        self.unsynced.append(path)
        self.dirty = True

    def due(self, interval: float) -> bool:
        return self.dirty and self.clock() - self.last_rewrite >= interval

    def flush(self) -> None:
        """Make the listed files durable, then rewrite the index (atomic, fsync-ed)."""
        if not self.dirty:
            return
        listed = {file for _, file in self.entries}
        pending = [p for p in self.unsynced if p.name in listed and p.exists()]
        if pending:  # the files and their renames, before the index lists them
            _sync_files(pending, self.pvd_path.parent)
        if self.before_index is not None:
            self.before_index()
        atomic_write_text(self.pvd_path, _PVD_HEAD + "".join(self.lines) + _PVD_TAIL)
        self.unsynced.clear()
        self.listed = len(self.entries)
        self.dirty = False
        self.last_rewrite = self.clock()


def _flush_at_exit(index: _Index) -> None:
    """Finalizer of a writer that was not closed: list its last snapshots before the exit."""
    try:
        index.flush()
    except OSError as exc:
        # No caller is left to raise to (interpreter exit or garbage collection); say it once.
        print(f"flow: could not write the series index {index.pvd_path}: {exc}", file=sys.stderr)


class SeriesWriter:
    """Write snapshots as ``{name}_{index:06d}.vtp`` files indexed by ``{name}.pvd``.

    Parameters
    ----------
    directory : path-like
        Output directory; created if missing.
    name : str, default ``"curve"``
        Stem of the index and snapshot file names (``"edges"`` for the per-edge series).
    resume : bool, default False
        False starts a new series: an existing ``{name}.pvd`` and this series' snapshot files
        ``{name}_NNNNNN.vtp`` in ``directory`` are deleted. True continues the series in
        ``{name}.pvd`` (if any): its entries are kept and the next snapshot gets the index after
        the last one; snapshot files not in the index (left by a kill between two index
        rewrites) are deleted. Use :meth:`truncate_after` to restart from an earlier time.
    compression : {"lz4", "zlib", "none"}, default ``"lz4"``
        Compression of the snapshot files (:func:`flow.io.vtp.write_vtp`).
    index_interval : float, default 0.5
        Least wall time in seconds between two index rewrites while snapshots keep coming
        (the first snapshot is listed at once). 0 rewrites the index (and syncs) at every
        snapshot.
    before_index : callable, optional
        Called before every index rewrite, e.g. ``history.flush`` so that every snapshot the
        durable index lists has a durable history row too.
    clock : callable, default :func:`time.monotonic`
        Wall clock in seconds, replaceable for tests.

    Raises
    ------
    SeriesError
        ``resume=True`` and the index is broken or lists a file that does not exist.

    Examples
    --------
    >>> with SeriesWriter(tmp / "output") as writer:                         # doctest: +SKIP
    ...     writer.write(0.0, 0, x, lines=curve_lines(offsets, closed),
    ...                  point_data={"curvature": k}, field_data={"area": 3.14})
    """

    def __init__(
        self,
        directory: str | os.PathLike[str],
        name: str = DEFAULT_NAME,
        *,
        resume: bool = False,
        compression: str = DEFAULT_COMPRESSION,
        index_interval: float = DEFAULT_INDEX_INTERVAL,
        before_index: Callable[[], object] | None = None,
        clock: Callable[[], float] = _clock.monotonic,
    ) -> None:
        if compression not in COMPRESSIONS:
            raise ValueError(
                f"compression {compression!r}: must be one of "
                f"{', '.join(map(repr, COMPRESSIONS))}"
            )
        interval = float(index_interval)
        if not interval >= 0.0 or not math.isfinite(interval):
            raise ValueError(f"index_interval {index_interval!r}: must be a finite number >= 0")
        self._directory = Path(directory)
        self._name = _check_name(name)
        self._compression = compression
        self._interval = interval
        self._snapshot = re.compile(rf"{re.escape(name)}_(\d{{6,}})\.vtp")
        self._temporary = re.compile(
            rf"\.{re.escape(name)}(_\d{{6,}}\.vtp|\.pvd)\.[0-9a-f]+\.tmp"
        )
        self._directory.mkdir(parents=True, exist_ok=True)
        self._directory_text = str(self._directory)
        self._tmp_tag = secrets.token_hex(6)
        self._index = _Index(self._directory / f"{name}.pvd", clock)
        self._index.before_index = before_index
        self._closed = False
        if resume and self.pvd_path.exists():
            for time, file in _parse_pvd(self.pvd_path):
                if not (self._directory / file).is_file():
                    raise SeriesError(
                        f"{self.pvd_path}: lists {file!r} (t = {time!r}), which does not exist: "
                        "cannot resume this series"
                    )
                self._index.entries.append((time, file))
                self._index.lines.append(_pvd_line(time, file))
            self._index.listed = len(self._index.entries)
            self._remove_unlisted(keep={file for _, file in self._index.entries})
        elif not resume:
            self.pvd_path.unlink(missing_ok=True)
            self._remove_unlisted(keep=set())
        self._next_index = self._index_after_entries()
        self._finalizer = weakref.finalize(self, _flush_at_exit, self._index)

    # -- properties

    @property
    def directory(self) -> Path:
        """The output directory."""
        return self._directory

    @property
    def name(self) -> str:
        """Stem of the file names."""
        return self._name

    @property
    def pvd_path(self) -> Path:
        """The index file ``{directory}/{name}.pvd``."""
        return self._index.pvd_path

    @property
    def compression(self) -> str:
        """Compression of the snapshot files."""
        return self._compression

    @property
    def entries(self) -> list[tuple[float, str]]:
        """``(time, file)`` per snapshot written, in order; ``file`` is relative to ``directory``.

        Includes snapshots the index on disk does not list yet (see :attr:`listed`).
        """
        return list(self._index.entries)

    @property
    def listed(self) -> int:
        """How many of :attr:`entries` the index on disk lists (all of them after :meth:`flush`)."""
        return self._index.listed

    @property
    def closed(self) -> bool:
        """True after :meth:`close`."""
        return self._closed

    def __len__(self) -> int:
        return len(self._index.entries)

    # -- writing

    def write(
        self,
        time: float,
        step: int,
        points: FloatArray,
        *,
        lines: tuple[IntArray, IntArray] | None = None,
        point_data: Mapping[str, npt.NDArray[Any]] | None = None,
        cell_data: Mapping[str, npt.NDArray[Any]] | None = None,
        field_data: Mapping[str, FieldValue] | None = None,
    ) -> Path:
        """Write one snapshot; return the path of the new ``.vtp`` file.

        The index is rewritten if ``index_interval`` seconds have passed since its last
        rewrite (or this is the first snapshot); otherwise it lists the snapshot at the next
        rewrite.

        Parameters
        ----------
        time : float
            Time of the snapshot; must be finite and larger than the previous snapshot's.
            Stored exactly (``repr``) in the index, as field data ``time`` and ``TimeValue``.
        step : int
            Time step number, stored as int64 field data ``step``.
        points : ndarray of shape (M, 2) or (M, 3)
            Points of all curves, curve after curve; stored as float64 (z = 0 for (M, 2)).
        lines : (connectivity, offsets), optional
            Line cells (:func:`curve_lines`, :func:`edge_lines`). Default: one closed polyline
            through all M points (a single closed curve).
        point_data : mapping of str to ndarray of shape (M,) or (M, 3), optional
            Point quantities (``curvature``, ``normal``, ...); dtypes are kept.
        cell_data : mapping of str to ndarray of shape (C,) or (C, 3), optional
            One row per cell (``curve_id``, ``edge_length``, ...); dtypes are kept.
        field_data : mapping of str to int, float, str or 1D ndarray, optional
            Scalars (stored as 1-tuple int64, float64 or string arrays) and 1D arrays (stored
            as float64). The names ``time``, ``step`` and ``TimeValue`` are reserved.

        Raises
        ------
        ValueError, TypeError
            Wrong shapes, dtypes, a non-increasing time, a reserved field name, a closed writer.
        OSError
            The file could not be written (the series is unchanged).
        """
        if self._closed:
            raise ValueError(f"{self.pvd_path}: the series writer is closed")
        time = float(time)  # repr(np.float64) would be 'np.float64(...)' in the index
        if not math.isfinite(time):
            raise ValueError(f"snapshot time {time!r}: must be finite")
        entries = self._index.entries
        if entries and time <= entries[-1][0]:
            raise ValueError(
                f"snapshot time {time!r}: must be larger than the last one in {self.pvd_path} "
                f"({entries[-1][0]!r}); use truncate_after() to restart from an earlier time"
            )
        if isinstance(step, bool) or not isinstance(step, int | np.integer):
            raise TypeError(f"snapshot step {step!r}: must be an int")
        x = np.asarray(points)
        if x.ndim != 2 or x.shape[1] not in (2, 3) or x.dtype.kind not in "iuf":
            raise ValueError(
                f"points: shape {x.shape}, dtype {x.dtype}: must be a numeric (M, 2) or (M, 3) array"
            )
        m = x.shape[0]
        if lines is None:
            if m < 2:
                raise ValueError(f"points: shape {x.shape}: one closed curve needs M >= 2 points")
            lines = Lines(
                np.append(np.arange(m, dtype=np.int64), 0), np.array([0, m + 1], dtype=np.int64)
            )
        fields = dict(field_data or {})
        for reserved in _RESERVED_FIELDS:
            if reserved in fields:
                raise ValueError(
                    f"field_data[{reserved!r}]: reserved, written from the "
                    f"{'time' if reserved == TIME_FIELD else reserved} argument"
                )
        fields = {"time": time, "step": int(step), **fields}
        if x.shape[1] == 3 and x.dtype == np.float64:
            xyz = x
        else:
            xyz = np.zeros((m, 3), dtype=np.float64)
            xyz[:, : x.shape[1]] = x

        file = f"{self._name}_{self._next_index:06d}.vtp"
        path = self._directory / file
        # A random tag per writer: a temporary name no other writer (or a stale file) uses.
        tmp = os.path.join(self._directory_text, f".{file}.{self._tmp_tag}.tmp")
        try:
            write_vtp(
                tmp,
                xyz,
                lines,
                point_data=point_data,
                cell_data=cell_data,
                field_data=fields,
                time=time,
                compression=self._compression,
            )
            os.replace(tmp, path)
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise
        self._index.append(time, file, path)
        self._next_index += 1
        if self._index.due(self._interval):
            self._index.flush()
        return path

    def poll(self) -> bool:
        """Rewrite the index if snapshots wait for it and ``index_interval`` has passed.

        For a caller whose snapshots are far apart in wall time: call it now and then (e.g.
        where the run polls for a stop request) so that the index does not lag behind.
        Returns True if the index was rewritten.
        """
        if self._closed or not self._index.due(self._interval):
            return False
        self._index.flush()
        return True

    def flush(self) -> None:
        """List every written snapshot in the index and make files and index durable (fsync)."""
        self._index.flush()

    def truncate_after(self, time: float) -> list[Path]:
        """Drop the snapshots later than ``time`` from the index and delete their files.

        For resuming a run from an earlier snapshot. The index is rewritten (durably) first, so
        a crash in between leaves only unlisted files. Returns the deleted paths.
        """
        if self._closed:
            raise ValueError(f"{self.pvd_path}: the series writer is closed")
        time = float(time)
        index = self._index
        dropped = [f for t, f in index.entries if t > time]
        if not dropped:
            return []
        kept = [(t, f) for t, f in index.entries if t <= time]
        index.entries = kept
        index.lines = [_pvd_line(t, f) for t, f in kept]
        index.listed = min(index.listed, len(kept))
        index.dirty = True
        index.flush()
        deleted = []
        for file in dropped:
            path = self._directory / file
            path.unlink(missing_ok=True)
            deleted.append(path)
        self._next_index = self._index_after_entries()
        return deleted

    def close(self) -> None:
        """Flush (see :meth:`flush`) and close; further writes fail. Closing twice is a no-op."""
        if self._closed:
            return
        self._index.flush()
        self._closed = True
        self._finalizer.detach()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # -- helpers

    def _index_after_entries(self) -> int:
        entries = self._index.entries
        indices = [int(m.group(1)) for _, f in entries if (m := self._snapshot.fullmatch(f))]
        return max(indices) + 1 if indices else len(entries)

    def _remove_unlisted(self, keep: set[str]) -> None:
        """Delete this series' snapshot files not in ``keep`` and its stray temporary files."""
        for path in self._directory.iterdir():
            name = path.name
            stray_tmp = self._temporary.fullmatch(name) is not None
            unlisted = self._snapshot.fullmatch(name) is not None and name not in keep
            if (stray_tmp or unlisted) and path.is_file():
                path.unlink(missing_ok=True)


# --------------------------------------------------------------------------- reading


def _parse_pvd(pvd: Path) -> list[tuple[float, str]]:
    """``(timestep, file)`` of every DataSet in a PVD file, in file order."""
    try:
        root = ET.parse(pvd).getroot()
    except FileNotFoundError:
        raise SeriesError(f"{pvd}: no such series index (.pvd) file") from None
    except ET.ParseError as exc:
        raise SeriesError(f"{pvd}: not a valid PVD file: {exc}") from None
    except OSError as exc:
        raise SeriesError(f"{pvd}: cannot read the series index: {exc.strerror or exc}") from None
    collection = root.find("Collection")
    if root.tag != "VTKFile" or root.get("type") != "Collection" or collection is None:
        raise SeriesError(
            f'{pvd}: not a PVD file (expected <VTKFile type="Collection"><Collection>)'
        )
    entries = []
    for k, dataset in enumerate(collection.iter("DataSet")):
        file = dataset.get("file")
        timestep = dataset.get("timestep", "0")
        try:
            time = float(timestep)
        except ValueError:
            raise SeriesError(
                f"{pvd}: DataSet {k}: timestep = {timestep!r}: must be a number"
            ) from None
        if not file:
            raise SeriesError(f"{pvd}: DataSet {k}: no file attribute")
        entries.append((time, file))
    return entries


def output_file(path: str | os.PathLike[str], filename: str, what: str) -> Path:
    """``filename`` of a run: ``path`` itself, or in a case directory's ``output/`` or an
    output directory.

    Raises
    ------
    SeriesError
        A directory that holds neither; a path that does not exist.
    """
    path = Path(path)
    if path.is_dir():
        for candidate in (path / OUTPUT_DIRECTORY / filename, path / filename):
            if candidate.is_file():
                return candidate
        raise SeriesError(
            f"{path}: no {what} found (looked for {OUTPUT_DIRECTORY}/{filename} and {filename})"
        )
    if not path.exists():
        raise SeriesError(
            f"{path}: no such {what} (a case directory, an output directory or a {filename} "
            "file)"
        )
    return path


def _resolve_pvd(path: Path, name: str) -> Path:
    return output_file(path, f"{name}.pvd", "series")


def _read_snapshot(path: Path) -> PolyData:
    try:
        return read_vtp(path)
    except FileNotFoundError:
        raise SeriesError(f"{path}: snapshot file does not exist") from None
    except VtpFormatError as exc:
        raise SeriesError(f"{path}: not a readable VTK PolyData (.vtp) snapshot: {exc}") from None
    except OSError as exc:
        raise SeriesError(f"{path}: cannot read the snapshot: {exc.strerror or exc}") from None


def _read_with_vtk(path: Path) -> pv.PolyData:
    # VTK and pyvista only for the PolyData objects of post-processing, never for a run.
    import pyvista as pv
    from vtkmodules.vtkCommonCore import vtkObject
    from vtkmodules.vtkIOXML import vtkXMLPolyDataReader

    reader = vtkXMLPolyDataReader()
    reader.SetFileName(str(path))
    previous = vtkObject.GetGlobalWarningDisplay()
    vtkObject.GlobalWarningDisplayOff()  # the parser reports to no observer; we raise instead
    try:
        ok = reader.GetExecutive().Update()
    finally:
        vtkObject.SetGlobalWarningDisplay(previous)
    output = reader.GetOutput()
    if ok != 1 or output is None:
        raise SeriesError(
            f"{path}: not a readable VTK PolyData (.vtp) snapshot: VTK's XML PolyData reader "
            "failed on it"
        )
    return pv.wrap(output)


class Series:
    """A series of snapshots on disk, as listed by a PVD index (see :func:`read_series`).

    The accessors (:meth:`points`, :meth:`curves`, :meth:`point_array`, :meth:`cell_array`,
    :meth:`field`, ...) read the files with :func:`flow.io.vtp.read_vtp`, without VTK; indexing
    (``series[i]``) gives a :class:`pyvista.PolyData`.

    Attributes
    ----------
    path : Path
        The ``.pvd`` file.
    times : ndarray of shape (S,)
        Snapshot times, in index order.
    files : list of Path
        Snapshot files, resolved against the index's directory.
    """

    def __init__(self, path: Path, entries: list[tuple[float, str]]) -> None:
        self.path = path
        self.times: FloatArray = np.array([t for t, _ in entries], dtype=np.float64)
        self.files: list[Path] = [path.parent / f for _, f in entries]
        self._cached: tuple[int, PolyData] | None = None

    def __repr__(self) -> str:
        span = f", t in [{float(self.times[0])!r}, {float(self.times[-1])!r}]" if len(self) else ""
        return f"Series({str(self.path)!r}, {len(self)} snapshots{span})"

    def __len__(self) -> int:
        return len(self.files)

    def _index(self, i: int) -> int:
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"snapshot {i} out of range for {n} snapshots in {self.path}")
        return int(i) % n

    def __getitem__(self, i: int) -> pv.PolyData:
        """Snapshot ``i`` (negative from the end), read afresh as a :class:`pyvista.PolyData`."""
        j = self._index(i)
        _read_snapshot(self.files[j])  # a damaged file gets a precise message, VTK stays quiet
        return _read_with_vtk(self.files[j])

    def __iter__(self) -> Iterator[pv.PolyData]:
        for i in range(len(self)):
            yield self[i]

    def last(self) -> pv.PolyData:
        """The last snapshot."""
        if not len(self):
            raise SeriesError(f"{self.path}: the series has no snapshots")
        return self[-1]

    def _data(self, i: int) -> PolyData:
        # The accessors below read the same snapshot repeatedly; they only ever return copies.
        j = self._index(i)
        if self._cached is None or self._cached[0] != j:
            self._cached = (j, _read_snapshot(self.files[j]))
        return self._cached[1]

    def points(self, i: int) -> FloatArray:
        """Points ``x`` of snapshot ``i`` (all curves), ndarray of shape (M, 2), float64."""
        return np.array(self._data(i).points[:, :2], dtype=np.float64)

    def lines(self, i: int) -> Lines:
        """The line cells of snapshot ``i``: ``(connectivity, offsets)``, offsets (C + 1,)."""
        lines = self._data(i).lines
        return Lines(lines.connectivity.copy(), lines.offsets.copy())

    def closed(self, i: int) -> BoolArray:
        """Per cell of snapshot ``i``: True if it is a closed polyline (last id = first id)."""
        conn, off = self._data(i).lines
        sizes = np.diff(off)
        firsts = conn[off[:-1][sizes > 0]]
        lasts = conn[off[1:][sizes > 0] - 1]
        flags = np.zeros(sizes.size, dtype=bool)
        flags[sizes > 0] = (firsts == lasts) & (sizes[sizes > 0] > 2)
        return flags

    def curves(self, i: int) -> list[FloatArray]:
        """The points of each cell of snapshot ``i``: a list of (N_c, 2) float64 arrays.

        A closed polyline's repeated first point is dropped, so a closed curve of ``N_c``
        points gives ``N_c`` rows, as in the state ``x[offsets[c]:offsets[c + 1]]``.
        """
        data = self._data(i)
        conn, off = data.lines
        flags = self.closed(i)
        xy = data.points[:, :2]
        return [
            np.array(xy[conn[off[c] : off[c + 1] - int(flags[c])]], dtype=np.float64)
            for c in range(off.size - 1)
        ]

    def point_array(self, i: int, name: str) -> npt.NDArray[Any]:
        """Point data ``name`` of snapshot ``i``: shape (M,) or (M, 3), dtype as written."""
        arrays = self._data(i).point_data
        if name not in arrays:
            raise SeriesError(
                f"{self.files[self._index(i)]}: no point array {name!r} (has {sorted(arrays)})"
            )
        return np.array(arrays[name])

    def cell_array(self, i: int, name: str) -> npt.NDArray[Any]:
        """Cell data ``name`` of snapshot ``i``: shape (C,) or (C, k), dtype as written."""
        arrays = self._data(i).cell_data
        if name not in arrays:
            raise SeriesError(
                f"{self.files[self._index(i)]}: no cell array {name!r} (has {sorted(arrays)})"
            )
        return np.array(arrays[name])

    def field(self, i: int, name: str) -> FieldValue:
        """Field data ``name`` of snapshot ``i``.

        A Python float, int or str for a 1-tuple array (a scalar), else an ndarray.
        """
        arrays = self._data(i).field_data
        if name not in arrays:
            raise SeriesError(
                f"{self.files[self._index(i)]}: no field data {name!r} (has {sorted(arrays)})"
            )
        value = arrays[name]
        if isinstance(value, list):
            return value[0] if len(value) == 1 else np.array(value)
        a = np.array(value)
        return a.item() if a.size == 1 else a


def read_series(path: str | os.PathLike[str], name: str = DEFAULT_NAME) -> Series:
    """Open a series written by :class:`SeriesWriter`.

    Parameters
    ----------
    path : path-like
        A case directory (reads ``output/{name}.pvd``), an output directory (``{name}.pvd``) or
        a ``.pvd`` file. Snapshot file names are resolved against the ``.pvd``'s directory.
    name : str, default ``"curve"``
        The series to look for in a directory (``"edges"`` for the per-edge series).

    Raises
    ------
    SeriesError
        The path does not exist or the index is not a valid PVD file. Snapshot files are read
        (and checked) only when accessed.
    """
    pvd = _resolve_pvd(Path(path), _check_name(name))
    return Series(pvd, _parse_pvd(pvd))

