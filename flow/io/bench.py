"""Benchmark of snapshot writing: ``flow bench --snapshots [--vtk] [--json]``.

Prints, per number of points N and compression, the wall time of one snapshot file
(:func:`flow.io.vtp.write_vtp`), of one :meth:`flow.io.SeriesWriter.write` (temporary file,
rename, the index policy amortized; fsyncs included as they fall) and the file size. With
``--vtk`` also VTK's own ``vtkXMLPolyDataWriter`` on the same data (appended raw, UInt64
headers), which is how flow wrote snapshots before. A benchmark, not a test: the numbers depend
on the machine and the file system (the output goes to a temporary directory).

The snapshot is the one a run of one closed curve writes (data model of the several-curves
output): an ellipse of N points with seven point arrays (six scalars and the normal), one
polyline cell with six cell arrays, and a dozen field scalars.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from flow.io.series import SeriesWriter, curve_lines
from flow.io.vtp import write_vtp

__all__ = ["bench_snapshots", "format_table", "snapshot_arrays"]

DEFAULT_SIZES = (100, 10_000, 1_000_000)
#: (label, compression, level) measured by default: zlib at its default level (6) and at 1.
VARIANTS = (("none", "none", None), ("lz4", "lz4", None), ("zlib-1", "zlib", 1),
            ("zlib", "zlib", None))


def snapshot_arrays(n: int, seed: int = 0) -> dict[str, Any]:
    """Arrays of one snapshot of a closed curve of ``n`` points, as a run would write them."""
    rng = np.random.default_rng(seed)
    theta = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    x = np.column_stack([2.0 * np.cos(theta), np.sin(theta)]) + 1e-6 * rng.normal(size=(n, 2))
    names = ("curvature", "tangential_velocity", "local_length", "relative_local_length",
             "normal_velocity", "tangent_angle")
    point_data: dict[str, np.ndarray] = {
        name: np.cos((k + 1) * theta) + 1e-3 * rng.normal(size=n) for k, name in enumerate(names)
    }
    point_data["normal"] = np.column_stack([np.cos(theta), np.sin(theta), np.zeros(n)])
    cell_data = {
        "curve_id": np.array([0], dtype=np.int64),
        "curve_closed": np.array([1], dtype=np.int8),
        "curve_length": np.array([9.688]),
        "curve_area": np.array([6.283]),
        "curve_points": np.array([n], dtype=np.int64),
        "curve_area0": np.array([6.283]),
    }
    field_data: dict[str, Any] = {
        "dt": 1e-5, "output_index": 3, "length": 9.688, "area": 6.283, "curves": 1,
        "next_curve_id": 1, "area0": 6.283, "omega": 1.0, "law": "curve-shortening",
        "status": "running",
    }
    return {"x": x, "point_data": point_data, "cell_data": cell_data, "field_data": field_data,
            "lines": curve_lines(np.array([0, n]), np.array([True]))}


def _unlink(directory: Path, stem: str, k: int) -> None:
    (directory / f"{stem}_{k}.vtp").unlink(missing_ok=True)


def _repeat(
    action: Callable[[int], object],
    budget: float,
    at_least: int = 1,
    clean: Callable[[int], object] | None = None,
) -> float:
    """Median wall time of ``action(k)`` over repetitions filling about ``budget`` seconds.

    ``clean(k)``, untimed, runs after repetition ``k``: each writes a new file, as a series does,
    and the one before is deleted to bound the disk space.
    """
    action(0)  # warm-up: first-touch of buffers, imports of compressors
    times: list[float] = []
    k = 1
    while len(times) < at_least or sum(times) < budget:
        start = time.perf_counter()
        action(k)
        times.append(time.perf_counter() - start)
        if clean is not None:
            clean(k - 1)
        k += 1
    return statistics.median(times)


def _vtk_writer(directory: Path, s: dict[str, Any], compression: str) -> Callable[[int], int]:
    from vtkmodules.util.numpy_support import numpy_to_vtk, numpy_to_vtkIdTypeArray
    from vtkmodules.vtkCommonCore import vtkPoints, vtkStringArray
    from vtkmodules.vtkCommonDataModel import vtkCellArray, vtkPolyData
    from vtkmodules.vtkIOXML import vtkXMLPolyDataWriter

    def array(name: str, values: np.ndarray) -> Any:
        a = numpy_to_vtk(np.ascontiguousarray(values), deep=True)
        a.SetName(name)
        return a

    def write(k: int) -> int:
        # Building the VTK objects is part of the cost, as it was in flow's old writer.
        n = s["x"].shape[0]
        xyz = np.zeros((n, 3))
        xyz[:, :2] = s["x"]
        points = vtkPoints()
        points.SetData(array("Points", xyz))
        cells = vtkCellArray()
        cells.SetData(numpy_to_vtkIdTypeArray(s["lines"].offsets, deep=True),
                      numpy_to_vtkIdTypeArray(s["lines"].connectivity, deep=True))
        poly = vtkPolyData()
        poly.SetPoints(points)
        poly.SetLines(cells)
        for name, v in s["point_data"].items():
            poly.GetPointData().AddArray(array(name, v))
        for name, v in s["cell_data"].items():
            poly.GetCellData().AddArray(array(name, v))
        for name, v in {"TimeValue": 0.5, **s["field_data"]}.items():
            if isinstance(v, str):
                a = vtkStringArray()
                a.SetName(name)
                a.SetNumberOfValues(1)
                a.SetValue(0, v)
                poly.GetFieldData().AddArray(a)
            else:
                poly.GetFieldData().AddArray(array(name, np.array([v])))
        writer = vtkXMLPolyDataWriter()
        path = directory / f"vtk_{k}.vtp"
        writer.SetInputData(poly)
        writer.SetFileName(str(path))
        writer.SetDataModeToAppended()
        writer.EncodeAppendedDataOff()
        writer.SetHeaderTypeToUInt64()
        {"none": writer.SetCompressorTypeToNone, "zlib": writer.SetCompressorTypeToZLib,
         "lz4": writer.SetCompressorTypeToLZ4}[compression]()
        writer.Write()
        return path.stat().st_size

    return write


def bench_snapshots(
    sizes: Sequence[int] = DEFAULT_SIZES,
    variants: Sequence[tuple[str, str, int | None]] = VARIANTS,
    *,
    budget: float = 1.0,
    vtk: bool = False,
    directory: Path | None = None,
) -> list[dict[str, Any]]:
    """Measure snapshot writing; one row per size and variant.

    Returns
    -------
    list of dict
        Keys ``n``, ``writer`` (``flow`` or ``vtk``), ``compression`` (label), ``file_ms`` (one
        :func:`write_vtp` call), ``series_ms`` (one :meth:`SeriesWriter.write`, flow only),
        ``bytes`` (file size) and ``mb_per_s`` (raw array megabytes per second of ``file_ms``).
    """
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="flow-bench-") as scratch:
        base = Path(directory) if directory is not None else Path(scratch)
        for n in sizes:
            s = snapshot_arrays(int(n))
            for label, compression, level in variants:
                out = base / f"n{n}-{label}"
                out.mkdir(parents=True, exist_ok=True)
                rows.extend(_measure(s, out, label, compression, level, budget, vtk))
    return rows


def _measure(
    s: dict[str, Any],
    out: Path,
    label: str,
    compression: str,
    level: int | None,
    budget: float,
    vtk: bool,
) -> list[dict[str, Any]]:
    """The rows of one size and variant (see :func:`bench_snapshots`)."""
    n = s["x"].shape[0]
    raw = (3 * n + sum(v.size for v in s["point_data"].values())) * 8
    xyz = np.zeros((n, 3))
    sizes_seen: list[int] = []

    def one_file(k: int) -> None:
        xyz[:, :2] = s["x"]  # the (M, 2) -> (M, 3) copy the series writer makes
        sizes_seen.append(write_vtp(
            out / f"f_{k}.vtp", xyz, s["lines"], point_data=s["point_data"],
            cell_data=s["cell_data"], field_data=s["field_data"], time=0.5,
            compression=compression, level=level))

    file_s = _repeat(one_file, budget, clean=lambda k: _unlink(out, "f", k))
    row = {"n": n, "writer": "flow", "compression": label, "file_ms": 1e3 * file_s,
           "bytes": sizes_seen[-1], "mb_per_s": raw / 1e6 / file_s}
    rows = [row]
    if level is None:  # the series writer uses each compression's default level
        writer = SeriesWriter(out / "series", compression=compression)

        def one_snapshot(k: int) -> None:
            writer.write(float(k), k, s["x"], lines=s["lines"], point_data=s["point_data"],
                         cell_data=s["cell_data"], field_data=s["field_data"])

        row["series_ms"] = 1e3 * _repeat(one_snapshot, budget, at_least=3)
        writer.close()
        if vtk:
            write = _vtk_writer(out, s, compression)
            got: list[int] = []
            vtk_s = _repeat(lambda k: got.append(write(k)), budget,
                            clean=lambda k: _unlink(out, "vtk", k))
            rows.append({"n": n, "writer": "vtk", "compression": label, "file_ms": 1e3 * vtk_s,
                         "bytes": got[-1], "mb_per_s": raw / 1e6 / vtk_s})
    return rows


def format_table(rows: list[dict[str, Any]]) -> str:
    lines = [(f"{'N':>9} {'writer':>6} {'compression':>11} {'file ms':>10} {'series ms':>10} "
              f"{'MB':>9} {'MB/s':>7}")]
    for r in rows:
        series = f"{r['series_ms']:10.3f}" if "series_ms" in r else f"{'':>10}"
        lines.append(f"{r['n']:>9} {r['writer']:>6} {r['compression']:>11} {r['file_ms']:10.3f} "
                     f"{series} {r['bytes'] / 1e6:9.3f} {r['mb_per_s']:7.0f}")
    return "\n".join(lines)
