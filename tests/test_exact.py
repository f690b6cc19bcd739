"""Tests of flow.exact: the exact solutions satisfy their ODEs (Section 6)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flow import exact, laws
from flow.geometry import compute_length

H = 1e-5


def central_difference(f, t, scale=1.0):
    h = H * scale
    return (f(t + h) - f(t - h)) / (2 * h)


@pytest.mark.parametrize("gamma", [1.0, 1 / 3, 0.5, 2.0])
@pytest.mark.parametrize("radius0", [0.7, 1.0, 2.5])
def test_circle_radius_solves_its_ode(gamma, radius0):
    """``dR/dt = -k^gamma = -R^-gamma``, ``R(0) = R0``, ``R(T) = 0``."""
    T = exact.circle_extinction_time(radius0, gamma)
    t = np.linspace(0.05, 0.9, 7) * T

    def radius(s):
        return exact.circle_radius(s, radius0, gamma)

    np.testing.assert_allclose(central_difference(radius, t, T), -radius(t) ** -gamma, rtol=1e-7)
    assert radius(0.0) == pytest.approx(radius0, rel=1e-15)
    assert radius(T) == pytest.approx(0.0, abs=1e-12)
    assert radius(T * 1.1) == 0.0


def test_circle_radius_of_curvature_flow():
    np.testing.assert_allclose(exact.circle_radius(np.array([0.0, 0.1, 0.25]), 1.0),
                               np.sqrt(1.0 - 2.0 * np.array([0.0, 0.1, 0.25])), rtol=1e-15)


@pytest.mark.parametrize("a, b", [(3.0, 1.0), (1.0, 1.0), (2.0, 0.5)])
def test_affine_ellipse_scale_solves_its_ode(a, b):
    """``beta = k^(1/3)`` on ``eta z``: ``eta' = -(ab)^(-2/3) eta^(-1/3)``."""
    T = exact.affine_ellipse_extinction_time(a, b)
    t = np.linspace(0.05, 0.9, 7) * T

    def eta(s):
        return exact.affine_ellipse_scale(s, a, b)

    np.testing.assert_allclose(central_difference(eta, t),
                               -(a * b) ** (-2 / 3) * eta(t) ** (-1 / 3), rtol=1e-7)
    assert eta(0.0) == 1.0
    assert eta(T) == pytest.approx(0.0, abs=1e-12)
    assert exact.affine_ellipse_extinction_time(3.0, 1.0) == pytest.approx(1.5601, abs=1e-4)


def ellipse_normal_velocity_ratio(law, a, b, eta, theta):
    """``beta / (-(z . n) / eta...)``: for ``x = eta z``, ``beta = -eta' ab zeta^(-1/2)``."""
    zeta = a**2 * np.sin(theta) ** 2 + b**2 * np.cos(theta) ** 2
    k = a * b / eta * zeta**-1.5
    nu = np.arctan2(b * np.cos(theta), -a * np.sin(theta))
    beta = law.evaluate(x1=eta * a * np.cos(theta), x2=eta * b * np.sin(theta), nu=nu, k=k)
    return beta / (a * b * zeta**-0.5)


@pytest.mark.parametrize("a, b, T", [(3.0, 1.0, 1.0), (2.0, 1.5, 0.4)])
def test_weighted_ellipse_is_self_similar(a, b, T):
    """With Table 6's weight every point moves with ``-eta'(t) = 1 / (2 T eta)``."""
    law = laws.anisotropic(exact.weighted_ellipse_weight(a, b, T))
    theta = np.linspace(0.0, 2 * np.pi, 37)
    for t in (0.0, 0.3 * T, 0.8 * T):
        eta = float(exact.weighted_ellipse_scale(t, T))
        ratio = ellipse_normal_velocity_ratio(law, a, b, eta, theta)
        d_eta = central_difference(lambda s: exact.weighted_ellipse_scale(s, T), t, T)
        np.testing.assert_allclose(ratio, 1.0 / (2 * T * eta), rtol=1e-12)
        assert ratio[0] == pytest.approx(-d_eta, rel=1e-8)


def test_affine_ellipse_is_self_similar():
    a, b = 3.0, 1.0
    theta = np.linspace(0.0, 2 * np.pi, 37)
    for t in (0.0, 0.5, 1.2):
        eta = float(exact.affine_ellipse_scale(t, a, b))
        ratio = ellipse_normal_velocity_ratio(laws.affine(), a, b, eta, theta)
        d_eta = central_difference(lambda s: exact.affine_ellipse_scale(s, a, b), t)
        # beta / (ab zeta^-1/2) = -eta', the same at every point.
        np.testing.assert_allclose(ratio, ratio[0], rtol=1e-12)
        assert ratio[0] == pytest.approx(-d_eta, rel=1e-8)


@pytest.mark.parametrize("a, b", [(3.0, 1.0), (1.0, 3.0), (2.0, 2.0), (1.0, 0.1)])
def test_ellipse_length_against_a_fine_polygon(a, b):
    polygon = compute_length(exact.ellipse(200_000, a, b))
    assert exact.ellipse_length(a, b) == pytest.approx(polygon, rel=1e-9)


def test_circle_length_and_area():
    assert exact.ellipse_length(2.0, 2.0) == pytest.approx(4 * math.pi, rel=1e-15)
    assert exact.ellipse_area(3.0, 1.0) == pytest.approx(3 * math.pi, rel=1e-15)


@pytest.mark.parametrize("n", [3, 12, 101])
def test_ellipse_vertices(n):
    x = exact.ellipse(n, 3.0, 1.0)
    assert x.shape == (n, 2)
    np.testing.assert_allclose(x[-1], [3.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(exact.ellipse_residual(x, 3.0, 1.0), 0.0, atol=1e-15)
    angles = np.unwrap(np.arctan2(x[:, 1] / 1.0, x[:, 0] / 3.0))
    np.testing.assert_allclose(np.diff(angles), 2 * np.pi / n, rtol=1e-12)
    staggered = exact.ellipse(n, 3.0, 1.0, offset=-0.5)
    np.testing.assert_allclose(np.arctan2(staggered[-1, 1], staggered[-1, 0] / 3.0),
                               -np.pi / n, rtol=1e-12)


def test_circle_centre_and_residual():
    x = exact.circle(10, 2.0, center=(1.0, -1.0))
    np.testing.assert_allclose(np.hypot(*(x - [1.0, -1.0]).T), 2.0, rtol=1e-15)
    residual = exact.ellipse_residual(np.array([[3.3, 0.0], [0.0, 0.9]]), 3.0, 1.0)
    np.testing.assert_allclose(residual, [0.21, 0.19], rtol=1e-12)
