"""Runs with topological changes (issue 13): merge, split, swallowtails, segmentation, resume.

Constant normal speed (beta = F, w = 0) has an exact solution: the front at time t is the
offset by t of the initial region. Two disks expanding merge; a dumbbell shrinking splits.
"""

from __future__ import annotations

import csv
import json
import math
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pvhelper import require_pvpython, run_pvpython

from flow.io import read_series
from flow.kernels import find_intersection
from flow.measures import hausdorff_distance, manifold_distance
from flow.runner import run_case

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "cases"
FLOW = Path(sys.executable).parent / "flow"


def union_area(t: float, d: float = 2.5) -> float:
    """Area of the union of two disks of radius 1 + t with centres d apart."""
    r = 1.0 + t
    if d >= 2 * r:
        return 2 * math.pi * r**2
    lens = 2 * r**2 * math.acos(d / (2 * r)) - 0.5 * d * math.sqrt(4 * r**2 - d**2)
    return 2 * math.pi * r**2 - lens


def table_of(file: Path) -> list[dict]:
    with open(file, newline="") as f:
        return list(csv.DictReader(f))


def events_of(directory: Path) -> list[dict]:
    return table_of(directory / "events.csv")


def assert_no_crossing(directory: Path) -> None:
    series = read_series(directory)
    for i in range(len(series)):
        curves = series.curves(i)
        offsets = np.concatenate([[0], np.cumsum([len(c) for c in curves])]).astype(np.int64)
        x = np.ascontiguousarray(np.concatenate(curves))
        assert find_intersection(x, offsets) == (-1, -1), f"snapshot {i}, t = {series.times[i]}"


def merge_run(tmp_path: Path, spacing: float, end: float = 0.5) -> Path:
    out = tmp_path / f"merge-{spacing}"
    points = int(round(2 * math.pi / spacing))
    result = run_case(CASES / "topology-two-disks-merge", {
        "curves": [{"type": "circle", "radius": 1, "center": [-1.25, 0], "points": points,
                    "spacing": spacing},
                   {"type": "circle", "radius": 1, "center": [1.25, 0], "points": points,
                    "spacing": spacing}],
        "time.step": spacing / 8, "time.end": end, "output.every": 0.05}, output=out)
    assert result.status == "finished", result.message
    return out


@pytest.fixture(scope="module")
def merges(tmp_path_factory):
    root = tmp_path_factory.mktemp("merge")
    return {h: merge_run(root, h) for h in (0.1, 0.05, 0.025)}


def test_two_expanding_disks_merge_when_they_touch(merges):
    for spacing, out in merges.items():
        merged = [e for e in events_of(out) if e["event"] == "merge"]
        assert len(merged) == 1, events_of(out)
        assert abs(float(merged[0]["time"]) - 0.25) <= spacing, (spacing, merged)
        assert merged[0]["parents"] == "0;1" and merged[0]["children"] == "2"
        series = read_series(out)
        assert series.cell_array(-1, "curve_id").tolist() == [2]


def test_after_the_merge_the_area_follows_the_union_of_the_disks(merges):
    errors = {}
    for spacing, out in merges.items():
        series = read_series(out)
        t = float(series.times[-1])
        errors[spacing] = abs(float(series.field(-1, "area")) - union_area(t)) / union_area(t)
    spacings = sorted(errors, reverse=True)
    rates = [math.log2(errors[a] / errors[b]) for a, b in zip(spacings, spacings[1:])]
    assert errors[spacings[-1]] < 2e-3, errors
    assert min(rates) > 0.8, (errors, rates)


def test_swallowtails_are_cut_and_no_curve_ever_crosses(merges):
    for out in merges.values():
        assert any(e["event"] == "cut" for e in events_of(out))
        assert_no_crossing(out)


def test_a_shrinking_dumbbell_splits_into_the_inner_offsets_of_its_lobes(tmp_path):
    shapely = pytest.importorskip("shapely")  # noqa: F841 - a test dependency
    sys.path.insert(0, str(CASES / "topology-dumbbell-split"))
    try:
        from make_curve import H, dumbbell
    finally:
        sys.path.pop(0)
    spacing = 0.02
    out = tmp_path / "dumbbell"
    result = run_case(CASES / "topology-dumbbell-split",
                      {"curve.spacing": spacing, "time.step": spacing / 8, "time.end": 0.4,
                       "output.every": 0.05}, output=out)
    assert result.status == "finished", result.message
    # The neck's two sides meet along its length within one spacing of t = H: one split,
    # or a few where a sliver of the neck is pinched off (it then vanishes).
    splits = [e for e in events_of(out) if e["event"] == "split"]
    assert splits, events_of(out)
    assert all(abs(float(e["time"]) - H) <= spacing for e in splits), splits
    series = read_series(out)
    region = dumbbell()
    for i in range(len(series)):
        t = float(series.times[i])
        if t < H + 0.05:
            continue
        curves = series.curves(i)
        assert len(curves) == 2, (t, len(curves))
        exact = region.buffer(-t, quad_segs=256)
        lobes = sorted(exact.geoms, key=lambda g: g.centroid.x)
        for curve, lobe in zip(sorted(curves, key=lambda c: c[:, 0].mean()), lobes,
                               strict=True):
            reference = np.asarray(lobe.exterior.coords)[:-1]
            # Where the neck closed the front is reconnected by a chord up to half an edge
            # early: a local error of at most about a spacing; elsewhere O(h^2).
            assert hausdorff_distance(curve, reference) < 1.5 * spacing, t
            assert manifold_distance(curve, reference) < 5e-3 * lobe.area, t
    assert_no_crossing(out)


