"""A series written by flow.io opens in ParaView (Debian's pvpython 5.11) with its times, arrays."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from pvhelper import require_pvpython, run_pvpython

import flow.io.vtp
from flow.io import COMPRESSIONS, SeriesWriter, curve_lines, edge_lines

pytestmark = pytest.mark.paraview

N = 12
TIMES = [0.0, 0.1, 0.1 + 0.2, 1.0 / 3.0]

# Reads the series in ParaView at its last time and prints one JSON line.
SCRIPT = r"""
import json
import sys

from paraview import servermanager
from paraview.simple import PVDReader

reader = PVDReader(FileName=sys.argv[1])
reader.UpdatePipelineInformation()
times = reader.TimestepValues
times = [float(t) for t in times] if hasattr(times, "__len__") else [float(times)]
reader.UpdatePipeline(time=times[-1])
data = servermanager.Fetch(reader)

def values(name):
    array = data.GetPointData().GetArray(name)
    if array is None:
        return None
    return [array.GetTuple(i)[0] for i in range(array.GetNumberOfTuples())]

points = [data.GetPoint(i) for i in range(data.GetNumberOfPoints())]
cell = data.GetCell(0) if data.GetNumberOfCells() else None
print("RESULT " + json.dumps({
    "class": data.GetClassName(),
    "times": times,
    "n_points": data.GetNumberOfPoints(),
    "n_cells": data.GetNumberOfCells(),
    "cell_ids": [cell.GetPointId(k) for k in range(cell.GetNumberOfPoints())] if cell else [],
    "points": points,
    "curvature": values("curvature"),
    "tangential_velocity": values("tangential_velocity"),
    "local_length": values("local_length"),
    "step": data.GetFieldData().GetArray("step").GetValue(0),
}))
"""


def snapshot(i: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(i)
    theta = np.sort(rng.uniform(0.0, 2.0 * np.pi, N))
    radius = 1.0 - 0.1 * i
    return {
        "x": radius * np.column_stack([np.cos(theta), np.sin(theta)]),
        "curvature": np.full(N, 1.0 / radius) + rng.normal(0.0, 1e-3, N),
        "tangential_velocity": rng.normal(size=N),
        "local_length": rng.uniform(0.5, 1.5, N),
    }


def result_of(done) -> dict:
    assert done.returncode == 0, (
        f"pvpython failed ({done.returncode}):\n{done.stdout}\n{done.stderr}"
    )
    lines = [line for line in done.stdout.splitlines() if line.startswith("RESULT ")]
    assert len(lines) == 1, f"no RESULT line in pvpython output:\n{done.stdout}\n{done.stderr}"
    return json.loads(lines[0].removeprefix("RESULT "))


def test_pvpython_reads_series_at_last_time(tmp_path):
    require_pvpython()
    with SeriesWriter(tmp_path / "output") as writer:
        for i, t in enumerate(TIMES):
            s = snapshot(i)
            writer.write(t, 10 * i, s["x"], point_data={k: v for k, v in s.items() if k != "x"},
                         field_data={"area": float(i)})

    result = result_of(run_pvpython(SCRIPT, writer.pvd_path, workdir=tmp_path, timeout=120))

    last = snapshot(len(TIMES) - 1)
    assert result["class"] == "vtkPolyData"
    assert result["times"] == TIMES  # the PVD's repr() timesteps parse back exactly
    assert result["n_points"] == N
    assert result["n_cells"] == 1
    assert result["cell_ids"] == [*range(N), 0]
    assert result["step"] == 10 * (len(TIMES) - 1)
    points = np.array(result["points"])
    np.testing.assert_array_equal(points[:, :2], last["x"])
    np.testing.assert_array_equal(points[:, 2], 0.0)
    for name in ("curvature", "tangential_velocity", "local_length"):
        np.testing.assert_array_equal(np.array(result[name]), last[name], err_msg=name)


# For each directory: the PVD of both series and the curve_*.vtp / edges_*.vtp file groups.
SERIES_SCRIPT = r"""
import glob
import json
import os
import sys

