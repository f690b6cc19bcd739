"""Tests of flow.placement: the static redistributions of Fig. 1 and the defects of Table 1."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flow import exact, placement
from flow.errors import GeometryError
from flow.tangential import shape_function

A_AXIS, B_AXIS = 3.0, 1.0
LENGTH = exact.ellipse_length(A_AXIS, B_AXIS)
AREA = exact.ellipse_area(A_AXIS, B_AXIS)


def ellipse_curve(u):
    s = 2 * np.pi * np.asarray(u)
    return np.stack([A_AXIS * np.cos(s), B_AXIS * np.sin(s)], axis=-1)


def fig3_left(u):
    """The left curve of Fig. 3; works for complex ``u`` (complex-step derivatives)."""
    z = 2 * np.pi * np.asarray(u)
    x1 = np.cos(z)
    x3 = np.sin(3 * z) * np.sin(z)
    return np.stack([x1, 0.7 * np.sin(z) + np.sin(x1) + x3**2], axis=-1)


def egg(u):
    """A convex, asymmetric, rotated and shifted curve; works for complex ``u``."""
    s = 2 * np.pi * np.asarray(u)
    x = np.stack([1.5 * np.cos(s) + 0.1 * np.cos(2 * s), np.sin(s) + 0.05 * np.sin(2 * s)],
                 axis=-1)
    c, d = math.cos(0.4), math.sin(0.4)
    return x @ np.array([[c, d], [-d, c]]) + np.array([0.3, -2.0])


def derivative(curve, u):
    """``z'(u)`` by the complex step: exact to rounding for analytic curves."""
    h = 1e-30
    return np.imag(curve(np.asarray(u) + 1j * h)) / h


def integrate_pieces(density, l, pieces=16):
    """``int density(u) du`` between consecutive ``0 = l_0 < l_1 < ... < l_N``.

    Composite Gauss-Legendre (``pieces`` panels of 30 nodes per interval): accurate to
    rounding for the analytic densities used here.
    """
    nodes, weights = np.polynomial.legendre.leggauss(30)
    edges = np.concatenate([[0.0], l])
    panels = edges[:-1, None] + np.linspace(0.0, 1.0, pieces + 1) * np.diff(edges)[:, None]
    lo, hi = panels[:, :-1, None], panels[:, 1:, None]
    u = 0.5 * (hi - lo) * nodes + 0.5 * (hi + lo)
    return np.sum(0.5 * (hi - lo)[..., 0] * (density(u) @ weights), axis=1)


def arc_lengths(curve, l):
    """Arc lengths between consecutive parameters ``0 = l_0 < l_1 < ... < l_N``."""
    return integrate_pieces(lambda u: np.hypot(*np.moveaxis(derivative(curve, u), -1, 0)), l)


def ellipse_parameters(x):
    return np.mod(np.arctan2(x[:, 1] / B_AXIS, x[:, 0] / A_AXIS) / (2 * np.pi), 1.0)


# --- place_by_shape --------------------------------------------------------------------------

@pytest.mark.parametrize("n", [12, 50])
@pytest.mark.parametrize("curve", [ellipse_curve, fig3_left], ids=["ellipse", "fig3"])
def test_uniform_shape_gives_uniform_arc_length(curve, n):
    x = placement.place_by_shape(curve, n, shape_function("uniform"))
    l = placement.shape_parameters(curve, n, shape_function("uniform"))
    np.testing.assert_allclose(x, curve(l), rtol=0, atol=1e-15)
    arcs = arc_lengths(curve, l)
    np.testing.assert_allclose(arcs, arcs.sum() / n, rtol=1e-12)
    assert np.all(np.diff(l) > 0) and l[-1] == 1.0


