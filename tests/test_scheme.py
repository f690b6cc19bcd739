"""Tests of the compiled pieces of the Section 5 scheme: cyclic tridiagonal solve, velocities."""

from __future__ import annotations

import numpy as np
import pytest

from flow import exact
from flow.kernels import solve_cyclic_tridiagonal
from flow.laws import affine, curvature
from flow.solver import evaluate_fields
from flow.tangential import Tangential, curvature_adjusted


def dense(lower, diag, upper):
    n = diag.size
    a = np.diag(diag)
    for i in range(n):
        a[i, (i - 1) % n] += lower[i]
        a[i, (i + 1) % n] += upper[i]
    return a


def periodic_system(seed: int, n: int, sign: float):
    rng = np.random.default_rng(seed)
    lower = rng.uniform(-1, 1, n)
    upper = rng.uniform(-1, 1, n)
    diag = sign * (np.abs(lower) + np.abs(upper) + rng.uniform(0.1, 2.0, n))
    return lower, diag, upper, rng.normal(size=n), rng.normal(size=n)


@pytest.mark.parametrize("n", [3, 4, 17, 100])
@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_cyclic_tridiagonal_matches_dense_solve(n, seed, sign):
    lower, diag, upper, rhs1, rhs2 = periodic_system(seed, n, sign)
    out1, out2, c, z = (np.zeros(n) for _ in range(4))
    pivot = solve_cyclic_tridiagonal(lower, diag, upper, rhs1, rhs2, out1, out2, c, z)
    a = dense(lower, diag, upper)
    expected = np.linalg.solve(a, np.stack([rhs1, rhs2], axis=1))
    assert pivot > 0.0
    np.testing.assert_allclose(out1, expected[:, 0], rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(out2, expected[:, 1], rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(a @ out1, rhs1, atol=1e-12)


def test_cyclic_tridiagonal_of_the_scheme_matrix():
    """The matrix of a time step: rows sum to one, so constants are reproduced."""
    n = 50
    rng = np.random.default_rng(4)
    a_minus, a_plus = rng.uniform(0.5, 3.0, n), rng.uniform(0.5, 3.0, n)
    tau = 0.3
    lower, upper = -tau * a_minus, -tau * a_plus
    diag = 1.0 + tau * (a_minus + a_plus)
    out1, out2, c, z = (np.zeros(n) for _ in range(4))
    solve_cyclic_tridiagonal(lower, diag, upper, np.full(n, 2.5), np.arange(n, dtype=float),
                             out1, out2, c, z)
    np.testing.assert_allclose(out1, 2.5, rtol=1e-13)
    np.testing.assert_allclose(dense(lower, diag, upper) @ out2, np.arange(n), atol=1e-11)


@pytest.mark.parametrize("tangential", [
    curvature_adjusted("uniform", 100.0, 100.0),
    curvature_adjusted("smoothed", 100.0, 100.0, epsilon=0.5),
    curvature_adjusted("abs", 10.0, 0.0),
], ids=["uniform", "smoothed", "abs"])
def test_tangential_velocity_is_normalized(tangential):
    """``<phi(k*) alpha> = 0`` (eq. 3.4, discretely ``sum phi(k*_i) alpha_i r*_i = 0``)."""
    x = exact.ellipse(40, 3.0, 1.0)
    s = evaluate_fields(x, curvature(), tangential)
    alpha = s.fields["tangential_velocity"]
    r = s.fields["edge_length"]
    phi = tangential.shape(s.fields["curvature"])
    assert np.max(np.abs(alpha)) > 1.0
    assert abs(np.sum(phi * alpha * 0.5 * (r + np.roll(r, -1)))) < 1e-10 * np.max(np.abs(alpha))


@pytest.mark.parametrize("tangential", [
    Tangential("none"),
    curvature_adjusted("uniform", 100.0, 100.0),
    curvature_adjusted("smoothed", 100.0, 100.0, epsilon=0.5),
    Tangential("crystalline"),
], ids=["none", "uniform", "smoothed", "crystalline"])
def test_regular_polygon_has_no_tangential_velocity(tangential):
    s = evaluate_fields(exact.circle(24, 1.3), curvature(), tangential)
    np.testing.assert_allclose(s.fields["tangential_velocity"], 0.0, atol=1e-9)
    k = (2 * np.pi / 24) / (2 * 1.3 * np.sin(np.pi / 24))
    np.testing.assert_allclose(s.fields["normal_velocity"], k, rtol=1e-12)
    np.testing.assert_allclose(s.fields["edge_normal_velocity"], k, rtol=1e-12)


def test_uniform_tangential_velocity_solves_the_discrete_equation():
    """For ``phi = 1``: ``alpha_i - alpha_{i-1} = (k_i beta_i - <k beta>) r_i + omega (L/N - r_i)``.

    This is (3.3) with ``phi = 1`` integrated over edge i (Section 5, ``psi_i``), and
    ``omega = kappa1 + kappa2 <k beta>``.
    """
    n = 40
    x = exact.ellipse(n, 3.0, 1.0)
    s = evaluate_fields(x, curvature(), curvature_adjusted("uniform", 5.0, 3.0))
    r = s.fields["edge_length"]
    k = s.fields["edge_curvature"]
    beta = s.fields["edge_normal_velocity"]
    np.testing.assert_allclose(beta, k, rtol=1e-14)
    mean_kbeta = np.sum(k * beta * r) / s.length
    assert s.omega == pytest.approx(5.0 + 3.0 * mean_kbeta, rel=1e-13)
    alpha = s.fields["tangential_velocity"]
    expected = (k * beta - mean_kbeta) * r + s.omega * (s.length / n - r)
    np.testing.assert_allclose(alpha - np.roll(alpha, 1), expected, atol=1e-11)
    assert np.max(np.abs(expected)) > 0.1


@pytest.mark.parametrize("law", [curvature(), affine()], ids=["curvature", "affine"])
def test_crystalline_velocity_is_the_adjusted_one_with_abs_k_and_no_relaxation(law):
    """Example 3: phi = |k| and omega = 0 turn (3.3)-(3.4) into alpha = -d_s beta / k.

    Discretely, psi_i = -r_i (d_s d_s* beta)_i telescopes, so phi(k*_i) alpha_i is exactly
    -(beta_{i+1} - beta_i) / r*_i: the crystalline branch of the kernel must agree.
    """
    x = exact.ellipse(48, 3.0, 1.0)
    adjusted = evaluate_fields(x, law, curvature_adjusted("abs", 0.0, 0.0))
    crystalline = evaluate_fields(x, law, Tangential("crystalline"))
    a = crystalline.fields["tangential_velocity"]
    assert np.max(np.abs(a)) > 0.1
    np.testing.assert_allclose(adjusted.fields["tangential_velocity"], a, atol=1e-10)
    beta = crystalline.fields["edge_normal_velocity"]
    r = crystalline.fields["edge_length"]
    r_dual = 0.5 * (r + np.roll(r, -1))
    expected = -(np.roll(beta, -1) - beta) / (r_dual * crystalline.fields["curvature"])
    np.testing.assert_allclose(a, expected, rtol=1e-12)


def test_adaptive_step_is_formula_5_1():
    """tau = r_min / (4 (1 + lambda)) (w*_max / r_min + |alpha|_max / 2)^-1 for the first step."""
    from flow.solver import TimeControl, evolve

    x = exact.ellipse(40, 3.0, 1.0)
    tangential = curvature_adjusted("smoothed", 100.0, 100.0, epsilon=0.5)
    law = affine()
    s = evaluate_fields(x, law, tangential)
    k_dual = s.fields["curvature"]
    w_max = np.max(np.abs(k_dual) ** (-2.0 / 3.0))
    r_min = s.fields["edge_length"].min()
    a_max = np.abs(s.fields["tangential_velocity"]).max()
    lam = 0.5
    expected = r_min / (4 * (1 + lam)) / (w_max / r_min + a_max / 2)
    result = evolve(x, law, tangential, TimeControl(step=None, lam=lam, max_steps=1))
    assert result.steps == 1
    assert result.final.dt == pytest.approx(expected, rel=1e-12)
    assert result.final.t == pytest.approx(expected, rel=1e-12)
