"""Length, area, min/max edge length and time step of a run against time, from ``history.csv``.

Where the law has an exact area law it is drawn beside the computed area: for beta = k
(``velocity.law: curvature`` in the run's resolved case, ``run.json``) a closed embedded curve
loses area at the rate dA/dt = -2 pi, so A(t) = A0 - 2 pi t::

    python postprocess/history_plot.py CASE_DIR                 # CASE_DIR/output/history.png
    python postprocess/history_plot.py CASE_DIR --out history.svg --size 1000x800

Reuse in your own matplotlib script::

    import sys; sys.path.insert(0, "postprocess")
    from history_plot import exact_area, history_figure
    from flow import read_history
    import matplotlib.pyplot as plt

    h = read_history("cases/fig4a-curvature-left/output/history.csv")
    plt.plot(h["time"], h["area"] - exact_area("curvature", h["area"][0], h["time"]))
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

if __package__:
    from . import _common as common
else:
    import _common as common

#: Laws with an exact area rate dA/dt (for closed embedded curves): name -> rate.
AREA_RATES = {"curvature": -2.0 * math.pi}


def area_rate(record: dict[str, Any]) -> float | None:
    """dA/dt of the run's law if it is exact (``run.json``'s ``case.velocity.law``), else None."""
    velocity = (record.get("case") or {}).get("velocity") or {}
    return AREA_RATES.get(velocity.get("law"))


def exact_area(law: str, area0: float, t: np.ndarray) -> np.ndarray | None:
    """A0 + (dA/dt) t for a law in :data:`AREA_RATES`, else None."""
    rate = AREA_RATES.get(law)
    return None if rate is None else area0 + rate * np.asarray(t, dtype=np.float64)


def history_figure(case, *, size=(1200, 900), dpi: float = common.DEFAULT_DPI,
                   title: str | None = None):
    """Four panels: length, area (with the exact law), edge lengths, time step.

    Returns
    -------
    fig, axes : matplotlib Figure and ``{"length", "area", "edges", "dt": ax}``
    """
    from flow import read_history

    out_dir = common.output_dir(case)
    h = read_history(out_dir / "history.csv")
    if h["time"].size == 0:
        raise ValueError(f"{out_dir / 'history.csv'}: no rows")
    record = common.read_case_record(case)
    t = h["time"]
    fig = common.new_figure(size, dpi, layout="constrained")
    grid = fig.subplots(2, 2, sharex=True)
    ax_length, ax_area, ax_edges, ax_dt = grid.ravel()

    ax_length.plot(t, h["length"], color="C0", marker=".", markersize=3)
    ax_length.set_ylabel("length $L$")

    ax_area.plot(t, h["area"], color="C1", marker=".", markersize=3, label="computed $A$")
    rate = area_rate(record)
    if rate is not None:
        area0 = float(record.get("area0") or h["area"][0])
        ax_area.plot(t, area0 + rate * t, color="black", linestyle="--", linewidth=1,
                     label=rf"exact $A_0 {rate:+.4g}\,t$ ($dA/dt = -2\pi$)")
    ax_area.set_ylabel("area $A$")
    ax_area.legend(fontsize="small", loc="lower left")  # A decreases: that corner is free

    ax_edges.plot(t, h["min_edge"], color="C2", marker=".", markersize=3, label="min $r_i$")
    ax_edges.plot(t, h["max_edge"], color="C3", marker=".", markersize=3, label="max $r_i$")
    ax_edges.set_ylabel("edge length $r$")
    ax_edges.legend(fontsize="small")

    # The first row is the initial state, taken before any step (dt = 0).
    steps = h["dt"] > 0
    ax_dt.plot(t[steps], h["dt"][steps], color="C4", marker=".", markersize=3)
    ax_dt.set_ylabel(r"time step $\tau$")
    if np.any(steps) and h["dt"][steps].max() > 10 * h["dt"][steps].min():
        ax_dt.set_yscale("log")
    for ax in (ax_edges, ax_dt):
        ax.set_xlabel("time $t$")
    for ax in grid.ravel():
        ax.grid(True, linewidth=0.3)
    law = ((record.get("case") or {}).get("velocity") or {}).get("law", "?")
    fig.suptitle(title or f"{out_dir.parent.name}: law {law}, status {record.get('status', '?')}")
    return fig, {"length": ax_length, "area": ax_area, "edges": ax_edges, "dt": ax_dt}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description="Length, area (with A0 - 2 pi t for beta = k), min/max edge length and time "
                    "step against time, from CASE_DIR/output/history.csv.")
    common.add_common_arguments(parser)
    parser.add_argument("--title", help="figure title")
    args = parser.parse_args(argv)

    def build():
        out = common.default_output(args.case, args.out, "history.png")
        fig, axes = history_figure(args.case, size=args.size, dpi=args.dpi, title=args.title)
        return out, fig, axes

    return common.run_figure(args, build)


if __name__ == "__main__":
    sys.exit(main())
