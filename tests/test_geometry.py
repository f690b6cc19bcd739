"""Tests of flow.geometry (Section 5 polygon geometry) and its compiled twin in flow.kernels."""

from __future__ import annotations

import numpy as np
import pytest

from flow import exact
from flow import geometry as geo
from flow.errors import GeometryError
from flow.kernels import polygon_geometry


def star_polygon(seed: int, n: int) -> np.ndarray:
    """A random star-shaped counter-clockwise polygon around a random centre."""
    rng = np.random.default_rng(seed)
    theta = np.sort(rng.uniform(0.0, 2 * np.pi, n))
    # Keep the angles distinct so that no edge is degenerate.
    theta = np.sort(theta + np.linspace(0.0, 0.5 * 2 * np.pi / n, n))
    theta = (theta - theta[0]) * (2 * np.pi - 0.5 / n) / (theta[-1] - theta[0]) + rng.uniform(0, 7)
    radius = 1.0 + 0.4 * rng.uniform(-1, 1) * np.cos(3 * theta + rng.uniform(0, 6))
    radius += 0.2 * rng.uniform(-1, 1) * np.sin(5 * theta)
    centre = rng.uniform(-3, 3, 2)
    return centre + radius[:, None] * np.stack([np.cos(theta), np.sin(theta)], axis=1)


def compiled_geometry(x: np.ndarray) -> dict:
    n = x.shape[0]
    out = {name: np.zeros(n) for name in ("r", "tx", "ty", "nu", "nu_dual", "r_dual", "k",
                                          "k_dual")}
    length, area, turning, i_min = polygon_geometry(
        x, out["r"], out["tx"], out["ty"], out["nu"], out["nu_dual"], out["r_dual"], out["k"],
        out["k_dual"])
    out.update(length=length, area=area, turning=turning, i_min=i_min)
    return out


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("n", [3, 5, 17, 64])
def test_numpy_geometry_agrees_with_kernel(seed, n):
    x = star_polygon(seed, n)
    c = compiled_geometry(x)
    r = geo.compute_edge_lengths(x)
    nu, turning = geo.compute_tangent_angles(x)
    k, k_dual = geo.compute_curvature(x)
    np.testing.assert_allclose(c["r"], r, rtol=1e-14)
    np.testing.assert_allclose(c["r_dual"], 0.5 * (r + np.roll(r, -1)), rtol=1e-14)
    np.testing.assert_allclose(c["nu"], nu, rtol=0, atol=1e-13)
    np.testing.assert_allclose(c["nu_dual"], geo.compute_dual_angles(x), rtol=0, atol=1e-13)
    np.testing.assert_allclose(c["k"], k, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(c["k_dual"], k_dual, rtol=1e-12, atol=1e-12)
    assert c["turning"] == pytest.approx(turning, abs=1e-13)
    assert geo.compute_total_turning(x) == pytest.approx(turning, abs=1e-12)
    assert c["length"] == pytest.approx(geo.compute_length(x), rel=1e-14)
    assert c["area"] == pytest.approx(geo.compute_area(x), rel=1e-13)
    assert c["i_min"] == int(np.argmin(r))
    normals = geo.compute_vertex_normals(x)
    np.testing.assert_allclose(normals, np.stack([-np.sin(c["nu_dual"]), np.cos(c["nu_dual"])],
                                                 axis=1), atol=1e-13)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("n", [3, 5, 17, 64])
def test_total_turning_and_angle_range(seed, n):
    x = star_polygon(seed, n)
    nu, turning = geo.compute_tangent_angles(x)
    assert turning == pytest.approx(2 * np.pi, abs=1e-12)
    assert 0.0 <= nu[0] < 2 * np.pi
    # The turning is the sum of the edge curvatures times the edge lengths.
    k, _ = geo.compute_curvature(x)
    assert np.sum(k * geo.compute_edge_lengths(x)) == pytest.approx(2 * np.pi, abs=1e-12)
    # Reversed, the polygon turns by -2 pi.
    assert geo.compute_tangent_angles(x[::-1])[1] == pytest.approx(-2 * np.pi, abs=1e-12)


def test_turning_of_a_non_convex_curve():
    z = 2 * np.pi * np.arange(1, 101) / 100
    x1 = np.cos(z)
    x = np.stack([x1, 0.7 * np.sin(z) + np.sin(x1) + (np.sin(3 * z) * np.sin(z)) ** 2], axis=1)
    k, _ = geo.compute_curvature(x)
    assert np.min(k) < 0.0 < np.max(k)
    assert geo.compute_tangent_angles(x)[1] == pytest.approx(2 * np.pi, abs=1e-12)


@pytest.mark.parametrize("n", [3, 4, 7, 100])
@pytest.mark.parametrize("radius", [0.3, 2.0])
def test_regular_polygon_curvature(n, radius):
    x = exact.circle(n, radius, center=(1.5, -0.5))
    r = geo.compute_edge_lengths(x)
    k, k_dual = geo.compute_curvature(x)
    np.testing.assert_allclose(r, 2 * radius * np.sin(np.pi / n), rtol=1e-13)
    np.testing.assert_allclose(k, (2 * np.pi / n) / r, rtol=1e-12)
    np.testing.assert_allclose(k_dual, (2 * np.pi / n) / r, rtol=1e-12)
    assert geo.compute_area(x) == pytest.approx(0.5 * n * radius**2 * np.sin(2 * np.pi / n),
                                                rel=1e-13)
    assert geo.compute_length(x) == pytest.approx(n * r[0], rel=1e-13)


def test_area_is_signed():
    x = exact.ellipse(40, 2.0, 1.0)
    assert geo.compute_area(x) > 0.0
    assert geo.compute_area(x[::-1]) == pytest.approx(-geo.compute_area(x), rel=1e-14)


def test_prepare_polygon_keeps_counter_clockwise_input():
    x0 = star_polygon(5, 30)
    x, ccw = geo.prepare_polygon(x0)
    assert ccw is True
    np.testing.assert_array_equal(x, x0)
    assert x.flags.c_contiguous


@pytest.mark.parametrize("seed", [0, 1])
def test_prepare_polygon_reorients_clockwise_input(seed):
    x0 = star_polygon(seed, 25)
    cw = x0[::-1]
    x, ccw = geo.prepare_polygon(cw)
    assert ccw is False
    assert geo.compute_area(x) > 0.0
    np.testing.assert_array_equal(x[0], cw[0])
    # The same points, in counter-clockwise order.
    np.testing.assert_array_equal(np.sort(x, axis=0), np.sort(x0, axis=0))
    np.testing.assert_array_equal(x, np.roll(x0, 1, axis=0))
    assert x.flags.c_contiguous


def test_prepare_polygon_does_not_modify_its_input():
    x0 = star_polygon(3, 12)[::-1]
    before = x0.copy()
    geo.prepare_polygon(x0)
    np.testing.assert_array_equal(x0, before)


@pytest.mark.parametrize("points, match", [
    ([[0.0, 0.0], [1.0, 0.0]], "at least 3 points"),
    ([[0.0, 0.0]], "at least 3 points"),
    ([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [0.0, 1.0]], "coincide"),
    ([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 0.0]], "coincide"),
    ([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 0.0], [0.0, -1.0]], "repeats an earlier vertex"),
    ([[0.0, 0.0], [1.0, 0.0], [np.nan, 1.0]], "not finite"),
    ([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]], "encloses no area"),
    ([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], "array of points"),
])
def test_prepare_polygon_refuses_bad_input(points, match):
    with pytest.raises(GeometryError, match=match):
        geo.prepare_polygon(np.array(points))


