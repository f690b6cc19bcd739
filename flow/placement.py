"""Static redistribution of N points on a smooth closed curve (Example 4, Fig. 1, Table 1).

Given a smooth closed curve ``z(l)``, ``l`` in [0, 1] (periodic), the points
``x_i = z(l_i)``, ``i = 1..N``, are placed either so that the continuous relative local
length ``r_phi`` of a shape function ``phi`` is one (Fig. 1a-c, e, f), or where the tangent
angle takes the values ``2 pi i / N + pi / 2`` (the crystalline placement of Fig. 1d).
``l_N = 1``: the last point is ``z(0)``, the vertex order of :func:`flow.exact.ellipse`.

The local length ``g = |z'|``, the curvature ``k = det(z', z'') / g^3`` and the integrals
are computed spectrally from ``samples`` uniform samples of ``z``; the positions ``l_i`` are
found by a safeguarded Newton iteration on the Fourier series of the integral, and the
returned points are ``z(l_i)`` evaluated by the curve itself.

References
----------
D. Sevcovic, S. Yazaki, Evolution of plane curves with a curvature adjusted tangential
velocity, Japan J. Indust. Appl. Math. 28 (2011) 413-442, Sections 3 (Example 4, Fig. 1)
and 4 (Table 1).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from flow.errors import GeometryError
from flow.geometry import compute_area, compute_length

FloatArray = npt.NDArray[np.float64]
Curve = Callable[[FloatArray], FloatArray]

# Newton stops when every residual is below this fraction of the total integral.
_TOLERANCE = 1e-14
_MAX_ITERATIONS = 100
# The tail of Fourier modes below this fraction of the mean (rounding noise) is dropped.
_MODE_CUTOFF = 1e-15
_CHUNK = 2_000_000
# Modes of z below this fraction of the largest are rounding noise.
_NOISE = 1e-15


def _sample_derivatives(curve: Curve, samples: int) -> tuple[FloatArray, FloatArray]:
    """``z'`` and ``z''`` at ``u_j = j / M``, ``j = 0..M-1``, by FFT differentiation."""
    if samples < 16 or samples % 2:
        raise GeometryError(f"samples = {samples}: must be an even number >= 16")
    u = np.arange(samples) / samples
    z = np.asarray(curve(u), dtype=float)
    if z.shape != (samples, 2):
        raise GeometryError(f"the curve must map an array of M parameters to an (M, 2) array, "
                            f"got shape {z.shape} for M = {samples}")
    if not np.all(np.isfinite(z)):
        raise GeometryError("the curve has non-finite points")
    spectrum = np.fft.rfft(z, axis=0)
    # Cut the rounding-noise tail: differentiated twice it would dominate k.
    amplitude = np.abs(spectrum).max(axis=1)
    signal = np.nonzero(amplitude > _NOISE * amplitude.max())[0]
    spectrum[int(signal[-1]) + 1:] = 0.0
    ik = 2j * np.pi * np.arange(spectrum.shape[0])[:, None]
    # The Nyquist mode has no well-defined derivative of a real signal: drop it.
    ik[-1] = 0.0
    dz = np.fft.irfft(ik * spectrum, n=samples, axis=0)
    ddz = np.fft.irfft(ik * ik * spectrum, n=samples, axis=0)
    return dz, ddz


def _sample_curve(curve: Curve, n: int, samples: int
                  ) -> tuple[int, FloatArray, FloatArray, FloatArray]:
    """``(N, z', g, det(z', z''))`` at the samples, for a placement of ``n`` points.

    ``g = |z'| > 0`` is checked (a regular curve); ``k = det(z', z'') / g^3``.
    """
    n = _check_n(n)
    dz, ddz = _sample_derivatives(curve, samples)
    g = np.hypot(dz[:, 0], dz[:, 1])
    if not np.all(g > 0.0):
        raise GeometryError("the curve has a singular point (z' = 0): reparameterize it")
    return n, dz, g, dz[:, 0] * ddz[:, 1] - dz[:, 1] * ddz[:, 0]


