"""The buffers of the contact search of :mod:`flow.topology`, and its default vanishing area.

Plain NumPy: a run without topological changes passes an empty :class:`ContactWork` to the
compiled loop without importing :mod:`flow.topology` and its compiled functions.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

DEFAULT_MAX_PAIRS = 4096
# Hash buckets per point (rounded up to a power of two): fewer buckets, more collisions
# (2: 1.5 x slower at M = 2000).
GRID_TABLE_FACTOR = 4
# Listed pairs per point that the contact list of flow.topology.track_contacts() can hold.
LIST_FACTOR = 4
# Slots of ContactWork.list_state (int64) and ContactWork.list_param (float64).
LS_COUNT, LS_VALID, LS_POINTS, LS_CURVES, LS_OVERFLOW, LS_MERGE, LS_BUILDS = range(7)
LS_CALLS, LS_PLAIN, LS_BACKOFF = 7, 8, 9
LP_DISTANCE, LP_SKIN, LP_REACH, LP_ARC = range(4)

ContactWork = namedtuple(
    "ContactWork",
    ["edge_box", "home", "point_curve", "edge_hash", "bucket", "sorted_edge", "sorted_key",
     "cells", "pairs", "gaps", "x_ref", "offsets_ref", "closed_ref", "list_pairs",
     "list_state", "list_param", "sharp", "curve_window", "chunk_box", "chunk_span"],
)
ContactWork.__doc__ = """Preallocated buffers of the contact search (see :func:`make_contact_work`).

Grid: edge_box : float64 (M_cap, 5), per edge its inflated box (xmin, xmax, ymin, ymax) and
length; home : int32 (M_cap, 2), grid cell of each edge; point_curve : int32 (M_cap,);
edge_hash, sorted_edge, sorted_key : int32 (M_cap,); bucket : int32 (T + 1,), T a power of
two; cells : int64 (5, 3), scratch. int32 halves the memory the search streams through
(M must stay below 2^31).
Output: pairs : int64 (P, 2), the contact edges (e < f, global edge indices); gaps : float64
(P,), their distance (0 for a crossing).
Contact list of :func:`flow.topology.track_contacts`: x_ref : float64 (M_cap, 2), the points at the last
rebuild; offsets_ref : int64 (C_cap + 1,); closed_ref : bool (C_cap,); list_pairs : int32
(LIST_FACTOR M_cap, 4), edges e < f and their curves; list_state : int64 (10,) and
list_param : float64 (4,), slots LS_* and LP_*; curve_window : int32 (C_cap,), each
curve's window W; sharp : uint8 (M_cap,), per point 1 where the curve turns by more than
its window allows (scratch of ``flow.topology._local_contacts``); chunk_box : float64 (M_cap, 4) and
chunk_span : int32 (M_cap, 3), the runs of edges of ``flow.topology._list_pairs`` (box; curve, first
and end edge).
"""


def make_contact_work(points: int, curves: int, max_pairs: int = DEFAULT_MAX_PAIRS) -> ContactWork:
    """Allocate the buffers of the contact search for up to ``points`` points and ``curves`` curves.

    The hash table has ``T = 2^k >= GRID_TABLE_FACTOR points`` buckets (one entry per edge).
    """
    points = max(int(points), 1)
    curves = max(int(curves), 1)
    table = 1 << max(int(GRID_TABLE_FACTOR * points - 1).bit_length(), 4)
    return ContactWork(
        edge_box=np.zeros((points, 5)),
        home=np.zeros((points, 2), dtype=np.int32),
        point_curve=np.zeros(points, dtype=np.int32),
        edge_hash=np.zeros(points, dtype=np.int32),
        bucket=np.zeros(table + 1, dtype=np.int32),
        sorted_edge=np.zeros(points, dtype=np.int32),
        sorted_key=np.zeros(points, dtype=np.int32),
        cells=np.zeros((5, 3), dtype=np.int64),
        pairs=np.zeros((max(int(max_pairs), 1), 2), dtype=np.int64),
        gaps=np.zeros(max(int(max_pairs), 1)),
        x_ref=np.zeros((points, 2)),
        offsets_ref=np.zeros(curves + 1, dtype=np.int64),
        closed_ref=np.zeros(curves, dtype=np.bool_),
        list_pairs=np.zeros((LIST_FACTOR * points, 4), dtype=np.int32),
        list_state=np.zeros(10, dtype=np.int64),
        list_param=np.zeros(4),
        sharp=np.zeros(points, dtype=np.uint8),
        curve_window=np.zeros(curves, dtype=np.int32),
        chunk_box=np.zeros((points, 4)),
        chunk_span=np.zeros((points, 3), dtype=np.int32),
    )


def default_min_area(x: FloatArray, offsets: IntArray) -> float:
    """Half the square of the mean edge length: smaller closed curves vanish."""
    d = np.diff(x, axis=0)
    r = np.hypot(d[:, 0], d[:, 1])
    inner = np.ones(r.shape[0], dtype=bool)
    inner[offsets[1:-1] - 1] = False  # steps from one curve to the next are not edges
    h = float(np.mean(r[inner])) if inner.any() else 0.0
    return 0.5 * h * h


