"""Open curves: the scheme with fixed, moving and sliding ends against exact solutions.

* the Grim Reaper ``y = t - log cos x`` under ``beta = k`` with moving ends (second order);
* a quarter circle between perpendicular walls with 90-degree slide ends, a quarter of the
  shrinking circle ``R(t) = sqrt(R0^2 - 2t)`` (second order);
* contact angles other than 90 degrees (a segment between parallel walls tilts to the
  angle), slide ends on circles (a curve across an annulus straightens to a radius);
* fixed ends: a curve between two fixed points tends to the segment, its length decreasing;
* the tangential velocity: the discrete (3.3) with the boundary term holds at every edge,
  the ends move as their conditions say, the uniform shape function evens out the edges;
* the case keys, and one-line errors for bad input.
"""

from __future__ import annotations

import math
import re
import textwrap

import numpy as np
import pytest

from flow import ends, laws
from flow.case import load_case
from flow.errors import CaseError
from flow.kernels import find_intersection_brute_of, find_intersection_of
from flow.solver import Cadence, TimeControl, evolve
from flow.state import State
from flow.stepper import Stepper
from flow.tangential import Tangential, curvature_adjusted

HALF = 1.2  # the Grim Reaper on |x| <= HALF
GRIM_ENDS = (ends.moving(f"-{HALF}", f"t - log(cos({HALF}))"),
             ends.moving(f"{HALF}", f"t - log(cos({HALF}))"))
UNIFORM = curvature_adjusted("uniform", 10.0, 0.0)


def eoc_table(ns, errors) -> tuple[list[float], str]:
    """EOCs ``log2(e_{N} / e_{2N})`` and a printable table."""
    eocs = [math.log(errors[i - 1] / errors[i]) / math.log(ns[i] / ns[i - 1])
            for i in range(1, len(ns))]
    rows = [f"{'N':>6} {'error':>12} {'EOC':>6}"]
    rows += [f"{n:6d} {e:12.4e} {'' if i == 0 else f'{eocs[i - 1]:6.3f}':>6}"
             for i, (n, e) in enumerate(zip(ns, errors, strict=True))]
    return eocs, "\n".join(rows)


def grim_reaper(n: int, tangential=UNIFORM, end: float = 1.0) -> Stepper:
    """The Grim Reaper on ``n`` edges, uniform in x, advanced to ``end``."""
    x = np.linspace(-HALF, HALF, n + 1)
    state = State.from_curves([np.c_[x, -np.log(np.cos(x))]], closed=[False])
    stepper = Stepper(state, laws.curvature(), tangential, TimeControl(step=0.1 / n**2),
                      ends=[GRIM_ENDS])
    if end > 0:
        stepper.advance(end, True, 10**9)
    return stepper


def grim_error(x: np.ndarray, t: float) -> float:
    """Largest distance of the points from ``y = t - log cos x`` (vertical gap times cos x)."""
    return float(np.max(np.abs(x[:, 1] - (t - np.log(np.cos(x[:, 0])))) * np.cos(x[:, 0])))


def edge_ratio(x: np.ndarray) -> float:
    r = np.hypot(*np.diff(x, axis=0).T)
    return float(r.max() / r.min())


def _grim_eoc(ns):
    errors = [grim_error(grim_reaper(n).x, 1.0) for n in ns]
    eocs, table = eoc_table(ns, errors)
    print(f"\nGrim Reaper, |x| <= {HALF}, t = 1, moving ends, tau = 0.1 N^-2\n{table}")
    return eocs, table


def test_grim_reaper_converges_at_second_order():
    eocs, table = _grim_eoc([16, 32, 64])
    assert min(eocs) >= 1.9, table


def test_grim_reaper_converges_at_second_order_to_n_256():
    # The table (N = 64 -> 128 -> 256), in the default run: about 15 s.
    eocs, table = _grim_eoc([64, 128, 256])
    assert min(eocs) >= 1.9, table


def test_the_ends_follow_the_exact_solution():
    stepper = grim_reaper(16, end=0.5)
    y = 0.5 - math.log(math.cos(HALF))
    # x1 exactly; x2 = X2(t) at the loop's clock, which sums the steps in floating point.
    assert stepper.x[0, 0] == -HALF and stepper.x[-1, 0] == HALF
    np.testing.assert_allclose(stepper.x[[0, -1], 1], y, rtol=0, atol=1e-13)


