"""flow.io: the VTP writer, the VTP/PVD series, the CSV tables, the run record, atomic replacement."""

from __future__ import annotations

import gc
import json
import os
import signal
import subprocess
import sys
import textwrap
import time as clock
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import pyvista as pv
from vtkmodules.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray, vtk_to_numpy
from vtkmodules.vtkCommonCore import VTK_DOUBLE, vtkPoints, vtkStringArray
from vtkmodules.vtkCommonDataModel import VTK_LINE, VTK_POLY_LINE, vtkCellArray, vtkPolyData
from vtkmodules.vtkIOXML import vtkXMLPolyDataReader, vtkXMLPolyDataWriter

import flow.io.series
import flow.io.vtp
from flow.errors import FlowError
from flow.io import (
    COMPRESSIONS,
    HistoryWriter,
    Lines,
    SeriesError,
    SeriesWriter,
    atomic_write_bytes,
    atomic_write_text,
    curve_lines,
    edge_lines,
    read_history,
    read_run_record,
    read_series,
    read_vtp,
    write_run_record,
    write_vtp,
)
from flow.io.bench import bench_snapshots
from flow.io.vtp import VtpFormatError

N = 12
# Times whose decimal forms are not short: they must still round-trip through the PVD exactly.
TIMES = [0.0, 0.1, 0.1 + 0.2, 1.0 / 3.0]
REPO = Path(__file__).resolve().parents[1]


def snapshot(i: int) -> dict:
    """Snapshot ``i`` of a shrinking, slightly irregular circle with the arrays a run writes."""
    rng = np.random.default_rng(100 + i)
    theta = np.sort(rng.uniform(0.0, 2.0 * np.pi, N))
    radius = 1.0 - 0.1 * i
    x = radius * np.column_stack([np.cos(theta), np.sin(theta)])
    normal = np.column_stack([np.cos(theta), np.sin(theta), np.zeros(N)])
    return {
        "time": TIMES[i],
        "step": 7 * i,
        "x": x,
        "point_data": {
            "curvature": 1.0 / radius + rng.normal(0.0, 1e-3, N),
            "normal": normal,
            "tangential_velocity": rng.normal(size=N),
        },
        "field_data": {
            "length": 2.0 * np.pi * radius,
            "area": np.pi * radius**2,
            "n": N,
            "law": "curve-shortening",
            "r": rng.uniform(0.4, 0.6, N),  # a 1D array in field data
        },
    }


def write_one(writer: SeriesWriter, i: int) -> Path:
    s = snapshot(i)
    return writer.write(
        s["time"], s["step"], s["x"], point_data=s["point_data"], field_data=s["field_data"]
    )


def write_snapshots(directory: Path, count: int = len(TIMES), **kwargs) -> SeriesWriter:
    """A closed writer holding snapshots 0..count-1 of one closed curve."""
    with SeriesWriter(directory, **kwargs) as writer:
        for i in range(count):
            write_one(writer, i)
    return writer


@pytest.fixture
def case(tmp_path: Path) -> Path:
    """A case directory with a series of len(TIMES) snapshots in ``output/``."""
    write_snapshots(tmp_path / "output")
    return tmp_path