from paraview import servermanager
from paraview.simple import PVDReader, XMLPolyDataReader

def times_of(reader):
    reader.UpdatePipelineInformation()
    t = reader.TimestepValues
    return [float(v) for v in t] if hasattr(t, "__len__") else [float(t)]

def array(attributes, name):
    a = attributes.GetArray(name)
    if a is None:
        return None
    return [a.GetTuple(i)[0] if a.GetNumberOfComponents() == 1 else list(a.GetTuple(i))
            for i in range(a.GetNumberOfTuples())]

def describe(reader, at):
    reader.UpdatePipeline(time=at)
    data = servermanager.Fetch(reader)
    cells = []
    for j in range(data.GetNumberOfCells()):
        c = data.GetCell(j)
        cells.append([c.GetPointId(k) for k in range(c.GetNumberOfPoints())])
    return {
        "class": data.GetClassName(),
        "points": [list(data.GetPoint(i)) for i in range(data.GetNumberOfPoints())],
        "cells": cells,
        "curve_id": array(data.GetCellData(), "curve_id"),
        "edge_length": array(data.GetCellData(), "edge_length"),
        "curvature": array(data.GetPointData(), "curvature"),
        "normal": array(data.GetPointData(), "normal"),
        "time": array(data.GetFieldData(), "time"),
        "TimeValue": array(data.GetFieldData(), "TimeValue"),
    }

out = {}
for directory in sys.argv[1:]:
    entry = {}
    for name in ("curve", "edges"):
        pvd = PVDReader(FileName=os.path.join(directory, name + ".pvd"))
        group = XMLPolyDataReader(FileName=sorted(glob.glob(os.path.join(directory,
                                                                         name + "_*.vtp"))))
        pvd_times, group_times = times_of(pvd), times_of(group)
        entry[name] = {"pvd_times": pvd_times, "group_times": group_times,
                       "pvd": describe(pvd, pvd_times[-1]),
                       "group": describe(group, group_times[1])}
    out[os.path.basename(directory)] = entry