def pentagram() -> np.ndarray:
    angles = 2 * np.pi * np.arange(5) * 2 / 5
    return np.stack([np.cos(angles), np.sin(angles)], axis=1)


def figure_eight(n: int = 40) -> np.ndarray:
    """A lemniscate with one lobe scaled by 1.5 (so that its signed area is not zero)."""
    s = 2 * np.pi * (np.arange(n) + 0.5) / n
    x = np.stack([np.sin(s), np.sin(s) * np.cos(s)], axis=1)
    return x * np.where(np.sin(s) > 0, 1.5, 1.0)[:, None]


@pytest.mark.parametrize("x", [pentagram(), figure_eight()], ids=["pentagram", "figure-eight"])
def test_prepare_polygon_refuses_self_intersection(x):
    with pytest.raises(GeometryError, match="self-intersects"):
        geo.prepare_polygon(x)


def test_prepare_polygon_can_skip_the_intersection_check():
    x, _ = geo.prepare_polygon(pentagram(), check_intersection=False)
    assert x.shape == (5, 2)


@pytest.mark.parametrize("seed", range(12))
def test_grid_intersection_search_agrees_with_all_pairs(seed):
    """The O(N) grid search finds the same (smallest) crossing pair as the O(N^2) test."""
    from flow.kernels import find_self_intersection, find_self_intersection_brute

    rng = np.random.default_rng(seed)
    n = int(rng.integers(64, 600))
    simple = seed % 2 == 0
    if simple:  # star-shaped about the origin (angles sorted): never crosses itself
        t = np.sort(rng.random(n)) * 2 * np.pi
        r = 1 + 1.5 * rng.random(n)
        x = np.stack([r * np.cos(t), r * np.sin(t)], axis=1)
    else:  # random points in a square: crossings everywhere
        x = rng.random((n, 2))
    found = find_self_intersection(x)
    assert found == find_self_intersection_brute(x)
    assert (found == (-1, -1)) == simple