class FakeClock:
    """A wall clock the test moves by hand (no timed tests)."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def vtk_read(path: Path):
    reader = vtkXMLPolyDataReader()
    reader.SetFileName(str(path))
    reader.Update()
    return reader.GetOutput()


def pvd_files(pvd: Path) -> list[str]:
    return [d.get("file") for d in ET.parse(pvd).getroot().findall("./Collection/DataSet")]


def cell_ids(poly, j: int) -> list[int]:
    ids = poly.GetCell(j).GetPointIds()
    return [ids.GetId(k) for k in range(ids.GetNumberOfIds())]


# --------------------------------------------------------------------------- the VTP file


def awkward_floats(m: int, seed: int) -> np.ndarray:
    """Floats with random bit patterns plus the special values a text format would mangle."""
    rng = np.random.default_rng(seed)
    bits = rng.integers(0, 2**63, size=m, dtype=np.int64).astype(np.uint64)
    bits[rng.random(m) < 0.5] |= np.uint64(1 << 63)
    a = bits.view(np.float64).copy()
    a[~np.isfinite(a)] = 1.0  # random NaN payloads aside, keep the specials below explicit
    special = [np.nan, np.inf, -np.inf, -0.0, 5e-324, np.finfo(float).max, 0.1 + 0.2]
    a[: len(special)] = special
    return a


def several_curves() -> dict:
    """Three curves in one state: closed (5 points), open (4), closed (6); M = 15."""
    offsets = np.array([0, 5, 9, 15])
    closed = np.array([True, False, True])
    m = offsets[-1]
    rng = np.random.default_rng(7)
    xyz = np.zeros((m, 3))
    xyz[:, :2] = rng.normal(size=(m, 2))
    return {
        "offsets": offsets,
        "closed": closed,
        "ids": np.array([4, 9, 11], dtype=np.int64),
        "x": xyz[:, :2].copy(),
        "xyz": xyz,
        "curvature": awkward_floats(m, 1),
        "normal": rng.normal(size=(m, 3)),
    }


@pytest.mark.parametrize("compression", COMPRESSIONS)
def test_vtp_round_trips_bit_exactly_through_vtk_pyvista_and_read_vtp(tmp_path, compression):
    m = 5000  # the points span several 32 KiB compression blocks
    xyz = awkward_floats(3 * m, 2).reshape(m, 3)
    conn = np.r_[np.arange(3000), 0, np.arange(3000, m)]
    lines = (conn, np.array([0, 3001, m + 1]))
    k = awkward_floats(m, 3)
    vec = awkward_floats(3 * m, 4).reshape(m, 3)
    small = np.arange(m, dtype=np.int8)
    cell = {"curve_id": np.array([2**62 + 1, -3], dtype=np.int64),
            "curve_length": np.array([np.pi, -0.0]),
            "curve_closed": np.array([1, 0], dtype=np.int8),
            "weight": np.array([1.5, 2.5], dtype=np.float32)}
    fields = {"law": "κ-flow, \"quoted\" <tag>", "count": 2**62 + 3, "dt": 0.1 + 0.2,
              "r": awkward_floats(9, 5)}
    path = tmp_path / "snap.vtp"
    size = write_vtp(path, xyz, lines, point_data={"k": k, "normal": vec, "small": small},
                     cell_data=cell, field_data=fields, time=1.0 / 3.0, compression=compression)
    assert size == path.stat().st_size

    # VTK's own reader
    poly = vtk_read(path)
    assert poly.GetNumberOfPoints() == m and poly.GetNumberOfCells() == 2
    assert poly.GetPoints().GetDataType() == VTK_DOUBLE
    assert vtk_to_numpy(poly.GetPoints().GetData()).tobytes() == xyz.tobytes()
    assert [poly.GetCellType(j) for j in range(2)] == [VTK_POLY_LINE, VTK_POLY_LINE]
    assert cell_ids(poly, 0) == [*range(3000), 0]
    assert cell_ids(poly, 1) == list(range(3000, m))
    pd = poly.GetPointData()
    assert vtk_to_numpy(pd.GetArray("k")).tobytes() == k.tobytes()
    assert pd.GetArray("normal").GetNumberOfComponents() == 3
    assert vtk_to_numpy(pd.GetArray("normal")).tobytes() == vec.tobytes()
    assert vtk_to_numpy(pd.GetArray("small")).dtype == np.int8
    np.testing.assert_array_equal(vtk_to_numpy(pd.GetArray("small")), small)
    cd = poly.GetCellData()
    for name, values in cell.items():
        got = vtk_to_numpy(cd.GetArray(name))
        assert got.dtype == values.dtype, name
        assert got.tobytes() == values.tobytes(), name
    fd = poly.GetFieldData()
    assert fd.GetArray("TimeValue").GetValue(0) == 1.0 / 3.0
    assert fd.GetAbstractArray("law").GetValue(0) == fields["law"]
    assert fd.GetArray("count").GetValue(0) == 2**62 + 3
    assert fd.GetArray("count").GetDataTypeSize() == 8
    assert fd.GetArray("dt").GetValue(0) == 0.1 + 0.2
    assert vtk_to_numpy(fd.GetArray("r")).tobytes() == fields["r"].tobytes()

    # pyvista
    mesh = pv.read(path)
    assert mesh.n_cells == 2
    assert np.asarray(mesh.points).tobytes() == xyz.tobytes()
    assert np.asarray(mesh.cell_data["curve_id"]).tolist() == [2**62 + 1, -3]
    assert np.asarray(mesh.point_data["k"]).tobytes() == k.tobytes()
    assert mesh.field_data["TimeValue"].tolist() == [1.0 / 3.0]

    # the module's own reader
    back = read_vtp(path)
    assert back.points.tobytes() == xyz.tobytes()
    np.testing.assert_array_equal(back.lines.connectivity, conn)
    assert back.lines.offsets.tolist() == [0, 3001, m + 1]
    assert back.point_data["k"].tobytes() == k.tobytes()
    assert back.point_data["small"].dtype == np.int8
    for name, values in cell.items():
        assert back.cell_data[name].dtype == values.dtype and (
            back.cell_data[name].tobytes() == values.tobytes()), name
    assert list(back.field_data) == ["TimeValue", *fields]
    assert back.field_data["law"] == [fields["law"]]
    assert back.field_data["count"].tolist() == [2**62 + 3]
    assert back.field_data["r"].tobytes() == fields["r"].tobytes()


def test_big_endian_and_strided_arrays_are_stored_as_their_values(tmp_path):
    rng = np.random.default_rng(8)
    base = rng.normal(size=(20, 6))
    xyz = base[:, ::2]  # a strided view, not contiguous
    k = rng.normal(size=20)
    path = tmp_path / "orders.vtp"
    write_vtp(path, xyz, point_data={"k": k.astype(">f8"), "i": np.arange(20, dtype=">i4"),
                                     "every_other": base[:, 1]})
    back = read_vtp(path)
    np.testing.assert_array_equal(back.points, xyz)
    assert back.point_data["k"].tobytes() == k.tobytes()
    assert back.point_data["i"].tolist() == list(range(20))
    np.testing.assert_array_equal(back.point_data["every_other"], base[:, 1])
    poly = vtk_read(path)
    np.testing.assert_array_equal(vtk_to_numpy(poly.GetPoints().GetData()), xyz)
    np.testing.assert_array_equal(vtk_to_numpy(poly.GetPointData().GetArray("k")), k)


@pytest.mark.parametrize("compression", ["zlib", "lz4"])
def test_compressed_arrays_whose_size_is_a_multiple_of_the_block_size(tmp_path, compression):
    # VTK marks a full last block with last_block_size = 0: a wrong header is misread by VTK.
    xyz = awkward_floats(3 * 64, 6).reshape(64, 3)
    path = tmp_path / "blocks.vtp"
    write_vtp(path, xyz, point_data={"k": awkward_floats(64, 7)}, compression=compression,
              block_size=48)  # points: 1536 bytes = 32 blocks; k: 512 bytes = 10 blocks + 32
    header = path.read_bytes()
    start = header.index(b"_", header.index(b"<AppendedData")) + 1
    words = np.frombuffer(header[start : start + 24], dtype="<u8")  # the first array, k
    assert words.tolist() == [11, 48, 512 % 48]
    poly = vtk_read(path)
    assert vtk_to_numpy(poly.GetPoints().GetData()).tobytes() == xyz.tobytes()
    assert read_vtp(path).points.tobytes() == xyz.tobytes()


@pytest.mark.parametrize("compression", ["zlib", "lz4"])
def test_large_arrays_compressed_by_threads_give_the_same_file(tmp_path, compression,
                                                               monkeypatch):
    # 5000 x 3 doubles in blocks of 1024 bytes: 118 blocks, beyond _POOL_BLOCKS (64), so
    # the points go through the thread pool; the scalar (40 blocks) does not.
    xyz = awkward_floats(3 * 5000, 8).reshape(5000, 3)
    data = {"k": awkward_floats(5000, 9)}
    monkeypatch.setattr(flow.io.vtp, "_pool", None)
    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    write_vtp(tmp_path / "pooled.vtp", xyz, point_data=data, compression=compression,
              block_size=1024)
    assert flow.io.vtp._pool is not None  # the pool was used
    monkeypatch.setattr(flow.io.vtp, "_POOL_BLOCKS", 10**9)
    write_vtp(tmp_path / "serial.vtp", xyz, point_data=data, compression=compression,
              block_size=1024)
    assert (tmp_path / "pooled.vtp").read_bytes() == (tmp_path / "serial.vtp").read_bytes()
    assert vtk_to_numpy(vtk_read(tmp_path / "pooled.vtp").GetPoints().GetData()).tobytes() \
        == xyz.tobytes()


@pytest.mark.parametrize("compression", COMPRESSIONS)
def test_a_large_file_written_while_it_is_compressed_is_the_same_file_but_for_blanks(
        tmp_path, compression, monkeypatch):
    # A file of _STREAM_BYTES or more goes to disk array by array after room for its head;
    # the head is then padded with blanks before the "_" that opens the appended data.
    xyz = awkward_floats(3 * 5000, 10).reshape(5000, 3)
    data = {"k": awkward_floats(5000, 11), "normal": awkward_floats(3 * 5000, 12).reshape(-1, 3)}
    lines = (np.append(np.arange(5000), 0), np.array([0, 5001]))
    fields = {"name": "strange \u00e9 name", "dt": 0.25}
    joined = write_vtp(tmp_path / "joined.vtp", xyz, lines, point_data=data,
                       field_data=fields, time=1.5, compression=compression, block_size=1024)
    monkeypatch.setattr(flow.io.vtp, "_STREAM_BYTES", xyz.nbytes)
    monkeypatch.setattr(flow.io.vtp, "_WRITEBACK_BYTES", 10_000)  # sent to disk meanwhile
    streamed = write_vtp(tmp_path / "streamed.vtp", xyz, lines, point_data=data,
                         field_data=fields, time=1.5, compression=compression, block_size=1024)
    a, b = (tmp_path / "joined.vtp").read_bytes(), (tmp_path / "streamed.vtp").read_bytes()
    assert (joined, streamed) == (len(a), len(b)) and streamed > joined
    tag = b'<AppendedData encoding="raw">\n'
    start = b.index(tag) + len(tag)
    underscore = b.index(b"_", start)
    assert set(b[start:underscore]) == {ord(" ")}
    assert b[:start] + b"   " + b[underscore:] == a
    for path in (tmp_path / "joined.vtp", tmp_path / "streamed.vtp"):
        poly = vtk_read(path)
        assert vtk_to_numpy(poly.GetPoints().GetData()).tobytes() == xyz.tobytes()
        assert vtk_to_numpy(poly.GetPointData().GetArray("normal")).tobytes() \
            == data["normal"].tobytes()
        back = read_vtp(path)
        assert back.points.tobytes() == xyz.tobytes()
        assert back.point_data["k"].tobytes() == data["k"].tobytes()
        assert back.field_data["name"] == ["strange \u00e9 name"]


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no named pipes here")
def test_a_large_file_into_a_pipe_is_written_in_order(tmp_path, monkeypatch):
    # A pipe cannot seek back to the head: the file is collected first, as a small one is.
    import threading

    xyz = awkward_floats(3 * 5000, 13).reshape(5000, 3)
    monkeypatch.setattr(flow.io.vtp, "_STREAM_BYTES", 1000)
    pipe = tmp_path / "pipe"
    os.mkfifo(pipe)
    received = []
    reader = threading.Thread(target=lambda: received.append(pipe.read_bytes()))
    reader.start()
    size = write_vtp(pipe, xyz, compression="lz4", block_size=1024)
    reader.join(timeout=60)
    (tmp_path / "copy.vtp").write_bytes(received[0])
    assert size == len(received[0])
    assert read_vtp(tmp_path / "copy.vtp").points.tobytes() == xyz.tobytes()


def test_compression_shrinks_smooth_data_and_none_is_raw(tmp_path):
    theta = np.linspace(0, 2 * np.pi, 20000, endpoint=False)
    xyz = np.column_stack([np.cos(theta), np.sin(theta), np.zeros_like(theta)])
    sizes = {c: write_vtp(tmp_path / f"{c}.vtp", xyz, compression=c) for c in COMPRESSIONS}
    assert sizes["zlib"] < sizes["lz4"] < sizes["none"]
    assert sizes["none"] > xyz.nbytes
    assert xyz.tobytes() in (tmp_path / "none.vtp").read_bytes()  # raw: the bytes as they are
    assert b'compressor="vtkLZ4DataCompressor"' in (tmp_path / "lz4.vtp").read_bytes()
    assert b'compressor="vtkZLibDataCompressor"' in (tmp_path / "zlib.vtp").read_bytes()
    assert b"compressor" not in (tmp_path / "none.vtp").read_bytes()


def test_empty_snapshot_without_points_or_cells(tmp_path):
    # All curves vanished: a snapshot with no points is still a valid file.
    path = tmp_path / "empty.vtp"
    write_vtp(path, np.zeros((0, 3)), (np.zeros(0, np.int64), np.zeros(1, np.int64)),
              cell_data={"curve_id": np.zeros(0, np.int64)}, time=2.0)
    poly = vtk_read(path)
    assert poly.GetNumberOfPoints() == 0 and poly.GetNumberOfCells() == 0
    back = read_vtp(path)
    assert back.points.shape == (0, 3)
    assert back.lines.offsets.tolist() == [0]
    assert back.cell_data["curve_id"].shape == (0,)
    assert back.field_data["TimeValue"].tolist() == [2.0]


def test_read_vtp_reads_files_written_by_vtk(tmp_path):
    # The way flow wrote snapshots before this module: VTK, appended raw, zlib, UInt64 headers.
    m = 3000
    rng = np.random.default_rng(3)
    xyz = rng.normal(size=(m, 3))
    k = rng.normal(size=m)
    points = vtkPoints()
    points.SetData(numpy_to_vtk(xyz, deep=True))
    cells = vtkCellArray()
    cells.SetData(numpy_to_vtkIdTypeArray(np.array([0, m + 1]), deep=True),
                  numpy_to_vtkIdTypeArray(np.r_[np.arange(m), 0], deep=True))
    poly = vtkPolyData()
    poly.SetPoints(points)
    poly.SetLines(cells)
    array = numpy_to_vtk(k, deep=True)
    array.SetName("curvature")
    poly.GetPointData().AddArray(array)
    law = vtkStringArray()
    law.SetName("law")
    law.InsertNextValue("curve-shortening")
    poly.GetFieldData().AddArray(law)
    for compressor in ("SetCompressorTypeToZLib", "SetCompressorTypeToLZ4",
                       "SetCompressorTypeToNone"):
        writer = vtkXMLPolyDataWriter()
        path = tmp_path / f"{compressor}.vtp"
        writer.SetInputData(poly)
        writer.SetFileName(str(path))
        writer.SetDataModeToAppended()
        writer.EncodeAppendedDataOff()
        writer.SetHeaderTypeToUInt64()
        getattr(writer, compressor)()
        assert writer.Write() == 1
        back = read_vtp(path)
        assert back.points.tobytes() == xyz.tobytes(), compressor
        assert back.point_data["curvature"].tobytes() == k.tobytes()
        assert back.lines.connectivity.tolist() == [*range(m), 0]
        assert back.field_data["law"] == ["curve-shortening"]


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"points": np.zeros((4, 2))}, ValueError, (r"points: shape \(4, 2\), dtype float64: must "
         r"be \(M, 3\) float64")),
        ({"points": np.zeros((4, 3), np.float32)}, ValueError, r"dtype float32: must be \(M, 3\)"),
        ({"lines": (np.array([0, 1, 4]), np.array([0, 3]))}, ValueError,
         r"point ids in \[0, 4\]: must be in \[0, 3\] for 4 points"),
        ({"lines": (np.array([0, 1, 2]), np.array([1, 3]))}, ValueError,
         r"offsets \[1, 3\]: must start at 0"),
        ({"lines": (np.array([0, 1, 2]), np.array([0, 2, 1, 3]))}, ValueError, "never decrease"),
        ({"lines": np.array([0, 1])}, ValueError, "must be a pair"),
        ({"point_data": {"k": np.zeros(3)}}, ValueError,
         r"point_data\['k'\]: shape \(3,\): must be \(4,\) or \(4, 3\)"),
        ({"point_data": {"n": np.zeros((4, 2))}}, ValueError, "pad 2D vectors with z = 0"),
        ({"point_data": {"b": np.zeros(4, bool)}}, TypeError,
         r"point_data\['b'\]: booleans are not stored"),
        ({"cell_data": {"c": np.zeros(2)}}, ValueError, (r"cell_data\['c'\]: shape \(2,\): must "
         r"be \(0,\)")),
        ({"field_data": {"TimeValue": 1.0}}, ValueError, r"field_data\['TimeValue'\]: reserved"),
        ({"field_data": {"s": "a\0b"}}, ValueError, "must not contain a NUL"),
        ({"field_data": {"m": np.zeros((2, 2))}}, ValueError,
         r"field_data\['m'\]: ndarray of shape \(2, 2\)"),
        ({"compression": "gzip"}, ValueError, (r"compression 'gzip': must be one of 'none', "
         r"'zlib', 'lz4'")),
        ({"compression": "zlib", "level": 12}, ValueError, r"zlib compression level 12"),
    ],
)
def test_write_vtp_rejects_bad_input(tmp_path, kwargs, error, match):
    args = {"points": np.zeros((4, 3)), **kwargs}
    with pytest.raises(error, match=match):
        write_vtp(tmp_path / "bad.vtp", **args)
    assert not (tmp_path / "bad.vtp").exists()


# --------------------------------------------------------------------------- cells of curves


def reference_curve_cells(offsets, closed) -> list[list[int]]:
    cells = []
    for c in range(len(closed)):
        ids = list(range(offsets[c], offsets[c + 1]))
        cells.append(ids + [ids[0]] if closed[c] else ids)
    return cells


def reference_edge_cells(offsets, closed) -> list[tuple[int, int, int, int]]:
    """(first point, second point, global edge, curve) per edge, by Section 5's numbering."""
    cells = []
    for c in range(len(closed)):
        a, b = offsets[c], offsets[c + 1]
        n = b - a
        for i in range(0 if closed[c] else 1, n):  # edge i joins local points i - 1 and i
            cells.append((a + (i - 1) % n, a + i, a + i, c))
    return cells


