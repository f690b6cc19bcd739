"""Time series of a closed plane curve as VTK XML PolyData snapshots plus a ParaView PVD index.

Layout of one series ``name`` in ``directory``::

    directory/name.pvd            # the index: one <DataSet timestep=... file=.../> per snapshot
    directory/name_000000.vtp     # snapshot 0
    directory/name_000001.vtp     # snapshot 1, ...

Every snapshot holds the N vertices ``x`` as float64 points with z = 0 and exactly one cell, a
closed ``vtkPolyLine`` with the N + 1 point ids ``0, 1, ..., N-1, 0`` (the point list never repeats
the first vertex). Point data are (N,) scalars or (N, 3) vectors; field data hold the time, the
step and any scalars (int64, float64 or string) or float64 arrays (edge quantities of length N).

Both the snapshots and the index are written through a temporary file and renamed
(:mod:`flow.io.atomic`), so a run killed at any moment leaves a readable series whose index lists
only complete snapshots. Open the ``.pvd`` in ParaView, or read it back with :func:`read_series`.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np
import numpy.typing as npt
import pyvista as pv
from vtkmodules.util.misc import calldata_type
from vtkmodules.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray, vtk_to_numpy
from vtkmodules.vtkCommonCore import (
    VTK_STRING,
    vtkAbstractArray,
    vtkCommand,
    vtkDataArray,
    vtkObject,
    vtkPoints,
    vtkStringArray,
)
from vtkmodules.vtkCommonDataModel import vtkCellArray, vtkPolyData
from vtkmodules.vtkIOXML import vtkXMLPolyDataReader, vtkXMLPolyDataWriter

from flow.errors import FlowError
from flow.io.atomic import atomic_path, atomic_write_text

__all__ = ["Series", "SeriesError", "SeriesWriter", "read_series"]

FloatArray = npt.NDArray[np.float64]
FieldValue = float | int | str | npt.NDArray[Any]

#: File name of the series index inside an output directory, and of the output directory in a case.
DEFAULT_NAME = "curve"
OUTPUT_DIRECTORY = "output"

_PVD_HEAD = (
    '<?xml version="1.0"?>\n'
    '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n'
    "  <Collection>\n"
)
_PVD_TAIL = "  </Collection>\n</VTKFile>\n"
#: ``time`` and ``step`` are written from the arguments of :meth:`SeriesWriter.write`.
_RESERVED_FIELDS = ("time", "step")


class SeriesError(FlowError, OSError):
    """A missing or broken output file: series index, snapshot, history table or run record.

    The message names the file and says what is wrong with it.
    """


class _VtkErrors:
    """Collect the error and warning messages VTK objects emit, instead of printing them.

    An observer on an object takes its messages away from VTK's output window and logger.
    """

    def __init__(self, *objects: vtkObject) -> None:
        self.messages: list[str] = []

        @calldata_type(VTK_STRING)
        def collect(obj: vtkObject, event: str, text: str) -> None:
            # VTK's text is 'ERROR: In file.cxx, line 12\nvtkClass (0x...): what happened'.
            lines = [line.strip() for line in str(text).splitlines() if line.strip()]
            what = (
                lines[1]
                if len(lines) > 1 and lines[0].startswith(("ERROR:", "Warning:"))
                else lines[0]
                if lines
                else event
            )
            self.messages.append(re.sub(r"^\w+ \(0x[0-9a-f]+\): ", "", what))

        for obj in objects:
            obj.AddObserver(vtkCommand.ErrorEvent, collect)
            obj.AddObserver(vtkCommand.WarningEvent, collect)

    def first(self) -> str:
        return self.messages[0] if self.messages else "unknown VTK error"


@contextlib.contextmanager
def _vtk_silenced() -> Iterator[None]:
    """Switch VTK's global error display off for the block (its parser reports to no observer).

    Process-wide: VTK messages of other threads during the block are not shown either.
    """
    previous = vtkObject.GetGlobalWarningDisplay()
    vtkObject.GlobalWarningDisplayOff()
    try:
        yield
    finally:
        vtkObject.SetGlobalWarningDisplay(previous)


# --------------------------------------------------------------------------- writing


def _check_name(name: str) -> str:
    if not name or name != Path(name).name or name.startswith("."):
        raise ValueError(
            f"series name {name!r}: must be a plain file name without '/' or a leading '.'"
        )
    return name


def _vtk_array(name: str, values: npt.NDArray[Any]) -> vtkDataArray:
    array = numpy_to_vtk(np.ascontiguousarray(values), deep=True)
    array.SetName(name)
    return array


def _point_array(name: str, values: Any, n: int) -> vtkDataArray:
    a = np.asarray(values)
    if a.dtype.kind not in "iuf":
        raise ValueError(
            f"point_data[{name!r}]: dtype {a.dtype}: must be an integer or float array"
        )
    if a.shape not in ((n,), (n, 3)):
        raise ValueError(
            f"point_data[{name!r}]: shape {a.shape}: must be ({n},) or ({n}, 3) for {n} points"
            + ("; pad 2D vectors with z = 0" if a.shape == (n, 2) else "")
        )
    return _vtk_array(name, a)


def _field_array(name: str, value: Any) -> vtkAbstractArray:
    if isinstance(value, str | np.str_):
        array = vtkStringArray()
        array.SetName(name)
        array.SetNumberOfValues(1)
        array.SetValue(0, str(value))
        return array
    if isinstance(value, bool | np.bool_):
        raise TypeError(f"field_data[{name!r}] = {value!r}: booleans are not stored; pass an int")
    if isinstance(value, int | np.integer):
        return _vtk_array(name, np.array([value], dtype=np.int64))
    if isinstance(value, float | np.floating):
        return _vtk_array(name, np.array([value], dtype=np.float64))
    a = np.asarray(value)
    if a.ndim == 1 and a.dtype.kind in "iuf" and a.size > 0:
        return _vtk_array(name, a.astype(np.float64))
    raise ValueError(
        f"field_data[{name!r}]: {type(value).__name__} of shape {np.shape(value)}: "
        "must be an int, a float, a str or a non-empty 1D numeric array"
    )


def _polydata(
    points: FloatArray,
    point_data: Mapping[str, Any],
    field_data: Mapping[str, Any],
) -> vtkPolyData:
    n = points.shape[0]
    xyz = np.zeros((n, 3), dtype=np.float64)
    xyz[:, :2] = points
    vtk_points = vtkPoints()
    vtk_points.SetData(_vtk_array("Points", xyz))

    # One closed polyline: the first id is repeated at the end, never in the point list.
    connectivity = np.append(np.arange(n, dtype=np.int64), 0)
    offsets = np.array([0, n + 1], dtype=np.int64)
    cells = vtkCellArray()
    cells.SetData(
        numpy_to_vtkIdTypeArray(offsets, deep=True),
        numpy_to_vtkIdTypeArray(connectivity, deep=True),
    )

    poly = vtkPolyData()
    poly.SetPoints(vtk_points)
    poly.SetLines(cells)
    for name, values in point_data.items():
        poly.GetPointData().AddArray(_point_array(name, values, n))
    for name, value in field_data.items():
        poly.GetFieldData().AddArray(_field_array(name, value))
    return poly


def _write_vtp(poly: vtkPolyData, path: Path) -> None:
    with atomic_path(path) as tmp:
        writer = vtkXMLPolyDataWriter()
        errors = _VtkErrors(writer, writer.GetExecutive())
        writer.SetInputData(poly)
        writer.SetFileName(str(tmp))
        writer.SetDataModeToAppended()
        writer.EncodeAppendedDataOff()
        writer.SetCompressorTypeToZLib()
        writer.SetHeaderTypeToUInt64()
        ok = writer.Write()
        del writer  # closes the file before it is synced and renamed
        if ok != 1 or errors.messages:
            raise SeriesError(f"{path}: VTK could not write the snapshot: {errors.first()}")


def _pvd_line(time: float, file: str) -> str:
    return f'    <DataSet timestep="{time!r}" group="" part="0" file={quoteattr(file)}/>\n'


class SeriesWriter:
    """Write a curve's snapshots as ``{name}_{index:06d}.vtp`` files indexed by ``{name}.pvd``.

    Parameters
    ----------
    directory : path-like
        Output directory; created if missing.
    name : str, default ``"curve"``
        Stem of the index and snapshot file names.
    resume : bool, default False
        False starts a new series: an existing ``{name}.pvd`` and the snapshot files
        ``{name}_NNNNNN.vtp`` in ``directory`` are deleted. True continues the series in
        ``{name}.pvd`` (if any): its entries are kept and the next snapshot gets the index after
        the last one; snapshot files not in the index (left by a crash between writing a snapshot
        and the index) are deleted. Use :meth:`truncate_after` to restart from an earlier time.

    Raises
    ------
    SeriesError
        ``resume=True`` and the index is broken or lists a file that does not exist.

    Examples
    --------
    >>> writer = SeriesWriter(tmp / "output")                      # doctest: +SKIP
    >>> writer.write(0.0, 0, x, {"curvature": k}, {"area": 3.14})  # doctest: +SKIP
    """

    def __init__(
        self, directory: str | os.PathLike[str], name: str = DEFAULT_NAME, *, resume: bool = False
    ) -> None:
        self._directory = Path(directory)
        self._name = _check_name(name)
        self._snapshot = re.compile(rf"{re.escape(name)}_(\d{{6,}})\.vtp")
        self._directory.mkdir(parents=True, exist_ok=True)
        self._entries: list[tuple[float, str]] = []
        self._lines: list[str] = []
        if resume and self.pvd_path.exists():
            for time, file in _parse_pvd(self.pvd_path):
                if not (self._directory / file).is_file():
                    raise SeriesError(
                        f"{self.pvd_path}: lists {file!r} (t = {time!r}), which does not exist: "
                        "cannot resume this series"
                    )
                self._entries.append((time, file))
                self._lines.append(_pvd_line(time, file))
            self._remove_unlisted(keep={file for _, file in self._entries})
        elif not resume:
            self.pvd_path.unlink(missing_ok=True)
            self._remove_unlisted(keep=set())
        self._next_index = self._index_after_entries()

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
        return self._directory / f"{self._name}.pvd"

    @property
    def entries(self) -> list[tuple[float, str]]:
        """``(time, file)`` per snapshot, in order; ``file`` is relative to ``directory``."""
        return list(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    # -- writing

    def write(
        self,
        time: float,
        step: int,
        points: FloatArray,
        point_data: Mapping[str, npt.NDArray[Any]] | None = None,
        field_data: Mapping[str, FieldValue] | None = None,
    ) -> Path:
        """Write one snapshot and rewrite the index; return the path of the new ``.vtp`` file.

        Parameters
        ----------
        time : float
            Time of the snapshot; must be finite and larger than the previous snapshot's.
            Stored exactly (``repr``) in the index and as field data ``time``.
        step : int
            Time step number, stored as int64 field data ``step``.
        points : ndarray of shape (N, 2)
            Vertices ``x``; the first vertex is not repeated. Stored as float64 with z = 0.
        point_data : mapping of str to ndarray of shape (N,) or (N, 3), optional
            Vertex quantities (``curvature``, ``normal``, ...); dtypes are kept.
        field_data : mapping of str to int, float, str or 1D ndarray, optional
            Scalars (stored as 1-tuple int64, float64 or string arrays) and arrays of any
            length (stored as float64, e.g. edge quantities ``r`` of length N). The names
            ``time`` and ``step`` are reserved.

        Raises
        ------
        ValueError
            Wrong shapes, dtypes, a non-increasing time or a reserved field name.
        SeriesError
            VTK failed to write the file.
        """
        time = float(time)  # repr(np.float64) would be 'np.float64(...)' in the index
        if not math.isfinite(time):
            raise ValueError(f"snapshot time {time!r}: must be finite")
        if self._entries and time <= self._entries[-1][0]:
            raise ValueError(
                f"snapshot time {time!r}: must be larger than the last one in {self.pvd_path} "
                f"({self._entries[-1][0]!r}); use truncate_after() to restart from an earlier time"
            )
        if isinstance(step, bool) or not isinstance(step, int | np.integer):
            raise TypeError(f"snapshot step {step!r}: must be an int")
        x = np.asarray(points)
        if x.ndim != 2 or x.shape[1] != 2 or x.shape[0] < 2 or x.dtype.kind not in "iuf":
            raise ValueError(
                f"points: shape {x.shape}, dtype {x.dtype}: must be a numeric (N, 2) array, N >= 2"
            )
        fields = dict(field_data or {})
        for reserved in _RESERVED_FIELDS:
            if reserved in fields:
                raise ValueError(
                    f"field_data[{reserved!r}]: reserved, written from the {reserved} argument"
                )
        fields = {"time": time, "step": int(step), **fields}

        poly = _polydata(x.astype(np.float64, copy=False), point_data or {}, fields)
        file = f"{self._name}_{self._next_index:06d}.vtp"
        path = self._directory / file
        _write_vtp(poly, path)

        line = _pvd_line(time, file)
        atomic_write_text(self.pvd_path, _PVD_HEAD + "".join(self._lines) + line + _PVD_TAIL)
        self._entries.append((time, file))
        self._lines.append(line)
        self._next_index += 1
        return path

    def truncate_after(self, time: float) -> list[Path]:
        """Drop the snapshots later than ``time`` from the index and delete their files.

        For resuming a run from an earlier snapshot. The index is rewritten first, so a crash
        in between leaves only unlisted files. Returns the deleted paths.
        """
        time = float(time)
        kept = [(t, f) for t, f in self._entries if t <= time]
        dropped = [f for t, f in self._entries if t > time]
        if not dropped:
            return []
        self._entries = kept
        self._lines = [_pvd_line(t, f) for t, f in kept]
        atomic_write_text(self.pvd_path, _PVD_HEAD + "".join(self._lines) + _PVD_TAIL)
        deleted = []
        for file in dropped:
            path = self._directory / file
            path.unlink(missing_ok=True)
            deleted.append(path)
        self._next_index = self._index_after_entries()
        return deleted

    # -- helpers

    def _index_after_entries(self) -> int:
        indices = [int(m.group(1)) for _, f in self._entries if (m := self._snapshot.fullmatch(f))]
        return max(indices) + 1 if indices else len(self._entries)

    def _remove_unlisted(self, keep: set[str]) -> None:
        """Delete this series' snapshot files not in ``keep`` and its stray temporary files."""
        for path in self._directory.iterdir():
            ours = path.name.startswith((f".{self._name}_", f".{self._name}.pvd."))
            stray_tmp = ours and path.name.endswith(".tmp")
            unlisted = self._snapshot.fullmatch(path.name) is not None and path.name not in keep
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


