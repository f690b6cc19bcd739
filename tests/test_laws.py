"""Tests of flow.laws: each law evaluates as its formula, compiled and with numpy."""

from __future__ import annotations

import numpy as np
import pytest

from flow import exact, laws
from flow.errors import ExpressionError, FlowError
from flow.solver import evaluate_fields
from flow.tangential import Tangential


@pytest.fixture
def points() -> dict:
    rng = np.random.default_rng(11)
    return {"x1": rng.uniform(-2, 2, 13), "x2": rng.uniform(-2, 2, 13),
            "nu": rng.uniform(0, 4 * np.pi, 13), "k": rng.uniform(-5, 5, 13)}


def test_curvature_law(points):
    beta = laws.curvature().evaluate(**points)
    np.testing.assert_allclose(beta, points["k"], rtol=1e-15)


@pytest.mark.parametrize("gamma, epsilon", [(0.5, 1e-3), (1 / 3, 1e-2), (0.25, 0.5)])
def test_power_law_below_one_is_regularized(gamma, epsilon):
    k = np.array([0.0, 0.1 * epsilon, -0.5 * epsilon, epsilon, 2.0 * epsilon, 0.7, -3.0, 40.0])
    beta = laws.power(gamma, epsilon).evaluate(x1=0.0, x2=0.0, nu=0.0, k=k)
    expected = np.maximum(np.abs(k), epsilon) ** (gamma - 1.0) * k
    np.testing.assert_allclose(beta, expected, rtol=1e-14)
    # Away from zero it is the signed power |k|^gamma sign(k); near zero it is linear.
    big = np.abs(k) >= epsilon
    np.testing.assert_allclose(beta[big], np.sign(k[big]) * np.abs(k[big]) ** gamma, rtol=1e-14)
    np.testing.assert_allclose(beta[:3], epsilon ** (gamma - 1.0) * k[:3], rtol=1e-14)
    assert np.all(np.isfinite(beta))


@pytest.mark.parametrize("gamma", [1.0, 1.5, 2.0])
def test_power_law_at_and_above_one(gamma):
    k = np.array([-2.0, -0.3, 0.0, 0.4, 3.0])
    beta = laws.power(gamma).evaluate(x1=0.0, x2=0.0, nu=0.0, k=k)
    np.testing.assert_allclose(beta, np.sign(k) * np.abs(k) ** gamma, rtol=1e-14, atol=0)


def test_affine_law_is_the_signed_cube_root():
    k = np.array([-8.0, -0.125, 0.0, 1e-6, 0.001, 0.5, 27.0])
    beta = laws.affine().evaluate(x1=0.0, x2=0.0, nu=0.0, k=k)
    expected = np.where(np.abs(k) >= 1e-3, np.cbrt(k), k * 1e-3 ** (-2 / 3))
    np.testing.assert_allclose(beta, expected, rtol=1e-14)
    assert beta[0] == pytest.approx(-2.0, rel=1e-14)
    assert laws.affine().name == "affine"


def test_anisotropic_law(points):
    law = laws.anisotropic("1 - 7/9*cos(3*nu)")
    expected = (1 - 7 / 9 * np.cos(3 * points["nu"])) * points["k"]
    np.testing.assert_allclose(law.evaluate(**points), expected, rtol=1e-13)


def test_forced_law(points):
    law = laws.forced("1 - 0.7*cos(6*nu)", "sin(nu)")
    nu, k = points["nu"], points["k"]
    expected = (1 - 0.7 * np.cos(6 * nu)) * k + np.sin(nu)
    np.testing.assert_allclose(law.evaluate(**points), expected, rtol=1e-13, atol=1e-14)


def test_position_law_with_an_expression(points):
    law = laws.position(F="x1*cos(nu) - x2**2")
    p = points
    expected = p["k"] + p["x1"] * np.cos(p["nu"]) - p["x2"] ** 2
    np.testing.assert_allclose(law.evaluate(**p), expected, rtol=1e-13, atol=1e-14)


@pytest.mark.parametrize("force, overrides", [("nakamura-ellipse", {}),
                                              ("nakamura-radial", {}),
                                              ("nakamura-ellipse", {"p": 2.0, "q": 0.5})])
def test_position_law_presets(points, force, overrides):
    law = laws.position(force=force, **overrides)
    p = points
    x1, x2, nu, k = p["x1"], p["x2"], p["nu"], p["k"]
    if force == "nakamura-ellipse":
        a, b = overrides.get("p", 1.25), overrides.get("q", 3.0)
        f = -2 * a * b * np.sin(b * (4 * x1**2 + x2**2)) * (-4 * x1 * np.sin(nu) + x2 * np.cos(nu))
    else:
        a, b = 1.956, 1.15
        f = (2 * a * b * np.pi * np.cos(b * np.pi * (x1**2 + x2**2))
             * (-x1 * np.sin(nu) + x2 * np.cos(nu)))
    np.testing.assert_allclose(law.evaluate(**p), k + f, rtol=1e-12, atol=1e-12)


