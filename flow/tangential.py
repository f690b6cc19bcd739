"""Tangential redistribution: shape functions ``phi(k)``, relaxation ``omega``, velocity ``alpha``.

The curvature adjusted tangential velocity solves (3.3) with the constraint
(3.4), ``d_s(phi(k) alpha) = f - <f>/<phi> phi + omega phi (r_phi^-1 - 1)``,
``<phi alpha> = 0``, with ``omega = kappa1 + kappa2 <k beta>``; the discrete
version of Section 5 is :func:`flow.scheme.compute_velocities`.

============== ============================================== ===============
shape          phi(k)                                         parameters
============== ============================================== ===============
``uniform``    ``1``                                          --
``smoothed``   ``1 - eps + eps sqrt(1 - eps + eps k^2)``      ``epsilon``
``abs``        ``|k|``                                        --
``power``      ``|k|^p`` (2/3 length optimal, 1/3 area)       ``p``
``sqrt``       ``sqrt(eps^2 + k^2)``                          ``epsilon``
``expression`` a user expression in ``k``                     ``phi``
============== ============================================== ===============

``phi'`` is derived symbolically from ``phi``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flow.defaults import TANGENTIAL
from flow.errors import FlowError
from flow.expr import Expression, parse_expression
from flow.codes import TANGENTIAL_ADJUSTED, TANGENTIAL_CRYSTALLINE, TANGENTIAL_NONE


@dataclass(frozen=True, eq=False)
class ShapeFunction:
    """A shape function ``phi(k)`` (Definition 1) and its derivative."""

    name: str
    phi: Expression
    dphi: Expression

    def __call__(self, k):
        """``phi(k)`` with numpy."""
        return np.broadcast_to(self.phi.evaluate(k=k), np.shape(k)) * 1.0


def shape_function(name: str = TANGENTIAL["shape"], *, epsilon: float = TANGENTIAL["epsilon"],
                   p: float = TANGENTIAL["p"],
                   phi: str | None = None, where: str = "tangential.phi") -> ShapeFunction:
    """Build the shape function registered as ``name``.

    Parameters
    ----------
    name : {"uniform", "smoothed", "abs", "power", "sqrt", "expression"}
    epsilon : float
        ``eps`` of ``smoothed`` (in [0, 1]) and of ``sqrt``.
    p : float
        Exponent of ``power``.
    phi : str
        The expression in ``k`` of ``expression``.
    """
    texts = {
        "uniform": ("1", {}),
        "smoothed": ("1 - eps + eps*sqrt(1 - eps + eps*k**2)", {"eps": float(epsilon)}),
        "abs": ("abs(k)", {}),
        "power": ("abs(k)**p", {"p": float(p)}),
        "sqrt": ("sqrt(eps**2 + k**2)", {"eps": float(epsilon)}),
    }
    if name == "expression":
        if phi is None:
            raise FlowError("the expression shape function needs phi")
        text, parameters = phi, {}
    elif name in texts:
        text, parameters = texts[name]
    else:
        raise FlowError(f"unknown shape function {name!r} (known: {', '.join([*texts, 'expression'])})")
    expr = parse_expression(text, ("k",), where=where, parameters=parameters)
    return ShapeFunction(name, expr, expr.derivative("k"))


MODES = {"none": TANGENTIAL_NONE, "curvature-adjusted": TANGENTIAL_ADJUSTED,
         "crystalline": TANGENTIAL_CRYSTALLINE}


@dataclass(frozen=True, eq=False)
class Tangential:
    """The tangential velocity ``alpha``.

    Attributes
    ----------
    kind : {"none", "curvature-adjusted", "crystalline"}
        ``alpha = 0``; eqs. (3.3)-(3.4); or ``alpha = -d_s beta / k`` (Example 3, convex curves).
    shape : ShapeFunction
        ``phi`` of ``curvature-adjusted`` (default: that of the case schema,
        :data:`flow.defaults.TANGENTIAL`); ``abs`` for ``crystalline``, ``uniform`` for
        ``none``: the shape the relative local length ``r_phi`` is reported with.
    kappa1, kappa2 : float
        Relaxation ``omega = kappa1 + kappa2 <k beta>``.
    """

    kind: str = TANGENTIAL["kind"]
    shape: ShapeFunction | None = None
    kappa1: float = TANGENTIAL["kappa1"]
    kappa2: float = TANGENTIAL["kappa2"]

    def __post_init__(self) -> None:
        if self.kind not in MODES:
            raise FlowError(f"unknown tangential velocity {self.kind!r} (known: {', '.join(MODES)})")
        if self.shape is None:
            if self.kind == "curvature-adjusted":
                shape = shape_function()  # the case's default, tangential.shape
            else:
                shape = shape_function("abs" if self.kind == "crystalline" else "uniform")
            object.__setattr__(self, "shape", shape)

    @property
    def mode(self) -> int:
        """The mode code of the loop (:mod:`flow.codes`)."""
        return MODES[self.kind]


def curvature_adjusted(shape: str = TANGENTIAL["shape"], kappa1: float = TANGENTIAL["kappa1"],
                       kappa2: float = TANGENTIAL["kappa2"], **parameters) -> Tangential:
    """The curvature adjusted tangential velocity of eqs. (3.3)-(3.4)."""
    return Tangential("curvature-adjusted", shape_function(shape, **parameters), kappa1, kappa2)