def _resolve_pvd(path: Path) -> Path:
    if path.is_dir():
        for candidate in (
            path / OUTPUT_DIRECTORY / f"{DEFAULT_NAME}.pvd",
            path / f"{DEFAULT_NAME}.pvd",
        ):
            if candidate.is_file():
                return candidate
        raise SeriesError(
            f"{path}: no series found "
            f"(looked for {OUTPUT_DIRECTORY}/{DEFAULT_NAME}.pvd and {DEFAULT_NAME}.pvd)"
        )
    if not path.exists():
        raise SeriesError(
            f"{path}: no such series (a case directory, an output directory or a .pvd file)"
        )
    return path


def _read_vtp(path: Path) -> pv.PolyData:
    # Our snapshots are complete XML documents (written atomically): check the ends before VTK
    # parses the file, so that a damaged file gets a precise message.
    try:
        size = path.stat().st_size
        with open(path, "rb") as f:
            head = f.read(64)
            f.seek(max(size - 64, 0))
            tail = f.read()
    except FileNotFoundError:
        raise SeriesError(f"{path}: snapshot file does not exist") from None
    except OSError as exc:
        raise SeriesError(f"{path}: cannot read the snapshot: {exc.strerror or exc}") from None
    problem = None
    if size == 0:
        problem = "empty file"
    elif not head.lstrip().startswith((b"<?xml", b"<VTKFile")):
        problem = "not an XML file"
    elif not tail.rstrip().endswith(b"</VTKFile>"):
        problem = "truncated (no closing </VTKFile>)"
    else:
        reader = vtkXMLPolyDataReader()
        reader.SetFileName(str(path))
        with _vtk_silenced():
            ok = reader.GetExecutive().Update()
        output = reader.GetOutput()
        if ok != 1 or output is None:
            problem = "VTK's XML PolyData reader failed on it"
        elif output.GetNumberOfPoints() == 0:
            problem = "it holds no points"
    if problem is not None:
        raise SeriesError(f"{path}: not a readable VTK PolyData (.vtp) snapshot: {problem}")
    return pv.wrap(output)


