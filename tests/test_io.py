"""flow.io: the VTP/PVD series, the history CSV, the run record and atomic replacement."""

from __future__ import annotations

import contextlib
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
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkCommonCore import VTK_DOUBLE, vtkStringArray
from vtkmodules.vtkCommonDataModel import VTK_POLY_LINE
from vtkmodules.vtkIOXML import vtkXMLPolyDataReader

import flow.io.series
from flow.errors import FlowError
from flow.io import (
    HistoryWriter,
    SeriesError,
    SeriesWriter,
    atomic_write_bytes,
    atomic_write_text,
    read_history,
    read_run_record,
    read_series,
    write_run_record,
)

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
            "r": rng.uniform(0.4, 0.6, N),  # an edge quantity, one value per edge
        },
    }


def write_snapshots(directory: Path, count: int = len(TIMES), **kwargs) -> SeriesWriter:
    writer = SeriesWriter(directory, **kwargs)
    for i in range(count):
        s = snapshot(i)
        writer.write(s["time"], s["step"], s["x"], s["point_data"], s["field_data"])
    return writer


@pytest.fixture
def case(tmp_path: Path) -> Path:
    """A case directory with a series of len(TIMES) snapshots in ``output/``."""
    write_snapshots(tmp_path / "output")
    return tmp_path


def read_vtp_with_vtk(path: Path):
    reader = vtkXMLPolyDataReader()
    reader.SetFileName(str(path))
    reader.Update()
    return reader.GetOutput()


# --------------------------------------------------------------------------- the series on disk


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
    for name, values in s["point_data"].items():
        got = series.point_array(i, name)
        assert got.dtype == np.float64
        assert got.shape == values.shape
        np.testing.assert_array_equal(got, values, err_msg=name)
    assert series.field(i, "time") == s["time"]
    assert type(series.field(i, "time")) is float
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
    poly = read_vtp_with_vtk(case / "output" / f"curve_{i:06d}.vtp")
    s = snapshot(i)
    assert poly.GetNumberOfPoints() == N
    assert poly.GetPoints().GetDataType() == VTK_DOUBLE
    xyz = vtk_to_numpy(poly.GetPoints().GetData())
    np.testing.assert_array_equal(xyz[:, :2], s["x"])
    np.testing.assert_array_equal(xyz[:, 2], 0.0)
    assert poly.GetNumberOfCells() == 1
    assert poly.GetNumberOfLines() == 1
    assert poly.GetCellType(0) == VTK_POLY_LINE
    ids = poly.GetCell(0).GetPointIds()
    assert [ids.GetId(k) for k in range(ids.GetNumberOfIds())] == [*range(N), 0]

    point_data = poly.GetPointData()
    for name, values in s["point_data"].items():
        array = point_data.GetArray(name)
        assert array is not None, name
        assert array.GetDataType() == VTK_DOUBLE
        assert array.GetNumberOfComponents() == (3 if values.ndim == 2 else 1)
        np.testing.assert_array_equal(vtk_to_numpy(array), values, err_msg=name)

    field_data = poly.GetFieldData()
    assert field_data.GetArray("time").GetValue(0) == s["time"]
    assert field_data.GetArray("step").GetDataTypeAsString() in ("long", "long long", "idtype")
    assert field_data.GetArray("step").GetDataTypeSize() == 8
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


def test_pvd_is_valid_xml_after_every_write(tmp_path):
    writer = SeriesWriter(tmp_path)
    for i in range(len(TIMES)):
        s = snapshot(i)
        path = writer.write(s["time"], s["step"], s["x"], s["point_data"], s["field_data"])
        assert path == tmp_path / f"curve_{i:06d}.vtp"
        datasets = ET.parse(writer.pvd_path).getroot().findall("./Collection/DataSet")
        assert len(datasets) == i + 1
        assert writer.entries == [(t, f"curve_{k:06d}.vtp") for k, t in enumerate(TIMES[: i + 1])]
        assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
            ["curve.pvd", *(f"curve_{k:06d}.vtp" for k in range(i + 1))]
        )  # no temporary file left behind


def test_numpy_times_and_other_names(tmp_path):
    writer = SeriesWriter(tmp_path, name="front")
    s = snapshot(0)
    writer.write(np.float64(0.25), np.int64(3), s["x"], {}, {})
    text = writer.pvd_path.read_text()
    assert writer.pvd_path.name == "front.pvd"
    assert 'timestep="0.25"' in text
    assert 'file="front_000000.vtp"' in text
    assert read_series(writer.pvd_path).field(0, "step") == 3


# --------------------------------------------------------------------------- resume and truncate


