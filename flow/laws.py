"""Normal velocity laws ``beta = w(x, nu, k) k + F(x, nu)`` (eq. 2.1), by name.

Every law is a pair of whitelisted expressions, ``w`` in ``x1, x2, nu, k`` and
``F`` in ``x1, x2, nu`` (both may also use the time ``t`` and the curve's length
``L`` and area ``A`` at the current step), plus, for the image laws, an image
sampled bilinearly on a rectangle. The time loop compiles both (see
:mod:`flow.codegen`), so a law given by a user runs as fast as a built-in one.
The numbers of a built-in law (``gamma``, ``epsilon``, ``F_max``, ...) are named
parameters of its expressions: the compiled code reads them at run time, so a
sweep over them compiles one kernel.

===================== ======================================================= =================
name                  beta                                                    parameters
===================== ======================================================= =================
``curvature``         ``k``                                                   --
``power``             ``|k|^(gamma-1) k`` (Remark 1 regularized for gamma<1)  ``gamma``, ...
``affine``            ``k^(1/3)`` (signed cube root)                          ``epsilon``
``anisotropic``       ``w(nu) k``                                             ``w``
``forced``            ``w(nu) k + F(nu)``                                     ``w``, ``F``
``position``          ``k + F(x, nu)``                                        ``F`` or ``force``
``geodesic``          ``gamma(x) k - grad gamma(x) . n``                      image, ``edge``...
``sharp-image``       ``k + F_max - (F_max - F_min) I(x)``                    image, ``F_max``...
``expression``        ``w(x1, x2, nu, k) k + F(x1, x2, nu)``                  ``w``, ``F``
``area-preserving``   ``k - <k>`` (Gage), the polygon's area kept exactly     --
``length-preserving`` ``k - int k^2 / int k``, the polygon's length kept      --
``surface``           projection of ``V = kappa_g + F`` on ``z = phi(x)``     ``z``, ``F``
===================== ======================================================= =================

The ``surface`` law is the vertical projection of a curve on a graph surface moving by
its geodesic curvature and a force (Mikula & Sevcovic 2006); :mod:`flow.surfaces` derives
its ``w`` and ``F`` from ``phi``'s symbolic derivatives.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from flow.defaults import VELOCITY
from flow.errors import FlowError
from flow.expr import Expression, parse_expression
from flow.surfaces import GraphSurface, graph_surface, projected_law

FloatArray = npt.NDArray[np.float64]

W_VARIABLES = ("x1", "x2", "nu", "k", "t", "L", "A")
F_VARIABLES = ("x1", "x2", "nu", "t", "L", "A")

# Internal samplers of the image channels, for built-in image laws only.
_IMAGE_FUNCTIONS = {
    "image": (2, "sample_image(img, box, 0, {0}, {1})"),
    "gamma": (2, "sample_image(img, box, 0, {0}, {1})"),
    "gamma_x1": (2, "sample_image(img, box, 1, {0}, {1})"),
    "gamma_x2": (2, "sample_image(img, box, 2, {0}, {1})"),
}

#: Largest standard deviation of the geodesic law's Gaussian smoothing, in pixels: its kernel
#: is 2 * round(4 sigma) + 1 pixels wide, and the filter's work is pixels x kernel width.
MAX_SMOOTHING_PIXELS = 100.0

# The two forces of Nakamura et al. used in Fig. 9, with their parameters.
FORCES = {
    "nakamura-ellipse": ("-2*p*q*sin(q*(4*x1**2 + x2**2))*(-4*x1*sin(nu) + x2*cos(nu))",
                         {"p": 1.25, "q": 3.0}),
    "nakamura-radial": ("2*p*q*pi*cos(q*pi*(x1**2 + x2**2))*(-x1*sin(nu) + x2*cos(nu))",
                        {"p": 1.956, "q": 1.15}),
}


@dataclass(frozen=True, eq=False)
class NormalVelocity:
    """A normal velocity law ``beta = w k + F`` ready for the time loop.

    Attributes
    ----------
    name : str
        Registry name (``curvature``, ``affine``, ...).
    w, F : Expression
        ``w(x1, x2, nu, k)`` and ``F(x1, x2, nu)``.
    image : ndarray of shape (C, ny, nx)
        Image channels sampled by ``image``/``gamma``/``gamma_x1``/``gamma_x2`` (row 0 on top).
    box : ndarray of shape (4,)
        The rectangle ``(x1min, x1max, x2min, x2max)`` the image covers.
    constraint : {"none", "area", "length"}
        A nonlocal law ``beta = w k + F + lambda``: one multiplier ``lambda`` per curve and
        step keeps the polygon's area (or length) exactly (see
        :func:`flow.scheme.impose_constraint`).
    surface : GraphSurface or None
        For the ``surface`` law: the graph surface the plane curve is the projection of
        (for lifting the output to 3D); None for plane laws.
    """

    name: str
    w: Expression
    F: Expression
    image: FloatArray = field(default_factory=lambda: np.zeros((1, 2, 2)))
    box: FloatArray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0, 1.0]))
    constraint: str = "none"
    surface: GraphSurface | None = None

    def evaluate(self, x1, x2, nu, k, t=0.0, L=None, A=None):
        """``beta`` with numpy (for tests and post-processing; the loop uses compiled code).

        ``L`` and ``A`` (the curve's length and area) are needed only by laws that use them.
        """
        samplers = {}
        if self.name in ("geodesic", "sharp-image"):
            from flow.kernels import sample_image

            def channel(c):
                return np.vectorize(lambda a, b: sample_image(self.image, self.box, c, a, b))

            samplers = {"image": channel(0), "gamma": channel(0), "gamma_x1": channel(1),
                        "gamma_x2": channel(2)}
        extra = {name: value for name, value in (("t", t), ("L", L), ("A", A))
                 if value is not None}
        w = self.w.evaluate(x1=x1, x2=x2, nu=nu, k=k, **extra,
                            **{n: samplers[n] for n in self.w.functions()})
        f = self.F.evaluate(x1=x1, x2=x2, nu=nu, **extra,
                            **{n: samplers[n] for n in self.F.functions()})
        return w * k + f


def _w(text: str, where: str, functions=None, parameters=None) -> Expression:
    return parse_expression(text, W_VARIABLES, functions=functions, where=where,
                            parameters=parameters)


def _f(text: str, where: str, functions=None, parameters=None) -> Expression:
    return parse_expression(text, F_VARIABLES, functions=functions, where=where,
                            parameters=parameters)


def curvature() -> NormalVelocity:
    """``beta = k``: the curve shortening flow."""
    return NormalVelocity("curvature", _w("1", "curvature"), _f("0", "curvature"))


def power(gamma: float, epsilon: float = VELOCITY["epsilon"]) -> NormalVelocity:
    """``beta = |k|^(gamma-1) k``; for ``gamma < 1``, ``|k|^-1`` is capped at ``1/epsilon`` (Remark 1).

    One expression for every ``gamma``, ``w = max(|k|, eps)^(gamma - 1)`` with ``eps = epsilon``
    for ``gamma < 1`` and ``eps = 0`` (no cap) otherwise, so that a sweep over ``gamma``
    compiles one kernel.
    """
    cap = float(epsilon) if gamma < 1.0 else 0.0
    w = _w("max(abs(k), epsilon)**(gamma - 1)", "power",
           parameters={"gamma": float(gamma), "epsilon": cap})
    return NormalVelocity("power", w, _f("0", "power"))


def affine(epsilon: float = VELOCITY["epsilon"]) -> NormalVelocity:
    """``beta = k^(1/3)`` (signed cube root), the affine scale space; ``w = |k|^(-2/3)`` regularized."""
    law = power(1.0 / 3.0, epsilon)
    return NormalVelocity("affine", law.w, law.F)


def anisotropic(w: str) -> NormalVelocity:
    """``beta = w(nu) k``; ``w`` may also use ``x1, x2`` and ``k``."""
    return NormalVelocity("anisotropic", _w(w, "velocity.w"), _f("0", "anisotropic"))


def forced(w: str, F: str) -> NormalVelocity:
    """``beta = w(nu) k + F(nu)``."""
    return NormalVelocity("forced", _w(w, "velocity.w"), _f(F, "velocity.F"))


def position(F: str | None = None, force: str | None = None, **parameters: float) -> NormalVelocity:
    """``beta = k + F(x, nu)``, with ``F`` an expression or a preset of Fig. 9 (``FORCES``)."""
    if force is not None:
        text, defaults = FORCES[force]
        values = {key: float(value) for key, value in {**defaults, **parameters}.items()}
        return NormalVelocity("position", _w("1", "position"),
                              _f(text, "velocity.force", parameters=values))
    if F is None:
        raise FlowError("the position law needs F or force")
    return NormalVelocity("position", _w("1", "position"), _f(F, "velocity.F"))


def expression(w: str = "1", F: str = "0") -> NormalVelocity:
    """``beta = w(x1, x2, nu, k) k + F(x1, x2, nu)`` from user expressions."""
    return NormalVelocity("expression", _w(w, "velocity.w"), _f(F, "velocity.F"))


def surface(z: str, F: str = "0") -> NormalVelocity:
    """A curve on the graph surface ``z = phi(x1, x2)`` moving by ``V = kappa_g + F``, projected.

    Parameters
    ----------
    z : str
        The height ``phi`` as an expression in ``x1, x2``; differentiated twice symbolically.
    F : str
        The force on the surface, an expression in ``x1, x2, nu`` (``nu``: the tangent angle
        of the plane curve); ``F > 0`` moves the curve towards its conormal ``N_S x T``
        (inwards for a counter-clockwise curve), like ``beta > 0`` in the plane.

    Returns
    -------
    NormalVelocity
        ``beta = w k + F~`` of the plane projection, with ``Q^2 = 1 + (grad phi . t)^2``,
        ``W^2 = 1 + |grad phi|^2``, ``w = 1 / Q^2`` and
        ``F~ = (grad phi . n)(t^T D^2 phi t) / (W^2 Q^2) + F Q / W``; ``surface`` is set.

    Notes
    -----
    See :mod:`flow.surfaces` and ``docs/surfaces.md``. On ``z = 0`` this is exactly
    ``beta = k + F``.

    References
    ----------
    K. Mikula, D. Sevcovic, Applicable Analysis 85 (2006) 345-362.
    """
    graph = graph_surface(z, where="velocity.z")
    w, f = projected_law(graph, _f(F, "velocity.F"))
    return NormalVelocity("surface", w, f, surface=graph)


def geodesic(intensity: FloatArray, box, edge: str = VELOCITY["edge"],
             smoothing: float = VELOCITY["smoothing"],
             edge_scale: float = VELOCITY["edge_scale"]) -> NormalVelocity:
    """Geodesic image flow ``beta = gamma(x) k - grad gamma(x) . n``, ``gamma = f(|grad I| / edge_scale)``.

    Parameters
    ----------
    intensity : ndarray of shape (ny, nx)
        Image intensity ``I`` in [0, 1], row 0 on top.
    box : sequence of 4 floats
        ``(x1min, x1max, x2min, x2max)`` covered by the image.
    edge : {"inverse-quadratic", "exponential"}
        ``f(s) = 1 / (1 + s^2)`` or ``f(s) = exp(-s)``.
    smoothing : float
        Standard deviation (in the units of ``x``) of the Gaussian applied to ``I`` before
        the gradient; at most :data:`MAX_SMOOTHING_PIXELS` pixels.

    Raises
    ------
    FlowError
        A smoothing wider than :data:`MAX_SMOOTHING_PIXELS` pixels (refused before filtering).
    """
    box = np.asarray(box, dtype=float)
    ny, nx = intensity.shape
    h1 = (box[1] - box[0]) / nx
    h2 = (box[3] - box[2]) / ny
    sigma = (smoothing / h2, smoothing / h1)
    if not (h1 > 0 and h2 > 0 and max(sigma) <= MAX_SMOOTHING_PIXELS):
        raise FlowError(f"smoothing {smoothing!r} is {max(sigma):.3g} pixels of the {nx}x{ny} "
                        f"image on the box {box.tolist()}: at most {MAX_SMOOTHING_PIXELS:g}")
    from scipy import ndimage

    smooth = ndimage.gaussian_filter(np.asarray(intensity, float), sigma=sigma, mode="nearest")
    # Row index grows downwards, x2 upwards.
    d_rows, d_cols = np.gradient(smooth)
    gx1 = d_cols / h1
    gx2 = -d_rows / h2
    s = np.hypot(gx1, gx2) / edge_scale
    gamma = 1.0 / (1.0 + s**2) if edge == "inverse-quadratic" else np.exp(-s)
    g_rows, g_cols = np.gradient(gamma)
    image = np.stack([gamma, g_cols / h1, -g_rows / h2])
    return NormalVelocity(
        "geodesic",
        _w("gamma(x1, x2)", "geodesic", _IMAGE_FUNCTIONS),
        _f("gamma_x1(x1, x2)*sin(nu) - gamma_x2(x1, x2)*cos(nu)", "geodesic", _IMAGE_FUNCTIONS),
        image=np.ascontiguousarray(image), box=box)


def sharp_image(intensity: FloatArray, box, F_max: float = VELOCITY["F_max"],
                F_min: float = VELOCITY["F_min"]) -> NormalVelocity:
    """Sharp-image flow ``beta = k + F(x)``, ``F = F_max - (F_max - F_min) I(x)`` (Fig. 11)."""
    box = np.asarray(box, dtype=float)
    F = _f("F_max - (F_max - F_min)*image(x1, x2)", "sharp-image", _IMAGE_FUNCTIONS,
           parameters={"F_max": float(F_max), "F_min": float(F_min)})
    return NormalVelocity(
        "sharp-image", _w("1", "sharp-image"), F,
        image=np.ascontiguousarray(np.asarray(intensity, float)[None]), box=box)


def area_preserving() -> NormalVelocity:
    """Gage's area-preserving flow ``beta = k - <k>``, ``<k> = 2 pi / L`` for a simple curve.

    The discrete multiplier keeps every curve's polygon area exactly (to round-off).
    """
    return NormalVelocity("area-preserving", _w("1", "area-preserving"),
                          _f("0", "area-preserving"), constraint="area")


def length_preserving() -> NormalVelocity:
    """The length-preserving flow ``beta = k - lambda``, ``lambda = int k^2 ds / int k ds``.

    The discrete multiplier keeps every curve's polygon length exactly (Newton's method on
    the scalar equation, to round-off).
    """
    return NormalVelocity("length-preserving", _w("1", "length-preserving"),
                          _f("0", "length-preserving"), constraint="length")


LAWS = {
    "curvature": curvature,
    "power": power,
    "affine": affine,
    "anisotropic": anisotropic,
    "forced": forced,
    "position": position,
    "geodesic": geodesic,
    "sharp-image": sharp_image,
    "expression": expression,
    "area-preserving": area_preserving,
    "length-preserving": length_preserving,
    "surface": surface,
}


def make_law(name: str, **parameters) -> NormalVelocity:
    """Build the law registered as ``name`` with its parameters."""
    try:
        builder = LAWS[name]
    except KeyError:
        raise FlowError(f"unknown normal velocity law {name!r} (known: {', '.join(LAWS)})") from None
    return builder(**parameters)
