"""The one schema of ``flow``'s files: every key, its default and rule, and one error display.

:data:`SCHEMA` holds every key of a case file with its default and rule (:class:`Key`);
:data:`ENDS` the keys of one end of an open curve. :class:`Checker` checks values against
them and against the rules of a study file (:mod:`flow.study`), and every problem becomes
one line: :func:`case_error` names the file (or ``--set``), the key path, the value
(abbreviated when long, :func:`shown`) and the rule. :func:`resolve_case` checks a case
document and fills in every applicable default; the rules that involve several keys are
here too (:func:`check_combinations`). The Python API takes its defaults from the same
table (:mod:`flow.defaults`), so a library call and a case file agree.
"""

from __future__ import annotations

import copy
import difflib
import math
import reprlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flow import exact, laws
from flow.defaults import TANGENTIAL, VELOCITY
from flow.errors import CaseError, ExpressionError
from flow.expr import parse_expression
from flow.surfaces import SURFACE_VARIABLES

POINT_FIELDS = ("curvature", "tangential_velocity", "local_length", "relative_local_length",
                "normal_velocity", "tangent_angle", "normal")
EDGE_FIELDS = ("edge_length", "edge_curvature", "edge_normal_velocity", "edge_tangent_angle")

CURVE_TYPES = ("circle", "ellipse", "fig3-left", "fig3-right", "parametric", "file", "exact",
               "segment", "arc")
#: Exact solutions a case can start from (``curve.type: exact``), see :func:`exact_solution_of`.
EXACT_CURVES = ("angenent-oval", "wulff", "abresch-langer")
#: Curve types that are always closed, and always open.
CLOSED_TYPES = ("circle", "ellipse", "fig3-left", "fig3-right", "exact")
OPEN_TYPES = ("segment", "arc")
END_CONDITIONS = ("fixed", "moving", "slide")
WALLS = ("line", "circle")
PLACEMENTS = ("uniform", "shape-function", "crystalline")
SHAPES = ("uniform", "smoothed", "abs", "power", "sqrt", "expression")
TANGENTIAL_KINDS = ("none", "curvature-adjusted", "crystalline")
EDGE_DETECTORS = ("inverse-quadratic", "exponential")

#: Most vertices a curve may have (the self-intersection check is O(N^2)).
MAX_POINTS = 1_000_000
#: Most curves a case may list under ``curves``, and one curve file may hold (``curve``
#: values or line cells).
MAX_CURVES = 10_000
#: Largest integer for a step count (the compiled loop counts in int64).
MAX_INT = 10**15
#: Largest ``|coordinate|`` of the initial curve, a centre or the image domain, and largest
#: radius or semi-axis (far beyond the paper's O(1) curves; keeps lengths and areas finite).
MAX_COORDINATE = 1e6
#: Smallest radius, semi-axis, extent of the initial curve and side of the image domain.
MIN_SIZE = 1e-6
#: Most time steps a run may need: time.end / time.step for a fixed step, and time.max_steps.
MAX_STEPS = 10**9
#: Most snapshots a run may write: time.end / output.every, or the steps / output.every_steps.
MAX_SNAPSHOTS = 100_000

@dataclass(frozen=True)
class Key:
    """One key of a section: its kind, default, the rule and where it applies.

    ``kind`` is one of ``number``, ``int``, ``str``, ``choice``, ``expr``, ``formula``,
    ``step``, ``pair``, ``box``, ``path``, ``bool``, ``fields``, ``text``, ``ends`` (the
    ``start`` and ``end`` sections of :data:`ENDS`).
    ``applies`` maps a selector key of the section to the values it applies for (and the
    key applies only where its selector does).
    """

    kind: str
    default: Any = None
    doc: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] = ()
    variables: tuple[str, ...] = ()
    applies: tuple[str, tuple[str, ...]] | None = None


def _only(selector: str, *values: str) -> tuple[str, tuple[str, ...]]:
    return (selector, values)