def test_resume_continues_after_last_entry(tmp_path):
    write_snapshots(tmp_path, count=2)
    writer = SeriesWriter(tmp_path, resume=True)
    assert writer.entries == [(TIMES[0], "curve_000000.vtp"), (TIMES[1], "curve_000001.vtp")]
    s = snapshot(2)
    assert (
        writer.write(s["time"], s["step"], s["x"], s["point_data"], s["field_data"]).name
        == "curve_000002.vtp"
    )
    series = read_series(tmp_path)
    assert series.times.tolist() == TIMES[:3]
    np.testing.assert_array_equal(series.points(0), snapshot(0)["x"])
    np.testing.assert_array_equal(series.points(2), s["x"])


def test_resume_removes_snapshots_missing_from_the_index(tmp_path):
    # A crash after a snapshot was renamed into place but before the index was rewritten.
    write_snapshots(tmp_path, count=2)
    orphan = tmp_path / "curve_000002.vtp"
    orphan.write_bytes(b"not a snapshot")
    SeriesWriter(tmp_path, resume=True)
    assert not orphan.exists()
    assert len(read_series(tmp_path)) == 2


def test_resume_without_an_index_starts_empty(tmp_path):
    writer = SeriesWriter(tmp_path / "new", resume=True)
    assert writer.entries == []
    assert not writer.pvd_path.exists()


def test_resume_fails_when_a_listed_snapshot_is_missing(tmp_path):
    write_snapshots(tmp_path, count=2)
    (tmp_path / "curve_000001.vtp").unlink()
    with pytest.raises(
        SeriesError, match=r"curve\.pvd: lists 'curve_000001\.vtp' .* does not exist"
    ):
        SeriesWriter(tmp_path, resume=True)


def test_truncate_after_drops_later_snapshots_and_their_files(tmp_path):
    writer = write_snapshots(tmp_path)
    writer = SeriesWriter(tmp_path, resume=True)
    deleted = writer.truncate_after(TIMES[1])
    assert deleted == [tmp_path / "curve_000002.vtp", tmp_path / "curve_000003.vtp"]
    assert not any(p.exists() for p in deleted)
    assert writer.entries == [(TIMES[0], "curve_000000.vtp"), (TIMES[1], "curve_000001.vtp")]
    assert read_series(tmp_path).times.tolist() == TIMES[:2]
    s = snapshot(3)
    assert writer.write(s["time"], s["step"], s["x"]).name == "curve_000002.vtp"
    assert read_series(tmp_path).times.tolist() == [TIMES[0], TIMES[1], TIMES[3]]
    assert writer.truncate_after(10.0) == []


def test_new_series_replaces_an_old_one(tmp_path):
    write_snapshots(tmp_path)
    writer = write_snapshots(tmp_path, count=1)
    assert writer.entries == [(TIMES[0], "curve_000000.vtp")]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["curve.pvd", "curve_000000.vtp"]


def test_write_rejects_a_time_not_after_the_last(tmp_path):
    writer = write_snapshots(tmp_path, count=2)
    s = snapshot(0)
    with pytest.raises(
        ValueError, match=r"snapshot time 0\.1: must be larger than the last one .* \(0\.1\)"
    ):
        writer.write(TIMES[1], 99, s["x"])
    with pytest.raises(ValueError, match="snapshot time nan: must be finite"):
        writer.write(float("nan"), 99, s["x"])
    assert len(read_series(tmp_path)) == 2


@pytest.mark.parametrize(
    ("points", "point_data", "field_data", "match"),
    [
        (np.zeros((N, 3)), {}, {}, r"points: shape \(12, 3\)"),
        (
            None,
            {"normal": np.zeros((N, 2))},
            {},
            r"must be \(12,\) or \(12, 3\) .* pad 2D vectors with z = 0",
        ),
        (None, {"k": np.zeros(N - 1)}, {}, r"point_data\['k'\]: shape \(11,\)"),
        (None, {}, {"time": 1.0}, r"field_data\['time'\]: reserved"),
        (None, {}, {"m": np.zeros((2, 2))}, r"field_data\['m'\]: ndarray of shape \(2, 2\)"),
    ],
)
def test_write_rejects_bad_input(tmp_path, points, point_data, field_data, match):
    writer = SeriesWriter(tmp_path)
    x = snapshot(0)["x"] if points is None else points
    with pytest.raises(ValueError, match=match):
        writer.write(0.0, 0, x, point_data, field_data)
    assert writer.entries == []
    assert list(tmp_path.iterdir()) == []  # nothing half-written, no temporary file


