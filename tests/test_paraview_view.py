"""postprocess/paraview_view.py's state files open right, in the real ParaView (pvpython 5.11).

A state is written (without a display) for a small case with N = 200 points, the output is
moved away, and the state is loaded with ``LoadState(..., data_directory=...)`` under
``xvfb-run``: it must find the moved files, show the last time (the animation scene's time),
colour by the range of that time (or of the whole run, as asked), size the glyphs from the edge
lengths so that neighbours never touch, and render a screenshot in which the curve's pixels lie
where the final curve is, the legend beside it, axis labels and the time around it. The
committed example state of the README's case loads the same way.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest
from flowhelper import run_flow, run_new_case
from pvhelper import require_pvpython, run_pvpython, run_with_display

import flow

pytestmark = pytest.mark.paraview

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = (ROOT / "postprocess" / "paraview_view.py").read_text(encoding="utf-8")
EXAMPLE_CASE = ROOT / "cases" / "fig4a-curvature-left"
EXAMPLE_STATE = EXAMPLE_CASE / "paraview.pvsm"
SIZE = (800, 600)
CASE_YAML = """\
curve: {type: fig3-left, points: 200}
velocity: {law: curvature}
time: {end: 0.005}
output: {every: 0.001}
"""

# Loads the state argv[1] with data_directory=argv[2], reports what it shows as one JSON line
# and saves a screenshot to argv[3]. ParaView's Programmable Filter rebinds min/max/abs/sum in
# __main__ once it runs, so nothing below computes with them: the test does the arithmetic.
LOAD = r"""
import json
import sys

from paraview import servermanager as sm
from paraview.simple import *

state, data_directory, png = sys.argv[1:4]
LoadState(state, data_directory=data_directory)
scene, keeper, view = GetAnimationScene(), GetTimeKeeper(), GetActiveView()
sources = {key[0]: proxy for key, proxy in GetSources().items()}
reader = [p for p in sources.values() if p.GetXMLName() == "PVDReader"][0]
t = float(scene.AnimationTime)

def at_time(proxy):
    forced = ForceTime(Input=proxy, ForcedTime=t, IgnorePipelineTime=1)
    data = sm.Fetch(forced)
    Delete(forced)
    return data

sizes = at_time(sources["glyph size"])
clock = at_time(sources["time"])
lut = GetColorTransferFunction("curvature")
legend = GetScalarBar(lut, view)
grid = view.AxesGrid
# No Render() here: paraview.simple's first Render() resets the camera the state restored.
SaveScreenshot(png, view, ImageResolution=[int(v) for v in view.ViewSize],
               TransparentBackground=0)