def test_one_contour_segments_every_object(tmp_path):
    sys.path.insert(0, str(CASES / "topology-segment-objects"))
    try:
        from make_image import inside
    finally:
        sys.path.pop(0)
    from matplotlib.path import Path as MatplotlibPath
    from scipy import ndimage

    out = tmp_path / "segment"
    result = run_case(CASES / "topology-segment-objects", output=out)
    assert result.status == "finished" and result.reason == "stationary", result.message
    series = read_series(out)
    curves = series.curves(-1)
    pixels = 600
    centres = (np.arange(pixels) + 0.5) / pixels * 3.0 - 1.5
    x1, x2 = np.meshgrid(centres, centres[::-1])
    labels, objects = ndimage.label(inside(x1, x2))
    assert len(curves) == objects == 4
    points = np.column_stack([x1.ravel(), x2.ravel()])
    matched = set()
    for curve in curves:
        region = MatplotlibPath(curve).contains_points(points).reshape(x1.shape)
        label = max(range(1, objects + 1), key=lambda k: (region & (labels == k)).sum())
        matched.add(label)
        target = labels == label
        assert (region & target).sum() / (region | target).sum() > 0.9
    assert matched == set(range(1, objects + 1))
    assert_no_crossing(out)


MERGE_ARGS = ["--set", "time.end=0.35", "--set", "time.step=0.002", "--set",
              "output.every=0.01", "--quiet"]


def flow_run(out: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(FLOW), "run", str(CASES / "topology-two-disks-merge"), "--output",
                           str(out), *MERGE_ARGS, *extra], capture_output=True, text=True,
                          timeout=600, check=False)


@pytest.fixture(scope="module")
def merge_reference(tmp_path_factory) -> Path:
    reference = tmp_path_factory.mktemp("merge") / "ref"
    done = flow_run(reference)
    assert done.returncode == 0, done.stderr
    return reference


def assert_same_run(got_dir: Path, want_dir: Path) -> None:
    want, got = read_series(want_dir), read_series(got_dir)
    assert list(got.times) == list(want.times)
    for i in range(len(want)):
        np.testing.assert_allclose(got.points(i), want.points(i), rtol=0, atol=1e-12)
        assert got.cell_array(i, "curve_id").tolist() == want.cell_array(i, "curve_id").tolist()
    assert events_of(got_dir) == events_of(want_dir)
    assert table_of(got_dir / "curves.csv") == table_of(want_dir / "curves.csv")
    got, want = ([{k: v for k, v in row.items() if k != "wall_time"}
                  for row in table_of(d / "history.csv")] for d in (got_dir, want_dir))
    assert got == want


def test_kill_and_resume_across_a_merge_give_the_uninterrupted_run(merge_reference, tmp_path):
    merged_at = float(next(e for e in events_of(merge_reference)
                           if e["event"] == "merge")["time"])
    out = tmp_path / "killed"
    process = subprocess.Popen([str(FLOW), "run", str(CASES / "topology-two-disks-merge"),
                                "--output", str(out), *MERGE_ARGS], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline and process.poll() is None:
        if (out / "curve.pvd").exists() and len(read_series(out)) > 0 and float(
                read_series(out).times[-1]) > merged_at + 0.01:
            break
        time.sleep(0.05)
    process.send_signal(signal.SIGKILL)
    process.communicate(timeout=60)
    done = flow_run(out, "--resume")
    assert done.returncode == 0, done.stderr
    assert_same_run(out, merge_reference)


def test_a_kill_after_the_end_state_was_written_resumes_to_the_same_series(merge_reference,
                                                                           tmp_path):
    # The end state t = 0.35 is written out of cadence (35 * 0.01 > 0.35 in floating point);
    # a kill before run.json says "finished" leaves it as the last snapshot of a running run.
    # The resume continues from it, takes no step, and must write it again.
    out = tmp_path / "killed-at-the-end"
    shutil.copytree(merge_reference, out)
    record = json.loads((out / "run.json").read_text())
    record.update(status="running", reason="running")
    (out / "run.json").write_text(json.dumps(record))
    done = flow_run(out, "--resume")
    assert done.returncode == 0, done.stderr
    assert_same_run(out, merge_reference)


PVPYTHON_CELLS = r"""
import json, sys
from paraview import servermanager
from paraview.simple import PVDReader
reader = PVDReader(FileName=sys.argv[1])
reader.UpdatePipelineInformation()
out = []
for t in reader.TimestepValues:
    reader.UpdatePipeline(time=t)
    data = servermanager.Fetch(reader)
    ids = data.GetCellData().GetArray("curve_id")
    out.append([data.GetNumberOfCells(), [int(ids.GetTuple(i)[0])
                                          for i in range(ids.GetNumberOfTuples())]])
print("RESULT " + json.dumps(out))
"""


def test_paraview_sees_the_number_of_cells_change(merges, tmp_path):
    require_pvpython()
    out = merges[0.1]
    done = run_pvpython(PVPYTHON_CELLS, out / "curve.pvd", workdir=tmp_path, timeout=180)
    assert done.returncode == 0, done.stderr
    import json

    cells = json.loads(done.stdout.split("RESULT ", 1)[1])
    assert cells[0] == [2, [0, 1]]
    assert cells[-1] == [1, [2]]
