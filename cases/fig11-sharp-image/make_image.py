"""Make ``image.png`` for the Fig. 11 case: a sharp glyph on [-1.5, 1.5]^2.

The paper's bitmap of the character "ya" (arrow) is not available. This script draws a
glyph in its spirit: six brush strokes of width ``STROKE`` with round ends (a short falling
stroke on top, two horizontals, a vertical and two sweeps), white (I = 1) on black (I = 0),
as the paper assumes. The strokes cross but close no loop, so the object is one simply
connected region with thin strokes and concave pockets (the curve, a single closed
polygon, can wrap it). The edge is sharp: each pixel is 4 x 4 supersampled, nothing else.

The image has 600 x 600 pixels covering the domain [-1.5, 1.5]^2 of the case
(``velocity.domain``). Run ``python make_image.py`` in this directory to rebuild
``image.png`` (deterministic).
"""

from __future__ import annotations

from pathlib import Path

import imageio.v3 as iio
import numpy as np

PIXELS = 600            # image size: the domain [-1.5, 1.5]^2 at 600 px, as in the caption
HALF = 1.5              # the domain is [-HALF, HALF]^2
STROKE = 0.2            # stroke width in domain units
SUPERSAMPLE = 4

# Strokes as polylines (x1, x2) in domain units.
STROKES = [
    [(-0.3, 1.25), (-0.75, 0.55)],                      # the short falling stroke on top
    [(-0.55, 0.85), (0.7, 0.85)],                       # the upper horizontal
    [(0.0, 0.85), (0.0, 0.1)],                          # the vertical
    [(-1.1, 0.1), (1.1, 0.1)],                          # the long horizontal
    [(0.0, 0.1), (-0.2, -0.45), (-0.55, -0.9), (-1.1, -1.25)],  # the left sweep
    [(0.05, -0.25), (0.55, -0.8), (1.1, -1.2)],         # the right sweep
]


def _segment_distance(x1, x2, a, b):
    """Distance of the points (x1, x2) to the segment [a, b]."""
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    s = np.clip(((x1 - ax) * dx + (x2 - ay) * dy) / (dx * dx + dy * dy), 0.0, 1.0)
    return np.hypot(x1 - ax - s * dx, x2 - ay - s * dy)


def glyph(x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """True inside the glyph."""
    inside = np.zeros(x1.shape, dtype=bool)
    for stroke in STROKES:
        for a, b in zip(stroke[:-1], stroke[1:]):
            inside |= _segment_distance(x1, x2, a, b) < STROKE / 2
    return inside


def main() -> None:
    n = PIXELS * SUPERSAMPLE
    centres = (np.arange(n) + 0.5) / n * 2 * HALF - HALF
    x1, x2 = np.meshgrid(centres, centres[::-1])   # row 0 is the top (x2 = +HALF)
    fine = glyph(x1, x2).astype(float)
    coarse = fine.reshape(PIXELS, SUPERSAMPLE, PIXELS, SUPERSAMPLE).mean(axis=(1, 3))
    image = np.clip(np.round(255 * coarse), 0, 255).astype(np.uint8)
    out = Path(__file__).with_name("image.png")
    iio.imwrite(out, image, optimize=True)
    print(f"wrote {out} ({out.stat().st_size / 1024:.0f} kB, {image.shape[1]} x {image.shape[0]} px)")


if __name__ == "__main__":
    main()
