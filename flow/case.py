"""Case files: YAML -> frozen, validated objects. All validation lives here.

A case is one YAML document with the sections ``curve``, ``velocity``,
``tangential``, ``time`` and ``output`` (and optional ``name``,
``description``). :data:`SCHEMA` holds every key with its default and rule;
:func:`load_case` checks a document against it before anything runs and
raises :class:`~flow.errors.CaseError` naming the file, the key path, the
value and the rule. :func:`resolve_case` returns the document with every
default filled in (written next to the output).
"""

from __future__ import annotations

import copy
import difflib
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from flow import exact, laws
from flow.errors import CaseError, ExpressionError, FlowError, GeometryError
from flow.expr import parse_expression
from flow.geometry import prepare_polygon
from flow.laws import NormalVelocity
from flow.solver import Cadence, TimeControl
from flow.tangential import Tangential, shape_function

CASE_FILE = "case.yaml"

POINT_FIELDS = ("curvature", "tangential_velocity", "local_length", "relative_local_length",
                "normal_velocity", "tangent_angle", "normal")
EDGE_FIELDS = ("edge_length", "edge_curvature", "edge_normal_velocity", "edge_tangent_angle")

CURVE_TYPES = ("circle", "ellipse", "fig3-left", "fig3-right", "parametric", "file")
PLACEMENTS = ("uniform", "shape-function", "crystalline")
SHAPES = ("uniform", "smoothed", "abs", "power", "sqrt", "expression")
TANGENTIAL_KINDS = ("none", "curvature-adjusted", "crystalline")
EDGE_DETECTORS = ("inverse-quadratic", "exponential")

# The test curves of Fig. 3 (Section 6), as expressions in u.
FIG3 = {
    "fig3-left": ("cos(2*pi*u)",
                  "0.7*sin(2*pi*u) + sin(cos(2*pi*u)) + (sin(6*pi*u)*sin(2*pi*u))**2"),
    "fig3-right": ("1.5*cos(2*pi*u)",
                   "1.5*(0.6*sin(2*pi*u) + 0.5*(sin(6*pi*u)*sin(2*pi*u))**2 "
                   "+ 0.4*sin(2*(1.5*cos(2*pi*u))**2) + 0.1*sin(3*exp(-1.5*cos(2*pi*u))))"),
}


@dataclass(frozen=True)
class Key:
    """One key of a section: its kind, default, the rule and where it applies.

    ``kind`` is one of ``number``, ``int``, ``str``, ``choice``, ``expr``, ``formula``,
    ``step``, ``pair``, ``box``, ``path``, ``bool``, ``fields``, ``text``.
    ``applies`` maps a selector key of the section to the values it applies for.
    """

    kind: str
    default: Any = None
    doc: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    choices: tuple[str, ...] = ()
    variables: tuple[str, ...] = ()
    applies: tuple[str, tuple[str, ...]] | None = None


def _only(selector: str, *values: str) -> tuple[str, tuple[str, ...]]:
    return (selector, values)


