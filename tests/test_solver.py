"""Tests of flow.solver.evolve against exact solutions and properties of the flow (Section 6).

The EOC tables reproduce Tables 2 and 3 of Sevcovic & Yazaki (2011); see docs/method.md
("Sampling at t_j", "Reading Tables 2-5") for how the published numbers are sampled and
aggregated (the row label "p" of the tables is the time exponent q).
"""

from __future__ import annotations

import math

import numpy as np
import published
import pytest

from flow import exact
from flow.geometry import compute_area, compute_edge_lengths, compute_length
from flow.laws import affine, anisotropic, curvature
from flow.solver import TimeControl, evolve
from flow.tangential import Tangential, curvature_adjusted

NONE = Tangential("none")


def fig3_left(n: int) -> np.ndarray:
    """The left curve of Fig. 3 at the uniform N-division ``u_i = i / N``."""
    z = 2 * np.pi * np.arange(1, n + 1) / n
    x1 = np.cos(z)
    x3 = np.sin(3 * z) * np.sin(z)
    return np.stack([x1, 0.7 * np.sin(z) + np.sin(x1) + x3**2], axis=1)


def distance_to_polygon(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Distance of each point of ``p`` to the closed polygon ``q`` (its edges)."""
    a = np.roll(q, 1, axis=0)[None]
    d = (q - np.roll(q, 1, axis=0))[None]
    s = np.clip(np.sum((p[:, None] - a) * d, axis=2) / np.sum(d * d, axis=2), 0.0, 1.0)
    return np.min(np.hypot(*(p[:, None] - a - s[..., None] * d).transpose(2, 0, 1)), axis=1)


def hausdorff(p: np.ndarray, q: np.ndarray) -> float:
    return float(max(distance_to_polygon(p, q).max(), distance_to_polygon(q, p).max()))


def rotate(x: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return x @ np.array([[c, s], [-s, c]])


# --- the shrinking circle, beta = k -----------------------------------------------------------

CIRCLE_END = 0.25


@pytest.fixture(scope="module")
def circle_errors() -> dict:
    """Max vertex radius error at t = 0.25 for N = 32, 64 and two tangential velocities."""
    errors = {}
    for kind, tangential in (("none", NONE),
                             ("uniform", curvature_adjusted("uniform", 100.0, 100.0))):
        for n in (32, 64):
            res = evolve(exact.circle(n, 1.0), curvature(), tangential,
                         TimeControl(step=0.1 / n**2, end=CIRCLE_END))
            assert res.status == "finished", res.message
            assert res.final.t == CIRCLE_END
            radius = np.hypot(*res.final.x.T)
            errors[kind, n] = float(np.max(np.abs(radius - exact.circle_radius(CIRCLE_END))))
    return errors


@pytest.mark.parametrize("kind", ["none", "uniform"])
def test_circle_radius_second_order(circle_errors, kind):
    e32, e64 = circle_errors[kind, 32], circle_errors[kind, 64]
    ratio = e32 / e64
    assert 3.6 < ratio < 4.4, f"N=32: {e32:.3e}, N=64: {e64:.3e}, ratio {ratio:.3f}"
    assert e64 < 0.1 * 64**-2, f"N=64: error {e64:.3e} is not O(N^-2) with C = 0.1"


# --- dA/dt = -2 pi for beta = k on a non-convex curve ------------------------------------------

@pytest.fixture(scope="module")
def area_rates() -> dict:
    rates = {}
    for kind, tangential in (("none", NONE),
                             ("smoothed", curvature_adjusted("smoothed", 100.0, 100.0,
                                                             epsilon=0.1))):
        for n in (100, 200):
            times, areas = [], []

            def on_sample(j, s, times=times, areas=areas):
                times.append(s.t)
                areas.append(s.area)

            res = evolve(fig3_left(n), curvature(), tangential,
                         TimeControl(step=0.1 / n**2, end=0.05),
                         sample_times=0.01 * np.arange(6), on_sample=on_sample)
            assert res.status == "finished", res.message
            assert len(areas) == 6
            rates[kind, n] = np.diff(areas) / np.diff(times)
    return rates


@pytest.mark.parametrize("kind", ["none", "smoothed"])
def test_area_rate_is_minus_two_pi(area_rates, kind):
    d100 = np.max(np.abs(area_rates[kind, 100] / (-2 * np.pi) - 1.0))
    d200 = np.max(np.abs(area_rates[kind, 200] / (-2 * np.pi) - 1.0))
    msg = f"max |dA/dt / (-2 pi) - 1|: N=100 {d100:.3e}, N=200 {d200:.3e}"
    assert d100 < 0.05, msg
    assert d200 < 0.015, msg
    assert d100 / d200 > 3.0, msg


# --- tangential motion does not change the shape ------------------------------------------------

@pytest.fixture(scope="module")
def ellipse_runs() -> dict:
    """The 2:1 ellipse under beta = k to t = 0.05 with alpha = 0 and alpha != 0."""
    n = 128
    x0 = exact.ellipse(n, 2.0, 1.0)
    control = TimeControl(step=0.1 / n**2, end=0.05)
    runs = {}
    for kind, tangential in (("none", NONE),
                             ("smoothed", curvature_adjusted("smoothed", 100.0, 100.0,
                                                             epsilon=0.5))):
        res = evolve(x0, curvature(), tangential, control)
        assert res.status == "finished", res.message
        runs[kind] = res.final
    return runs


def test_tangential_velocity_keeps_the_shape(ellipse_runs):
    plain, moved = ellipse_runs["none"], ellipse_runs["smoothed"]
    distance = hausdorff(plain.x, moved.x)
    displacement = float(np.max(np.hypot(*(plain.x - moved.x).T)))
    msg = (f"Hausdorff {distance:.3e}, vertex displacement {displacement:.3e}, "
           f"L {plain.length:.10f} vs {moved.length:.10f}, "
           f"A {plain.area:.10f} vs {moved.area:.10f}")
    # The vertices did move along the curve, far more than the curves differ; the distance
    # of two inscribed polygons is bounded by the sagitta r^2 k / 8 ~ 1e-3 here.
    assert displacement > 0.1, msg
    assert distance < 1e-3, msg
    assert displacement > 200 * distance, msg
    assert abs(moved.length / plain.length - 1.0) < 5e-5, msg
    assert abs(moved.area / plain.area - 1.0) < 5e-5, msg


# --- uniform redistribution ---------------------------------------------------------------------

@pytest.mark.parametrize("kappa2", [0.0, 100.0])
def test_uniform_redistribution_equalizes_edges(kappa2):
    n = 64
    x0 = exact.ellipse(n, 3.0, 1.0)
    r0 = compute_edge_lengths(x0) * n / compute_length(x0)
    assert np.max(np.abs(r0 - 1.0)) > 0.3
    res = evolve(x0, curvature(), curvature_adjusted("uniform", 100.0, kappa2),
                 TimeControl(step=0.1 / n**2, end=0.1))
    assert res.status == "finished", res.message
    r = res.final.fields["edge_length"] * n / res.final.length
    assert np.max(np.abs(r - 1.0)) < 1e-3, f"max |r N / L - 1| = {np.max(np.abs(r - 1.0)):.3e}"
    r_phi = res.final.fields["relative_local_length"]
    assert np.max(np.abs(r_phi - 1.0)) < 1e-3


def test_without_tangential_velocity_edges_stay_unequal():
    n = 64
    res = evolve(exact.ellipse(n, 3.0, 1.0), curvature(), NONE,
                 TimeControl(step=0.1 / n**2, end=0.1))
    assert res.status == "finished", res.message
    r = res.final.fields["edge_length"] * n / res.final.length
    assert np.max(np.abs(r - 1.0)) > 0.1


# --- equivariance -------------------------------------------------------------------------------

@pytest.mark.parametrize("kind", ["none", "smoothed"])
@pytest.mark.parametrize("angle, shift", [(0.7, (2.0, -1.0)), (math.pi, (0.0, 0.0)),
                                          (-2.5, (-0.3, 5.0))])
def test_rotation_translation_equivariance(kind, angle, shift):
    n = 48
    tangential = NONE if kind == "none" else curvature_adjusted("smoothed", 100.0, 100.0,
                                                                 epsilon=0.5)
    control = TimeControl(step=0.1 / n**2, end=0.05)
    x0 = exact.ellipse(n, 3.0, 1.0)
    base = evolve(x0, curvature(), tangential, control)
    moved = evolve(rotate(x0, angle) + np.asarray(shift), curvature(), tangential, control)
    assert base.status == moved.status == "finished"
    back = rotate(moved.final.x - np.asarray(shift), -angle)
    # The solution moved a lot: the comparison is not trivial.
    assert np.max(np.abs(base.final.x - x0)) > 0.05
    assert np.max(np.abs(back - base.final.x)) < 1e-10


def test_clockwise_input_gives_the_same_curve():
    n = 48
    tangential = curvature_adjusted("smoothed", 100.0, 100.0, epsilon=0.5)
    control = TimeControl(step=0.1 / n**2, end=0.05)
    x0 = exact.ellipse(n, 3.0, 1.0)
    ccw = evolve(x0, curvature(), tangential, control)
    cw = evolve(x0[::-1], curvature(), tangential, control)
    assert ccw.oriented is True
    assert cw.oriented is False
    assert compute_area(cw.final.x) > 0.0
    p, q = ccw.final.x, cw.final.x
    nearest = np.min(np.hypot(*(p[:, None] - q[None]).transpose(2, 0, 1)), axis=1)
    assert np.max(nearest) < 1e-10
    assert np.max(np.abs(p - x0)) > 0.05


# --- affine flow: Tables 2 and 3 ----------------------------------------------------------------

# Published E_{p,q}(N): TABLES[eps][N][q][p], q and p in (1, 2, inf), from the study file.
TABLES = {eps: {n: published.errors(eps, n) for n in (16, 32, 64, 128, 256)} for eps in (0.0, 0.1)}
A_AXIS, B_AXIS = 3.0, 1.0
SAMPLES = [1.5 * j / 200 for j in range(200)]
_AFFINE_CACHE: dict = {}


def affine_errors(eps: float, n: int) -> np.ndarray:
    """``E[q][p]`` of the affine flow of the 3:1 ellipse (Section 6, Tables 2-5)."""
    if (eps, n) in _AFFINE_CACHE:
        return _AFFINE_CACHE[eps, n]
    errs = []

    def on_sample(j, s):
        eta = exact.affine_ellipse_scale(s.t, A_AXIS, B_AXIS)
        e = exact.ellipse_residual(s.x, A_AXIS * eta, B_AXIS * eta)
        errs.append([e.mean(), np.sqrt(np.mean(e**2)), e.max()])

    res = evolve(exact.ellipse(n, A_AXIS, B_AXIS), affine(),
                 curvature_adjusted("smoothed", 100.0, 100.0, epsilon=eps),
                 TimeControl(step=0.1 * n**-2.0, end=1.5), sample_times=SAMPLES,
                 on_sample=on_sample, check_intersections=False)
    assert res.status == "finished", res.message
    errs = np.array(errs)
    assert errs.shape == (200, 3)
    table = np.array([errs.mean(axis=0), np.sqrt(np.mean(errs**2, axis=0)), errs.max(axis=0)])
    _AFFINE_CACHE[eps, n] = table
    return table


def format_table(eps: float, sizes) -> str:
    lines = [f"eps = {eps}: N, q, computed E_(p=1,2,inf) | published"]
    for n in sizes:
        table = affine_errors(eps, n)
        for qi, q in enumerate(("1", "2", "inf")):
            lines.append(f"{n:4d} {q:>3} " + " ".join(f"{v:.7f}" for v in table[qi]) + " | "
                         + " ".join(f"{v:.7f}" for v in TABLES[eps][n][qi]))
    return "\n".join(lines)


def eoc(eps: float, n: int) -> np.ndarray:
    return np.log2(affine_errors(eps, n // 2) / affine_errors(eps, n))


def _sizes(*fast: int, slow=()) -> list:
    return [*fast, *(pytest.param(n, marks=pytest.mark.slow) for n in slow)]


@pytest.mark.parametrize("eps", [0.0, 0.1])
@pytest.mark.parametrize("n", _sizes(16, 32, 64, slow=(128, 256)))
def test_affine_errors_match_published_tables(eps, n):
    computed = affine_errors(eps, n)
    want = np.array(TABLES[eps][n])
    relative = np.abs(computed / want - 1.0)
    assert np.max(relative) < 1e-4, (f"max relative difference {np.max(relative):.2e}\n"
                                     + format_table(eps, [n]))


@pytest.mark.parametrize("eps", [0.0, 0.1])
@pytest.mark.parametrize("n", _sizes(64, slow=(128, 256)))
def test_affine_eoc_increases_towards_two(eps, n):
    now, before = eoc(eps, n), eoc(eps, n // 2)
    sizes = [m for m in (16, 32, 64, 128, 256) if m <= n]
    msg = (f"EOC(N={n // 2})\n{before}\nEOC(N={n})\n{now}\n" + format_table(eps, sizes))
    # From N = 32 to 64 the max-norm EOC with q = 2, inf still decreases (so in the paper too).
    rising = now > before if n > 64 else now[:, :2] > before[:, :2]
    assert np.all(rising), msg
    assert np.all(now < 2.05), msg
    assert np.all(now > {64: 1.6, 128: 1.75, 256: 1.9}[n]), msg


# --- Table 6: the weighted flow of the ellipse --------------------------------------------------

@pytest.fixture(scope="module")
def table6() -> dict:
    """``(Delta_L, Delta_A)`` aggregated with q = 1, 2, inf for two shape functions."""
    n = 100
    weight = exact.weighted_ellipse_weight(A_AXIS, B_AXIS, 1.0)
    length0 = exact.ellipse_length(A_AXIS, B_AXIS)
    area0 = exact.ellipse_area(A_AXIS, B_AXIS)
    out = {}
    for name, tangential in (("uniform", curvature_adjusted("smoothed", 100.0, 100.0,
                                                             epsilon=0.0)),
                             ("abs", curvature_adjusted("abs", 100.0, 100.0))):
        deltas = []

        def on_sample(j, s, deltas=deltas):
            eta = exact.weighted_ellipse_scale(s.t, 1.0)
            deltas.append([abs(1.0 - s.length / (eta * length0)),
                           abs(1.0 - s.area / (eta**2 * area0))])

        res = evolve(exact.ellipse(n, A_AXIS, B_AXIS), anisotropic(weight), tangential,
                     TimeControl(step=0.1 / n**2, end=199 / 200),
                     sample_times=[j / 200 for j in range(200)], on_sample=on_sample,
                     check_intersections=False)
        assert res.status == "finished", res.message
        d = np.array(deltas)
        assert d.shape == (200, 2)
        out[name] = np.array([d.mean(axis=0), np.sqrt(np.mean(d**2, axis=0)), d.max(axis=0)])
    return out


@pytest.mark.parametrize("q", [0, 1, 2], ids=["q=1", "q=2", "q=inf"])
@pytest.mark.parametrize("which", [0, 1], ids=["length", "area"])
def test_table6_abs_beats_uniform(table6, q, which):
    uniform, crystalline = table6["uniform"][q, which], table6["abs"][q, which]
    msg = f"Table 6 rows (q x (L, A)):\nuniform\n{table6['uniform']}\nabs\n{table6['abs']}"
    assert np.all(np.isfinite(table6["uniform"])), msg
    assert crystalline < uniform, msg


@pytest.mark.parametrize("step", [0.01, 0.001])
def test_a_step_longer_than_the_cadence_gives_one_snapshot(step):
    """Output times are the first steps reaching n * every; a long step passes several n."""
    from flow.solver import Cadence

    times = []
    evolve(exact.circle(32, 1.0), curvature(), Tangential("none"),
           TimeControl(step=step, end=0.05), cadence=Cadence(every=0.001),
           on_output=lambda s: times.append(s.t))
    assert np.all(np.diff(times) > 0)
    assert times[0] == 0.0 and times[-1] == pytest.approx(0.05)
    # Every discrete time (0, step, 2 step, ..) reaches a new multiple of 0.001: one each.
    assert len(times) == round(0.05 / step) + 1
