"""The measures of Sections 4 and 6 against hand computations."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import published
import pytest
from scipy.spatial.distance import directed_hausdorff as scipy_directed

from flow import exact, measures


def snapshot(t: float, x=None, length: float = 0.0, area: float = 0.0):
    """The parts of a solver Snapshot the measures read."""
    return SimpleNamespace(t=t, x=np.asarray(x if x is not None else [[0.0, 0.0]], dtype=float),
                           length=length, area=area)


@pytest.mark.parametrize(("p", "expected"), [("1", 2.5), ("2", math.sqrt(7.5)), ("inf", 4.0)])
def test_norm_is_mean_rms_max(p, expected):
    assert measures.norm(np.array([1.0, 2.0, 3.0, 4.0]), p) == pytest.approx(expected, rel=1e-15)


@pytest.mark.parametrize("p", measures.NORMS)
def test_norm_propagates_nan(p):
    assert math.isnan(measures.norm(np.array([1.0, np.nan]), p))


def test_sample_times_are_j_over_m_without_the_last():
    times = measures.sample_times(1.5, 200)
    assert len(times) == 200
    assert times[0] == 0.0
    assert times[-1] == 1.5 * 199 / 200
    assert times[7] == 1.5 * 7 / 200


def test_error_measure_by_hand():
    # a = 2, b = 1, eta(t) = 1 - t/10. At t = 1 (eta = 0.9) the vertex (1.1 * 2 * 0.9, 0) has
    # residual 1.1^2 - 1 = 0.21 and (0, 0.9) has 0; at t = 2 both vertices are exact.
    scale = lambda t: 1.0 - t / 10.0  # noqa: E731
    m = measures.ErrorMeasure(scale, 2.0, 1.0, [1.0, 2.0])
    m.on_sample(0, snapshot(1.0, [[1.1 * 1.8, 0.0], [0.0, 0.9]]))
    m.on_sample(1, snapshot(2.0, [[1.6, 0.0], [0.0, -0.8]]))
    err = {"1": 0.105, "2": math.sqrt(0.21**2 / 2), "inf": 0.21}  # err_p at j = 0; 0 at j = 1
    got = m.results()
    for p, e in err.items():
        assert got[f"E_p{p}_q1"] == pytest.approx(e / 2, rel=1e-12)
        assert got[f"E_p{p}_q2"] == pytest.approx(e / math.sqrt(2), rel=1e-12)
        assert got[f"E_p{p}_qinf"] == pytest.approx(e, rel=1e-12)
    assert sorted(got) == sorted(measures.ERROR_NAMES)


def test_error_measure_uses_the_snapshot_time_not_t_j():
    # The sample for t_j = 0.5 arrives at t = 0.6; the exact ellipse at 0.6 has no error.
    a, b = 3.0, 1.0
    scale = measures.exact_scale("affine-ellipse", a, b)
    m = measures.ErrorMeasure(scale, a, b, [0.5])
    m.on_sample(0, snapshot(0.6, scale(0.6) * exact.ellipse(32, a, b)))
    assert m.results()["E_pinf_qinf"] < 1e-14


def test_error_measure_subtracts_the_center():
    m = measures.ErrorMeasure(lambda t: 1.0, 2.0, 1.0, [0.0], center=(5.0, -1.0))
    m.on_sample(0, snapshot(0.0, exact.ellipse(8, 2.0, 1.0) + [5.0, -1.0]))
    assert m.results()["E_pinf_qinf"] < 1e-14


def test_error_measure_is_nan_until_every_sample_is_reached():
    m = measures.ErrorMeasure(lambda t: 1.0, 1.0, 1.0, [0.0, 1.0])
    m.on_sample(0, snapshot(0.0, exact.circle(8)))
    assert m.reached == 1
    assert all(math.isnan(v) for v in m.results().values())


def test_discrepancy_measure_by_hand():
    # eta = sqrt(1 - t): at t = 0.75 eta = 0.5, L = 0.5 L0 (1 - 0.02), A = 0.25 A0 (1 + 0.04).
    scale = measures.exact_scale("weighted-ellipse", 3.0, 1.0, T=1.0)
    m = measures.DiscrepancyMeasure(scale, 10.0, 4.0, [0.0, 0.5])
    m.on_sample(0, snapshot(0.0, length=10.0, area=4.0))
    m.on_sample(1, snapshot(0.75, length=0.5 * 10.0 * 0.98, area=0.25 * 4.0 * 1.04))
    got = m.results()
    assert got["DL_q1"] == pytest.approx(0.01, rel=1e-10)
    assert got["DL_q2"] == pytest.approx(0.02 / math.sqrt(2), rel=1e-10)
    assert got["DL_qinf"] == pytest.approx(0.02, rel=1e-10)
    assert got["DA_q1"] == pytest.approx(0.02, rel=1e-10)
    assert got["DA_qinf"] == pytest.approx(0.04, rel=1e-10)
    assert sorted(got) == sorted(measures.DISCREPANCY_NAMES)


def test_defect_measure_takes_the_first_output_only():
    m = measures.DefectMeasure(length=10.0, area=5.0)
    assert m.sample_times == []
    m.on_output(snapshot(0.0, length=9.0, area=4.5))
    m.on_output(snapshot(1.0, length=1.0, area=1.0))
    assert m.results() == pytest.approx({"DL": 0.1, "DA": 0.1}, rel=1e-14)


def test_defects_of_a_square_in_the_unit_circle():
    # The inscribed square: L(X) = 4 sqrt(2), A(X) = 2 against 2 pi and pi.
    x = exact.circle(4)
    m = measures.DefectMeasure(2.0 * math.pi, math.pi)
    area = 0.5 * float(np.sum(np.roll(x[:, 0], 1) * x[:, 1] - x[:, 0] * np.roll(x[:, 1], 1)))
    length = float(np.sum(np.hypot(*(x - np.roll(x, 1, axis=0)).T)))
    m.on_output(snapshot(0.0, x, length=length, area=area))
    got = m.results()
    assert got["DL"] == pytest.approx(1.0 - 4.0 * math.sqrt(2.0) / (2.0 * math.pi), rel=1e-13)
    assert got["DA"] == pytest.approx(1.0 - 2.0 / math.pi, rel=1e-13)


def test_eoc_is_log2_of_the_error_ratio():
    assert measures.eoc(0.4, 0.1) == pytest.approx(2.0)
    assert math.isnan(measures.eoc(0.0, 0.1))
    errors = {16: {"E_p1_q1": 0.8}, 32: {"E_p1_q1": 0.2}, 64: {"E_p1_q1": 0.1}, 48: {"E_p1_q1": 1}}
    got = measures.eoc_values(errors)
    assert set(got) == {32, 64}
    assert got[32]["EOC_p1_q1"] == pytest.approx(2.0)
    assert got[64]["EOC_p1_q1"] == pytest.approx(1.0)


def test_eoc_of_the_published_table_2():
    # Table 2 (the study file), N = 32, p = 1, q = 1: log2(0.5380220 / 0.1792467) = 1.586.
    e16, e32 = published.errors(0.0, 16)[0][0], published.errors(0.0, 32)[0][0]
    assert measures.eoc(e16, e32) == pytest.approx(published.eoc(0.0, 32)[0][0], abs=5e-4)


def test_exact_scales():
    affine = measures.exact_scale("affine-ellipse", 3.0, 1.0)
    assert affine(0.0) == 1.0
    assert affine(exact.affine_ellipse_extinction_time(3.0, 1.0)) == pytest.approx(0.0, abs=1e-12)
    assert measures.exact_scale("weighted-ellipse", 3.0, 1.0, T=2.0)(1.5) == pytest.approx(0.5)
    with pytest.raises(ValueError, match="unknown exact solution 'circle'"):
        measures.exact_scale("circle", 1.0, 1.0)


# ---------------------------------------------------------------- distances between polylines

def regular_polygon(n: int, radius: float, phase: float = 0.0) -> np.ndarray:
    phi = phase + 2 * np.pi * np.arange(n) / n
    return radius * np.stack([np.cos(phi), np.sin(phi)], axis=1)


def star(n: int, seed: int, scale: float = 1.0, shift=(0.0, 0.0)) -> np.ndarray:
    """A simple, non-convex polygon: a radial function with random Fourier modes."""
    rng = np.random.default_rng(seed)
    phi = 2 * np.pi * np.arange(n) / n
    r = 1 + sum(rng.uniform(-0.08, 0.08) * np.cos(k * phi + rng.uniform(0, 6)) for k in range(2, 7))
    return scale * np.stack([r * np.cos(phi), r * np.sin(phi)], axis=1) + np.asarray(shift)


def brute_directed(a: np.ndarray, b: np.ndarray, closed: bool, per_segment: int) -> float:
    """sup over dense samples of A's segments of the exact distance to B's segments."""
    a0, a1 = (a, np.roll(a, -1, axis=0)) if closed else (a[:-1], a[1:])
    b0, b1 = (b, np.roll(b, -1, axis=0)) if closed else (b[:-1], b[1:])
    lam = np.linspace(0, 1, per_segment + 1)
    p = (a0[:, None, :] + lam[None, :, None] * (a1 - a0)[:, None, :]).reshape(-1, 2)
    d = b1 - b0
    tau = np.clip(np.einsum("pbk,bk->pb", p[:, None, :] - b0, d) / np.sum(d * d, axis=1), 0, 1)
    q = b0 + tau[..., None] * d
    return float(np.sqrt(np.min(np.sum((p[:, None, :] - q) ** 2, axis=2), axis=1)).max())


def test_hausdorff_of_concentric_regular_polygons_is_the_radius_difference():
    assert measures.hausdorff_distance(regular_polygon(64, 1.0), regular_polygon(64, 1.5)) \
        == pytest.approx(0.5, rel=1e-14)


def test_hausdorff_uses_the_segments_not_only_the_vertices():
    # Staggered by half a step: the inner vertex is R1 from the centre, the outer edge's
    # midpoint R2 cos(pi/N): the farthest point of the outer polygon is a vertex, at
    # R2 - R1 cos(pi/N) from the inner polygon's edge midpoint.
    n, r1, r2 = 16, 1.0, 1.5
    inner, outer = regular_polygon(n, r1), regular_polygon(n, r2, np.pi / n)
    want = r2 - r1 * math.cos(math.pi / n)
    assert measures.hausdorff_distance(inner, outer) == pytest.approx(want, rel=1e-14)
    vertices_only = max(scipy_directed(inner, outer)[0], scipy_directed(outer, inner)[0])
    assert vertices_only > want * 1.02


@pytest.mark.parametrize("shift", [(0.3, 0.0), (0.0, 1e-3), (-2.0, 0.5)])
def test_hausdorff_of_a_shifted_copy(shift):
    # The regular 400-gon has vertices at 0 and pi/2, so its extreme points in the shift
    # direction are vertices; a shift along an axis gives exactly |shift|.
    x = exact.circle(400)
    d = measures.hausdorff_distance(x, x + shift)
    if shift[0] == 0 or shift[1] == 0:
        assert d == pytest.approx(math.hypot(*shift), rel=1e-13)
    assert d <= math.hypot(*shift) * (1 + 1e-14)
    assert d >= math.hypot(*shift) * (1 - 1e-4)


@pytest.mark.parametrize("closed", [True, False])
@pytest.mark.parametrize(("seed", "other"), [(1, 2), (3, 3)])
def test_hausdorff_against_brute_force_sampling(closed, seed, other):
    a = star(23, seed)
    b = star(31, other, scale=1.05, shift=(0.02, -0.03))
    got = measures.hausdorff_distance(a, b, closed=closed)
    assert got == pytest.approx(measures.directed_hausdorff_distance(a, b, closed=closed)
                                if got == measures.directed_hausdorff_distance(a, b,
                                                                                closed=closed)
                                else measures.directed_hausdorff_distance(b, a, closed=closed))
    per = 4000
    brute = max(brute_directed(a, b, closed, per), brute_directed(b, a, closed, per))
    spacing = max(measures.polyline_length(a, closed=closed) / (len(a) * per),
                  measures.polyline_length(b, closed=closed) / (len(b) * per))
    # Samples see a lower bound; dist(., B) is 1-Lipschitz, so it is off by <= spacing / 2.
    assert brute <= got * (1 + 1e-13)
    assert got - brute <= spacing


def test_hausdorff_of_open_polylines_by_hand():
    a = np.array([[0.0, 0.0], [2.0, 0.0]])
    b = np.array([[0.0, 1.0], [1.0, 1.0]])
    assert measures.hausdorff_distance(a, b, closed=False) == pytest.approx(math.sqrt(2))
    assert measures.directed_hausdorff_distance(b, a, closed=False) == pytest.approx(1.0)
    # A single point against a segment: the distance to the segment, not to its ends.
    assert measures.hausdorff_distance([[0.5, 1.0]], [[0.0, 0.0], [1.0, 0.0]],
                                       closed=False) == pytest.approx(math.hypot(0.5, 1.0))
    assert measures.directed_hausdorff_distance([[0.5, 1.0]], [[0.0, 0.0], [1.0, 0.0]],
                                                closed=False) == pytest.approx(1.0)
    # Closing the triangle adds the third side.
    tri = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0]])
    assert measures.hausdorff_distance(tri, tri[:2], closed=(False, False)) == 3.0
    assert measures.hausdorff_distance(tri, tri[:2], closed=(True, False)) == \
        pytest.approx(3.0)
    assert measures.directed_hausdorff_distance(tri, tri[[0, 2]], closed=(True, False)) == \
        pytest.approx(2.4)  # the vertex (4, 0) to the hypotenuse: 12/5


def test_hausdorff_is_zero_for_the_same_curve_and_symmetric():
    a, b = star(40, 5), star(17, 6)
    assert measures.hausdorff_distance(a, a) == 0.0
    assert measures.hausdorff_distance(a, b) == measures.hausdorff_distance(b, a)


def test_distances_refuse_bad_input():
    with pytest.raises(ValueError, match=r"a must be an \(M, 2\) array"):
        measures.hausdorff_distance(np.zeros((3, 3)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="b has points that are not finite"):
        measures.hausdorff_distance(np.zeros((3, 2)), np.full((3, 2), np.nan))
    with pytest.raises(ValueError, match="needs closed curves of at least 3 vertices"):
        measures.manifold_distance(np.zeros((2, 2)), exact.circle(8))


def lens_area(r: float, d: float) -> float:
    """Area of the intersection of two disks of radius r whose centres are d apart."""
    return 2 * r * r * math.acos(d / (2 * r)) - 0.5 * d * math.sqrt(4 * r * r - d * d)


@pytest.mark.parametrize("d", [0.05, 0.3, 1.2])
def test_manifold_distance_of_two_disks_is_twice_the_disk_minus_the_lens(d):
    n = 20_000
    a, b = exact.circle(n), exact.circle(n, center=(d, 0.0))
    want = 2 * (math.pi - lens_area(1.0, d))
    # The inscribed polygons miss O(h^2) of each disk: 2 pi^3 / (3 n^2) of the area.
    assert measures.manifold_distance(a, b) == pytest.approx(want, rel=2e-7 / d)


def test_manifold_distance_of_squares_by_hand():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert measures.manifold_distance(square, square + [0.5, 0.25]) == pytest.approx(1.25)
    assert measures.manifold_distance(square, square + [3.0, 0.0]) == pytest.approx(2.0)
    assert measures.manifold_distance(square, 2 * square - 0.5) == pytest.approx(3.0)
    assert measures.manifold_distance(square, square) == 0.0
    # Either orientation: a clockwise copy is the same region.
    assert measures.manifold_distance(square[::-1], square + [0.5, 0.25]) == pytest.approx(1.25)
    # A vertical edge shared by both (x = 1): no slab, no area.
    assert measures.manifold_distance(square, square + [0.0, 0.5]) == pytest.approx(1.0)


def test_manifold_distance_against_a_grid_count():
    """|w_a - w_b| counted on a fine grid (matplotlib's point-in-polygon) for two stars."""
    from matplotlib.path import Path

    a, b = star(57, 11), star(43, 12, scale=0.97, shift=(0.05, 0.02))
    got = measures.manifold_distance(a, b)
    h = 2e-3
    g = np.arange(-1.4, 1.4, h) + h / 2
    pts = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    inside_a, inside_b = Path(a).contains_points(pts), Path(b).contains_points(pts)
    grid = np.count_nonzero(inside_a != inside_b) * h * h
    # The grid errs by about the cells cut by the two boundaries: L h / 4 each, in mean.
    assert got == pytest.approx(grid, abs=0.3 * h * (measures.polyline_length(a)
                                                     + measures.polyline_length(b)))
    assert got > 0.05


def test_manifold_distance_counts_winding_numbers():
    circle = exact.circle(500)
    twice = np.concatenate([circle, exact.circle(500, 1.0 + 1e-9)])  # around twice
    assert measures.manifold_distance(twice, circle) == pytest.approx(
        measures.polygon_area(circle), rel=1e-6)
    al = exact.abresch_langer(3000, 0.0)
    assert measures.manifold_distance(al, al) == 0.0
    assert measures.manifold_distance(al, 1.001 * al) == pytest.approx(
        (1.001**2 - 1) * measures.polygon_area(al), rel=1e-3)


def test_relative_errors_and_polyline_sums():
    assert measures.relative_error(0.99, 1.0) == pytest.approx(0.01)
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert measures.polyline_length(square) == 4.0
    assert measures.polyline_length(square, closed=False) == 3.0
    assert measures.polygon_area(square) == 1.0
    assert measures.polygon_area(square[::-1]) == -1.0


# ---------------------------------------------------------------- the study measure distance

@pytest.mark.parametrize("n", [8, 50])
def test_distance_measure_of_an_inscribed_polygon_by_hand(n):
    """The regular N-gon on the exact circle: sagitta, the missing segments, L and A defects."""
    solution = exact.circle_power(1.0, 2.0)
    t = 0.2
    radius = float(exact.circle_radius(t, 1.0, 2.0))
    m = measures.DistanceMeasure(solution, t, reference_points=64 * n)
    assert m.sample_times == [t]
    m.on_sample(0, snapshot(t, exact.circle(n, radius)))
    got = m.results()
    assert got["HD"] == pytest.approx(radius * (1 - math.cos(math.pi / n)), rel=1e-12)
    # The N-gon lies inside the 64N-gon through the same points.
    area = 0.5 * radius**2 * (64 * n * math.sin(2 * math.pi / (64 * n))
                              - n * math.sin(2 * math.pi / n))
    assert got["MD"] == pytest.approx(area, rel=1e-9)
    assert got["EL"] == pytest.approx(1 - n * math.sin(math.pi / n) / math.pi, rel=1e-12)
    assert got["EA"] == pytest.approx(1 - n * math.sin(2 * math.pi / n) / (2 * math.pi),
                                      rel=1e-12)


def test_distance_measure_evaluates_the_exact_solution_at_t0_plus_t():
    solution = exact.angenent_oval_solution()
    m = measures.DistanceMeasure(solution, 0.9, t0=-1.0)
    m.on_sample(0, snapshot(0.9, solution.points(200, -0.1)))
    near = m.results()
    assert near["HD"] < 1e-4 and near["EA"] < 1e-3
    m.on_sample(0, snapshot(0.9, solution.points(200, -0.2)))
    assert m.results()["HD"] > 100 * near["HD"]
    with pytest.raises(ValueError, match="must be < 0"):
        measures.DistanceMeasure(solution, 1.0, t0=-1.0)


def test_distance_measure_rescaled_compares_shapes_only():
    solution = exact.wulff_shape()
    x = 3.0 * solution.points(400, 0.1) + [1.0, 2.0]
    m = measures.DistanceMeasure(solution, 0.1, rescale=True)
    m.on_sample(0, snapshot(0.1, x))
    got = m.results()
    assert got["EA"] < 1e-14
    assert got["HD"] < 1e-4  # the 400-gon's own chord error
    unscaled = measures.DistanceMeasure(solution, 0.1, reference_points=400)
    unscaled.on_sample(0, snapshot(0.1, x))
    assert unscaled.results()["HD"] > 1.0


def test_eoc_of_the_distances():
    got = measures.eoc_values({32: {"HD": 4e-4, "EA": 1.0}, 64: {"HD": 1e-4, "EA": 0.5}})
    assert got[64] == pytest.approx({"EOC_HD": 2.0, "EOC_EA": 1.0})
