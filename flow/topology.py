"""Curves that split and merge, and an adaptive number of points (issue 13), compiled.

Pure functions on the several-curves state of ``docs/data-model`` (CSR layout):
``x`` (M, 2) the points of all curves, curve after curve; ``offsets`` (C + 1,) so that
curve ``c`` owns ``x[offsets[c]:offsets[c + 1]]``; ``closed`` (C,) bool; ``ids`` (C,)
int64 persistent curve ids. Edge ``g`` (a global index) joins ``prev(g)`` and ``g``, where
``prev(offsets[c]) = offsets[c + 1] - 1`` on a closed curve (Section 5 numbering).

Three parts, each a numba kernel taking arrays and floats:

1. Detection, no allocation: the pairs of edges (not sharing a point) that cross, or that
   come closer than a contact distance while facing each other. :func:`find_contacts` is a
   full search on a hashed uniform grid, O(M); :func:`track_contacts`, for every time step,
   gives the same result from a list of nearby pairs kept between calls (a neighbour list
   with a skin, Verlet 1967), made again by the grid search only when a point moved more
   than a fraction of an edge; :func:`find_contacts_brute` is the O(M^2) reference.
2. :func:`reconnect` (only when something was found or a curve is too small): exchanges
   the partners of the contact edges (split, merge), cuts swallowtail loops, removes curves
   that are too small, gives children new ids and returns event records.
3. :func:`resample` (when :func:`count_resampling` says so): inserts points on a local
   cubic and removes points so that each closed curve keeps N_c close to L_c / spacing.

:func:`resolve_topology` and :func:`update_topology` are the small Python drivers; see
``docs/topology.md`` for how to call the kernels from the time loop, and the figures.

What we follow and where we differ
----------------------------------
Balazovjech, Mikula, Petrasova and Urban (2012) evolve the fire front with an
asymptotically uniform tangential redistribution, which keeps the grid points at
comparable distances; that makes a local search for topological changes O(n): they
compute a distance function only in a narrow tube along the discrete curve and detect
where two distant parts of the curve meet; the curve is then reconnected there. Ambroz,
Balazovjech, Medla and Mikula (2019) reuse that treatment of splitting and merging for
fire perimeters on surfaces. Only the abstracts of both papers were available to us (the
`search` tool found no full text), so the details below are ours:

- Same idea: the near-uniform points are what makes the search linear; the search is
  local (a narrow neighbourhood of every edge) and a contact of two distant parts of the
  curve(s) is a topological change.
- Added: between two time steps the points move by a tiny fraction of an edge, so the
  search need not be repeated: :func:`track_contacts` re-tests only the pairs within the
  contact distance plus a skin and proves that no other pair can have come into contact.
- Different search structure: instead of a distance function on pixels of a tube, every
  edge is entered once in a uniform grid, in the cell of the lower-left corner of its box
  inflated by its contact radius; the cells are addressed by a hash (spatial hashing,
  Teschner et al. 2003), so cost and memory are O(M) whatever the extent of the domain.
  The cell is at least as large as every inflated box, so edges that can be in contact sit
  in the same or in neighbouring cells; each edge is tested against its own cell and 4 of
  the 8 neighbours (every pair once), and we test edge pairs (segment-segment distance)
  rather than point pairs.
- Contact criterion (ours): non-adjacent edges ``e``, ``f`` of closed curves are in
  contact if they cross or touch, or if their distance is below ``distance * min(r_e, r_f)``
  while they face each other (``t_e . t_f < 0``, the two fronts approach from opposite sides)
  and, on one curve, the arc length between them exceeds ``arc_factor * (r_e + r_f) / 2``
  (so a short edge, e.g. a fresh bridge, never puts its two neighbours in contact). The
  shorter edge sets the distance: an edge stretched where a corner opens (a rarefaction)
  would otherwise widen the contact distance and split a neck far too early.
  Default ``distance = 0.5``: on a smooth curve sampled at spacing h, non-adjacent edges are
  about h apart or more, so a fraction below 1 gives no false contacts; two fronts
  approaching at relative speed v then reconnect at most ``0.5 h / v`` early (well within
  one spacing), and the bridges made by the reconnection are at most ~0.5 h long. Fronts
  that cross within one step are still caught (as crossings).
- Reconnection: the two contact edges ``a -> b`` and ``c -> d`` are replaced by ``a -> d``
  and ``c -> b``. On one curve this splits it in two, on two curves it merges them; since
  the edges face each other the traversal direction is kept on both sides, so the children
  come out with the right senses (a C closing into a ring gives a ccw outer boundary and a
  cw hole). All contact pairs of one detection are matched greedily (crossings first,
  then by the distance of the edge midpoints) and exchanged together: a band of pairs
  along two approaching fronts then leaves the two outermost bridges and tiny cycles in
  between, which vanish.
- Swallowtails (entropy solution): a polygon front under constant normal speed folds over
  itself at corners (at concave corners of an expanding front, at convex corners of a
  shrinking one). A fold is a crossing; the exchange at a crossing cuts the loop off, and
  each resulting cycle is kept only if it is consistent with the region: with W the
  winding number of the other (kept) curves at its points and s its orientation,
  (W, s) = (0, ccw) or (1, cw), i.e. the region stays the set of winding number 1. A loop
  that would cover the region twice (W = 1, ccw) or count negatively (W = 0, cw) is cut;
  the kept part passes through the crossing point, which is the corner of the exact
  offset front. This rule, not a fixed list of cases, also decides holes (kept) against
  inverted lobes (cut). Crossings are resolved before near contacts.
- Small curves (fewer than ``min_points`` points or ``|area| < min_area``) vanish, and so do
  new curves thinner than the contact distance (mean width ``2 |area| / L``).
- Open curves are never entered in the grid nor reconnected; they pass through unchanged.

Adaptive number of points (ours): a closed curve is resampled when
``|N_c - L_c / spacing| > max(tolerance L_c / spacing, 1/2)``, to ``round(L_c / spacing)``
points, or refined when an edge is longer than ``MAX_EDGE_FACTOR`` spacings. Refinement
distributes the new edges over the old ones by arc length and places new points on the
cubic through the four nearest points (chord-length knots), which is O(h^4) from a smooth
curve; coarsening keeps a subset of the old points (they do not move).

References
----------
M. Balazovjech, K. Mikula, M. Petrasova, J. Urban, Lagrangean method with topological
changes for numerical modelling of forest fire propagation, Proceedings of ALGORITMY 2012
(abstract read only).
M. Ambroz, M. Balazovjech, M. Medla, K. Mikula, Numerical modeling of wildland surface
fire propagation by evolving surface curves, Adv. Comput. Math. (2019),
doi:10.1007/s10444-018-9650-4 (abstract read only).
M. Teschner, B. Heidelberger, M. Mueller, D. Pomeranets, M. Gross, Optimized spatial
hashing for collision detection of deformable objects, VMV 2003.
L. Verlet, Computer "experiments" on classical fluids, Phys. Rev. 159 (1967) 98-103 (the
neighbour list).
J. A. Sethian, Curvature and the evolution of fronts, Commun. Math. Phys. 101 (1985)
487-499 (the entropy condition and swallowtails).
"""

from __future__ import annotations

import math
import sys
import time
from collections import namedtuple

import numpy as np
import numpy.typing as npt
from numba import njit

from flow.kernels import edge_winding
from flow.topology_work import (  # noqa: F401 - the buffers, re-exported
    DEFAULT_MAX_PAIRS, GRID_TABLE_FACTOR, LIST_FACTOR, LP_ARC, LP_DISTANCE, LP_REACH, LP_SKIN,
    LS_BACKOFF, LS_BUILDS, LS_CALLS, LS_COUNT, LS_CURVES, LS_MERGE, LS_OVERFLOW, LS_PLAIN,
    LS_POINTS, LS_VALID, ContactWork, default_min_area, make_contact_work,
)

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]

# Defaults (the one source; the case schema should read them from here).
DEFAULT_DISTANCE = 0.5
DEFAULT_ARC_FACTOR = 2.0
DEFAULT_SKIN = 4.0
DEFAULT_MIN_POINTS = 4
DEFAULT_TOLERANCE = 0.1
# resample() refines a curve with an edge longer than this many spacings, whatever its count.
MAX_EDGE_FACTOR = 2.0
# Cell size of the contact grid in mean edge lengths (at least the largest inflated box);
# with distance 0.5 the boxes set it (about 1.5 h), and 1.0 to 3.0 cost within 15 %.
GRID_CELL_FACTOR = 1.5
# track_contacts() does not list the pairs of one curve that are at most its window W of
# edges apart along it (the neighbours a few edges away, always close): every call tests
# them only where a vertex turns by more than LOCAL_TURN / W, which one must for two of
# them to be in contact (_local_turn). W is chosen per curve when the list is made, as
# large as the curve's sharpest vertex allows with room LOCAL_MARGIN to turn more, at
# most LOCAL_WINDOW_MAX; below LOCAL_WINDOW_MIN the curve is listed whole (W = 0).
LOCAL_TURN = math.pi / 3
LOCAL_WINDOW_MAX, LOCAL_WINDOW_MIN = 32, 4
LOCAL_MARGIN = 0.7
# The list is made from runs of CHUNK consecutive edges (one grid entry each), so that a
# pair of runs whose edges are all within a window is skipped at once.
CHUNK = 8

# Event kinds returned by reconnect(); EVENT_NAMES[kind] is the word of events.csv.
EVENT_VANISH, EVENT_SPLIT, EVENT_MERGE, EVENT_CUT, EVENT_RECONNECT = 0, 1, 2, 3, 4
EVENT_NAMES = ("vanish", "split", "merge", "cut", "reconnect")

# A list that lived fewer calls than LIST_MIN_LIFE (the points move fast) is followed by
# full searches before the next list, LIST_BACKOFF of them, twice as many after each such
# list (at most LIST_BACKOFF_MAX), back to LIST_BACKOFF after a list that lived long:
# making a list costs about three searches.
LIST_MIN_LIFE, LIST_BACKOFF, LIST_BACKOFF_MAX = 4, 8, 1024

@njit(cache=True, error_model="numpy")
def contact_work_fits(work: ContactWork, points: int, curves: int) -> bool:
    """True if ``work`` is large enough for a state of ``points`` points and ``curves`` curves."""
    return work.point_curve.shape[0] >= points and work.offsets_ref.shape[0] >= curves + 1


# ---------------------------------------------------------------------------------------
# Geometry primitives (scalars only: array arguments of a helper called in the search
# loop cost two atomic reference-count updates per call)
# ---------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def _point_segment_sq(px, py, ax, ay, bx, by):
    """Squared distance of the point p to the segment a-b."""
    dx = bx - ax
    dy = by - ay
    qx = px - ax
    qy = py - ay
    den = dx * dx + dy * dy
    t = 0.0
    if den > 0.0:
        t = (qx * dx + qy * dy) / den
        if t < 0.0:
            t = 0.0
        elif t > 1.0:
            t = 1.0
    ex = qx - t * dx
    ey = qy - t * dy
    return ex * ex + ey * ey


