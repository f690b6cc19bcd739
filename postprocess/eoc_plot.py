"""Convergence of a study: log-log error E(N) against N, one line per eps, slope-2 guides.

Reads the study's tidy ``STUDY_DIR/output/results.csv`` (``flow study``): one column per swept
parameter (named by its key, e.g. ``curve.points``, ``tangential.epsilon``), then ``measure`` and
``value``, one row per run and measure. Rows of other measures, and failed runs (an empty or
non-numeric value), are left out. The experimental orders of convergence between successive N
are printed as a table and shown in the legend::

    python postprocess/eoc_plot.py STUDY_DIR                          # .../eoc_E_p2_q2.png
    python postprocess/eoc_plot.py STUDY_DIR --measure E_pinf_qinf --out eoc.pdf
    python postprocess/eoc_plot.py STUDY_DIR --x curve.points --by tangential.shape

Reuse in your own matplotlib script::

    import sys; sys.path.insert(0, "postprocess")
    from eoc_plot import read_results, error_curves, draw_eoc
    import matplotlib.pyplot as plt

    rows = read_results("cases/table2-5-eoc-affine/output/results.csv")
    curves = error_curves(rows, "E_p2_q2", x="curve.points", by=["tangential.epsilon"])
    fig, ax = plt.subplots()
    draw_eoc(ax, curves)
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

if __package__:
    from . import _common as common
else:
    import _common as common

#: Columns of results.csv that are not swept parameters.
RESERVED = {"measure", "value", "status", "message", "run", "case", "wall_time", "error"}


def results_path(study: str | Path) -> Path:
    """``STUDY_DIR/output/results.csv``, or the path itself if it is a file or has results.csv."""
    p = Path(study)
    for candidate in (p, p / "results.csv", p / "output" / "results.csv"):
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f"{p}: no results.csv in {p / 'output'} or {p} "
                            f"(run `flow study {p}`)")


def read_results(path: str | Path) -> list[dict[str, str]]:
    """The rows of a tidy ``results.csv`` as dicts of strings (column order kept)."""
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        rows = list(reader)
        if reader.fieldnames is None or not {"measure", "value"} <= set(reader.fieldnames):
            raise ValueError(f"{path}: not a tidy results table: needs columns 'measure' and "
                             f"'value' (has {reader.fieldnames})")
    return rows


def parameters(rows: Sequence[dict[str, str]]) -> list[str]:
    """The swept-parameter columns: every column but ``measure``, ``value`` and run metadata."""
    return [c for c in (rows[0].keys() if rows else []) if c not in RESERVED]


def _number(text: str | None) -> float:
    try:
        return float(text) if text not in (None, "") else math.nan
    except ValueError:
        return math.nan


def _label(value: str) -> str:
    number = _number(value)
    return f"{number:g}" if math.isfinite(number) else value


def error_curves(rows: Sequence[dict[str, str]], measure: str, *, x: str,
                 by: Sequence[str]) -> dict[tuple[str, ...], tuple[np.ndarray, np.ndarray]]:
    """``{group values: (N sorted, E)}`` for one measure, grouped by the columns ``by``.

    Runs with a missing or non-finite value (failed runs) are left out.
    """
    groups: dict[tuple[str, ...], list[tuple[float, float]]] = {}
    for row in rows:
        if row["measure"] != measure:
            continue
        n, e = _number(row.get(x)), _number(row["value"])
        if not (math.isfinite(n) and math.isfinite(e)):
            continue
        groups.setdefault(tuple(row.get(c, "") for c in by), []).append((n, e))
    out = {}
    for key in sorted(groups, key=lambda k: [(_number(v), v) for v in k]):
        pairs = sorted(groups[key])
        out[key] = (np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs]))
    return out


def eoc(n: np.ndarray, e: np.ndarray) -> np.ndarray:
    """EOC between successive N: log(E_i / E_{i+1}) / log(N_{i+1} / N_i), shape (len - 1,)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.log(e[:-1] / e[1:]) / np.log(n[1:] / n[:-1])