def test_uniform_placement_on_the_ellipse_is_not_uniform_in_u():
    x = placement.place_by_shape(ellipse_curve, 12, shape_function("smoothed", epsilon=0.0))
    np.testing.assert_allclose(x[-1], [A_AXIS, 0.0], atol=1e-15)
    np.testing.assert_allclose(exact.ellipse_residual(x, A_AXIS, B_AXIS), 0.0, atol=1e-14)
    l = ellipse_parameters(x)
    l[-1] = 1.0
    arcs = arc_lengths(ellipse_curve, l)
    np.testing.assert_allclose(arcs, LENGTH / 12, rtol=1e-12)
    assert np.max(np.abs(np.diff(np.concatenate([[0.0], l])) - 1 / 12)) > 0.01


@pytest.mark.parametrize("curve", [ellipse_curve, egg], ids=["ellipse", "egg"])
@pytest.mark.parametrize("n", [12, 31])
def test_abs_shape_gives_equal_turning(curve, n):
    """``phi = |k|``: ``int |k| g`` is the tangent angle, so the angles are equally spaced."""
    l = placement.shape_parameters(curve, n, shape_function("abs"))
    t = derivative(curve, np.concatenate([[0.0], l]))
    angles = np.unwrap(np.arctan2(t[:, 1], t[:, 0]))
    np.testing.assert_allclose(np.diff(angles), 2 * np.pi / n, rtol=1e-11)


@pytest.mark.parametrize("shape", [shape_function("power", p=2 / 3),
                                   shape_function("smoothed", epsilon=0.9),
                                   shape_function("sqrt", epsilon=0.5)],
                         ids=["k^2/3", "eps=0.9", "sqrt"])
def test_shape_placement_has_unit_relative_local_length(shape):
    """Between consecutive points ``int phi(k) g`` is the same (``r_phi = 1``)."""
    n = 20
    l = placement.shape_parameters(ellipse_curve, n, shape)

    def density(u):
        zeta = A_AXIS**2 * np.sin(2 * np.pi * u) ** 2 + B_AXIS**2 * np.cos(2 * np.pi * u) ** 2
        return shape(A_AXIS * B_AXIS * zeta**-1.5) * 2 * np.pi * np.sqrt(zeta)

    pieces = integrate_pieces(density, l)
    np.testing.assert_allclose(pieces, pieces.mean(), rtol=1e-12)
    # Not the uniform division of u, which would pass trivially.
    assert np.std(np.diff(np.concatenate([[0.0], l]))) > 1e-3


@pytest.mark.parametrize("n", [12, 40])
def test_area_optimal_placement_of_the_ellipse_is_uniform_in_u(n):
    """``|k|^(1/3) g = 2 pi (ab)^(1/3)`` is constant on the ellipse (the affine arc length)."""
    x = placement.place_by_shape(ellipse_curve, n, shape_function("power", p=1 / 3))
    np.testing.assert_allclose(x, exact.ellipse(n, A_AXIS, B_AXIS), atol=1e-13)


# --- Table 1 ---------------------------------------------------------------------------------

TABLE1_SHAPES = {
    "uniform": shape_function("smoothed", epsilon=0.0),
    "eps=0.9": shape_function("smoothed", epsilon=0.9),
    "eps=1": shape_function("smoothed", epsilon=1.0),
    "k^2/3": shape_function("power", p=2 / 3),
    "k^1/3": shape_function("power", p=1 / 3),
}


def defects(name: str, n: int) -> tuple[float, float]:
    x = placement.place_by_shape(ellipse_curve, n, TABLE1_SHAPES[name])
    return placement.length_area_defects(x, LENGTH, AREA)


@pytest.fixture(scope="module")
def table1() -> dict:
    return {name: defects(name, 12) for name in TABLE1_SHAPES}


def format_table1(table: dict) -> str:
    return "\n".join(f"{name:8s} Delta_L = {dl:.10f}  Delta_A = {da:.10f}"
                     for name, (dl, da) in table.items())


def test_table1_length_optimal_shape(table1):
    best = min(table1, key=lambda name: table1[name][0])
    assert best == "k^2/3", format_table1(table1)


def test_table1_area_optimal_shape(table1):
    best = min(table1, key=lambda name: table1[name][1])
    assert best == "k^1/3", format_table1(table1)


def test_table1_defects_are_positive(table1):
    """Inscribed polygons of a convex curve are shorter and smaller."""
    assert all(dl > 0.0 and da > 0.0 for dl, da in table1.values()), format_table1(table1)