def split(lines: Lines) -> list[list[int]]:
    conn, off = lines
    return [conn[off[j] : off[j + 1]].tolist() for j in range(len(off) - 1)]


LAYOUTS = [
    ([0, 5], [True]),
    ([0, 5], [False]),
    ([0, 5, 9, 15], [True, False, True]),
    ([0, 2, 4, 7, 8 + 2], [False, False, True, True]),
]


@pytest.mark.parametrize(("offsets", "closed"), LAYOUTS)
def test_curve_lines_is_one_polyline_per_curve(offsets, closed):
    lines = curve_lines(np.array(offsets), np.array(closed))
    assert lines.connectivity.dtype == np.int64 and lines.offsets.dtype == np.int64
    assert split(lines) == reference_curve_cells(offsets, closed)


@pytest.mark.parametrize(("offsets", "closed"), LAYOUTS)
def test_edge_lines_follow_the_papers_edge_numbering(offsets, closed):
    cells = edge_lines(np.array(offsets), np.array(closed))
    got = [(*pair, e, c) for pair, e, c in
           zip(split(cells.lines), cells.edge.tolist(), cells.curve.tolist(), strict=True)]
    assert got == reference_edge_cells(offsets, closed)
    assert cells.lines.offsets.tolist() == list(range(0, 2 * len(got) + 1, 2))


@pytest.mark.parametrize(
    ("offsets", "closed", "match"),
    [
        ([0, 5, 6], [True, True], "every curve at least 2 points"),
        ([1, 5], [True], "must start at 0"),
        ([0, 5], [True, False], r"closed: shape \(2,\), dtype bool: must be \(1,\) bool"),
    ],
)
def test_cell_builders_reject_bad_layouts(offsets, closed, match):
    with pytest.raises(ValueError, match=match):
        curve_lines(np.array(offsets), np.array(closed))
    with pytest.raises(ValueError, match=match):
        edge_lines(np.array(offsets), np.array(closed))


# --------------------------------------------------------------------------- several curves


def write_several(directory: Path, compression: str = "lz4", count: int = 3) -> dict:
    s = several_curves()
    curves = SeriesWriter(directory, compression=compression)
    edges = SeriesWriter(directory, "edges", compression=compression)
    cells = edge_lines(s["offsets"], s["closed"])
    for i in range(count):
        t = TIMES[i]
        curves.write(t, i, s["x"] + i, lines=curve_lines(s["offsets"], s["closed"]),
                     point_data={"curvature": s["curvature"], "normal": s["normal"]},
                     cell_data={"curve_id": s["ids"], "curve_closed": s["closed"].astype(np.int8),
                                "curve_length": np.array([1.5, 2.5, 3.5]) * (i + 1)},
                     field_data={"curves": 3, "length": 7.5})
        edges.write(t, i, s["x"] + i, lines=cells.lines,
                    cell_data={"edge_length": np.arange(cells.edge.size) * 0.5 + i,
                               "curve_id": s["ids"][cells.curve]})
    curves.close()
    edges.close()
    return s


