"""Compiled primitives of the Section 5 scheme (numba, ``cache=True``).

Everything here takes arrays and floats and fills preallocated arrays: no case
objects, no Python callbacks. The crossing search (:func:`find_intersection_of`) is the
one driver in Python: two compiled parts with NumPy's sort between them. Symbols follow :mod:`flow.geometry`: vertex ``i``
is ``x[i]``, edge ``i`` joins ``x[i-1]`` and ``x[i]`` (indices modulo N), vertex
``i`` sits between edges ``i`` and ``i+1``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

TWO_PI = 2.0 * math.pi


@njit(cache=True, error_model="numpy")
def polygon_geometry(x, r, tx, ty, nu, nu_dual, r_dual, k, k_dual):
    """Fill the Section 5 geometry of the closed polygon ``x`` (N, 2).

    Returns ``(length, area, total_turning, i_min)`` with ``i_min`` the shortest edge.

    Notes
    -----
    ``nu[0]`` in [0, 2 pi), ``nu[i+1] = nu[i] + atan2(det(t_i, t_i+1), t_i . t_i+1)``;
    the wrap-around angle ``nu_{N}`` of edge 0 is ``nu[0] + total_turning``.
    ``nu*_i = (nu_i + nu_{i+1}) / 2``, ``r*_i = (r_i + r_{i+1}) / 2``,
    ``k_i = (nu*_i - nu*_{i-1}) / r_i``, ``k*_i = (k_i + k_{i+1}) / 2``.
    """
    n = x.shape[0]
    length = 0.0
    area = 0.0
    i_min = 0
    for i in range(n):
        j = i - 1 if i > 0 else n - 1
        dx = x[i, 0] - x[j, 0]
        dy = x[i, 1] - x[j, 1]
        ri = math.sqrt(dx * dx + dy * dy)
        r[i] = ri
        tx[i] = dx / ri
        ty[i] = dy / ri
        length += ri
        area += x[j, 0] * x[i, 1] - x[i, 0] * x[j, 1]
        if ri < r[i_min]:
            i_min = i
    area *= 0.5
    a0 = math.atan2(ty[0], tx[0])
    if a0 < 0.0:
        a0 += TWO_PI
    nu[0] = a0
    for i in range(n - 1):
        det = tx[i] * ty[i + 1] - ty[i] * tx[i + 1]
        dot = tx[i] * tx[i + 1] + ty[i] * ty[i + 1]
        nu[i + 1] = nu[i] + math.atan2(det, dot)
    det = tx[n - 1] * ty[0] - ty[n - 1] * tx[0]
    dot = tx[n - 1] * tx[0] + ty[n - 1] * ty[0]
    nu_wrap = nu[n - 1] + math.atan2(det, dot)
    turning = nu_wrap - nu[0]
    for i in range(n - 1):
        nu_dual[i] = 0.5 * (nu[i] + nu[i + 1])
        r_dual[i] = 0.5 * (r[i] + r[i + 1])
    nu_dual[n - 1] = 0.5 * (nu[n - 1] + nu_wrap)
    r_dual[n - 1] = 0.5 * (r[n - 1] + r[0])
    # nu*_{-1} is vertex N-1 seen one turn earlier.
    k[0] = (nu_dual[0] - (nu_dual[n - 1] - turning)) / r[0]
    for i in range(1, n):
        k[i] = (nu_dual[i] - nu_dual[i - 1]) / r[i]
    for i in range(n - 1):
        k_dual[i] = 0.5 * (k[i] + k[i + 1])
    k_dual[n - 1] = 0.5 * (k[n - 1] + k[0])
    return length, area, turning, i_min


@njit(cache=True, error_model="numpy")
def solve_cyclic_tridiagonal(lower, diag, upper, rhs1, rhs2, out1, out2, work_c, work_z):
    """Solve the periodic tridiagonal system for two right-hand sides in O(N).

    Row ``i`` reads ``lower[i] y[i-1] + diag[i] y[i] + upper[i] y[i+1] = rhs[i]`` with
    indices modulo N. Returns the smallest pivot modulus (0 means singular).

    Notes
    -----
    Sherman-Morrison: the periodic closure adds the two corner entries
    ``lower[0]`` and ``upper[N-1]``, written as a rank-one correction ``u v^T`` of a
    plain tridiagonal matrix that Thomas' algorithm solves.
    """
    n = diag.shape[0]
    corner_top = lower[0]  # A[0, N-1]
    corner_bottom = upper[n - 1]  # A[N-1, 0]
    gamma = -diag[0]
    # Forward sweep on the modified matrix, for rhs1, rhs2 and u = (gamma, 0, ..., 0, corner_bottom).
    b0 = diag[0] - gamma
    min_pivot = abs(b0)
    work_c[0] = upper[0] / b0
    out1[0] = rhs1[0] / b0
    out2[0] = rhs2[0] / b0
    work_z[0] = gamma / b0
    for i in range(1, n):
        bi = diag[i]
        if i == n - 1:
            bi -= corner_bottom * corner_top / gamma
        m = bi - lower[i] * work_c[i - 1]
        if abs(m) < min_pivot:
            min_pivot = abs(m)
        work_c[i] = upper[i] / m
        out1[i] = (rhs1[i] - lower[i] * out1[i - 1]) / m
        out2[i] = (rhs2[i] - lower[i] * out2[i - 1]) / m
        ui = corner_bottom if i == n - 1 else 0.0
        work_z[i] = (ui - lower[i] * work_z[i - 1]) / m
    for i in range(n - 2, -1, -1):
        out1[i] -= work_c[i] * out1[i + 1]
        out2[i] -= work_c[i] * out2[i + 1]
        work_z[i] -= work_c[i] * work_z[i + 1]
    denom = 1.0 + work_z[0] + corner_top * work_z[n - 1] / gamma
    f1 = (out1[0] + corner_top * out1[n - 1] / gamma) / denom
    f2 = (out2[0] + corner_top * out2[n - 1] / gamma) / denom
    for i in range(n):
        out1[i] -= f1 * work_z[i]
        out2[i] -= f2 * work_z[i]
    return min_pivot


@njit(cache=True, error_model="numpy")
def factor_tridiagonal(lower, diag, upper, first, last, work_c, work_m):
    """Thomas' forward elimination of the rows ``first..last`` of a plain tridiagonal matrix.

    Row ``i`` reads ``lower[i] y[i-1] + diag[i] y[i] + upper[i] y[i+1]``; ``lower[first]``
    and ``upper[last]`` are outside the block and ignored. Fills ``work_m[i]`` (the pivots)
    and ``work_c[i] = upper[i] / work_m[i]`` for :func:`solve_factored`; returns the
    smallest pivot modulus (0 means singular).
    """
    m = diag[first]
    work_m[first] = m
    min_pivot = abs(m)
    work_c[first] = upper[first] / m
    for i in range(first + 1, last + 1):
        m = diag[i] - lower[i] * work_c[i - 1]
        work_m[i] = m
        if abs(m) < min_pivot:
            min_pivot = abs(m)
        work_c[i] = upper[i] / m
    return min_pivot


@njit(cache=True, error_model="numpy")
def solve_factored(lower, work_c, work_m, first, last, rhs, out):
    """Solve rows ``first..last`` factored by :func:`factor_tridiagonal` for ``rhs``, into ``out``.
    """
    out[first] = rhs[first] / work_m[first]
    for i in range(first + 1, last + 1):
        out[i] = (rhs[i] - lower[i] * out[i - 1]) / work_m[i]
    for i in range(last - 1, first - 1, -1):
        out[i] -= work_c[i] * out[i + 1]


@njit(cache=True, error_model="numpy")
def polyline_geometry(x, r, tx, ty, nu):
    """Edges of the open polyline ``x`` (n, 2): edge ``i = 1..n-1`` joins ``x[i-1]`` and ``x[i]``.

    Fills ``r``, ``tx``, ``ty`` and ``nu`` at ``1..n-1`` (entry 0, no edge, is set to 0) and
    returns ``(length, area, i_min)``: the length, the signed area of the polygon the
    polyline closes with its chord ``x[n-1] -> x[0]``, and the shortest edge.

    Notes
    -----
    ``nu[1]`` in [0, 2 pi), ``nu[i+1] = nu[i] + atan2(det(t_i, t_i+1), t_i . t_i+1)``.
    """
    n = x.shape[0]
    r[0] = 0.0
    tx[0] = 0.0
    ty[0] = 0.0
    nu[0] = 0.0
    length = 0.0
    area = x[n - 1, 0] * x[0, 1] - x[0, 0] * x[n - 1, 1]
    i_min = 1
    for i in range(1, n):
        dx = x[i, 0] - x[i - 1, 0]
        dy = x[i, 1] - x[i - 1, 1]
        ri = math.sqrt(dx * dx + dy * dy)
        r[i] = ri
        tx[i] = dx / ri
        ty[i] = dy / ri
        length += ri
        area += x[i - 1, 0] * x[i, 1] - x[i, 0] * x[i - 1, 1]
        if ri < r[i_min]:
            i_min = i
    a0 = math.atan2(ty[1], tx[1])
    if a0 < 0.0:
        a0 += TWO_PI
    nu[1] = a0
    for i in range(1, n - 1):
        det = tx[i] * ty[i + 1] - ty[i] * tx[i + 1]
        dot = tx[i] * tx[i + 1] + ty[i] * ty[i + 1]
        nu[i + 1] = nu[i] + math.atan2(det, dot)
    return length, 0.5 * area, i_min


@njit(cache=True, error_model="numpy")
def _start(offsets, curve_of, i):
    """The global index of the point before edge ``i``'s end point (edge i joins it and x[i])."""
    c = curve_of[i]
    return i - 1 if i > offsets[c] else offsets[c + 1] - 1