def test_uniform_redistribution_evens_out_the_edges_up_to_the_ends():
    start = grim_reaper(32, end=0.0)
    assert edge_ratio(start.x) > 2.5  # uniform in x
    stepper = grim_reaper(32)
    assert edge_ratio(stepper.x) < 1.01
    fields = stepper.fields()
    np.testing.assert_allclose(fields["relative_local_length"], 1.0, atol=0.01)
    # Without redistribution the points crowd: the test can fail.
    assert edge_ratio(grim_reaper(32, Tangential("none")).x) > 10


def test_tangential_velocity_solves_the_discrete_equation_with_the_boundary_term():
    """phi alpha_i - phi alpha_{i-1} = psi_i on every edge, the last included (phi = 1)."""
    stepper = grim_reaper(24, end=0.2)
    f = stepper.fields()
    r, k, beta = f["edge_length"][1:], f["edge_curvature"][1:], f["edge_normal_velocity"][1:]
    alpha = f["tangential_velocity"]
    n, length = r.size, r.sum()
    f_term = -k * beta  # phi' = 0
    omega = 10.0
    jump = alpha[-1] - alpha[0]
    psi = (f_term @ r / length + jump / length) * r - f_term * r + (length / n - r) * omega
    np.testing.assert_allclose(np.diff(alpha), psi, rtol=0, atol=1e-11)
    # The moving ends' tangential velocity is V . t with V = (0, 1).
    nu = f["tangent_angle"]
    np.testing.assert_allclose(alpha[[0, -1]], np.sin(nu[[0, -1]]), rtol=0, atol=1e-15)
    np.testing.assert_allclose(f["normal_velocity"][[0, -1]], np.cos(nu[[0, -1]]), atol=1e-15)
    assert np.isnan(f["edge_length"][0]) and np.all(np.isfinite(f["edge_length"][1:]))


def quarter_circle(n: int, end: float, r0: float = 1.0) -> Stepper:
    angle = np.linspace(0.0, np.pi / 2, n + 1)
    state = State.from_curves([r0 * np.c_[np.cos(angle), np.sin(angle)]], closed=[False])
    walls = (ends.slide_line([0, 0], [1, 0]), ends.slide_line([0, 0], [0, 1]))
    stepper = Stepper(state, laws.curvature(), UNIFORM, TimeControl(step=0.1 / n**2),
                      ends=[walls])
    stepper.advance(end, True, 10**9)
    return stepper


def test_quarter_circle_between_walls_is_a_shrinking_circle():
    ns, end = [16, 32, 64], 0.3
    radius = math.sqrt(1.0 - 2.0 * end)
    steppers = [quarter_circle(n, end) for n in ns]
    errors = [float(np.abs(np.hypot(*s.x.T) - radius).max()) for s in steppers]
    eocs, table = eoc_table(ns, errors)
    print(f"\nquarter circle, slide ends at 90 degrees, t = {end}, R = {radius:.6f}\n{table}")
    assert min(eocs) >= 1.9, table
    for s in steppers:
        assert s.x[0, 1] == 0.0 and s.x[-1, 0] == 0.0  # on the walls exactly
        fields = s.fields()
        # 90 degrees: no slip along the wall (to the rounding of cos nu*).
        np.testing.assert_allclose(fields["tangential_velocity"][[0, -1]], 0.0, atol=1e-14)
        # The end tangent is normal to the wall: nu* = pi/2 at the start, pi at the end.
        np.testing.assert_allclose(fields["tangent_angle"][[0, -1]], [np.pi / 2, np.pi],
                                   atol=1e-12)


