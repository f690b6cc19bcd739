"""Measures of Sections 4 and 6, computed from a run while it runs.

A measure is an object with

* ``sample_times`` -- the sorted times ``t_j`` it wants to see;
* ``on_sample(j, snapshot)`` -- called by :func:`flow.solver.evolve` (through
  :func:`flow.runner.run_case`) with the first discrete state whose accumulated time reaches
  ``t_j``; ``snapshot.t`` is that time, not ``t_j`` (the sampling protocol of NOTES.md:
  the exact solution is evaluated at ``snapshot.t``);
* optionally ``on_output(snapshot)`` -- called for every output snapshot, the first one being
  the initial state;
* ``results() -> dict[str, float]`` -- the named values, NaN where a sample was never reached.

The measures, with the names used in studies (``results.csv``):

* ``E_p{p}_q{q}`` -- the ``L^q((0, t_M), L^p(0, 1))`` error against an exact solution
  ``eta(t) z(u)`` (Section 6, the ``err_p^j`` and ``E_{p,q}(N)`` formulas; Tables 2-5);
* ``EOC_p{p}_q{q}`` -- ``log2(E_{p,q}(N/2) / E_{p,q}(N))`` (Section 6; Tables 2-5), computed
  from two runs by :func:`eoc_values`;
* ``DL_q{q}``, ``DA_q{q}`` -- the ``L^q(0, t_M)`` discrepancies ``Delta_{L,q}``,
  ``Delta_{A,q}`` of the length and area (Section 6, Table 6);
* ``DL``, ``DA`` -- the length and area defects ``Delta_L = 1 - L(X)/L``,
  ``Delta_A = 1 - A(X)/A`` of a static placement (Section 4, Table 1);

with ``p, q`` in ``1, 2, inf``. The temporal aggregates run over ``j = 0..M-1``
(``t_j = t_M j / M``): the reading of NOTES.md that reproduces the published numbers
(the printed formula of Section 6 says ``1 <= j <= M``).

References
----------
D. Sevcovic, S. Yazaki, Evolution of plane curves with a curvature adjusted tangential
velocity, Japan J. Indust. Appl. Math. 28 (2011) 413-442, Sections 4 and 6.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence

import numpy as np
import numpy.typing as npt

from flow import exact

FloatArray = npt.NDArray[np.float64]
Scale = Callable[[float], float]

NORMS = ("1", "2", "inf")
ERROR_NAMES = tuple(f"E_p{p}_q{q}" for q in NORMS for p in NORMS)
EOC_NAMES = tuple(f"EOC_p{p}_q{q}" for q in NORMS for p in NORMS)
DISCREPANCY_NAMES = tuple(f"D{s}_q{q}" for s in ("L", "A") for q in NORMS)
DEFECT_NAMES = ("DL", "DA")
EXACT_SOLUTIONS = ("affine-ellipse", "weighted-ellipse")


def norm(values: FloatArray, p: str) -> float:
    """The discrete ``L^p`` norm of the paper: mean (``p = 1``), root mean square, or max.

    Parameters
    ----------
    values : ndarray of shape (M,)
        Non-negative values (vertex residuals, or errors at the sample times).
    p : {"1", "2", "inf"}

    Notes
    -----
    ``(1/M sum_j v_j^p)^(1/p)`` for ``p < inf`` and ``max_j v_j`` for ``p = inf``
    (the ``err_p^j`` and ``E_{p,q}`` of Section 6 and the ``Delta_{*,q}`` of Table 6).
    A NaN among the values gives NaN.
    """
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return math.nan
    if p == "1":
        return float(np.mean(v))
    if p == "2":
        return float(np.sqrt(np.mean(v * v)))
    if p == "inf":
        return float(np.nan if np.isnan(v).any() else np.max(v))
    raise ValueError(f"p = {p!r}: must be one of {', '.join(NORMS)}")


def sample_times(t_m: float, m: int) -> list[float]:
    """``t_j = t_M j / M`` for ``j = 0..M-1`` (Section 6, NOTES.md)."""
    return [t_m * j / m for j in range(m)]


def exact_scale(name: str, a: float, b: float, T: float = 1.0) -> Scale:
    """``eta(t)`` of the self-similar ellipse ``x = eta(t) z(u)`` registered as ``name``.

    Parameters
    ----------
    name : {"affine-ellipse", "weighted-ellipse"}
        ``beta = k^(1/3)``: ``eta = (1 - 4/3 (ab)^(-2/3) t)^(3/4)``; ``beta = w(nu) k`` with the
        weight of :func:`flow.exact.weighted_ellipse_weight`: ``eta = sqrt(1 - t/T)``.
    a, b : float
        Semi-axes of the initial ellipse ``z``.
    T : float
        Extinction time of ``weighted-ellipse`` (the weight must be built with the same T).
    """
    if name == "affine-ellipse":
        return lambda t: float(exact.affine_ellipse_scale(t, a, b))
    if name == "weighted-ellipse":
        return lambda t: float(exact.weighted_ellipse_scale(t, T))
    raise ValueError(f"unknown exact solution {name!r} (known: {', '.join(EXACT_SOLUTIONS)})")


class _Sampled:
    """Shared bookkeeping: one row of values per sample time, NaN until it is reached."""

    columns: int = 1

    def __init__(self, times: Sequence[float]) -> None:
        self.sample_times = sorted(float(t) for t in times)
        self.values = np.full((len(self.sample_times), self.columns), np.nan)

    @property
    def reached(self) -> int:
        """How many sample times were reached."""
        return int(np.sum(~np.isnan(self.values[:, 0])))


class ErrorMeasure(_Sampled):
    """The errors ``E_{p,q}`` against an exact self-similar ellipse (Section 6, Tables 2-5).

    Parameters
    ----------
    scale : callable
        ``eta(t)`` with ``eta(0) = 1`` (:func:`exact_scale`).
    a, b : float
        Semi-axes of the initial ellipse ``z(u) = c + (a cos 2 pi u, b sin 2 pi u)``.
    times : sequence of float
        The sample times ``t_j`` (:func:`sample_times`).
    center : pair of float
        ``c``; the ellipse shrinks towards it.

    Notes
    -----
    At each sample, with ``eta = eta(t)`` at the snapshot's own time ``t`` (NOTES.md),
    the vertex residuals ``e_i = |x1_i^2 / (a eta)^2 + x2_i^2 / (b eta)^2 - 1|`` give
    ``err_p^j = ||e||_p`` (mean, root mean square, max over i); then
    ``E_{p,q} = ||(err_p^j)_j||_q`` over ``j = 0..M-1``.
    """

    columns = 3

    def __init__(self, scale: Scale, a: float, b: float, times: Sequence[float],
                 center: Sequence[float] = (0.0, 0.0)) -> None:
        super().__init__(times)
        self.scale = scale
        self.a = float(a)
        self.b = float(b)
        self.center = np.asarray(center, dtype=float)

    def on_sample(self, j: int, snapshot) -> None:
        eta = self.scale(snapshot.t)
        residual = exact.ellipse_residual(snapshot.x - self.center, self.a * eta, self.b * eta)
        self.values[j] = [norm(residual, p) for p in NORMS]

    def results(self) -> dict[str, float]:
        return {f"E_p{p}_q{q}": norm(self.values[:, i], q)
                for q in NORMS for i, p in enumerate(NORMS)}


class DiscrepancyMeasure(_Sampled):
    """Length and area discrepancies ``Delta_{L,q}``, ``Delta_{A,q}`` (Section 6, Table 6).

    Parameters
    ----------
    scale : callable
        ``eta(t)`` of the exact solution.
    length0, area0 : float
        ``L^0`` and ``A^0`` of the initial curve (:func:`flow.exact.ellipse_length`, ``pi a b``).
    times : sequence of float
        The sample times ``t_j = T j / M``.

    Notes
    -----
    ``Delta_L^j = |1 - L^{t_j} / (eta L^0)|`` and ``Delta_A^j = |1 - A^{t_j} / (eta^2 A^0)|``
    with the polygon's length and area at the snapshot and ``eta`` at its time; then
    ``Delta_{*,q} = ||(Delta_*^j)_j||_q`` over ``0 <= j < M``.
    """

    columns = 2

    def __init__(self, scale: Scale, length0: float, area0: float,
                 times: Sequence[float]) -> None:
        super().__init__(times)
        self.scale = scale
        self.length0 = float(length0)
        self.area0 = float(area0)

    def on_sample(self, j: int, snapshot) -> None:
        eta = self.scale(snapshot.t)
        self.values[j] = [abs(1.0 - snapshot.length / (eta * self.length0)),
                          abs(1.0 - snapshot.area / (eta * eta * self.area0))]

    def results(self) -> dict[str, float]:
        return {f"D{s}_q{q}": norm(self.values[:, i], q)
                for i, s in enumerate(("L", "A")) for q in NORMS}


class DefectMeasure:
    """Length and area defects of the initial polygon (Section 4, Table 1).

    Parameters
    ----------
    length, area : float
        ``L`` and ``A`` of the smooth curve the vertices lie on.

    Notes
    -----
    ``Delta_L = 1 - L(X) / L`` and ``Delta_A = 1 - A(X) / A`` of the first output snapshot
    (the initial placement X), signed: both are >= 0 for a convex curve. ``L(X)`` and
    ``A(X)`` are the polygon's length and shoelace area, as in
    :func:`flow.placement.length_area_defects`.
    """

    sample_times: list[float] = []

    def __init__(self, length: float, area: float) -> None:
        self.length = float(length)
        self.area = float(area)
        self.defects: tuple[float, float] | None = None

    def on_sample(self, j: int, snapshot) -> None:  # noqa: ARG002 - no sample times
        return

    def on_output(self, snapshot) -> None:
        if self.defects is None:
            self.defects = (1.0 - snapshot.length / self.length, 1.0 - snapshot.area / self.area)

    @property
    def reached(self) -> int:
        return int(self.defects is not None)

    def results(self) -> dict[str, float]:
        dl, da = self.defects if self.defects is not None else (math.nan, math.nan)
        return {"DL": dl, "DA": da}


def eoc(coarse: float, fine: float) -> float:
    """``EOC = log2(E(N/2) / E(N))`` (Section 6); NaN unless both errors are positive."""
    if coarse > 0.0 and fine > 0.0 and math.isfinite(coarse) and math.isfinite(fine):
        return math.log2(coarse / fine)
    return math.nan


def eoc_values(errors: Mapping[int, Mapping[str, float]]) -> dict[int, dict[str, float]]:
    """EOC of every ``E_p*_q*`` between ``N`` and ``N/2``, for each N whose half is present.

    Parameters
    ----------
    errors : mapping
        ``N -> {"E_p1_q1": value, ...}``.

    Returns
    -------
    dict
        ``N -> {"EOC_p1_q1": value, ...}`` (only for N with N/2 in ``errors``).
    """
    out: dict[int, dict[str, float]] = {}
    for n, fine in errors.items():
        if n % 2 or n // 2 not in errors:
            continue
        coarse = errors[n // 2]
        out[n] = {"EOC" + name[1:]: eoc(coarse.get(name, math.nan), fine[name])
                  for name in ERROR_NAMES if name in fine}
    return out
