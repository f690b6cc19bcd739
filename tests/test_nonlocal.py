"""Nonlocal and time-dependent laws: area- and length-preserving flows, t, L, A in expressions."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from flow import exact, laws
from flow.solver import Cadence, TimeControl, evolve
from flow.tangential import curvature_adjusted


def _history(law, x, control, every):
    rows = []
    result = evolve(x, law, curvature_adjusted(epsilon=0.0), control, cadence=Cadence(every=every),
                    on_output=lambda s: rows.append((s.t, s.length, s.area)))
    assert result.status == "finished", result.message
    return result, np.array(rows)


def test_area_preserving_flow_keeps_the_area_exactly_and_rounds_the_ellipse() -> None:
    result, rows = _history(laws.area_preserving(), exact.ellipse(128, 3.0, 1.0),
                            TimeControl(step=None, end=10.0), every=0.5)
    area = rows[:, 2]
    assert np.max(np.abs(area / area[0] - 1.0)) < 1e-12
    # The length decreases (the flow is the gradient flow of length at fixed area) ...
    assert np.all(np.diff(rows[:, 1]) < 0)
    # ... and the curve tends to the circle of the same area, radius sqrt(3 * 1).
    radius = np.hypot(*result.final.x.T)
    assert np.max(np.abs(radius - math.sqrt(3.0))) < 1e-3


def test_length_preserving_flow_keeps_the_length_exactly() -> None:
    _, rows = _history(laws.length_preserving(), exact.ellipse(128, 3.0, 1.0),
                       TimeControl(step=1e-4, end=1.0), every=0.1)
    length = rows[:, 1]
    assert np.max(np.abs(length / length[0] - 1.0)) < 1e-12
    # At fixed length the area grows (towards the circle of that length).
    assert np.all(np.diff(rows[:, 2]) > 0)


def _radius(result) -> float:
    return float(np.mean(np.hypot(*result.final.x.T)))


def test_a_time_dependent_force_matches_its_ode_on_a_circle() -> None:
    """beta = k + sin(t) on a circle: R' = -1/R - sin(t) (the normal points inwards)."""
    from scipy.integrate import solve_ivp

    errors = []
    for n in (64, 128):
        law = laws.expression(w="1", F="sin(t)")
        result = evolve(exact.circle(n, 1.0), law, curvature_adjusted(epsilon=0.0),
                        TimeControl(step=0.05 / n**2, end=0.3))
        ode = solve_ivp(lambda t, r: -1.0 / r - np.sin(t), (0.0, 0.3), [1.0], rtol=1e-12,
                        atol=1e-14)
        errors.append(abs(_radius(result) - ode.y[0, -1]))
    assert errors[1] < 1e-4
    assert errors[0] / errors[1] > 3.0  # O(N^-2)


def test_length_and_area_in_an_expression_law() -> None:
    """w = L / (2 pi) = R and F = -A / pi = -R^2 give beta = 1 - R^2: R = tanh(atanh(R0) - t)."""
    law = laws.expression(w="L/(2*pi)", F="-A/pi")
    n = 128
    result = evolve(exact.circle(n, 0.5), law, curvature_adjusted(epsilon=0.0),
                    TimeControl(step=0.05 / n**2, end=0.2))
    assert _radius(result) == pytest.approx(math.tanh(math.atanh(0.5) - 0.2), abs=2e-4)


def test_expression_laws_run_compiled_without_a_python_call_per_step() -> None:
    """Count Python function calls during runs of 10000 and 20000 steps: the same."""
    law = laws.expression(w="L/(2*pi)", F="sin(t) - A/pi")
    x = exact.circle(32, 0.5)

    def calls(steps: int) -> int:
        count = [0]

        def profile(frame, event, arg):
            if event == "call":
                count[0] += 1

        sys.setprofile(profile)
        try:
            result = evolve(x, law, curvature_adjusted(epsilon=0.0), TimeControl(step=1e-6, end=steps * 1e-6),
                            poll_steps=100_000)
        finally:
            sys.setprofile(None)
        assert result.steps == steps
        return count[0]

    calls(10)  # compile
    assert abs(calls(20000) - calls(10000)) < 50