def test_a_contact_angle_tilts_a_segment_between_parallel_walls():
    """60 degrees at x1 = 0 and 120 at x1 = 1 (on the normal's side): the line of slope tan 30."""
    n = 24
    x = np.linspace(0.0, 1.0, n + 1)
    state = State.from_curves([np.c_[x, 0 * x]], closed=[False])
    walls = (ends.slide_line([0, 0], [0, 1], 60.0), ends.slide_line([1, 0], [0, 1], 120.0))
    result = evolve(state, laws.curvature(), UNIFORM,
                    TimeControl(step=0.1 / n**2, stop_stationary=1e-10, end=20.0), ends=[walls])
    assert result.reason == "stationary", result.message
    final = result.final.x
    assert np.all(final[0] == [0.0, final[0, 1]]) and final[-1, 0] == 1.0
    np.testing.assert_allclose(np.diff(final[:, 1]) / np.diff(final[:, 0]), 1 / math.sqrt(3),
                               atol=1e-5)
    # The area under the curve is kept (the total turning is 0 throughout): symmetric tilt.
    assert abs(final[0, 1] + final[-1, 1]) < 1e-9


def test_slide_ends_on_circles_straighten_a_curve_across_an_annulus_to_a_radius():
    n = 24
    r = np.linspace(1.0, 2.0, n + 1)
    phi = 0.4 * (r - 1) * (2 - r)
    state = State.from_curves([np.c_[r * np.cos(phi), r * np.sin(phi)]], closed=[False])
    walls = (ends.slide_circle([0, 0], 1.0), ends.slide_circle([0, 0], 2.0))
    result = evolve(state, laws.curvature(), UNIFORM,
                    TimeControl(step=0.1 / n**2, stop_stationary=1e-10, end=20.0), ends=[walls])
    assert result.reason == "stationary", result.message
    x = result.final.x
    np.testing.assert_allclose(np.hypot(*x[[0, -1]].T), [1.0, 2.0], rtol=0, atol=1e-14)
    angle = np.arctan2(x[:, 1], x[:, 0])
    assert np.ptp(angle) < 1e-6  # a radius
    assert result.final.length == pytest.approx(1.0, abs=1e-8)


def test_fixed_ends_tend_to_the_segment_with_decreasing_length():
    n = 32
    x = np.linspace(0.0, 1.0, n + 1)
    state = State.from_curves([np.c_[x, 0.2 * np.sin(np.pi * x)]], closed=[False])
    lengths = []
    result = evolve(state, laws.curvature(), UNIFORM,
                    TimeControl(step=0.1 / n**2, stop_stationary=1e-9, end=50.0),
                    cadence=Cadence(every_steps=50), on_output=lambda s: lengths.append(s.length))
    assert result.reason == "stationary", result.message
    assert len(lengths) > 20 and np.all(np.diff(lengths) < 0)
    final = result.final.x
    assert np.array_equal(final[[0, -1]], state.x[[0, -1]])  # exactly where they were
    assert np.abs(final[:, 1]).max() < 1e-5
    assert lengths[-1] == pytest.approx(1.0, abs=1e-9)
    fields = result.final.fields
    assert fields["tangential_velocity"][[0, -1]].tolist() == [0.0, 0.0]
    assert fields["normal_velocity"][[0, -1]].tolist() == [0.0, 0.0]


def test_a_closed_curve_moves_the_same_next_to_an_open_one():
    """Per-curve dispatch: with a fixed step a circle's points do not see the open curve."""
    angle = 2 * np.pi * np.arange(1, 33) / 32
    circle = np.c_[np.cos(angle), np.sin(angle)]
    x = np.linspace(3.0, 4.0, 17)
    segment = np.c_[x, 0.1 * np.sin(np.pi * (x - 3))]
    control = TimeControl(step=1e-4, end=0.02)
    alone = evolve(State.from_curves([circle]), laws.curvature(), UNIFORM, control)
    both = evolve(State.from_curves([circle, segment], closed=[True, False]), laws.curvature(),
                  UNIFORM, control)
    assert np.array_equal(both.final.x[:32], alone.final.x)
    assert both.final.closed.tolist() == [True, False]