SCHEMA: dict[str, dict[str, Key]] = {
    "curve": {
        "type": Key("choice", "ellipse", "initial curve", choices=CURVE_TYPES),
        "points": Key("int", 100, "number of vertices N (for a file: default its own count)",
                      low=3),
        "radius": Key("number", 1.0, "circle radius", low=0, low_open=True,
                      applies=_only("type", "circle")),
        "center": Key("pair", [0.0, 0.0], "centre of the circle or ellipse",
                      applies=_only("type", "circle", "ellipse")),
        "a": Key("number", 3.0, "semi-axis along x1", low=0, low_open=True,
                 applies=_only("type", "ellipse")),
        "b": Key("number", 1.0, "semi-axis along x2", low=0, low_open=True,
                 applies=_only("type", "ellipse")),
        "x1": Key("expr", None, "x1(u), u in [0, 1]", variables=("u",),
                  applies=_only("type", "parametric")),
        "x2": Key("expr", None, "x2(u), u in [0, 1]", variables=("u",),
                  applies=_only("type", "parametric")),
        "file": Key("path", None, "points: CSV/TXT with two columns, or a polyline mesh",
                    applies=_only("type", "file")),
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
    },
    "velocity": {
        "law": Key("choice", "curvature", "normal velocity law", choices=tuple(laws.LAWS)),
        "gamma": Key("number", 1.0, "exponent of the power law", low=0, low_open=True,
                     applies=_only("law", "power")),
        "epsilon": Key("number", 1e-3, "regularization of |k|^-1 for sublinear laws (Remark 1)",
                       low=0, low_open=True, applies=_only("law", "power", "affine")),
        "w": Key("expr", None, "w(x1, x2, nu, k)", variables=laws.W_VARIABLES,
                 applies=_only("law", "anisotropic", "forced", "expression")),
        "F": Key("expr", None, "F(x1, x2, nu)", variables=laws.F_VARIABLES,
                 applies=_only("law", "forced", "position", "expression")),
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
        "edge": Key("choice", "inverse-quadratic", "f(s) = 1/(1+s^2) or exp(-s)",
                    choices=EDGE_DETECTORS, applies=_only("law", "geodesic")),
        "smoothing": Key("number", 0.02, "Gaussian smoothing of I before the gradient (length)",
                         low=0, applies=_only("law", "geodesic")),
        "edge_scale": Key("number", 1.0, "s = |grad I| / edge_scale", low=0, low_open=True,
                          applies=_only("law", "geodesic")),
        "F_max": Key("number", 30.0, "force on black (background)",
                     applies=_only("law", "sharp-image")),
        "F_min": Key("number", -30.0, "force on white (object)",
                     applies=_only("law", "sharp-image")),
    },
    "tangential": {
        "kind": Key("choice", "curvature-adjusted", "tangential velocity",
                    choices=TANGENTIAL_KINDS),
        "shape": Key("choice", "smoothed", "shape function phi", choices=SHAPES,
                     applies=_only("kind", "curvature-adjusted")),
        "epsilon": Key("number", 0.1, "eps of smoothed (in [0, 1]) or sqrt (> 0)", low=0,
                       applies=_only("kind", "curvature-adjusted")),
        "p": Key("number", 2.0 / 3.0, "p of |k|^p", low=0, low_open=True,
                 applies=_only("kind", "curvature-adjusted")),
        "phi": Key("expr", None, "phi(k) for shape: expression", variables=("k",),
                   applies=_only("kind", "curvature-adjusted")),
        "kappa1": Key("number", 100.0, "omega = kappa1 + kappa2 <k beta>", low=0,
                      applies=_only("kind", "curvature-adjusted")),
        "kappa2": Key("number", 100.0, "omega = kappa1 + kappa2 <k beta>", low=0,
                      applies=_only("kind", "curvature-adjusted")),
    },
    "time": {
        "step": Key("step", "0.1 * N**-2", "fixed step (number or formula in N) or 'adaptive'"),
        "lambda": Key("number", 1.0, "lambda of the adaptive step (5.1)", low=0, low_open=True),
        "end": Key("number", None, "end time (the last step lands on it)", low=0),
        "stop_area_ratio": Key("formula", None, "stop when A/A0 < this (formula in N, tau)",
                               variables=("N", "tau")),
        "stop_stationary": Key("formula", None,
                               "stop when |A/A_prev - 1| and |L/L_prev - 1| < this",
                               variables=("N", "tau")),
        "max_steps": Key("int", 100_000_000, "give up after this many steps", low=1),
        "collapse_ratio": Key("number", 1e-6, "an edge below this * L/N is a breakdown",
                              low=0, low_open=True),
        "min_step": Key("number", 1e-14, "an adaptive step below this is a breakdown",
                        low=0, low_open=True),
    },
    "output": {
        "every": Key("number", None, "snapshot every this much simulation time (tau-hat)",
                     low=0, low_open=True),
        "every_steps": Key("int", None, "snapshot every this many steps", low=1),
        "fields": Key("fields", list(POINT_FIELDS), "point arrays written to each VTP"),
        "directory": Key("path", "output", "output directory, inside the case directory"),
    },
}

TOP_LEVEL = {"name": Key("text", None, "a title"), "description": Key("text", None, "notes")}
SECTIONS = tuple(SCHEMA)