print("RESULT " + json.dumps(out))
"""

OFFSETS = np.array([0, 5, 9, 15])
CLOSED = np.array([True, False, True])
IDS = np.array([4, 9, 11])


def state(i: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(20 + i)
    m = int(OFFSETS[-1])
    return {"x": rng.normal(size=(m, 2)), "curvature": rng.normal(size=m),
            "normal": rng.normal(size=(m, 3))}


@pytest.fixture(scope="module")
def paraview_view(tmp_path_factory) -> tuple[dict, Path]:
    """What pvpython sees of a several-curves run written with each compression (one process)."""
    require_pvpython()
    root = tmp_path_factory.mktemp("compressions")
    cells = edge_lines(OFFSETS, CLOSED)
    for layout in LAYOUTS:
        compression = layout.removesuffix("-streamed")
        with pytest.MonkeyPatch.context() as patch:
            if layout.endswith("-streamed"):  # the layout of large files, at any size
                patch.setattr(flow.io.vtp, "_STREAM_BYTES", 0)
                patch.setattr(flow.io.vtp, "_WRITEBACK_BYTES", 100)
            with (SeriesWriter(root / layout, compression=compression) as curves,
                  SeriesWriter(root / layout, "edges", compression=compression) as edges):
                for i, t in enumerate(TIMES):
                    s = state(i)
                    curves.write(t, i, s["x"], lines=curve_lines(OFFSETS, CLOSED),
                                 point_data={"curvature": s["curvature"],
                                             "normal": s["normal"]},
                                 cell_data={"curve_id": IDS})
                    edges.write(t, i, s["x"], lines=cells.lines,
                                cell_data={"edge_length": np.arange(cells.edge.size) + 0.5 * i,
                                           "curve_id": IDS[cells.curve]})
    done = run_pvpython(SERIES_SCRIPT, *(root / c for c in LAYOUTS), workdir=root,
                        timeout=180)
    return result_of(done), root


#: Each compression, written as small files are and as large ones are (streamed: blanks
#: before the ``_`` of the appended data, see flow.io.vtp._Sink).
LAYOUTS = [*COMPRESSIONS, *(f"{c}-streamed" for c in COMPRESSIONS)]


@pytest.mark.parametrize("layout", LAYOUTS)
def test_pvpython_reads_each_compression_as_pvd_and_as_file_group(paraview_view, layout):
    result, root = paraview_view
    if layout.endswith("-streamed"):
        first = (root / layout / "curve_000000.vtp").read_bytes()
        assert b'<AppendedData encoding="raw">\n' + b" " * 20 in first  # the padded head
    curve = result[layout]["curve"]
    assert curve["pvd_times"] == TIMES
    # The file group has no index: ParaView takes each file's time from TimeValue.
    assert curve["group_times"] == TIMES
    last, second = state(len(TIMES) - 1), state(1)
    for view, s, t in ((curve["pvd"], last, TIMES[-1]), (curve["group"], second, TIMES[1])):
        assert view["class"] == "vtkPolyData"
        np.testing.assert_array_equal(np.array(view["points"])[:, :2], s["x"])
        assert view["cells"] == [[0, 1, 2, 3, 4, 0], [5, 6, 7, 8], [*range(9, 15), 9]]
        assert view["curve_id"] == IDS.tolist()
        np.testing.assert_array_equal(view["curvature"], s["curvature"])
        np.testing.assert_array_equal(np.array(view["normal"]), s["normal"])
        assert view["time"] == [t] and view["TimeValue"] == [t]


@pytest.mark.parametrize("layout", LAYOUTS)
def test_pvpython_colours_edges_by_cell_data(paraview_view, layout):
    result, _ = paraview_view
    edges = result[layout]["edges"]
    assert edges["pvd_times"] == TIMES and edges["group_times"] == TIMES
    cells = edge_lines(OFFSETS, CLOSED)
    view = edges["pvd"]
    assert len(view["cells"]) == cells.edge.size == 5 + 3 + 6
    assert view["cells"] == cells.lines.connectivity.reshape(-1, 2).tolist()
    assert view["edge_length"] == (np.arange(cells.edge.size) + 0.5 * (len(TIMES) - 1)).tolist()
    assert view["curve_id"] == IDS[cells.curve].tolist()


GROUP_SCRIPT = r"""
import json
import sys

from paraview.simple import OpenDataFile

files = json.loads(sys.argv[1])
reader = OpenDataFile(files)
times = reader.TimestepValues
times = [float(t) for t in times] if hasattr(times, "__len__") else [float(times)]
print("RESULT " + json.dumps({"reader": reader.GetXMLName(), "times": times}))
"""


def test_pvpython_opens_the_file_group_at_the_simulation_times(tmp_path):
    """File > Open of the ``curve_..vtp`` group (not the PVD): ParaView's file-series reader
    takes each file's time from its ``TimeValue`` field array (without it: 0, 1, 2, ...)."""
    require_pvpython()
    with SeriesWriter(tmp_path / "output") as writer:
        for i, t in enumerate(TIMES):
            s = state(i)
            writer.write(t, 10 * i, s["x"], lines=curve_lines(OFFSETS, CLOSED),
                         point_data={"curvature": s["curvature"]})
    files = [str(p) for p in sorted((tmp_path / "output").glob("curve_*.vtp"))]
    done = run_pvpython(GROUP_SCRIPT, json.dumps(files), workdir=tmp_path, timeout=120)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.split("RESULT ", 1)[1])
    assert result["reader"] == "XMLPolyDataReader"
    assert result["times"] == TIMES  # not [0, 1, 2, 3]