glyph_size = sizes.GetPointData().GetArray("glyph_size")
print("RESULT " + json.dumps({
    "scene_time": t,
    "keeper_time": float(keeper.Time),
    "play_mode": str(scene.PlayMode).strip("'"),
    "file_name": str(reader.FileName),
    "times": [float(v) for v in reader.TimestepValues],
    "text": clock.GetColumnByName("Text").GetValue(0),
    "points": [list(sizes.GetPoint(i)) for i in range(sizes.GetNumberOfPoints())],
    "glyph_size": [glyph_size.GetValue(i) for i in range(glyph_size.GetNumberOfTuples())],
    "lut_range": [float(lut.RGBPoints[0]), float(lut.RGBPoints[len(lut.RGBPoints) - 4])],
    "rescale_mode": str(lut.AutomaticRescaleRangeMode).strip("'"),
    "legend_visible": int(legend.Visibility),
    "legend_position": [float(v) for v in legend.Position],
    "axes": [int(grid.Visibility), str(grid.XTitle), str(grid.YTitle)],
    "focal": [float(v) for v in view.CameraFocalPoint],
    "scale": float(view.CameraParallelScale),
    "size": [int(v) for v in view.ViewSize],
}))
Disconnect()
"""


@pytest.fixture(scope="module")
def case(tmp_path_factory) -> Path:
    return run_new_case(tmp_path_factory.mktemp("view") / "n200", CASE_YAML)


def write_state(case: Path, tmp_path: Path, *extra: str) -> tuple[Path, dict]:
    """``paraview_view.py CASE --state`` without a display; returns the state and its camera."""
    require_pvpython()
    state, camera = case / "output" / "curve.pvsm", tmp_path / "camera.json"
    done = run_pvpython(SCRIPT, case, "--state", state, "--size", "x".join(map(str, SIZE)),
                        "--camera-json", camera, *extra, workdir=tmp_path, timeout=240)
    assert done.returncode == 0, f"{done.stdout}\n{done.stderr}"
    return state, json.loads(camera.read_text())


def move_output(case: Path, tmp_path: Path) -> Path:
    """Move the output of ``case`` (state included) somewhere else and delete ``case``: nothing
    is left at the old place to be found."""
    moved = tmp_path / "elsewhere" / "copy-of-output"
    moved.parent.mkdir()
    shutil.move(case / "output", moved)
    shutil.rmtree(case)
    return moved


def load_state(state: Path, data_directory: Path, tmp_path: Path) -> tuple[dict, np.ndarray]:
    png = tmp_path / "loaded.png"
    done = run_with_display(lambda: run_pvpython(LOAD, state, data_directory, png, xvfb=True,
                                                 workdir=tmp_path, timeout=240))
    assert done.returncode == 0, f"{done.stdout}\n{done.stderr}"
    result = json.loads(done.stdout.split("RESULT ", 1)[1])
    return result, iio.imread(png)[:, :, :3]


def to_pixels(xy: np.ndarray, focal, scale: float, size) -> np.ndarray:
    """World (x, y) to pixel (column, row from the top) for the parallel camera from +z."""
    width, height = size
    per_pixel = 2.0 * scale / height
    return np.column_stack([0.5 * width + (xy[:, 0] - focal[0]) / per_pixel,
                            0.5 * height - (xy[:, 1] - focal[1]) / per_pixel])


def coverage(mask: np.ndarray, pixels: np.ndarray, radius: int = 2) -> float:
    """Fraction of ``pixels`` with a True pixel of ``mask`` within ``radius``."""
    rows, cols = mask.shape
    hits = 0
    for col, row in np.rint(pixels).astype(int):
        r0, r1 = max(row - radius, 0), min(row + radius + 1, rows)
        c0, c1 = max(col - radius, 0), min(col + radius + 1, cols)
        hits += bool(r1 > r0 and c1 > c0 and mask[r0:r1, c0:c1].any())
    return hits / len(pixels)


def expected_glyph_size(x: np.ndarray, cap: float) -> np.ndarray:
    r = np.linalg.norm(x - np.roll(x, 1, axis=0), axis=1)  # edge i joins points i-1 and i
    return np.minimum(0.6 * np.minimum(r, np.roll(r, -1)), cap)


def test_state_from_a_moved_output_opens_at_the_last_time(case, tmp_path):
    series = flow.read_series(case)
    mine = shutil.copytree(case, tmp_path / "case")
    state, camera = write_state(mine, tmp_path)
    text = state.read_text(encoding="utf-8")
    assert 'value="curve.pvd"' in text  # relative to the state's directory
    assert str(mine) not in text and str(tmp_path) not in text
    moved = move_output(mine, tmp_path)
    result, image = load_state(moved / "curve.pvsm", moved, tmp_path)

    # The moved copy was found, and the state shows the last time.
    assert Path(result["file_name"]) == moved / "curve.pvd"
    assert result["times"] == pytest.approx(list(series.times), rel=1e-15)
    last = series.times[-1]
    assert result["scene_time"] == pytest.approx(last, rel=1e-12)
    assert result["keeper_time"] == pytest.approx(last, rel=1e-12)
    assert result["play_mode"] == "Snap To TimeSteps"
    assert result["text"] == f"t = {last:.6g}"

    # The colour range is the final curvature's, and follows the time.
    k = series.point_array(-1, "curvature")
    assert result["lut_range"] == pytest.approx([k.min(), k.max()], rel=1e-9)
    assert result["rescale_mode"] == "Clamp and update every timestep"

    # Glyphs: 0.6 of the shorter edge at each vertex (capped), so that at N = 200 two
    # neighbouring glyphs never touch: their radii add up to less than the edge between them.
    x = series.points(-1)
    np.testing.assert_array_equal(np.array(result["points"])[:, :2], x)
    bounds = camera["bounds"]
    cap = 0.012 * max(bounds[1] - bounds[0], bounds[3] - bounds[2])
    size = np.array(result["glyph_size"])
    np.testing.assert_allclose(size, expected_glyph_size(x, cap), rtol=1e-12)
    r = np.linalg.norm(x - np.roll(x, 1, axis=0), axis=1)
    assert np.all(0.5 * (size + np.roll(size, 1)) < r)
    assert np.mean(size < cap) > 0.5  # the edges, not the cap, set most sizes here

    check_picture(image, result, x, camera)


def check_picture(image: np.ndarray, result: dict, x: np.ndarray, camera: dict) -> None:
    """The curve's pixels where the final curve is, the legend beside it, text around it."""
    width, height = result["size"]
    assert image.shape[:2] == (height, width)
    pixels = to_pixels(x, result["focal"], result["scale"], (width, height))
    ink = image.min(axis=2) < 200  # anything not white
    coloured = (image.max(axis=2).astype(int) - image.min(axis=2)) > 60  # viridis, not grey
    assert coverage(ink, pixels) > 0.97
    mirrored = pixels.copy()
    mirrored[:, 0] = 2 * pixels[:, 0].mean() - mirrored[:, 0]
    assert coverage(coloured, mirrored, radius=1) < 0.9
    # The coloured pixels left of the legend span the curve's box (not the initial curve's,
    # drawn grey, nor an earlier time's).
    legend_left = int(result["legend_position"][0] * width)
    rows, cols = np.nonzero(coloured[:, :legend_left])
    box = [pixels[:, 0].min(), pixels[:, 1].min(), pixels[:, 0].max(), pixels[:, 1].max()]
    np.testing.assert_allclose([cols.min(), rows.min(), cols.max(), rows.max()], box, atol=4)
    # The legend stands beside the curve (right of it, apart) and is drawn.
    assert result["legend_visible"] == 1 and legend_left > box[2] + 10
    assert coloured[:, legend_left:].sum() > 0.005 * width * height
    # Axes with labels below and left of the evolution's box, the time above it.
    assert result["axes"] == [1, "x", "y"]
    # Text: grey ink (anti-aliased dark labels), not the curve's colours.
    dark = (image.max(axis=2) < 200) & ~coloured
    b = camera["bounds"]
    corners = to_pixels(np.array([[b[0], b[2]], [b[1], b[3]]]), result["focal"],
                        result["scale"], (width, height))
    left, bottom = int(corners[0, 0]), int(corners[0, 1])
    right, top = int(corners[1, 0]), int(corners[1, 1])
    assert dark[bottom + 4:, left:right].sum() > 100, "no x-axis labels below the curves"
    assert dark[top:bottom, :left - 4].sum() > 100, "no y-axis labels left of the curves"
    assert dark[:top - 2, left:right].sum() > 50, "no time label above the curves"