def test_several_curves_round_trip_through_read_series(tmp_path):
    s = write_several(tmp_path)
    series = read_series(tmp_path)
    assert len(series) == 3
    for i in range(3):
        np.testing.assert_array_equal(series.points(i), s["x"] + i)
        curves = series.curves(i)
        assert [c.shape for c in curves] == [(5, 2), (4, 2), (6, 2)]
        for c, got in enumerate(curves):
            np.testing.assert_array_equal(got, s["x"][s["offsets"][c] : s["offsets"][c + 1]] + i)
        assert series.closed(i).tolist() == [True, False, True]
        assert split(series.lines(i)) == reference_curve_cells(s["offsets"], s["closed"])
        assert series.cell_array(i, "curve_id").tolist() == [4, 9, 11]
        assert series.cell_array(i, "curve_id").dtype == np.int64
        assert series.cell_array(i, "curve_closed").dtype == np.int8
        assert series.cell_array(i, "curve_length").tolist() == [1.5 * (i + 1), 2.5 * (i + 1),
                                                                  3.5 * (i + 1)]
        assert series.point_array(i, "curvature").tobytes() == s["curvature"].tobytes()
        assert series.field(i, "TimeValue") == TIMES[i] == series.field(i, "time")
        assert series.field(i, "curves") == 3
    with pytest.raises(SeriesError, match=r"no cell array 'area' \(has \['curve_closed', "
                                          r"'curve_id', 'curve_length'\]\)"):
        series.cell_array(0, "area")


def test_several_curves_as_vtk_and_pyvista_see_them(tmp_path):
    s = write_several(tmp_path, count=1)
    poly = vtk_read(tmp_path / "curve_000000.vtp")
    assert poly.GetNumberOfCells() == 3
    assert [poly.GetCellType(j) for j in range(3)] == [VTK_POLY_LINE] * 3
    assert [cell_ids(poly, j) for j in range(3)] == reference_curve_cells(s["offsets"], s["closed"])
    assert vtk_to_numpy(poly.GetCellData().GetArray("curve_id")).tolist() == [4, 9, 11]
    assert poly.GetFieldData().GetArray("TimeValue").GetValue(0) == TIMES[0]
    mesh = pv.get_reader(tmp_path / "curve.pvd").read()[0]
    assert mesh.n_cells == 3 and mesh.n_points == 15
    assert mesh.cell_data["curve_id"].tolist() == [4, 9, 11]
    np.testing.assert_array_equal(mesh.point_data["normal"], s["normal"])


def test_edges_series_has_one_line_cell_per_edge(tmp_path):
    s = write_several(tmp_path)
    edges = read_series(tmp_path, name="edges")
    assert edges.path == tmp_path / "edges.pvd"
    assert edges.times.tolist() == TIMES[:3]
    expected = reference_edge_cells(s["offsets"], s["closed"])
    assert len(expected) == 5 + 3 + 6
    poly = vtk_read(edges.files[2])
    assert poly.GetNumberOfCells() == len(expected)
    assert {poly.GetCellType(j) for j in range(len(expected))} in ({VTK_LINE}, {VTK_POLY_LINE})
    assert [tuple(cell_ids(poly, j)) for j in range(len(expected))] == [e[:2] for e in expected]
    assert edges.cell_array(2, "edge_length").tolist() == [0.5 * j + 2 for j in
                                                           range(len(expected))]
    assert edges.cell_array(2, "curve_id").tolist() == [s["ids"][e[3]] for e in expected]
    assert not edges.closed(2).any()


def test_a_snapshot_after_the_last_curve_vanished(tmp_path):
    s = several_curves()
    with SeriesWriter(tmp_path) as writer:
        writer.write(0.0, 0, s["x"], lines=curve_lines(s["offsets"], s["closed"]),
                     cell_data={"curve_id": s["ids"]})
        writer.write(0.5, 10, np.zeros((0, 2)), lines=curve_lines([0], np.zeros(0, bool)),
                     cell_data={"curve_id": np.zeros(0, np.int64)}, field_data={"curves": 0})
    series = read_series(tmp_path)
    assert [len(series.curves(i)) for i in range(2)] == [3, 0]
    assert series.points(1).shape == (0, 2)
    assert series.cell_array(1, "curve_id").shape == (0,)
    assert series.field(1, "curves") == 0
    assert series[1].n_points == 0
    assert pv.get_reader(tmp_path / "curve.pvd").time_values == [0.0, 0.5]


def test_two_series_in_one_directory_leave_each_other_alone(tmp_path):
    write_several(tmp_path)
    names = sorted(p.name for p in tmp_path.iterdir())
    SeriesWriter(tmp_path, "edges", resume=True).close()
    SeriesWriter(tmp_path, resume=True).close()
    assert sorted(p.name for p in tmp_path.iterdir()) == names
    SeriesWriter(tmp_path).close()  # a new curve series deletes only the curve files
    assert sorted(p.name for p in tmp_path.iterdir()) == [n for n in names if n.startswith("edges")]
    assert len(read_series(tmp_path, name="edges")) == 3


# --------------------------------------------------------------------------- one closed curve


def test_pvd_lists_relative_files_and_exact_times(case):
    root = ET.parse(case / "output" / "curve.pvd").getroot()
    assert root.tag == "VTKFile"
    assert root.attrib == {"type": "Collection", "version": "0.1", "byte_order": "LittleEndian"}
    datasets = root.findall("./Collection/DataSet")
    assert [d.get("file") for d in datasets] == [f"curve_{i:06d}.vtp" for i in range(len(TIMES))]
    assert [d.get("timestep") for d in datasets] == [repr(t) for t in TIMES]
    assert [float(d.get("timestep")) for d in datasets] == TIMES
    assert all(d.get("group") == "" and d.get("part") == "0" for d in datasets)


@pytest.mark.parametrize("where", ["case", "output", "pvd"])
def test_read_series_accepts_case_output_or_pvd(case, where):
    path = {"case": case, "output": case / "output", "pvd": case / "output" / "curve.pvd"}[where]
    series = read_series(path)
    assert len(series) == len(TIMES)
    assert series.times.dtype == np.float64
    assert series.times.tolist() == TIMES
    assert series.files == [case / "output" / f"curve_{i:06d}.vtp" for i in range(len(TIMES))]


@pytest.mark.parametrize("i", range(len(TIMES)))
def test_read_series_round_trips_snapshot(case, i):
    series = read_series(case)
    s = snapshot(i)
    x = series.points(i)
    assert x.dtype == np.float64
    assert x.shape == (N, 2)
    np.testing.assert_array_equal(x, s["x"])
    assert [c.tolist() for c in series.curves(i)] == [s["x"].tolist()]
    assert series.closed(i).tolist() == [True]
    for name, values in s["point_data"].items():
        got = series.point_array(i, name)
        assert got.dtype == np.float64
        assert got.shape == values.shape
        np.testing.assert_array_equal(got, values, err_msg=name)
    assert series.field(i, "time") == s["time"]
    assert type(series.field(i, "time")) is float
    assert series.field(i, "TimeValue") == s["time"]
    assert series.field(i, "step") == s["step"]
    assert type(series.field(i, "step")) is int
    assert series.field(i, "length") == s["field_data"]["length"]
    assert series.field(i, "area") == s["field_data"]["area"]
    assert series.field(i, "n") == N
    assert series.field(i, "law") == "curve-shortening"
    r = series.field(i, "r")
    assert isinstance(r, np.ndarray)
    assert r.dtype == np.float64
    np.testing.assert_array_equal(r, s["field_data"]["r"])


def test_series_indexing_iteration_and_last(case):
    series = read_series(case)
    meshes = list(series)
    assert len(meshes) == len(TIMES)
    assert all(isinstance(m, pv.PolyData) for m in meshes)
    np.testing.assert_array_equal(series[-1].points[:, :2], snapshot(len(TIMES) - 1)["x"])
    np.testing.assert_array_equal(series.last().points, series[len(TIMES) - 1].points)
    np.testing.assert_array_equal(series.points(-len(TIMES)), snapshot(0)["x"])
    with pytest.raises(IndexError, match="snapshot 4 out of range for 4 snapshots"):
        series[len(TIMES)]