@dataclass(frozen=True, eq=False)
class Case:
    """A validated case, ready to run.

    Attributes
    ----------
    file : Path
        The case file (``CASE_DIR/case.yaml``).
    resolved : dict
        The document with every default filled in (plain YAML data).
    x0 : ndarray of shape (N, 2)
        Initial polygon, counter-clockwise.
    law, tangential, time, cadence
        What :func:`flow.solver.evolve` needs.
    fields : tuple of str
        Point arrays to write.
    output_dir : Path
    """

    file: Path
    resolved: dict
    x0: np.ndarray
    law: NormalVelocity
    tangential: Tangential
    time: TimeControl
    cadence: Cadence
    fields: tuple[str, ...]
    output_dir: Path

    @property
    def directory(self) -> Path:
        return self.file.parent


def _display(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def case_file(path: str | Path) -> Path:
    """The case file of a case directory (or the file itself)."""
    path = Path(path)
    return path / CASE_FILE if path.is_dir() else path


def read_document(file: Path, where: str) -> Any:
    """``yaml.safe_load`` of ``file`` with errors as :class:`CaseError` (line and column)."""
    if not file.exists():
        raise CaseError(where, "", ..., "file not found")
    try:
        text = file.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise CaseError(where, "", ..., f"cannot be read: {err}") from None
    try:
        return yaml.safe_load(text)
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark
        at = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        raise CaseError(where, "", ..., f"YAML syntax error at {at}{err.problem}") from None
    except yaml.YAMLError as err:
        raise CaseError(where, "", ..., f"YAML error: {err}") from None


def parse_override(text: str) -> tuple[str, Any]:
    """``'time.end=0.5'`` -> ``('time.end', 0.5)`` (the value is read as YAML)."""
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise CaseError("--set", "", text, "must be KEY=VALUE, e.g. time.end=0.5")
    try:
        parsed = yaml.safe_load(value) if value.strip() else None
    except yaml.YAMLError:
        parsed = value
    return key, parsed


def apply_overrides(document: dict, overrides: Sequence[str] | Mapping[str, Any],
                    where: str = "--set") -> dict:
    """Set dotted keys (``{'time.end': 0.5}`` or ``['time.end=0.5']``) in a copy of ``document``."""
    document = copy.deepcopy(document)
    items = overrides.items() if isinstance(overrides, Mapping) else map(parse_override, overrides)
    for key, value in items:
        parts = key.split(".")
        node = document
        for depth, part in enumerate(parts[:-1]):
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            if not isinstance(child, dict):
                raise CaseError(where, ".".join(parts[: depth + 1]), child, "is not a section")
            node = child
        node[parts[-1]] = value
    return document


class _Checker:
    """Checks values against :data:`SCHEMA`, raising CaseError with the file and key path."""

    def __init__(self, where: str, directory: Path) -> None:
        self.where = where
        self.directory = directory

    def error(self, key: str, value: Any, rule: str) -> CaseError:
        return CaseError(self.where, key, value, rule)

    def unknown(self, key: str, name: str, known: Sequence[str]) -> CaseError:
        close = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
        hint = f" (did you mean {close[0]!r}?)" if close else f" (known: {', '.join(known)})"
        path = f"{key}.{name}" if key else name
        return CaseError(self.where, "", ..., f"unknown key {path!r}{hint}")

    def number(self, key: str, value: Any, spec: Key) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float, str)):
            raise self.error(key, value, "must be a number")
        try:
            number = float(value)
        except (ValueError, OverflowError):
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
        if spec.high is not None and not number <= spec.high:
            raise self.error(key, value, f"must be <= {spec.high:g}")

    def integer(self, key: str, value: Any, spec: Key) -> int:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(key, value, "must be an integer")
        if isinstance(value, float) and not (math.isfinite(value) and value.is_integer()):
            raise self.error(key, value, "must be an integer")
        number = int(value)
        self.bounds(key, value, number, spec)
        return number

    def expression(self, key: str, value: Any, variables: Sequence[str]):
        if isinstance(value, bool) or not isinstance(value, (str, int, float)):
            raise self.error(key, value, f"must be an expression in {', '.join(variables)}")
        try:
            return parse_expression(str(value), variables, where=f"{self.where}: {key}")
        except ExpressionError as err:
            raise CaseError(self.where, key, value, _rule_of(err, str(value))) from None

    def check(self, section: str, name: str, value: Any, spec: Key) -> Any:
        key = f"{section}.{name}"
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
            numbers = [self.number(f"{key}[{i}]", v, Key("number")) for i, v in enumerate(value)]
            if kind == "box" and not (numbers[0] < numbers[1] and numbers[2] < numbers[3]):
                raise self.error(key, value, "must be [x1min, x1max, x2min, x2max] with min < max")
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
    checker = _Checker(where, directory)
    if document is None:
        raise CaseError(where, "", ..., "the file is empty: it must be a mapping with sections "
                        + ", ".join(SECTIONS))
    if not isinstance(document, dict):
        raise CaseError(where, "", ..., f"must be a mapping with sections {', '.join(SECTIONS)}, "
                        f"not {type(document).__name__}")
    for name in document:
        if not isinstance(name, str) or (name not in SCHEMA and name not in TOP_LEVEL):
            raise checker.unknown("", str(name), [*SECTIONS, *TOP_LEVEL])
    resolved: dict[str, Any] = {}
    for name, spec in TOP_LEVEL.items():
        if document.get(name) is not None:
            resolved[name] = checker.check("", name, document[name], spec).strip() if isinstance(
                document[name], str) else checker.check("", name, document[name], spec)
    for section, keys in SCHEMA.items():
        given = document.get(section)
        if given is None:
            given = {}
        if not isinstance(given, dict):
            raise CaseError(where, section, given, "must be a mapping of keys")
        for name in given:
            if not isinstance(name, str) or name not in keys:
                raise checker.unknown(section, str(name), list(keys))
        values = {}
        for name, spec in keys.items():
            value = given.get(name, None)
            checked = checker.check(section, name, value, spec)
            values[name] = checked if checked is not None else copy.deepcopy(spec.default)
        out = {}
        for name, spec in keys.items():
            applies = spec.applies is None or values[spec.applies[0]] in spec.applies[1]
            if not applies:
                if given.get(name) is not None:
                    selector, options = spec.applies
                    raise CaseError(where, f"{section}.{name}", given[name],
                                    f"does not apply to {section}.{selector} = "
                                    f"{values[selector]!r} (applies to: {', '.join(options)})")
                continue
            out[name] = values[name]
        resolved[section] = out
    _check_combinations(resolved, where)
    return resolved