@pytest.mark.parametrize("seed", range(4))
def test_the_grid_search_of_long_crossing_edges_agrees_with_all_pairs(seed):
    """Random points (edges across the square, cells of thousands of entries, crossings
    everywhere): the scan stops in each cell where no smaller pair can follow, and still
    finds the smallest crossing pair; also among three curves, one of them open."""
    from flow.kernels import find_intersection_brute_of, find_intersection_of

    rng = np.random.default_rng(100 + seed)
    x = rng.random((3000, 2))
    for offsets, closed in (([0, 3000], [True]), ([0, 700, 1900, 3000], [True, False, True])):
        offsets, closed = np.array(offsets, dtype=np.int64), np.array(closed)
        found = find_intersection_of(x, offsets, closed)
        assert found == find_intersection_brute_of(x, offsets, closed) != (-1, -1)


def test_the_grid_search_finds_a_smaller_pair_in_a_later_cell():
    """A long edge crossed low down (an earlier cell) by an edge of a later curve and high up
    (a later cell) by one of an earlier curve: the smaller pair is the one found later."""
    from flow.kernels import find_intersection_brute_of, find_intersection_of

    steps = 0.1 * np.arange(1, 31)
    long_edge = np.r_[[[0.0, 0.0], [0.0, 10.0]], np.c_[steps, np.full(30, 10.0)]]
    high = np.r_[[[-0.05, 9.0]], np.c_[steps - 0.05, np.full(30, 9.0)]]
    low = np.r_[[[-0.05, 1.0]], np.c_[steps - 0.05, np.full(30, 1.0)]]
    x = np.concatenate([long_edge, high, low])
    offsets = np.array([0, 32, 63, 94], dtype=np.int64)
    closed = np.zeros(3, dtype=bool)
    assert find_intersection_of(x, offsets, closed) == (1, 33)
    assert find_intersection_brute_of(x, offsets, closed) == (1, 33)


def test_the_grid_entries_sort_the_same_packed_or_not():
    """Cell numbers packed with the edge numbers into one int64 sort, or (a grid too fine
    for that) a stable argsort of the cells: the same arrays, by cell and then by edge."""
    from flow.kernels import _sort_entries

    rng = np.random.default_rng(5)
    keys = rng.integers(0, 50, 400)
    edges = np.sort(rng.integers(0, 300, 400))
    packed = _sort_entries(keys, edges, 50, 300)
    pairs = _sort_entries(keys, edges, 50, 300, room=0)
    assert np.array_equal(packed[0], pairs[0]) and np.array_equal(packed[1], pairs[1])
    order = np.lexsort((edges, keys))
    assert np.array_equal(packed[0], keys[order]) and np.array_equal(packed[1], edges[order])


@pytest.mark.parametrize("seed", range(6))
def test_the_grid_search_of_several_curves_agrees_with_all_pairs(seed):
    """Closed and open curves with the grid (M >= 64): the smallest crossing pair, or none."""
    from flow.kernels import find_intersection_brute_of, find_intersection_of

    rng = np.random.default_rng(seed)
    sizes = rng.integers(20, 200, 3)
    offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    centers = rng.random((3, 2)) * (8 if seed % 2 == 0 else 2.5)
    parts = []
    for n, c in zip(sizes, centers, strict=True):
        t = np.sort(rng.random(n)) * 2 * np.pi
        r = 1 + 0.2 * rng.random(n)
        parts.append(c + np.stack([r * np.cos(t), r * np.sin(t)], axis=1))
    x = np.concatenate(parts)
    closed = rng.random(3) < 0.5
    assert find_intersection_of(x, offsets, closed) == find_intersection_brute_of(
        x, offsets, closed)


@pytest.mark.parametrize("windings", [-2, -1, 1, 3])
def test_total_turning_counts_the_windings_of_a_curve_run_round_several_times(windings):
    # A circle run round |m| times (shifted a little each round so no vertex repeats): the
    # tangent turns 2 pi m; a figure eight turns 0.
    n = 90 * abs(windings)
    s = np.arange(n) / n * 2 * np.pi * windings
    x = np.stack([np.cos(s), np.sin(s)], axis=1) * (1 + 0.01 * np.arange(n) / n)[:, None]
    assert geo.compute_total_turning(x) == pytest.approx(2 * np.pi * windings, abs=1e-9)
    s = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    eight = np.stack([np.sin(s), np.sin(s) * np.cos(s)], axis=1)
    assert geo.compute_total_turning(eight) == pytest.approx(0.0, abs=1e-9)