# --------------------------------------------------------------------------- crashes


def test_readers_ignore_stray_temporary_files(case):
    output = case / "output"
    # What a crash in the middle of writing snapshot 4 or the index leaves behind.
    (output / ".curve_000004.vtp.0123456789ab.tmp").write_bytes(b"<VTKFile type='PolyData'")
    (output / ".curve.pvd.0123456789ab.tmp").write_text("<VTKFile type='Collection'><Coll")
    (output / ".x.tmp").write_text("junk")
    series = read_series(case)
    assert series.times.tolist() == TIMES
    assert all(len(mesh.points) == N for mesh in series)
    assert pv.get_reader(output / "curve.pvd").time_values == TIMES
    SeriesWriter(output, resume=True)  # resuming cleans up this series' temporaries
    assert sorted(p.name for p in output.iterdir() if p.name.startswith(".")) == [".x.tmp"]


WRITER_LOOP = textwrap.dedent(
    """
    import sys
    import numpy as np
    from flow.io import SeriesWriter

    x = np.column_stack([np.cos(np.arange(200) * 0.0314), np.sin(np.arange(200) * 0.0314)])
    writer = SeriesWriter(sys.argv[1])
    step = 0
    while True:
        writer.write(0.001 * step, step, x, {"curvature": np.full(200, float(step))}, {"area": 1.0})
        step += 1
    """
)


@pytest.mark.parametrize("snapshots_before_kill", [1, 5, 20])
def test_kill_9_while_writing_leaves_a_readable_series(tmp_path, snapshots_before_kill):
    script = tmp_path / "loop.py"
    script.write_text(WRITER_LOOP)
    output = tmp_path / "output"
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
    }
    process = subprocess.Popen(
        [sys.executable, str(script), str(output)], env=env, stderr=subprocess.PIPE
    )
    try:
        deadline = clock.monotonic() + 60
        # From the first snapshot on (before it there is no series yet).
        while (len(list(output.glob("curve_*.vtp"))) < snapshots_before_kill
               or not (output / "curve.pvd").exists()):
            assert process.poll() is None, process.stderr.read().decode()
            assert clock.monotonic() < deadline, "the writer made no progress"
            clock.sleep(0.005)
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait()
        process.stderr.close()

    series = read_series(output)
    assert len(series) >= snapshots_before_kill - 1
    for i in range(len(series)):
        assert series.field(i, "step") == i
        np.testing.assert_array_equal(series.point_array(i, "curvature"), float(i))
    writer = SeriesWriter(output, resume=True)
    writer.write(1e3, len(series), series.points(0))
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


@pytest.mark.parametrize("damage", ["missing", "empty", "truncated", "garbage"])
def test_broken_snapshot(case, damage, capfd):
    vtp = case / "output" / "curve_000001.vtp"
    data = vtp.read_bytes()
    if damage == "missing":
        vtp.unlink()
    else:
        vtp.write_bytes(
            {"empty": b"", "truncated": data[: len(data) // 2], "garbage": b"\x00junk"}[damage]
        )
    series = read_series(case)
    with pytest.raises(
        SeriesError, match=r"curve_000001\.vtp: (snapshot file does not exist|not a readable VTK)"
    ):
        series.points(1)
    np.testing.assert_array_equal(series.points(0), snapshot(0)["x"])  # the others still read
    assert capfd.readouterr().err == ""  # no VTK noise on stderr: the exception says it


def test_missing_arrays_are_named(case):
    series = read_series(case)
    with pytest.raises(SeriesError, match=r"no point array 'speed' \(has \['curvature', 'normal'"):
        series.point_array(0, "speed")
    with pytest.raises(SeriesError, match=r"no field data 'energy' \(has \['area', 'law'"):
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


def test_a_failed_vtk_write_leaves_the_series_unchanged(tmp_path, monkeypatch):
    writer = write_snapshots(tmp_path, count=1)

    @contextlib.contextmanager
    def unwritable(path):
        yield tmp_path / "no-such-directory" / path.name

    monkeypatch.setattr(flow.io.series, "atomic_path", unwritable)
    s = snapshot(1)
    with pytest.raises(
        SeriesError,
        match=r"curve_000001\.vtp: VTK could not write the snapshot: Error opening output file",
    ):
        writer.write(s["time"], s["step"], s["x"])
    assert writer.entries == [(TIMES[0], "curve_000000.vtp")]
    assert read_series(tmp_path).times.tolist() == TIMES[:1]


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
        writer.write(0.0, step, snapshot(0)["x"], {}, field_data)
    assert list(tmp_path.iterdir()) == []
