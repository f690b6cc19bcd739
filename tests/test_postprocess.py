"""The postprocess/ scripts draw the right thing in the right place.

One small case (fig3-left, N = 64, beta = k, 11 snapshots) is run once; every script then runs in
a subprocess, as a user runs it, and its image is checked: it exists, has the requested size, is
not blank, and its ink lies where the data are. The scripts write, with ``--axes-json``, the pixel
box and data limits of each axes (the ParaView script: its camera), so data can be mapped to
pixels; the checks are run once more on mirrored or shifted data, where they must fail, so a
curve drawn in the wrong place cannot pass.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest
from scipy import ndimage

import flow
from flowhelper import run_new_case
from pvhelper import clean_environment, require_pvpython, run_pvpython, run_with_display

ROOT = Path(__file__).resolve().parents[1]
POSTPROCESS = ROOT / "postprocess"
CASE_YAML = """\
curve: {type: fig3-left, points: 64}
velocity: {law: curvature}
time: {end: 0.05}
output: {every: 0.005}
"""
SCRIPTS = ["evolution_figure.py", "history_plot.py", "redistribution_plot.py", "eoc_plot.py",
           "animate.py"]


# -- running -------------------------------------------------------------------------------

def run_script(name: str, *args: str | os.PathLike[str], expect: int = 0
               ) -> subprocess.CompletedProcess[str]:
    """``python postprocess/<name> *args`` in a subprocess; assert its exit code."""
    proc = subprocess.run([sys.executable, str(POSTPROCESS / name), *map(str, args)],
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == expect, (
        f"{name} {' '.join(map(str, args))}: exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}")
    return proc


@pytest.fixture(scope="module")
def case(tmp_path_factory) -> Path:
    return run_new_case(tmp_path_factory.mktemp("postprocess") / "small", CASE_YAML)


@pytest.fixture(scope="module")
def series(case):
    s = flow.read_series(case)
    assert len(s) == 11
    return s


# -- image checks --------------------------------------------------------------------------

def read_rgb(path: Path, size: tuple[int, int]) -> np.ndarray:
    """The image as (H, W, 3) uint8, asserting its size is ``size`` = (W, H)."""
    image = iio.imread(path)
    assert image.shape[:2] == (size[1], size[0]), f"{path}: {image.shape} for {size}"
    return image[:, :, :3]


def assert_not_blank(image: np.ndarray) -> None:
    colours = np.unique(image.reshape(-1, 3), axis=0)
    assert len(colours) > 20, f"only {len(colours)} colours"
    assert image.std() > 5.0
    assert ink(image).mean() > 0.002


def ink(image: np.ndarray) -> np.ndarray:
    """Pixels drawn on the white background (anything clearly not white)."""
    return image.min(axis=2) < 180


def dark(image: np.ndarray) -> np.ndarray:
    return image.max(axis=2) < 90


def to_pixels(geometry: dict, xy: np.ndarray) -> np.ndarray:
    """Data (x, y) of one axes to pixel (column, row), origin top-left (see postprocess/_common)."""
    left, top, right, bottom = geometry["bbox"]

    def fraction(v, lim, scale):
        a, b = lim
        if scale == "log":
            v, a, b = np.log10(v), np.log10(a), np.log10(b)
        return (v - a) / (b - a)

    col = left + fraction(xy[:, 0], geometry["xlim"], geometry["xscale"]) * (right - left)
    row = bottom - fraction(xy[:, 1], geometry["ylim"], geometry["yscale"]) * (bottom - top)
    return np.column_stack([col, row])


def densify(pixels: np.ndarray, closed: bool) -> np.ndarray:
    """Points every 0.25 px along a polyline through ``pixels``."""
    if closed:
        pixels = np.vstack([pixels, pixels[:1]])
    out = [pixels[:1]]
    for a, b in zip(pixels[:-1], pixels[1:], strict=True):
        n = max(2, int(np.ceil(np.hypot(*(b - a)) * 4)))
        out.append(a + np.linspace(0, 1, n)[1:, None] * (b - a))
    return np.vstack(out)


def distance_map(shape: tuple[int, int], polylines: list[np.ndarray], closed: bool) -> np.ndarray:
    """Distance in pixels from every pixel to the nearest of the rasterized polylines."""
    mask = np.zeros(shape, dtype=bool)
    for line in polylines:
        p = np.round(densify(line, closed)).astype(int)
        keep = (p[:, 0] >= 0) & (p[:, 0] < shape[1]) & (p[:, 1] >= 0) & (p[:, 1] < shape[0])
        mask[p[keep, 1], p[keep, 0]] = True
    return ndimage.distance_transform_edt(~mask)


def placement(image_ink: np.ndarray, polylines: list[np.ndarray], box: list[float], *,
              closed: bool = True, reach: float = 3.0, margin: int = 5) -> tuple[float, float]:
    """How well the ink in ``box`` matches the polylines (pixel coordinates).

    Returns ``(covered, explained)``: the fraction of points along the polylines with ink within
    ``reach`` px, and the fraction of ink pixels inside ``box`` (shrunk by ``margin`` px to leave
    out the frame) within ``2 reach`` px of a polyline.
    """
    ink_distance = ndimage.distance_transform_edt(~image_ink)
    samples = np.vstack([densify(line, closed) for line in polylines])
    rows = np.clip(np.round(samples[:, 1]).astype(int), 0, image_ink.shape[0] - 1)
    cols = np.clip(np.round(samples[:, 0]).astype(int), 0, image_ink.shape[1] - 1)
    covered = float(np.mean(ink_distance[rows, cols] <= reach))
    left, top, right, bottom = (int(round(v)) for v in box)
    window = np.zeros_like(image_ink)
    window[top + margin:bottom - margin, left + margin:right - margin] = True
    inside = image_ink & window
    to_curve = distance_map(image_ink.shape, polylines, closed)
    explained = float(np.mean(to_curve[inside] <= 2 * reach)) if inside.any() else 0.0
    return covered, explained


def mirrored(xy: np.ndarray) -> np.ndarray:
    """The curve mirrored about the vertical line through its centre (x -> -x)."""
    c = 0.5 * (xy[:, 0].min() + xy[:, 0].max())
    return np.column_stack([2 * c - xy[:, 0], xy[:, 1]])


def assert_placed(image_ink, polylines, box, *, wrong, closed=True, reach=3.0,
                  covered=0.95, explained=0.95) -> None:
    """The polylines are drawn (and nothing else in the box); each of ``wrong`` is not."""
    c, e = placement(image_ink, polylines, box, closed=closed, reach=reach)
    assert c >= covered and e >= explained, f"covered {c:.3f}, explained {e:.3f}"
    for name, other in wrong.items():
        c, e = placement(image_ink, other, box, closed=closed, reach=reach)
        assert c < covered or e < explained, f"{name} passes too: covered {c:.3f}, {e:.3f}"


def geometry(path: Path) -> dict:
    return json.loads(path.read_text(encoding="utf-8"))


def draw(script: str, source: Path, out: Path, size: tuple[int, int], *options: str
         ) -> tuple[np.ndarray, dict]:
    """``script source *options`` into the image ``out`` of ``size`` = (W, H), with its axes
    (``--axes-json``, next to ``out``); the image, checked for its size and not blank, and the
    axes geometry."""
    axes_json = out.with_suffix(".json")
    run_script(script, source, *options, "--out", out, "--size", f"{size[0]}x{size[1]}",
               "--axes-json", axes_json)
    image = read_rgb(out, size)
    assert_not_blank(image)
    return image, geometry(axes_json)


# -- every script ----------------------------------------------------------------------------

@pytest.mark.parametrize("script", SCRIPTS)
def test_help(script):
    proc = run_script(script, "--help")
    assert "usage:" in proc.stdout and "--out" in proc.stdout and "--size" in proc.stdout


@pytest.mark.parametrize("script", ["evolution_figure.py", "history_plot.py",
                                    "redistribution_plot.py", "animate.py", "eoc_plot.py"])
def test_missing_case_is_one_clear_line(script, tmp_path):
    proc = run_script(script, tmp_path / "nowhere", expect=2)
    assert "error:" in proc.stderr and "nowhere" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_bad_size_is_refused(case):
    proc = run_script("evolution_figure.py", case, "--size", "12x", expect=2)
    assert "WIDTHxHEIGHT" in proc.stderr


# -- evolution_figure ------------------------------------------------------------------------

def test_evolution_figure_draws_the_curves_where_they_are(case, series, tmp_path):
    image, g = draw("evolution_figure.py", case, tmp_path / "evolution.png", (900, 700))
    assert g["size"] == [900, 700] and set(g["axes"]) == {"evolution", "final", "colorbar"}
    marks = ink(image)
    final = series.points(-1)
    box = g["axes"]["final"]
    assert_placed(marks, [to_pixels(box, final)], box["bbox"], wrong={
        "mirrored": [to_pixels(box, mirrored(final))],
        "shifted": [to_pixels(box, final) + [12.0, 0.0]],
    })
    # The evolution panel: every snapshot's points (mu = 1 for 11 snapshots), nothing else.
    box = g["axes"]["evolution"]
    curves = [to_pixels(box, series.points(i)) for i in range(len(series))]
    assert_placed(marks, curves, box["bbox"], covered=0.9, wrong={
        "mirrored": [to_pixels(box, mirrored(series.points(i))) for i in range(len(series))],
        "shifted": [c + [0.0, 10.0] for c in curves],
    })
    # The final panel is fitted to the final curve alone: it spans most of the panel.
    left, top, right, bottom = g["axes"]["final"]["bbox"]
    span = np.ptp(to_pixels(g["axes"]["final"], final), axis=0).max()
    assert 0.75 * min(right - left, bottom - top) < span < min(right - left, bottom - top)


def test_evolution_figure_default_output_and_black_style(case, tmp_path):
    proc = run_script("evolution_figure.py", case, "--color", "none", "--size", "600x450",
                      "--axes-json", tmp_path / "axes.json")
    out = case / "output" / "evolution.png"
    assert proc.stdout.strip().endswith(str(out.relative_to(case.parent))) or out.exists()
    image = read_rgb(out, (600, 450))
    assert_not_blank(image)
    assert "colorbar" not in geometry(tmp_path / "axes.json")["axes"]
    # Black points and grey lines only: no saturated colour anywhere.
    spread = image.max(axis=2).astype(int) - image.min(axis=2)
    assert spread.max() < 40


@pytest.mark.parametrize(("suffix", "magic"), [(".pdf", b"%PDF"), (".svg", b"<svg")])
def test_evolution_figure_vector_formats(case, tmp_path, suffix, magic):
    out = tmp_path / f"evolution{suffix}"
    run_script("evolution_figure.py", case, "--out", out, "--color", "tangential_velocity")
    head = out.read_bytes()[:2000]
    assert magic in head


# -- history_plot ------------------------------------------------------------------------------

def exact_line_share(image, g, history, law_area0):
    """Share of points along A0 - 2 pi t (area panel) with a dark pixel within 1.5 px."""
    box = g["axes"]["area"]
    t = np.linspace(history["time"][0], history["time"][-1], 400)
    pixels = to_pixels(box, np.column_stack([t, law_area0 - 2 * np.pi * t]))
    near = ndimage.distance_transform_edt(~dark(image))
    rows = np.round(pixels[:, 1]).astype(int)
    cols = np.round(pixels[:, 0]).astype(int)
    return float(np.mean(near[rows, cols] <= 1.5))


def test_history_plot_panels_and_exact_area_law(case, tmp_path):
    image, g = draw("history_plot.py", case, tmp_path / "history.png", (1000, 800))
    assert set(g["axes"]) == {"length", "area", "edges", "dt"}
    history = flow.read_history(case / "output" / "history.csv")
    marks = ink(image)
    for panel, column in [("length", "length"), ("area", "area")]:
        box = g["axes"][panel]
        xy = np.column_stack([history["time"], history[column]])
        assert_placed(marks, [to_pixels(box, xy)], box["bbox"], closed=False, explained=0.0,
                      wrong={"reversed": [to_pixels(box, np.column_stack(
                          [history["time"], history[column][::-1]]))]})
    area0 = float(history["area"][0])
    assert exact_line_share(image, g, history, area0) > 0.35   # a dashed black line

    # Without an exact law (another law in run.json) the dashed line is not drawn.
    other = tmp_path / "other"
    shutil.copytree(case / "output", other)
    record = json.loads((other / "run.json").read_text())
    record["case"]["velocity"]["law"] = "power"
    (other / "run.json").write_text(json.dumps(record))
    image2, g2 = draw("history_plot.py", other, tmp_path / "h2.png", (1000, 800))
    assert exact_line_share(image2, g2, history, area0) < 0.1


# -- redistribution_plot -----------------------------------------------------------------------

def test_redistribution_lines_follow_the_final_profile(case, series, tmp_path):
    image, g = draw("redistribution_plot.py", case, tmp_path / "lines.png", (800, 600))
    box = g["axes"]["plot"]
    for i in (0, len(series) - 1):
        xy = np.column_stack([arc_length(series.points(i)),
                              series.point_array(i, "relative_local_length")])
        c, _ = placement(ink(image), [to_pixels(box, xy)], box["bbox"], closed=False)
        assert c > 0.95, f"snapshot {i}: covered {c:.3f}"
    # The initial profile is far from r_phi = 1; upside down it is not drawn.
    upside = np.column_stack([arc_length(series.points(0)),
                              2.0 - series.point_array(0, "relative_local_length")])
    c, _ = placement(ink(image), [to_pixels(box, upside)], box["bbox"], closed=False)
    assert c < 0.8


def arc_length(x: np.ndarray) -> np.ndarray:
    """Normalized arc length of each vertex from vertex 0 (computed here, not by the script)."""
    r = np.linalg.norm(np.diff(np.vstack([x, x[:1]]), axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(r[:-1])]) / r.sum()


def test_redistribution_image_fills_its_axes(case, tmp_path):
    image, axes = draw("redistribution_plot.py", case, tmp_path / "image.png", (640, 480),
                       "--style", "image", "--array", "local_length")
    g = axes["axes"]["plot"]
    left, top, right, bottom = (int(round(v)) for v in g["bbox"])
    inside = image[top + 3:bottom - 3, left + 3:right - 3]
    assert ink(inside).mean() > 0.99              # the image covers the axes
    assert g["ylim"][0] < 0.0 < 0.05 < g["ylim"][1]  # rows span the snapshot times
    # The local length shrinks with the curve: early rows differ from late rows.
    assert np.abs(inside[-5].astype(int) - inside[5].astype(int)).mean() > 10


# -- eoc_plot -----------------------------------------------------------------------------------

EPS = [0.0, 0.1, 0.5]
NS = [16, 32, 64, 128]


def error(eps: float, n: int) -> float:
    return (1 + 4 * eps) * 2.0 * n ** -2.0 * (1 + 1.0 / n)


@pytest.fixture
def study(tmp_path) -> Path:
    """A study directory with a tidy output/results.csv as `flow study` writes it."""
    out = tmp_path / "study" / "output"
    out.mkdir(parents=True)
    rows = []
    for eps in EPS:
        for n in NS:
            for measure, scale in [("E_p2_q2", 1.0), ("E_pinf_qinf", 3.0)]:
                rows.append({"curve.points": n, "tangential.epsilon": eps, "measure": measure,
                             "value": repr(scale * error(eps, n))})
    rows.append({"curve.points": 256, "tangential.epsilon": 0.5, "measure": "E_p2_q2",
                 "value": ""})  # a failed run
    with open(out / "results.csv", "w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return out.parent


def test_eoc_plot_points_lines_and_table(study, tmp_path):
    axes_json = tmp_path / "axes.json"
    proc = run_script("eoc_plot.py", study, "--measure", "E_p2_q2", "--size", "800x640",
                      "--axes-json", axes_json)
    out = study / "output" / "eoc_E_p2_q2.png"
    image = read_rgb(out, (800, 640))
    assert_not_blank(image)
    table = [line.split() for line in proc.stdout.splitlines()[1:-1]]
    assert len(table) == len(EPS) * len(NS)
    rates = [float(row[-1]) for row in table if row[-1] != "-"]
    assert len(rates) == len(EPS) * (len(NS) - 1)
    assert all(1.95 < r < 2.05 for r in rates)
    box = geometry(axes_json)["axes"]["plot"]
    assert box["xscale"] == box["yscale"] == "log"
    marks = ink(image)
    for eps in EPS:
        xy = np.array([[n, error(eps, n)] for n in NS])
        assert_placed(marks, [to_pixels(box, xy)], box["bbox"], closed=False, explained=0.0,
                      wrong={"1.7x larger": [to_pixels(box, xy * [1.0, 1.7])]})


def test_eoc_plot_unknown_measure(study):
    proc = run_script("eoc_plot.py", study, "--measure", "E_p9_q9", expect=2)
    assert "E_p9_q9" in proc.stderr and "E_p2_q2" in proc.stderr


# -- animate --------------------------------------------------------------------------------------

def test_animate_gif_frames(case, series, tmp_path):
    out, axes_json = tmp_path / "movie.gif", tmp_path / "axes.json"
    run_script("animate.py", case, "--out", out, "--frames", "6", "--size", "480x360",
               "--axes-json", axes_json)
    frames = iio.imread(out, index=None)
    assert frames.shape[:3] == (6, 360, 480)
    first, last = frames[0][:, :, :3], frames[-1][:, :, :3]
    assert_not_blank(last)
    assert np.abs(first.astype(int) - last.astype(int)).mean() > 0.5
    box = geometry(axes_json)["axes"]["plot"]
    final = series.points(-1)
    c, _ = placement(ink(last), [to_pixels(box, final)], box["bbox"])
    assert c > 0.95
    c, _ = placement(ink(last), [to_pixels(box, mirrored(final))], box["bbox"])
    assert c < 0.9


def test_animate_mp4_needs_ffmpeg(case, tmp_path):
    import importlib.util

    if importlib.util.find_spec("imageio_ffmpeg") is not None:
        run_script("animate.py", case, "--out", tmp_path / "m.mp4", "--frames", "4",
                   "--size", "320x240")
        assert (tmp_path / "m.mp4").stat().st_size > 0
    else:
        proc = run_script("animate.py", case, "--out", tmp_path / "m.mp4", expect=2)
        assert "imageio-ffmpeg" in proc.stderr and ".gif" in proc.stderr


# -- paraview_view ------------------------------------------------------------

@pytest.mark.paraview
def test_paraview_screenshot_and_state(case, series, tmp_path):
    require_pvpython()
    shot, state, camera = tmp_path / "pv.png", tmp_path / "curve.pvsm", tmp_path / "camera.json"
    script = (POSTPROCESS / "paraview_view.py").read_text(encoding="utf-8")
    proc = run_with_display(lambda: run_pvpython(
        script, case, "--screenshot", shot, "--state", state, "--size", "640x480",
        "--camera-json", camera, xvfb=True, timeout=180))
    assert proc.returncode == 0, proc.stderr
    image = read_rgb(shot, (640, 480))
    assert_not_blank(image)
    cam = json.loads(camera.read_text())
    assert cam["time"] == pytest.approx(series.times[-1])
    # Parallel projection from +z: world y in [cy - s, cy + s] over the height.
    (cx, cy), s = cam["center"], cam["parallel_scale"]

    def pixels(xy):
        return np.column_stack([320 + (xy[:, 0] - cx) / s * 240, 240 - (xy[:, 1] - cy) / s * 240])

    final = series.points(-1)
    c, _ = placement(ink(image), [pixels(final)], [0, 0, 640, 480])
    assert c > 0.95
    c, _ = placement(ink(image), [pixels(mirrored(final))], [0, 0, 640, 480])
    assert c < 0.9
    # The camera holds the whole evolution: the initial curve is inside the picture.
    p0 = pixels(series.points(0))
    assert p0.min() >= 0 and p0[:, 0].max() < 640 and p0[:, 1].max() < 480
    text = state.read_text(encoding="utf-8")
    assert "PVDReader" in text and "curve.pvd" in text


@pytest.mark.paraview
def test_paraview_gui_script_builds_the_view(case, tmp_path):
    """``FLOW_CASE=CASE_DIR paraview --script=postprocess/paraview_view.py`` in the GUI."""
    require_pvpython()
    paraview = shutil.which("paraview")
    xvfb_run = shutil.which("xvfb-run")
    if paraview is None or xvfb_run is None:
        if os.environ.get("CI") == "true":
            pytest.fail("paraview and xvfb-run are required on CI")
        pytest.skip("paraview GUI or xvfb-run not installed")
    report = tmp_path / "gui.json"
    # Run the script as the GUI does (sys.argv == ['']), then report what it built.
    probe = tmp_path / "probe.py"
    probe.write_text(
        "import json\n"
        f"exec(compile(open({str(POSTPROCESS / 'paraview_view.py')!r}).read(), 'paraview_view.py',"
        " 'exec'), {'__name__': '__main__'})\n"
        "from paraview import simple as pvs\n"
        "view = pvs.GetActiveView()\n"
        f"json.dump({{'sources': sorted(k[0] for k in pvs.GetSources()),"
        " 'mode': str(view.InteractionMode), 'scale': float(view.CameraParallelScale)},"
        f" open({str(report)!r}, 'w'))\n", encoding="utf-8")
    env = clean_environment(xvfb=True)
    env["FLOW_CASE"] = str(case)
    proc = run_with_display(lambda: subprocess.run(
        [xvfb_run, "-a", paraview, f"--script={probe}", "--exit"], env=env, cwd=tmp_path,
        capture_output=True, text=True, timeout=180, check=False, stdin=subprocess.DEVNULL))
    assert proc.returncode == 0, proc.stderr
    built = json.loads(report.read_text())
    assert built["sources"] == ["glyph size", "initial curve", "small", "time", "vertices"]
    assert built["mode"].strip("'") == "2D" and built["scale"] > 0