def draw_eoc(ax, curves, *, by: Sequence[str] = (), order: float = 2.0, x_label: str = "N",
             y_label: str = "E"):
    """Log-log E(N), one line per group, with slope-``order`` guide lines."""
    positive = [(n, e) for n, e in curves.values() if np.any(e > 0)]
    for k, (key, (n, e)) in enumerate(curves.items()):
        keep = e > 0
        rates = eoc(n[keep], e[keep])
        last = f", EOC {rates[-1]:.2f}" if rates.size and np.isfinite(rates[-1]) else ""
        name = ", ".join(f"{_short(c)} = {_label(v)}" for c, v in zip(by, key, strict=True))
        ax.loglog(n[keep], e[keep], marker="o", color=f"C{k % 10}",
                  label=(name or "all runs") + last)
    if positive:
        n_all = np.unique(np.concatenate([n for n, _ in positive]))
        n0 = float(n_all[0])
        # Two guides bracketing the lines: below the smallest, above the largest coarse error.
        starts = [float(e[e > 0][0]) for _, e in positive]
        for e0 in (0.5 * min(starts), 2.0 * max(starts)):
            ax.loglog(n_all, e0 * (n_all / n0) ** (-order), color="0.4", linestyle="--",
                      linewidth=0.8)
        ax.set_xticks(n_all, [f"{v:g}" for v in n_all])
        ax.minorticks_off()
        ax.plot([], [], color="0.4", linestyle="--", linewidth=0.8,
                label=f"slope {-order:g} ($\\propto N^{{-{order:g}}}$)")
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    ax.grid(True, which="both", linewidth=0.3)
    ax.legend(fontsize="small")


def _short(column: str) -> str:
    return {"tangential.epsilon": r"$\varepsilon$", "curve.points": "N",
            "tangential.kappa1": r"$\kappa_1$", "tangential.kappa2": r"$\kappa_2$"}.get(
        column, column)


def eoc_table(curves, by: Sequence[str], x: str) -> str:
    """A plain-text table: one line per group and N, with E and the EOC from the previous N."""
    lines = [f"{' '.join(by) or 'group':>24}  {x:>12}  {'E':>12}  {'EOC':>6}"]
    for key, (n, e) in curves.items():
        rates = eoc(n, e)
        for i in range(n.size):
            rate = f"{rates[i - 1]:6.3f}" if i else "     -"
            lines.append(f"{' '.join(key):>24}  {n[i]:12g}  {e[i]:12.5e}  {rate}")
    return "\n".join(lines)


def eoc_figure(study, *, measure: str = "E_p2_q2", x: str | None = None,
               by: Sequence[str] | None = None, size=(1000, 800),
               dpi: float = common.DEFAULT_DPI, order: float = 2.0, title: str | None = None):
    """The figure; returns ``fig, {"plot": ax}, table_text``."""
    path = results_path(study)
    rows = read_results(path)
    params = parameters(rows)
    if x is None:
        if "curve.points" not in params:
            raise ValueError(f"{path}: no column curve.points; name the N column with --x "
                             f"(columns: {', '.join(params)})")
        x = "curve.points"
    elif x not in params:
        raise ValueError(f"{path}: no column {x!r} (parameters: {', '.join(params)})")
    measures = sorted({row["measure"] for row in rows})
    if measure not in measures:
        raise ValueError(f"{path}: no measure {measure!r} (has {', '.join(measures)})")
    if by is None:
        # Every other swept column that takes more than one value (e.g. tangential.epsilon).
        by = [c for c in params if c != x and len({row.get(c) for row in rows}) > 1]
    curves = error_curves(rows, measure, x=x, by=by)
    if not curves:
        raise ValueError(f"{path}: no finite values of {measure}")
    fig = common.new_figure(size, dpi, layout="constrained")
    ax = fig.add_subplot()
    draw_eoc(ax, curves, by=by, order=order, x_label=_short(x), y_label=measure)
    ax.set_title(title or f"{path.parent.parent.name}: {measure} against {x}", fontsize="medium")
    return fig, {"plot": ax}, eoc_table(curves, by, x)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description="Log-log E(N) of a study from STUDY_DIR/output/results.csv, one line per eps "
                    "(or per value of the --by columns), with slope-2 guide lines; prints the "
                    "EOC table.")
    common.add_common_arguments(parser, size="1000x800")
    parser.add_argument("--measure", default="E_p2_q2",
                        help="measure to plot, e.g. E_p2_q2 (default), E_pinf_qinf")
    parser.add_argument("--x", help="column of N (default curve.points)")
    parser.add_argument("--by", action="append",
                        help="column(s) giving one line each (default: every other swept column "
                             "with more than one value)")
    parser.add_argument("--order", type=float, default=2.0, help="slope of the guides (2)")
    parser.add_argument("--title", help="figure title")
    args = parser.parse_args(argv)

    def build():
        path = results_path(args.case)
        out = Path(args.out) if args.out else path.parent / f"eoc_{args.measure}.png"
        fig, axes, table = eoc_figure(args.case, measure=args.measure, x=args.x, by=args.by,
                                      size=args.size, dpi=args.dpi, order=args.order,
                                      title=args.title)
        print(table)
        return out, fig, axes

    return common.run_figure(args, build)


if __name__ == "__main__":
    sys.exit(main())