@njit(cache=True, error_model="numpy")
def _edges_cross(x, ia, i, jb, j):
    """True if the segments ``x[ia]-x[i]`` and ``x[jb]-x[j]`` touch or cross."""
    ax0, ay0, ax1, ay1 = x[ia, 0], x[ia, 1], x[i, 0], x[i, 1]
    bx0, by0, bx1, by1 = x[jb, 0], x[jb, 1], x[j, 0], x[j, 1]
    if max(bx0, bx1) < min(ax0, ax1) or min(bx0, bx1) > max(ax0, ax1):
        return False
    if max(by0, by1) < min(ay0, ay1) or min(by0, by1) > max(ay0, ay1):
        return False
    d1 = (bx1 - bx0) * (ay0 - by0) - (by1 - by0) * (ax0 - bx0)
    d2 = (bx1 - bx0) * (ay1 - by0) - (by1 - by0) * (ax1 - bx0)
    d3 = (ax1 - ax0) * (by0 - ay0) - (ay1 - ay0) * (bx0 - ax0)
    d4 = (ax1 - ax0) * (by1 - ay0) - (ay1 - ay0) * (bx1 - ax0)
    # Collinear overlapping edges have d1 = d2 = 0 and overlapping boxes: they touch.
    return (((d1 > 0.0) != (d2 > 0.0) or d1 == 0.0 or d2 == 0.0)
            and ((d3 > 0.0) != (d4 > 0.0) or d3 == 0.0 or d4 == 0.0))