#: Every key of a case file, by section: its kind, default, rule and where it applies
#: (:class:`Key`); the case-file reference of the docs is generated from it.
SCHEMA: dict[str, dict[str, Key]] = {
    "curve": {
        "type": Key("choice", "ellipse", "initial curve", choices=CURVE_TYPES),
        "closed": Key("bool", True, "false: an open curve from its first to its last point, "
                      "with the end conditions curve.ends (N points, N - 1 edges)"),
        "points": Key("int", 100, "number of vertices N (for a file: default its own count)",
                      low=3, high=MAX_POINTS),
        "radius": Key("number", 1.0, "radius of the circle or arc", low=MIN_SIZE,
                      high=MAX_COORDINATE, applies=_only("type", "circle", "arc")),
        "center": Key("pair", [0.0, 0.0], "centre of the circle, ellipse or arc",
                      applies=_only("type", "circle", "ellipse", "arc")),
        "angles": Key("pair", [0.0, 90.0], "first and last angle of the arc, degrees "
                      "(counter-clockwise if the last is larger)", applies=_only("type", "arc")),
        "from": Key("pair", None, "first point of the segment", applies=_only("type", "segment")),
        "to": Key("pair", None, "last point of the segment", applies=_only("type", "segment")),
        "a": Key("number", 3.0, "semi-axis along x1", low=MIN_SIZE, high=MAX_COORDINATE,
                 applies=_only("type", "ellipse")),
        "b": Key("number", 1.0, "semi-axis along x2", low=MIN_SIZE, high=MAX_COORDINATE,
                 applies=_only("type", "ellipse")),
        "x1": Key("expr", None, "x1(u), u in [0, 1]", variables=("u",),
                  applies=_only("type", "parametric")),
        "x2": Key("expr", None, "x2(u), u in [0, 1]", variables=("u",),
                  applies=_only("type", "parametric")),
        "file": Key("path", None, "points: CSV/TXT (a header names x1, x2 or x, y), or a "
                    "polyline mesh", applies=_only("type", "file")),
        "exact": Key("choice", "angenent-oval", "exact solution (flow.exact) sampled at t0; "
                     "z(u): arc length fraction", choices=EXACT_CURVES,
                     applies=_only("type", "exact")),
        "t0": Key("number", 0.0, "time of the exact solution at the start of the run "
                  "(angenent-oval: < 0; wulff: < 1/2, size sqrt(1 - 2 t0))",
                  applies=_only("type", "exact")),
        "sigma": Key("expr", exact.FIG8_SIGMA, "anisotropy sigma(nu) of the Wulff shape",
                     variables=("nu",), applies=_only("exact", "wulff")),
        "m": Key("int", 2, "turning number m of the Abresch-Langer curve (m, n)", low=1,
                 high=50, applies=_only("exact", "abresch-langer")),
        "n": Key("int", 3, "n of the Abresch-Langer curve (m, n): n petals", low=1, high=100,
                 applies=_only("exact", "abresch-langer")),
        "embedded": Key("bool", True, "the curve is simple: its self-intersections are refused "
                        "at t = 0 and a breakdown later; false for a curve that crosses itself "
                        "(an Abresch-Langer curve): no self-intersection checks"),
        "spacing": Key("formula", None, "target edge length (a number, or a formula in L, "
                       "the curve's initial length, e.g. L/200): points are inserted and "
                       "removed to keep N close to L/spacing (the run uses the smallest of "
                       "its curves' spacings); unset: N stays fixed", variables=("L",)),
        "turning_number": Key("int", None, "the total turning of the tangent in units of 2 pi "
                              "that the run keeps (default: the initial curve's own)", low=1,
                              high=1000),
        "placement": Key("choice", "uniform",
                         "uniform: x_i = z(i/N); shape-function: r_phi = 1; crystalline: Fig. 1d",
                         choices=PLACEMENTS),
        "placement_shape": Key("choice", "power", "shape function of the placement",
                               choices=SHAPES, applies=_only("placement", "shape-function")),
        "placement_epsilon": Key("number", 0.0, "epsilon of the placement shape function",
                                 low=0, applies=_only("placement", "shape-function")),
        "placement_p": Key("number", 2.0 / 3.0, "p of the placement shape function |k|^p",
                           low=0, low_open=True, applies=_only("placement", "shape-function")),
        "placement_phi": Key("expr", None, "placement shape function as an expression in k",
                             variables=("k",), applies=_only("placement", "shape-function")),
        "ends": Key("ends", None, "end conditions of an open curve: start (first point) and "
                    "end (last point), each a section of the keys of curve.ends.start below "
                    "(default: both fixed)", applies=("closed", (False,))),
    },
    "velocity": {
        "law": Key("choice", "curvature", "normal velocity law", choices=tuple(laws.LAWS)),
        "gamma": Key("number", 1.0, "exponent of the power law", low=0, low_open=True,
                     applies=_only("law", "power")),
        "epsilon": Key("number", VELOCITY["epsilon"],
                       "regularization of |k|^-1 for sublinear laws (Remark 1)",
                       low=0, low_open=True, applies=_only("law", "power", "affine")),
        "w": Key("expr", None, "w(x1, x2, nu, k)", variables=laws.W_VARIABLES,
                 applies=_only("law", "anisotropic", "forced", "expression")),
        "F": Key("expr", None, "F(x1, x2, nu); for surface: the force on the surface",
                 variables=laws.F_VARIABLES,
                 applies=_only("law", "forced", "position", "expression", "surface")),
        "z": Key("expr", None, "height z(x1, x2) of the graph surface the curve lies on",
                 variables=SURFACE_VARIABLES, applies=_only("law", "surface")),
        "force": Key("choice", None, "a force of Fig. 9 (instead of F)",
                     choices=tuple(laws.FORCES), applies=_only("law", "position")),
        "p": Key("number", None, "p of the Fig. 9 force", applies=_only("law", "position")),
        "q": Key("number", None, "q of the Fig. 9 force", applies=_only("law", "position")),
        "image": Key("path", None, "image file (grayscale; white object on black)",
                     applies=_only("law", "geodesic", "sharp-image")),
        "domain": Key("box", [-1.5, 1.5, -1.5, 1.5], "rectangle x1min, x1max, x2min, x2max",
                      applies=_only("law", "geodesic", "sharp-image")),
        "invert": Key("bool", False, "use 1 - I (for a dark object on white)",
                      applies=_only("law", "geodesic", "sharp-image")),
        "edge": Key("choice", VELOCITY["edge"], "f(s) = 1/(1+s^2) or exp(-s)",
                    choices=EDGE_DETECTORS, applies=_only("law", "geodesic")),
        "smoothing": Key("number", VELOCITY["smoothing"],
                         "Gaussian smoothing of I before the gradient (length)",
                         low=0, applies=_only("law", "geodesic")),
        "edge_scale": Key("number", VELOCITY["edge_scale"], "s = |grad I| / edge_scale", low=0,
                          low_open=True, applies=_only("law", "geodesic")),
        "F_max": Key("number", VELOCITY["F_max"], "force on black (background)",
                     applies=_only("law", "sharp-image")),
        "F_min": Key("number", VELOCITY["F_min"], "force on white (object)",
                     applies=_only("law", "sharp-image")),
    },
    "tangential": {
        "kind": Key("choice", TANGENTIAL["kind"], "tangential velocity",
                    choices=TANGENTIAL_KINDS),
        "shape": Key("choice", TANGENTIAL["shape"], "shape function phi", choices=SHAPES,
                     applies=_only("kind", "curvature-adjusted")),
        "epsilon": Key("number", TANGENTIAL["epsilon"], "eps of smoothed (in [0, 1]) or sqrt (> 0)",
                       low=0, applies=_only("kind", "curvature-adjusted")),
        "p": Key("number", TANGENTIAL["p"], "p of |k|^p", low=0, low_open=True,
                 applies=_only("kind", "curvature-adjusted")),
        "phi": Key("expr", None, "phi(k) for shape: expression", variables=("k",),
                   applies=_only("kind", "curvature-adjusted")),
        "kappa1": Key("number", TANGENTIAL["kappa1"], "omega = kappa1 + kappa2 <k beta>", low=0,
                      applies=_only("kind", "curvature-adjusted")),
        "kappa2": Key("number", TANGENTIAL["kappa2"], "omega = kappa1 + kappa2 <k beta>", low=0,
                      applies=_only("kind", "curvature-adjusted")),
    },
    "time": {
        "step": Key("step", "0.1 * N**-2", "fixed step (number or formula in N) or 'adaptive'"),
        "lambda": Key("number", 1.0, "lambda of the adaptive step (5.1)", low=0, low_open=True),
        "end": Key("number", None, "end time (the last step lands on it)", low=0),
        "stop_area_ratio": Key("formula", None, "a curve with A/A0 below this vanishes; the run "
                               "stops when none is left (formula in N, tau)",
                               variables=("N", "tau")),
        "vanish_area_ratio": Key("number", 1e-6, "a curve whose area falls below this fraction "
                                 "of its initial area vanishes (always on)", low=0, high=1),
        "stop_stationary": Key("formula", None,
                               "stop when |A/A_prev - 1| and |L/L_prev - 1| < this",
                               variables=("N", "tau")),
        "max_steps": Key("int", 100_000_000, "give up after this many steps", low=1,
                         high=MAX_STEPS),
        "collapse_ratio": Key("number", 1e-6, "an edge below this * L/N is a breakdown",
                              low=0, low_open=True),
        "min_step": Key("number", 1e-14, "an adaptive step below this is a breakdown",
                        low=0, low_open=True),
        "tolerance": Key("number", None, "choose each step by its local error: the largest "
                         "normal distance between one step and two half steps stays below "
                         "this length (second order in time; each half step bounded by the "
                         "step (5.1); time.step is the first guess)", low=1e-12, high=1.0),
    },
    "topology": {
        "split": Key("bool", False, "a self-contact splits a curve into two closed curves"),
        "merge": Key("bool", False, "a contact of two curves merges them into one"),
        "distance": Key("number", 0.5, "contact distance, a fraction of the shorter of the two "
                        "edges", low=0, low_open=True, high=10),
        "min_points": Key("int", 4, "a curve with fewer points vanishes (with split or merge)",
                          low=3, high=MAX_POINTS),
        "min_area": Key("number", None, "a curve with a smaller area vanishes (default: half "
                        "the initial mean edge length squared)", low=0),
        "tolerance": Key("number", 0.1, "resample a curve when N is off L/spacing by more "
                         "than this fraction (with curve.spacing)", low=0, low_open=True,
                         high=1),
    },
    "output": {
        "every": Key("number", None, "snapshot every this much simulation time (tau-hat)",
                     low=0, low_open=True),
        "every_steps": Key("int", None, "snapshot every this many steps", low=1,
                           high=MAX_INT),
        "fields": Key("fields", list(POINT_FIELDS), "point arrays written to each VTP"),
        "directory": Key("path", "output", "output directory, inside the case directory"),
        "compression": Key("choice", "lz4", "compression of the VTP files (ParaView reads all)",
                           choices=("lz4", "zlib", "none")),
        "edges": Key("bool", True, "also write edges.pvd: one line cell per edge with the "
                     "edge quantities as cell data"),
    },
}