def test_the_chord_of_an_open_curve_is_no_edge():
    """An S whose chord crosses it is simple; the crossing test agrees with the brute force."""
    s = np.linspace(0, 1, 41)
    curve = np.c_[s, np.sin(2 * np.pi * s) * 0.3]
    offsets = np.array([0, s.size], dtype=np.int64)
    assert find_intersection_of(curve, offsets, np.array([False])) == (-1, -1)
    assert find_intersection_of(curve, offsets, np.array([True])) != (-1, -1)
    rng = np.random.default_rng(3)
    for _ in range(20):
        pts = rng.random((80, 2))
        offsets = np.array([0, 30, 80], dtype=np.int64)
        closed = rng.random(2) < 0.5
        assert find_intersection_of(pts, offsets, closed) == find_intersection_brute_of(
            pts, offsets, closed)
    result = evolve(State.from_curves([curve], closed=[False]), laws.curvature(), UNIFORM,
                    TimeControl(step=1e-4, end=0.005), cadence=Cadence(every=0.001))
    assert result.status == "finished", result.message


# ------------------------------------------------------------------------------ cases


def write_case(tmp_path, text: str):
    (tmp_path / "case.yaml").write_text(text)
    return tmp_path


BASE = """\
velocity: {law: curvature}
tangential: {kind: curvature-adjusted, shape: uniform, kappa1: 10, kappa2: 0}
time: {step: 1.0e-4, end: 0.01}
"""


def test_the_open_cases_load_and_run_reduced():
    case = load_case("cases/quarter-circle-walls", ["curve.points=17", "time.end=0.1"])
    assert case.state.closed.tolist() == [False] and case.state.sizes.tolist() == [17]
    result = evolve(case.state, case.law, case.tangential, case.time, ends=case.ends)
    radius = math.sqrt(1 - 2 * 0.1)
    assert np.abs(np.hypot(*result.final.x.T) - radius).max() < 2e-3
    grim = load_case("cases/grim-reaper", ["curve.points=17", "time.end=0.1"])
    result = evolve(grim.state, grim.law, grim.tangential, grim.time, ends=grim.ends)
    assert grim_error(result.final.x, 0.1) < 2e-3
    image = load_case("cases/open-contour-image")
    np.testing.assert_allclose(image.state.curve(0)[[0, -1]], [[0, -0.7], [0, 0.7]], atol=1e-15)
    assert [e.condition for e in image.ends[0]] == ["fixed", "fixed"]


def test_segment_and_arc_types(tmp_path):
    case = load_case(write_case(tmp_path, textwrap.dedent("""\
        curve:
          type: segment
          closed: false
          from: [0, 1]
          to: [2, 1]
          points: 5
        """) + BASE))
    assert case.state.x.tolist() == [[0, 1], [0.5, 1], [1, 1], [1.5, 1], [2, 1]]
    assert [e.condition for e in case.ends[0]] == ["fixed", "fixed"]
    case = load_case(write_case(tmp_path, textwrap.dedent("""\
        curve:
          type: arc
          closed: false
          center: [1, 0]
          radius: 2
          angles: [180, 90]
          points: 3
        """) + BASE))
    np.testing.assert_allclose(case.state.x, [[-1, 0], [1 - math.sqrt(2), math.sqrt(2)],
                                              [1, 2]], atol=1e-15)


def test_an_open_curve_from_a_file_is_resampled_from_end_to_end(tmp_path):
    (tmp_path / "line.csv").write_text("0,0\n1,0\n1,1\n")
    case = load_case(write_case(tmp_path, "curve: {type: file, file: line.csv, closed: false, "
                                "points: 5}\n" + BASE))
    assert case.state.x.tolist() == [[0, 0], [0.5, 0], [1, 0], [1, 0.5], [1, 1]]


OPEN = """\
curve:
  type: parametric
  closed: false
  x1: u
  x2: 0.1*sin(pi*u)
  points: 9
"""


