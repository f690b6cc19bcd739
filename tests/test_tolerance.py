"""The step chosen by accuracy (``time.tolerance``, issue 12): step doubling with Richardson
extrapolation, each step bounded by the stability step (5.1)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from flow import exact, laws
from flow.case import load_case
from flow.runner import run_case
from flow.errors import CaseError
from flow.solver import Cadence, TimeControl, evolve
from flow.tangential import curvature_adjusted


def _run(n: int, control: TimeControl, cadence: Cadence = Cadence()):
    snapshots = []
    result = evolve(exact.ellipse(n, 2.0, 1.0), laws.curvature(), curvature_adjusted(epsilon=0.0), control,
                    cadence=cadence, on_output=snapshots.append)
    assert result.status == "finished", result.message
    return result, snapshots


def _bound(snapshot, lam: float) -> float:
    """The step (5.1) at a snapshot: r_min / (4 (1 + lambda)) / (w*_max / r_min + |alpha|/2)."""
    r = snapshot.fields["edge_length"]
    alpha = snapshot.fields["tangential_velocity"]
    r_min = float(r.min())
    return r_min / (4.0 * (1.0 + lam)) / (1.0 / r_min + 0.5 * float(np.abs(alpha).max()))


def test_every_half_step_is_bounded_by_the_stability_step():
    """The two half steps that advance the state are each within (5.1): the whole step,
    used for the estimate, is at most twice the bound, and a loose tolerance reaches it."""
    _, snapshots = _run(48, TimeControl(step=None, tolerance=1e-4, end=0.05),
                        Cadence(every_steps=1))
    steps = [(a, b) for a, b in zip(snapshots, snapshots[1:], strict=False)
             if b.step == a.step + 1]
    assert len(steps) > 20
    bound_hit = 0
    for before, after in steps[:-1]:  # the last step may be shortened to land on the end
        assert 0.5 * after.dt <= _bound(before, 1.0) * (1 + 1e-9)
        bound_hit += 0.5 * after.dt >= _bound(before, 1.0) * (1 - 1e-9)
    assert bound_hit > 0  # with a loose tolerance the bound is what limits the step


@pytest.mark.parametrize("case", ["fig4a-curvature-left", "fig8a-forced-left",
                                  "fig7a-anisotropic3-left"])
def test_at_the_bound_the_error_stays_within_the_tolerance(case):
    """Non-convex curves with a loose tolerance, where the bound sets most steps: no
    instability of the whole step leaks into the result, which stays within three times
    the tolerance (a bound on the local error; the global error adds up to ~2x here) of a
    run with a tiny one (to t = 0.05)."""
    root = Path(__file__).resolve().parents[1] / "cases" / case

    def final(tol):
        done = run_case(root, [f"time.tolerance={tol}", "time.end=0.05"], write=False)
        assert done.status == "finished", done.message
        return done.result.final.x

    reference = final(1e-9)
    for tol in (1e-4, 1e-5):
        assert float(np.abs(final(tol) - reference).max()) < 3 * tol


def test_the_tolerance_controls_the_time_error():
    """A fixed N: the error against a run with a tiny tolerance falls with the tolerance,
    and the step count grows only like tolerance^(-1/2) (second-order steps)."""
    n = 64
    reference, _ = _run(n, TimeControl(step=None, tolerance=1e-11, end=0.2, lam=1e-3))
    errors, steps = {}, {}
    for tol in (1e-4, 1e-6):
        result, _ = _run(n, TimeControl(step=None, tolerance=tol, end=0.2, lam=1e-3))
        errors[tol] = float(np.abs(result.final.x - reference.final.x).max())
        steps[tol] = result.steps
    assert errors[1e-6] < errors[1e-4] / 20
    assert steps[1e-6] < 12 * steps[1e-4]  # 1/sqrt: ~10x for 100x; first order would be 100x


def test_the_circle_radius_with_a_tolerance():
    n = 128
    result = evolve(exact.circle(n, 1.0), laws.curvature(), curvature_adjusted(epsilon=0.0),
                    TimeControl(step=None, tolerance=1e-8, end=0.3))
    radius = np.hypot(*result.final.x.T)
    assert np.abs(radius - math.sqrt(1 - 0.6)).max() < 5e-4  # the O(h^2) of N = 128


@pytest.mark.parametrize(("overrides", "message"), [
    ({"time.tolerance": 0}, r"time.tolerance = 0: must be >= 1e-12"),
    ({"time.tolerance": 1e-13}, r"time.tolerance = 1e-13: must be >= 1e-12"),
    ({"velocity.law": "area-preserving", "time.tolerance": 1e-6},
     r"time.tolerance = 1e-06: does not apply to the nonlocal law 'area-preserving'"),
])
def test_bad_tolerances_are_refused(tmp_path, overrides, message):
    (tmp_path / "case.yaml").write_text("curve: {type: circle, points: 32}\ntime: {end: 0.1}\n")
    with pytest.raises(CaseError, match=message):
        load_case(tmp_path, overrides)