#: The keys of ``curve.ends.start`` and ``curve.ends.end`` (one end of an open curve).
ENDS: dict[str, Key] = {
    "condition": Key("choice", "fixed", "fixed: the end stays; moving: it follows x1(t), "
                     "x2(t); slide: it moves along a wall it meets at a contact angle",
                     choices=END_CONDITIONS),
    "x1": Key("expr", None, "x1(t) of a moving end", variables=("t",),
              applies=_only("condition", "moving")),
    "x2": Key("expr", None, "x2(t) of a moving end", variables=("t",),
              applies=_only("condition", "moving")),
    "wall": Key("choice", "line", "the wall of a slide end", choices=WALLS,
                applies=_only("condition", "slide")),
    "point": Key("pair", None, "a point of the wall line", applies=_only("wall", "line")),
    "direction": Key("pair", None, "the direction of the wall line",
                     applies=_only("wall", "line")),
    "center": Key("pair", None, "the centre of the wall circle", applies=_only("wall", "circle")),
    "radius": Key("number", None, "the radius of the wall circle", low=0, low_open=True,
                  applies=_only("wall", "circle")),
    "angle": Key("number", 90.0, "contact angle between the curve and the wall, degrees, "
                 "measured on the side of the curve's normal (90: a Neumann condition)",
                 low=0, low_open=True, high=180, high_open=True,
                 applies=_only("condition", "slide")),
}