@njit(cache=True, error_model="numpy")
def _adjacent(offsets, curve_of, closed, i, j):
    """Edges ``i`` and ``j`` of one curve that share a vertex (across the seam if closed)."""
    c = curve_of[i]
    if curve_of[j] != c:
        return False
    first, last = offsets[c], offsets[c + 1] - 1
    return (j == i + 1 or i == j + 1 or (closed[c] and ((i == first and j == last)
                                                        or (j == first and i == last))))


@njit(cache=True, error_model="numpy")
def _no_edge(offsets, curve_of, closed, i):
    """True for the first point of an open curve: no edge ends there."""
    c = curve_of[i]
    return not closed[c] and i == offsets[c]


@njit(cache=True, error_model="numpy")
def _curve_of(offsets):
    curve_of = np.empty(offsets[-1], dtype=np.int64)
    for c in range(offsets.size - 1):
        for i in range(offsets[c], offsets[c + 1]):
            curve_of[i] = c
    return curve_of


@njit(cache=True, error_model="numpy")
def find_intersection_brute(x, offsets):
    """:func:`find_intersection` by testing all pairs, O(M^2): the reference for tests."""
    return find_intersection_brute_of(x, offsets, np.ones(offsets.size - 1, dtype=np.bool_))


@njit(cache=True, error_model="numpy")
def find_intersection_brute_of(x, offsets, closed):
    """:func:`find_intersection_of` by testing all pairs, O(M^2)."""
    m = x.shape[0]
    curve_of = _curve_of(offsets)
    for i in range(m):
        if _no_edge(offsets, curve_of, closed, i):
            continue
        for j in range(i + 1, m):
            if (not _no_edge(offsets, curve_of, closed, j)
                    and not _adjacent(offsets, curve_of, closed, i, j) and _edges_cross(
                        x, _start(offsets, curve_of, i), i, _start(offsets, curve_of, j), j)):
                return i, j
    return -1, -1


