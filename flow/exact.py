"""Exact solutions: the shrinking circle and the self-similar ellipses of Section 6.

Each solution is ``x(u, t) = eta(t) z(u)`` with ``z`` the initial curve; the
functions return ``eta(t)`` and the extinction time ``T`` (``eta(T) = 0``).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from scipy import special

FloatArray = npt.NDArray[np.float64]


def circle_radius(t, radius0: float = 1.0, gamma: float = 1.0):
    """Radius of a circle under ``beta = k^gamma`` (``gamma = 1``: ``sqrt(R0^2 - 2 t)``).

    Notes
    -----
    ``dR/dt = -R^-gamma`` gives ``R^(gamma+1) = R0^(gamma+1) - (gamma + 1) t``.
    """
    inside = radius0 ** (gamma + 1.0) - (gamma + 1.0) * np.asarray(t, dtype=float)
    return np.maximum(inside, 0.0) ** (1.0 / (gamma + 1.0))


def circle_extinction_time(radius0: float = 1.0, gamma: float = 1.0) -> float:
    """``T = R0^(gamma+1) / (gamma + 1)``."""
    return radius0 ** (gamma + 1.0) / (gamma + 1.0)


def affine_ellipse_scale(t, a: float, b: float):
    """``eta(t) = (1 - 4/3 (ab)^(-2/3) t)^(3/4)`` of the ellipse under ``beta = k^(1/3)``."""
    inside = 1.0 - 4.0 / 3.0 * (a * b) ** (-2.0 / 3.0) * np.asarray(t, dtype=float)
    return np.maximum(inside, 0.0) ** 0.75


def affine_ellipse_extinction_time(a: float, b: float) -> float:
    """``T = 3/4 (ab)^(2/3)``."""
    return 0.75 * (a * b) ** (2.0 / 3.0)


def weighted_ellipse_scale(t, T: float = 1.0):
    """``eta(t) = sqrt(1 - t/T)`` of the ellipse under ``beta = w(nu) k`` of Table 6."""
    return np.sqrt(np.maximum(1.0 - np.asarray(t, dtype=float) / T, 0.0))


def weighted_ellipse_weight(a: float, b: float, T: float = 1.0) -> str:
    """``w(nu) = a^2 b^2 / (2T (a^2 sin^2 nu + b^2 cos^2 nu))`` as an expression in ``nu``.

    With it the ellipse with semi-axes ``a, b`` shrinks self-similarly to a point at ``T``.
    """
    return (f"{a * a * b * b / (2.0 * T)!r} / ({a * a!r}*sin(nu)**2 + {b * b!r}*cos(nu)**2)")


def ellipse(n: int, a: float, b: float, *, offset: float = 0.0) -> FloatArray:
    """``x_i = z(u_i)``, ``z(u) = (a cos 2 pi u, b sin 2 pi u)``, ``u_i = (i + offset) / N``, i = 1..N.

    With ``offset = 0`` the last vertex is ``(a, 0)`` (the uniform N-division of Section 6).
    """
    u = (np.arange(1, n + 1) + offset) / n
    return np.stack([a * np.cos(2 * np.pi * u), b * np.sin(2 * np.pi * u)], axis=1)


def circle(n: int, radius: float = 1.0, center=(0.0, 0.0)) -> FloatArray:
    """A regular N-gon inscribed in the circle, vertex N at angle 0."""
    return ellipse(n, radius, radius) + np.asarray(center, dtype=float)


def ellipse_length(a: float, b: float) -> float:
    """Perimeter of the ellipse with semi-axes ``a, b`` (complete elliptic integral)."""
    a, b = max(a, b), min(a, b)
    return 4.0 * a * float(special.ellipe(1.0 - (b / a) ** 2))


def ellipse_area(a: float, b: float) -> float:
    """``pi a b``."""
    return math.pi * a * b


def ellipse_residual(x: FloatArray, a: float, b: float) -> FloatArray:
    """``|x1^2 / a^2 + x2^2 / b^2 - 1|`` at each vertex: the pointwise error of Section 6."""
    return np.abs(x[:, 0] ** 2 / (a * a) + x[:, 1] ** 2 / (b * b) - 1.0)