@pytest.mark.parametrize("i", range(len(TIMES)))
def test_vtk_reader_sees_one_closed_float64_polyline(case, i):
    poly = vtk_read(case / "output" / f"curve_{i:06d}.vtp")
    s = snapshot(i)
    assert poly.GetNumberOfPoints() == N
    assert poly.GetPoints().GetDataType() == VTK_DOUBLE
    xyz = vtk_to_numpy(poly.GetPoints().GetData())
    np.testing.assert_array_equal(xyz[:, :2], s["x"])
    np.testing.assert_array_equal(xyz[:, 2], 0.0)
    assert poly.GetNumberOfCells() == 1
    assert poly.GetNumberOfLines() == 1
    assert poly.GetCellType(0) == VTK_POLY_LINE
    assert cell_ids(poly, 0) == [*range(N), 0]

    point_data = poly.GetPointData()
    for name, values in s["point_data"].items():
        array = point_data.GetArray(name)
        assert array is not None, name
        assert array.GetDataType() == VTK_DOUBLE
        assert array.GetNumberOfComponents() == (3 if values.ndim == 2 else 1)
        np.testing.assert_array_equal(vtk_to_numpy(array), values, err_msg=name)

    field_data = poly.GetFieldData()
    assert field_data.GetArray("time").GetValue(0) == s["time"]
    assert field_data.GetArray("TimeValue").GetValue(0) == s["time"]
    assert field_data.GetArray("step").GetDataTypeSize() == 8
    assert field_data.GetArray("step").GetValue(0) == s["step"]
    assert field_data.GetArray("n").GetNumberOfTuples() == 1
    law = field_data.GetAbstractArray("law")
    assert isinstance(law, vtkStringArray)
    assert law.GetValue(0) == "curve-shortening"
    assert field_data.GetArray("r").GetNumberOfTuples() == N


def test_pyvista_reads_the_pvd(case):
    pvd = case / "output" / "curve.pvd"
    reader = pv.get_reader(pvd)
    assert reader.time_values == TIMES
    for i, t in enumerate(TIMES):
        reader.set_active_time_value(t)
        blocks = reader.read()
        assert blocks.n_blocks == 1
        mesh = blocks[0]
        assert isinstance(mesh, pv.PolyData)
        assert mesh.n_points == N
        assert mesh.n_cells == 1
        assert mesh.lines.tolist() == [N + 1, *range(N), 0]
        np.testing.assert_array_equal(mesh.points[:, :2], snapshot(i)["x"])
        assert mesh.point_data["normal"].shape == (N, 3)
        np.testing.assert_array_equal(
            mesh.point_data["curvature"], snapshot(i)["point_data"]["curvature"]
        )
        assert mesh.field_data["time"].tolist() == [t]
    first = pv.read(pvd)
    np.testing.assert_array_equal(first[0].points[:, :2], snapshot(0)["x"])


def test_pvd_is_valid_xml_after_every_write_with_index_interval_0(tmp_path):
    writer = SeriesWriter(tmp_path, index_interval=0)
    for i in range(len(TIMES)):
        path = write_one(writer, i)
        assert path == tmp_path / f"curve_{i:06d}.vtp"
        assert len(pvd_files(writer.pvd_path)) == i + 1 == writer.listed
        assert writer.entries == [(t, f"curve_{k:06d}.vtp") for k, t in enumerate(TIMES[: i + 1])]
        assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
            ["curve.pvd", *(f"curve_{k:06d}.vtp" for k in range(i + 1))]
        )  # no temporary file left behind
    writer.close()


def test_numpy_times_points_of_shape_m3_and_other_names(tmp_path):
    s = snapshot(0)
    xyz = np.column_stack([s["x"], np.full(N, 0.5)])
    with SeriesWriter(tmp_path, name="front") as writer:
        writer.write(np.float64(0.25), np.int64(3), xyz)
    text = writer.pvd_path.read_text()
    assert writer.pvd_path.name == "front.pvd"
    assert 'timestep="0.25"' in text
    assert 'file="front_000000.vtp"' in text
    series = read_series(writer.pvd_path)
    assert series.field(0, "step") == 3
    assert read_vtp(series.files[0]).points.tobytes() == xyz.tobytes()


# --------------------------------------------------------------------------- the index policy


def test_index_is_rewritten_at_first_snapshot_then_at_most_once_per_interval(tmp_path):
    wall = FakeClock()
    writer = SeriesWriter(tmp_path, index_interval=0.5, clock=wall)
    assert not writer.pvd_path.exists()
    write_one(writer, 0)
    assert pvd_files(writer.pvd_path) == ["curve_000000.vtp"]  # the series exists at once
    wall.now += 0.2
    write_one(writer, 1)
    wall.now += 0.2
    write_one(writer, 2)
    assert pvd_files(writer.pvd_path) == ["curve_000000.vtp"] and writer.listed == 1
    assert len(writer.entries) == 3
    assert (tmp_path / "curve_000002.vtp").is_file()  # written, not listed yet
    assert writer.poll() is False  # 0.4 s since the last rewrite
    wall.now += 0.1
    assert writer.poll() is True
    assert pvd_files(writer.pvd_path) == [f"curve_{k:06d}.vtp" for k in range(3)]
    assert writer.poll() is False  # nothing new
    wall.now += 0.1
    write_one(writer, 3)
    assert writer.listed == 3
    writer.flush()
    assert writer.listed == 4 == len(pvd_files(writer.pvd_path))
    wall.now += 10.0
    assert writer.poll() is False
    writer.close()
    assert writer.closed
    with pytest.raises(ValueError, match=r"curve\.pvd: the series writer is closed"):
        write_one(writer, 3)


def test_close_and_context_exit_list_every_snapshot(tmp_path):
    wall = FakeClock()
    with SeriesWriter(tmp_path / "a", index_interval=60, clock=wall) as writer:
        for i in range(3):
            write_one(writer, i)
        assert writer.listed == 1
    assert len(pvd_files(writer.pvd_path)) == 3
    with pytest.raises(RuntimeError, match="boom"), SeriesWriter(
        tmp_path / "b", index_interval=60, clock=wall
    ) as writer:
        write_one(writer, 0)
        write_one(writer, 1)
        raise RuntimeError("boom")
    assert len(pvd_files(writer.pvd_path)) == 2


def test_a_writer_dropped_without_close_lists_its_snapshots(tmp_path):
    writer = SeriesWriter(tmp_path, index_interval=60, clock=FakeClock())
    for i in range(3):
        write_one(writer, i)
    pvd = writer.pvd_path
    assert len(pvd_files(pvd)) == 1
    del writer
    gc.collect()
    assert len(pvd_files(pvd)) == 3


def test_interpreter_exit_lists_every_snapshot(tmp_path):
    script = textwrap.dedent(
        """
        import sys
        import numpy as np
        from flow.io import SeriesWriter

        x = np.column_stack([np.cos(np.arange(50) * 0.1), np.sin(np.arange(50) * 0.1)])
        writer = SeriesWriter(sys.argv[1], index_interval=3600)
        for step in range(5):
            writer.write(0.1 * step, step, x)
        sys.exit(3)  # neither close() nor flush(): the exit must list the snapshots
        """
    )
    done = subprocess.run([sys.executable, "-c", script, str(tmp_path)], env=child_env(),
                          capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 3, done.stderr
    assert done.stderr == ""
    assert read_series(tmp_path).times.tolist() == [0.1 * k for k in range(5)]


@pytest.fixture
def syncs(monkeypatch) -> list:
    """Every sync the series writer does, in order: ("files", names) and ("fsync", fd)."""
    calls: list = []
    real_sync_files, real_fsync = flow.io.series._sync_files, os.fsync

    def sync_files(paths, directory):
        calls.append(("files", [p.name for p in paths]))
        real_sync_files(paths, directory)

    monkeypatch.setattr(flow.io.series, "_sync_files", sync_files)
    monkeypatch.setattr(os, "fsync", lambda fd: (calls.append(("fsync", fd)), real_fsync(fd))[1])
    return calls


def test_syncs_only_at_index_rewrites_files_before_the_index(tmp_path, syncs):
    wall = FakeClock()
    hook_saw: list[int] = []
    writer = SeriesWriter(tmp_path, index_interval=0.5, clock=wall,
                          before_index=lambda: hook_saw.append(len(pvd_files(writer.pvd_path))
                                                               if writer.pvd_path.exists() else 0))
    write_one(writer, 0)
    # the new file (and its name), then the index: its temporary file and its directory
    assert [c[0] for c in syncs] == ["files", "fsync", "fsync"]
    assert syncs[0] == ("files", ["curve_000000.vtp"])
    syncs.clear()
    for i in range(1, 4):
        wall.now += 0.1
        write_one(writer, i)
    assert syncs == []  # nothing between index rewrites
    writer.close()
    assert syncs[0] == ("files", ["curve_000001.vtp", "curve_000002.vtp", "curve_000003.vtp"])
    assert [c[0] for c in syncs[1:]] == ["fsync", "fsync"]
    assert hook_saw == [0, 1]  # called before each rewrite, while the old index is on disk


def test_without_syncfs_each_new_file_is_synced(tmp_path, monkeypatch):
    monkeypatch.setattr(flow.io.series, "_syncfs", lambda: None)
    synced: list[str] = []
    monkeypatch.setattr(flow.io.series, "_fsync_file", lambda path: synced.append(path.name))
    wall = FakeClock()
    with SeriesWriter(tmp_path, index_interval=0.5, clock=wall) as writer:
        for i in range(3):
            write_one(writer, i)
        assert synced == ["curve_000000.vtp"]
    assert synced == [f"curve_{k:06d}.vtp" for k in range(3)]


def test_history_appends_do_not_fsync(tmp_path, monkeypatch):
    path = tmp_path / "history.csv"
    history = HistoryWriter(path, COLUMNS)
    calls: list[int] = []
    real_fsync = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (calls.append(fd), real_fsync(fd))[1])
    for row in history_rows(3):
        history.append(row)
        assert path.read_text().endswith("\n")  # flushed: a kill keeps the line
    assert calls == []
    history.flush()
    assert len(calls) == 1
    history.close()
    assert len(calls) == 2
    history.flush()  # a no-op once closed
    assert len(calls) == 2