def _check_combinations(resolved: dict, where: str) -> None:
    """Rules that involve several keys."""
    curve, velocity, tangential, time = (resolved[s] for s in ("curve", "velocity", "tangential",
                                                               "time"))
    if curve["type"] == "parametric":
        for key in ("x1", "x2"):
            if curve.get(key) is None:
                raise CaseError(where, f"curve.{key}", ..., "is required for curve.type: parametric")
    if curve["type"] == "file" and curve.get("file") is None:
        raise CaseError(where, "curve.file", ..., "is required for curve.type: file")
    if curve.get("placement") == "shape-function" and curve.get("placement_shape") == "expression":
        if curve.get("placement_phi") is None:
            raise CaseError(where, "curve.placement_phi", ...,
                            "is required for placement_shape: expression")
    law = velocity["law"]
    if law in ("anisotropic", "forced"):
        if velocity.get("w") is None:
            raise CaseError(where, "velocity.w", ..., f"is required for velocity.law: {law}")
    if law == "forced" and velocity.get("F") is None:
        raise CaseError(where, "velocity.F", ..., "is required for velocity.law: forced")
    if law == "position":
        if (velocity.get("F") is None) == (velocity.get("force") is None):
            raise CaseError(where, "velocity.F", velocity.get("F", ...),
                            "give exactly one of velocity.F and velocity.force for the position law")
        if velocity.get("force") is None:
            for key in ("p", "q"):
                if velocity.get(key) is not None:
                    raise CaseError(where, f"velocity.{key}", velocity[key],
                                    "only applies with velocity.force")
    if law in ("geodesic", "sharp-image") and velocity.get("image") is None:
        raise CaseError(where, "velocity.image", ..., f"is required for velocity.law: {law}")
    if law == "sharp-image" and not velocity["F_min"] < velocity["F_max"]:
        raise CaseError(where, "velocity.F_min", velocity["F_min"], "must be < velocity.F_max")
    if tangential["kind"] == "curvature-adjusted":
        shape = tangential["shape"]
        eps = tangential["epsilon"]
        if shape == "smoothed" and not 0.0 <= eps <= 1.0:
            raise CaseError(where, "tangential.epsilon", eps, "must be in [0, 1] for shape smoothed")
        if shape == "sqrt" and not eps > 0.0:
            raise CaseError(where, "tangential.epsilon", eps, "must be > 0 for shape sqrt")
        if shape == "expression" and tangential.get("phi") is None:
            raise CaseError(where, "tangential.phi", ..., "is required for shape: expression")
    if curve.get("placement") == "shape-function":
        if curve["placement_shape"] == "smoothed" and not curve["placement_epsilon"] <= 1.0:
            raise CaseError(where, "curve.placement_epsilon", curve["placement_epsilon"],
                            "must be in [0, 1] for placement_shape smoothed")
    if time["end"] is None and time["stop_area_ratio"] is None and time["stop_stationary"] is None:
        raise CaseError(where, "time.end", ..., "is required (or a stopping rule: "
                        "time.stop_area_ratio or time.stop_stationary)")
    output = resolved["output"]
    if output["every"] is not None and output["every_steps"] is not None:
        raise CaseError(where, "output.every_steps", output["every_steps"],
                        "give output.every or output.every_steps, not both")


