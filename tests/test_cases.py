"""The case directories of ``cases/fig*``: each runs, reduced, and shows what its figure shows.

Every test runs a case through the CLI (``flow run CASE --set ... --output tmp``), reads the
series back and asserts the property the figure of Sevcovic & Yazaki (2011) illustrates, so
that a wrong law, shape function or placement fails it. Runs are reduced (smaller N, earlier
end) where the full case would take more than a few seconds; nothing is written into
``cases/*/output``.
"""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from flowhelper import FLOW

from flow.io.series import read_series

CASES = Path(__file__).resolve().parents[1] / "cases"


@pytest.fixture(scope="session")
def run(tmp_path_factory):
    """``run(case, **overrides) -> Series`` of a finished run in a fresh temporary directory."""

    def runner(case: str, **overrides):
        out = tmp_path_factory.mktemp(case)
        command = [*FLOW, "run", str(CASES / case), "--output", str(out), "--force", "--quiet"]
        for key, value in overrides.items():
            command += ["--set", f"{key.replace('__', '.')}={json.dumps(value)}"]
        done = subprocess.run(command, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, f"{' '.join(command)}\n{done.stdout}\n{done.stderr}"
        record = json.loads((out / "run.json").read_text())
        assert record["status"] == "finished", record["message"]
        return read_series(out / "curve.pvd")

    return runner


# ---------------------------------------------------------------- geometry of the results

def area_length(x: np.ndarray) -> tuple[float, float]:
    """Enclosed area and length of the closed polygon ``x`` (N, 2)."""
    xn = np.roll(x, -1, axis=0)
    area = 0.5 * float(np.sum(x[:, 0] * xn[:, 1] - xn[:, 0] * x[:, 1]))
    return area, float(np.sum(np.hypot(*(xn - x).T)))


def isoperimetric_ratio(x: np.ndarray) -> float:
    """``4 pi A / L^2``: 1 for a circle, smaller for anything else."""
    area, length = area_length(x)
    return 4 * math.pi * area / length**2


def fit_conic(x: np.ndarray) -> tuple[float, float]:
    """Least-squares conic through the points (centred, unit RMS radius).

    Returns the relative algebraic residual (smallest singular value of the design matrix
    over sqrt(N)) and the axes ratio of the conic (``inf`` if it is not an ellipse).
    """
    c = x - x.mean(axis=0)
    c = c / np.sqrt(np.mean(np.sum(c**2, axis=1)))
    u, v = c.T
    design = np.column_stack([u * u, u * v, v * v, u, v, np.ones_like(u)])
    _, s, vt = np.linalg.svd(design, full_matrices=False)
    coef = vt[-1]
    residual = float(s[-1] / math.sqrt(len(u)))
    lam = np.linalg.eigvalsh(np.array([[coef[0], coef[1] / 2], [coef[1] / 2, coef[2]]]))
    if lam[0] * lam[1] <= 0:
        return residual, math.inf
    return residual, float(math.sqrt(abs(lam).max() / abs(lam).min()))


def moment_axes_ratio(x: np.ndarray) -> float:
    """Axes ratio ``sqrt(I_max / I_min)`` of the second area moments of the polygon interior."""
    xn = np.roll(x, -1, axis=0)
    cross = x[:, 0] * xn[:, 1] - xn[:, 0] * x[:, 1]
    area = cross.sum() / 2
    centre = np.array([((x[:, 0] + xn[:, 0]) * cross).sum(),
                       ((x[:, 1] + xn[:, 1]) * cross).sum()]) / (6 * area)
    x, xn = x - centre, xn - centre
    cross = x[:, 0] * xn[:, 1] - xn[:, 0] * x[:, 1]
    i11 = ((x[:, 1] ** 2 + x[:, 1] * xn[:, 1] + xn[:, 1] ** 2) * cross).sum() / 12
    i22 = ((x[:, 0] ** 2 + x[:, 0] * xn[:, 0] + xn[:, 0] ** 2) * cross).sum() / 12
    i12 = ((x[:, 0] * xn[:, 1] + 2 * x[:, 0] * x[:, 1] + 2 * xn[:, 0] * xn[:, 1]
            + xn[:, 0] * x[:, 1]) * cross).sum() / 24
    lam = np.linalg.eigvalsh(np.array([[i11, i12], [i12, i22]]))
    return float(math.sqrt(lam[1] / lam[0]))


def support_function(x: np.ndarray, directions: int = 720) -> tuple[np.ndarray, np.ndarray]:
    """Support function ``h(theta) = max_i x_i . (cos theta, sin theta)`` of the polygon."""
    theta = 2 * math.pi * np.arange(directions) / directions
    return theta, (x @ np.stack([np.cos(theta), np.sin(theta)])).max(axis=0)


def support_modes(x: np.ndarray, m_max: int = 8) -> np.ndarray:
    """Fourier amplitudes of the support function relative to its mean, modes 0..m_max.

    Mode 1 is a translation; modes >= 2 measure the shape.
    """
    _, h = support_function(x)
    c = np.fft.rfft(h) / h.size
    return 2 * np.abs(c[: m_max + 1]) / c[0].real


def last(series):
    i = len(series) - 1
    return series.points(i)[:, :2], series.point_array(i, "curvature")


# ---------------------------------------------------------------- Fig. 1: static placements

FIG1 = ["fig1a-placement-uniform", "fig1b-placement-eps09", "fig1c-placement-eps1",
        "fig1d-placement-crystalline", "fig1e-placement-length-optimal",
        "fig1f-placement-area-optimal"]


@pytest.fixture(scope="module")
def fig1(run):
    points = {}
    for case in FIG1:
        series = run(case)
        assert len(series) == 1 and series.times[0] == 0.0
        points[case[:6]] = series.points(0)[:, :2]
    return points


def test_fig1_uniform_placement_has_equal_edges(fig1):
    x = fig1["fig1a-"]
    r = np.hypot(*(x - np.roll(x, 1, axis=0)).T)
    assert x.shape == (12, 2)
    # Equal arc lengths: chords of a 3:1 ellipse differ by a few per cent only
    # (x_i = z(i/N), uniform in u, would give max/min = 2.9).
    assert r.max() / r.min() < 1.1
    # A vertex at (a, 0) (docs/method.md, "The initial points"; Table 1).
    np.testing.assert_allclose(x[-1], [3.0, 0.0], atol=1e-12)


def test_fig1_eps1_and_crystalline_concentrate_points_at_the_ends(fig1):
    ends = {key: int(np.sum(np.abs(x[:, 0]) > 2.5)) for key, x in fig1.items()}
    assert ends["fig1a-"] == 2
    assert ends["fig1c-"] >= 10 and ends["fig1d-"] >= 10
    # phi = |k| makes the tangent angles equally spaced: the crystalline placement.
    np.testing.assert_allclose(fig1["fig1c-"], fig1["fig1d-"], atol=1e-8)


def test_fig1_concentration_grows_with_the_weight_of_curvature(fig1):
    spread = {key: float(np.sum(np.abs(x[:, 0]))) for key, x in fig1.items()}
    # uniform < |k|^(1/3) < |k|^(2/3) < |k|; uniform < eps = 0.9 < eps = 1.
    assert spread["fig1a-"] < spread["fig1f-"] < spread["fig1e-"] < spread["fig1c-"]
    assert spread["fig1a-"] < spread["fig1b-"] < spread["fig1c-"]


# ---------------------------------------------------------------- Fig. 3: initial curves

@pytest.mark.parametrize("case", ["fig3a-initial-left", "fig3b-initial-right"])
def test_fig3_initial_curves_are_nonconvex_with_100_points(run, case):
    series = run(case)
    x, k = last(series)
    assert len(series) == 1
    assert x.shape == (100, 2)
    assert k.min() < -1.0 < 1.0 < k.max()
    # Uniform division x_i = x(i/N): the last vertex is x(0) = (x1(0), x2(0)).
    x1_0 = 1.0 if "left" in case else 1.5
    assert x[-1, 0] == pytest.approx(x1_0, abs=1e-12)


# ---------------------------------------------------------------- Figs. 4, 5: convexification

@pytest.mark.parametrize("case", ["fig4a-curvature-left", "fig4b-curvature-right"])
def test_fig4_curve_shortening_ends_convex_and_round(run, case):
    series = run(case, curve__points=50, output__every=0.01)
    _, k0 = series.points(0), series.point_array(0, "curvature")
    x, k = last(series)
    assert k0.min() < 0
    assert k.min() >= 0
    assert isoperimetric_ratio(x) > 0.99


@pytest.mark.parametrize("case", ["fig5a-affine-left", "fig5b-affine-right"])
def test_fig5_affine_flow_ends_convex_and_elliptic_not_round(run, case):
    series = run(case, curve__points=50, output__every=0.01)
    x, k = last(series)
    assert series.point_array(0, "curvature").min() < 0
    assert k.min() >= 0
    residual, ratio = fit_conic(x)
    assert residual < 1e-2
    # The limit ellipse is elongated (axes ratio 2.5 and 1.5 at N = 100).
    assert ratio > 1.2
    assert isoperimetric_ratio(x) < 0.98


# ---------------------------------------------------------------- Fig. 6: self-similar ellipse

FIG6 = {0.0: "fig6a-affine-ellipse-eps0", 0.1: "fig6b-affine-ellipse-eps01",
        0.5: "fig6c-affine-ellipse-eps05", 0.9: "fig6d-affine-ellipse-eps09"}


@pytest.fixture(scope="module")
def fig6(run):
    # N = 64 and t up to 0.6 (of T = 1.56): the area has shrunk to 48 %.
    return {eps: run(case, curve__points=64, time__end=0.6, output__every=0.1)
            for eps, case in FIG6.items()}


@pytest.mark.parametrize("eps", list(FIG6))
def test_fig6_ellipse_stays_self_similar(fig6, eps):
    series = fig6[eps]
    assert series.times[-1] == pytest.approx(0.6)
    x, _ = last(series)
    residual, _ = fit_conic(x)
    assert residual < 5e-3
    assert moment_axes_ratio(x) == pytest.approx(3.0, rel=0.01)
    # The exact solution is scaled by eta = (1 - t/T)^(3/4), T = (3/4) (ab)^(2/3): the area
    # is A0 (1 - t/T)^(3/2).
    t_ext = 0.75 * 3.0 ** (2 / 3)
    area0, _ = area_length(series.points(0)[:, :2])
    assert area_length(x)[0] / area0 == pytest.approx((1 - 0.6 / t_ext) ** 1.5, rel=0.03)


def test_fig6_larger_eps_puts_more_points_where_curvature_is_large(fig6):
    fraction, mean_k = [], []
    for eps in sorted(fig6):
        x, k = last(fig6[eps])
        c = x - x.mean(axis=0)
        fraction.append(float(np.mean(np.abs(c[:, 0]) > 2.5 / 3 * np.abs(c[:, 0]).max())))
        _, length = area_length(x)
        mean_k.append(float(np.mean(k)) * length / (2 * math.pi))
    assert fraction == sorted(fraction) and fraction[-1] > fraction[0] + 0.2, fraction
    assert np.all(np.diff(mean_k) > 0), mean_k


# ---------------------------------------------------------------- Fig. 7: weighted flows

@pytest.mark.parametrize("case, fold", [("fig7a-anisotropic3-left", 3),
                                        ("fig7b-anisotropic3-right", 3),
                                        ("fig7c-anisotropic4-left", 4),
                                        ("fig7d-anisotropic4-right", 4)])
def test_fig7_weighted_flow_ends_convex_with_the_symmetry_of_w(run, case, fold):
    series = run(case, curve__points=50, output__every=0.01)
    x, k = last(series)
    assert k.min() >= 0
    modes = support_modes(x)
    # The self-similar shape carries the fold of w; a round limit (beta = k) has none.
    assert modes[fold] > 0.03, modes
    others = [m for m in range(2, 9) if m % fold]
    assert modes[others].max() < 0.2 * modes[fold], modes


# ---------------------------------------------------------------- Fig. 8: the Wulff shape

@pytest.mark.parametrize("case", ["fig8a-forced-left", "fig8b-forced-right"])
def test_fig8_forced_flow_ends_in_the_wulff_shape(run, case):
    # The caption's N = 100: at N = 50 the 6-fold ripple comes out 15 % too large.
    series = run(case, output__every=0.01)
    x, k = last(series)
    assert k.min() >= 0
    # Wulff shape of sigma(nu) = 1 + (0.7/35) cos(6 nu): its support function in the outward
    # normal direction -n(nu) = (cos theta, sin theta), theta = nu - pi/2, is sigma(nu), i.e.
    # h(theta) = 1 - 0.02 cos(6 theta). Fit h = s sigma + x0 . e(theta) (scale, translation).
    theta, h = support_function(x)
    sigma = 1 + (0.7 / 35) * np.cos(6 * (theta + math.pi / 2))
    design = np.column_stack([sigma, np.cos(theta), np.sin(theta)])
    coef, *_ = np.linalg.lstsq(design, h, rcond=None)
    error = np.abs(h - design @ coef).max() / coef[0]
    assert error < 3e-3, error
    modes = np.fft.rfft(h) / h.size
    assert (2 * modes[6] / modes[0]).real == pytest.approx(-0.7 / 35, rel=0.15)
    # The same fit with a circle (sigma = 1) misses by the 2 % ripple.
    circle = np.column_stack([np.ones_like(theta), np.cos(theta), np.sin(theta)])
    c_coef, *_ = np.linalg.lstsq(circle, h, rcond=None)
    assert np.abs(h - circle @ c_coef).max() / c_coef[0] > 3 * error


# ---------------------------------------------------------------- Fig. 9: loss of convexity

@pytest.mark.parametrize("case", ["fig9a-nakamura-ellipse", "fig9c-nakamura-radial"])
def test_fig9_convex_curve_loses_convexity(run, case):
    series = run(case, time__end=0.1, output__every_steps=10)
    k0 = series.point_array(0, "curvature")
    _, k = last(series)
    assert k0.min() > 0
    assert k.min() < -1.0


# ---------------------------------------------------------------- Figs. 10, 11: segmentation

def intersection_over_union(x: np.ndarray, image_file: Path, threshold: float) -> float:
    """IoU of the polygon interior with ``I > threshold`` on the pixel centres of [-1.5, 1.5]^2."""
    import imageio.v3 as iio
    from matplotlib.path import Path as PolygonPath

    image = np.asarray(iio.imread(image_file), dtype=float) / 255.0
    ny, nx = image.shape
    c1 = (np.arange(nx) + 0.5) / nx * 3.0 - 1.5
    c2 = 1.5 - (np.arange(ny) + 0.5) / ny * 3.0           # row 0 on top
    g1, g2 = np.meshgrid(c1, c2)
    inside = PolygonPath(x).contains_points(np.column_stack([g1.ravel(), g2.ravel()]))
    inside = inside.reshape(image.shape)
    obj = image > threshold
    return float((inside & obj).sum() / (inside | obj).sum())


@pytest.mark.parametrize("case, threshold", [("fig10-geodesic-image", 0.25),
                                             ("fig11-sharp-image", 0.5)])
def test_fig10_fig11_final_curve_encloses_the_object(run, case, threshold):
    series = run(case)
    x0 = series.points(0)[:, :2]
    x, _ = last(series)
    image = CASES / case / "image.png"
    assert image.stat().st_size < 200_000
    assert intersection_over_union(x0, image, threshold) < 0.5
    assert intersection_over_union(x, image, threshold) > 0.9