@pytest.mark.parametrize(("key", "value", "match"), [
    ("compression", "gzip", r"compression 'gzip': must be one of 'none', 'zlib', 'lz4'"),
    ("index_interval", -1.0, r"index_interval -1\.0: must be a finite number >= 0"),
    ("index_interval", float("nan"), r"index_interval nan"),
])
def test_writer_rejects_bad_options(tmp_path, key, value, match):
    with pytest.raises(ValueError, match=match):
        SeriesWriter(tmp_path, **{key: value})


@pytest.mark.parametrize("compression", COMPRESSIONS)
def test_each_compression_through_the_series(tmp_path, compression):
    write_snapshots(tmp_path, compression=compression)
    series = read_series(tmp_path)
    for i in range(len(TIMES)):
        np.testing.assert_array_equal(series.points(i), snapshot(i)["x"])
        np.testing.assert_array_equal(series[i].points[:, :2], snapshot(i)["x"])
    head = series.files[0].read_bytes()[:300]
    assert (b"compressor=" in head) == (compression != "none")


# --------------------------------------------------------------------------- resume and truncate


def test_resume_continues_after_last_entry(tmp_path):
    write_snapshots(tmp_path, count=2)
    writer = SeriesWriter(tmp_path, resume=True)
    assert writer.entries == [(TIMES[0], "curve_000000.vtp"), (TIMES[1], "curve_000001.vtp")]
    assert writer.listed == 2
    assert write_one(writer, 2).name == "curve_000002.vtp"
    writer.close()
    series = read_series(tmp_path)
    assert series.times.tolist() == TIMES[:3]
    np.testing.assert_array_equal(series.points(0), snapshot(0)["x"])
    np.testing.assert_array_equal(series.points(2), snapshot(2)["x"])


def test_resume_removes_snapshots_missing_from_the_index(tmp_path):
    # A kill after snapshots were renamed into place but before the index listed them.
    wall = FakeClock()
    writer = SeriesWriter(tmp_path, index_interval=60, clock=wall)
    for i in range(3):
        write_one(writer, i)
    writer._finalizer.detach()  # as after a kill: no exit handler runs
    del writer
    orphans = [tmp_path / "curve_000001.vtp", tmp_path / "curve_000002.vtp"]
    assert all(p.is_file() for p in orphans)
    (tmp_path / ".curve_000003.vtp.0123456789ab.tmp").write_bytes(b"<VTKFile")
    writer = SeriesWriter(tmp_path, resume=True)
    assert not any(p.exists() for p in orphans)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["curve.pvd", "curve_000000.vtp"]
    assert write_one(writer, 1).name == "curve_000001.vtp"
    writer.close()
    assert len(read_series(tmp_path)) == 2


def test_resume_without_an_index_starts_empty(tmp_path):
    writer = SeriesWriter(tmp_path / "new", resume=True)
    assert writer.entries == []
    writer.close()
    assert not writer.pvd_path.exists()


def test_resume_fails_when_a_listed_snapshot_is_missing(tmp_path):
    write_snapshots(tmp_path, count=2)
    (tmp_path / "curve_000001.vtp").unlink()
    with pytest.raises(
        SeriesError, match=r"curve\.pvd: lists 'curve_000001\.vtp' .* does not exist"
    ):
        SeriesWriter(tmp_path, resume=True)


def test_truncate_after_drops_later_snapshots_and_their_files(tmp_path):
    write_snapshots(tmp_path)
    writer = SeriesWriter(tmp_path, resume=True, index_interval=60)
    deleted = writer.truncate_after(TIMES[1])
    assert deleted == [tmp_path / "curve_000002.vtp", tmp_path / "curve_000003.vtp"]
    assert not any(p.exists() for p in deleted)
    assert writer.entries == [(TIMES[0], "curve_000000.vtp"), (TIMES[1], "curve_000001.vtp")]
    assert read_series(tmp_path).times.tolist() == TIMES[:2]  # the index is rewritten at once
    s = snapshot(3)
    assert writer.write(s["time"], s["step"], s["x"]).name == "curve_000002.vtp"
    writer.close()
    assert read_series(tmp_path).times.tolist() == [TIMES[0], TIMES[1], TIMES[3]]
    assert SeriesWriter(tmp_path, resume=True).truncate_after(10.0) == []


def test_new_series_replaces_an_old_one(tmp_path):
    write_snapshots(tmp_path)
    writer = write_snapshots(tmp_path, count=1)
    assert writer.entries == [(TIMES[0], "curve_000000.vtp")]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["curve.pvd", "curve_000000.vtp"]


def test_write_rejects_a_time_not_after_the_last(tmp_path):
    writer = write_snapshots(tmp_path, count=2)
    writer = SeriesWriter(tmp_path, resume=True)
    s = snapshot(0)
    with pytest.raises(
        ValueError, match=r"snapshot time 0\.1: must be larger than the last one .* \(0\.1\)"
    ):
        writer.write(TIMES[1], 99, s["x"])
    with pytest.raises(ValueError, match="snapshot time nan: must be finite"):
        writer.write(float("nan"), 99, s["x"])
    writer.close()
    assert len(read_series(tmp_path)) == 2


@pytest.mark.parametrize(
    ("points", "kwargs", "match"),
    [
        (np.zeros((N, 4)), {}, r"points: shape \(12, 4\)"),
        (np.zeros((1, 2)), {}, r"one closed curve needs M >= 2 points"),
        (
            None,
            {"point_data": {"normal": np.zeros((N, 2))}},
            r"must be \(12,\) or \(12, 3\); pad 2D vectors with z = 0",
        ),
        (None, {"point_data": {"k": np.zeros(N - 1)}}, r"point_data\['k'\]: shape \(11,\)"),
        (None, {"cell_data": {"c": np.zeros(2)}}, r"cell_data\['c'\]: shape \(2,\): must be \(1,"),
        (None, {"field_data": {"time": 1.0}}, r"field_data\['time'\]: reserved"),
        (None, {"field_data": {"TimeValue": 1.0}}, (r"field_data\['TimeValue'\]: reserved, "
         "written from the time argument")),
        (None, {"field_data": {"m": np.zeros((2, 2))}}, r"field_data\['m'\]: ndarray of shape"),
        (None, {"lines": (np.array([0, N]), np.array([0, 2]))}, r"point ids in \[0, 12\]"),
    ],
)
def test_write_rejects_bad_input(tmp_path, points, kwargs, match):
    writer = SeriesWriter(tmp_path)
    x = snapshot(0)["x"] if points is None else points
    with pytest.raises(ValueError, match=match):
        writer.write(0.0, 0, x, **kwargs)
    assert writer.entries == []
    writer.close()
    assert list(tmp_path.iterdir()) == []  # nothing half-written, no temporary file


@pytest.mark.parametrize(
    ("step", "field_data", "match"),
    [
        (1.5, {}, r"snapshot step 1\.5: must be an int"),
        (True, {}, r"snapshot step True: must be an int"),
        (1, {"flag": True}, r"field_data\['flag'\] = True: booleans are not stored; pass an int"),
    ],
)
def test_write_rejects_wrong_types(tmp_path, step, field_data, match):
    writer = SeriesWriter(tmp_path)
    with pytest.raises(TypeError, match=match):
        writer.write(0.0, step, snapshot(0)["x"], field_data=field_data)
    writer.close()
    assert list(tmp_path.iterdir()) == []


