"""Make ``image.png`` for the Fig. 10 case: a softly shaded bust silhouette on [-1.5, 1.5]^2.

The paper's "faded shadow Venus" bitmap is not available. This script draws a comparable
one: the silhouette of a bust (head, neck, shoulders) as a white object (I = 1) on a black
background (I = 0), as the paper assumes, with

* a shading that fades the object from I = 1 at the upper left to about I = 0.5 at the
  lower right (the "faded shadow"), and
* a soft edge: the silhouette is blurred with a Gaussian of standard deviation ``EDGE_BLUR``.

Why not ``skimage.data.horse()``: the horse fills only 55 % of its convex hull (the gap
between the legs), and a geodesic contour shrinking from a circle cannot enter such a gap
(a straight segment across it has k = 0 and gamma = 1), so it could never enclose the object
the way Fig. 10e shows. The bust has the paper's kind of mild concavities (at the neck).

The image has 600 x 600 pixels covering the domain [-1.5, 1.5]^2 of the case
(``velocity.domain``), inside the initial circle of radius 1.5. Run
``python make_image.py`` in this directory to rebuild ``image.png`` (deterministic).
"""

from __future__ import annotations

from pathlib import Path

import imageio.v3 as iio
import numpy as np
from scipy import ndimage

PIXELS = 600            # image size: the domain [-1.5, 1.5]^2 at 600 px, as in the caption
HALF = 1.5              # the domain is [-HALF, HALF]^2
EDGE_BLUR = 0.03        # standard deviation of the soft edge, in domain units
SOFT = 0.3              # rounding radius of the smooth union of the parts


def _ellipse(x1, x2, c1, c2, a, b):
    """Approximate signed distance to an ellipse (negative inside)."""
    return (np.hypot((x1 - c1) / a, (x2 - c2) / b) - 1.0) * min(a, b)


def bust(x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Signed distance-like function of the bust (negative inside)."""
    head = _ellipse(x1, x2, 0.0, 0.6, 0.46, 0.52)
    neck = np.maximum(np.abs(x1) - 0.34, np.abs(x2 - 0.1) - 0.3)
    # Shoulders and chest: a wide ellipse cut flat at the bottom of the domain.
    torso = np.maximum(_ellipse(x1, x2, 0.0, -0.5, 1.0, 0.8), -1.15 - x2)
    d = np.minimum(head, neck)
    # Smooth minimum: round the corners where the neck meets the shoulders.
    h = np.clip(0.5 + 0.5 * (torso - d) / SOFT, 0.0, 1.0)
    return torso * (1 - h) + d * h - SOFT * h * (1 - h)


def main() -> None:
    centres = (np.arange(PIXELS) + 0.5) / PIXELS * 2 * HALF - HALF
    x1, x2 = np.meshgrid(centres, centres[::-1])   # row 0 is the top (x2 = +HALF)
    mask = (bust(x1, x2) < 0).astype(float)
    fade = 1.0 - 0.25 * ((x1 - x2) / HALF + 1.0)   # 1 at the upper left, ~0.5 lower right
    shaded = mask * np.clip(fade, 0.45, 1.0)
    soft = ndimage.gaussian_filter(shaded, sigma=EDGE_BLUR / (2 * HALF) * PIXELS)
    image = np.clip(np.round(255 * soft), 0, 255).astype(np.uint8)
    out = Path(__file__).with_name("image.png")
    iio.imwrite(out, image, optimize=True)
    print(f"wrote {out} ({out.stat().st_size / 1024:.0f} kB, {image.shape[1]} x {image.shape[0]} px)")


if __name__ == "__main__":
    main()
