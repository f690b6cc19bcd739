"""How the grid points are distributed along the curve over time: r_phi or g against arc length.

For every snapshot, the point array (``relative_local_length`` r_phi by default, or
``local_length`` g, ...) is drawn against the normalized arc length s in [0, 1) measured from
vertex 0, as a kymograph: ``--style lines`` draws one line per snapshot coloured by time,
``--style image`` an image with x = s, y = time, colour = value. Comparing runs with different
eps, kappa1, kappa2 shows how the tangential velocity redistributes the points::

    python postprocess/redistribution_plot.py CASE_DIR                  # .../redistribution.png
    python postprocess/redistribution_plot.py CASE_DIR --array local_length --style image

Reuse in your own matplotlib script::

    import sys; sys.path.insert(0, "postprocess")
    from redistribution_plot import draw_lines, draw_image
    from _common import load_curves
    import matplotlib.pyplot as plt

    curves = load_curves("cases/fig4a-curvature-left", ["relative_local_length"])
    fig, ax = plt.subplots()
    fig.colorbar(draw_lines(ax, curves, "relative_local_length"), label="t")
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np

if __package__:
    from . import _common as common
else:
    import _common as common


def periodic_profile(s: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sorted ``(s, values)`` closed at s = 1 with the value at s = 0 (a periodic profile)."""
    order = np.argsort(s)
    s, values = s[order], values[order]
    return np.append(s, 1.0 + s[0]), np.append(values, values[0])


def draw_lines(ax, curves: common.Curves, array: str, *, cmap: str = "viridis",
               stride: int = 1, line_width: float = 0.8):
    """One line per ``stride``-th snapshot (and the last), coloured by time; returns a mappable."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import Normalize

    norm = Normalize(float(curves.times[0]), float(curves.times[-1])
                     if curves.times[-1] > curves.times[0] else float(curves.times[0]) + 1.0)
    colours = plt.get_cmap(cmap)
    chosen = list(range(0, len(curves), max(1, stride)))
    if chosen[-1] != len(curves) - 1:
        chosen.append(len(curves) - 1)
    for i in chosen:
        s, v = periodic_profile(common.arc_length(curves.x[i]), curves.values[array][i])
        ax.plot(s, v, color=colours(norm(curves.times[i])), linewidth=line_width)
    ax.set_xlim(0.0, 1.0)
    return plt.cm.ScalarMappable(norm=norm, cmap=colours)


def resample(curves: common.Curves, array: str, columns: int = 400) -> np.ndarray:
    """The values on a regular grid of s: shape (M, columns), row j = snapshot j."""
    grid = (np.arange(columns) + 0.5) / columns
    rows = []
    for x, v in zip(curves.x, curves.values[array], strict=True):
        s, v = periodic_profile(common.arc_length(x), v)
        rows.append(np.interp(grid, s, v))
    return np.array(rows)


def draw_image(ax, curves: common.Curves, array: str, *, cmap: str = "viridis",
               clim: tuple[float, float] | None = None, columns: int = 400):
    """An image: x = normalized arc length, y = time, colour = value; returns the image."""
    image = resample(curves, array, columns)
    low, high = clim if clim is not None else common.robust_range([image])
    t = curves.times
    # Rows are snapshots; their times need not be equally spaced, so each row spans its own
    # interval [t_j - dt/2, t_j + dt/2] (pcolormesh with cell edges).
    if len(t) > 1:
        mid = 0.5 * (t[1:] + t[:-1])
        edges = np.concatenate([[t[0] - (mid[0] - t[0])], mid, [t[-1] + (t[-1] - mid[-1])]])
    else:
        edges = np.array([t[0] - 0.5, t[0] + 0.5])
    s_edges = np.linspace(0.0, 1.0, columns + 1)
    mesh = ax.pcolormesh(s_edges, edges, image, cmap=cmap, vmin=low, vmax=high,
                         shading="flat", rasterized=True)
    ax.set_xlim(0.0, 1.0)
    ax.set_ylim(edges[0], edges[-1])
    return mesh


def redistribution_figure(case, *, array: str = "relative_local_length", style: str = "lines",
                          size=(1200, 900), dpi: float = common.DEFAULT_DPI,
                          cmap: str = "viridis", clim=None, stride: int = 1,
                          title: str | None = None):
    """The figure; returns ``fig, {"plot": ax, "colorbar": ax}``."""
    curves = common.load_curves(case, [array])
    fig = common.new_figure(size, dpi, layout="constrained")
    ax = fig.add_subplot()
    label = common.LABELS.get(array, array)
    ax.set_xlabel("normalized arc length $s$ from vertex 0")
    if style == "lines":
        mappable = draw_lines(ax, curves, array, cmap=cmap, stride=stride)
        if clim is not None:
            ax.set_ylim(*clim)
        ax.set_ylabel(label)
        bar = fig.colorbar(mappable, ax=ax)
        bar.set_label("time $t$")
    else:
        mappable = draw_image(ax, curves, array, cmap=cmap, clim=clim)
        ax.set_ylabel("time $t$")
        bar = fig.colorbar(mappable, ax=ax, extend="both" if clim is None else "neither")
        bar.set_label(label)
    ax.set_title(title or f"{common.output_dir(case).parent.name}: {array} over "
                 f"{len(curves)} snapshots, N = {curves.x[-1].shape[0]}", fontsize="medium")
    return fig, {"plot": ax, "colorbar": bar.ax}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description="The grid-point distribution along the curve over time: a point array "
                    "against the normalized arc length, as lines coloured by time or as an image "
                    "(x = arc length, y = time).")
    common.add_common_arguments(parser)
    parser.add_argument("--array", default="relative_local_length",
                        choices=common.SCALAR_ARRAYS,
                        help="point array to show (default relative_local_length, r_phi)")
    parser.add_argument("--style", default="lines", choices=("lines", "image"),
                        help="lines coloured by time (default) or an image")
    parser.add_argument("--stride", type=int, default=1,
                        help="lines style: draw every STRIDE-th snapshot (default 1)")
    parser.add_argument("--cmap", default="viridis", help="matplotlib colour map (viridis)")
    parser.add_argument("--clim", type=common.parse_range, default=None, metavar="LOW,HIGH",
                        help="value range (lines: y axis; image: colours)")
    parser.add_argument("--title", help="figure title")
    args = parser.parse_args(argv)

    def build():
        out = common.default_output(args.case, args.out, f"redistribution-{args.style}.png")
        fig, axes = redistribution_figure(args.case, array=args.array, style=args.style,
                                          size=args.size, dpi=args.dpi, cmap=args.cmap,
                                          clim=args.clim, stride=args.stride, title=args.title)
        return out, fig, axes

    return common.run_figure(args, build)


if __name__ == "__main__":
    sys.exit(main())
