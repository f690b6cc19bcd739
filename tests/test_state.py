"""Several curves in one state: layout, orientation by nesting, evolution with vanishing curves."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flow import exact
from flow.errors import GeometryError
from flow.laws import curvature, forced
from flow.solver import Cadence, TimeControl, evolve
from flow.state import State, nesting_depths, orient_by_nesting, signed_area
from flow.tangential import curvature_adjusted


def circle(n: int, radius: float, center=(0.0, 0.0), clockwise: bool = False) -> np.ndarray:
    x = exact.circle(n, radius, center)
    return np.ascontiguousarray(np.roll(x[::-1], 1, axis=0)) if clockwise else x


def test_state_layout_and_selection() -> None:
    state = State.from_curves([circle(5, 1.0), circle(7, 0.5, (3, 0)), circle(4, 0.2, (0, 3))])
    assert state.curves == 3
    assert state.offsets.tolist() == [0, 5, 12, 16]
    assert state.ids.tolist() == [0, 1, 2] and state.next_id == 3
    np.testing.assert_array_equal(state.curve(1), circle(7, 0.5, (3, 0)))
    kept = state.select([2, 0])
    assert kept.ids.tolist() == [2, 0] and kept.next_id == 3
    assert kept.offsets.tolist() == [0, 4, 9]
    with pytest.raises(ValueError, match="inconsistent state"):
        State(np.zeros((5, 2)), np.array([0, 3]), np.array([True]), np.array([0]), 1)


def test_orientation_follows_nesting() -> None:
    # An annulus (outer, hole) and an island inside the hole, all given counter-clockwise,
    # plus a separate disk given clockwise.
    curves = [circle(32, 3.0), circle(32, 2.0), circle(32, 1.0), circle(32, 1.0, (10, 0), True)]
    assert nesting_depths(curves) == [0, 1, 2, 0]
    oriented, flipped = orient_by_nesting(curves)
    assert flipped == [False, True, False, True]
    assert [np.sign(signed_area(c)) for c in oriented] == [1, -1, 1, 1]
    # A reversed curve keeps its first vertex.
    np.testing.assert_array_equal(oriented[1][0], curves[1][0])
    np.testing.assert_allclose(np.sort(oriented[1], axis=0), np.sort(curves[1], axis=0))
    with pytest.raises(GeometryError, match="encloses no area"):
        orient_by_nesting([np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])])


def test_curves_stepped_together_equal_each_stepped_alone() -> None:
    """Each curve has its own solve and averages: with a fixed step, bit for bit."""
    curves = [exact.ellipse(40, 1.0, 0.6), circle(24, 0.7, (3.0, 0.5)),
              circle(30, 0.4, (-2.0, 2.0))]
    law, tangential = curvature(), curvature_adjusted("smoothed", epsilon=0.3)
    control = TimeControl(step=2e-4, end=0.02)
    together = evolve(State.from_curves(curves), law, tangential, control)
    assert together.status == "finished" and together.steps == 100
    for c, x in enumerate(curves):
        alone = evolve(x, law, tangential, control)
        np.testing.assert_array_equal(together.final.x[together.final.offsets[c]:
                                                       together.final.offsets[c + 1]],
                                      alone.final.x)


def test_three_circles_shrink_and_vanish_one_by_one() -> None:
    radii = (1.0, 0.8, 0.5)
    centers = ((0.0, 0.0), (3.0, 0.0), (0.0, 3.0))
    n = 64
    state = State.from_curves([circle(n, r, c) for r, c in zip(radii, centers, strict=True)])
    events, errors = [], []

    def on_output(snapshot) -> None:
        for c, curve_id in enumerate(snapshot.ids):
            r0 = radii[curve_id]
            exact_r = math.sqrt(max(r0**2 - 2.0 * snapshot.t, 0.0))
            if exact_r > 0.3:
                points = snapshot.x[snapshot.offsets[c]:snapshot.offsets[c + 1]]
                radius = np.hypot(*(points - centers[curve_id]).T)
                errors.append(float(np.abs(radius - exact_r).max()))

    result = evolve(state, curvature(), curvature_adjusted(epsilon=0.0), TimeControl(step=0.1 / n**2,
                                                                          end=0.6),
                    cadence=Cadence(every=0.01), on_output=on_output, on_event=events.append)
    assert max(errors) < 2e-3, max(errors)
    # The smallest circle goes first, then the middle one; the last one ends the run.
    assert [e.kind for e in events] == ["vanish", "vanish"]
    assert [e.parents for e in events] == [(2,), (1,)]
    for event, r0 in zip(events, (0.5, 0.8), strict=True):
        assert event.t == pytest.approx(r0**2 / 2, abs=2e-3)
    assert result.status == "finished" and result.reason == "vanished"
    assert result.final.t == pytest.approx(0.5, abs=2e-3)
    assert result.final.ids.tolist() == [0]
    assert result.final.curve_data["area"][0] / result.final.curve_data["area0"][0] < 1e-6


def test_a_curve_vanishing_before_the_end_leaves_the_others_to_the_end() -> None:
    state = State.from_curves([circle(32, 1.0), circle(32, 0.3, (3.0, 0.0))])
    result = evolve(state, curvature(), curvature_adjusted(epsilon=0.0), TimeControl(step=1e-4, end=0.1))
    assert result.status == "finished" and result.reason == "end"
    assert result.final.t == 0.1
    assert result.final.ids.tolist() == [0]
    assert [e.parents for e in result.events] == [(1,)]


def test_a_hole_runs_clockwise_and_forcing_shrinks_the_region() -> None:
    """beta = F > 0 moves every boundary into the region: the annulus gets thinner."""
    outer, hole = circle(64, 2.0), circle(64, 1.0, clockwise=True)
    law = forced("0", "1")  # w = 0: beta = F = 1
    result = evolve(State.from_curves([outer, hole]), law, curvature_adjusted("uniform"),
                    TimeControl(step=1e-3, end=0.2))
    assert result.status == "finished"
    radius = [np.hypot(*result.final.x[a:b].T).mean()
              for a, b in zip(result.final.offsets[:-1], result.final.offsets[1:], strict=True)]
    assert radius[0] == pytest.approx(1.8, abs=1e-3)
    assert radius[1] == pytest.approx(1.2, abs=1e-3)
    assert result.final.curve_data["area"][1] < 0  # the hole is still clockwise