@pytest.mark.parametrize(("name", "text", "message"), [
    ("two-points", "curve: {type: file, file: two.csv, closed: false}\n",
     r"curve.file = 'two.csv': holds 2 point\(s\): an open curve needs at least 3 \(2 edges\)"),
    ("off-the-line", OPEN + "  ends:\n    start: {condition: slide, point: [0, 1], "
     "direction: [1, 0]}\n",
     r"curve.ends.start: violates its slide condition at t = 0: the end point \(0, 0\) is not "
     r"on its line \(distance 1\)"),
    ("angle-180", OPEN + "  ends:\n    end: {condition: slide, point: [1, 0], direction: [0, 1],"
     " angle: 180}\n", r"curve.ends.end.angle = 180: must be < 180"),
    ("angle-0", OPEN + "  ends:\n    end: {condition: slide, point: [1, 0], direction: [0, 1],"
     " angle: 0}\n", r"curve.ends.end.angle = 0: must be > 0"),
    ("not-at-x-of-0", OPEN + "  ends:\n    start: {condition: moving, x1: '0.5', x2: t}\n",
     r"curve.ends.start: violates its moving condition at t = 0: the end point \(0, 0\) is not "
     r"at \(x1, x2\)\(t = 0\) = \(0.5, 0\)"),
    ("moving-without-x2", OPEN + "  ends:\n    end: {condition: moving, x1: '1'}\n",
     r"curve.ends.end.x2: is required for a moving end"),
    ("fixed-with-point", OPEN + "  ends:\n    start: {point: [0, 0]}\n",
     r"curve.ends.start.point = \[0, 0\]: does not apply to curve.ends.start.condition = "
     r"'fixed' \(applies to: slide\)"),
    ("misspelt", OPEN + "  ends:\n    start: {condition: slide, wal: line}\n",
     r"unknown key 'curve.ends.start.wal' \(did you mean 'wall'\?\)"),
    ("third-end", OPEN + "  ends:\n    middle: {}\n", r"unknown key 'curve.ends.middle'"),
    ("zero-direction", OPEN + "  ends:\n    start: {condition: slide, point: [0, 0], "
     "direction: [0, 0]}\n", r"curve.ends.start.direction = \[0.0, 0.0\]: must not be zero"),
    ("closed-circle", "curve: {type: circle, closed: false}\n",
     r"curve.closed = False: curve.type circle is a closed curve; an open curve is of type "
     r"parametric, file, segment, arc"),
    ("closed-segment", "curve: {type: segment, from: [0, 0], to: [1, 0]}\n",
     r"curve.closed = True: must be false for curve.type: segment \(an open curve\)"),
    ("ends-of-a-closed-curve", "curve: {type: circle, ends: {start: {}}}\n",
     r"curve.ends = .*: does not apply to curve.closed = true \(applies to: false\)"),
    ("crossing", "curve: {type: parametric, closed: false, x1: 'sin(pi*(1.6*u - 0.3))', "
     "x2: 'sin(2*pi*(1.6*u - 0.3))', points: 41}\n",
     r"curve: the initial curve is not usable: it self-intersects"),
])
def test_bad_open_curves_are_one_line_errors(tmp_path, name, text, message):
    (tmp_path / "two.csv").write_text("0,0\n1,0\n")
    with pytest.raises(CaseError, match=message) as info:
        load_case(write_case(tmp_path, text + BASE))
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(("section", "message"), [
    ("velocity: {law: area-preserving}", r"velocity.law = 'area-preserving': applies to closed "
     r"curves only"),
    ("tangential: {kind: crystalline}", r"tangential.kind = 'crystalline': applies to closed "
     r"curves only"),
])
def test_laws_of_closed_curves_refuse_open_ones(tmp_path, section, message):
    text = OPEN + section + "\ntime: {step: 1.0e-4, end: 0.01}\n"
    with pytest.raises(CaseError, match=message):
        load_case(write_case(tmp_path, text))


def test_the_stepper_refuses_what_open_curves_cannot_do():
    two = State.from_curves([[[0, 0], [1, 0]]], closed=[False])
    with pytest.raises(ValueError, match=r"open curve 0 has 1 edge\(s\): it needs at least 2"):
        Stepper(two, laws.curvature(), UNIFORM, TimeControl(step=1e-3))
    three = State.from_curves([[[0, 0], [1, 0.1], [2, 0]]], closed=[False])
    off = (ends.slide_line([0, 1], [1, 0]), ends.fixed())
    with pytest.raises(ValueError, match=r"open curve 0, start: the end point \(0, 0\) is not "
                       r"on its line"):
        Stepper(three, laws.curvature(), UNIFORM, TimeControl(step=1e-3), ends=[off])
    with pytest.raises(ValueError, match=r"crystalline tangential velocity applies to closed"):
        Stepper(three, laws.curvature(), Tangential("crystalline"), TimeControl(step=1e-3))
    with pytest.raises(Exception, match=r"contact angle 180.0: must be in \(0, 180\) degrees"):
        ends.slide_line([0, 0], [1, 0], 180.0)