#: The keys outside the sections, and the sections.
TOP_LEVEL = {"name": Key("text", None, "a title"), "description": Key("text", None, "notes")}
SECTIONS = tuple(SCHEMA)

def display_path(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


class _Shown:
    """A long value shown abbreviated in a message (its ``repr`` is cut short)."""

    def __init__(self, text: str) -> None:
        self.text = text

    def __repr__(self) -> str:
        return self.text


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxdict, _REPR.maxlist, _REPR.maxtuple = 3, 4, 6, 6
_REPR.maxstring, _REPR.maxother, _REPR.maxlong = 60, 60, 40
MAX_SHOWN = 80


def shown(value: Any) -> Any:
    """``value``, or a stand-in whose ``repr`` is at most about :data:`MAX_SHOWN` characters."""
    if value is ... or value is None or isinstance(value, (bool, float)):
        return value
    if isinstance(value, int) and abs(value) < 10**30:
        return value
    if isinstance(value, str) and len(value) <= MAX_SHOWN:
        return value
    if isinstance(value, int):
        return _Shown(f"<an integer of about {int(value.bit_length() * 0.30103) + 1} digits>")
    try:
        text = _REPR.repr(value)
    except (ValueError, RecursionError):  # e.g. ints beyond Python's str-conversion limit
        text = f"<{type(value).__name__}>"
    if len(text) > MAX_SHOWN:
        text = text[: MAX_SHOWN - 3] + "..."
    return _Shown(text)


def case_error(file: str, key: str, value: Any, rule: str) -> CaseError:
    """The one error display: a :class:`CaseError` of one line of reasonable length.

    ``file`` is where the problem is (a case or study file, ``--set``, a ``flow study``
    option), ``key`` the key path; a long value is abbreviated (:func:`shown`), a rule of
    several lines is joined into one.
    """
    rule = " ".join(part.strip() for part in str(rule).splitlines() if part.strip())
    if len(rule) > 300:
        rule = rule[:297] + "..."
    if not key.isprintable() or len(key) > MAX_SHOWN:  # a key from --set or a study file
        key = repr(key) if len(key) <= MAX_SHOWN else repr(key[:MAX_SHOWN]) + "..."
    return CaseError(file, key, shown(value), rule)


#: Deepest nesting of YAML collections a case may have (a case needs 3: section, key, list).
MAX_NESTING = 16
#: Most YAML nodes (collections and scalars, aliases counted once) a case may have.
MAX_NODES = 10_000


def check_structure(document: Any, where: str, key: str = "") -> None:
    """Refuse self-referencing YAML (``&a [*a]``), deep nesting and huge documents."""
    seen: set[int] = set()
    stack: list[tuple[Any, int, tuple[int, ...]]] = [(document, 0, ())]
    count = 0
    while stack:
        node, depth, path = stack.pop()
        if not isinstance(node, (dict, list)):
            continue
        if id(node) in path:
            raise case_error(where, key, ..., "a YAML alias refers to a collection that contains "
                             "it: a case must be a finite tree of values")
        if depth >= MAX_NESTING:
            raise case_error(where, key, ...,
                             f"values are nested more than {MAX_NESTING} levels deep")
        if id(node) in seen:
            continue
        seen.add(id(node))
        items = list(node.keys()) + list(node.values()) if isinstance(node, dict) else node
        count += len(items)
        if count > MAX_NODES:
            raise case_error(where, key, ..., f"more than {MAX_NODES} values: not a case file")
        for item in items:
            stack.append((item, depth + 1, path + (id(node),)))


class Checker:
    """Checks values of one file against their rules, raising :func:`case_error` errors.

    The one validator of case files (the keys of :data:`SCHEMA`, :meth:`check`) and study
    files (:meth:`mapping`, :meth:`case_key`, :meth:`positive`, :meth:`count`, ...).

    Parameters
    ----------
    where : str
        The file (or ``--set``) named in every error.
    directory : Path, optional
        The directory relative paths are read from.
    """

    def __init__(self, where: str, directory: Path | None = None) -> None:
        self.where = where
        self.directory = directory

    def error(self, key: str, value: Any, rule: str) -> CaseError:
        return case_error(self.where, key, value, rule)

    def unknown(self, key: str, name: Any, known: Sequence[str]) -> CaseError:
        """``unknown key 'key.name'`` with a did-you-mean suggestion (or the known keys)."""
        name = str(name)
        close = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
        hint = f" (did you mean {close[0]!r}?)" if close else f" (known: {', '.join(known)})"
        path = f"{key}.{name}" if key else name
        return case_error(self.where, "", ..., f"unknown key {path!r}{hint}")

    def mapping(self, key: str, value: Any, known: Sequence[str] | None = None) -> dict:
        """``value`` as a mapping (None: empty) whose keys are among ``known``."""
        if value is None:
            value = {}
        if not isinstance(value, dict):
            raise self.error(key, value, "must be a mapping")
        if known is not None:
            for name in value:
                if name not in known:
                    raise self.unknown(key, name, known)
        return value

    def case_key(self, key: str, name: Any) -> str:
        """A dotted case key (``section.key``) of :data:`SCHEMA`."""
        if not isinstance(name, str) or "." not in name:
            known = [f"{s}.{k}" for s in SCHEMA for k in SCHEMA[s]]
            close = difflib.get_close_matches(str(name), known, n=1, cutoff=0.6)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise self.error(key, name, f"must be a dotted case key like curve.points{hint}")
        section, _, rest = name.partition(".")
        if section not in SCHEMA:
            raise self.unknown(key, section, list(SCHEMA))
        if rest not in SCHEMA[section]:
            raise self.unknown(f"{key}.{section}", rest, list(SCHEMA[section]))
        return name

    def scalar(self, key: str, value: Any) -> Any:
        """A single value (a number or a string) for a case key."""
        if isinstance(value, (dict, list)) or value is None:
            raise self.error(key, value, "must be a number or a string")
        return value

    def positive(self, key: str, value: Any) -> float:
        """A finite number > 0 (a time of a study measure)."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(key, value, "must be a number")
        number = float(value)
        if not math.isfinite(number) or not number > 0:
            raise self.error(key, value, "must be a finite number > 0")
        return number

    def count(self, key: str, value: Any) -> int:
        """An integer >= 1 (a number of samples or points)."""
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise self.error(key, value, "must be an integer >= 1")
        return int(value)

    def number(self, key: str, value: Any, spec: Key) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float, str)):
            raise self.error(key, value, "must be a number")
        try:
            number = float(value)
        except OverflowError:
            raise self.error(key, value, "must be a finite number") from None
        except ValueError:
            raise self.error(key, value, "must be a number") from None
        if not math.isfinite(number):
            raise self.error(key, value, "must be a finite number")
        self.bounds(key, value, number, spec)
        return number

    def bounds(self, key: str, value: Any, number: float, spec: Key) -> None:
        if spec.low is not None:
            if spec.low_open and not number > spec.low:
                raise self.error(key, value, f"must be > {spec.low:g}")
            if not spec.low_open and not number >= spec.low:
                raise self.error(key, value, f"must be >= {spec.low:g}")
        if spec.high is not None and not (number < spec.high if spec.high_open
                                          else number <= spec.high):
            high = str(spec.high) if isinstance(spec.high, int) else f"{spec.high:g}"
            raise self.error(key, value, f"must be {'<' if spec.high_open else '<='} {high}")

    def integer(self, key: str, value: Any, spec: Key) -> int:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(key, value, "must be an integer")
        if isinstance(value, float) and not (math.isfinite(value) and value.is_integer()):
            raise self.error(key, value, "must be an integer")
        if isinstance(value, float) and abs(value) >= 2**53:
            raise self.error(key, value, "must be an integer (written without an exponent)")
        number = int(value)
        self.bounds(key, value, number, spec)
        return number

    def expression(self, key: str, value: Any, variables: Sequence[str]):
        if isinstance(value, bool) or not isinstance(value, (str, int, float)):
            raise self.error(key, value, f"must be an expression in {', '.join(variables)}")
        try:
            return parse_expression(str(value), variables, where=f"{self.where}: {key}")
        except ExpressionError as err:
            raise case_error(self.where, key, value, _rule_of(err, str(value))) from None

    def check(self, section: str, name: str, value: Any, spec: Key) -> Any:
        key = f"{section}.{name}" if section else name
        kind = spec.kind
        if value is None:
            return None
        if kind == "number":
            return self.number(key, value, spec)
        if kind == "int":
            return self.integer(key, value, spec)
        if kind == "bool":
            if not isinstance(value, bool):
                raise self.error(key, value, "must be true or false")
            return value
        if kind in ("text", "str"):
            if not isinstance(value, str):
                raise self.error(key, value, "must be text")
            return value
        if kind == "choice":
            if not isinstance(value, str) or value not in spec.choices:
                close = difflib.get_close_matches(str(value), spec.choices, n=1, cutoff=0.6)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise self.error(key, value, f"must be one of {', '.join(spec.choices)}{hint}")
            return value
        if kind == "expr":
            self.expression(key, value, spec.variables)
            return str(value) if not isinstance(value, str) else value
        if kind == "formula":
            if isinstance(value, str):
                self.expression(key, value, spec.variables)
                return value
            return self.number(key, value, Key("number", low=0, low_open=True))
        if kind == "step":
            if value == "adaptive":
                return value
            if isinstance(value, str):
                try:
                    float(value)
                except ValueError:
                    self.expression(key, value, ("N",))
                    return value
            return self.number(key, value, Key("number", low=0, low_open=True))
        if kind in ("pair", "box"):
            size = 2 if kind == "pair" else 4
            if not isinstance(value, (list, tuple)) or len(value) != size:
                raise self.error(key, value, f"must be a list of {size} numbers")
            coordinate = Key("number", low=-MAX_COORDINATE, high=MAX_COORDINATE)
            numbers = [self.number(f"{key}[{i}]", v, coordinate) for i, v in enumerate(value)]
            if kind == "box" and not (numbers[0] < numbers[1] and numbers[2] < numbers[3]):
                raise self.error(key, value, "must be [x1min, x1max, x2min, x2max] with min < max")
            if kind == "box" and min(numbers[1] - numbers[0], numbers[3] - numbers[2]) < MIN_SIZE:
                raise self.error(key, value, f"must be at least {MIN_SIZE:g} wide and high")
            return numbers
        if kind == "path":
            if not isinstance(value, str) or not value.strip():
                raise self.error(key, value, "must be a file path")
            return value
        if kind == "fields":
            if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
                raise self.error(key, value, "must be a list of field names")
            for v in value:
                if v not in POINT_FIELDS:
                    close = difflib.get_close_matches(v, POINT_FIELDS, n=1, cutoff=0.6)
                    hint = f" (did you mean {close[0]!r}?)" if close else ""
                    raise self.error(key, v, f"must be one of {', '.join(POINT_FIELDS)}{hint}")
            return list(value)
        if kind == "ends":
            if not isinstance(value, dict):
                raise self.error(key, value, "must be a mapping with the sections start and end")
            return value
        raise AssertionError(kind)


def _rule_of(err: ExpressionError, text: str) -> str:
    """The rule part of an ExpressionError message (after ``= 'text': ``)."""
    message = str(err)
    marker = f"{text!r}: "
    return message.split(marker, 1)[1] if marker in message else message


def resolve_case(document: Any, where: str, directory: Path) -> dict:
    """Check ``document`` against :data:`SCHEMA` and fill in every applicable default.

    Raises
    ------
    CaseError
        For the first problem found, with the key path, the value and the rule.
    """
    checker = Checker(where, directory)
    check_structure(document, where)
    if document is None:
        raise case_error(where, "", ..., "the file is empty: it must be a mapping with sections "
                        + ", ".join(SECTIONS))
    if not isinstance(document, dict):
        raise case_error(where, "", ..., f"must be a mapping with sections {', '.join(SECTIONS)}, "
                        f"not {type(document).__name__}")
    for name in document:
        if not isinstance(name, str) or (name not in SCHEMA and name not in TOP_LEVEL
                                         and name != "curves"):
            raise checker.unknown("", str(name), [*SECTIONS, "curves", *TOP_LEVEL])
    resolved: dict[str, Any] = {}
    for name, spec in TOP_LEVEL.items():
        if document.get(name) is not None:
            resolved[name] = checker.check("", name, document[name], spec).strip() if isinstance(
                document[name], str) else checker.check("", name, document[name], spec)
    if document.get("curves") is not None and document.get("curve") is not None:
        raise case_error(where, "curves", ...,
                         "give curve (one curve) or curves (a list), not both")
    for section, keys in SCHEMA.items():
        if section == "curve" and document.get("curves") is not None:
            resolved["curves"] = _resolve_curves(checker, document["curves"], keys)
            continue
        resolved[section] = _resolve_section(checker, section, document.get(section), keys)
    check_combinations(resolved, where)
    return resolved


def _resolve_section(checker: Checker, section: str, given: Any, keys: dict[str, Key]) -> dict:
    """The keys of one section (``curve``, ``curves[2]``, ...) checked, defaults filled in."""
    if given is None:
        given = {}
    if not isinstance(given, dict):
        raise checker.error(section, given, "must be a mapping of keys")
    for name in given:
        if not isinstance(name, str) or name not in keys:
            raise checker.unknown(section, str(name), list(keys))
    values = {}
    for name, spec in keys.items():
        checked = checker.check(section, name, given.get(name, None), spec)
        values[name] = checked if checked is not None else copy.deepcopy(spec.default)

    def failing(name: str) -> str | None:
        """The selector in the chain of ``name``'s ``applies`` that rules it out, or None."""
        spec = keys[name]
        if spec.applies is None:
            return None
        selector, options = spec.applies
        if values[selector] not in options:
            return name
        return failing(selector)

    out = {}
    for name, spec in keys.items():
        fails = failing(name)
        if fails is not None:
            if given.get(name) is not None:
                selector, options = keys[fails].applies
                shown = ", ".join(o if isinstance(o, str) else yaml_word(o) for o in options)
                raise checker.error(f"{section}.{name}", given[name],
                                    f"does not apply to {section}.{selector} = "
                                    f"{yaml_word(values[selector])} (applies to: {shown})")
            continue
        if spec.kind == "ends":
            given_ends = values[name] or {}
            for side in given_ends:
                if side not in ("start", "end"):
                    raise checker.unknown(f"{section}.{name}", str(side), ["start", "end"])
            values[name] = {side: _resolve_section(checker, f"{section}.{name}.{side}",
                                                   given_ends.get(side), ENDS)
                            for side in ("start", "end")}
        out[name] = values[name]
    return out


def yaml_word(value: Any) -> str:
    """A value as YAML writes it: ``false`` for False, ``'line'`` for a string."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, str) else str(value)


def _resolve_curves(checker: Checker, given: Any, keys: dict[str, Key]) -> list[dict]:
    """The ``curves`` list: one ``curve`` section per curve."""
    if not isinstance(given, list) or not given:
        raise checker.error("curves", given, "must be a non-empty list of curve sections")
    if len(given) > MAX_CURVES:
        raise checker.error("curves", ..., f"lists {len(given)} curves: at most {MAX_CURVES}")
    return [_resolve_section(checker, f"curves[{i}]", item, keys) for i, item in enumerate(given)]


def curve_sections(resolved: dict) -> list[tuple[str, dict]]:
    """``(key, section)`` of every curve of a resolved case: ``curve`` or ``curves[i]``."""
    if "curves" in resolved:
        return [(f"curves[{i}]", c) for i, c in enumerate(resolved["curves"])]
    return [("curve", resolved["curve"])]


def check_combinations(resolved: dict, where: str) -> None:
    """Rules that involve several keys."""
    velocity, tangential, time = (resolved[s] for s in ("velocity", "tangential", "time"))
    for name, curve in curve_sections(resolved):
        _check_curve(curve, name, where)
    law = velocity["law"]
    if law in ("anisotropic", "forced"):
        if velocity.get("w") is None:
            raise case_error(where, "velocity.w", ..., f"is required for velocity.law: {law}")
    if law == "forced" and velocity.get("F") is None:
        raise case_error(where, "velocity.F", ..., "is required for velocity.law: forced")
    if law == "position":
        if (velocity.get("F") is None) == (velocity.get("force") is None):
            raise case_error(where, "velocity.F", velocity.get("F", ...), "give exactly one of "
                             "velocity.F and velocity.force for the position law")
        if velocity.get("force") is None:
            for key in ("p", "q"):
                if velocity.get(key) is not None:
                    raise case_error(where, f"velocity.{key}", velocity[key],
                                    "only applies with velocity.force")
    if law == "surface" and velocity.get("z") is None:
        raise case_error(where, "velocity.z", ..., "is required for velocity.law: surface")
    if time.get("tolerance") is not None and law in ("area-preserving", "length-preserving"):
        raise case_error(where, "time.tolerance", time["tolerance"], f"does not apply to the "
                         f"nonlocal law {law!r} (its constraint is kept step by step, which the "
                         "extrapolation of two step sizes would break): use time.step")
    if law in ("geodesic", "sharp-image") and velocity.get("image") is None:
        raise case_error(where, "velocity.image", ..., f"is required for velocity.law: {law}")
    if law == "sharp-image" and not velocity["F_min"] < velocity["F_max"]:
        raise case_error(where, "velocity.F_min", velocity["F_min"], "must be < velocity.F_max")
    if tangential["kind"] == "curvature-adjusted":
        shape = tangential["shape"]
        eps = tangential["epsilon"]
        if shape == "smoothed" and not 0.0 <= eps <= 1.0:
            raise case_error(where, "tangential.epsilon", eps,
                             "must be in [0, 1] for shape smoothed")
        if shape == "sqrt" and not eps > 0.0:
            raise case_error(where, "tangential.epsilon", eps, "must be > 0 for shape sqrt")
        if shape == "expression" and tangential.get("phi") is None:
            raise case_error(where, "tangential.phi", ..., "is required for shape: expression")
    if any(not curve["closed"] for _, curve in curve_sections(resolved)):
        if law in ("area-preserving", "length-preserving"):
            raise case_error(where, "velocity.law", law, "applies to closed curves only (the case "
                             "has an open curve)")
        if tangential["kind"] == "crystalline":
            raise case_error(where, "tangential.kind", "crystalline", "applies to closed curves "
                             "only (the case has an open curve): use curvature-adjusted")
    if time["end"] is None and time["stop_area_ratio"] is None and time["stop_stationary"] is None:
        raise case_error(where, "time.end", ..., "is required (or a stopping rule: "
                        "time.stop_area_ratio or time.stop_stationary)")
    output = resolved["output"]
    if output["every"] is not None and output["every_steps"] is not None:
        raise case_error(where, "output.every_steps", output["every_steps"],
                        "give output.every or output.every_steps, not both")


def _check_curve(curve: dict, name: str, where: str) -> None:
    """Rules that involve several keys of one curve section (``name`` is its key path)."""
    kind = curve["type"]
    if kind in CLOSED_TYPES and not curve["closed"]:
        kinds = ", ".join(t for t in CURVE_TYPES if t not in CLOSED_TYPES)
        raise case_error(where, f"{name}.closed", False, f"{name}.type {kind} is a closed curve; "
                         f"an open curve is of type {kinds}")
    if kind in OPEN_TYPES and curve["closed"]:
        raise case_error(where, f"{name}.closed", True, f"must be false for {name}.type: {kind} "
                         "(an open curve)")
    if not curve["closed"]:
        _check_open_curve(curve, name, where)
    if curve["type"] == "parametric":
        for key in ("x1", "x2"):
            if curve.get(key) is None:
                raise case_error(where, f"{name}.{key}", ...,
                                 "is required for curve.type: parametric")
    if curve["type"] == "file" and curve.get("file") is None:
        raise case_error(where, f"{name}.file", ..., "is required for curve.type: file")
    if curve["type"] == "exact":
        t_max = exact_solution_of({"curve": curve}, where).t_max
        if not curve["t0"] < t_max:
            raise case_error(where, f"{name}.t0", curve["t0"], f"must be < {t_max:g} for "
                             f"curve.exact: {curve['exact']} (the curve vanishes at t = {t_max:g})")
    if curve.get("placement") == "shape-function":
        if curve.get("placement_shape") == "expression" and curve.get("placement_phi") is None:
            raise case_error(where, f"{name}.placement_phi", ...,
                             "is required for placement_shape: expression")
        if curve["placement_shape"] == "smoothed" and not curve["placement_epsilon"] <= 1.0:
            raise case_error(where, f"{name}.placement_epsilon", curve["placement_epsilon"],
                             "must be in [0, 1] for placement_shape smoothed")


def _check_open_curve(curve: dict, name: str, where: str) -> None:
    """Rules of an open curve section: its type's keys and its end conditions."""
    if curve["placement"] != "uniform":
        raise case_error(where, f"{name}.placement", curve["placement"], "an open curve is placed "
                         "uniformly in its parameter: use placement: uniform")
    if curve["type"] == "segment":
        for key in ("from", "to"):
            if curve.get(key) is None:
                raise case_error(where, f"{name}.{key}", ..., "is required for curve.type: segment")
        if curve["from"] == curve["to"]:
            raise case_error(where, f"{name}.to", curve["to"], f"must differ from {name}.from")
    if curve["type"] == "arc" and curve["angles"][0] == curve["angles"][1]:
        raise case_error(where, f"{name}.angles", curve["angles"], "the first and last angle must "
                         "differ")
    for side, end in curve["ends"].items():
        key = f"{name}.ends.{side}"
        if end["condition"] == "moving":
            for part in ("x1", "x2"):
                if end.get(part) is None:
                    raise case_error(where, f"{key}.{part}", ..., "is required for a moving end")
        if end["condition"] == "slide":
            required = ("point", "direction") if end["wall"] == "line" else ("center", "radius")
            for part in required:
                if end.get(part) is None:
                    raise case_error(where, f"{key}.{part}", ..., f"is required for a slide end on "
                                     f"a {end['wall']}")
            if end["wall"] == "line" and end["direction"] == [0.0, 0.0]:
                raise case_error(where, f"{key}.direction", end["direction"], "must not be zero")


def exact_solution_of(resolved: dict, where: str = "case") -> exact.ExactSolution | None:
    """The exact solution a resolved case starts from, or None.

    ``curve.type: exact`` names it (``angenent-oval``: :func:`flow.exact.angenent_oval_solution`;
    ``wulff``: :func:`flow.exact.wulff_shape` of ``curve.sigma``); a ``circle`` under
    ``velocity.law`` ``curvature`` or ``power`` is :func:`flow.exact.circle_power`. The solution's
    time at the start of the run is ``curve.t0`` (0 for a circle).

    Raises
    ------
    CaseError
        ``curve.sigma`` that gives no smooth convex Wulff shape.
    """
    curve = resolved.get("curve")
    if curve is None:  # several curves (curves: [...]): no exact solution of the whole
        return None
    if curve["type"] == "exact":
        if curve["exact"] == "angenent-oval":
            return exact.angenent_oval_solution()
        if curve["exact"] == "abresch-langer":
            try:
                return exact.abresch_langer_solution(curve["m"], curve["n"])
            except ValueError as err:
                raise case_error(where, "curve.n", curve["n"], str(err)) from None
        try:
            return exact.wulff_shape(curve["sigma"])
        except ValueError as err:
            raise case_error(where, "curve.sigma", curve["sigma"],
                             "must" + str(err).rsplit(": must", 1)[-1]) from None
    velocity = resolved.get("velocity", {})
    if curve["type"] == "circle" and velocity.get("law") in ("curvature", "power"):
        gamma = velocity.get("gamma", 1.0) if velocity["law"] == "power" else 1.0
        return exact.circle_power(curve["radius"], gamma, curve["center"])
    return None