def test_position_law_needs_a_force():
    with pytest.raises(FlowError, match="needs F or force"):
        laws.position()


def test_expression_law(points):
    law = laws.expression(w="1 + x1**2 + 0.1*sin(nu)*k", F="x2 - cos(nu)")
    p = points
    w = 1 + p["x1"] ** 2 + 0.1 * np.sin(p["nu"]) * p["k"]
    np.testing.assert_allclose(law.evaluate(**p), w * p["k"] + p["x2"] - np.cos(p["nu"]),
                               rtol=1e-13, atol=1e-13)


def test_expression_law_refuses_code(capfd):
    with pytest.raises(ExpressionError, match="velocity.w") as info:
        laws.expression(w="__import__('os').system('echo hi')")
    assert "unknown name" in str(info.value) or "not allowed" in str(info.value)
    assert "hi" not in capfd.readouterr().out


def test_expression_law_refuses_code_as_an_unknown_name():
    with pytest.raises(ExpressionError, match="unknown name '__import__'"):
        laws.expression(w="__import__('os').system('echo hi')")


@pytest.mark.parametrize("w", ["__import__('os')", "open('x')", "eval('1')", "os"])
def test_expression_law_refuses_unknown_functions(w):
    with pytest.raises(ExpressionError, match="unknown name"):
        laws.expression(w=w)


@pytest.mark.parametrize("w, F, match", [
    ("k + y", "0", "unknown name"),
    ("1", "k", "unknown name"),  # F does not depend on k.
])
def test_expression_law_refuses_unknown_variables(w, F, match):
    with pytest.raises(ExpressionError, match=match):
        laws.expression(w=w, F=F)


def test_sharp_image_law_on_a_constant_image():
    law = laws.sharp_image(np.ones((4, 4)), (-1.0, 1.0, -1.0, 1.0), F_max=30.0, F_min=-20.0)
    k = np.array([0.5, -1.0, 2.0])
    beta = law.evaluate(x1=np.array([0.0, 0.3, -0.9]), x2=np.array([0.1, -0.2, 0.8]),
                        nu=np.zeros(3), k=k)
    np.testing.assert_allclose(beta, k - 20.0, rtol=1e-14)


def test_make_law_by_name():
    assert laws.make_law("power", gamma=0.5).name == "power"
    with pytest.raises(FlowError, match="unknown normal velocity law 'curvatur'"):
        laws.make_law("curvatur")


def _disc_image(n: int = 120) -> np.ndarray:
    """A bright disc of radius 0.8 on [-1.5, 1.5]^2, smooth edges (row 0 on top)."""
    c = (np.arange(n) + 0.5) / n * 3.0 - 1.5
    x1, x2 = np.meshgrid(c, c[::-1])
    return 0.5 * (1 - np.tanh((np.hypot(x1, x2) - 0.8) / 0.1))


@pytest.mark.parametrize("law", [
    laws.forced("1 - 0.7*cos(6*nu)", "sin(nu)"),
    laws.position(force="nakamura-ellipse"),
    laws.geodesic(_disc_image(), [-1.5, 1.5, -1.5, 1.5], smoothing=0.05),
    laws.sharp_image(_disc_image(), [-1.5, 1.5, -1.5, 1.5], 30.0, -30.0),
], ids=["forced", "position", "geodesic", "sharp-image"])
def test_compiled_law_agrees_with_numpy(law):
    """The time loop evaluates beta on edges at the midpoint with the edge angle and curvature."""
    x = exact.ellipse(30, 1.2, 0.7) + np.array([0.1, -0.05])
    s = evaluate_fields(x, law, Tangential("none"))
    mid = 0.5 * (x + np.roll(x, 1, axis=0))
    expected = law.evaluate(x1=mid[:, 0], x2=mid[:, 1], nu=s.fields["edge_tangent_angle"],
                            k=s.fields["edge_curvature"])
    np.testing.assert_allclose(s.fields["edge_normal_velocity"], expected, rtol=1e-12,
                               atol=1e-12)
    vertex = law.evaluate(x1=x[:, 0], x2=x[:, 1], nu=s.fields["tangent_angle"],
                          k=s.fields["curvature"])
    np.testing.assert_allclose(s.fields["normal_velocity"], vertex, rtol=1e-12, atol=1e-12)
