"""VTK XML PolyData (``.vtp``) files in NumPy and the standard library: write them, read them back.

``flow run`` writes a snapshot every few steps; importing VTK to do so costs more than the run of
a small case, and VTK's writer spends its time building objects and compressing with zlib. This
module writes the same file format directly from NumPy arrays:

- appended raw binary data (``<AppendedData encoding="raw">``), ``header_type="UInt64"``,
  little-endian, so floats are stored byte for byte and read back bit-exactly;
- compression ``none``, ``zlib`` (the standard library's :mod:`zlib`, VTK's
  ``vtkZLibDataCompressor``) or ``lz4`` (the LZ4 *block* format of VTK's
  ``vtkLZ4DataCompressor``, through the ``lz4`` package);
- points (M, 3) float64; one cell kind, ``Lines`` (polylines and 2-point segments), given CSR
  style as ``(connectivity, offsets)``; point data (M,) or (M, 3), cell data (C,) or (C, 3);
  field data: scalars (int64, float64, string), 1D float64 arrays, and ``TimeValue`` (the array
  from which VTK/ParaView's readers take the time of a file opened alone or as a file group).

:func:`read_vtp` reads these files (and the appended-raw files of ``vtkXMLPolyDataWriter`` with
the settings flow used before, so older output stays readable) without VTK.

Notes
-----
The layout of a compressed array is VTK's (``vtkXMLWriter::WriteBinaryDataInternal``): a header of
UInt64 words ``[nblocks, block_size, last_block_size, csize_0, ..., csize_{nblocks-1}]`` followed
by the compressed blocks; each block holds ``block_size`` bytes of the raw array except the last,
which holds ``last_block_size`` bytes (0 means the last block is full). An uncompressed array is
one UInt64 byte count followed by the bytes. ``offset`` attributes count from the byte after the
``_`` that opens the appended data. The ``offsets`` array of a cell array stores the end of each
cell (``offsets[1:]`` of the CSR offsets; the leading 0 is implicit), as in file version 1.0.

A file of at least 16 MiB of arrays (a snapshot of ~2e5 points) is written while it is
compressed: after room for the longest XML head it can have, each array as soon as its blocks
are made, its pages handed to the disk every 8 MiB (Linux's ``sync_file_range``, which does
not wait); then the head, padded with blanks before the ``_`` (VTK's parser and
:func:`read_vtp` skip blanks there). The disk then writes while the rest is compressed: a
curve file of 1e6 points is written and synced in ~0.3 s instead of ~0.42 s here, and no
more than one array's blocks are held in memory.

References
----------
VTK File Formats, "XML File Formats" (https://docs.vtk.org, "VTK File Formats"); VTK's
``vtkXMLWriter.cxx`` and ``vtkXMLDataParser.cxx`` for the compressed layout. LZ4 block format:
https://github.com/lz4/lz4/blob/dev/doc/lz4_Block_format.md.
"""

from __future__ import annotations

import functools
import os
import struct
import sys
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple
from xml.etree import ElementTree as ET
from xml.sax.saxutils import quoteattr

import numpy as np
import numpy.typing as npt

from flow.io.atomic import linux_libc

if TYPE_CHECKING:
    from concurrent.futures import ThreadPoolExecutor

