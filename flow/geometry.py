"""Polygon geometry of Section 5, in NumPy.

Symbols (used throughout `flow`)
--------------------------------
x : ndarray of shape (N, 2)
    Vertices ``x_i``, counter-clockwise; the first vertex is not repeated.
r : ndarray of shape (N,)
    Edge lengths; edge ``i`` joins ``x[i-1]`` and ``x[i]`` (``x[-1] = x[N-1]``), as ``S_i``
    in Section 5.
r_dual : ndarray of shape (N,)
    ``r*_i = (r_i + r_{i+1}) / 2``, the length of the dual volume around vertex ``i``.
nu : ndarray of shape (N,)
    Tangent angle of edge ``i``, continuous around the curve: ``nu[0]`` in [0, 2 pi) and the
    total turning is 2 pi for a simple counter-clockwise polygon.
nu_dual : ndarray of shape (N,)
    ``nu*_i = (nu_i + nu_{i+1}) / 2`` at vertex ``i``.
k, k_dual : ndarray of shape (N,)
    Edge curvature ``k_i = (nu*_i - nu*_{i-1}) / r_i`` and vertex curvature
    ``k*_i = (k_i + k_{i+1}) / 2``.
beta, alpha, phi, omega, g
    Normal velocity (on edges), tangential velocity (at vertices), shape function,
    relaxation, local length ``g = N r*``.

These NumPy functions are the reference; the time loop uses the compiled
:func:`flow.kernels.polygon_geometry`, and the tests check that both agree.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from flow.errors import GeometryError

FloatArray = npt.NDArray[np.float64]


def compute_edge_lengths(x: FloatArray) -> FloatArray:
    """Edge lengths ``r_i = |x_i - x_{i-1}|``."""
    return np.hypot(*(x - np.roll(x, 1, axis=0)).T)


def compute_tangent_angles(x: FloatArray) -> tuple[FloatArray, float]:
    """Continuous edge tangent angles ``nu`` and the total turning ``nu_{N+1} - nu_1``."""
    d = x - np.roll(x, 1, axis=0)
    t = d / np.hypot(*d.T)[:, None]
    t_next = np.roll(t, -1, axis=0)
    turn = np.arctan2(t[:, 0] * t_next[:, 1] - t[:, 1] * t_next[:, 0],
                      np.sum(t * t_next, axis=1))
    nu0 = np.arctan2(t[0, 1], t[0, 0]) % (2 * np.pi)
    nu = nu0 + np.concatenate([[0.0], np.cumsum(turn[:-1])])
    return nu, float(nu[-1] + turn[-1] - nu[0])


def compute_total_turning(x: FloatArray) -> float:
    """The total turning ``nu_{N+1} - nu_1`` of :func:`compute_tangent_angles` alone: the sum
    of the turns between consecutive edges (``arctan2`` needs no unit tangents)."""
    d = x - np.roll(x, 1, axis=0)
    e = np.roll(d, -1, axis=0)
    return float(np.sum(np.arctan2(d[:, 0] * e[:, 1] - d[:, 1] * e[:, 0],
                                   d[:, 0] * e[:, 0] + d[:, 1] * e[:, 1])))


def compute_dual_angles(x: FloatArray) -> FloatArray:
    """``nu*_i = (nu_i + nu_{i+1}) / 2`` at the vertices."""
    nu, turning = compute_tangent_angles(x)
    return 0.5 * (nu + np.append(nu[1:], nu[0] + turning))


def compute_curvature(x: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Edge and vertex curvatures ``(k, k_dual)`` of Section 5."""
    nu, turning = compute_tangent_angles(x)
    nu_dual = 0.5 * (nu + np.append(nu[1:], nu[0] + turning))
    previous = np.concatenate([[nu_dual[-1] - turning], nu_dual[:-1]])
    k = (nu_dual - previous) / compute_edge_lengths(x)
    return k, 0.5 * (k + np.roll(k, -1))