def test_a_failed_write_leaves_the_series_unchanged(tmp_path, monkeypatch):
    writer = SeriesWriter(tmp_path, index_interval=0)
    write_one(writer, 0)
    real = flow.io.series.write_vtp

    def disk_full(path, *args, **kwargs):
        real(path, *args, **kwargs)  # the temporary file exists when the error comes
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(flow.io.series, "write_vtp", disk_full)
    with pytest.raises(OSError, match="No space left on device"):
        write_one(writer, 1)
    assert writer.entries == [(TIMES[0], "curve_000000.vtp")]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["curve.pvd", "curve_000000.vtp"]
    monkeypatch.undo()
    assert write_one(writer, 1).name == "curve_000001.vtp"
    writer.close()
    assert read_series(tmp_path).times.tolist() == TIMES[:2]


# --------------------------------------------------------------------------- crashes


def child_env() -> dict[str, str]:
    return {**os.environ,
            "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}


def test_readers_ignore_stray_temporary_files(case):
    output = case / "output"
    # What a kill in the middle of writing snapshot 4 or the index leaves behind.
    (output / ".curve_000004.vtp.0123456789ab.tmp").write_bytes(b"<VTKFile type='PolyData'")
    (output / ".curve.pvd.0123456789ab.tmp").write_text("<VTKFile type='Collection'><Coll")
    (output / ".x.tmp").write_text("junk")
    (output / ".edges_000001.vtp.0123456789ab.tmp").write_text("another series'")
    series = read_series(case)
    assert series.times.tolist() == TIMES
    assert all(len(mesh.points) == N for mesh in series)
    assert pv.get_reader(output / "curve.pvd").time_values == TIMES
    SeriesWriter(output, resume=True).close()  # resuming cleans up this series' temporaries
    assert sorted(p.name for p in output.iterdir() if p.name.startswith(".")) == [
        ".edges_000001.vtp.0123456789ab.tmp", ".x.tmp"]


WRITER_LOOP = textwrap.dedent(
    """
    import sys
    import numpy as np
    from flow.io import HistoryWriter, SeriesWriter

    x = np.column_stack([np.cos(np.arange(200) * 0.0314), np.sin(np.arange(200) * 0.0314)])
    history = HistoryWriter(sys.argv[1] + "/history.csv", ["time", "step"])
    writer = SeriesWriter(sys.argv[1], index_interval=float(sys.argv[2]),
                          before_index=history.flush)
    step = 0
    while True:
        history.append({"time": 0.001 * step, "step": step})
        writer.write(0.001 * step, step, x, point_data={"curvature": np.full(200, float(step))},
                     field_data={"area": 1.0})
        step += 1
    """
)


@pytest.mark.parametrize(("index_interval", "files_before_kill"),
                         [(3600.0, 6), (0.01, 5), (0.01, 40)])
def test_kill_9_between_index_rewrites_leaves_a_readable_series(
    tmp_path, index_interval, files_before_kill
):
    script = tmp_path / "loop.py"
    script.write_text(WRITER_LOOP)
    output = tmp_path / "output"
    output.mkdir()
    process = subprocess.Popen(
        [sys.executable, str(script), str(output), repr(index_interval)], env=child_env(),
        stderr=subprocess.PIPE,
    )
    try:
        deadline = clock.monotonic() + 60
        while (len(list(output.glob("curve_*.vtp"))) < files_before_kill
               or not (output / "curve.pvd").exists()):
            assert process.poll() is None, process.stderr.read().decode()
            assert clock.monotonic() < deadline, "the writer made no progress"
            clock.sleep(0.002)
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait()
        process.stderr.close()

    series = read_series(output)
    listed = [f.name for f in series.files]
    on_disk = sorted(p.name for p in output.glob("curve_*.vtp"))
    assert set(listed) <= set(on_disk)
    if index_interval > 60:
        assert len(series) == 1  # only the first snapshot: the index was never rewritten
        assert len(on_disk) >= files_before_kill
    for i in range(len(series)):  # every listed file is complete
        assert series.field(i, "step") == i
        np.testing.assert_array_equal(series.point_array(i, "curvature"), float(i))
    history = read_history(output / "history.csv")  # complete lines only
    assert history["step"].tolist() == list(range(len(history["step"])))
    assert len(history["step"]) >= len(series)

    writer = SeriesWriter(output, resume=True)
    assert sorted(p.name for p in output.glob("curve_*.vtp")) == sorted(listed)
    writer.write(1e3, len(series), series.points(0))
    writer.close()
    assert read_series(output).times[-1] == 1e3


def test_atomic_write_keeps_the_old_file_when_replacing_fails(tmp_path, monkeypatch):
    target = tmp_path / "state.txt"
    atomic_write_text(target, "old\n")

    def crash(src, dst):
        raise OSError("simulated crash before rename")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(OSError, match="simulated crash"):
        atomic_write_text(target, "new\n")
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["state.txt"]


def test_atomic_write_replaces_and_respects_umask(tmp_path):
    target = tmp_path / "blob.bin"
    atomic_write_bytes(target, b"\x00\x01")
    atomic_write_bytes(target, b"\x02")
    assert target.read_bytes() == b"\x02"
    plain = tmp_path / "plain.bin"
    plain.write_bytes(b"")
    assert target.stat().st_mode & 0o777 == plain.stat().st_mode & 0o777
    assert sorted(p.name for p in tmp_path.iterdir()) == ["blob.bin", "plain.bin"]


def test_writing_and_reading_import_neither_vtk_nor_pyvista(tmp_path):
    script = textwrap.dedent(
        """
        import sys
        import numpy as np
        from flow.io import SeriesWriter, curve_lines, read_series

        x = np.column_stack([np.cos(np.arange(20) * 0.3), np.sin(np.arange(20) * 0.3)])
        for compression in ("none", "zlib", "lz4"):
            with SeriesWriter(sys.argv[1] + "/" + compression, compression=compression) as w:
                w.write(0.0, 0, x, lines=curve_lines(np.array([0, 8, 20]), np.array([1, 0])),
                        cell_data={"curve_id": np.array([1, 2])})
            s = read_series(sys.argv[1] + "/" + compression)
            s.points(0), s.curves(0), s.cell_array(0, "curve_id"), s.field(0, "time")
        print(sorted({m.split(".")[0] for m in sys.modules} & {"vtk", "vtkmodules", "pyvista"}))
        """
    )
    done = subprocess.run([sys.executable, "-c", script, str(tmp_path)], env=child_env(),
                          capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


# --------------------------------------------------------------------------- errors


def test_reading_a_missing_path_names_it(tmp_path):
    missing = tmp_path / "no-such-case"
    with pytest.raises(SeriesError, match=f"{missing}: no such series") as info:
        read_series(missing)
    assert isinstance(info.value, FlowError)
    assert isinstance(info.value, OSError)


def test_reading_a_directory_without_a_series(tmp_path):
    with pytest.raises(
        SeriesError, match=r"no series found \(looked for output/curve\.pvd and curve\.pvd\)"
    ):
        read_series(tmp_path)
    with pytest.raises(SeriesError, match=r"looked for output/edges\.pvd and edges\.pvd"):
        read_series(tmp_path, name="edges")


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("", "not a valid PVD file"),
        ("<VTKFile type='Collection'><Collection><DataSet file='a.vtp'", "not a valid PVD file"),
        ("<VTKFile type='PolyData'/>", "not a PVD file"),
        (
            (
                "<VTKFile type='Collection'><Collection>"
                "<DataSet timestep='x' file='a.vtp'/></Collection></VTKFile>"
            ),
            "DataSet 0: timestep = 'x': must be a number",
        ),
    ],
)
def test_broken_pvd(tmp_path, text, match):
    pvd = tmp_path / "curve.pvd"
    pvd.write_text(text)
    with pytest.raises(SeriesError, match=match):
        read_series(pvd)