def _inside(directory: Path, relative: str, where: str, key: str) -> Path:
    path = (directory / relative).resolve()
    base = directory.resolve()
    if path != base and base not in path.parents:
        raise CaseError(where, key, relative, "must stay inside the case directory")
    return path


def _parametric(x1: str, x2: str, where: str) -> Callable[[np.ndarray], np.ndarray]:
    e1 = parse_expression(x1, ("u",), where=f"{where}: curve.x1")
    e2 = parse_expression(x2, ("u",), where=f"{where}: curve.x2")

    def curve(u: np.ndarray) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        return np.stack([np.broadcast_to(e1.evaluate(u=u), u.shape),
                         np.broadcast_to(e2.evaluate(u=u), u.shape)], axis=1)

    return curve


def _read_points(path: Path, where: str) -> np.ndarray:
    """Points from CSV/TXT (two columns) or a polyline mesh (pyvista/meshio)."""
    if not path.exists():
        raise CaseError(where, "curve.file", str(path.name), "file not found")
    suffix = path.suffix.lower()
    if suffix in (".csv", ".txt", ".dat", ".xy"):
        try:
            text = path.read_text(encoding="utf-8")
            rows = []
            for line in text.splitlines():
                line = line.strip()
                if not line or line.startswith("#"):
                    continue
                parts = [p for p in line.replace(",", " ").replace(";", " ").split()]
                try:
                    rows.append([float(p) for p in parts[:2]] if len(parts) >= 2 else None)
                except ValueError:
                    if rows:
                        raise
                    continue  # a header line
                if rows[-1] is None:
                    raise ValueError(f"line {line!r} has fewer than two columns")
            points = np.array(rows, dtype=float)
        except (ValueError, UnicodeDecodeError) as err:
            raise CaseError(where, "curve.file", path.name,
                            f"must hold two numeric columns x1, x2: {err}") from None
    else:
        import pyvista as pv

        try:
            mesh = pv.read(path)
        except Exception as err:  # noqa: BLE001 - readers raise many types
            raise CaseError(where, "curve.file", path.name,
                            f"cannot be read as a mesh: {err}") from None
        points = np.asarray(mesh.points, dtype=float)[:, :2]
    if points.ndim != 2 or points.shape[0] < 3:
        raise CaseError(where, "curve.file", path.name, "must hold at least 3 points")
    if np.allclose(points[0], points[-1]):
        points = points[:-1]
    return points


def _resample_closed(points: np.ndarray, n: int) -> np.ndarray:
    """N points uniform in arc length along the closed polyline, the last at its first point."""
    closed = np.vstack([points, points[:1]])
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(closed, axis=0).T))])
    target = s[-1] * np.arange(1, n + 1) / n
    return np.stack([np.interp(target, s, closed[:, 0]), np.interp(target, s, closed[:, 1])],
                    axis=1)