def find_intersection(x, offsets):
    """Return ``(i, j)``, ``i < j``, of two edges that touch or cross, or ``(-1, -1)``.

    ``x`` (M, 2) holds closed curves, curve ``c`` the points ``offsets[c]:offsets[c+1]``;
    global edge ``i`` joins ``x[i]`` and the point before it on its curve (cyclically).
    Edges of one curve that share a vertex are not a crossing; edges of two curves are
    tested always. Each edge is entered in the cells of a uniform grid (cell size about
    twice the mean edge length) that its bounding box covers, and only edges sharing a cell
    are tested: O(M log M) for curves with comparable edge lengths, where the all-pairs
    test costs O(M^2) (seconds at M = 10^5). The smallest such pair is returned.
    """
    return find_intersection_of(x, offsets, np.ones(len(offsets) - 1, dtype=np.bool_))


def find_intersection_of(x, offsets, closed):
    """:func:`find_intersection` of closed and open curves (``closed`` (C,) bool).

    An open curve has the edges ``offsets[c] + 1 .. offsets[c + 1] - 1``: no edge ends at
    its first point, and its first and last edges are not adjacent.

    The entries (cell, edge) are built and scanned in compiled code and sorted by NumPy in
    between, as one int64 ``cell << bits | edge`` each where that fits: NumPy's sort is
    vectorized (about 6x as fast as numba's, and the cells' edges come out consecutive in
    memory for the scan). The pair found does not depend on the order of the entries.
    """
    x = np.asarray(x)
    offsets = np.asarray(offsets, dtype=np.int64)
    closed = np.asarray(closed, dtype=np.bool_)
    m = x.shape[0]
    if m < 64:
        return find_intersection_brute_of(x, offsets, closed)
    curve_of = _curve_of(offsets)
    keys, edges, cells = _grid_entries(x, offsets, closed, curve_of)
    i, j = _scan_cells(x, offsets, closed, curve_of, *_sort_entries(keys, edges, cells, m))
    return int(i), int(j)


def _sort_entries(keys, edges, cells, m, room=62):
    """The entries ``(keys, edges)`` (edges ascending) sorted by key, then by edge.

    Packed as ``key << bits | edge`` when ``cells`` cell numbers and ``m`` edge numbers fit
    in ``room`` bits (for one curve of up to ~2e6 points always: its grid has at most
    ~(M/2)^2 cells; curves far apart can need more), else sorted by key with a stable
    argsort: the same arrays.
    """
    bits = max(1, int(m - 1).bit_length())
    if cells < 1 << max(0, room - bits):
        packed = (keys << bits) | edges
        packed.sort()
        return packed >> bits, packed & ((1 << bits) - 1)
    order = np.argsort(keys, kind="stable")
    return keys[order], edges[order]