def test_state_with_the_run_range_keeps_it(case, tmp_path):
    series = flow.read_series(case)
    state, camera = write_state(shutil.copytree(case, tmp_path / "case"), tmp_path,
                                "--range", "run")
    result, _ = load_state(state, state.parent, tmp_path)
    all_k = np.concatenate([series.point_array(i, "curvature") for i in range(len(series))])
    assert camera["color_range"] == pytest.approx([all_k.min(), all_k.max()], rel=1e-9)
    assert result["lut_range"] == pytest.approx([all_k.min(), all_k.max()], rel=1e-9)
    assert result["rescale_mode"] == "Never"


def test_committed_example_state_loads_a_fresh_run_of_its_case(tmp_path):
    """cases/fig4a-curvature-left/paraview.pvsm names its data relative to the case directory
    (output/curve.pvd) and loads wherever the case is, here a copy run at a reduced size."""
    text = EXAMPLE_STATE.read_text(encoding="utf-8")
    assert 'value="output/curve.pvd"' in text
    for prefix in ("/work/", "/tmp/", "/home/", "/root/", str(ROOT)):
        assert prefix not in text, f"{EXAMPLE_STATE.name} holds an absolute path ({prefix})"
    copy = tmp_path / "fig4a-curvature-left"
    copy.mkdir()
    shutil.copy(EXAMPLE_CASE / "case.yaml", copy)
    shutil.copy(EXAMPLE_STATE, copy)
    proc = run_flow("run", str(copy), "--quiet", "--set", "curve.points=40",
                    "--set", "time.end=0.02")
    assert proc.returncode == 0, proc.stderr
    series = flow.read_series(copy)
    result, image = load_state(copy / EXAMPLE_STATE.name, copy, tmp_path)
    assert Path(result["file_name"]) == copy / "output" / "curve.pvd"
    assert result["times"] == pytest.approx(list(series.times), rel=1e-15)
    # The saved time is the full run's last; the reader shows the last snapshot it has.
    assert result["scene_time"] >= series.times[-1]
    np.testing.assert_array_equal(np.array(result["points"])[:, :2], series.points(-1))
    assert (image.min(axis=2) < 200).mean() > 0.005