@njit(cache=True, error_model="numpy")
def _segments_touch(ax, ay, bx, by, cx, cy, dx, dy):
    """True if the segments a-b and c-d cross or touch (as kernels._edges_cross)."""
    d1 = (dx - cx) * (ay - cy) - (dy - cy) * (ax - cx)
    d2 = (dx - cx) * (by - cy) - (dy - cy) * (bx - cx)
    d3 = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    d4 = (bx - ax) * (dy - ay) - (by - ay) * (dx - ax)
    if ((d1 > 0.0) != (d2 > 0.0) or d1 == 0.0 or d2 == 0.0) and (
            (d3 > 0.0) != (d4 > 0.0) or d3 == 0.0 or d4 == 0.0):
        # Collinear segments pass the sign test without overlapping: check the boxes.
        if d1 == 0.0 and d2 == 0.0:
            return (max(ax, bx) >= min(cx, dx) and max(cx, dx) >= min(ax, bx)
                    and max(ay, by) >= min(cy, dy) and max(cy, dy) >= min(ay, by))
        return True
    return False


@njit(cache=True, error_model="numpy")
def segment_distance(ax: float, ay: float, bx: float, by: float, cx: float, cy: float,
                     dx: float, dy: float) -> float:
    """Distance of the segments a-b and c-d (0 if they cross or touch)."""
    if _segments_touch(ax, ay, bx, by, cx, cy, dx, dy):
        return 0.0
    d = _point_segment_sq(ax, ay, cx, cy, dx, dy)
    d = min(d, _point_segment_sq(bx, by, cx, cy, dx, dy))
    d = min(d, _point_segment_sq(cx, cy, ax, ay, bx, by))
    d = min(d, _point_segment_sq(dx, dy, ax, ay, bx, by))
    return math.sqrt(d)


@njit(cache=True, error_model="numpy")
def _near_gap(ax, ay, bx, by, cx, cy, dx, dy, reach):
    """0 if edges a -> b and c -> d cross or touch; their distance if it is below ``reach``
    while they face each other (``t_ab . t_cd < 0``); else -1."""
    gap = segment_distance(ax, ay, bx, by, cx, cy, dx, dy)
    res = -1.0
    if gap == 0.0:
        res = 0.0
    elif gap < reach and (bx - ax) * (dx - cx) + (by - ay) * (dy - cy) < 0.0:
        res = gap
    return res


@njit(cache=True, error_model="numpy")
def _far_along(x, o, n, i, j, limit):
    """True if local edges i and j of the closed curve ``x[o:o+n]`` are more than ``limit``
    apart along it, both ways round (the edges strictly between them; each walk stops at
    ``limit``, so this costs O(1) for the short arcs that matter)."""
    if i > j:
        i, j = j, i
    far = True
    for way in range(2):
        # way 0: edges i+1 .. j-1; way 1: edges j+1 .. i-1 (cyclic).
        k = i + 1 if way == 0 else j + 1
        stop = j if way == 0 else i + n
        s = 0.0
        while k < stop and s <= limit:
            p = o + k % n
            q = o + (k - 1) % n
            s += math.hypot(x[p, 0] - x[q, 0], x[p, 1] - x[q, 1])
            k += 1
        if s <= limit:
            far = False
    return far


@njit(cache=True, error_model="numpy")
def _pair_gap(x, offsets, ce, cf, e, f, distance, arc_factor, split, merge):
    """The contact predicate for edges ``e`` (of curve ``ce``) and ``f`` (of ``cf``): gap or -1.

    Edges sharing a point are never in contact; edges of two curves only if ``merge``.
    With ``reach = distance min(r_e, r_f)``: on one curve, unless ``split`` and the edges
    are more than ``arc_factor (r_e + r_f) / 2`` apart along it, only a crossing (gap 0)
    counts; otherwise a crossing, or a gap below ``reach`` while the edges face each other.
    :func:`find_contacts` runs the same steps inline (with its stored boxes and lengths).
    """
    oe = offsets[ce]
    ne = offsets[ce + 1] - oe
    same = cf == ce
    if same:
        dij = abs(e - f)
        if dij == 0 or dij == 1 or dij == ne - 1:
            return -1.0
    elif not merge:
        return -1.0
    of = offsets[cf]
    s = e - 1 if e > oe else oe + ne - 1
    t = f - 1 if f > of else offsets[cf + 1] - 1
    ax, ay, bx, by = x[s, 0], x[s, 1], x[e, 0], x[e, 1]
    cx, cy, dx, dy = x[t, 0], x[t, 1], x[f, 0], x[f, 1]
    re = math.sqrt((bx - ax) ** 2 + (by - ay) ** 2)
    rf = math.sqrt((dx - cx) ** 2 + (dy - cy) ** 2)
    reach = distance * min(re, rf)
    if _boxes_apart(ax, ay, bx, by, cx, cy, dx, dy, reach):
        return -1.0
    if same and not (split and _far_along(x, oe, ne, e - oe, f - oe,
                                          0.5 * arc_factor * (re + rf))):
        return 0.0 if _segments_touch(ax, ay, bx, by, cx, cy, dx, dy) else -1.0
    return _near_gap(ax, ay, bx, by, cx, cy, dx, dy, reach)


@njit(cache=True, error_model="numpy")
def _boxes_apart(ax, ay, bx, by, cx, cy, dx, dy, reach):
    """True if the boxes of the segments a-b and c-d are more than ``reach`` apart in x or y
    (then the segments are too: a cheap test before the distance)."""
    return (min(ax, bx) - max(cx, dx) > reach or min(cx, dx) - max(ax, bx) > reach
            or min(ay, by) - max(cy, dy) > reach or min(cy, dy) - max(ay, by) > reach)


# ---------------------------------------------------------------------------------------
# Contact search
# ---------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def _prepare_curves(x, offsets, closed, distance, extra, point_curve, edge_box):
    """Per edge its box inflated by ``(distance r + extra) / 2`` and its length r (rows of
    ``edge_box``: xmin, xmax, ymin, ymax, r); per point its curve (-1 outside closed curves
    of >= 3 points).

    Returns ``(total edge length, edge count, largest inflated box extent)``.
    """
    ncurves = offsets.shape[0] - 1
    total = 0.0
    count = 0
    wmax = 0.0
    half = 0.5 * distance
    for c in range(ncurves):
        o = offsets[c]
        n = offsets[c + 1] - o
        if not closed[c] or n < 3:
            for p in range(o, o + n):
                point_curve[p] = -1
            continue
        for i in range(n):
            g = o + i
            q = g - 1 if i > 0 else o + n - 1
            x0, y0, x1, y1 = x[q, 0], x[q, 1], x[g, 0], x[g, 1]
            r = math.sqrt((x1 - x0) ** 2 + (y1 - y0) ** 2)
            rho = half * r + 0.5 * extra
            edge_box[g, 0] = min(x0, x1) - rho
            edge_box[g, 1] = max(x0, x1) + rho
            edge_box[g, 2] = min(y0, y1) - rho
            edge_box[g, 3] = max(y0, y1) + rho
            edge_box[g, 4] = r
            w = max(abs(x1 - x0), abs(y1 - y0)) + 2.0 * rho
            wmax = max(wmax, w)
            total += r
            point_curve[g] = c
        count += n
    return total, count, wmax


@njit(cache=True, error_model="numpy")
def _cell_hash(c1, c2, mask):
    # Linear in the cell: the 5 cells of a search are two runs of buckets (h, h+1 and
    # h+K-1 .. h+K+1), and the next cell along a curve reuses them. K odd, about 0.618 T,
    # so that the cells sharing a bucket lie far apart in no preferred direction.
    return (c1 + c2 * (int(0.6180339887 * mask) | 1)) & mask


@njit(cache=True, error_model="numpy")
def _cell_key(c1, c2):
    # Tells apart the cells of one bucket that a search compares: those are within one cell
    # of each other, so 15 + 16 bits of the coordinates are enough (and fit an int32).
    return ((c1 & 0x7FFF) << 16) | (c2 & 0xFFFF)


@njit(cache=True, error_model="numpy")
def _build_grid(x, offsets, closed, distance, work):
    """Enter every edge of the closed curves once, in the cell of its inflated box's corner.

    Returns the edge count (0: nothing to search). Afterwards the edges of bucket b are
    ``work.sorted_edge[bucket[b - 1]:bucket[b]]`` (``bucket[-1]`` read as 0), in increasing
    order, with their cell keys in ``work.sorted_key``; ``work.home`` holds each edge's
    cell and ``work.edge_hash`` its position in ``sorted_edge``.
    """
    ncurves = offsets.shape[0] - 1
    box = work.edge_box
    total, nedges, wmax = _prepare_curves(x, offsets, closed, distance, 0.0,
                                          work.point_curve, box)
    if nedges == 0:
        return 0
    # Every inflated box fits in one cell, so boxes that overlap have corner cells at most
    # one cell apart in each axis.
    cell = max(GRID_CELL_FACTOR * total / nedges, wmax * (1.0 + 1e-9))
    _fill_grid(box, offsets[ncurves], work.point_curve, 1.0 / cell, work)
    return nedges


@njit(cache=True, error_model="numpy")
def _fill_grid(box, count, curve, inv, work):
    """Enter the entries ``k < count`` with ``curve[k] >= 0`` in the cell of their box's
    lower-left corner ``(box[k, 0], box[k, 2])``, cells of size ``1 / inv``.

    Afterwards the entries of bucket b are ``work.sorted_edge[bucket[b - 1]:bucket[b]]``
    (``bucket[-1]`` read as 0), in increasing order, with their cell keys in
    ``work.sorted_key``; ``work.home`` holds each entry's cell and ``work.edge_hash`` its
    position in ``sorted_edge`` (a counting sort by bucket).
    """
    home = work.home
    position = work.edge_hash
    bucket = work.bucket
    sorted_entry = work.sorted_edge
    sorted_key = work.sorted_key
    table = bucket.shape[0] - 1
    mask = table - 1
    bucket[:] = 0
    for k in range(count):
        if curve[k] < 0:
            continue
        c1 = math.floor(box[k, 0] * inv)
        c2 = math.floor(box[k, 2] * inv)
        home[k, 0] = c1
        home[k, 1] = c2
        hsh = _cell_hash(c1, c2, mask)
        position[k] = hsh
        bucket[hsh + 1] += 1
    for b in range(1, table + 1):
        bucket[b] += bucket[b - 1]
    for k in range(count):
        if curve[k] < 0:
            continue
        hsh = position[k]
        pos = bucket[hsh]
        sorted_entry[pos] = k
        sorted_key[pos] = _cell_key(home[k, 0], home[k, 1])
        bucket[hsh] = pos + 1
        position[k] = pos  # from here on: the entry's position in sorted_entry
    # Now bucket[b] is the end of bucket b, which is the start of bucket b + 1.


@njit(cache=True, error_model="numpy")
def _look_up_cells(h1, h2, bucket, cells):
    """Key, start and end of the entries of the cell (h1, h2) and of 4 of its neighbours.

    The cell itself (pairs e < f) and the half (1, 0), (-1, 1), (0, 1), (1, 1) of its 8
    neighbours: every pair of neighbouring cells is visited once.
    """
    mask = bucket.shape[0] - 2
    for d in range(5):
        c1 = h1 + (0 if d == 0 else (1 if d == 1 else d - 3))
        c2 = h2 + (0 if d < 2 else 1)
        hsh = _cell_hash(c1, c2, mask)
        cells[d, 0] = _cell_key(c1, c2)
        cells[d, 1] = bucket[hsh - 1] if hsh > 0 else 0
        cells[d, 2] = bucket[hsh]