def build_curve(curve: dict, where: str, directory: Path) -> np.ndarray:
    """The initial polygon of the ``curve`` section (not yet oriented or checked)."""
    from flow import placement

    kind = curve["type"]
    n = curve["points"]
    if kind == "file":
        return _read_points(directory / curve["file"], where)
    if kind == "circle":
        r = curve["radius"]
        cx, cy = curve["center"]
        z = _parametric(f"{cx!r} + {r!r}*cos(2*pi*u)", f"{cy!r} + {r!r}*sin(2*pi*u)", where)
    elif kind == "ellipse":
        cx, cy = curve["center"]
        z = _parametric(f"{cx!r} + {curve['a']!r}*cos(2*pi*u)",
                        f"{cy!r} + {curve['b']!r}*sin(2*pi*u)", where)
    elif kind in FIG3:
        z = _parametric(*FIG3[kind], where)
    else:
        z = _parametric(curve["x1"], curve["x2"], where)
    how = curve["placement"]
    if how == "uniform":
        return z(np.arange(1, n + 1) / n)
    if how == "crystalline":
        return placement.place_crystalline(z, n)
    shape = shape_function(curve["placement_shape"], epsilon=curve["placement_epsilon"],
                           p=curve["placement_p"], phi=curve.get("placement_phi"),
                           where=f"{where}: curve.placement_phi")
    return placement.place_by_shape(z, n, shape)


def load_image(path: Path, where: str, invert: bool) -> np.ndarray:
    """A grayscale image in [0, 1] (row 0 on top)."""
    if not path.exists():
        raise CaseError(where, "velocity.image", path.name, "file not found")
    import imageio.v3 as iio

    try:
        data = np.asarray(iio.imread(path), dtype=float)
    except Exception as err:  # noqa: BLE001 - image plugins raise many types
        raise CaseError(where, "velocity.image", path.name, f"is not a readable image: {err}") from None
    if data.ndim == 3:
        data = data[..., :3].mean(axis=2) if data.shape[2] >= 3 else data[..., 0]
    if data.ndim != 2 or min(data.shape) < 2:
        raise CaseError(where, "velocity.image", path.name,
                        f"must be a 2D image of at least 2x2 pixels, got shape {data.shape}")
    top = float(data.max())
    if top > 1.0:
        data = data / (65535.0 if top > 255.0 else 255.0)
    return 1.0 - data if invert else data


def build_law(velocity: dict, where: str, directory: Path) -> NormalVelocity:
    """The normal velocity law of the ``velocity`` section."""
    law = velocity["law"]
    try:
        if law == "curvature":
            return laws.curvature()
        if law == "power":
            return laws.power(velocity["gamma"], velocity["epsilon"])
        if law == "affine":
            return laws.affine(velocity["epsilon"])
        if law == "anisotropic":
            return laws.anisotropic(velocity["w"])
        if law == "forced":
            return laws.forced(velocity["w"], velocity["F"])
        if law == "position":
            if velocity.get("force"):
                extra = {k: velocity[k] for k in ("p", "q") if velocity.get(k) is not None}
                return laws.position(force=velocity["force"], **extra)
            return laws.position(F=velocity["F"])
        if law == "expression":
            return laws.expression(velocity.get("w") or "1", velocity.get("F") or "0")
        image = load_image(directory / velocity["image"], where, velocity["invert"])
        if law == "geodesic":
            return laws.geodesic(image, velocity["domain"], velocity["edge"],
                                 velocity["smoothing"], velocity["edge_scale"])
        return laws.sharp_image(image, velocity["domain"], velocity["F_max"], velocity["F_min"])
    except ExpressionError as err:
        raise CaseError(where, "velocity", ..., str(err)) from None


def build_tangential(tangential: dict, where: str) -> Tangential:
    """The tangential velocity of the ``tangential`` section."""
    kind = tangential["kind"]
    if kind != "curvature-adjusted":
        return Tangential(kind)
    shape = shape_function(tangential["shape"], epsilon=tangential["epsilon"],
                           p=tangential["p"], phi=tangential.get("phi"),
                           where=f"{where}: tangential.phi")
    return Tangential(kind, shape, tangential["kappa1"], tangential["kappa2"])


def _formula(value, variables: dict, where: str, key: str) -> float:
    if value is None:
        return 0.0
    if isinstance(value, str):
        result = float(parse_expression(value, tuple(variables), where=f"{where}: {key}")
                       .evaluate(**variables))
    else:
        result = float(value)
    if not (result > 0 and math.isfinite(result)):
        raise CaseError(where, key, value, f"gives {result!r}: must be > 0")
    return result