def test_crystalline_placement_is_the_abs_placement_on_the_ellipse(table1):
    x = placement.place_crystalline(ellipse_curve, 12)
    np.testing.assert_allclose(placement.length_area_defects(x, LENGTH, AREA), table1["eps=1"],
                               rtol=1e-12)


@pytest.mark.parametrize("name", list(TABLE1_SHAPES))
def test_table1_defects_fall_like_n_squared(name):
    coarse, fine = defects(name, 64), defects(name, 128)
    ratios = np.array(coarse) / np.array(fine)
    assert np.all((3.5 < ratios) & (ratios < 4.5)), f"{name}: N=64 {coarse}, N=128 {fine}"


# --- place_crystalline -----------------------------------------------------------------------

@pytest.mark.parametrize("n", [12, 37, 64])
def test_crystalline_placement_on_the_ellipse_closed_form(n):
    x = placement.place_crystalline(ellipse_curve, n)
    psi = 2 * np.pi * np.arange(1, n + 1) / n
    s = np.arctan2(B_AXIS * np.sin(psi), A_AXIS * np.cos(psi))
    expected = np.stack([A_AXIS * np.cos(s), B_AXIS * np.sin(s)], axis=1)
    np.testing.assert_allclose(x, expected, rtol=0, atol=1e-13)
    np.testing.assert_allclose(x[-1], [A_AXIS, 0.0], atol=1e-15)


@pytest.mark.parametrize("n", [12, 25])
def test_crystalline_tangents(n):
    l = placement.crystalline_parameters(egg, n)
    t = derivative(egg, l)
    t /= np.hypot(*t.T)[:, None]
    psi = 2 * np.pi * np.arange(1, n + 1) / n
    np.testing.assert_allclose(t, np.stack([-np.sin(psi), np.cos(psi)], axis=1), atol=1e-12)
    np.testing.assert_allclose(placement.place_crystalline(egg, n), egg(l), atol=1e-15)


def test_crystalline_placement_refuses_a_non_convex_curve():
    with pytest.raises(GeometryError, match="convex"):
        placement.place_crystalline(fig3_left, 12)


def test_crystalline_placement_refuses_a_clockwise_curve():
    with pytest.raises(GeometryError, match="counter-clockwise"):
        placement.place_crystalline(lambda u: ellipse_curve(-u), 12)


# --- checks and defects ------------------------------------------------------------------------

@pytest.mark.parametrize("n", [3, 10, 100])
def test_length_area_defects_of_regular_polygons(n):
    x = exact.circle(n, 2.0)
    dl, da = placement.length_area_defects(x, 4 * np.pi, 4 * np.pi)
    assert dl == pytest.approx(1 - n * math.sin(math.pi / n) / math.pi, rel=1e-12)
    assert da == pytest.approx(1 - n * math.sin(2 * math.pi / n) / (2 * math.pi), rel=1e-12)


@pytest.mark.parametrize("n", [2, 0, 3.5])
def test_place_by_shape_refuses_bad_n(n):
    with pytest.raises(GeometryError, match="integer >= 3"):
        placement.place_by_shape(ellipse_curve, n, shape_function("uniform"))


def test_place_by_shape_refuses_a_bad_curve():
    with pytest.raises(GeometryError, match=r"\(M, 2\) array"):
        placement.place_by_shape(lambda u: np.asarray(u), 12, shape_function("uniform"))


def test_place_by_shape_refuses_a_negative_shape_function():
    """``phi = k`` is negative on the non-convex parts of the curve of Fig. 3."""
    with pytest.raises(GeometryError, match="not positive"):
        placement.place_by_shape(fig3_left, 12, shape_function("expression", phi="k"))


def test_abs_placement_of_a_curve_with_inflections():
    """``phi = |k|`` vanishes only at inflection points: the placement still exists."""
    x = placement.place_by_shape(fig3_left, 24, shape_function("abs"))
    assert x.shape == (24, 2)
    assert np.all(np.isfinite(x))