def compute_vertex_normals(x: FloatArray) -> FloatArray:
    """Inward unit normals ``n*_i = (-sin nu*_i, cos nu*_i)`` at the vertices, shape (N, 2)."""
    nu_dual = compute_dual_angles(x)
    return np.stack([-np.sin(nu_dual), np.cos(nu_dual)], axis=1)


def compute_length(x: FloatArray) -> float:
    """Total length ``L = sum r_i``."""
    return float(compute_edge_lengths(x).sum())


def compute_area(x: FloatArray) -> float:
    """Signed enclosed area ``A = 1/2 sum det(x_{i-1}, x_i)`` (positive counter-clockwise)."""
    xp = np.roll(x, 1, axis=0)
    return 0.5 * float(np.sum(xp[:, 0] * x[:, 1] - x[:, 0] * xp[:, 1]))


def prepare_polygon(x0, *, check_intersection: bool = True) -> tuple[FloatArray, bool]:
    """Validate a closed polygon and orient it counter-clockwise.

    Parameters
    ----------
    x0 : array_like of shape (N, 2)
        Vertices; the first one must not be repeated at the end.

    Returns
    -------
    x : ndarray of shape (N, 2)
        A C-contiguous float64 copy, counter-clockwise, starting at the same vertex.
    was_counter_clockwise : bool
        False when the input was clockwise and has been reversed.

    Raises
    ------
    GeometryError
        Fewer than 3 points, non-finite coordinates, repeated vertices, zero area, or a
        self-intersection.
    """
    from flow.kernels import find_self_intersection

    x = np.array(x0, dtype=float, copy=True)
    if x.ndim != 2 or x.shape[1] != 2:
        raise GeometryError(f"the polygon must be an (N, 2) array of points, got shape {x.shape}")
    if x.shape[0] < 3:
        raise GeometryError(f"the polygon needs at least 3 points, got {x.shape[0]}")
    if not np.all(np.isfinite(x)):
        bad = int(np.argwhere(~np.isfinite(x))[0, 0])
        raise GeometryError(f"vertex {bad} is not finite: {x[bad].tolist()}")
    scale = float(np.max(np.abs(x - x.mean(axis=0)))) or 1.0
    r = compute_edge_lengths(x)
    if np.any(r <= 1e-12 * scale):
        i = int(np.argmin(r))
        raise GeometryError(f"vertices {(i - 1) % len(x)} and {i} coincide at {x[i].tolist()}: "
                            f"remove repeated points (do not repeat the first point at the end)")
    # A vertex repeated further along is a self-intersection (two edges touch there), which
    # the search below finds in O(N); without it, look for repeats by sorting.
    _, first = (np.unique(x, axis=0, return_index=True) if not check_intersection
                else (None, np.arange(x.shape[0])))
    if first.size != x.shape[0]:
        seen = set(first.tolist())
        dup = next(i for i in range(x.shape[0]) if i not in seen)
        raise GeometryError(f"vertex {dup} at {x[dup].tolist()} repeats an earlier vertex")
    area = compute_area(x)
    if abs(area) <= 1e-14 * scale * scale:
        raise GeometryError("the polygon encloses no area")
    ccw = area > 0
    if not ccw:
        x = np.ascontiguousarray(np.roll(x[::-1], 1, axis=0))
    if check_intersection:
        i, j = find_self_intersection(x)
        if i >= 0:
            n = x.shape[0]
            # Two edges that touch at a shared point: a vertex given twice.
            ends = {i: (i - 1) % n, j: (j - 1) % n}
            for a in (i, ends[i]):
                for b in (j, ends[j]):
                    if a != b and np.array_equal(x[a], x[b]):
                        dup = max(a, b)
                        if not ccw:  # report the index of the input, before reversing
                            dup = (n - dup) % n
                        raise GeometryError(f"vertex {dup} at {x[max(a, b)].tolist()} repeats "
                                            "an earlier vertex")
            raise GeometryError(f"the polygon self-intersects: edges {i} and {j} cross")
    return np.ascontiguousarray(x), bool(ccw)