def build_time(time: dict, n: int, where: str) -> TimeControl:
    """The time control of the ``time`` section for a polygon of ``n`` vertices."""
    step = time["step"]
    tau = None
    if step != "adaptive":
        tau = _formula(step, {"N": float(n)}, where, "time.step")
    env = {"N": float(n), "tau": tau if tau is not None else 0.0}
    end = time["end"] if time["end"] is not None else math.inf
    return TimeControl(
        step=tau, lam=time["lambda"], end=end,
        stop_area_ratio=_formula(time["stop_area_ratio"], env, where, "time.stop_area_ratio"),
        stop_stationary=_formula(time["stop_stationary"], env, where, "time.stop_stationary"),
        max_steps=time["max_steps"], collapse_ratio=time["collapse_ratio"],
        min_step=time["min_step"])


def load_case(path: str | Path, overrides: Sequence[str] | Mapping[str, Any] = (),
              *, output: str | Path | None = None) -> Case:
    """Read, validate and build a case.

    Parameters
    ----------
    path : str or Path
        A case directory (holding ``case.yaml``) or a case file.
    overrides : sequence of ``'key.path=value'`` or mapping
        Values that replace the file's for this run (``--set``).
    output : str or Path, optional
        Output directory (``--output``); default ``output.directory`` inside the case directory.

    Raises
    ------
    CaseError
        The file, the key path, the value and the rule of the first problem found.
    """
    file = case_file(path)
    where = _display(file)
    document = read_document(file, where)
    if isinstance(document, dict) and overrides:
        document = apply_overrides(document, overrides)
    return build_case(document, file, where, output=output)


def build_case(document: Any, file: Path, where: str, *, output: str | Path | None = None) -> Case:
    """Validate an already loaded document (see :func:`load_case`)."""
    directory = file.parent
    points_given = isinstance(document, dict) and isinstance(document.get("curve"), dict) and (
        "points" in document["curve"])
    resolved = resolve_case(document, where, directory)
    curve = resolved["curve"]
    try:
        x = build_curve(curve, where, directory)
        if curve["type"] == "file":
            if points_given:
                x = _resample_closed(x, curve["points"])
            else:
                curve["points"] = int(x.shape[0])
        x0, _ = prepare_polygon(x)
    except GeometryError as err:
        raise CaseError(where, "curve", ..., f"the initial curve is not usable: {err}") from None
    except ExpressionError as err:
        raise CaseError(where, "curve", ..., str(err)) from None
    except FlowError as err:
        if isinstance(err, CaseError):
            raise
        raise CaseError(where, "curve", ..., str(err)) from None
    law = build_law(resolved["velocity"], where, directory)
    tangential = build_tangential(resolved["tangential"], where)
    time = build_time(resolved["time"], x0.shape[0], where)
    out = resolved["output"]
    if output is None:
        output_dir = _inside(directory, out["directory"], where, "output.directory")
    else:
        output_dir = Path(output).resolve()
    cadence = Cadence(every=out["every"], every_steps=out["every_steps"])
    return Case(file=file, resolved=resolved, x0=x0, law=law, tangential=tangential, time=time,
                cadence=cadence, fields=tuple(out["fields"]), output_dir=output_dir)


def starter_case() -> str:
    """A commented starter ``case.yaml`` (``flow new``)."""
    return STARTER


STARTER = """\
# A flow case: a closed plane curve moving by beta = w(x, nu, k) k + F(x, nu),
# with grid points steered by the curvature adjusted tangential velocity of
# Sevcovic & Yazaki (2011). Run it with `flow run THIS_DIRECTORY`.
name: starter
curve:
  type: fig3-left          # circle | ellipse | fig3-left | fig3-right | parametric | file
  points: 100              # N
  placement: uniform       # uniform (x_i = z(i/N)) | shape-function | crystalline
velocity:
  law: curvature           # curvature | power | affine | anisotropic | forced | position |
                           # geodesic | sharp-image | expression
tangential:
  kind: curvature-adjusted # none | curvature-adjusted | crystalline
  shape: smoothed          # uniform | smoothed | abs | power | sqrt | expression
  epsilon: 0.1
  kappa1: 100
  kappa2: 100
time:
  step: 0.1 * N**-2        # a number, a formula in N, or adaptive
  stop_area_ratio: 10 * tau  # stop when A/A0 < delta (formula in N and tau)
  end: 2.0
output:
  every: 0.001             # snapshot cadence in simulation time (tau-hat)
"""