__all__ = [
    "COMPRESSIONS",
    "DEFAULT_COMPRESSION",
    "Lines",
    "PolyData",
    "VtpFormatError",
    "check_lines",
    "read_vtp",
    "write_vtp",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
FieldValue = float | int | str | npt.NDArray[Any]

#: Compression names accepted by :func:`write_vtp`.
COMPRESSIONS = ("none", "zlib", "lz4")
#: The default: LZ4 costs little more than no compression and writes ~20 % less (see
#: ``python -m flow.io.bench``); ParaView 5.11 reads it (tests/test_paraview.py).
DEFAULT_COMPRESSION = "lz4"
#: Uncompressed bytes per compressed block, VTK's default (``vtkXMLWriter::BlockSize``).
BLOCK_SIZE = 32768
#: zlib level used when none is given: zlib's own default.
ZLIB_LEVEL = 6

_VTK_TYPE = {
    np.dtype(np.int8): "Int8",
    np.dtype(np.uint8): "UInt8",
    np.dtype(np.int16): "Int16",
    np.dtype(np.uint16): "UInt16",
    np.dtype(np.int32): "Int32",
    np.dtype(np.uint32): "UInt32",
    np.dtype(np.int64): "Int64",
    np.dtype(np.uint64): "UInt64",
    np.dtype(np.float32): "Float32",
    np.dtype(np.float64): "Float64",
}
_NUMPY_TYPE = {name: dtype for dtype, name in _VTK_TYPE.items()}
_COMPRESSOR_NAME = {"zlib": "vtkZLibDataCompressor", "lz4": "vtkLZ4DataCompressor"}
_COMPRESSION_OF = {name: key for key, name in _COMPRESSOR_NAME.items()}
#: Array names VTK gives a meaning of its own; written from the ``time`` argument only.
TIME_FIELD = "TimeValue"


class VtpFormatError(ValueError):
    """A file that is not a VTK XML PolyData file this module can read; the message says why."""


class Lines(NamedTuple):
    """Line cells in CSR form.

    Attributes
    ----------
    connectivity : ndarray of shape (K,), int64
        Point ids of all cells, cell after cell.
    offsets : ndarray of shape (C + 1,), int64
        Cell ``j`` has the ids ``connectivity[offsets[j]:offsets[j + 1]]``; ``offsets[0] = 0``,
        ``offsets[-1] = K``.
    """

    connectivity: IntArray
    offsets: IntArray


@dataclass(frozen=True)
class PolyData:
    """The content of a ``.vtp`` file as read by :func:`read_vtp`.

    Attributes
    ----------
    points : ndarray of shape (M, 3)
        Point coordinates, dtype as stored (float64 for flow's files).
    lines : Lines
        The line cells (C of them).
    point_data : dict of str to ndarray of shape (M,) or (M, k)
    cell_data : dict of str to ndarray of shape (C,) or (C, k)
    field_data : dict of str to ndarray of shape (n,) or (n, k), or list of str
        In file order; string arrays are lists of ``str``.
    """

    points: npt.NDArray[Any]
    lines: Lines
    point_data: dict[str, npt.NDArray[Any]]
    cell_data: dict[str, npt.NDArray[Any]]
    field_data: dict[str, npt.NDArray[Any] | list[str]]


# --------------------------------------------------------------------------- compressors


def _lz4_block() -> Any:
    try:
        import lz4.block
    except ImportError:  # pragma: no cover - lz4 is a dependency of flow
        raise ImportError(
            "compression 'lz4' needs the 'lz4' package (pip install lz4); "
            "or choose compression 'none' or 'zlib'"
        ) from None
    return lz4.block


#: LZ4's shortest input that it may compress (``LZ4_minLength``, MFLIMIT + 1): below it a
#: block is its literals alone.
_LZ4_MIN_LENGTH = 13


def _compressor(compression: str, level: int | None) -> Callable[[memoryview], bytes] | None:
    if compression == "none":
        return None
    if compression == "zlib":
        zlevel = ZLIB_LEVEL if level is None else level
        if not -1 <= zlevel <= 9:
            raise ValueError(f"zlib compression level {level!r}: must be in -1..9")
        return lambda block: zlib.compress(block, zlevel)
    if compression == "lz4":
        block_api = _lz4_block()
        # 'fast' with acceleration a >= 1 trades ratio for speed; a = 1 is LZ4's default.
        acceleration = 1 if level is None else level
        if acceleration < 1:
            raise ValueError(f"lz4 acceleration {level!r}: must be >= 1")
        compress = block_api.compress

        def lz4_block(block: memoryview) -> bytes:
            if len(block) < _LZ4_MIN_LENGTH:
                # LZ4 writes so short an input as one run of literals: the same bytes, without
                # a C call that releases and retakes the GIL (the field data of every file).
                return bytes((len(block) << 4,)) + block
            return compress(block, mode="fast", acceleration=acceleration, store_size=False)

        return lz4_block
    raise ValueError(
        f"compression {compression!r}: must be one of {', '.join(map(repr, COMPRESSIONS))}"
    )


def _decompressor(
    compression: str,
) -> tuple[Callable[[bytes, int], bytes], tuple[type[Exception], ...]]:
    """The block decompressor and the exceptions by which it says a block is corrupt."""
    if compression == "zlib":
        return (lambda block, size: zlib.decompress(block, bufsize=max(size, 1))), (zlib.error,)
    block_api = _lz4_block()
    return (
        lambda block, size: block_api.decompress(block, uncompressed_size=size)
    ), (block_api.LZ4BlockError,)


# --------------------------------------------------------------------------- writing


#: Attribute values are few and repeat from snapshot to snapshot: quote each once.
_quoted = functools.lru_cache(maxsize=4096)(quoteattr)
_BIG_ENDIAN_HOST = sys.byteorder == "big"


def _raw_bytes(a: npt.NDArray[Any]) -> memoryview:
    """The bytes of ``a`` in C order and little-endian, without a copy when it already is."""
    order = a.dtype.byteorder
    if not a.flags.c_contiguous or order == ">" or (order == "=" and _BIG_ENDIAN_HOST):
        a = np.ascontiguousarray(a, dtype=a.dtype.newbyteorder("<"))
    return memoryview(a.reshape(-1)).cast("B")


_ONE_BLOCK = struct.Struct("<4Q")
#: An array of at least this many blocks is compressed by a pool of threads (LZ4 and zlib
#: release the GIL while they compress); the blocks and so the file are the same.
_POOL_BLOCKS = 64
_pool: tuple[int, ThreadPoolExecutor] | None = None


def _block_pool() -> ThreadPoolExecutor:
    """This process's compression threads, one per core (made afresh after a fork)."""
    from concurrent.futures import ThreadPoolExecutor

    global _pool
    if _pool is None or _pool[0] != os.getpid():
        _pool = (os.getpid(), ThreadPoolExecutor(max_workers=os.cpu_count() or 1,
                                                 thread_name_prefix="flow-vtp"))
    return _pool[1]
#: Below this many appended bytes a file is joined in memory and written in one call.
_JOIN_BYTES = 1 << 20
#: A file of at least this many bytes of arrays is written while it is compressed (each
#: array as soon as its blocks are), after room for its XML head (see :class:`_Sink`).
_STREAM_BYTES = 16 << 20
#: A large file's pages are sent to the disk every this many bytes written.
_WRITEBACK_BYTES = 8 << 20


@functools.lru_cache(maxsize=4096)
def _data_array_start(indent: str, name: str, dtype: np.dtype, components: int,
                      tuples: int) -> str:
    """The ``<DataArray`` element up to its offset value (the same from file to file)."""
    attrs = f"type=\"{_VTK_TYPE[dtype.newbyteorder('=')]}\" Name={_quoted(name)}"
    if components:
        attrs += f' NumberOfComponents="{components}"'
    if tuples >= 0:
        attrs += f' NumberOfTuples="{tuples}"'
    return f'{indent}<DataArray {attrs} format="appended" offset="'


class _Appended:
    """Collect the appended data of a file and the XML elements that point into it.

    With a ``sink``, each array goes to the file as soon as its blocks are made (see
    :class:`_Sink`) instead of being kept for one write at the end.
    """

    def __init__(self, compress: Callable[[memoryview], bytes] | None, block_size: int,
                 sink: _Sink | None = None) -> None:
        self.compress = compress
        self.block_size = block_size
        self.chunks: list[memoryview | bytes] = []
        self.offset = 0
        self.sink = sink

    def _emit(self, *parts: memoryview | bytes) -> None:
        if self.sink is None:
            self.chunks += parts
        else:
            self.sink.write(parts)

    def add(self, data: memoryview | bytes | npt.NDArray[Any]) -> int:
        """Append one array's header and (compressed) blocks; return its ``offset`` attribute."""
        if isinstance(data, np.ndarray):
            data = _raw_bytes(data)
        start = self.offset
        n = len(data)
        if self.compress is None:
            self._emit(struct.pack("<Q", n), data)
            self.offset += 8 + n
            return start
        size = self.block_size
        if 0 < n <= size:  # one block (every array of a curve of up to 4096 points)
            block = self.compress(data)
            self._emit(_ONE_BLOCK.pack(1, size, n % size, len(block)), block)
            self.offset += 32 + len(block)
            return start
        view = memoryview(data)
        compress = self.compress
        cores = os.cpu_count() or 1
        if n >= _POOL_BLOCKS * size and cores > 1:
            # A few runs of consecutive blocks per thread: one task per block would cost
            # more in the pool's locks than LZ4 spends on it (~30 us for 32 KiB).
            starts = range(0, n, size)
            step = -(-len(starts) // (4 * cores))
            runs = [starts[i : i + step] for i in range(0, len(starts), step)]
            blocks = [block for run in _block_pool().map(
                lambda run: [compress(view[k : k + size]) for k in run], runs) for block in run]
        else:
            blocks = [compress(view[k : k + size]) for k in range(0, n, size)]
        lengths = [len(b) for b in blocks]
        self._emit(struct.pack(f"<{3 + len(blocks)}Q", len(blocks), size, n % size, *lengths),
                   *blocks)
        self.offset += 8 * (3 + len(blocks)) + sum(lengths)
        return start

    def data_array(
        self, name: str, a: npt.NDArray[Any], indent: str, *, tuples: bool = False
    ) -> str:
        """``<DataArray .../>`` for a numeric array of shape (n,) or (n, k)."""
        start = _data_array_start(indent, name, a.dtype, a.shape[1] if a.ndim == 2 else 0,
                                  a.shape[0] if tuples else -1)
        return f'{start}{self.add(a)}"/>\n'

    def string_array(self, name: str, values: list[str], indent: str) -> str:
        """``<Array type="String" .../>``: each value in UTF-8 followed by a NUL byte (VTK's)."""
        data = b"".join(v.encode("utf-8") + b"\0" for v in values)
        return (
            f'{indent}<Array type="String" Name={_quoted(name)} '
            f'NumberOfTuples="{len(values)}" format="appended" offset="{self.add(data)}"/>\n'
        )


class _Widest(_Appended):
    """Every offset as long as one can be (20 digits: UInt64): the longest the XML can get."""

    def __init__(self) -> None:
        super().__init__(None, 1)

    def add(self, data: memoryview | bytes | npt.NDArray[Any]) -> int:
        return 10**20 - 1


class _Sink:
    """The appended data of a large file, written as it is made; its pages are sent to the disk
    every :data:`_WRITEBACK_BYTES` (Linux's ``sync_file_range``, which starts the writeback
    and does not wait for it), so the disk writes while the next arrays are compressed and
    the sync that makes the file durable finds little left to write."""

    def __init__(self, f: Any, start: int) -> None:
        self.f = f
        self.written = self.sent = start
        self.writeback = _writeback()

    def write(self, parts: tuple[memoryview | bytes, ...]) -> None:
        self.f.writelines(parts)
        self.written += sum(len(p) for p in parts)
        if self.writeback is not None and self.written - self.sent >= _WRITEBACK_BYTES:
            self.f.flush()
            self.writeback(self.f.fileno(), self.sent, self.written - self.sent)
            self.sent = self.written


@functools.cache
def _writeback() -> Callable[[int, int, int], int] | None:
    """``sync_file_range(fd, offset, nbytes, SYNC_FILE_RANGE_WRITE)``, or None off Linux."""
    function = linux_libc("sync_file_range")
    if function is None:
        return None
    import ctypes  # loaded already by linux_libc

    function.argtypes = (ctypes.c_int, ctypes.c_int64, ctypes.c_int64, ctypes.c_uint)
    function.restype = ctypes.c_int
    start_writeback = 2  # SYNC_FILE_RANGE_WRITE: start writing the dirty pages, do not wait

    def send(fd: int, offset: int, nbytes: int) -> int:
        # A hint: a failure (a file system without it) leaves the pages to the later sync.
        return function(fd, offset, nbytes, start_writeback)

    return send


def _numeric(where: str, value: Any, rows: int) -> npt.NDArray[Any]:
    """A point or cell array: shape (rows,) for scalars or (rows, 3) for vectors."""
    a = np.asarray(value)
    if a.dtype.kind == "b":
        raise TypeError(f"{where}: booleans are not stored; pass an int8 or int64 array")
    if a.dtype.newbyteorder("=") not in _VTK_TYPE:
        raise ValueError(f"{where}: dtype {a.dtype}: must be an integer or float array")
    if a.shape not in ((rows,), (rows, 3)):
        # ParaView treats 2-component arrays as neither scalars nor vectors (no glyphs).
        raise ValueError(
            f"{where}: shape {a.shape}: must be ({rows},) or ({rows}, 3)"
            + ("; pad 2D vectors with z = 0" if a.shape == (rows, 2) else "")
        )
    return a


def _field_value(name: str, value: Any) -> npt.NDArray[Any] | list[str]:
    where = f"field_data[{name!r}]"
    if isinstance(value, str | np.str_):
        if "\0" in value:
            raise ValueError(f"{where} = {value!r}: must not contain a NUL character")
        return [str(value)]
    if isinstance(value, bool | np.bool_):
        raise TypeError(f"{where} = {value!r}: booleans are not stored; pass an int")
    if isinstance(value, int | np.integer):
        return np.array([value], dtype=np.int64)
    if isinstance(value, float | np.floating):
        return np.array([value], dtype=np.float64)
    a = np.asarray(value)
    if a.ndim == 1 and a.dtype.kind in "iuf":
        return a.astype(np.float64)
    raise ValueError(
        f"{where}: {type(value).__name__} of shape {np.shape(value)}: "
        "must be an int, a float, a str or a 1D numeric array"
    )


#: ``Lines`` that :func:`check_lines` accepted, by identity, with the number of points they
#: were checked for: a series writes the same cells snapshot after snapshot. Only ``Lines``
#: of read-only arrays that own their data are kept (they cannot change afterwards).
_ACCEPTED: dict[int, tuple[Lines, int]] = {}


def check_lines(lines: tuple[Any, Any], n_points: int) -> Lines:
    """Validate ``(connectivity, offsets)`` for ``n_points`` points; return them as int64.

    Raises
    ------
    ValueError
        Wrong shapes, offsets that do not start at 0, decrease or do not end at ``len(connectivity)``,
        or a point id outside ``0..n_points-1``.
    """
    accepted = _ACCEPTED.get(id(lines))
    if accepted is not None and accepted[0] is lines and accepted[1] == n_points:
        return lines
    if not isinstance(lines, tuple | list) or len(lines) != 2:
        raise ValueError(f"lines: {type(lines).__name__}: must be a pair (connectivity, offsets)")
    connectivity, offsets = lines
    conn = np.asarray(connectivity)
    off = np.asarray(offsets)
    for what, a in (("connectivity", conn), ("offsets", off)):
        if a.ndim != 1 or (a.dtype.kind not in "iu" and a.size):
            raise ValueError(
                f"lines {what}: shape {a.shape}, dtype {a.dtype}: must be a 1D integer array"
            )
    conn = conn.astype(np.int64, copy=False)
    off = off.astype(np.int64, copy=False)
    if off.size == 0 or off[0] != 0 or off[-1] != conn.size or np.any(np.diff(off) < 0):
        raise ValueError(
            f"lines offsets {off.tolist() if off.size <= 8 else off}: must start at 0, never "
            f"decrease and end at len(connectivity) = {conn.size} (CSR offsets, one more than cells)"
        )
    if conn.size and (conn.min() < 0 or conn.max() >= n_points):
        raise ValueError(
            f"lines connectivity: point ids in [{conn.min()}, {conn.max()}]: "
            f"must be in [0, {n_points - 1}] for {n_points} points"
        )
    if (isinstance(lines, Lines) and conn is lines.connectivity and off is lines.offsets
            and not (conn.flags.writeable or off.flags.writeable)
            and conn.base is None and off.base is None):
        if len(_ACCEPTED) >= 16:
            _ACCEPTED.clear()
        _ACCEPTED[id(lines)] = (lines, n_points)
        return lines
    return Lines(conn, off)


def write_vtp(
    path: str | os.PathLike[str],
    points: FloatArray,
    lines: tuple[Any, Any] | None = None,
    *,
    point_data: Mapping[str, npt.NDArray[Any]] | None = None,
    cell_data: Mapping[str, npt.NDArray[Any]] | None = None,
    field_data: Mapping[str, FieldValue] | None = None,
    time: float | None = None,
    compression: str = DEFAULT_COMPRESSION,
    level: int | None = None,
    block_size: int = BLOCK_SIZE,
    polys: tuple[Any, Any] | None = None,
) -> int:
    """Write one VTK XML PolyData file; return its size in bytes.

    The file is written in place (opened, written, closed; not synced): for a crash-safe
    replacement write to a temporary name and rename, as :class:`flow.io.SeriesWriter` does.

    Parameters
    ----------
    path : path-like
        The ``.vtp`` file to create or overwrite.
    points : ndarray of shape (M, 3), float64
        Point coordinates (stored as they are: bit-exact).
    lines : (connectivity, offsets), optional
        Line cells, see :class:`Lines`: ``connectivity`` (K,) point ids, ``offsets`` (C + 1,)
        CSR offsets starting at 0. A polyline is closed by repeating its first id at its end.
        Default: no cells.
    point_data : mapping of str to ndarray of shape (M,) or (M, 3), optional
        Integer or float arrays, dtypes kept.
    cell_data : mapping of str to ndarray of shape (C,) or (C, 3), optional
        Integer or float arrays, one row per line cell, dtypes kept.
    field_data : mapping of str to int, float, str or 1D array, optional
        Scalars become 1-tuple Int64, Float64 or String arrays; 1D numeric arrays become
        Float64 arrays. The name ``TimeValue`` is reserved (see ``time``).
    time : float, optional
        Written first in the field data as the Float64 array ``TimeValue``, which VTK's XML
        readers (ParaView's file-series reader) report as the time of the file.
    compression : {"lz4", "zlib", "none"}, default :data:`DEFAULT_COMPRESSION`
    level : int, optional
        zlib level 0-9 (default 6), or LZ4 acceleration >= 1 (default 1, larger is faster).
    block_size : int, default 32768
        Uncompressed bytes per compressed block.
    polys : (connectivity, offsets), optional
        Polygon cells (e.g. the triangles of a surface patch), CSR style as ``lines``; cell
        data rows are the line cells first, then the polygons (VTK's order).

    Raises
    ------
    ValueError, TypeError
        Arrays of the wrong shape or dtype (the message names the array), invalid lines,
        a reserved name, an unknown compression.
    OSError
        The file cannot be written.
    """
    compress = _compressor(compression, level)
    if not isinstance(block_size, int | np.integer) or block_size < 1:
        raise ValueError(f"block_size {block_size!r}: must be a positive int")
    xyz = np.asarray(points)
    if xyz.ndim != 2 or xyz.shape[1] != 3 or xyz.dtype != np.float64:
        raise ValueError(f"points: shape {xyz.shape}, dtype {xyz.dtype}: must be (M, 3) float64")
    m = xyz.shape[0]
    cells = (
        Lines(np.empty(0, np.int64), np.zeros(1, np.int64))
        if lines is None
        else check_lines(lines, m)
    )
    faces = (
        Lines(np.empty(0, np.int64), np.zeros(1, np.int64))
        if polys is None
        else check_lines(polys, m)
    )
    n_lines = cells.offsets.size - 1
    n_polys = faces.offsets.size - 1
    c = n_lines + n_polys
    pdata = {k: _numeric(f"point_data[{k!r}]", v, m) for k, v in (point_data or {}).items()}
    cdata = {k: _numeric(f"cell_data[{k!r}]", v, c) for k, v in (cell_data or {}).items()}
    fdata: dict[str, npt.NDArray[Any] | list[str]] = {}
    if time is not None:
        fdata[TIME_FIELD] = np.array([float(time)], dtype=np.float64)
    for k, v in (field_data or {}).items():
        if k == TIME_FIELD:
            raise ValueError(f"field_data[{k!r}]: reserved, written from the time argument")
        fdata[k] = _field_value(k, v)
    for what, names in (("point_data", pdata), ("cell_data", cdata), ("field_data", fdata)):
        for k in names:
            if not isinstance(k, str) or not k:
                raise ValueError(f"{what} name {k!r}: must be a non-empty str")

    compressor = f" compressor={_quoted(_COMPRESSOR_NAME[compression])}" if compress else ""

    def head(out: _Appended) -> bytes:
        """The XML up to the ``_`` that opens the appended data; ``out`` takes the arrays in
        the order of the file."""
        xml = [
            ('<?xml version="1.0"?>\n'
            f'<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" '
            f'header_type="UInt64"{compressor}>\n'
            "  <PolyData>\n")
        ]
        if fdata:
            xml.append("    <FieldData>\n")
            for k, v in fdata.items():
                xml.append(
                    out.string_array(k, v, " " * 6)
                    if isinstance(v, list)
                    else out.data_array(k, v, " " * 6, tuples=True)
                )
            xml.append("    </FieldData>\n")
        xml.append(
            f'    <Piece NumberOfPoints="{m}" NumberOfVerts="0" NumberOfLines="{n_lines}" '
            f'NumberOfStrips="0" NumberOfPolys="{n_polys}">\n'
        )
        for tag, data in (("PointData", pdata), ("CellData", cdata)):
            xml.append(f"      <{tag}>\n")
            xml.extend(out.data_array(k, v, " " * 8) for k, v in data.items())
            xml.append(f"      </{tag}>\n")
        xml.append("      <Points>\n")
        xml.append(out.data_array("Points", xyz, " " * 8))
        xml.append("      </Points>\n      <Lines>\n")
        xml.append(out.data_array("connectivity", cells.connectivity, " " * 8))
        xml.append(out.data_array("offsets", cells.offsets[1:], " " * 8))
        xml.append("      </Lines>\n")
        if n_polys:
            xml.append("      <Polys>\n")
            xml.append(out.data_array("connectivity", faces.connectivity, " " * 8))
            xml.append(out.data_array("offsets", faces.offsets[1:], " " * 8))
            xml.append("      </Polys>\n")
        xml.append(
            "    </Piece>\n  </PolyData>\n"
            '  <AppendedData encoding="raw">\n   _'
        )
        return "".join(xml).encode("utf-8")

    tail = b"\n  </AppendedData>\n</VTKFile>\n"
    arrays = (xyz, cells.connectivity, cells.offsets, faces.connectivity, faces.offsets,
              *pdata.values(), *cdata.values())
    if sum(a.nbytes for a in arrays) >= _STREAM_BYTES:
        with open(path, "wb") as f:
            if f.seekable():
                # The arrays from the byte after room for the longest head this file can
                # have, as they are compressed; then the head, padded with blanks before
                # its ``_`` (readers skip blanks there: VTK's vtkXMLDataParser, read_vtp).
                room = len(head(_Widest()))
                f.seek(room)
                out = _Appended(compress, int(block_size), _Sink(f, room))
                text = head(out)
                f.write(tail)
                f.seek(0)
                f.write(text[:-1] + b" " * (room - len(text)) + b"_")
                return room + out.offset + len(tail)
            out = _Appended(compress, int(block_size))  # a pipe: in order, at the end
            text = head(out)
            return _write_in_order(f, text, out, tail)
    out = _Appended(compress, int(block_size))
    text = head(out)
    with open(path, "wb") as f:
        return _write_in_order(f, text, out, tail)


def _write_in_order(f: Any, text: bytes, out: _Appended, tail: bytes) -> int:
    """Write a head, its collected appended data and the tail; return the bytes written."""
    if out.offset < _JOIN_BYTES:  # one write call for a small file
        f.write(b"".join([text, *out.chunks, tail]))
    else:  # no copy of a large one
        f.write(text)
        f.writelines(out.chunks)
        f.write(tail)
    return len(text) + out.offset + len(tail)


# --------------------------------------------------------------------------- reading


class _Reader:
    """Decode the arrays of one file's appended data."""

    def __init__(
        self, data: bytes, start: int, end: int, header: str, byte_order: str, compression: str
    ) -> None:
        self.data = memoryview(data)
        self.start = start
        self.end = end
        self.header = np.dtype(header).newbyteorder(byte_order)
        self.byte_order = byte_order
        self.decompress, self.corrupt = (
            (None, ()) if compression == "none" else _decompressor(compression)
        )

    def _words(self, at: int, count: int) -> tuple[npt.NDArray[np.uint64], int]:
        size = count * self.header.itemsize
        if at < self.start or at + size > self.end:
            raise VtpFormatError("an array header lies outside the appended data")
        words = np.frombuffer(self.data[at : at + size], dtype=self.header).astype(np.uint64)
        return words, at + size

    def raw(self, offset: int) -> bytes | memoryview:
        """The uncompressed bytes of the array at ``offset`` in the appended data."""
        at = self.start + offset
        if self.decompress is None:
            (n,), at = self._words(at, 1)
            if at + int(n) > self.end:
                raise VtpFormatError("an array runs past the end of the appended data")
            return self.data[at : at + int(n)]
        (count, block_size, last), at = self._words(at, 3)
        sizes, at = self._words(at, int(count))
        if at + int(sizes.sum()) > self.end:
            raise VtpFormatError("an array runs past the end of the appended data")
        parts = []
        for k, csize in enumerate(sizes.tolist()):
            size = int(last) if (k == count - 1 and last) else int(block_size)
            try:
                part = self.decompress(self.data[at : at + csize], size)
            except self.corrupt as exc:
                raise VtpFormatError(f"a compressed block does not decompress: {exc}") from None
            if len(part) != size:
                raise VtpFormatError("a compressed block has the wrong uncompressed size")
            parts.append(part)
            at += csize
        return b"".join(parts)

    def array(self, element: ET.Element, rows: int | None) -> npt.NDArray[Any] | list[str]:
        """The array an XML element describes; ``rows`` tuples (None: its NumberOfTuples)."""
        name = element.get("Name", "")
        if element.get("format") != "appended":
            raise VtpFormatError(
                f"array {name!r}: format {element.get('format')!r}: only 'appended' is read"
            )
        try:
            offset = int(element.get("offset", ""))
            components = int(element.get("NumberOfComponents", "1"))
            if rows is None:
                rows = int(element.get("NumberOfTuples", ""))
        except ValueError:
            raise VtpFormatError(f"array {name!r}: bad offset or size attributes") from None
        raw = self.raw(offset)
        kind = element.get("type", "")
        if kind == "String":
            values = bytes(raw).split(b"\0")
            if values and values[-1] == b"":
                values.pop()
            if len(values) != rows * components:
                raise VtpFormatError(
                    f"array {name!r}: {len(values)} strings, expected {rows * components}"
                )
            return [v.decode("utf-8") for v in values]
        if kind not in _NUMPY_TYPE:
            raise VtpFormatError(f"array {name!r}: type {kind!r} is not supported")
        dtype = _NUMPY_TYPE[kind].newbyteorder(self.byte_order)
        if len(raw) != rows * components * dtype.itemsize:
            raise VtpFormatError(
                f"array {name!r}: {len(raw)} bytes, expected {rows} x {components} {kind}"
            )
        a = np.frombuffer(raw, dtype=dtype).astype(dtype.newbyteorder("="))
        return a if components == 1 else a.reshape(rows, components)


def _element(parent: ET.Element, path: str) -> ET.Element:
    found = parent.find(path)
    if found is None:
        raise VtpFormatError(f"no <{path}> element")
    return found


def read_vtp(path: str | os.PathLike[str]) -> PolyData:
    """Read a ``.vtp`` file with appended raw data (as written by :func:`write_vtp`).

    Reads header types UInt32 and UInt64, compressions none, zlib and LZ4, and one piece
    whose cells are all ``Lines`` (empty ``Verts``, ``Strips``, ``Polys`` are allowed).

    Raises
    ------
    VtpFormatError
        The file is empty, truncated, not such a VTK file, or uses a feature not read here.
    OSError
        The file cannot be read.
    """
    with open(path, "rb") as f:
        data = f.read()
    if not data:
        raise VtpFormatError("empty file")
    if not data[:256].lstrip().startswith((b"<?xml", b"<VTKFile")):
        raise VtpFormatError("not an XML file")
    if not data[-256:].rstrip().endswith(b"</VTKFile>"):
        raise VtpFormatError("truncated (no closing </VTKFile>)")
    tag = data.find(b"<AppendedData")
    close = data.find(b">", tag)
    underscore = data.find(b"_", close)
    end = data.rfind(b"</AppendedData>")
    if min(tag, close, underscore, end) < 0 or end < underscore:
        raise VtpFormatError("no appended data section")
    try:
        root = ET.fromstring(data[: close + 1] + b"</AppendedData></VTKFile>")
    except ET.ParseError as exc:
        raise VtpFormatError(f"the XML header does not parse: {exc}") from None
    if root.tag != "VTKFile" or root.get("type") != "PolyData":
        raise VtpFormatError(f"not a PolyData file (type {root.get('type')!r})")
    appended = _element(root, "AppendedData")
    if appended.get("encoding") != "raw":
        raise VtpFormatError(f"appended data encoding {appended.get('encoding')!r}: only 'raw'")
    header = {"UInt32": "u4", "UInt64": "u8"}.get(
        root.get("header_type", "UInt32")
    )
    if header is None:
        raise VtpFormatError(f"header_type {root.get('header_type')!r}: must be UInt32 or UInt64")
    compressor = root.get("compressor")
    compression = "none" if compressor is None else _COMPRESSION_OF.get(compressor)
    if compression is None:
        raise VtpFormatError(f"compressor {compressor!r} is not supported")
    byte_order = {"LittleEndian": "<", "BigEndian": ">"}.get(root.get("byte_order", ""))
    if byte_order is None:
        raise VtpFormatError(f"byte_order {root.get('byte_order')!r}")
    reader = _Reader(data, underscore + 1, end, header, byte_order, compression)

    poly = _element(root, "PolyData")
    pieces = poly.findall("Piece")
    if len(pieces) != 1:
        raise VtpFormatError(f"{len(pieces)} pieces: exactly one is read")
    piece = pieces[0]
    try:
        m = int(piece.get("NumberOfPoints", "0"))
        c = int(piece.get("NumberOfLines", "0"))
        others = sum(int(piece.get(f"NumberOf{k}", "0")) for k in ("Verts", "Strips", "Polys"))
    except ValueError:
        raise VtpFormatError("bad NumberOf... attributes on <Piece>") from None
    if others:
        raise VtpFormatError("has vertex, strip or polygon cells: only line cells are read")

    field_data: dict[str, npt.NDArray[Any] | list[str]] = {}
    fd = poly.find("FieldData")
    if fd is not None:
        for element in fd:
            field_data[element.get("Name", "")] = reader.array(element, None)
    point_data = {e.get("Name", ""): reader.array(e, m) for e in piece.findall("PointData/*")}
    cell_data = {e.get("Name", ""): reader.array(e, c) for e in piece.findall("CellData/*")}
    points_element = _element(piece, "Points/DataArray")
    points = reader.array(points_element, m)
    if m == 0:
        points = np.asarray(points).reshape(0, 3)
    if c:
        lines = _element(piece, "Lines")
        arrays = {e.get("Name"): e for e in lines.findall("DataArray")}
        if "connectivity" not in arrays or "offsets" not in arrays:
            raise VtpFormatError("<Lines> without connectivity or offsets")
        ends = np.asarray(reader.array(arrays["offsets"], c)).astype(np.int64)
        conn_element = arrays["connectivity"]
        conn_rows = int(ends[-1]) if ends.size else 0
        conn = np.asarray(reader.array(conn_element, conn_rows)).astype(np.int64)
        offsets = np.concatenate([[0], ends]).astype(np.int64)
        try:
            cells = check_lines((conn, offsets), m)
        except ValueError as exc:
            raise VtpFormatError(str(exc)) from None
    else:
        cells = Lines(np.empty(0, np.int64), np.zeros(1, np.int64))
    return PolyData(
        points=np.asarray(points),
        lines=cells,
        point_data=point_data,  # type: ignore[arg-type]
        cell_data=cell_data,  # type: ignore[arg-type]
        field_data=field_data,
    )
