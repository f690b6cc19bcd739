"""The defaults that the case schema and the Python API share: one table.

:data:`flow.schema.SCHEMA` takes the defaults of these keys from :data:`DEFAULTS`, and the
library's signatures (:mod:`flow.laws`, :mod:`flow.tangential`) take theirs from the same
entries, so ``laws.geodesic(image, box)`` and a case file without ``velocity.smoothing``
smooth the same. The table imports nothing: every module can use it.
"""

from __future__ import annotations

#: ``section -> key -> default`` for the case keys that a library function also takes.
DEFAULTS: dict[str, dict[str, object]] = {
    "velocity": {
        "epsilon": 1e-3,
        "edge": "inverse-quadratic",
        "smoothing": 0.02,
        "edge_scale": 1.0,
        "F_max": 30.0,
        "F_min": -30.0,
    },
    "tangential": {
        "kind": "curvature-adjusted",
        "shape": "smoothed",
        "epsilon": 0.1,
        "p": 2.0 / 3.0,
        "kappa1": 100.0,
        "kappa2": 100.0,
    },
}

VELOCITY = DEFAULTS["velocity"]
TANGENTIAL = DEFAULTS["tangential"]