@pytest.mark.parametrize(
    ("damage", "problem"),
    [
        ("missing", "snapshot file does not exist"),
        ("empty", "not a readable VTK PolyData .* empty file"),
        ("truncated", r"truncated \(no closing </VTKFile>\)"),
        ("garbage", "not an XML file"),
        ("bad block", "does not decompress"),
        ("short array", "(lies outside|runs past the end of) the appended data"),
    ],
)
def test_broken_snapshot(case, damage, problem, capfd):
    vtp = case / "output" / "curve_000001.vtp"
    data = vtp.read_bytes()
    start = data.index(b"_", data.index(b"<AppendedData")) + 1
    if damage == "missing":
        vtp.unlink()
    elif damage == "bad block":  # the first array (the time): 4 header words, then its block
        vtp.write_bytes(data[: start + 32] + b"\xff" * 8 + data[start + 40 :])
    elif damage == "short array":  # a complete-looking file whose appended data was cut
        vtp.write_bytes(data[: start + 100] + b"\n  </AppendedData>\n</VTKFile>\n")
    else:
        vtp.write_bytes(
            {"empty": b"", "truncated": data[: len(data) // 2], "garbage": b"\x00junk"}[damage]
        )
    series = read_series(case)
    with pytest.raises(SeriesError, match=rf"curve_000001\.vtp: .*{problem}"):
        series.points(1)
    with pytest.raises(SeriesError, match=rf"curve_000001\.vtp: .*{problem}"):
        series[1]
    np.testing.assert_array_equal(series.points(0), snapshot(0)["x"])  # the others still read
    assert capfd.readouterr().err == ""  # no VTK noise on stderr: the exception says it


def test_read_vtp_rejects_what_it_does_not_read(tmp_path):
    path = tmp_path / "x.vtp"
    path.write_text('<VTKFile type="UnstructuredGrid"><AppendedData encoding="raw">_'
                    "</AppendedData></VTKFile>")
    with pytest.raises(VtpFormatError, match="not a PolyData file"):
        read_vtp(path)
    path.write_text('<VTKFile type="PolyData"><PolyData/><AppendedData encoding="base64">_'
                    "</AppendedData></VTKFile>")
    with pytest.raises(VtpFormatError, match="encoding 'base64': only 'raw'"):
        read_vtp(path)


def test_missing_arrays_are_named(case):
    series = read_series(case)
    with pytest.raises(SeriesError, match=r"no point array 'speed' \(has \['curvature', 'normal'"):
        series.point_array(0, "speed")
    with pytest.raises(SeriesError, match=r"no field data 'energy' \(has \['TimeValue', 'area'"):
        series.field(0, "energy")


# --------------------------------------------------------------------------- history table

COLUMNS = ["time", "step", "length", "area", "status"]


def history_rows(count: int) -> list[dict]:
    return [
        {
            "time": t,
            "step": 3 * k,
            "length": 2 * np.pi * (1 - t),
            "area": np.float64(np.pi) / (k + 1),
            "status": "ok",
        }
        for k, t in enumerate(TIMES[:count])
    ]


def test_history_round_trip(tmp_path):
    path = tmp_path / "history.csv"
    with HistoryWriter(path, COLUMNS) as history:
        for row in history_rows(len(TIMES)):
            history.append(row)
            assert path.read_text().endswith("\n")
    table = read_history(path)
    assert list(table) == COLUMNS
    assert table["time"].dtype == np.float64
    assert table["time"].tolist() == TIMES
    assert table["step"].dtype == np.int64
    assert table["step"].tolist() == [0, 3, 6, 9]
    assert table["area"].tolist() == [row["area"] for row in history_rows(len(TIMES))]
    assert table["status"].tolist() == ["ok"] * len(TIMES)
    assert path.read_text().splitlines()[0] == "time,step,length,area,status"


def test_history_non_finite_and_quoted_values(tmp_path):
    path = tmp_path / "history.csv"
    with HistoryWriter(path, ["time", "error", "note"]) as history:
        history.append({"time": 0.0, "error": float("nan"), "note": "a, b"})
        history.append({"time": 1.0, "error": float("inf"), "note": 'say "hi"'})
    table = read_history(path)
    assert np.isnan(table["error"][0])
    assert table["error"][1] == np.inf
    assert table["note"].tolist() == ["a, b", 'say "hi"']


def test_history_readable_by_pandas(tmp_path):
    pandas = pytest.importorskip("pandas")
    path = tmp_path / "history.csv"
    with HistoryWriter(path, COLUMNS) as history:
        for row in history_rows(3):
            history.append(row)
    frame = pandas.read_csv(path)
    assert list(frame.columns) == COLUMNS
    assert frame["time"].tolist() == TIMES[:3]
    assert frame["step"].tolist() == [0, 3, 6]


def test_history_resume_drops_a_torn_line_and_truncates(tmp_path):
    path = tmp_path / "history.csv"
    with HistoryWriter(path, COLUMNS) as history:
        for row in history_rows(3):
            history.append(row)
    with open(path, "a") as f:
        f.write("0.5,12,6.2")  # a kill -9 in the middle of a line
    assert read_history(path)["time"].tolist() == TIMES[:3]

    with HistoryWriter(path, COLUMNS, resume=True) as history:
        assert history.truncate_after(TIMES[1]) == 1
        history.append(history_rows(4)[3])
    table = read_history(path)
    assert table["time"].tolist() == [TIMES[0], TIMES[1], TIMES[3]]
    assert table["step"].tolist() == [0, 3, 9]


def test_history_resume_checks_the_header(tmp_path):
    path = tmp_path / "history.csv"
    HistoryWriter(path, COLUMNS).close()
    with pytest.raises(
        SeriesError,
        match=r"history\.csv: header \['time', .*\] differs from the columns \['time', 'step'\]",
    ):
        HistoryWriter(path, ["time", "step"], resume=True)


@pytest.mark.parametrize(
    ("row", "match"),
    [
        ({"time": 0.0}, r"missing columns \['step'\], unknown columns \[\]"),
        (
            {"time": 0.0, "step": 1, "extra": 2},
            r"missing columns \[\], unknown columns \['extra'\]",
        ),
        (
            {"time": [0.0], "step": 1},
            r"history column 'time' = \[0\.0\]: must be an int, a float or a str",
        ),
        ({"time": "a\nb", "step": 1}, "must not contain a line break"),
    ],
)
def test_history_rejects_bad_rows(tmp_path, row, match):
    with (
        HistoryWriter(tmp_path / "h.csv", ["time", "step"]) as history,
        pytest.raises(ValueError, match=match),
    ):
        history.append(row)
    assert (tmp_path / "h.csv").read_text() == "time,step\n"


def test_read_history_errors(tmp_path):
    with pytest.raises(SeriesError, match=r"missing\.csv: no such history file"):
        read_history(tmp_path / "missing.csv")
    bad = tmp_path / "bad.csv"
    bad.write_text("time,step\n0.0,1\n0.5\n")
    with pytest.raises(SeriesError, match="bad.csv: line 3 has 1 fields, the header has 2"):
        read_history(bad)


# --------------------------------------------------------------------------- run record


def test_run_record_round_trip(tmp_path):
    path = tmp_path / "run.json"
    record = {
        "status": "finished",
        "message": "reached t_end = 0.5",
        "steps": np.int64(500),
        "t": np.float64(0.5),
        "errors": np.array([1e-3, 2.5e-4]),
        "output": tmp_path / "output",
        "shape": (12, 2),
        "case": {"zeta": 1, "alpha": {"kind": "curvature-adjusted"}},
    }
    write_run_record(path, record)
    text = path.read_text()
    assert text.endswith("\n")
    assert text.startswith('{\n  "status": "finished",')  # indent 2, keys in the given order
    back = read_run_record(path)
    assert list(back) == list(record)
    assert list(back["case"]) == ["zeta", "alpha"]
    assert back["steps"] == 500
    assert type(back["steps"]) is int
    assert back["t"] == 0.5
    assert back["errors"] == [1e-3, 2.5e-4]
    assert back["output"] == str(tmp_path / "output")
    assert back["shape"] == [12, 2]
    assert json.loads(text) == back


def test_run_record_rejects_non_json_values(tmp_path):
    with pytest.raises(
        TypeError, match=r"run record case\.law = <object .*>: object is not JSON data"
    ):
        write_run_record(tmp_path / "run.json", {"case": {"law": object()}})
    assert not (tmp_path / "run.json").exists()


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (None, "no such run record"),
        ("{", "not a valid run record"),
        ("[1]", "a JSON object is expected, got list"),
    ],
)
def test_read_run_record_errors(tmp_path, text, match):
    path = tmp_path / "run.json"
    if text is not None:
        path.write_text(text)
    with pytest.raises(SeriesError, match=match):
        read_run_record(path)


# --------------------------------------------------------------------------- benchmark


def test_bench_snapshots_reports_every_compression_with_true_sizes(tmp_path):
    rows = bench_snapshots([50], budget=0.0, directory=tmp_path)
    assert [(r["n"], r["compression"]) for r in rows] == [
        (50, "none"), (50, "lz4"), (50, "zlib-1"), (50, "zlib")]
    assert all(r["file_ms"] > 0 and r["mb_per_s"] > 0 for r in rows)
    assert {r["compression"] for r in rows if "series_ms" in r} == {"none", "lz4", "zlib"}
    # the sizes are those of the files written
    assert rows[0]["bytes"] == (tmp_path / "n50-none" / "f_1.vtp").stat().st_size