@njit(cache=True, error_model="numpy")
def _add_pair(pairs, gaps, count, e, f, gap):
    """Store the contact ``(e, f)`` and its gap as number ``count`` if ``pairs`` has room;
    returns ``count + 1`` (a count beyond the capacity says how much room was missing)."""
    if count < pairs.shape[0]:
        pairs[count, 0] = e
        pairs[count, 1] = f
        gaps[count] = gap
    return count + 1


@njit(cache=True, error_model="numpy")
def _search(x, offsets, closed, distance, arc_factor, split, merge, work, out, out_gaps):
    """The grid search of :func:`find_contacts`: its contacts into ``out`` and ``out_gaps``.

    Returns the number of pairs found (``out`` holds the first ``min(count, len(out))``).
    """
    ncurves = offsets.shape[0] - 1
    if _build_grid(x, offsets, closed, distance, work) == 0:
        return 0
    point_curve = work.point_curve
    box = work.edge_box
    home = work.home
    position = work.edge_hash
    bucket = work.bucket
    sorted_edge = work.sorted_edge
    sorted_key = work.sorted_key
    cells = work.cells
    count = 0
    for ce in range(ncurves):
        oe = offsets[ce]
        ne = offsets[ce + 1] - oe
        if not closed[ce] or ne < 3:
            continue
        h1 = home[oe, 0]
        h2 = home[oe, 1]
        _look_up_cells(h1, h2, bucket, cells)
        for e in range(oe, oe + ne):
            # Consecutive edges mostly share a cell: look the cells up only on a change.
            if home[e, 0] != h1 or home[e, 1] != h2:
                h1 = home[e, 0]
                h2 = home[e, 1]
                _look_up_cells(h1, h2, bucket, cells)
            ex0, ex1, ey0, ey1, re = box[e, 0], box[e, 1], box[e, 2], box[e, 3], box[e, 4]
            s = e - 1 if e > oe else oe + ne - 1
            ax, ay, bx, by = x[s, 0], x[s, 1], x[e, 0], x[e, 1]
            for d in range(5):
                key = cells[d, 0]
                # A bucket lists its edges in increasing order: in the own cell, start after e.
                first = position[e] + 1 if d == 0 else cells[d, 1]
                for idx in range(first, cells[d, 2]):
                    if sorted_key[idx] != key:
                        continue  # another cell with the same hash
                    f = sorted_edge[idx]
                    # The steps of _pair_gap, inline (stored boxes and lengths).
                    cf = point_curve[f]
                    same = cf == ce
                    if same:
                        dij = abs(e - f)
                        if dij == 1 or dij == ne - 1:
                            continue
                    elif not merge:
                        continue
                    if box[f, 0] > ex1 or box[f, 1] < ex0 or box[f, 2] > ey1 or box[f, 3] < ey0:
                        continue
                    of = offsets[cf]
                    t = f - 1 if f > of else offsets[cf + 1] - 1
                    cx, cy, dx, dy = x[t, 0], x[t, 1], x[f, 0], x[f, 1]
                    rf = box[f, 4]
                    reach = distance * min(re, rf)
                    gap = -1.0
                    if not _boxes_apart(ax, ay, bx, by, cx, cy, dx, dy, reach):
                        if same and not (split and _far_along(x, oe, ne, e - oe, f - oe,
                                                              0.5 * arc_factor * (re + rf))):
                            if _segments_touch(ax, ay, bx, by, cx, cy, dx, dy):
                                gap = 0.0
                        else:
                            gap = _near_gap(ax, ay, bx, by, cx, cy, dx, dy, reach)
                    if gap >= 0.0:
                        count = _add_pair(out, out_gaps, count, min(e, f), max(e, f), gap)
    return count


@njit(cache=True, error_model="numpy")
def find_contacts(x: FloatArray, offsets: IntArray, closed: BoolArray, distance: float,
                  arc_factor: float, split: bool, merge: bool, work: ContactWork) -> int:
    """Contacts between edges of the closed curves, by a full grid search in O(M).

    Parameters
    ----------
    x : ndarray of shape (M, 2)
        Points of all curves.
    offsets : int64 ndarray of shape (C + 1,)
    closed : bool ndarray of shape (C,)
        Open curves and closed curves of fewer than 3 points are skipped.
    distance : float
        Contact distance as a fraction of the shorter of the two edges (the shorter one, so
        that a stretched edge, e.g. at a corner that opens, does not widen it).
    arc_factor : float
        On one curve, two edges closer than ``arc_factor`` mean edge lengths along the curve
        are in contact only if they cross or touch.
    split, merge : bool
        Report near contacts of a curve with itself / with another curve. Crossings of a
        curve with itself are always reported; crossings of two curves only if ``merge``.
    work : ContactWork
        Buffers from :func:`make_contact_work` with capacity >= M points and >= C curves.

    Returns
    -------
    count : int
        Number of contact pairs; the first ``min(count, P)`` are in ``work.pairs`` (global
        edge indices ``e < f``, edge ``g`` joins ``prev(g)`` and ``g``) and ``work.gaps``
        (segment distance, 0 for crossing or touching edges). ``-1`` if ``work`` is too small.

    Notes
    -----
    Edges ``e``, ``f`` not sharing a point are in contact if they cross or touch, or if
    ``dist(e, f) < distance min(r_e, r_f)``, ``t_e . t_f < 0`` and, on one curve, the arc
    length between them exceeds ``arc_factor (r_e + r_f) / 2`` (:func:`_pair_gap`). Each
    edge's box, inflated by ``distance r_e / 2``, is entered once, in the cell of its
    lower-left corner, in a grid of cell size ``max(GRID_CELL_FACTOR mean(r), largest
    inflated box)``; cells are addressed by a hash into ``T`` buckets, entries sorted by
    bucket (counting sort). Edges within the contact distance have overlapping inflated
    boxes, hence corner cells at most one apart per axis: each edge is tested against the
    edges of its own cell and of 4 of the 8 neighbouring cells, so every pair once, first
    by its boxes. For curves of comparable edge lengths a cell holds O(1) edges: O(M) time
    and memory. To call every step, :func:`track_contacts` gives the same result cheaper.
    """
    m = x.shape[0]
    ncurves = offsets.shape[0] - 1
    if not contact_work_fits(work, m, ncurves):
        return -1
    return _search(x, offsets, closed, distance, arc_factor, split, merge, work, work.pairs,
                   work.gaps)


@njit(cache=True, error_model="numpy")
def _local_turn(distance, arc_factor):
    """The turn ``Theta`` (radians) below which a chain of a curve keeps its ends apart.

    Where each of the ``k <= W`` vertices from edge ``e`` to edge ``f`` turns by at most
    ``Theta / W``, every edge of the chain points within ``Theta`` of ``e``'s direction
    ``u``: the chain advances along ``u``, so ``e`` and ``f`` neither cross nor touch, and
    their distance is at least ``cos(Theta)`` times the length ``L`` of the edges between
    them. A near contact of one curve needs ``L > arc_factor (r_e + r_f) / 2 >= arc_factor
    min(r)`` (:func:`_far_along`) and a distance below ``distance min(r)``, which
    ``cos(Theta) >= distance / arc_factor`` excludes. ``Theta`` is ``LOCAL_TURN`` or less;
    0 (no window: every pair listed) if no ``Theta > 0`` will do.
    """
    if not (arc_factor > 0.0 and distance < arc_factor):
        return 0.0
    return min(LOCAL_TURN, math.acos(max(distance, 0.0) / arc_factor))


@njit(cache=True, error_model="numpy")
def _vertex_tan(x, p, q, r):
    """``tan`` of the turn at point ``p`` between the edges ``q -> p`` and ``p -> r``
    (``inf`` for a turn of 90 degrees or more, or an edge of length 0)."""
    ax = x[p, 0] - x[q, 0]
    ay = x[p, 1] - x[q, 1]
    bx = x[r, 0] - x[p, 0]
    by = x[r, 1] - x[p, 1]
    dot = ax * bx + ay * by
    if not dot > 0.0:
        return np.inf
    return abs(ax * by - ay * bx) / dot


@njit(cache=True, error_model="numpy")
def _mark_sharp(x, o, n, tan_turn, sharp, store):
    """Number of points of the closed curve ``x[o:o+n]`` turning by more than
    ``atan(tan_turn)`` (or next to an edge of length 0); if ``store``, ``sharp[p]`` is set
    to 1 at those and 0 elsewhere. No division, no branch in the loop."""
    count = 0
    for v in range(n):
        p = o + v
        q = p - 1 + (n if v == 0 else 0)
        r = p + 1 - (n if v == n - 1 else 0)
        ax = x[p, 0] - x[q, 0]
        ay = x[p, 1] - x[q, 1]
        bx = x[r, 0] - x[p, 0]
        by = x[r, 1] - x[p, 1]
        dot = ax * bx + ay * by
        bent = (dot <= 0.0) | (abs(ax * by - ay * bx) > tan_turn * dot)
        if store:
            sharp[p] = bent
        count += bent
    return count