class _PeriodicIntegral:
    """``I(l) = int_0^l h(l') dl'`` of a sampled positive periodic ``h``, as a Fourier series.

    ``h = c_0 + 2 Re sum_m c_m e^{2 pi i m l}`` gives
    ``I(l) = c_0 l + 2 Re sum_m c_m (e^{2 pi i m l} - 1) / (2 pi i m)``, so ``I' = h`` exactly.
    """

    def __init__(self, h: FloatArray) -> None:
        m_samples = h.shape[0]
        c = np.fft.rfft(h) / m_samples
        c[-1] = 0.0  # Nyquist: see _sample_derivatives.
        self.total = float(c[0].real)
        keep = np.nonzero(np.abs(c[1:]) > _MODE_CUTOFF * abs(self.total))[0]
        last = int(keep[-1]) + 2 if keep.size else 1
        self.c = c[1:last]
        self.m = np.arange(1, last)
        self.d = self.c / (2j * np.pi * self.m)
        self.d_sum = float(2.0 * self.d.sum().real)
        # I at the samples, by an inverse FFT, for the initial brackets.
        dd = np.zeros_like(c)
        dd[1:last] = self.d * m_samples
        self.grid = np.arange(m_samples + 1) / m_samples
        periodic = np.fft.irfft(dd, n=m_samples) - self.d_sum
        self.grid_values = self.total * self.grid + np.append(periodic, 0.0)

    def __call__(self, l: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(I(l), h(l))``."""
        values = np.empty_like(l)
        slopes = np.empty_like(l)
        step = max(1, _CHUNK // max(1, self.m.size))
        for start in range(0, l.size, step):
            part = l[start:start + step]
            e = np.exp(2j * np.pi * np.outer(part, self.m))
            values[start:start + step] = (self.total * part + 2.0 * (e @ self.d).real
                                          - self.d_sum)
            slopes[start:start + step] = self.total + 2.0 * (e @ self.c).real
        return values, slopes

    def solve(self, targets: FloatArray) -> FloatArray:
        """``l`` in [0, 1] with ``I(l) = target``, by Newton with a bisection safeguard.

        Raises
        ------
        GeometryError
            The integrand is not positive or the iteration did not converge.
        """
        if not np.all(np.diff(self.grid_values) > 0.0):
            j = int(np.argmin(np.diff(self.grid_values)))
            raise GeometryError(f"the density of the placement is not positive near "
                                f"u = {self.grid[j]:.6g}: the points cannot be placed")
        j = np.clip(np.searchsorted(self.grid_values, targets, side="right") - 1,
                    0, self.grid.size - 2)
        lo = self.grid[j].copy()
        hi = self.grid[j + 1].copy()
        v_lo = self.grid_values[j]
        v_hi = self.grid_values[j + 1]
        l = lo + (hi - lo) * (targets - v_lo) / (v_hi - v_lo)
        tolerance = _TOLERANCE * abs(self.total)
        for _ in range(_MAX_ITERATIONS):
            values, slopes = self(l)
            residual = values - targets
            if np.all(np.abs(residual) <= tolerance):
                return l
            # Converged points stay where they are.
            active = np.abs(residual) > tolerance
            below = residual < 0.0
            lo = np.where(active & below, l, lo)
            hi = np.where(active & ~below, l, hi)
            with np.errstate(divide="ignore", invalid="ignore"):
                newton = l - residual / slopes
            inside = (slopes > 0.0) & (newton >= lo) & (newton <= hi)
            l = np.where(active, np.where(inside, newton, 0.5 * (lo + hi)), l)
        worst = float(np.max(np.abs(self(l)[0] - targets)))
        raise GeometryError(f"the placement did not converge in {_MAX_ITERATIONS} iterations "
                            f"(residual {worst:.3g}): increase samples")


def shape_parameters(curve: Curve, n: int, shape: Callable[[FloatArray], FloatArray], *,
                     samples: int = 8192) -> FloatArray:
    """Parameters ``l_i``, ``i = 1..N``, of the placement with ``r_phi = 1``.

    Parameters
    ----------
    curve : callable
        ``u -> z(u)``, an ndarray of shape (M,) to an ndarray of shape (M, 2); smooth,
        1-periodic, counter-clockwise.
    n : int
        Number of points ``N >= 3``.
    shape : ShapeFunction or callable
        ``phi(k)`` on numpy arrays (:func:`flow.tangential.shape_function`).
    samples : int
        Number ``M`` of uniform samples of the curve for the spectral computations.

    Returns
    -------
    l : ndarray of shape (N,)
        Increasing, ``l_N = 1``, with ``Phi(l_i) = (i / N) Phi(1)``.

    Notes
    -----
    ``Phi(l) = int_0^l phi(k(l')) g(l') dl'`` with ``g = |z'|``, ``k = det(z', z'') / g^3``.
    ``r_phi = g phi(k) / (L <phi>) = 1`` in the new parameter ``u`` (Section 3, eq. 3.1)
    means ``Phi(l(u)) = u Phi(1)``, the quadrature form of the ODE for ``l(u)`` of Example 4.
    """
    n, _, g, det = _sample_curve(curve, n, samples)
    k = det / g**3
    phi = np.asarray(shape(k), dtype=float)
    integral = _PeriodicIntegral(phi * g)
    targets = integral.total * np.arange(1, n) / n
    return np.append(integral.solve(targets), 1.0)


def place_by_shape(curve: Curve, n: int, shape: Callable[[FloatArray], FloatArray], *,
                   samples: int = 8192) -> FloatArray:
    """N points on ``curve`` with the continuous relative local length ``r_phi = 1``.

    Parameters
    ----------
    curve, n, shape, samples
        As in :func:`shape_parameters`.

    Returns
    -------
    x : ndarray of shape (N, 2)
        ``x_i = z(l_i)``; the last point is ``z(0)``.

    Notes
    -----
    See :func:`shape_parameters`. ``phi = 1`` gives the uniform arc-length placement
    (Fig. 1a), ``phi = |k|^(2/3)`` and ``|k|^(1/3)`` the asymptotically length and area
    optimal ones (eq. 4.4, Fig. 1e, f).

    References
    ----------
    Sevcovic & Yazaki (2011), Section 3, Example 4, and Section 4, Table 1.
    """
    return np.asarray(curve(shape_parameters(curve, n, shape, samples=samples)), dtype=float)


def crystalline_parameters(curve: Curve, n: int, *, samples: int = 8192) -> FloatArray:
    """Parameters ``l_i`` where the tangent angle of a convex curve is ``2 pi i / N + pi / 2``.

    Parameters
    ----------
    curve : callable
        ``u -> z(u)``: smooth, 1-periodic, convex and counter-clockwise.
    n : int
        Number of points ``N >= 3``.
    samples : int
        Number ``M`` of uniform samples of the curve for the spectral computations.

    Returns
    -------
    l : ndarray of shape (N,)
        In (0, 1], in the order of ``i = 1..N`` (increasing up to one wrap-around).

    Raises
    ------
    GeometryError
        The curve is not convex and counter-clockwise (``k <= 0`` somewhere).

    Notes
    -----
    The tangent angle ``theta(l) = theta(0) + int_0^l k g dl'`` increases by 2 pi over a
    convex counter-clockwise curve; it is solved for by the same safeguarded Newton iteration
    as :func:`shape_parameters`, with the density ``k g``.
    """
    n, dz, g, det = _sample_curve(curve, n, samples)
    kg = det / g**2
    if not np.all(kg > 0.0):
        j = int(np.argmin(kg))
        raise GeometryError(f"the crystalline placement needs a convex counter-clockwise curve, "
                            f"but k = {kg[j] / g[j]:.3g} at u = {j / samples:.6g}")
    integral = _PeriodicIntegral(kg)
    if abs(integral.total - 2.0 * math.pi) > 1e-8:
        raise GeometryError(f"the tangent turns by {integral.total:.6g}, not 2 pi: the curve "
                            f"must be simple, convex and counter-clockwise")
    theta0 = math.atan2(dz[0, 1], dz[0, 0])
    angles = 2.0 * math.pi * np.arange(1, n + 1) / n + 0.5 * math.pi
    targets = np.mod(angles - theta0, 2.0 * math.pi)
    # The point whose angle is theta(0) itself is z(0), placed at l = 1.
    targets[targets <= 1e-13] = 2.0 * math.pi
    targets = np.minimum(targets * integral.total / (2.0 * math.pi), integral.total)
    l = integral.solve(targets)
    l[targets >= integral.total] = 1.0
    return l


def place_crystalline(curve: Curve, n: int, *, samples: int = 8192) -> FloatArray:
    """The crystalline placement of Fig. 1d on a convex curve.

    Parameters
    ----------
    curve, n, samples
        As in :func:`crystalline_parameters`.

    Returns
    -------
    x : ndarray of shape (N, 2)
        ``x_i = z(l_i)`` with the unit tangent ``t(l_i) = (-sin(2 pi i/N), cos(2 pi i/N))``.

    Raises
    ------
    GeometryError
        The curve is not convex and counter-clockwise.

    References
    ----------
    Sevcovic & Yazaki (2011), Section 3, Fig. 1d.
    """
    return np.asarray(curve(crystalline_parameters(curve, n, samples=samples)), dtype=float)


def length_area_defects(x: FloatArray, L: float, A: float) -> tuple[float, float]:
    """The length and area defects ``(Delta_L, Delta_A)`` of Table 1.

    Parameters
    ----------
    x : ndarray of shape (N, 2)
        The polygon, counter-clockwise.
    L, A : float
        Length and enclosed area of the curve.

    Returns
    -------
    (Delta_L, Delta_A) : tuple of float
        ``1 - L(X) / L`` and ``1 - A(X) / A``.

    References
    ----------
    Sevcovic & Yazaki (2011), Section 4, Table 1.
    """
    x = np.asarray(x, dtype=float)
    return 1.0 - compute_length(x) / L, 1.0 - compute_area(x) / A


def _check_n(n: int) -> int:
    if int(n) != n or n < 3:
        raise GeometryError(f"n = {n!r}: must be an integer >= 3")
    return int(n)