@njit(cache=True, error_model="numpy")
def _grid_entries(x, offsets, closed, curve_of):
    """The (cell key, edge) entries of :func:`find_intersection_of`, and the number of cells.

    Cells of about two mean edge lengths; only the occupied ones exist: each edge is
    entered, once per cell its bounding box covers, as a (cell key, edge) entry, and the
    entries are then sorted by key, so that the edges of a cell are consecutive. Memory and
    time grow with the number of entries (about M), not with the area of the bounding box.
    """
    m = x.shape[0]
    x1min, x1max, x2min, x2max = x[0, 0], x[0, 0], x[0, 1], x[0, 1]
    length = 0.0
    for i in range(m):
        x1min = min(x1min, x[i, 0])
        x1max = max(x1max, x[i, 0])
        x2min = min(x2min, x[i, 1])
        x2max = max(x2max, x[i, 1])
        if _no_edge(offsets, curve_of, closed, i):
            continue
        j = _start(offsets, curve_of, i)
        d1, d2 = x[i, 0] - x[j, 0], x[i, 1] - x[j, 1]
        length += math.sqrt(d1 * d1 + d2 * d2)
    h = 2.0 * length / m
    lo1 = np.empty(m, dtype=np.int64)
    hi1 = np.empty(m, dtype=np.int64)
    lo2 = np.empty(m, dtype=np.int64)
    hi2 = np.empty(m, dtype=np.int64)
    while True:
        # Cell numbers by one multiplication: monotone in the coordinate, so the cells of
        # two edges that cross both hold the crossing point's.
        per = 1.0 / h
        g1 = int((x1max - x1min) * per) + 1
        g2 = int((x2max - x2min) * per) + 1
        total = 0
        for i in range(m):
            if _no_edge(offsets, curve_of, closed, i):
                # No edge: in no cell.
                lo1[i], hi1[i], lo2[i], hi2[i] = 0, -1, 0, -1
                continue
            j = _start(offsets, curve_of, i)
            lo1[i] = min(int((min(x[i, 0], x[j, 0]) - x1min) * per), g1 - 1)
            hi1[i] = min(int((max(x[i, 0], x[j, 0]) - x1min) * per), g1 - 1)
            lo2[i] = min(int((min(x[i, 1], x[j, 1]) - x2min) * per), g2 - 1)
            hi2[i] = min(int((max(x[i, 1], x[j, 1]) - x2min) * per), g2 - 1)
            total += (hi1[i] - lo1[i] + 1) * (hi2[i] - lo2[i] + 1)
        # A few long edges would cover many small cells: coarser cells then.
        if total <= 8 * m or g1 * g2 <= m:
            break
        h *= 2.0
    keys = np.empty(total, dtype=np.int64)
    edges = np.empty(total, dtype=np.int64)
    k = 0
    for i in range(m):
        for c1 in range(lo1[i], hi1[i] + 1):
            for c2 in range(lo2[i], hi2[i] + 1):
                keys[k] = c2 * g1 + c1
                edges[k] = i
                k += 1
    return keys, edges, g1 * g2