class Series:
    """A series of curve snapshots on disk, as listed by a PVD index (see :func:`read_series`).

    Attributes
    ----------
    path : Path
        The ``.pvd`` file.
    times : ndarray of shape (M,)
        Snapshot times, in index order.
    files : list of Path
        Snapshot files, resolved against the index's directory.
    """

    def __init__(self, path: Path, entries: list[tuple[float, str]]) -> None:
        self.path = path
        self.times: FloatArray = np.array([t for t, _ in entries], dtype=np.float64)
        self.files: list[Path] = [path.parent / f for _, f in entries]
        self._cached: tuple[int, pv.PolyData] | None = None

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
        return _read_vtp(self.files[self._index(i)])

    def __iter__(self) -> Iterator[pv.PolyData]:
        for i in range(len(self)):
            yield self[i]

    def last(self) -> pv.PolyData:
        """The last snapshot."""
        if not len(self):
            raise SeriesError(f"{self.path}: the series has no snapshots")
        return self[-1]

    def _mesh(self, i: int) -> pv.PolyData:
        # The accessors below read the same snapshot repeatedly; they only ever return copies.
        j = self._index(i)
        if self._cached is None or self._cached[0] != j:
            self._cached = (j, _read_vtp(self.files[j]))
        return self._cached[1]

    def points(self, i: int) -> FloatArray:
        """Vertices ``x`` of snapshot ``i``, ndarray of shape (N, 2), float64."""
        return np.array(self._mesh(i).points[:, :2], dtype=np.float64)

    def point_array(self, i: int, name: str) -> npt.NDArray[Any]:
        """Point data ``name`` of snapshot ``i``: shape (N,) or (N, 3), dtype as written."""
        mesh = self._mesh(i)
        if name not in mesh.point_data:
            raise SeriesError(
                f"{self.files[self._index(i)]}: no point array {name!r} "
                f"(has {sorted(mesh.point_data.keys())})"
            )
        return np.array(mesh.point_data[name])

    def field(self, i: int, name: str) -> FieldValue:
        """Field data ``name`` of snapshot ``i``.

        A Python float, int or str for a 1-tuple array (a scalar), else an ndarray.
        """
        fd = self._mesh(i).GetFieldData()
        array = fd.GetAbstractArray(name)
        if array is None:
            names = sorted(fd.GetArrayName(k) for k in range(fd.GetNumberOfArrays()))
            raise SeriesError(f"{self.files[self._index(i)]}: no field data {name!r} (has {names})")
        if isinstance(array, vtkStringArray):
            values = [array.GetValue(k) for k in range(array.GetNumberOfValues())]
            return values[0] if len(values) == 1 else np.array(values)
        a = vtk_to_numpy(array).copy()
        return a.item() if a.size == 1 else a


def read_series(path: str | os.PathLike[str]) -> Series:
    """Open a series written by :class:`SeriesWriter`.

    Parameters
    ----------
    path : path-like
        A case directory (reads ``output/curve.pvd``), an output directory (``curve.pvd``) or a
        ``.pvd`` file. Snapshot file names are resolved against the ``.pvd``'s directory.

    Raises
    ------
    SeriesError
        The path does not exist or the index is not a valid PVD file. Snapshot files are read
        (and checked) only when accessed.
    """
    pvd = _resolve_pvd(Path(path))
    return Series(pvd, _parse_pvd(pvd))