@njit(cache=True, error_model="numpy")
def _curve_windows(x, offsets, closed, turn, work):
    """Choose each curve's window W into ``work.curve_window`` (see ``LOCAL_WINDOW_MAX``):
    the largest ``W <= LOCAL_WINDOW_MAX`` with every vertex turning by at most
    ``LOCAL_MARGIN turn / W``, and ``2 W + 4`` points at most; 0 below ``LOCAL_WINDOW_MIN``."""
    window = work.curve_window
    for c in range(offsets.shape[0] - 1):
        o = offsets[c]
        n = offsets[c + 1] - o
        window[c] = 0
        if not closed[c] or n < 2 * LOCAL_WINDOW_MIN + 4 or turn <= 0.0:
            continue
        worst = 0.0
        for v in range(n):
            p = o + v
            worst = max(worst, _vertex_tan(x, p, p - 1 if v > 0 else o + n - 1,
                                           p + 1 if v < n - 1 else o))
        w = min(LOCAL_WINDOW_MAX, (n - 4) // 2)
        if worst > 0.0:
            w = min(w, int(math.floor(LOCAL_MARGIN * turn / math.atan(worst))))
        window[c] = w if w >= LOCAL_WINDOW_MIN else 0


@njit(cache=True, error_model="numpy")
def _local_contacts(x, offsets, closed, distance, arc_factor, split, turn, work, count):
    """Add to ``work.pairs`` the contacts among the pairs that the list leaves out: those
    of one curve at most its window ``W`` edges apart, tested where their chain has a
    vertex turning by more than ``turn / W`` (or an edge of length 0); the others are not
    in contact (:func:`_local_turn`). Returns the new count.

    One pass over the points marks the sharp vertices; each pair is tested once, at the
    first sharp vertex of its chain (vertex ``v`` joins edges ``v`` and ``v + 1``; the
    chain of edges ``i`` and ``j = i + k`` has the vertices ``i .. j - 1``).
    """
    sharp = work.sharp
    for c in range(offsets.shape[0] - 1):
        window = work.curve_window[c]
        if window <= 0:
            continue
        o = offsets[c]
        n = offsets[c + 1] - o
        tan_turn = math.tan(turn / window)
        if _mark_sharp(x, o, n, tan_turn, sharp, False) == 0:
            continue
        _mark_sharp(x, o, n, tan_turn, sharp, True)
        for v in range(n):
            if sharp[o + v] == 0:
                continue
            for back in range(window):
                i = v - back
                if back > 0 and sharp[o + (i + n) % n] != 0:
                    break  # the chains from here on were tested at that vertex
                e = o + (i + n) % n
                for k in range(max(2, back + 1), window + 1):
                    f = o + (i + k + n) % n
                    gap = _pair_gap(x, offsets, c, c, e, f, distance, arc_factor, split, True)
                    if gap >= 0.0:
                        count = _add_pair(work.pairs, work.gaps, count, min(e, f), max(e, f),
                                          gap)
    return count


@njit(cache=True, error_model="numpy")
def _all_local(a0, a1, b0, b1, n, window):
    """True if every edge of the run ``[a0, a1)`` is within ``window`` edges (either way
    round a curve of ``n``) of every edge of the run ``[b0, b1)``."""
    if max(a1, b1) - 1 - min(a0, b0) <= window:
        return True
    return max(b0 - (a1 - 1), a0 - (b1 - 1)) >= n - window


@njit(cache=True, error_model="numpy")
def _list_pairs(x, offsets, closed, distance, merge, skin, work, out):
    """The list of :func:`track_contacts`: every pair of edges not sharing a point (of two
    curves only if ``merge``) closer than ``distance min(r_e, r_f) + extra``, but the pairs
    of one curve within its window (``work.curve_window``), into ``out`` (edges ``e < f``
    and their curves), with ``extra = (1 + distance) s`` and ``s`` the skin in mean edge
    lengths. Returns ``(count, s)``: the number of pairs (``out`` holds the first
    ``min(count, len(out))``) and the skin ``s``.

    While no point moves more than ``s / 2``, a distance drops and an edge length grows by
    at most ``s``: a pair not listed cannot come within ``distance min(r')`` (nor cross).
    The grid of :func:`find_contacts`, with runs of ``CHUNK`` consecutive edges of a curve
    as its entries (their boxes the union of the edges' inflated boxes): a pair of runs
    whose boxes are apart, or of one curve and all within its window, is skipped at once.
    """
    ncurves = offsets.shape[0] - 1
    box = work.edge_box
    # The edge boxes are inflated by distance r / 2; extra / 2 more is added to the boxes
    # of the runs, and to the edges' where they are compared.
    total, nedges, _ = _prepare_curves(x, offsets, closed, distance, 0.0, work.point_curve,
                                       box)
    if nedges == 0:
        return 0, 0.0
    skin_abs = skin * total / nedges
    extra = (1.0 + distance) * skin_abs
    half = 0.5 * extra
    cbox = work.chunk_box
    span = work.chunk_span
    nchunks = 0
    widest = 0.0
    for c in range(ncurves):
        o = offsets[c]
        n = offsets[c + 1] - o
        if not closed[c] or n < 3:
            continue
        for a in range(o, o + n, CHUNK):
            b = min(a + CHUNK, o + n)
            x0, x1, y0, y1 = box[a, 0], box[a, 1], box[a, 2], box[a, 3]
            for g in range(a + 1, b):
                x0 = min(x0, box[g, 0])
                x1 = max(x1, box[g, 1])
                y0 = min(y0, box[g, 2])
                y1 = max(y1, box[g, 3])
            cbox[nchunks, 0] = x0 - half
            cbox[nchunks, 1] = x1 + half
            cbox[nchunks, 2] = y0 - half
            cbox[nchunks, 3] = y1 + half
            span[nchunks, 0] = c
            span[nchunks, 1] = a
            span[nchunks, 2] = b
            widest = max(widest, x1 - x0 + extra, y1 - y0 + extra)
            nchunks += 1
    # As _build_grid, with the runs for edges: overlapping boxes have corner cells at most
    # one cell apart in each axis.
    cell = max(GRID_CELL_FACTOR * total / nedges, widest * (1.0 + 1e-9))
    _fill_grid(cbox, nchunks, span[:, 0], 1.0 / cell, work)
    home = work.home
    position = work.edge_hash
    bucket = work.bucket
    sorted_run = work.sorted_edge
    sorted_key = work.sorted_key
    window = work.curve_window
    cells = work.cells
    cap = out.shape[0]
    count = 0
    h1 = home[0, 0] + 2  # no cell looked up yet
    h2 = home[0, 1]
    for ka in range(nchunks):
        if home[ka, 0] != h1 or home[ka, 1] != h2:
            h1 = home[ka, 0]
            h2 = home[ka, 1]
            _look_up_cells(h1, h2, bucket, cells)
        ca, a0, a1 = span[ka, 0], span[ka, 1], span[ka, 2]
        oa = offsets[ca]
        na = offsets[ca + 1] - oa
        wa = window[ca]
        ax0, ax1, ay0, ay1 = cbox[ka, 0], cbox[ka, 1], cbox[ka, 2], cbox[ka, 3]
        for d in range(5):
            key = cells[d, 0]
            # The own cell from this run on (itself included: the pairs within a run).
            first = position[ka] if d == 0 else cells[d, 1]
            for idx in range(first, cells[d, 2]):
                if sorted_key[idx] != key:
                    continue
                kb = sorted_run[idx]
                cb = span[kb, 0]
                b0, b1 = span[kb, 1], span[kb, 2]
                if cb == ca:
                    if wa > 0 and _all_local(a0, a1, b0, b1, na, wa):
                        continue
                elif not merge:
                    continue
                if cbox[kb, 0] > ax1 or cbox[kb, 1] < ax0 or cbox[kb, 2] > ay1 \
                        or cbox[kb, 3] < ay0:
                    continue
                ob = offsets[cb]
                for e in range(a0, a1):
                    s = e - 1 if e > oa else oa + na - 1
                    ex0, ex1, ey0, ey1, re = box[e, 0], box[e, 1], box[e, 2], box[e, 3], box[e, 4]
                    for f in range(e + 1 if kb == ka else b0, b1):
                        if cb == ca:
                            dij = abs(e - f)
                            if dij == 1 or dij == na - 1:
                                continue
                            if wa > 0 and (dij <= wa or dij >= na - wa):
                                continue
                        if box[f, 0] > ex1 + extra or box[f, 1] < ex0 - extra \
                                or box[f, 2] > ey1 + extra or box[f, 3] < ey0 - extra:
                            continue
                        t = f - 1 if f > ob else offsets[cb + 1] - 1
                        reach = distance * min(re, box[f, 4]) + extra
                        if segment_distance(x[s, 0], x[s, 1], x[e, 0], x[e, 1], x[t, 0],
                                            x[t, 1], x[f, 0], x[f, 1]) < reach:
                            if count < cap:
                                out[count, 0] = min(e, f)
                                out[count, 1] = max(e, f)
                                out[count, 2] = ca if e < f else cb
                                out[count, 3] = cb if e < f else ca
                            count += 1
    return count, skin_abs


@njit(cache=True, error_model="numpy")
def _rebuild_list(x, offsets, closed, distance, arc_factor, merge, skin, work):
    """Relist the pairs that can come into contact while no point moves more than skin/2
    (but the pairs of one curve that :func:`_local_contacts` tests)."""
    m = x.shape[0]
    ncurves = offsets.shape[0] - 1
    state = work.list_state
    param = work.list_param
    _curve_windows(x, offsets, closed, _local_turn(distance, arc_factor), work)
    count, skin_abs = _list_pairs(x, offsets, closed, distance, merge, skin, work,
                                  work.list_pairs)
    for p in range(m):
        work.x_ref[p, 0] = x[p, 0]
        work.x_ref[p, 1] = x[p, 1]
    for c in range(ncurves + 1):
        work.offsets_ref[c] = offsets[c]
    for c in range(ncurves):
        work.closed_ref[c] = closed[c]
    state[LS_COUNT] = min(count, work.list_pairs.shape[0])
    state[LS_OVERFLOW] = 1 if count > work.list_pairs.shape[0] else 0
    state[LS_VALID] = 1
    state[LS_POINTS] = m
    state[LS_CURVES] = ncurves
    state[LS_MERGE] = 1 if merge else 0
    state[LS_BUILDS] += 1
    param[LP_DISTANCE] = distance
    param[LP_SKIN] = skin
    param[LP_REACH] = 0.5 * skin_abs
    param[LP_ARC] = arc_factor


@njit(cache=True, error_model="numpy")
def track_contacts(x: FloatArray, offsets: IntArray, closed: BoolArray, distance: float,
                   arc_factor: float, split: bool, merge: bool, skin: float,
                   work: ContactWork) -> int:
    """:func:`find_contacts` for a state that moves a little between calls (every time step).

    The same contacts as :func:`find_contacts` (same arguments, same outputs in
    ``work.pairs`` and ``work.gaps``; the order may differ), from a list of nearby edge
    pairs kept in ``work`` (a neighbour list with a skin, as in molecular dynamics). A call
    measures in one pass how far the points moved since the list was made, re-tests the
    listed pairs, and, in one more pass, looks for vertices that turn sharply: only there
    can two edges of one curve within its window W be in contact, and those pairs are not
    listed (:func:`_local_turn`, :func:`_local_contacts`). The list is made again (by
    :func:`_list_pairs`) when a point moved more than ``skin / 2`` mean edge lengths, when
    the number of points or curves, ``offsets``, ``distance``, ``arc_factor`` or ``merge``
    changed, or when ``work.list_state[LS_VALID]`` was set to 0.

    Parameters
    ----------
    skin : float
        Width of the margin, in mean edge lengths (``DEFAULT_SKIN``). A wider skin lists
        the pairs of a wider band around each curve (beyond its window these are only
        parts of curves that come close) and relists less often: after about
        ``skin h / (2 v dt)`` steps.

    Returns
    -------
    count : int
        As :func:`find_contacts` (``-1`` if ``work`` is too small).

    Notes
    -----
    A pair farther apart than ``distance min(r_e, r_f) + (1 + distance) s`` (``s`` the skin
    in lengths) when listed is not listed; while every point stays within ``s / 2`` of its
    listed position, its distance falls and the lengths grow by at most ``s``, so it stays
    farther apart than ``distance min(r'_e, r'_f)`` and cannot cross: the result equals the
    full search's. Each curve's window is chosen when the list is made
    (:func:`_curve_windows`: up to ``LOCAL_WINDOW_MAX`` edges on a finely sampled smooth
    curve, 0 on a coarse or cornered one, which is then listed whole); the per-call test of
    its sharp vertices keeps the result exact however the curve bends afterwards. If the
    list overflowed, every call is a full search until the next list. When a list lived
    fewer than ``LIST_MIN_LIFE`` calls, the next ``LIST_BACKOFF`` calls are full searches,
    twice as many after every such list (fast motion), so the cost tends to the full
    search's when every step moves the points by more than ``skin / 2``.
    """
    m = x.shape[0]
    ncurves = offsets.shape[0] - 1
    if not contact_work_fits(work, m, ncurves):
        return -1
    state = work.list_state
    param = work.list_param
    if state[LS_PLAIN] > 0:
        state[LS_PLAIN] -= 1
        return _search(x, offsets, closed, distance, arc_factor, split, merge, work,
                       work.pairs, work.gaps)
    changed = (state[LS_VALID] == 0 or state[LS_POINTS] != m or state[LS_CURVES] != ncurves
               or param[LP_DISTANCE] != distance or param[LP_SKIN] != skin
               or param[LP_ARC] != arc_factor
               or state[LS_MERGE] != (1 if merge else 0))
    if not changed:
        for c in range(ncurves + 1):
            if work.offsets_ref[c] != offsets[c] or (c < ncurves
                                                     and work.closed_ref[c] != closed[c]):
                changed = True
                break
    moved = False
    if not changed:
        # One pass, no branch in the loop: the largest squared displacement.
        x_ref = work.x_ref
        worst = 0.0
        for p in range(m):
            d0 = x[p, 0] - x_ref[p, 0]
            d1 = x[p, 1] - x_ref[p, 1]
            worst = max(worst, d0 * d0 + d1 * d1)
        limit = param[LP_REACH]
        moved = not worst <= limit * limit  # NaN also counts as moved
    if changed or moved:
        if moved and state[LS_CALLS] < LIST_MIN_LIFE:
            # Fast motion: full searches are cheaper than a list per call.
            state[LS_BACKOFF] = min(max(2 * state[LS_BACKOFF], LIST_BACKOFF), LIST_BACKOFF_MAX)
            state[LS_VALID] = 0
            state[LS_PLAIN] = state[LS_BACKOFF] - 1
            return _search(x, offsets, closed, distance, arc_factor, split, merge, work,
                           work.pairs, work.gaps)
        if moved:
            state[LS_BACKOFF] = 0  # the last list lived long: slow motion
        _rebuild_list(x, offsets, closed, distance, arc_factor, merge, skin, work)
        state[LS_CALLS] = 0
    state[LS_CALLS] += 1
    if state[LS_OVERFLOW] != 0:
        return _search(x, offsets, closed, distance, arc_factor, split, merge, work,
                       work.pairs, work.gaps)
    pairs = work.pairs
    gaps = work.gaps
    listed = work.list_pairs
    count = 0
    for k in range(state[LS_COUNT]):
        e = listed[k, 0]
        f = listed[k, 1]
        gap = _pair_gap(x, offsets, listed[k, 2], listed[k, 3], e, f, distance, arc_factor,
                        split, merge)
        if gap >= 0.0:
            count = _add_pair(pairs, gaps, count, e, f, gap)
    return _local_contacts(x, offsets, closed, distance, arc_factor, split,
                           _local_turn(distance, arc_factor), work, count)


@njit(cache=True, error_model="numpy")
def count_candidates(x: FloatArray, offsets: IntArray, closed: BoolArray, distance: float,
                     work: ContactWork) -> int:
    """Number of edge pairs :func:`find_contacts` looks at (same grid, no geometry): its work.

    Returns -1 if ``work`` is too small. For tests and the benchmark: the count grows
    linearly with M for near-uniform curves.
    """
    m = x.shape[0]
    ncurves = offsets.shape[0] - 1
    if not contact_work_fits(work, m, ncurves):
        return -1
    if _build_grid(x, offsets, closed, distance, work) == 0:
        return 0
    home = work.home
    cells = work.cells
    tested = 0
    for e in range(m):
        if work.point_curve[e] < 0:
            continue  # not an edge of a searched curve (see _build_grid)
        _look_up_cells(home[e, 0], home[e, 1], work.bucket, cells)
        for d in range(5):
            first = work.edge_hash[e] + 1 if d == 0 else cells[d, 1]
            for idx in range(first, cells[d, 2]):
                if work.sorted_key[idx] == cells[d, 0]:
                    tested += 1
    return tested


@njit(cache=True, error_model="numpy")
def find_contacts_brute(x: FloatArray, offsets: IntArray, closed: BoolArray, distance: float,
                        arc_factor: float, split: bool, merge: bool, pairs: IntArray,
                        gaps: FloatArray) -> int:
    """:func:`find_contacts` by testing all edge pairs with :func:`_pair_gap`, O(M^2): the
    reference for tests."""
    m = x.shape[0]
    ncurves = offsets.shape[0] - 1
    point_curve = np.full(m, -1, dtype=np.int64)
    for c in range(ncurves):
        if closed[c] and offsets[c + 1] - offsets[c] >= 3:
            point_curve[offsets[c]:offsets[c + 1]] = c
    count = 0
    for e in range(m):
        if point_curve[e] < 0:
            continue
        for f in range(e + 1, m):
            if point_curve[f] < 0:
                continue
            gap = _pair_gap(x, offsets, point_curve[e], point_curve[f], e, f, distance,
                            arc_factor, split, merge)
            if gap >= 0.0:
                count = _add_pair(pairs, gaps, count, e, f, gap)
    return count


# ---------------------------------------------------------------------------------------
# Reconnection
# ---------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def _winding(xe, pts, start, end, qx, qy):
    """Winding number of the closed polygon ``xe[pts[start:end]]`` around the point q."""
    wn = 0
    n = end - start
    for a in range(n):
        p0 = pts[start + a]
        p1 = pts[start + (a + 1) % n]
        wn += edge_winding(xe[p0, 0], xe[p0, 1], xe[p1, 0], xe[p1, 1], qx, qy)
    return wn


@njit(cache=True, error_model="numpy")
def _signed_area(xe, pts, start, end):
    n = end - start
    s = 0.0
    for a in range(n):
        p0 = pts[start + a]
        p1 = pts[start + (a + 1) % n]
        s += xe[p0, 0] * xe[p1, 1] - xe[p1, 0] * xe[p0, 1]
    return 0.5 * s


@njit(cache=True, error_model="numpy")
def _find(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@njit(cache=True, error_model="numpy")
def reconnect(x: FloatArray, offsets: IntArray, closed: BoolArray, ids: IntArray,
              next_id: int, pairs: IntArray, gaps: FloatArray, count: int, min_points: int,
              min_area: float, split: bool, merge: bool, distance: float) -> tuple:
    """Reconnect the curves at the contacts found by :func:`find_contacts`; vanish small curves.

    Parameters
    ----------
    x, offsets, closed, ids : the state (M, 2), (C + 1,), (C,), (C,)
    next_id : int
        First unused curve id.
    pairs : int64 ndarray of shape (P, 2); gaps : ndarray of shape (P,); count : int
        Contacts as returned by :func:`find_contacts` (``min(count, P)`` are used).
    min_points : int; min_area : float
        Closed curves with fewer points or a smaller ``|area|`` vanish.
    split, merge : bool
        Use near contacts of a curve with itself / pairs of two curves (as in find_contacts).
    distance : float
        The contact distance of find_contacts: a near-contact exchange whose two new edges
        would be in contact with each other is skipped.

    Returns
    -------
    x, offsets, closed, ids : the new state (curves not involved keep their points, order
        and id; the children of an event take the place of its first parent)
    next_id : int
    kind : int64 (E,), one of EVENT_VANISH, EVENT_SPLIT, EVENT_MERGE, EVENT_CUT, EVENT_RECONNECT
    parent_offsets : int64 (E + 1,); parents : int64 ids
    child_offsets : int64 (E + 1,); children : int64 ids
    point : float64 (E, 2), contact point (NaN for a vanish without contact)

    Notes
    -----
    Each used contact exchanges the partners of its edges ``a -> b``, ``c -> d`` into
    ``a -> d``, ``c -> b`` (at a crossing through the crossing point P, kept only where
    the cycle on the other side is cut). If any pair crosses, only crossings are used in
    this call (the state is invalid; near contacts are taken up by the next call, on a valid
    state). Pairs are matched greedily (crossings first, then by the distance of the edge
    midpoints over the mean edge length), each edge at most once; the two edges on either
    side of a crossing edge are left for the next call, and a near-contact exchange whose
    new edges ``a -> d``, ``c -> b`` would be in contact with each other (very unequal edge
    lengths) is skipped, since the next call would undo it.

    The cycles of the successor map are the new curves. A cycle from an involved curve is
    kept if it has >= ``min_points`` points, ``|area| >= min_area``, a mean width
    ``2 |area| / L`` of at least ``distance`` times the mean edge length (thinner, its sides
    would be in contact: the slivers left between the fronts of a band), and if its
    orientation s agrees with the winding number W, at its points, of the curves not
    involved and of the cycles kept so far ((W, s) = (0, ccw) or (1, cw), majority of up to
    5 points); cycles are judged from the largest ``|area|`` down, since a cycle can only
    lie inside a larger one. Otherwise it is cut. Events group the involved curves (parents) with their kept
    cycles (children): 1 -> 0 vanish, 1 -> 1 cut (the child keeps the parent's id: the
    region did not change topology), 1 -> n split, n -> 1 merge, n -> m reconnect; children
    of the last three get new ids. A call where every contact was skipped returns the state
    unchanged and no event.
    """
    m = x.shape[0]
    ncurves = offsets.shape[0] - 1
    npairs = min(count, pairs.shape[0])
    cap = m + 2 * npairs
    pc = np.empty(cap, dtype=np.int64)
    prv = np.empty(m, dtype=np.int64)
    nxt = np.empty(cap, dtype=np.int64)
    xe = np.empty((cap, 2))
    xe[:m] = x
    mean_r = 0.0
    nr = 0
    for c in range(ncurves):
        o = offsets[c]
        n = offsets[c + 1] - o
        for i in range(n):
            g = o + i
            pc[g] = c
            nxt[g] = g + 1
            prv[g] = g - 1
        if n > 0:
            if closed[c]:
                nxt[o + n - 1] = o
                prv[o] = o + n - 1
            else:
                nxt[o + n - 1] = -1
                prv[o] = -1
        for i in range(1, n):
            mean_r += math.hypot(x[o + i, 0] - x[o + i - 1, 0], x[o + i, 1] - x[o + i - 1, 1])
            nr += 1
    mean_r = mean_r / nr if nr > 0 else 1.0
    eps = 1e-9 * mean_r

    # Order the usable pairs: crossings first, then near contacts by midpoint distance.
    key = np.full(max(npairs, 1), np.inf)
    for k in range(npairs):
        e = pairs[k, 0]
        f = pairs[k, 1]
        if e < 0 or f < 0 or e >= m or f >= m or e == f:
            continue
        ce = pc[e]
        cf = pc[f]
        if not closed[ce] or not closed[cf] or offsets[ce + 1] - offsets[ce] < 3 \
                or offsets[cf + 1] - offsets[cf] < 3:
            continue
        if ce == cf and gaps[k] > 0.0 and not split:
            continue
        if ce != cf and not merge:
            continue
        a = prv[e]
        c_ = prv[f]
        if a == f or c_ == e:
            continue
        if gaps[k] <= 0.0:
            key[k] = -1.0
        else:
            mx = 0.5 * (x[a, 0] + x[e, 0] - x[c_, 0] - x[f, 0])
            my = 0.5 * (x[a, 1] + x[e, 1] - x[c_, 1] - x[f, 1])
            h = 0.5 * (math.hypot(x[e, 0] - x[a, 0], x[e, 1] - x[a, 1])
                       + math.hypot(x[f, 0] - x[c_, 0], x[f, 1] - x[c_, 1]))
            key[k] = math.hypot(mx, my) / max(h, eps)
    # A crossing makes the state invalid: resolve crossings alone, and the near contacts in
    # the next call, on a valid state (mixing them lets a near-contact bridge cross an edge
    # left over from the crossing, and a merge/split cycle can follow).
    has_crossing = False
    for k in range(npairs):
        if key[k] == -1.0:
            has_crossing = True
    if has_crossing:
        for k in range(npairs):
            if key[k] > -1.0:
                key[k] = np.inf
    # Ties (crossings all have key -1) are broken by the pair (e, f), not by the order the
    # search found them in: a full search and a contact list give the same reconnection.
    canon = np.argsort(pairs[:npairs, 0] * m + pairs[:npairs, 1])
    order = canon[np.argsort(key[canon], kind="mergesort")]

    used = np.zeros(m, dtype=np.bool_)
    affected = np.zeros(ncurves, dtype=np.bool_)
    swap_curve = np.empty(max(npairs, 1), dtype=np.int64)
    swap_point = np.empty((max(npairs, 1), 2))
    swap_p1 = np.full(max(npairs, 1), -1, dtype=np.int64)
    swap_p2 = np.full(max(npairs, 1), -1, dtype=np.int64)
    nswap = 0
    nnew = m
    for kk in range(npairs):
        k = order[kk]
        if key[k] == np.inf:
            break
        e = pairs[k, 0]
        f = pairs[k, 1]
        if used[e] or used[f]:
            continue
        a = prv[e]
        c_ = prv[f]
        ax, ay, bx, by = x[a, 0], x[a, 1], x[e, 0], x[e, 1]
        cx, cy, dx, dy = x[c_, 0], x[c_, 1], x[f, 0], x[f, 1]
        if gaps[k] <= 0.0:
            # Crossing point P of a-b and c-d.
            den = (bx - ax) * (dy - cy) - (by - ay) * (dx - cx)
            if den != 0.0:
                t = ((cx - ax) * (dy - cy) - (cy - ay) * (dx - cx)) / den
                t = min(max(t, 0.0), 1.0)
                px = ax + t * (bx - ax)
                py = ay + t * (by - ay)
            else:
                px = 0.25 * (ax + bx + cx + dx)
                py = 0.25 * (ay + by + cy + dy)
            p1 = nnew
            p2 = nnew + 1
            nnew += 2
            xe[p1, 0] = px
            xe[p1, 1] = py
            xe[p2, 0] = px
            xe[p2, 1] = py
            pc[p1] = pc[a]
            pc[p2] = pc[c_]
            nxt[a] = p1
            nxt[p1] = f
            nxt[c_] = p2
            nxt[p2] = e
            swap_p1[nswap] = p1
            swap_p2[nswap] = p2
            swap_point[nswap, 0] = px
            swap_point[nswap, 1] = py
            # The edges next to a crossing are left for the next call.
            for g in (e, f):
                cg = pc[g]
                o = offsets[cg]
                n = offsets[cg + 1] - o
                for step in range(-2, 3):
                    used[o + (g - o + step) % n] = True
        else:
            # With very unequal edge lengths the two bridges a -> d and c -> b can be in
            # contact themselves; the next call would swap them back (a merge/split cycle).
            lad = math.hypot(dx - ax, dy - ay)
            lcb = math.hypot(bx - cx, by - cy)
            if _near_gap(ax, ay, dx, dy, cx, cy, bx, by, distance * min(lad, lcb)) >= 0.0:
                continue
            nxt[a] = f
            nxt[c_] = e
            # Contact point: midpoint of the closest points of the two edges.
            best = np.inf
            qx = 0.0
            qy = 0.0
            for side in range(4):
                if side == 0:
                    sx, sy, ux, uy, vx, vy = ax, ay, cx, cy, dx, dy
                elif side == 1:
                    sx, sy, ux, uy, vx, vy = bx, by, cx, cy, dx, dy
                elif side == 2:
                    sx, sy, ux, uy, vx, vy = cx, cy, ax, ay, bx, by
                else:
                    sx, sy, ux, uy, vx, vy = dx, dy, ax, ay, bx, by
                wx = vx - ux
                wy = vy - uy
                den = wx * wx + wy * wy
                t = 0.0 if den == 0.0 else min(max(((sx - ux) * wx + (sy - uy) * wy) / den,
                                                   0.0), 1.0)
                fx = ux + t * wx
                fy = uy + t * wy
                dd = (sx - fx) ** 2 + (sy - fy) ** 2
                if dd < best:
                    best = dd
                    qx = 0.5 * (sx + fx)
                    qy = 0.5 * (sy + fy)
            swap_point[nswap, 0] = qx
            swap_point[nswap, 1] = qy
        used[e] = True
        used[f] = True
        affected[pc[e]] = True
        affected[pc[f]] = True
        swap_curve[nswap] = pc[e]
        nswap += 1

    # Union of the curves joined by a swap.
    parent = np.arange(max(ncurves, 1))
    for c in range(ncurves):
        if not affected[c]:
            continue
        o = offsets[c]
        n = offsets[c + 1] - o
        for p in range(o, o + n):
            ra = _find(parent, c)
            rb = _find(parent, pc[nxt[p]])
            if ra != rb:
                parent[max(ra, rb)] = min(ra, rb)
    for p in range(m, nnew):
        ra = _find(parent, pc[p])
        rb = _find(parent, pc[nxt[p]])
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)

    # Candidate cycles: unaffected curves as they are, cycles of the successor map.
    cyc_start = np.empty(ncurves + nnew + 1, dtype=np.int64)
    cyc_pts = np.empty(nnew, dtype=np.int64)
    cyc_curve = np.empty(ncurves + nnew, dtype=np.int64)  # unaffected: curve; else -1 - root
    cyc_of = np.full(nnew, -1, dtype=np.int64)
    ncyc = 0
    fill = 0
    for c in range(ncurves):
        o = offsets[c]
        n = offsets[c + 1] - o
        if not affected[c]:
            cyc_start[ncyc] = fill
            for p in range(o, o + n):
                cyc_pts[fill] = p
                cyc_of[p] = ncyc
                fill += 1
            cyc_curve[ncyc] = c
            ncyc += 1
            continue
        for p in range(o, o + n):
            if cyc_of[p] >= 0:
                continue
            cyc_start[ncyc] = fill
            q = p
            last = -1
            guard = 0
            while cyc_of[q] < 0 and guard <= nnew:
                # A point on top of the previous one would make a zero-length edge: keep one
                # of the two, the original point rather than an inserted crossing point.
                if last < 0 or abs(xe[q, 0] - xe[last, 0]) > eps \
                        or abs(xe[q, 1] - xe[last, 1]) > eps:
                    cyc_pts[fill] = q
                    fill += 1
                    last = q
                elif q < m and last >= m:
                    cyc_pts[fill - 1] = q
                    last = q
                cyc_of[q] = ncyc
                q = nxt[q]
                guard += 1
            first = cyc_pts[cyc_start[ncyc]]
            if fill - cyc_start[ncyc] > 1 and abs(xe[first, 0] - xe[last, 0]) <= eps \
                    and abs(xe[first, 1] - xe[last, 1]) <= eps:
                fill -= 1
            cyc_curve[ncyc] = -1 - _find(parent, c)
            ncyc += 1
    cyc_start[ncyc] = fill

    # Size rule, then the orientation rule for cycles of involved curves.
    area = np.zeros(ncyc)
    keep = np.zeros(ncyc, dtype=np.bool_)
    is_closed = np.zeros(ncyc, dtype=np.bool_)
    for y in range(ncyc):
        s0 = cyc_start[y]
        s1 = cyc_start[y + 1]
        cc = cyc_curve[y]
        is_closed[y] = closed[cc] if cc >= 0 else True
        if not is_closed[y]:
            keep[y] = True
            continue
        area[y] = _signed_area(xe, cyc_pts, s0, s1)
        keep[y] = s1 - s0 >= min_points and abs(area[y]) >= min_area
        if keep[y] and cc < 0:
            # A new cycle thinner than the contact distance (mean width 2|A|/L below
            # distance times the mean edge length of the state) would be in contact with
            # itself at the next call; such slivers are left between the fronts of a band.
            perimeter = 0.0
            for a in range(s0, s1):
                p0 = cyc_pts[a]
                p1 = cyc_pts[a + 1] if a + 1 < s1 else cyc_pts[s0]
                perimeter += math.hypot(xe[p1, 0] - xe[p0, 0], xe[p1, 1] - xe[p0, 1])
            if 2.0 * abs(area[y]) < distance * mean_r * perimeter:
                keep[y] = False
    # Judge the cycles of involved curves from the largest |area| down, against the curves
    # not involved and the cycles already kept: a cycle can only lie inside a larger one, so
    # an invalid (e.g. doubly covered) cycle never decides about the ones around it.
    judged = np.zeros(ncyc, dtype=np.bool_)  # True once a cycle counts for the others
    for y in range(ncyc):
        judged[y] = cyc_curve[y] >= 0 and keep[y] and is_closed[y]
    order_y = np.argsort(-np.abs(area))
    for yy in range(ncyc):
        y = order_y[yy]
        if cyc_curve[y] >= 0 or not keep[y]:
            continue
        s0 = cyc_start[y]
        s1 = cyc_start[y + 1]
        # Majority over up to 5 original points spread along the cycle: robust if a crossing
        # is still left (its neighbours wait for the next call).
        votes_ok = 0
        votes = 0
        for t in range(5):
            a = s0 + (t * (s1 - s0)) // 5
            while a < s1 and cyc_pts[a] >= m:
                a += 1
            if a >= s1:
                continue
            q = cyc_pts[a]
            w = 0
            for z in range(ncyc):
                if z != y and judged[z]:
                    w += _winding(xe, cyc_pts, cyc_start[z], cyc_start[z + 1],
                                  xe[q, 0], xe[q, 1])
            votes += 1
            if (w == 0 and area[y] > 0.0) or (w == 1 and area[y] < 0.0):
                votes_ok += 1
        if 2 * votes_ok > votes:
            judged[y] = True
        else:
            keep[y] = False

    # A crossing point stays only in a kept cycle whose partner cycle was cut.
    drop = np.zeros(nnew, dtype=np.bool_)
    for s in range(nswap):
        p1 = swap_p1[s]
        if p1 < 0:
            continue
        p2 = swap_p2[s]
        y1 = cyc_of[p1]
        y2 = cyc_of[p2]
        if keep[y1] and keep[y2]:
            drop[p1] = True
            drop[p2] = True

    # Events per component (root curve), children in place of the first parent.
    out_n = 0
    out_c = 0
    for y in range(ncyc):
        if keep[y]:
            out_c += 1
            for a in range(cyc_start[y], cyc_start[y + 1]):
                if not drop[cyc_pts[a]]:
                    out_n += 1
    new_x = np.empty((out_n, 2))
    new_offsets = np.zeros(out_c + 1, dtype=np.int64)
    new_closed = np.empty(out_c, dtype=np.bool_)
    new_ids = np.empty(out_c, dtype=np.int64)
    ev_kind = np.empty(ncurves, dtype=np.int64)
    ev_pstart = np.zeros(ncurves + 1, dtype=np.int64)
    ev_parents = np.empty(ncurves, dtype=np.int64)
    ev_cstart = np.zeros(ncurves + 1, dtype=np.int64)
    ev_children = np.empty(ncyc, dtype=np.int64)
    ev_point = np.full((ncurves, 2), np.nan)
    nev = 0
    npar = 0
    nkid = 0
    c_out = 0
    p_out = 0
    done = np.zeros(max(ncurves, 1), dtype=np.bool_)
    for c in range(ncurves):
        if not affected[c]:
            y = cyc_of[offsets[c]] if offsets[c + 1] > offsets[c] else -1
            if y >= 0 and keep[y]:
                for a in range(cyc_start[y], cyc_start[y + 1]):
                    new_x[p_out] = xe[cyc_pts[a]]
                    p_out += 1
                new_closed[c_out] = closed[c]
                new_ids[c_out] = ids[c]
                c_out += 1
                new_offsets[c_out] = p_out
            else:
                ev_kind[nev] = EVENT_VANISH
                ev_parents[npar] = ids[c]
                npar += 1
                ev_pstart[nev + 1] = npar
                ev_cstart[nev + 1] = nkid
                nev += 1
            continue
        root = _find(parent, c)
        if done[root]:
            continue
        done[root] = True
        nparents = 0
        for d in range(c, ncurves):
            if affected[d] and _find(parent, d) == root:
                ev_parents[npar + nparents] = ids[d]
                nparents += 1
        nkids = 0
        for y in range(ncyc):
            if keep[y] and cyc_curve[y] == -1 - root:
                nkids += 1
        if nkids == 0:
            kind = EVENT_VANISH
        elif nparents == 1 and nkids == 1:
            kind = EVENT_CUT
        elif nparents == 1:
            kind = EVENT_SPLIT
        elif nkids == 1:
            kind = EVENT_MERGE
        else:
            kind = EVENT_RECONNECT
        for y in range(ncyc):
            if not keep[y] or cyc_curve[y] != -1 - root:
                continue
            for a in range(cyc_start[y], cyc_start[y + 1]):
                p = cyc_pts[a]
                if not drop[p]:
                    new_x[p_out] = xe[p]
                    p_out += 1
            new_closed[c_out] = True
            if kind == EVENT_CUT:
                new_ids[c_out] = ids[c]
            else:
                new_ids[c_out] = next_id
                next_id += 1
            ev_children[nkid] = new_ids[c_out]
            nkid += 1
            c_out += 1
            new_offsets[c_out] = p_out
        ev_kind[nev] = kind
        for s in range(nswap):
            if _find(parent, swap_curve[s]) == root:
                ev_point[nev, 0] = swap_point[s, 0]
                ev_point[nev, 1] = swap_point[s, 1]
                break
        npar += nparents
        ev_pstart[nev + 1] = npar
        ev_cstart[nev + 1] = nkid
        nev += 1
    return (new_x, new_offsets, new_closed, new_ids, next_id, ev_kind[:nev].copy(),
            ev_pstart[:nev + 1].copy(), ev_parents[:npar].copy(), ev_cstart[:nev + 1].copy(),
            ev_children[:nkid].copy(), ev_point[:nev].copy())


@njit(cache=True, error_model="numpy")
def count_small_curves(x: FloatArray, offsets: IntArray, closed: BoolArray, min_points: int,
                       min_area: float) -> int:
    """Number of closed curves with fewer than ``min_points`` points or ``|area| < min_area``."""
    ncurves = offsets.shape[0] - 1
    small = 0
    for c in range(ncurves):
        if not closed[c]:
            continue
        o = offsets[c]
        n = offsets[c + 1] - o
        if n < min_points:
            small += 1
            continue
        s = 0.0
        for i in range(n):
            j = o + i
            k = o + (i + 1) % n
            s += x[j, 0] * x[k, 1] - x[k, 0] * x[j, 1]
        if abs(0.5 * s) < min_area:
            small += 1
    return small


# ---------------------------------------------------------------------------------------
# Adaptive number of points
# ---------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def _target_points(length, longest, n, spacing, tolerance):
    """``(new point count, change?)`` of a closed curve of ``n`` points, length ``length``
    and longest edge ``longest``: a count off by more than the tolerance is set to
    ``round(L / spacing)``; an edge longer than ``MAX_EDGE_FACTOR spacing`` asks for a
    refinement (at least ``n`` points, the long edges cut into about r / spacing pieces)."""
    target = length / spacing
    if abs(n - target) > max(tolerance * target, 0.5):
        return max(round(target), 3), True
    if longest > MAX_EDGE_FACTOR * spacing:
        return max(n, round(target)), True
    return n, False


@njit(cache=True, error_model="numpy")
def _curve_length(x, o, n):
    """Length and longest edge of the closed curve ``x[o:o+n]``."""
    s = 0.0
    longest = 0.0
    for i in range(n):
        j = o + i
        k = o + (i + 1) % n
        r = math.hypot(x[k, 0] - x[j, 0], x[k, 1] - x[j, 1])
        s += r
        longest = max(longest, r)
    return s, longest


@njit(cache=True, error_model="numpy")
def count_resampling(x: FloatArray, offsets: IntArray, closed: BoolArray, spacing: float,
                     tolerance: float) -> int:
    """Number of closed curves :func:`resample` would change (0 if ``spacing`` is not > 0)."""
    if not spacing > 0.0:
        return 0
    ncurves = offsets.shape[0] - 1
    changed = 0
    for c in range(ncurves):
        o = offsets[c]
        n = offsets[c + 1] - o
        if closed[c] and n >= 3:
            length, longest = _curve_length(x, o, n)
            if _target_points(length, longest, n, spacing, tolerance)[1]:
                changed += 1
    return changed


@njit(cache=True, error_model="numpy")
def _cubic_point(x, o, n, i, frac, out, row):
    """Point at fraction ``frac`` of edge (i, i+1) on the cubic through points i-1..i+2.

    Lagrange interpolation in the chord-length parameter: knots ``-r(i-1,i), 0, r(i,i+1),
    r(i,i+1) + r(i+1,i+2)``; falls back to the chord if a knot interval vanishes.
    """
    im = o + (i - 1) % n
    i0 = o + i
    i1 = o + (i + 1) % n
    i2 = o + (i + 2) % n
    rm = math.hypot(x[i0, 0] - x[im, 0], x[i0, 1] - x[im, 1])
    r0 = math.hypot(x[i1, 0] - x[i0, 0], x[i1, 1] - x[i0, 1])
    r1 = math.hypot(x[i2, 0] - x[i1, 0], x[i2, 1] - x[i1, 1])
    if rm <= 1e-14 * r0 or r1 <= 1e-14 * r0:
        for d in range(2):
            out[row, d] = (1.0 - frac) * x[i0, d] + frac * x[i1, d]
        return
    t0 = -rm
    t1 = 0.0
    t2 = r0
    t3 = r0 + r1
    t = frac * r0
    l0 = (t - t1) * (t - t2) * (t - t3) / ((t0 - t1) * (t0 - t2) * (t0 - t3))
    l1 = (t - t0) * (t - t2) * (t - t3) / ((t1 - t0) * (t1 - t2) * (t1 - t3))
    l2 = (t - t0) * (t - t1) * (t - t3) / ((t2 - t0) * (t2 - t1) * (t2 - t3))
    l3 = (t - t0) * (t - t1) * (t - t2) / ((t3 - t0) * (t3 - t1) * (t3 - t2))
    for d in range(2):
        out[row, d] = l0 * x[im, d] + l1 * x[i0, d] + l2 * x[i1, d] + l3 * x[i2, d]


@njit(cache=True, error_model="numpy")
def _resample_curve(x, o, n, nt, length, out, row, write):
    """Resample the closed curve ``x[o:o+n]`` of length ``length`` towards ``nt`` points.

    Returns the number of points (written to ``out[row:]`` if ``write``); see :func:`resample`.
    """
    count = 0
    if nt >= n:
        s = 0.0
        for i in range(n):
            j = o + (i + 1) % n
            r = math.hypot(x[j, 0] - x[o + i, 0], x[j, 1] - x[o + i, 1])
            k0 = math.floor(s * nt / length + 0.5)
            s += r
            k1 = math.floor(s * nt / length + 0.5)
            pieces = max(int(k1 - k0), 1)
            if write:
                out[row + count] = x[o + i]
                for p in range(1, pieces):
                    _cubic_point(x, o, n, i, p / pieces, out, row + count + p)
            count += pieces
    else:
        # Arc length of the point before point 0, one turn earlier: S_{N-1} - L.
        s_prev = -math.hypot(x[o, 0] - x[o + n - 1, 0], x[o, 1] - x[o + n - 1, 1])
        s = 0.0
        for i in range(n):
            if i > 0:
                s += math.hypot(x[o + i, 0] - x[o + i - 1, 0], x[o + i, 1] - x[o + i - 1, 1])
            if math.floor(s * nt / length + 0.5) > math.floor(s_prev * nt / length + 0.5):
                if write:
                    out[row + count] = x[o + i]
                count += 1
            s_prev = s
    return count


@njit(cache=True, error_model="numpy")
def resample(x: FloatArray, offsets: IntArray, closed: BoolArray, spacing: float,
             tolerance: float) -> tuple[FloatArray, IntArray, int]:
    """Insert or remove points so that each closed curve has about L_c / spacing points.

    Parameters
    ----------
    x : ndarray of shape (M, 2); offsets : int64 (C + 1,); closed : bool (C,)
    spacing : float
        Target edge length; not > 0 (e.g. NaN) means: change nothing.
    tolerance : float
        A curve is resampled when ``|N_c - L_c / spacing| > max(tolerance L_c / spacing, 1/2)``,
        to ``N'_c = max(round(L_c / spacing), 3)`` points, or refined (``N'_c = max(N_c,
        round(L_c / spacing))``) when an edge is longer than ``MAX_EDGE_FACTOR spacing``.

    Returns
    -------
    x : ndarray of shape (M', 2); offsets : int64 (C + 1,); changed : int (curves changed)
        Curve order, ``closed`` and ids are unchanged. Open curves are copied unchanged.

    Notes
    -----
    Refinement (N' >= N): edge (i, i+1) of arc-length interval [S_i, S_{i+1}] is cut into
    ``n_i = floor(S_{i+1} N'/L + 1/2) - floor(S_i N'/L + 1/2)`` (at least 1) pieces by points
    on the chord-length cubic through points i-1, ..., i+2 (:func:`_cubic_point`); the old
    points stay, the new ones are O(h^4) from a smooth curve. Coarsening (N' < N): point i is
    kept iff ``floor(S_i N'/L + 1/2) > floor(S_{i-1} N'/L + 1/2)`` (with S_{-1} = S_{N-1} - L),
    so the kept points are old points (they do not move) about L/N' apart.
    """
    ncurves = offsets.shape[0] - 1
    new_offsets = np.zeros(ncurves + 1, dtype=np.int64)
    targets = np.empty(max(ncurves, 1), dtype=np.int64)
    lengths = np.zeros(max(ncurves, 1))
    dummy = np.empty((0, 2))
    changed = 0
    for c in range(ncurves):
        o = offsets[c]
        n = offsets[c + 1] - o
        nt = -1  # unchanged
        if spacing > 0.0 and closed[c] and n >= 3:
            lengths[c], longest = _curve_length(x, o, n)
            nn, change = _target_points(lengths[c], longest, n, spacing, tolerance)
            if change:
                nt = nn
        targets[c] = nt
        nn = n
        if nt >= 0:
            changed += 1
            nn = _resample_curve(x, o, n, nt, lengths[c], dummy, 0, False)
        new_offsets[c + 1] = new_offsets[c] + nn
    if changed == 0:
        return x.copy(), offsets.copy(), 0
    out = np.empty((new_offsets[ncurves], 2))
    for c in range(ncurves):
        o = offsets[c]
        n = offsets[c + 1] - o
        row = new_offsets[c]
        if targets[c] < 0:
            out[row:row + n] = x[o:o + n]
        else:
            _resample_curve(x, o, n, targets[c], lengths[c], out, row, True)
    return out, new_offsets, changed


# ---------------------------------------------------------------------------------------
# Python drivers (the rare path: array sizes change)
# ---------------------------------------------------------------------------------------

TopologyEvent = namedtuple("TopologyEvent", ["kind", "parents", "children", "point"])
TopologyEvent.__doc__ = """One event: kind (a word of EVENT_NAMES), parent ids, child ids (tuples), point (x1, x2) or None."""


def _events_from_arrays(kind, pstart, parents, cstart, children, point) -> list[TopologyEvent]:
    events = []
    for k in range(kind.shape[0]):
        pt = None if np.isnan(point[k, 0]) else (float(point[k, 0]), float(point[k, 1]))
        events.append(TopologyEvent(
            EVENT_NAMES[int(kind[k])],
            tuple(int(v) for v in parents[pstart[k]:pstart[k + 1]]),
            tuple(int(v) for v in children[cstart[k]:cstart[k + 1]]),
            pt,
        ))
    return events


def resolve_topology(x: FloatArray, offsets: IntArray, closed: BoolArray, ids: IntArray,
                     next_id: int, work: ContactWork, *, distance: float = DEFAULT_DISTANCE,
                     arc_factor: float = DEFAULT_ARC_FACTOR, split: bool = True,
                     merge: bool = True, min_points: int = DEFAULT_MIN_POINTS,
                     min_area: float | None = None, skin: float = DEFAULT_SKIN,
                     max_rounds: int = 8):
    """Detect and reconnect until no contact and no small curve is left (at most ``max_rounds``).

    Stops early when a round changes nothing (all contacts skipped, see :func:`reconnect`).

    Returns ``(x, offsets, closed, ids, next_id, events, work)``; ``work`` is reallocated if
    the state outgrew it. ``events`` is a list of :class:`TopologyEvent` in the order they
    happened. One round is one :func:`track_contacts` (pass the same ``work`` every step:
    it keeps the contact list) and, if needed, one :func:`reconnect`.
    """
    if min_area is None:
        min_area = default_min_area(x, offsets)
    events: list[TopologyEvent] = []
    for _ in range(max_rounds):
        if not contact_work_fits(work, x.shape[0], offsets.shape[0] - 1):
            work = make_contact_work(2 * x.shape[0], 2 * (offsets.shape[0] - 1),
                                     work.pairs.shape[0])
        count = track_contacts(x, offsets, closed, distance, arc_factor, split, merge, skin,
                               work)
        if count > work.pairs.shape[0]:
            work = make_contact_work(work.point_curve.shape[0], work.offsets_ref.shape[0] - 1,
                                     2 * count)
            count = track_contacts(x, offsets, closed, distance, arc_factor, split, merge,
                                   skin, work)
        if count == 0 and count_small_curves(x, offsets, closed, min_points, min_area) == 0:
            break
        out = reconnect(x, offsets, closed, ids, next_id, work.pairs, work.gaps, count,
                        min_points, min_area, split, merge, distance)
        x, offsets, closed, ids, next_id = out[:5]
        if out[5].shape[0] == 0:
            break  # every contact was skipped: nothing changed, another round would not help
        events.extend(_events_from_arrays(*out[5:]))
    return x, offsets, closed, ids, int(next_id), events, work


def update_topology(x: FloatArray, offsets: IntArray, closed: BoolArray, ids: IntArray,
                    next_id: int, work: ContactWork, *, spacing: float | None = None,
                    tolerance: float = DEFAULT_TOLERANCE, **options):
    """Resample (if ``spacing`` is set and needed), then :func:`resolve_topology`.

    ``options`` go to :func:`resolve_topology`. Returns the same tuple as it.
    """
    if spacing is not None and count_resampling(x, offsets, closed, spacing, tolerance) > 0:
        x, offsets, _ = resample(x, offsets, closed, spacing, tolerance)
    return resolve_topology(x, offsets, closed, ids, next_id, work, **options)


# ---------------------------------------------------------------------------------------
# Benchmark: python -m flow.topology --bench
# ---------------------------------------------------------------------------------------


def _bench_state(points: int, curves: int, rng: np.random.Generator):
    """``curves`` near-uniform circles (equal shares of ``points``) on a grid, 5 % apart."""
    side = math.ceil(math.sqrt(curves))
    per = points // curves
    xs = []
    for c in range(curves):
        cx = (c % side) * 2.1
        cy = (c // side) * 2.1
        th = 2 * np.pi * (np.arange(per) + 0.1 * rng.random(per)) / per
        rad = 1.0 + 0.01 * np.sin(5 * th + c)
        xs.append(np.column_stack((cx + rad * np.cos(th), cy + rad * np.sin(th))))
    x = np.ascontiguousarray(np.vstack(xs))
    offsets = np.arange(curves + 1, dtype=np.int64) * per
    closed = np.ones(curves, dtype=bool)
    return x, offsets, closed


def _cpu_time_per_call(fn, args, calls, repeat):
    """Best CPU time per call (thread time: the machine may be shared, wall time would
    count the waits)."""
    fn(*args)
    best = np.inf
    for _ in range(repeat):
        t0 = time.thread_time()
        for _ in range(calls):
            fn(*args)
        best = min(best, (time.thread_time() - t0) / calls)
    return best


def _moving_cost(fn, x, step, calls, repeat):
    """CPU time per call of ``fn(x)`` while ``x`` moves by ``step`` per call (the cost of
    moving, measured alone, is subtracted)."""
    y = x.copy()
    fn(y)
    best = np.inf
    for _ in range(repeat):
        y[:] = x
        t0 = time.thread_time()
        for _ in range(calls):
            y += step
            fn(y)
        t1 = time.thread_time()
        y[:] = x
        for _ in range(calls):
            y += step
        t2 = time.thread_time()
        best = min(best, ((t1 - t0) - (t2 - t1)) / calls)
    return best


def bench(sizes=((2000, 2), (100_000, 50)), repeat: int = 5) -> list[tuple[int, int, float, int]]:
    """Print and return ``(M, C, ns per point per call, candidate pairs)`` of :func:`find_contacts`.

    The states are near-uniform circles 5 % of a radius apart (no contact: the every-step
    case). :func:`track_contacts` is timed on the same states translated by 1e-3 h per call
    (the steps of the paper's scheme move the points far less) and by 0.2 h per call.
    Then the cost of the rare path at the first size: one merge, one swallowtail cut, one
    resampling. CPU times (the machine may be shared; wall time would count the waits).
    """
    rng = np.random.default_rng(1)
    rows = []
    for points, curves in sizes:
        x, offsets, closed = _bench_state(points, curves, rng)
        work = make_contact_work(x.shape[0], curves)
        args = (x, offsets, closed, DEFAULT_DISTANCE, DEFAULT_ARC_FACTOR, True, True, work)
        calls = max(3, 2_000_000 // x.shape[0])
        best = _cpu_time_per_call(find_contacts, args, calls, repeat)
        tested = count_candidates(x, offsets, closed, DEFAULT_DISTANCE, work)
        ns = best / x.shape[0] * 1e9
        rows.append((x.shape[0], curves, ns, tested))
        print(f"find_contacts   M = {x.shape[0]:7d}  C = {curves:3d}  {ns:6.1f} ns/point/call"
              f"  ({best * 1e3:.3f} ms/call, {tested / x.shape[0]:.2f} candidate pairs/point)")
        h = 2 * math.pi / (x.shape[0] // curves)
        direction = np.array([0.8, 0.6])  # a rigid translation: the shapes stay as they are
        for move in (1e-3, 0.2):
            work = make_contact_work(x.shape[0], curves)

            def track(y, work=work, offsets=offsets, closed=closed):
                track_contacts(y, offsets, closed, DEFAULT_DISTANCE, DEFAULT_ARC_FACTOR, True,
                               True, DEFAULT_SKIN, work)

            t = _moving_cost(track, x, move * h * direction, calls, repeat)
            lists = work.list_state[LS_BUILDS]
            print(f"track_contacts  M = {x.shape[0]:7d}  moving {move:g} h/call: "
                  f"{t / x.shape[0] * 1e9:6.1f} ns/point/call  ({lists} lists in "
                  f"{(repeat + 1) * calls} calls)")
    points = sizes[0][0]
    n = points // 2
    h = 2 * math.pi / n
    th = 2 * math.pi * np.arange(n) / n
    a = np.column_stack((np.cos(th), np.sin(th)))
    b = np.column_stack((2 + 0.3 * h - np.cos(th), -np.sin(th)))  # ccw, starting at the contact
    x = np.ascontiguousarray(np.vstack((a, b)))
    offsets = np.array([0, n, 2 * n], dtype=np.int64)
    closed = np.ones(2, dtype=bool)
    ids = np.array([0, 1], dtype=np.int64)
    work = make_contact_work(x.shape[0], 2)
    count = find_contacts(x, offsets, closed, DEFAULT_DISTANCE, DEFAULT_ARC_FACTOR, True, True,
                          work)
    min_area = default_min_area(x, offsets)
    args = (x, offsets, closed, ids, 2, work.pairs, work.gaps, count, DEFAULT_MIN_POINTS,
            min_area, True, True, DEFAULT_DISTANCE)
    t_merge = _cpu_time_per_call(reconnect, args, 20, repeat)
    # A swallowtail: one loop at the top of a circle (the curve runs past a crossing).
    loop = np.vstack((a[: n // 4], [[0.0, 1.0 + 2 * h], [0.05, 1.0 + h]], a[n // 4 - 3:]))
    xs = np.ascontiguousarray(loop)
    off_s = np.array([0, xs.shape[0]], dtype=np.int64)
    work_s = make_contact_work(xs.shape[0], 1)
    count_s = find_contacts(xs, off_s, closed[:1], DEFAULT_DISTANCE, DEFAULT_ARC_FACTOR, True,
                            True, work_s)
    args = (xs, off_s, closed[:1], ids[:1], 1, work_s.pairs, work_s.gaps, count_s,
            DEFAULT_MIN_POINTS, min_area, True, True, DEFAULT_DISTANCE)
    t_cut = _cpu_time_per_call(reconnect, args, 20, repeat)
    out = reconnect(*args)
    args = (x, offsets, closed, 0.5 * h, DEFAULT_TOLERANCE)
    t_resample = _cpu_time_per_call(resample, args, 20, repeat)
    print(f"reconnect      M = {x.shape[0]:7d}  merge of two circles ({count} contact pairs): "
          f"{t_merge * 1e6:.0f} us = {t_merge / x.shape[0] * 1e9:.0f} ns/point")
    print(f"reconnect      M = {xs.shape[0]:7d}  swallowtail cut ({count_s} pairs, "
          f"{EVENT_NAMES[int(out[5][0])] if out[5].shape[0] else 'no event'}): "
          f"{t_cut * 1e6:.0f} us = {t_cut / xs.shape[0] * 1e9:.0f} ns/point")
    print(f"resample       M = {x.shape[0]:7d}  -> {2 * x.shape[0]} points: "
          f"{t_resample * 1e6:.0f} us = {t_resample / x.shape[0] * 1e9:.0f} ns/point")
    return rows
