"""Tests of flow.topology: contact search, reconnection, swallowtail cuts, resampling."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from flow import topology as T
from flow.kernels import find_self_intersection

DIST = T.DEFAULT_DISTANCE
ARC = T.DEFAULT_ARC_FACTOR


# ---------------------------------------------------------------------------------------
# Shapes
# ---------------------------------------------------------------------------------------


def uniform(path, h):
    """The closed dense path resampled at spacing about h (linear interpolation)."""
    p = np.asarray(path, float)
    q = np.vstack((p, p[:1]))
    s = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(q, axis=0).T))))
    n = max(round(s[-1] / h), 3)
    t = np.arange(n) * s[-1] / n
    return np.column_stack((np.interp(t, s, q[:, 0]), np.interp(t, s, q[:, 1])))


def arc(cx, cy, r, a0, a1, k=4000):
    t = np.linspace(a0, a1, k, endpoint=False)
    return np.column_stack((cx + r * np.cos(t), cy + r * np.sin(t)))


def circle(cx, cy, r, n, phase=0.0, ccw=True):
    t = phase + 2 * np.pi * np.arange(n) / n
    if not ccw:
        t = -t
    return np.column_stack((cx + r * np.cos(t), cy + r * np.sin(t)))


def polyline(points, k=400):
    """Dense closed path through the corner points (straight sides)."""
    pts = np.asarray(points, float)
    return np.vstack([np.linspace(p, q, k, endpoint=False)
                      for p, q in zip(pts, np.roll(pts, -1, axis=0))])


def polygon(corners, h):
    """Closed polygon through the corners (kept exactly), each side cut into pieces of about h."""
    pts = np.asarray(corners, float)
    sides = []
    for p, q in zip(pts, np.roll(pts, -1, axis=0)):
        k = max(round(np.hypot(*(q - p)) / h), 1)
        sides.append(p + (q - p) * (np.arange(k) / k)[:, None])
    return np.vstack(sides)


def dumbbell(w, h, radius=1.0, d=2.0):
    """Disks of radius ``radius`` at (+-d, 0) joined by a neck of half-width w; ccw, spacing h."""
    a = np.arcsin(w / radius)
    xr = d - radius * np.cos(a)
    bottom = np.column_stack((np.linspace(-xr, xr, 800, endpoint=False), np.full(800, -w)))
    right = arc(d, 0, radius, -np.pi + a, np.pi - a)
    top = np.column_stack((np.linspace(xr, -xr, 800, endpoint=False), np.full(800, w)))
    left = arc(-d, 0, radius, a, 2 * np.pi - a)
    return uniform(np.vstack((bottom, right, top, left)), h)


def c_shape(gap, h, r0=0.6, r1=1.0):
    """Annulus sector with an opening of angle ``gap`` around the +x axis (a C), ccw."""
    g = gap / 2
    radii = np.linspace(r1, r0, 400, endpoint=False)
    return uniform(np.vstack((
        arc(0, 0, r1, g, 2 * np.pi - g),
        np.column_stack((radii * np.cos(-g), radii * np.sin(-g))),
        arc(0, 0, r0, 2 * np.pi - g, g),
        np.column_stack((radii[::-1] * np.cos(g), radii[::-1] * np.sin(g))),
    )), h)


def state(*curves, closed=None):
    x = np.ascontiguousarray(np.vstack(curves), dtype=np.float64)
    offsets = np.concatenate(([0], np.cumsum([len(c) for c in curves]))).astype(np.int64)
    cl = np.ones(len(curves), dtype=bool) if closed is None else np.asarray(closed, dtype=bool)
    return x, offsets, cl


def signed_area(p):
    return 0.5 * float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))


def curves_of(x, offsets):
    return [x[offsets[c]:offsets[c + 1]] for c in range(offsets.shape[0] - 1)]


def winding(poly, q):
    """Winding number of the closed polygon around the point q (independent of the module)."""
    d = poly - q
    ang = np.arctan2(d[:, 1], d[:, 0])
    turn = np.diff(np.concatenate((ang, ang[:1])))
    turn = (turn + np.pi) % (2 * np.pi) - np.pi
    return round(turn.sum() / (2 * np.pi))


def contacts(x, offsets, closed, *, distance=DIST, arc_factor=ARC, split=True, merge=True):
    work = T.make_contact_work(x.shape[0], offsets.shape[0] - 1, max_pairs=200_000)
    n = T.find_contacts(x, offsets, closed, distance, arc_factor, split, merge, work)
    assert 0 <= n <= work.pairs.shape[0]
    return {tuple(p): g for p, g in zip(work.pairs[:n].tolist(), work.gaps[:n])}


def contacts_brute(x, offsets, closed, *, distance=DIST, arc_factor=ARC, split=True,
                   merge=True):
    pairs = np.zeros((200_000, 2), dtype=np.int64)
    gaps = np.zeros(200_000)
    n = T.find_contacts_brute(x, offsets, closed, distance, arc_factor, split, merge, pairs, gaps)
    return {tuple(p): g for p, g in zip(pairs[:n].tolist(), gaps[:n])}


def resolve(x, offsets, closed, ids=None, next_id=100, **options):
    ids = np.arange(offsets.shape[0] - 1, dtype=np.int64) if ids is None else ids
    work = T.make_contact_work(x.shape[0], offsets.shape[0] - 1)
    return T.resolve_topology(x, offsets, closed, ids, next_id, work, **options)


def assert_clean(x, offsets, closed):
    """No contact, no crossing (the search) and no self-intersection (kernels' search)."""
    assert contacts(x, offsets, closed) == {}
    for c, p in enumerate(curves_of(x, offsets)):
        if closed[c]:
            assert find_self_intersection(p) == (-1, -1)


# ---------------------------------------------------------------------------------------
# Detection
# ---------------------------------------------------------------------------------------


def random_state(rng, curves, wiggle):
    """Star-shaped random polygons, overlapping and touching each other and themselves."""
    parts = []
    for _ in range(curves):
        n = int(rng.integers(3, 60))
        th = np.sort(rng.random(n)) * 2 * np.pi
        rad = 1.0 + wiggle * rng.random(n)
        cx, cy = rng.random(2) * 2.5
        parts.append(np.column_stack((cx + rad * np.cos(th), cy + rad * np.sin(th))))
    return state(*parts)


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("distance", [0.5, 1.5])
def test_detection_equals_brute_force_on_random_polygons(seed, distance):
    rng = np.random.default_rng(seed)
    x, offsets, closed = random_state(rng, 1 + seed % 4, 0.2 + 0.3 * (seed % 3))
    found = contacts(x, offsets, closed, distance=distance)
    reference = contacts_brute(x, offsets, closed, distance=distance)
    assert found.keys() == reference.keys()
    for k, g in found.items():
        assert g == pytest.approx(reference[k], abs=1e-15)
    assert any(g == 0.0 for g in reference.values()) or seed % 4 == 0


@pytest.mark.parametrize("split,merge", [(True, True), (False, True), (True, False),
                                         (False, False)])
def test_detection_flags_equal_brute_force(split, merge):
    rng = np.random.default_rng(7)
    x, offsets, _closed = random_state(rng, 3, 0.6)
    # A near contact of two curves and a near self-contact (dumbbell) besides the crossings.
    h = 0.05
    d = dumbbell(0.2 * h, h)
    x2, off2, cl2 = state(*curves_of(x, offsets), d + [10.0, 0.0],
                          circle(13.0 + 0.3 * h, 0.0, 1.0, 126, np.pi))
    found = contacts(x2, off2, cl2, split=split, merge=merge)
    assert found.keys() == contacts_brute(x2, off2, cl2, split=split, merge=merge).keys()
    dumbbell_pairs = [k for k in found if off2[3] <= k[0] < off2[4] and off2[3] <= k[1] < off2[4]]
    assert (len(dumbbell_pairs) > 0) == split
    two_curve_pairs = [k for k in found if k[0] < off2[4] <= k[1]]
    assert (len(two_curve_pairs) > 0) == merge


def test_near_contact_of_two_circles_and_its_gap():
    h = 2 * np.pi / 120
    gap = 0.3 * h
    x, offsets, closed = state(circle(0, 0, 1, 120), circle(2 + gap, 0, 1, 120, np.pi))
    found = contacts(x, offsets, closed)
    assert found.keys() == contacts_brute(x, offsets, closed).keys()
    assert found and all(e < 120 <= f for e, f in found)
    assert min(found.values()) == pytest.approx(gap, rel=1e-9)
    assert max(found.values()) < DIST * h
    # Farther apart than the contact distance: nothing.
    x[120:, 0] += DIST * h
    assert contacts(x, offsets, closed) == {}


def test_crossing_edges_have_gap_zero():
    x, offsets, closed = state(circle(0, 0, 1, 100), circle(1.5, 0, 1, 100))
    found = contacts(x, offsets, closed)
    crossing = [k for k, g in found.items() if g == 0.0]
    # The circles cross twice; each crossing shows as at least one crossing edge pair.
    assert len(crossing) >= 2
    ys = [x[k[0], 1] for k in crossing]
    assert min(ys) < 0 < max(ys)


def test_facing_edges_only():
    # Two parallel segments running the same way are no contact, opposite ways are.
    h = 0.1
    top = np.column_stack((np.arange(0, 2, h), np.full(20, 0.02)))
    bottom = np.column_stack((np.arange(0, 2, h), np.zeros(20)))
    closing = np.column_stack((np.full(5, 2.5), np.linspace(0.02, -1.0, 5)))
    # A long thin loop: bottom runs right, top runs left -> facing.
    loop = np.vstack((bottom, uniform(np.vstack((closing, [[2.5, 1.0]])), h), top[::-1],
                      [[-0.5, 0.01]]))
    x, offsets, closed = state(loop)
    assert any(g > 0 for g in contacts(x, offsets, closed).values())
    # Two separate curves whose nearby sides run the same way: no near contact.
    a = circle(0, 0, 1, 63)
    b = circle(2.0 + 0.02, 0, 1, 63, ccw=False)  # cw: at the contact it runs like a
    x, offsets, closed = state(a, b)
    assert contacts(x, offsets, closed) == contacts_brute(x, offsets, closed) == {}


def test_short_edge_does_not_put_its_neighbours_in_contact():
    # A bridge much shorter than the edges (as made by a reconnection): its two neighbours are
    # within the contact distance but close along the curve.
    h = 0.1
    p = np.array([[0, 0], [1, 0], [1, 1], [0.0 + h, 1], [0.0 + h, 0.0 + h], [0.0, 0.0 + h]])
    q = uniform(polyline(p), h)
    x, offsets, closed = state(q)
    assert contacts(x, offsets, closed) == contacts_brute(x, offsets, closed)


def test_open_curves_are_not_searched():
    a = circle(0, 0, 1, 100)
    line = np.column_stack((np.linspace(-2, 2, 50), np.zeros(50)))  # crosses the circle
    x, offsets, closed = state(a, line, closed=[True, False])
    assert contacts(x, offsets, closed) == {}
    x, offsets, closed = state(a, line, closed=[True, True])
    assert contacts(x, offsets, closed) != {}


def test_work_too_small_and_pair_overflow():
    x, offsets, closed = state(circle(0, 0, 1, 100), circle(1.5, 0, 1, 100))
    small = T.make_contact_work(50, 2)
    assert T.find_contacts(x, offsets, closed, DIST, ARC, True, True, small) == -1
    assert not T.contact_work_fits(small, 200, 2)
    few = T.make_contact_work(200, 2, max_pairs=1)
    total = T.find_contacts(x, offsets, closed, DIST, ARC, True, True, few)
    assert total == len(contacts_brute(x, offsets, closed)) > 1
    assert tuple(few.pairs[0]) in contacts_brute(x, offsets, closed)


def bench_like(points, curves):
    return T._bench_state(points, curves, np.random.default_rng(3))


@pytest.mark.parametrize("curves", [1, 7])
def test_detection_work_is_linear(curves):
    per_point = []
    for points in (1400, 14_000, 140_000):
        x, offsets, closed = bench_like(points, curves)
        work = T.make_contact_work(x.shape[0], curves)
        per_point.append(T.count_candidates(x, offsets, closed, DIST, work) / x.shape[0])
    # Near-uniform curves: the candidate pairs per point do not grow with M.
    assert max(per_point) < 1.15 * min(per_point), per_point
    assert max(per_point) < 4.0, per_point


def test_detection_on_a_large_state_equals_brute_force_near_the_contacts():
    # Many curves, a few of them touching: the grid finds exactly the brute-force pairs.
    x, offsets, closed = bench_like(3000, 12)
    x[offsets[1]:offsets[2], 0] -= 0.105  # circle 1 pushed into circle 0
    x[offsets[5]:offsets[6], 1] -= 0.094  # circle 5 almost onto circle 1
    found = contacts(x, offsets, closed)
    assert found and found.keys() == contacts_brute(x, offsets, closed).keys()


def tracked(x, offsets, closed, work, *, distance=DIST, split=True, merge=True, skin=0.25):
    n = T.track_contacts(x, offsets, closed, distance, ARC, split, merge, skin, work)
    assert 0 <= n <= work.pairs.shape[0]
    return {tuple(p): g for p, g in zip(work.pairs[:n].tolist(), work.gaps[:n])}


@pytest.mark.parametrize("speed", [0.005, 0.03, 0.3])
@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("skin", [0.25, T.DEFAULT_SKIN])
def test_tracked_contacts_equal_brute_force_while_the_curves_move(seed, speed, skin):
    # Slow motion (the list lives long), medium, and fast (a full search most calls).
    rng = np.random.default_rng(seed)
    x, offsets, closed = wavy_curves(4 * seed + 1, points=(60, 200), amplitude=0.2)  # 2 curves
    work = T.make_contact_work(x.shape[0], offsets.shape[0] - 1, max_pairs=100_000)
    h = float(np.mean(np.hypot(*np.diff(x, axis=0).T)))
    drift = rng.normal(size=x.shape)
    found_any = False
    for _ in range(30):
        x = x + speed * h * (drift + 0.3 * rng.normal(size=x.shape))
        found = tracked(x, offsets, closed, work, skin=skin)
        reference = contacts_brute(x, offsets, closed)
        assert found.keys() == reference.keys()
        for k, g in found.items():
            assert g == pytest.approx(reference[k], abs=1e-15)
        found_any |= bool(found)
    assert found_any
    if speed == 0.005:
        # The list is remade only when a point moved skin h / 2: here every few calls.
        assert work.list_state[T.LS_BUILDS] <= (10 if skin < 1 else 2)


@pytest.mark.parametrize("skin", [0.25, T.DEFAULT_SKIN])
def test_tracked_contacts_of_a_smooth_curve_folding_within_its_window_equal_brute_force(skin):
    # A fine circle gets the largest window: the list leaves out its pairs up to
    # LOCAL_WINDOW_MAX edges apart. Two neighbouring points then move past each other (and
    # out), so that the curve crosses itself between edges two apart: the contact must
    # come from the test at the sharp vertices; with the small skin the list is remade
    # meanwhile with the window of the bent curve.
    n = 400
    x0, offsets, closed = state(circle(0, 0, 1, n))
    h = 2 * np.pi / n
    th = 2 * np.pi * np.arange(n) / n
    tangent = np.column_stack((-np.sin(th), np.cos(th)))
    move = np.zeros((n, 2))
    move[101] = 3 * tangent[101] + 0.5 * x0[101]
    move[102] = -3 * tangent[102] + 0.5 * x0[102]
    work = T.make_contact_work(n, 1, max_pairs=100_000)
    assert tracked(x0, offsets, closed, work, skin=skin) == {}
    assert work.curve_window[0] == T.LOCAL_WINDOW_MAX
    crossed = []
    for t in np.linspace(0.0, 1.5, 31):
        x = np.ascontiguousarray(x0 + t * h * move)
        found = tracked(x, offsets, closed, work, skin=skin)
        reference = contacts_brute(x, offsets, closed)
        assert found.keys() == reference.keys()
        for k, g in found.items():
            assert g == pytest.approx(reference[k], abs=1e-15)
        crossed.append(found == {(101, 103): 0.0})
    assert not crossed[0] and all(crossed[-20:])


def test_tracked_contacts_follow_changes_of_the_state_and_options():
    h = 2 * np.pi / 120
    a = circle(0, 0, 1, 120)
    b = circle(2 + 0.3 * h, 0, 1, 120, np.pi)
    c = circle(0, 3, 1, 100)
    x, offsets, closed = state(a, b, c)
    work = T.make_contact_work(1000, 8, max_pairs=10_000)
    assert tracked(x, offsets, closed, work) == contacts_brute(x, offsets, closed) != {}
    for _ in range(5):  # no motion: no new list
        tracked(x, offsets, closed, work)
    assert work.list_state[T.LS_BUILDS] == 1
    # Other options, other flags, an open curve, a reconnected state: the same as a search.
    assert tracked(x, offsets, closed, work, merge=False) == {}
    assert tracked(x, offsets, closed, work, distance=0.2) == {}
    assert tracked(x, offsets, closed, work, distance=0.5, split=False).keys() == \
        contacts_brute(x, offsets, closed, split=False).keys()
    assert tracked(x, offsets, np.array([True, False, True]), work) == {}
    x2, off2, cl2, *_ = resolve(x, offsets, closed)
    assert tracked(x2, off2, cl2, work) == contacts_brute(x2, off2, cl2) == {}
    assert tracked(x, offsets, closed, work) == contacts_brute(x, offsets, closed)
    # A list made invalid by hand is made again.
    builds = work.list_state[T.LS_BUILDS]
    work.list_state[T.LS_VALID] = 0
    tracked(x, offsets, closed, work)
    assert work.list_state[T.LS_BUILDS] == builds + 1


def test_tracked_contacts_with_an_overflowing_list_are_still_right():
    x, offsets, closed = state(circle(0, 0, 1, 100), circle(1.5, 0, 1, 100))
    work = T.make_contact_work(200, 2, max_pairs=10_000)
    small = work._replace(list_pairs=np.zeros((3, 4), dtype=np.int32))
    assert tracked(x, offsets, closed, small) == contacts_brute(x, offsets, closed)
    assert small.list_state[T.LS_OVERFLOW] == 1


# ---------------------------------------------------------------------------------------
# Reconnection
# ---------------------------------------------------------------------------------------


def test_merge_of_two_touching_circles():
    n = 126
    h = 2 * np.pi / n
    a = circle(0, 0, 1, n)
    b = circle(2 + 0.3 * h, 0, 1, n, np.pi)
    x, offsets, closed = state(a, b)
    x2, off2, cl2, ids2, next_id, events, _ = resolve(x, offsets, closed, np.array([4, 9]), 10)
    assert off2.shape[0] == 2 and ids2.tolist() == [10] and next_id == 11
    assert [(e.kind, e.parents, e.children) for e in events] == [("merge", (4, 9), (10,))]
    assert events[0].point[0] == pytest.approx(1 + 0.15 * h, abs=1e-12)
    assert abs(events[0].point[1]) < h
    # One ccw curve; the gap between the disks is filled where it was below the contact
    # distance (a band of length about 2 sqrt(distance h R)), nothing else changed.
    filled = signed_area(x2) - (signed_area(a) + signed_area(b))
    assert 0 < filled < DIST * h * (2 * math.sqrt(DIST * h) + 2 * h)
    assert_clean(x2, off2, cl2)
    # The kept points are original points (no point moved).
    assert np.isin(x2.view(complex).ravel(), x.view(complex).ravel()).all()


def test_split_of_a_dumbbell():
    h = 0.05
    d = dumbbell(0.2 * h, h)
    x, offsets, closed = state(d)
    x2, off2, cl2, ids2, next_id, events, _ = resolve(x, offsets, closed, np.array([3]), 7)
    assert ids2.tolist() == [7, 8] and next_id == 9
    assert [(e.kind, e.parents, e.children) for e in events] == [("split", (3,), (7, 8))]
    assert abs(events[0].point[0]) < 1.0 and abs(events[0].point[1]) < h
    lobes = curves_of(x2, off2)
    for p in lobes:
        assert signed_area(p) == pytest.approx(np.pi, abs=4 * h * h)  # ccw, one disk each
    assert sorted(np.sign(p[:, 0].mean()) for p in lobes) == [-1, 1]
    assert_clean(x2, off2, cl2)


def test_c_shape_closes_into_a_ring_with_a_cw_hole():
    h = 0.04
    cs = c_shape(0.2 * h / 0.6, h)
    x, offsets, closed = state(cs)
    x2, off2, cl2, _ids2, _next_id, events, _ = resolve(x, offsets, closed, np.array([0]), 1)
    assert [(e.kind, e.parents, e.children) for e in events] == [("split", (0,), (1, 2))]
    outer, hole = sorted(curves_of(x2, off2), key=signed_area, reverse=True)
    assert signed_area(outer) == pytest.approx(np.pi, abs=0.01)
    assert signed_area(hole) == pytest.approx(-np.pi * 0.36, abs=0.01)
    # The hole lies inside the outer boundary: the region (winding 1) is the annulus.
    assert winding(outer, hole[0]) == 1 and winding(hole, outer[0]) == 0
    assert winding(outer, np.zeros(2)) + winding(hole, np.zeros(2)) == 0
    assert_clean(x2, off2, cl2)


def two_disk_front(h, overshoot, radius=1.3, d=1.25):
    """The union of two disks with the arcs run past the waist: two swallowtail loops."""
    a = np.arccos(d / radius)
    right = arc(d, 0, radius, -np.pi + a - overshoot, np.pi - a + overshoot)
    left = arc(-d, 0, radius, a - overshoot, 2 * np.pi - a + overshoot)
    theta = 2 * a
    union = 2 * np.pi * radius ** 2 - radius ** 2 * (theta - np.sin(theta))
    corner = math.sqrt(radius ** 2 - d ** 2)
    return uniform(np.vstack((right, left)), h), union, corner


@pytest.mark.parametrize("h", [0.05, 0.025])
def test_swallowtails_of_an_expanding_front_are_cut(h):
    front, union, corner = two_disk_front(h, overshoot=0.15)
    assert find_self_intersection(front) != (-1, -1)
    x, offsets, closed = state(front)
    x2, off2, cl2, ids2, next_id, events, _ = resolve(x, offsets, closed, np.array([5]), 6)
    # The loops are cut, the curve keeps its id: the region did not change its topology.
    assert [e.kind for e in events] == ["cut"] and ids2.tolist() == [5] and next_id == 6
    assert signed_area(x2) == pytest.approx(union, abs=2 * h * h)
    assert_clean(x2, off2, cl2)
    # The crossing points stay: they are the two corners of the exact front (up to the
    # O(h^2) by which the chords miss the arcs).
    for y in (corner, -corner):
        assert np.min(np.hypot(x2[:, 0], x2[:, 1] - y)) < h * h


@pytest.mark.parametrize("overshoot", [0.105, 0.1])
def test_inverted_loop_at_a_convex_corner_is_cut(overshoot):
    # The right side overshoots the top one: a small cw loop outside the unit square. With
    # 0.1 the two sides touch at a shared vertex position (1, 1), a degenerate crossing.
    q = polygon([(0, 0), (1, 0), (1, 1 + overshoot), (1 + overshoot, 1), (0, 1)], 0.02)
    assert find_self_intersection(q) != (-1, -1)
    x, offsets, closed = state(q)
    x2, off2, cl2, _ids2, _, events, _ = resolve(x, offsets, closed)
    assert [e.kind for e in events] == ["cut"] and events[0].point == pytest.approx((1.0, 1.0))
    assert signed_area(x2) == pytest.approx(1.0, abs=1e-12)
    assert np.min(np.hypot(x2[:, 0] - 1, x2[:, 1] - 1)) < 1e-12
    r = np.hypot(*np.diff(np.vstack((x2, x2[:1])), axis=0).T)
    assert r.min() > 1e-3  # no zero-length edge where the crossing met a vertex
    assert_clean(x2, off2, cl2)


def test_figure_eight_keeps_the_ccw_lobe():
    # Two lobes traversed in opposite senses, crossing at the origin.
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    eight = np.column_stack((np.sin(t), np.sin(t) * np.cos(t)))
    x, offsets, closed = state(uniform(eight, 0.03))
    x2, off2, cl2, _, _, events, _ = resolve(x, offsets, closed)
    assert [e.kind for e in events] == ["cut"]
    assert off2.shape[0] == 2 and signed_area(x2) > 0
    assert_clean(x2, off2, cl2)


def test_small_curves_vanish_and_others_pass_unchanged():
    big = circle(0, 0, 1, 100)
    tiny = circle(5, 5, 1e-3, 10)
    triangle = circle(-5, 5, 1.0, 3)
    line = np.column_stack((np.linspace(3, 4, 5), np.zeros(5)))
    x, offsets, closed = state(big, tiny, triangle, line, closed=[True, True, True, False])
    ids = np.array([1, 2, 3, 4])
    x2, _off2, cl2, ids2, next_id, events, _ = resolve(x, offsets, closed, ids, 5, min_area=1e-4)
    assert ids2.tolist() == [1, 4] and cl2.tolist() == [True, False] and next_id == 5
    assert sorted((e.kind, e.parents, e.children, e.point) for e in events) == [
        ("vanish", (2,), (), None), ("vanish", (3,), (), None)]
    np.testing.assert_array_equal(x2, np.vstack((big, line)))


def test_open_curves_are_never_reconnected():
    a = circle(0, 0, 1, 100)
    b = circle(2.01, 0, 1, 100, np.pi)
    line = np.column_stack((np.linspace(-2, 4, 60), np.full(60, 0.001)))  # crosses both
    x, offsets, closed = state(a, line, b, closed=[True, False, True])
    x2, off2, cl2, ids2, _next_id, events, _ = resolve(x, offsets, closed, np.array([0, 1, 2]), 3)
    assert [e.kind for e in events] == ["merge"] and events[0].parents == (0, 2)
    assert ids2.tolist() == [3, 1] or ids2.tolist() == [1, 3]
    k = ids2.tolist().index(1)
    assert not cl2[k]
    np.testing.assert_array_equal(curves_of(x2, off2)[k], line)


def test_curves_not_involved_keep_points_order_and_ids():
    n = 100
    h = 2 * np.pi / n
    far = circle(10, 10, 1, 80)
    a = circle(0, 0, 1, n)
    b = circle(2 + 0.2 * h, 0, 1, n, np.pi)
    other = circle(-10, 0, 0.5, 40)
    x, offsets, closed = state(far, a, b, other)
    x2, off2, _cl2, ids2, next_id, _events, _ = resolve(x, offsets, closed,
                                                       np.array([11, 12, 13, 14]), 20)
    assert ids2.tolist() == [11, 20, 14] and next_id == 21
    got = curves_of(x2, off2)
    np.testing.assert_array_equal(got[0], far)
    np.testing.assert_array_equal(got[2], other)


def test_merge_then_split_across_a_crossing_pair_of_circles():
    # Two overlapping disks (crossing twice): one curve, the boundary of the union; the lens
    # covered twice is cut.
    x, offsets, closed = state(circle(0, 0, 1, 126), circle(1.2, 0, 1, 126, 0.01))
    x2, off2, cl2, ids2, _, events, _ = resolve(x, offsets, closed, np.array([0, 1]), 2)
    assert off2.shape[0] == 2 and events[0].kind == "merge" and ids2.tolist() == [2]
    d = 0.6
    theta = 2 * np.arccos(d)
    union = 2 * np.pi - (theta - np.sin(theta))
    assert signed_area(x2) == pytest.approx(union, abs=0.01)
    assert_clean(x2, off2, cl2)


def wavy_curves(seed, points=(20, 120), amplitude=0.3):
    rng = np.random.default_rng(seed)
    parts = []
    for _ in range(1 + seed % 4):
        n = int(rng.integers(*points))
        th = 2 * np.pi * np.arange(n) / n + 0.01 * rng.random(n) / n
        rad = 1.0 + amplitude * np.sin(rng.integers(2, 6) * th + rng.random() * 6)
        cx, cy = rng.random(2) * 2.0
        parts.append(np.column_stack((cx + rad * np.cos(th), cy + rad * np.sin(th))))
    return state(*parts)


def orientation_follows_nesting(x, offsets, closed):
    polys = [p for c, p in enumerate(curves_of(x, offsets)) if closed[c]]
    for i, p in enumerate(polys):
        w = sum(winding(r, p[0]) for j, r in enumerate(polys) if j != i)
        if not ((w == 0 and signed_area(p) > 0) or (w == 1 and signed_area(p) < 0)):
            return False
    return True


@pytest.mark.parametrize("seed", range(40))
def test_random_overlapping_curves_end_valid(seed):
    # Curves crossing each other and themselves anywhere: afterwards no contact is left, no
    # curve crosses another or itself, and each orientation agrees with its nesting (the
    # region is where the winding number is 1).
    x, offsets, closed = wavy_curves(seed)
    x2, off2, cl2, ids2, next_id, _events, _ = resolve(x, offsets, closed, max_rounds=20)
    assert_clean(x2, off2, cl2)
    assert orientation_follows_nesting(x2, off2, cl2)
    assert len(set(ids2.tolist())) == ids2.shape[0]
    assert all(i >= 100 or i < 4 for i in ids2.tolist()) and next_id >= 100


@pytest.mark.parametrize("seed", [1003, 1048, 1184, 1328, 1393])
def test_very_unequal_edges_end_without_crossings(seed):
    # Curves of very different spacings (h from 0.005 to 0.3): a near contact whose exchange
    # would be undone by the next call is skipped, but no crossing is left and the nesting
    # holds.
    x, offsets, closed = wavy_curves(seed, points=(20, 400), amplitude=0.4)
    x2, off2, cl2, *_ = resolve(x, offsets, closed, max_rounds=30)
    assert not any(g == 0.0 for g in contacts(x2, off2, cl2).values())
    assert all(find_self_intersection(p) == (-1, -1) for p in curves_of(x2, off2))
    assert orientation_follows_nesting(x2, off2, cl2)


def test_reconnect_with_no_contacts_is_the_identity():
    x, offsets, closed = state(circle(0, 0, 1, 50), circle(3, 0, 1, 60))
    ids = np.array([5, 6])
    out = T.reconnect(x, offsets, closed, ids, 7, np.zeros((1, 2), dtype=np.int64),
                      np.zeros(1), 0, T.DEFAULT_MIN_POINTS, 1e-6, True, True, DIST)
    np.testing.assert_array_equal(out[0], x)
    np.testing.assert_array_equal(out[1], offsets)
    assert out[3].tolist() == [5, 6] and out[4] == 7 and out[5].shape == (0,)


def test_resolve_grows_a_small_work():
    x, offsets, closed = state(circle(0, 0, 1, 100), circle(2.02, 0, 1, 100, np.pi))
    work = T.make_contact_work(10, 1, max_pairs=1)
    _x2, _off2, *_ , events, work2 = T.resolve_topology(x, offsets, closed, np.array([0, 1]), 2,
                                                      work)
    assert [e.kind for e in events] == ["merge"]
    assert T.contact_work_fits(work2, x.shape[0], 2)


# ---------------------------------------------------------------------------------------
# Adaptive number of points
# ---------------------------------------------------------------------------------------


def eoc_table(errors):
    return "\n".join(f"{n:5d} {e:.3e}" for n, e in errors)


@pytest.mark.parametrize("shape", ["circle", "ellipse"])
def test_inserted_points_lie_on_the_curve_to_third_order(shape):
    errors = []
    for n in (25, 50, 100, 200, 400):
        t = 2 * np.pi * np.arange(n) / n + 0.3
        if shape == "circle":
            p = np.column_stack((np.cos(t), np.sin(t)))
        else:
            p = np.column_stack((2 * np.cos(t), np.sin(t)))  # not uniform in arc length
        x, offsets, closed = state(p)
        length = float(np.sum(np.hypot(*np.diff(np.vstack((p, p[:1])), axis=0).T)))
        x2, off2, changed = T.resample(x, offsets, closed, length / (2 * n), 0.1)
        assert changed == 1 and abs(off2[1] - 2 * n) <= 1
        # The old points stay, in order.
        kept = np.isin(x2.view(complex).ravel(), p.view(complex).ravel())
        assert kept.sum() == n
        np.testing.assert_array_equal(x2[kept], p)
        new = x2[~kept]
        if shape == "circle":
            err = np.max(np.abs(np.hypot(new[:, 0], new[:, 1]) - 1))
        else:
            f = (new[:, 0] / 2) ** 2 + new[:, 1] ** 2 - 1
            err = np.max(np.abs(f) / np.hypot(new[:, 0] / 2, 2 * new[:, 1]))
        errors.append((n, err))
    eoc = [math.log2(a[1] / b[1]) for a, b in itertools.pairwise(errors)]
    assert min(eoc[1:]) > 2.8, eoc_table(errors)


@pytest.mark.parametrize("spacing", [0.02, 0.035, 0.05, 0.1])
def test_point_count_follows_length_over_spacing(spacing):
    p = circle(0, 0, 1, 157)  # spacing 0.04
    x, offsets, closed = state(p)
    x2, off2, changed = T.resample(x, offsets, closed, spacing, 0.1)
    target = 2 * 157 * np.sin(np.pi / 157) / spacing  # L / spacing
    assert abs(off2[1] - target) <= 1
    if off2[1] < 157:
        # Coarsening keeps old points only.
        assert np.isin(x2.view(complex).ravel(), p.view(complex).ravel()).all()
    # A second call leaves it alone.
    assert T.count_resampling(x2, off2, closed, spacing, 0.1) == 0
    assert T.count_resampling(x, offsets, closed, spacing, 0.1) == changed


def test_within_tolerance_or_spacing_unset_nothing_changes():
    p = circle(0, 0, 1, 100)
    q = circle(3, 0, 1, 20)
    line = np.column_stack((np.linspace(0, 1, 7), np.zeros(7)))
    x, offsets, closed = state(p, line, q, closed=[True, False, True])
    for spacing in (float("nan"), 0.0, -1.0):
        x2, off2, changed = T.resample(x, offsets, closed, spacing, 0.1)
        assert changed == 0 and T.count_resampling(x, offsets, closed, spacing, 0.1) == 0
        np.testing.assert_array_equal(x2, x)
        np.testing.assert_array_equal(off2, offsets)
    # Spacing 2 pi / 100 * 1.05: the circle of 100 points is within 10 %, the other is not.
    x2, off2, changed = T.resample(x, offsets, closed, 2 * np.pi / 100 * 1.05, 0.1)
    assert changed == 1
    np.testing.assert_array_equal(x2[:107], x[:107])  # the circle and the open curve
    assert off2[3] - off2[2] == pytest.approx(100 / 1.05, abs=1)


def test_update_topology_resamples_then_merges():
    a = circle(0, 0, 1, 60)
    b = circle(2.01, 0, 1, 60, np.pi)
    x, offsets, closed = state(a, b)
    work = T.make_contact_work(x.shape[0], 2)
    x2, off2, cl2, ids2, _next_id, events, _ = T.update_topology(
        x, offsets, closed, np.array([0, 1]), 2, work, spacing=2 * np.pi / 120)
    assert [e.kind for e in events] == ["merge"] and ids2.tolist() == [2]
    assert 220 <= off2[1] <= 240
    assert_clean(x2, off2, cl2)


def test_bench_runs_and_reports_per_point_costs(capsys):
    rows = T.bench(sizes=((400, 2),), repeat=1)
    assert rows[0][0] == 400 and rows[0][2] > 0 and rows[0][3] > 0
    assert "ns/point/call" in capsys.readouterr().out


def test_a_long_edge_is_refined_even_when_the_count_is_right():
    p = circle(0, 0, 1, 200)
    p = np.delete(p, np.arange(10, 14), axis=0)  # one edge of 5 spacings
    x, offsets, closed = state(p)
    spacing = 2 * np.pi / 200
    assert T.count_resampling(x, offsets, closed, spacing, 0.1) == 1
    x2, off2, changed = T.resample(x, offsets, closed, spacing, 0.1)
    r = np.hypot(*np.diff(np.vstack((x2, x2[:1])), axis=0).T)
    assert changed == 1 and r.max() < 1.5 * spacing and 200 <= off2[1] <= 202
    assert np.max(np.abs(np.hypot(x2[:, 0], x2[:, 1]) - 1)) < 1e-3  # on the cubic, not the chord
    assert T.count_resampling(x2, off2, closed, spacing, 0.1) == 0


# ---------------------------------------------------------------------------------------
# Over many calls: a toy explicit front (points moved along their vertex normals at constant
# speed; not flow's scheme), resampled and reconnected after every step.
# ---------------------------------------------------------------------------------------


def vertex_normals(x, offsets):
    n = np.empty_like(x)
    for c in range(offsets.shape[0] - 1):
        p = x[offsets[c]:offsets[c + 1]]
        t = np.roll(p, -1, axis=0) - np.roll(p, 1, axis=0)
        t /= np.hypot(t[:, 0], t[:, 1])[:, None]
        n[offsets[c]:offsets[c + 1]] = np.column_stack((t[:, 1], -t[:, 0]))  # outward if ccw
    return n


def run_front(x, offsets, speed, h, t_end, on_step):
    closed = np.ones(offsets.shape[0] - 1, dtype=bool)
    ids = np.arange(offsets.shape[0] - 1, dtype=np.int64)
    next_id = ids.shape[0]
    work = T.make_contact_work(4 * x.shape[0], 8)
    dt = 0.2 * h
    for k in range(round(t_end / dt)):
        x = x + speed * dt * vertex_normals(x, offsets)
        x, offsets, closed, ids, next_id, events, work = T.update_topology(
            x, offsets, closed, ids, next_id, work, spacing=h)
        for p in curves_of(x, offsets):
            assert find_self_intersection(p) == (-1, -1)
        assert not any(g == 0.0 for g in contacts(x, offsets, closed).values())
        on_step((k + 1) * dt, x, offsets, events)
    return x, offsets


def union_of_two_disks(r, d):
    """Area of the union of two disks of radius r with centres 2 d apart."""
    if r <= d:
        return 2 * np.pi * r * r
    theta = 2 * np.arccos(d / r)
    return 2 * np.pi * r * r - r * r * (theta - np.sin(theta))


@pytest.mark.parametrize("h", [0.04, 0.02])
def test_two_expanding_disks_merge_on_time_and_their_swallowtails_are_cut(h):
    # Unit disks 2.5 apart under expansion at speed 1 touch at t = 0.25.
    n = round(2 * np.pi / h)
    x, offsets, _ = state(circle(-1.25, 0, 1, n), circle(1.25, 0, 1, n))
    log = {"merge": [], "cut": 0, "error": 0.0}

    def on_step(t, x, offsets, events):
        for e in events:
            if e.kind == "merge":
                log["merge"].append(t)
            elif e.kind == "cut":
                log["cut"] += 1
            else:
                raise AssertionError(e)
        area = sum(signed_area(p) for p in curves_of(x, offsets))
        log["error"] = max(log["error"], abs(area - union_of_two_disks(1 + t, 1.25)))

    x, offsets = run_front(x, offsets, 1.0, h, 0.5, on_step)
    assert len(log["merge"]) == 1 and abs(log["merge"][0] - 0.25) <= h
    assert offsets.shape[0] == 2
    assert log["cut"] > 0  # the concave corners formed swallowtails, and they were cut
    assert log["error"] < 0.1 * h


def test_a_dumbbell_under_shrinking_splits_on_time():
    # A neck of half-width 0.1 vanishes at t = 0.1 under speed -1; then two lobes.
    h = 0.02
    x, offsets, _ = state(dumbbell(0.1, h))
    splits = []

    def on_step(t, x, offsets, events):
        splits.extend((t, e) for e in events if e.kind == "split")

    x, offsets = run_front(x, offsets, -1.0, h, 0.2, on_step)
    assert len(splits) == 1 and abs(splits[0][0] - 0.1) <= h
    assert len(splits[0][1].children) == 2
    for p in curves_of(x, offsets):
        # The inner offset of a unit lobe, plus what is left of the neck stub.
        assert signed_area(p) == pytest.approx(np.pi * 0.8 ** 2, abs=5 * h * h)
