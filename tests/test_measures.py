"""The measures of Sections 4 and 6 against hand computations."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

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
    # Table 2, N = 32, p = 1, q = 1: log2(0.5380220 / 0.1792467) = 1.586 as printed.
    assert measures.eoc(0.5380220, 0.1792467) == pytest.approx(1.586, abs=5e-4)


def test_exact_scales():
    affine = measures.exact_scale("affine-ellipse", 3.0, 1.0)
    assert affine(0.0) == 1.0
    assert affine(exact.affine_ellipse_extinction_time(3.0, 1.0)) == pytest.approx(0.0, abs=1e-12)
    assert measures.exact_scale("weighted-ellipse", 3.0, 1.0, T=2.0)(1.5) == pytest.approx(0.5)
    with pytest.raises(ValueError, match="unknown exact solution 'circle'"):
        measures.exact_scale("circle", 1.0, 1.0)