@njit(cache=True, error_model="numpy")
def _scan_cells(x, offsets, closed, curve_of, keys, edges):
    """The smallest pair of crossing edges that share a cell.

    The entries are sorted by key and, within a cell, by edge (:func:`_sort_entries`): a
    pair ``(edges[a], edges[b])``, ``a < b``, has its smaller edge first, so that the scan
    of a cell stops where no pair can be smaller than the best one found (curves of long
    crossing edges, where a cell holds many, take time linear in their entries then).
    """
    total = keys.size
    best_i, best_j = -1, -1
    start = 0
    while start < total:
        stop = start + 1
        key = keys[start]
        while stop < total and keys[stop] == key:
            stop += 1
        for a in range(start, stop):
            i = edges[a]
            if best_i >= 0 and i > best_i:
                break
            for b in range(a + 1, stop):
                j = edges[b]
                if best_i >= 0 and i == best_i and j >= best_j:
                    break
                if _adjacent(offsets, curve_of, closed, i, j):
                    continue
                if _edges_cross(x, _start(offsets, curve_of, i), i,
                                _start(offsets, curve_of, j), j):
                    best_i, best_j = i, j
                    break  # the next pairs of edge i have larger partners
        start = stop
    return best_i, best_j


def find_self_intersection(x):
    """:func:`find_intersection` of the one closed polygon ``x`` (N, 2)."""
    return find_intersection(x, np.array([0, x.shape[0]], dtype=np.int64))


@njit(cache=True, error_model="numpy")
def find_self_intersection_brute(x):
    """:func:`find_intersection_brute` of the one closed polygon ``x`` (N, 2)."""
    return find_intersection_brute(x, np.array([0, x.shape[0]], dtype=np.int64))


@njit(cache=True, error_model="numpy")
def winding_number(x, p1, p2):
    """The winding number of the closed polygon ``x`` (N, 2) around the point ``(p1, p2)``.

    Sunday's crossing rule: +1 for an upward edge with the point on its left, -1 for a
    downward edge with the point on its right (a point on the boundary counts either way).
    """
    n = x.shape[0]
    w = 0
    for i in range(n):
        j = i - 1 if i > 0 else n - 1
        w += edge_winding(x[j, 0], x[j, 1], x[i, 0], x[i, 1], p1, p2)
    return w


@njit(cache=True, error_model="numpy")
def edge_winding(a1, a2, b1, b2, p1, p2):
    """The edge ``a -> b``'s part of a winding number around ``(p1, p2)``: +1, -1 or 0.

    Sunday's crossing rule (:func:`winding_number`): +1 if the edge crosses the point's
    level upward with the point on its left, -1 downward with the point on its right.
    """
    side = (b1 - a1) * (p2 - a2) - (p1 - a1) * (b2 - a2)
    if a2 <= p2:
        if b2 > p2 and side > 0.0:
            return 1
    elif b2 <= p2 and side < 0.0:
        return -1
    return 0


@njit(cache=True, error_model="numpy")
def sample_image(img, box, channel, x1, x2):
    """Bilinear sample of ``img[channel]`` (ny, nx) on the rectangle ``box`` = (x1min, x1max, x2min, x2max).

    Pixel centres sit at ``x1min + (j + 1/2) h1``; row 0 is the top (largest x2), as in an image
    file. Outside the rectangle the nearest border value is used.
    """
    ny = img.shape[1]
    nx = img.shape[2]
    fx = (x1 - box[0]) / (box[1] - box[0]) * nx - 0.5
    fy = (box[3] - x2) / (box[3] - box[2]) * ny - 0.5
    if fx < 0.0:
        fx = 0.0
    elif fx > nx - 1.0:
        fx = nx - 1.0
    if fy < 0.0:
        fy = 0.0
    elif fy > ny - 1.0:
        fy = ny - 1.0
    j0 = int(fx)
    i0 = int(fy)
    if j0 > nx - 2:
        j0 = max(nx - 2, 0)
    if i0 > ny - 2:
        i0 = max(ny - 2, 0)
    j1 = min(j0 + 1, nx - 1)
    i1 = min(i0 + 1, ny - 1)
    sx = fx - j0
    sy = fy - i0
    v00 = img[channel, i0, j0]
    v01 = img[channel, i0, j1]
    v10 = img[channel, i1, j0]
    v11 = img[channel, i1, j1]
    return (1.0 - sy) * ((1.0 - sx) * v00 + sx * v01) + sy * ((1.0 - sx) * v10 + sx * v11)