def test_closed_states_get_a_loop_without_open_curves_until_one_appears():
    angle = 2 * np.pi * np.arange(1, 17) / 16
    circle = State.from_curves([np.c_[np.cos(angle), np.sin(angle)]])
    stepper = Stepper(circle, laws.curvature(), UNIFORM, TimeControl(step=1e-4))
    assert not stepper.open_curves and not stepper.kernel.module.OPEN_CURVES
    x = np.linspace(3.0, 4.0, 9)
    both = State.from_curves([circle.x, np.c_[x, 0.1 * np.sin(np.pi * (x - 3))]],
                             closed=[True, False])
    stepper.set_state(both)
    assert stepper.open_curves and stepper.kernel.module.OPEN_CURVES
    stepper.advance(0.01, True, 10**6)
    assert np.array_equal(stepper.x[[16, -1]], both.x[[16, -1]])  # two fixed ends by default


def test_the_law_module_compiles_the_moving_ends():
    from flow import codegen
    from flow.tangential import shape_function

    law, shape = laws.curvature(), shape_function("uniform")
    text, _ = codegen.law_source(law.w, law.F, shape.phi, shape.dphi,
                                 ends=[(GRIM_ENDS[1].x1, GRIM_ENDS[1].x2)], open_curves=False)
    assert "OPEN_CURVES = False" in text
    namespace: dict = {}
    exec(compile(text.replace("@njit(cache=True, error_model=\"numpy\")", ""), "law", "exec"),
         namespace)
    t = 0.3
    exact = (HALF, t - math.log(math.cos(HALF)))
    assert namespace["end_position"](0, t, None) == pytest.approx(exact)
    assert namespace["end_velocity"](0, t, None) == (0.0, 1.0)
    assert all(math.isnan(v) for v in namespace["end_position"](1, t, None))
    # The pointer module of the generic loop: component by component, the same numbers.
    source = codegen.pointer_source(law.w, law.F, shape.phi, shape.dphi,
                                    ends=[(GRIM_ENDS[1].x1, GRIM_ENDS[1].x2)])
    pointers: dict = {}
    exec(compile(re.sub(r"@cfunc\(.*\)\n", "", source), "pointers", "exec"), pointers)
    parts = [pointers["end_part"](0, part, t, None) for part in range(4)]
    own = [*namespace["end_position"](0, t, None), *namespace["end_velocity"](0, t, None)]
    assert parts == own
    assert math.isnan(pointers["end_part"](1, 0, t, None))
    assert math.isnan(pointers["end_part"](0, 4, t, None))


def test_the_open_contour_finds_the_blob_outline_between_its_fixed_ends():
    # cases/open-contour-image: the geodesic flow of Fig. 10 on an open curve with fixed ends
    # pulls a half ellipse onto the outline r = 0.7 (1 + 0.12 cos 3 phi) of a blurred blob.
    case = load_case("cases/open-contour-image")
    result = evolve(case.state, case.law, case.tangential, case.time, ends=case.ends)
    assert (result.status, result.reason) == ("finished", "stationary"), result.message
    assert 0.3 < result.final.t < 2.0  # stationary at about t = 0.66, long before time.end
    x, initial = result.final.x, case.state.curve(0)
    np.testing.assert_array_equal(x[[0, -1]], initial[[0, -1]])  # the ends never move
    phi = np.arctan2(x[:, 1], x[:, 0])
    outline = 0.7 * (1 + 0.12 * np.cos(3 * phi))
    pixel = 3.0 / 400
    assert np.abs(np.hypot(*x.T) - outline).max() < 0.5 * pixel
    assert np.all(x[1:-1, 0] > 0)  # the right side of the blob, where it started
    assert np.abs(np.hypot(*initial.T) - 0.7 * (1 + 0.12 * np.cos(
        3 * np.arctan2(initial[:, 1], initial[:, 0])))).max() > 50 * pixel
