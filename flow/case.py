"""Case files: YAML -> frozen, validated objects. All validation lives here.

A case is one YAML document with the sections ``curve``, ``velocity``,
``tangential``, ``time`` and ``output`` (and optional ``name``,
``description``). :data:`SCHEMA` holds every key with its default and rule;
:func:`load_case` checks a document against it before anything runs and
raises :class:`~flow.errors.CaseError` naming the file, the key path, the
value and the rule. :func:`resolve_case` returns the document with every
default filled in (written next to the output).

Files and ``--set`` values are read as YAML 1.2 (core schema; :func:`parse_yaml`), and every
quantity they control is bounded before work starts (the ``MAX_*`` and ``MIN_*`` constants,
listed in README "Limits"): file sizes before reading, YAML nesting, values and digits while
parsing, image pixels from the header before decoding, the Gaussian kernel, the geometry,
the step count ``time.end / time.step`` and the snapshot count before the curve is built.
Curve files may hold several curves (:func:`read_curves`).
"""

from __future__ import annotations

import contextlib
import copy
import inspect
import io
import math
import re
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import yaml

from flow import laws
from flow.errors import CaseError, ExpressionError, FlowError, GeometryError
from flow.expr import parse_expression
from flow.geometry import prepare_polygon
# The schema's names are also flow.case's (they were defined here before flow.schema).
from flow.schema import (  # noqa: F401 - re-exported
    EDGE_FIELDS,
    ENDS,
    MAX_COORDINATE,
    MAX_CURVES,
    MAX_INT,
    MAX_NESTING,
    MAX_NODES,
    MAX_POINTS,
    MAX_SNAPSHOTS,
    MAX_STEPS,
    MIN_SIZE,
    POINT_FIELDS,
    SCHEMA,
    SECTIONS,
    TOP_LEVEL,
    Key,
    case_error,
    check_structure,
    curve_sections,
    display_path,
    exact_solution_of,
    resolve_case,
    shown,
)
from flow.laws import NormalVelocity
from flow.solver import Cadence, TimeControl, TopologyControl
from flow.state import State, orient_by_nesting
from flow.surfaces import first_undefined
from flow.tangential import Tangential, shape_function

CASE_FILE = "case.yaml"

# The test curves of Fig. 3 (Section 6), as expressions in u.
FIG3 = {
    "fig3-left": ("cos(2*pi*u)",
                  "0.7*sin(2*pi*u) + sin(cos(2*pi*u)) + (sin(6*pi*u)*sin(2*pi*u))**2"),
    "fig3-right": ("1.5*cos(2*pi*u)",
                   "1.5*(0.6*sin(2*pi*u) + 0.5*(sin(6*pi*u)*sin(2*pi*u))**2 "
                   "+ 0.4*sin(2*(1.5*cos(2*pi*u))**2) + 0.1*sin(3*exp(-1.5*cos(2*pi*u))))"),
}



@dataclass(frozen=True, eq=False)
class Case:
    """A validated case, ready to run.

    Attributes
    ----------
    file : Path
        The case file (``CASE_DIR/case.yaml``).
    resolved : dict
        The document with every default filled in (plain YAML data).
    state : State
        The initial curves: simple, disjoint, the closed ones oriented by nesting (an outer
        boundary counter-clockwise, a hole clockwise), the open ones as given.
    law, tangential, time, cadence
        What :func:`flow.solver.evolve` needs.
    fields : tuple of str
        Point arrays to write.
    output_dir : Path
    reversed_curves : tuple of bool
        Per curve: True if the input ran the other way and was reversed.
    turning : tuple of float
        Per curve: the total turning of the tangent the run keeps (+-2 pi m).
    embedded : tuple of bool
        Per curve: simple (self-intersections are refused and a breakdown).
    ends : dict
        The end conditions of the open curves, ``curve id -> (start, end)``
        (:class:`flow.ends.End`), for ``evolve(..., ends=case.ends)``.
    """

    file: Path
    resolved: dict
    state: State
    law: NormalVelocity
    tangential: Tangential
    time: TimeControl
    cadence: Cadence
    fields: tuple[str, ...]
    output_dir: Path
    reversed_curves: tuple[bool, ...] = ()
    turning: tuple[float, ...] = ()
    embedded: tuple[bool, ...] = ()
    topology: TopologyControl = TopologyControl()
    ends: Mapping[int, tuple] = field(default_factory=dict)

    @property
    def directory(self) -> Path:
        return self.file.parent

    @property
    def x0(self) -> np.ndarray:
        """The initial points of all curves, shape (M, 2) (one curve: its polygon)."""
        return self.state.x

    @property
    def reoriented(self) -> bool:
        """True if an input curve was reversed to follow the orientation rule."""
        return any(self.reversed_curves)


def case_file(path: str | Path) -> Path:
    """The case file of a case directory (or the file itself)."""
    path = Path(path)
    return path / CASE_FILE if path.is_dir() else path


#: Largest case or study file, and largest ``--set`` value (checked before reading).
MAX_CASE_BYTES = 256 * 1024
#: Most characters of a number written in YAML (Python refuses to convert 4300 digits).
MAX_NUMBER_DIGITS = 1000


class _Limit(Exception):
    """A YAML document over one of the limits, found while it is composed (before it is built)."""

    def __init__(self, rule: str) -> None:
        super().__init__(rule)
        self.rule = rule


# YAML 1.2 core schema (https://yaml.org/spec/1.2.2/#1023-core-schema): PyYAML implements
# YAML 1.1, where `1:30` is 90 (base 60), `010` is 8, `yes`/`no`/`on`/`off` are booleans and
# `2001-01-01` is a date. A case is read with the 1.2 rules: those are plain strings (and are
# then refused by the key's rule), `010` is 10, `0o17` is 15 and `0x1F` is 31.
_INT_RE = re.compile(r"[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+")
_FLOAT_RE = re.compile(r"[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?"
                       r"|[-+]?\.(inf|Inf|INF)|\.(nan|NaN|NAN)")
_BOOL_RE = re.compile(r"true|True|TRUE|false|False|FALSE")
_NULL_RE = re.compile(r"~|null|Null|NULL|")


class _Loader(yaml.SafeLoader):
    """``yaml.SafeLoader`` with YAML 1.2 core-schema scalars, limits and no duplicate keys.

    The limits (:data:`MAX_NESTING`, :data:`MAX_NODES`, :data:`MAX_NUMBER_DIGITS`) are
    checked while the document is composed, so a document over them costs no more than the
    limit before it is refused. YAML would keep the last of two equal keys silently: refused.
    """

    yaml_implicit_resolvers: ClassVar[dict] = {}

    def __init__(self, stream) -> None:
        super().__init__(stream)
        self._depth = 0
        self._nodes = 0

    def compose_node(self, parent, index):
        collection = self.check_event(yaml.SequenceStartEvent, yaml.MappingStartEvent)
        if not self.check_event(yaml.AliasEvent):
            self._nodes += 1
            if self._nodes > MAX_NODES:
                raise _Limit(f"more than {MAX_NODES} values (the limit of a case file)")
        if collection:
            self._depth += 1
            if self._depth > MAX_NESTING:
                raise _Limit(f"values are nested more than {MAX_NESTING} levels deep")
        try:
            return super().compose_node(parent, index)
        finally:
            if collection:
                self._depth -= 1

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            self.flatten_mapping(node)
            seen: dict = {}
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:  # unhashable: SafeLoader reports it below
                    continue
                if first is not None:
                    mark = key_node.start_mark
                    raise _DuplicateKey(key, first, mark)
                seen[key] = key_node.start_mark
        return super().construct_mapping(node, deep=deep)

    def _number_text(self, node) -> str:
        text = self.construct_scalar(node)
        if len(text) > MAX_NUMBER_DIGITS:
            line = node.start_mark.line + 1
            raise _Limit(f"a number has too many digits ({len(text)} characters at line "
                         f"{line}; at most {MAX_NUMBER_DIGITS})")
        return text

    def construct_yaml12_int(self, node) -> int:
        text = self._number_text(node)
        if not _INT_RE.fullmatch(text):
            raise yaml.constructor.ConstructorError(
                None, None, f"{text!r} is not a YAML 1.2 integer", node.start_mark)
        if text.startswith("0o"):
            return int(text, 8)
        if text.startswith("0x"):
            return int(text, 16)
        return int(text)

    def construct_yaml12_float(self, node) -> float:
        text = self._number_text(node)
        if not _FLOAT_RE.fullmatch(text) and not _INT_RE.fullmatch(text):
            raise yaml.constructor.ConstructorError(
                None, None, f"{text!r} is not a YAML 1.2 float", node.start_mark)
        lower = text.lower()
        if lower.endswith(".inf"):
            return -math.inf if lower.startswith("-") else math.inf
        if lower == ".nan":
            return math.nan
        if lower.startswith(("0o", "0x")):
            return float(self.construct_yaml12_int(node))
        return float(text)

    def construct_yaml12_bool(self, node) -> bool:
        text = self.construct_scalar(node)
        if not _BOOL_RE.fullmatch(text):
            raise yaml.constructor.ConstructorError(
                None, None, f"{text!r} is not a YAML 1.2 boolean (true or false)",
                node.start_mark)
        return text.lower() == "true"


for _tag, _regex, _first in [
        ("tag:yaml.org,2002:bool", _BOOL_RE, "tTfF"),
        ("tag:yaml.org,2002:int", _INT_RE, "-+0123456789"),
        ("tag:yaml.org,2002:float", _FLOAT_RE, "-+0123456789."),
        ("tag:yaml.org,2002:null", _NULL_RE, ["~", "n", "N", ""])]:
    _Loader.add_implicit_resolver(_tag, re.compile(rf"^(?:{_regex.pattern})$"), list(_first))
_Loader.add_constructor("tag:yaml.org,2002:int", _Loader.construct_yaml12_int)
_Loader.add_constructor("tag:yaml.org,2002:float", _Loader.construct_yaml12_float)
_Loader.add_constructor("tag:yaml.org,2002:bool", _Loader.construct_yaml12_bool)


class _DuplicateKey(Exception):
    def __init__(self, key, first, mark) -> None:
        super().__init__(key)
        self.key, self.first, self.mark = key, first, mark


def _read_text(file: Path, where: str, limit: int, what: str, key: str = "",
               value: Any = ...) -> str:
    """The UTF-8 text of ``file``, refused before it is read when larger than ``limit`` bytes."""
    data = _read_bytes(file, where, limit, what, key, value)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise case_error(where, key, value, f"cannot be read: {err}") from None


def _read_bytes(file: Path, where: str, limit: int, what: str, key: str = "",
                value: Any = ...) -> bytes:
    """The bytes of ``file``; its size is checked against ``limit`` before it is read."""
    try:
        size = file.stat().st_size
        if size > limit:
            raise case_error(where, key, value, f"is {size} bytes: {what} has at most {limit} bytes")
        chunks, total = [], 0
        with file.open("rb") as stream:
            # In chunks: read(limit + 1) would allocate the whole limit at once; a file that
            # grows (or a FIFO) is still bounded.
            while total <= limit:
                chunk = stream.read(min(1 << 20, limit + 1 - total))
                if not chunk:
                    break
                chunks.append(chunk)
                total += len(chunk)
        data = b"".join(chunks)
    except OSError as err:
        raise case_error(where, key, value, f"cannot be read: {err}") from None
    if len(data) > limit:
        raise case_error(where, key, value, f"is larger than {limit} bytes: {what} has at most "
                     f"{limit} bytes")
    return data


def parse_yaml(text: str, where: str, key: str = "") -> Any:
    """``text`` read as YAML 1.2 (core schema) within the case-file limits.

    Parameters
    ----------
    text : str
        A YAML document (a case or study file, or the value of a ``--set``).
    where, key : str
        Named in the :class:`CaseError` of a problem (the file or ``--set``, and the key).

    Notes
    -----
    Limits: :data:`MAX_CASE_BYTES`, :data:`MAX_NESTING`, :data:`MAX_NODES`,
    :data:`MAX_NUMBER_DIGITS`; tags other than YAML's standard ones are refused
    (``yaml.SafeLoader``), duplicate keys are refused.
    """
    if len(text.encode("utf-8", "surrogatepass")) > MAX_CASE_BYTES:
        raise case_error(where, key, ..., f"is larger than {MAX_CASE_BYTES} bytes")
    try:
        document = yaml.load(text, Loader=_Loader)  # noqa: S506 - a SafeLoader subclass
    except _Limit as err:
        raise case_error(where, key, ..., err.rule) from None
    except _DuplicateKey as dup:
        raise case_error(where, key, ..., f"duplicate key {dup.key!r} at line {dup.mark.line + 1} "
                     f"(first at line {dup.first.line + 1}): give each key once") from None
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark
        at = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        raise case_error(where, key, ..., f"YAML syntax error at {at}{err.problem}") from None
    except yaml.YAMLError as err:
        raise case_error(where, key, ..., f"YAML error: {err}") from None
    except RecursionError:
        raise case_error(where, key, ..., f"values are nested too deeply (at most {MAX_NESTING} "
                     "levels)") from None
    except ValueError as err:  # e.g. an integer beyond Python's str-conversion limit
        rule = ("a number has too many digits" if "digits" in str(err)
                else f"YAML value error: {err}")
        raise case_error(where, key, ..., rule) from None
    check_structure(document, where, key)
    return document


def read_document(file: Path, where: str) -> Any:
    """The YAML document of ``file`` (:func:`parse_yaml`), with errors as :class:`CaseError`.

    The file's size is checked (:data:`MAX_CASE_BYTES`) before anything is read.
    """
    if not file.exists():
        if not file.parent.exists() or file.name != CASE_FILE:
            raise case_error(where, "", ..., "no such case directory or case file")
        raise case_error(where, "", ..., f"file not found: a case directory must hold {CASE_FILE}")
    if file.is_dir():
        raise case_error(where, "", ..., f"is a directory without {CASE_FILE}")
    text = _read_text(file, where, MAX_CASE_BYTES, "a case or study file")
    return parse_yaml(text, where)


#: Most ``--set`` options of one command (each is also held to the case-file limits).
MAX_OVERRIDES = 1000
#: Most dotted parts of a ``--set`` key (a case key is ``section.key``).
MAX_KEY_PARTS = 4


def parse_override(text: str, where: str = "--set") -> tuple[str, Any]:
    """``'time.end=0.5'`` -> ``('time.end', 0.5)``; the value is read by :func:`parse_yaml`.

    The value is held to the limits of a case file (size, nesting, values, digits); an error
    names ``--set`` and the key, not the case file. A value that is not valid YAML (``[1``)
    is kept as the text (the key's rule then refuses it).
    """
    if not isinstance(text, str):
        raise case_error(where, "", ..., f"{shown(text)!r} must be KEY=VALUE text")
    if len(text) > MAX_CASE_BYTES:
        raise case_error(where, "", ..., f"an option of {len(text)} characters: at most "
                     f"{MAX_CASE_BYTES}")
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise case_error(where, "", ..., f"{shown(text)!r} must be KEY=VALUE, e.g. time.end=0.5")
    _check_key(key, where)
    if not value.strip():
        return key, None
    try:
        return key, parse_yaml(value, where, key)
    except CaseError as err:
        if err.rule.startswith("YAML syntax error"):
            return key, value
        raise


_KEY_RE = re.compile(r"[A-Za-z0-9_]+(?:\.[A-Za-z0-9_]+)*")


def _check_key(key: str, where: str) -> None:
    """A ``--set`` key is dotted words (letters, digits, ``_``), at most MAX_KEY_PARTS of them."""
    if not _KEY_RE.fullmatch(key) or key.count(".") >= MAX_KEY_PARTS:
        raise case_error(where, "", ..., f"key {shown(key)!r} must be a dotted case key like "
                     f"time.end (words of letters, digits and _; at most {MAX_KEY_PARTS} parts)")


def apply_overrides(document: dict, overrides: Sequence[str] | Mapping[str, Any],
                    where: str = "--set") -> dict:
    """Set dotted keys (``{'time.end': 0.5}`` or ``['time.end=0.5']``) in a copy of ``document``.

    String overrides are read by :func:`parse_override`; mapping values are checked against
    the same structure limits (nesting, number of values) as a case file.
    """
    if len(overrides) > MAX_OVERRIDES:
        raise case_error(where, "", ..., f"{len(overrides)} overrides: at most {MAX_OVERRIDES}")
    document = copy.deepcopy(document)
    if isinstance(overrides, Mapping):
        items = []
        for key, value in overrides.items():
            if not isinstance(key, str):
                raise case_error(where, "", ..., f"key {shown(key)!r} must be a dotted case key")
            _check_key(key, where)
            check_structure(value, where, key)
            items.append((key, value))
    else:
        items = [parse_override(text, where) for text in overrides]
    for key, value in items:
        parts = key.split(".")
        node = document
        for depth, part in enumerate(parts[:-1]):
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            if not isinstance(child, dict):
                raise case_error(where, ".".join(parts[: depth + 1]), child, "is not a section")
            node = child
        node[parts[-1]] = value
    check_structure(document, where)
    return document


def _inside(directory: Path, relative: str, where: str, key: str) -> Path:
    path = (directory / relative).resolve()
    base = directory.resolve()
    if base not in path.parents:
        rule = ("must be a subdirectory of the case directory, not the case directory itself"
                if path == base else "must stay inside the case directory (a relative path "
                "such as 'output'); use --output DIR to write elsewhere")
        raise case_error(where, key, relative, rule)
    return path


def _parametric(x1: str, x2: str, where: str) -> Callable[[np.ndarray], np.ndarray]:
    e1 = parse_expression(x1, ("u",), where=f"{where}: curve.x1")
    e2 = parse_expression(x2, ("u",), where=f"{where}: curve.x2")

    def curve(u: np.ndarray) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        return np.stack([np.broadcast_to(e1.evaluate(u=u), u.shape),
                         np.broadcast_to(e2.evaluate(u=u), u.shape)], axis=1)

    return curve


def _check_input_file(path: Path, given: str, where: str, key: str) -> None:
    if not path.exists():
        raise case_error(where, key, given, "file not found (paths are relative to the case "
                     "directory)")
    if not path.is_file():
        raise case_error(where, key, given, "is not a file")
    if path.stat().st_size == 0:
        raise case_error(where, key, given, "is an empty file")


@contextlib.contextmanager
def _quiet_vtk():
    """No VTK messages on stderr and no reader warnings while a user's file is read."""
    from vtkmodules.vtkCommonCore import vtkObject

    previous = vtkObject.GetGlobalWarningDisplay()
    vtkObject.GlobalWarningDisplayOff()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        vtkObject.SetGlobalWarningDisplay(previous)


#: Largest curve file or image file (checked before it is read).
MAX_INPUT_BYTES = 64 * 1024 * 1024
#: The header names of the coordinate columns of a CSV/TXT curve file, and of its curve column.
COORDINATE_COLUMNS = (("x1", "x2"), ("x", "y"))
CURVE_COLUMN = "curve"
TABLE_SUFFIXES = (".csv", ".txt", ".dat", ".xy")


def _fields(line: str) -> list[str]:
    return line.replace(",", " ").replace(";", " ").split()


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _table_columns(header: str, number: int, given: str,
                   where: str) -> tuple[int, int, int | None, int]:
    """``(x1 column, x2 column, curve column or None, width)`` named by a header line."""
    names = [name.strip("\"'").strip().lower() for name in _fields(header)]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise case_error(where, "curve.file", given, f"line {number}: the header {header[:60]!r} "
                     f"names the column {repeated[0]!r} twice")
    found = [pair for pair in COORDINATE_COLUMNS if all(n in names for n in pair)]
    if len(found) != 1:
        rule = "names both x1, x2 and x, y" if found else "does not name the coordinate columns"
        raise case_error(where, "curve.file", given, f"line {number}: the header {header[:60]!r} "
                     f"{rule}: it must name x1, x2 (or x, y), and curve for several curves")
    first, second = found[0]
    curve = names.index(CURVE_COLUMN) if CURVE_COLUMN in names else None
    return names.index(first), names.index(second), curve, len(names)


def _read_table(path: Path, given: str, where: str) -> list[np.ndarray]:
    """The curves of a CSV/TXT file: ``x1, x2`` rows, one curve per value of a ``curve`` column.

    Fields are separated by commas, semicolons or blanks; ``#`` starts a comment line. A first
    line that is not all numbers is the header: it names the columns, ``x1, x2`` (or ``x, y``)
    and optionally ``curve`` (other columns, such as an index, are ignored). Without a header
    a row must hold exactly two numbers. The rows of one curve are contiguous, the curves in
    file order.
    """
    text = _read_text(path, where, MAX_INPUT_BYTES, "a curve file", "curve.file", given)
    columns: tuple[int, int, int | None, int] | None = None
    curves: list[tuple[str, list[list[float]]]] = []
    seen: set[str] = set()
    rows = 0
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = _fields(line)
        if columns is None:
            header = not all(_is_number(p) for p in parts)
            if not header:
                columns = (0, 1, None, 2)
            else:
                columns = _table_columns(line, number, given, where)
                continue
        i1, i2, ic, width = columns
        if len(parts) != width:
            rule = (f"has {len(parts)} fields, the header names {width}" if header else
                    "must hold two numbers x1, x2 (a file with other columns needs a header "
                    "line naming x1, x2 or x, y)")
            raise case_error(where, "curve.file", given, f"line {number} ({line[:40]!r}) {rule}")
        try:
            x1, x2 = float(parts[i1]), float(parts[i2])
        except ValueError:
            raise case_error(where, "curve.file", given, f"line {number} ({line[:40]!r}) must hold "
                         "two numbers x1, x2") from None
        if not (math.isfinite(x1) and math.isfinite(x2)):
            raise case_error(where, "curve.file", given, f"line {number} ({line[:40]!r}): the "
                         "coordinates must be finite numbers")
        name = parts[ic] if ic is not None else ""
        if not curves or curves[-1][0] != name:
            if name in seen:
                raise case_error(where, "curve.file", given, f"line {number}: curve {name!r} "
                             "appears again after other curves: the rows of a curve must be "
                             "contiguous")
            if len(curves) >= MAX_CURVES:
                raise case_error(where, "curve.file", given, f"holds more than {MAX_CURVES} curves")
            seen.add(name)
            curves.append((name, []))
        curves[-1][1].append([x1, x2])
        rows += 1
        if rows > MAX_POINTS + MAX_CURVES:  # each curve may repeat its first point
            raise case_error(where, "curve.file", given, f"holds more than {MAX_POINTS} points")
    return [np.array(points, dtype=float).reshape(-1, 2) for _, points in curves]


def _line_cells(lines: np.ndarray, count: int, given: str, where: str) -> list[np.ndarray]:
    """The point ids of each cell of a VTK connectivity array ``[n, id_1..id_n, n, ...]``."""
    cells = []
    i = 0
    while i < lines.size:
        n = int(lines[i])
        ids = lines[i + 1:i + 1 + n]
        if n < 1 or ids.size != n:
            raise case_error(where, "curve.file", given, f"line cell {len(cells)} is malformed")
        if ids.min() < 0 or ids.max() >= count:
            raise case_error(where, "curve.file", given, f"line cell {len(cells)} refers to point "
                         f"{int(ids.max())}, but the mesh has {count} points")
        if len(cells) >= MAX_CURVES:
            raise case_error(where, "curve.file", given, f"holds more than {MAX_CURVES} line cells")
        cells.append(ids)
        i += 1 + n
    return cells


def _read_mesh(path: Path, given: str, where: str) -> list[np.ndarray]:
    """The curves of a polyline mesh: one per line cell, or its points in order without any."""
    import pyvista as pv

    size = path.stat().st_size
    if size > MAX_INPUT_BYTES:
        raise case_error(where, "curve.file", given, f"is {size} bytes: a curve file has at most "
                     f"{MAX_INPUT_BYTES} bytes")
    try:
        with _quiet_vtk():
            mesh = pv.read(path)
    except Exception as err:  # noqa: BLE001 - readers raise many types
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise case_error(where, "curve.file", given, f"cannot be read as a mesh: {first}") from None
    if isinstance(mesh, pv.MultiBlock) or not hasattr(mesh, "points"):
        raise case_error(where, "curve.file", given, "must hold polylines, not a multi-block set")
    points = np.asarray(mesh.points, dtype=float)
    if points.shape[0] == 0:
        raise case_error(where, "curve.file", given, "cannot be read as a mesh or holds no points")
    if not np.all(np.isfinite(points)):
        raise case_error(where, "curve.file", given, "has points that are not finite numbers")
    lines = getattr(mesh, "lines", None)
    if lines is not None and len(lines) > 0:
        cells = _line_cells(np.asarray(lines, dtype=np.int64), points.shape[0], given, where)
        return [points[ids, :2] for ids in cells]
    return [points[:, :2]]


def _ordinal(i: int) -> str:
    suffix = "th" if 10 <= i % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(i % 10, "th")
    return f"{i}{suffix}"


def read_curves(path: Path, given: str, where: str, closed: bool = True) -> list[np.ndarray]:
    """The curves of a curve file, each an (N_c, 2) array, in file order.

    Parameters
    ----------
    path : Path
        The file: CSV/TXT (``.csv``, ``.txt``, ``.dat``, ``.xy``; columns named by a header,
        see :func:`_read_table`) or a mesh pyvista reads (VTP, VTK, ...; one curve per line
        cell, or the points in order when it has no lines).
    given : str
        The path as written in the case (shown in errors).
    where : str
        The case file (shown in errors).

    Returns
    -------
    list of ndarray of shape (N_c, 2)
        One array per curve; a curve that repeats its first point at the end (a closed
        polyline written the VTK way) has the repeat removed. Each has at least 3 distinct
        points; together at most :data:`MAX_POINTS` points.

    Raises
    ------
    CaseError
        Naming ``curve.file``, the file and what is wrong (size, header, a row, a curve).
    """
    _check_input_file(path, given, where, "curve.file")
    if path.suffix.lower() in TABLE_SUFFIXES:
        curves = _read_table(path, given, where)
    else:
        curves = _read_mesh(path, given, where)
    if not curves:
        raise case_error(where, "curve.file", given, "holds no points")
    out = []
    for i, points in enumerate(curves):
        which = "" if len(curves) == 1 else f"its {_ordinal(i + 1)} curve "
        if not closed:  # an open curve runs from its first point to its last, as given
            if points.shape[0] < 3:
                raise case_error(where, "curve.file", given, f"{which}holds {points.shape[0]} "
                             "point(s): an open curve needs at least 3 (2 edges)")
            out.append(np.ascontiguousarray(points, dtype=float))
            continue
        if points.shape[0] > 1 and np.array_equal(points[0], points[-1]):
            points = points[:-1]  # a closed polyline may repeat its first point
        distinct = np.unique(points, axis=0).shape[0] if points.size else 0
        if distinct < 3:
            raise case_error(where, "curve.file", given, f"{which}holds {distinct} distinct "
                         "points: a closed curve needs at least 3")
        out.append(np.ascontiguousarray(points, dtype=float))
    total = sum(c.shape[0] for c in out)
    if total > MAX_POINTS:
        raise case_error(where, "curve.file", given, f"holds {total} points: at most {MAX_POINTS}")
    return out


def _read_points(directory: Path, given: str, where: str, closed: bool = True) -> np.ndarray:
    """The one curve of a curve file (see :func:`read_curves`)."""
    curves = _read_curves(directory, given, where, closed)
    if len(curves) > 1:
        raise case_error(where, "curve.file", given, f"holds {len(curves)} curves: a case runs "
                     "one curve")
    return curves[0]


def _resample_closed(points: np.ndarray, n: int) -> np.ndarray:
    """N points uniform in arc length along the closed polyline, the last at its first point."""
    closed = np.vstack([points, points[:1]])
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(closed, axis=0).T))])
    target = s[-1] * np.arange(1, n + 1) / n
    return np.stack([np.interp(target, s, closed[:, 0]), np.interp(target, s, closed[:, 1])],
                    axis=1)


def _resample_open(points: np.ndarray, n: int) -> np.ndarray:
    """N points uniform in arc length along the open polyline, from its first to its last point."""
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])
    target = s[-1] * np.arange(n) / (n - 1)
    target[-1] = s[-1]
    return np.stack([np.interp(target, s, points[:, 0]), np.interp(target, s, points[:, 1])],
                    axis=1)


def build_curve(curve: dict, where: str, directory: Path) -> np.ndarray:
    """The initial polygon of the ``curve`` section (not yet oriented or checked).

    An open curve (``closed: false``) of ``N`` points is ``z(i / (N - 1))``, ``i = 0..N-1``:
    both ends are points of the curve.
    """
    from flow import placement

    kind = curve["type"]
    n = curve["points"]
    if kind == "file":
        return _read_points(directory, curve["file"], where, curve["closed"])
    if not curve["closed"]:
        u = np.arange(n) / (n - 1)
        if kind == "segment":
            a, b = np.asarray(curve["from"]), np.asarray(curve["to"])
            x = a + u[:, None] * (b - a)
            x[-1] = b
            return x
        if kind == "arc":
            cx, cy = curve["center"]
            r = curve["radius"]
            first, last = np.radians(curve["angles"])
            angle = first + u * (last - first)
            return np.stack([cx + r * np.cos(angle), cy + r * np.sin(angle)], axis=1)
        return _parametric(curve["x1"], curve["x2"], where)(u)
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
    elif kind == "exact":
        z = exact_solution_of({"curve": curve}, where).at(curve["t0"])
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


#: Most pixels of an image (width x height, read from its header before it is decoded).
MAX_IMAGE_PIXELS = 2048 * 2048
#: Largest Gaussian smoothing of an image, in pixels (see :data:`flow.laws.MAX_SMOOTHING_PIXELS`).
MAX_SMOOTHING_PIXELS = laws.MAX_SMOOTHING_PIXELS


def _image_size(data: bytes, given: str, where: str) -> tuple[int, int]:
    """``(width, height)`` of the first frame, from the header (nothing is decoded)."""
    from PIL import Image, UnidentifiedImageError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with Image.open(io.BytesIO(data)) as image:
                width, height = image.size
    except Image.DecompressionBombError:  # Pillow's own bound, far above ours
        raise case_error(where, "velocity.image", given, f"is more than "
                     f"{2 * (Image.MAX_IMAGE_PIXELS or 0)} pixels: at most {MAX_IMAGE_PIXELS} "
                     f"pixels ({math.isqrt(MAX_IMAGE_PIXELS)}x{math.isqrt(MAX_IMAGE_PIXELS)}); "
                     "downsample it") from None
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError):
        raise case_error(where, "velocity.image", given, "is not a readable image (PNG, JPEG, "
                     "TIFF, BMP, ...)") from None
    return int(width), int(height)


def load_image(path: Path, where: str, invert: bool, given: str | None = None) -> np.ndarray:
    """A grayscale image in [0, 1] (row 0 on top).

    The file size (:data:`MAX_INPUT_BYTES`) and the pixel count from the image header
    (:data:`MAX_IMAGE_PIXELS`) are checked before the image is decoded; only the first frame
    of a multi-frame file is read.
    """
    given = path.name if given is None else given
    _check_input_file(path, given, where, "velocity.image")
    data = _read_bytes(path, where, MAX_INPUT_BYTES, "an image file", "velocity.image", given)
    width, height = _image_size(data, given, where)
    if width * height > MAX_IMAGE_PIXELS:
        raise case_error(where, "velocity.image", given, f"is {width}x{height} pixels: at most "
                     f"{MAX_IMAGE_PIXELS} pixels ({math.isqrt(MAX_IMAGE_PIXELS)}x"
                     f"{math.isqrt(MAX_IMAGE_PIXELS)}); downsample it")
    import imageio.v3 as iio

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            # From bytes: imageio's plugin probing leaves a file handle of a non-image open.
            # The pillow plugin: the decoder whose header was just checked.
            data = np.asarray(iio.imread(data, plugin="pillow", index=0), dtype=float)
    except Exception:  # noqa: BLE001 - image plugins raise many types
        raise case_error(where, "velocity.image", given, "is not a readable image (PNG, JPEG, "
                     "TIFF, BMP, ...)") from None
    if data.ndim == 3:
        data = data[..., :3].mean(axis=2) if data.shape[2] >= 3 else data[..., 0]
    if data.ndim != 2 or min(data.shape) < 2:
        raise case_error(where, "velocity.image", given,
                     f"must be a 2D image of at least 2x2 pixels, got shape {data.shape}")
    if not np.all(np.isfinite(data)):
        raise case_error(where, "velocity.image", given, "has pixels that are not finite numbers")
    top = float(data.max())
    if top > 1.0:
        data = data / (65535.0 if top > 255.0 else 255.0)
    return 1.0 - data if invert else data


def _check_smoothing(velocity: dict, shape: tuple[int, int], where: str) -> None:
    """The Gaussian of the geodesic law is at most :data:`MAX_SMOOTHING_PIXELS` pixels wide."""
    x1min, x1max, x2min, x2max = velocity["domain"]
    ny, nx = shape
    sigma = velocity["smoothing"] / min((x1max - x1min) / nx, (x2max - x2min) / ny)
    if sigma > MAX_SMOOTHING_PIXELS:
        raise case_error(where, "velocity.smoothing", velocity["smoothing"],
                     f"is {sigma:.3g} pixels of the {nx}x{ny} image on its domain: at most "
                     f"{MAX_SMOOTHING_PIXELS:g} pixels (a Gaussian kernel of "
                     f"{2 * int(4 * MAX_SMOOTHING_PIXELS + 0.5) + 1} pixels)")


#: The keys of the ``velocity`` section that an image law (one whose builder takes the
#: ``intensity``) reads itself: the image is loaded and passed as ``intensity`` and ``box``.
IMAGE_KEYS = ("image", "domain", "invert")


def build_law(velocity: dict, where: str, directory: Path) -> NormalVelocity:
    """The normal velocity law of the ``velocity`` section, built by its registry entry.

    The resolved section holds only the keys that apply to its law (:data:`SCHEMA`); those
    given (not None) are the keyword arguments of the law's builder in
    :data:`flow.laws.LAWS`, and an image law gets the image of ``velocity.image``.
    """
    law = velocity["law"]
    arguments = {key: value for key, value in velocity.items()
                 if key != "law" and key not in IMAGE_KEYS and value is not None}
    try:
        if "intensity" in inspect.signature(laws.LAWS[law]).parameters:
            image = load_image(directory / velocity["image"], where, velocity["invert"],
                               given=velocity["image"])
            if "smoothing" in arguments:
                _check_smoothing(velocity, image.shape, where)
            arguments.update(intensity=image, box=velocity["domain"])
        return laws.make_law(law, **arguments)
    except ExpressionError as err:
        raise case_error(where, "velocity", ..., str(err)) from None


def _check_surface(law: NormalVelocity, velocity: dict, x0: np.ndarray, where: str) -> None:
    """Refuse a surface (or force) that is not defined along the initial curve."""
    force = parse_expression(str(velocity.get("F") or "0"), laws.F_VARIABLES)
    bad = first_undefined(law.surface, x0, force)
    if bad is None:
        return
    what, x1, x2, value = bad
    key = "velocity.F" if what == "F" else "velocity.z"
    quantity = "F" if what == "F" else ("z" if what == "z" else f"its derivative {what}")
    raise case_error(where, key, velocity["F" if what == "F" else "z"],
                 f"is not defined on the initial curve: {quantity} = {value!r} at (x1, x2) = "
                 f"({x1:.6g}, {x2:.6g}); the surface must be defined, with finite first and "
                 f"second derivatives, along the whole curve")


def build_tangential(tangential: dict, where: str) -> Tangential:
    """The tangential velocity of the ``tangential`` section."""
    kind = tangential["kind"]
    if kind != "curvature-adjusted":
        return Tangential(kind)
    shape = shape_function(tangential["shape"], epsilon=tangential["epsilon"],
                           p=tangential["p"], phi=tangential.get("phi"),
                           where=f"{where}: tangential.phi")
    if tangential["shape"] == "expression":
        # Definition 1: phi is even, positive for k != 0 and nondecreasing for k > 0.
        k = np.concatenate([-np.logspace(3, -3, 61), np.logspace(-3, 3, 61)])
        with np.errstate(all="ignore"):
            values = np.broadcast_to(np.asarray(shape.phi.evaluate(k=k), dtype=float), k.shape)
        bad = ~(np.isfinite(values) & (values > 0))
        if bad.any():
            raise case_error(where, "tangential.phi", tangential["phi"],
                         f"must be a finite positive shape function of k (Definition 1), but "
                         f"phi({k[bad][0]:.3g}) = {values[bad][0]:.3g}")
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
        raise case_error(where, key, value, f"gives {result!r}: must be > 0")
    return result


def build_topology(topology: dict, initial: InitialCurves) -> TopologyControl:
    """The topological changes of the ``topology`` section and ``curve.spacing``.

    Values that depend on the initial curves (the default ``min_area``, the spacing of a
    formula) are fixed here, from the case's initial state, so that a resumed run uses the
    same ones.
    """
    from flow.topology import default_min_area

    min_area = topology["min_area"]
    if min_area is None:
        min_area = float(default_min_area(initial.state.x, initial.state.offsets))
    return TopologyControl(split=topology["split"], merge=topology["merge"],
                           distance=topology["distance"], min_points=topology["min_points"],
                           min_area=min_area, spacing=initial.spacing,
                           tolerance=topology["tolerance"])
def _check_steps(step: Any, tau: float, end: float, n: int, min_step: float, where: str) -> None:
    """A fixed step is at least ``time.min_step`` and the run needs at most :data:`MAX_STEPS`."""
    gives = "" if not isinstance(step, str) else f"gives {tau:g} for N = {n}: "
    if tau < min_step:
        raise case_error(where, "time.step", step, f"{gives}below time.min_step = {min_step:g} "
                     "(a step below it is a breakdown): raise time.step")
    if math.isfinite(end) and end / tau > MAX_STEPS:
        raise case_error(where, "time.step", step, f"{gives}the run needs time.end / time.step = "
                     f"{end:g} / {tau:g} = {end / tau:.3g} steps: at most {MAX_STEPS:.0e} "
                     "(raise time.step or lower time.end)")


def check_snapshots(time: TimeControl, cadence: Cadence, where: str) -> None:
    """A run writes at most :data:`MAX_SNAPSHOTS` snapshots, where the count is known before.

    The count is ``time.end / output.every``, or ``time.end / time.step / output.every_steps``
    with a fixed step. Without ``time.end`` (a stopping rule) or with an adaptive step and
    ``every_steps``, it is at most one per step and the steps are at most ``time.max_steps``.
    """
    end = time.end
    if not math.isfinite(end):
        return
    if cadence.every is not None and end / cadence.every > MAX_SNAPSHOTS:
        raise case_error(where, "output.every", cadence.every, f"the run writes time.end / "
                     f"output.every = {end:g} / {cadence.every:g} = {end / cadence.every:.3g} "
                     f"snapshots: at most {MAX_SNAPSHOTS} (raise output.every)")
    if cadence.every_steps is not None and time.step is not None:
        count = end / time.step / cadence.every_steps
        if count > MAX_SNAPSHOTS:
            raise case_error(where, "output.every_steps", cadence.every_steps,
                         f"the run writes time.end / time.step / output.every_steps = "
                         f"{count:.3g} snapshots: at most {MAX_SNAPSHOTS} (raise "
                         "output.every_steps)")


def _check_extent(x: np.ndarray, where: str, key: str, value: Any) -> None:
    """The initial vertices lie within :data:`MAX_COORDINATE` and span at least :data:`MIN_SIZE`."""
    if x.ndim != 2 or x.shape[0] == 0 or not np.all(np.isfinite(x)):
        return  # reported with the vertex by _usable_polygon
    largest = float(np.abs(x).max())
    if largest > MAX_COORDINATE:
        raise case_error(where, key, value, f"the initial curve reaches |x| = {largest:.3g}: "
                     f"coordinates must be within {MAX_COORDINATE:g} (rescale the curve)")
    extent = float(np.ptp(x, axis=0).max())
    if 0 < extent < MIN_SIZE:  # 0: fewer than 3 distinct points, said by _usable_polygon
        raise case_error(where, key, value, f"the initial curve spans {extent:.3g}: it must span "
                     f"at least {MIN_SIZE:g} (rescale the curve)")


def build_time(time: dict, n: int, where: str) -> TimeControl:
    """The time control of the ``time`` section; ``n`` is the ``N`` of its formulas."""
    step = time["step"]
    tau = None
    end = time["end"] if time["end"] is not None else math.inf
    if step != "adaptive":
        tau = _formula(step, {"N": float(n)}, where, "time.step")
        if time["tolerance"] is None:  # with a tolerance the step is only the first guess
            _check_steps(step, tau, end, n, time["min_step"], where)
    env = {"N": float(n), "tau": tau if tau is not None else 0.0}
    return TimeControl(
        step=tau, lam=time["lambda"], end=end,
        stop_area_ratio=_formula(time["stop_area_ratio"], env, where, "time.stop_area_ratio"),
        vanish_area_ratio=time["vanish_area_ratio"],
        stop_stationary=_formula(time["stop_stationary"], env, where, "time.stop_stationary"),
        max_steps=time["max_steps"], collapse_ratio=time["collapse_ratio"],
        min_step=time["min_step"], tolerance=time["tolerance"] or 0.0)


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
    where = display_path(file)
    document = read_document(file, where)
    if not (isinstance(document, dict) and overrides):
        return build_case(document, file, where, output=output)
    document = apply_overrides(document, overrides)
    items = overrides.items() if isinstance(overrides, Mapping) else map(parse_override,
                                                                         overrides)
    given = {key for key, _ in items}
    try:
        return build_case(document, file, where, output=output)
    except CaseError as err:
        # A value that came from --set is reported as --set's, not the case file's.
        if err.file == where and any(err.key == key or err.key.startswith((key + ".", key + "["))
                                     for key in given):
            raise CaseError("--set", err.key, err.value, err.rule) from None
        raise


def _usable_polygon(x: np.ndarray, where: str, key: str, value: Any,
                    embedded: bool = True) -> np.ndarray:
    """The counter-clockwise polygon of ``x``, or a CaseError saying why it cannot start a run.

    ``embedded``: refuse a self-intersection (off for curves that cross themselves).
    """
    from flow.kernels import find_self_intersection

    try:
        return prepare_polygon(x, check_intersection=embedded)[0]
    except GeometryError as err:
        rule = str(err)
        xs = np.ascontiguousarray(x, dtype=float)
        if xs.ndim == 2 and xs.shape[1] == 2 and np.all(np.isfinite(xs)):
            distinct = np.unique(xs, axis=0).shape[0]
            edges = np.hypot(*(xs - np.roll(xs, 1, axis=0)).T)
            if distinct < 3:
                rule = f"it has {distinct} distinct points: a closed curve needs at least 3"
            elif distinct == xs.shape[0] and np.all(edges > 0) and xs.shape[0] >= 4:
                i, j = find_self_intersection(xs)
                if i >= 0:
                    rule = (f"it self-intersects: edges {i} and {j} cross (edge i joins "
                            f"vertices i-1 and i); the initial curve must be simple")
        raise case_error(where, key, value, f"the initial curve is not usable: {rule}") from None


def _read_curves(directory: Path, given: str, where: str,
                 closed: bool = True) -> list[np.ndarray]:
    """The polylines of a curve file: one per ``curve`` value or line cell (:func:`read_curves`)."""
    return read_curves(directory / given, given, where, closed)


def _usable_open(x: np.ndarray, where: str, key: str, value: Any) -> np.ndarray:
    """The open polyline ``x``, or a CaseError saying why it cannot start a run."""
    from flow.kernels import find_intersection_of

    x = np.ascontiguousarray(x, dtype=float)
    rule = None
    if x.ndim != 2 or x.shape[1] != 2 or x.shape[0] < 3:
        rule = (f"it has {max(x.shape[0] - 1, 0)} edge(s): an open curve needs at least 2 "
                "(3 points)")
    elif not np.all(np.isfinite(x)):
        rule = "it has points that are not finite numbers"
    else:
        edges = np.hypot(*np.diff(x, axis=0).T)
        if np.any(edges == 0.0):
            i = int(np.argmax(edges == 0.0)) + 1
            rule = f"edge {i} has length 0 (points {i - 1} and {i} coincide)"
        else:
            i, j = find_intersection_of(x, np.array([0, x.shape[0]], dtype=np.int64),
                                        np.zeros(1, dtype=np.bool_))
            if i >= 0:
                rule = (f"it self-intersects: edges {i} and {j} cross (edge i joins points i-1 "
                        "and i); the initial curve must be simple")
    if rule is not None:
        raise case_error(where, key, value, f"the initial curve is not usable: {rule}")
    return x


def build_ends(resolved: dict, initial: InitialCurves, where: str) -> dict[int, tuple]:
    """The end conditions of the open curves of a case, by curve id, checked at ``t = 0``.

    Raises
    ------
    CaseError
        Naming the end (``curve.ends.start``, ...) whose point misses its condition.
    """
    from flow import ends as end_conditions

    state = initial.state
    sections = curve_sections(resolved)
    out = {}
    for c in range(state.curves):
        name, curve = sections[initial.sections[c]]
        if curve["closed"]:
            continue
        pair = []
        for side in ("start", "end"):
            spec = curve["ends"][side]
            key = f"{name}.ends.{side}"
            condition = spec["condition"]
            try:
                if condition == "fixed":
                    end = end_conditions.fixed()
                elif condition == "moving":
                    end = end_conditions.End(
                        "moving",
                        x1=parse_expression(str(spec["x1"]), ("t",), where=f"{where}: {key}.x1"),
                        x2=parse_expression(str(spec["x2"]), ("t",), where=f"{where}: {key}.x2"))
                elif spec["wall"] == "line":
                    end = end_conditions.slide_line(spec["point"], spec["direction"],
                                                    spec["angle"])
                else:
                    end = end_conditions.slide_circle(spec["center"], spec["radius"],
                                                      spec["angle"])
            except FlowError as err:
                raise case_error(where, key, ..., str(err)) from None
            problem = end_conditions.violation(end, state.curve(c), side == "end", 0.0)
            if problem is not None:
                raise case_error(where, key, ..., f"violates its {condition} condition at t = 0: "
                             f"{problem}")
            pair.append(end)
        out[int(state.ids[c])] = tuple(pair)
    return out


def _crossing_point(x: np.ndarray, offsets: np.ndarray, i: int, j: int) -> tuple[float, float]:
    """Where global edges ``i`` and ``j`` (each ending at its point) meet."""
    def segment(e: int) -> tuple[np.ndarray, np.ndarray]:
        c = int(np.searchsorted(offsets, e, side="right") - 1)
        start = e - 1 if e > offsets[c] else offsets[c + 1] - 1
        return x[start], x[e]

    (p, p2), (q, q2) = segment(i), segment(j)
    r, s = p2 - p, q2 - q
    denom = r[0] * s[1] - r[1] * s[0]
    if denom == 0.0:  # collinear overlap: a shared point
        return float(q[0]), float(q[1])
    u = ((q - p)[0] * s[1] - (q - p)[1] * s[0]) / denom
    point = p + u * r
    return float(point[0]), float(point[1])


@dataclass(frozen=True)
class InitialCurves:
    """The initial curves of a case (:func:`build_curves`).

    Attributes
    ----------
    state : State
        Checked (each simple unless ``embedded`` says otherwise, all disjoint) and oriented by
        nesting: an outer boundary counter-clockwise, a hole clockwise.
    reversed : tuple of bool
        Per curve, whether the input ran the other way and was reversed.
    turning : tuple of float
        Per curve, the total turning of the tangent the run keeps (+-2 pi m).
    embedded : tuple of bool
        Per curve, whether it is simple (self-intersections are a breakdown).
    spacing : float or None
        The smallest target edge length of the curves (``curve.spacing``), None if unset.
    """

    state: State
    reversed: tuple[bool, ...]
    turning: tuple[float, ...]
    embedded: tuple[bool, ...]
    spacing: float | None = None
    sections: tuple[int, ...] = ()


def build_curves(document: Any, resolved: dict, where: str, directory: Path) -> InitialCurves:
    """The initial curves of a case: each checked simple, all disjoint, the closed ones oriented
    by nesting; an open curve runs as given, from its first point to its last."""
    from flow.geometry import compute_tangent_angles
    from flow.kernels import find_intersection_of

    sections = curve_sections(resolved)
    if "curves" in resolved:
        raw = document["curves"]
    else:
        raw = [document.get("curve") if isinstance(document, dict) else None]
    polygons: list[np.ndarray] = []
    names: list[str] = []
    embedded: list[bool] = []
    turns: list[int | None] = []
    spacings: list[tuple[str, Any]] = []  # (key, formula) per polygon
    closed: list[bool] = []
    owner: list[int] = []  # the section of each polygon
    for number, ((name, curve), given) in enumerate(zip(sections, raw, strict=True)):
        points_given = isinstance(given, dict) and "points" in given
        key, value = (f"{name}.file", curve["file"]) if curve["type"] == "file" else (name, ...)
        simple = curve["embedded"]
        is_closed = curve["closed"]

        def usable(x, label, is_closed=is_closed, simple=simple, value=value):
            if is_closed:
                return _usable_polygon(x, where, label, value, simple)
            return _usable_open(x, where, label, value)

        resample = _resample_closed if is_closed else _resample_open
        try:
            if curve["type"] == "file":
                pieces = _read_curves(directory, curve["file"], where, curve["closed"])
                for k, x in enumerate(pieces):
                    label = key if len(pieces) == 1 else f"{key} (polyline {k})"
                    _check_extent(x, where, label, value)
                    usable(x, label)  # the file's own polygon
                    if points_given:
                        x = resample(x, curve["points"])
                        usable(x, label)
                    polygons.append(np.ascontiguousarray(x, dtype=float))
                    names.append(label)
                    embedded.append(simple)
                    turns.append(curve["turning_number"])
                    spacings.append((f"{name}.spacing", curve["spacing"]))
                    closed.append(is_closed)
                    owner.append(number)
                if not points_given:
                    curve["points"] = int(sum(p.shape[0] for p in pieces))
            else:
                x = build_curve(curve, where, directory)
                _check_extent(x, where, key, value)
                usable(x, key)
                polygons.append(np.ascontiguousarray(x, dtype=float))
                names.append(name)
                embedded.append(simple)
                turns.append(curve["turning_number"])
                spacings.append((f"{name}.spacing", curve["spacing"]))
                closed.append(is_closed)
                owner.append(number)
        except ExpressionError as err:
            raise case_error(where, name, ..., str(err)) from None
        except FlowError as err:
            if isinstance(err, CaseError):
                raise
            raise case_error(where, name, ..., str(err)) from None
    state = State.from_curves(polygons, closed=closed)
    if state.curves > 1 and all(embedded):
        i, j = find_intersection_of(state.x, state.offsets, state.closed)
        if i >= 0:
            ci = int(np.searchsorted(state.offsets, i, side="right") - 1)
            cj = int(np.searchsorted(state.offsets, j, side="right") - 1)
            p1, p2 = _crossing_point(state.x, state.offsets, i, j)
            rule = (f"crosses {names[cj]} at ({p1:.6g}, {p2:.6g}): initial curves must be "
                    "disjoint" if ci != cj else f"self-intersects at ({p1:.6g}, {p2:.6g})")
            raise case_error(where, names[ci], ..., rule)
    # Closed curves are oriented by their nesting among the closed ones; an open curve runs
    # as given, from its first point to its last.
    loops = [c for c in range(state.curves) if state.closed[c]]
    oriented, turned = orient_by_nesting([state.curve(c) for c in loops])
    curves = [state.curve(c) for c in range(state.curves)]
    flipped = [False] * state.curves
    for c, x, flip in zip(loops, oriented, turned, strict=True):
        curves[c] = x
        flipped[c] = flip
    turning = []
    for c, (x, given, name) in enumerate(zip(curves, turns, names, strict=True)):
        if not closed[c]:
            turning.append(0.0)  # an open curve keeps no total turning
            continue
        total = compute_tangent_angles(x)[1]
        m = round(abs(total) / (2.0 * np.pi))
        if given is not None and given != m:
            raise case_error(where, f"{name}.turning_number", given, f"the initial curve's tangent "
                         f"turns {total / (2 * np.pi):.4g} times, not {given}")
        turning.append(float(np.copysign(2.0 * np.pi * m, total)))
    spacing = [_formula(value, {"L": _polyline_length(x, closed[c])}, where, key)
               for c, ((key, value), x) in enumerate(zip(spacings, curves, strict=True))
               if value is not None]
    return InitialCurves(State.from_curves(curves, closed=closed), tuple(flipped),
                         tuple(turning), tuple(embedded), min(spacing) if spacing else None,
                         tuple(owner))


def _polyline_length(x: np.ndarray, closed: bool) -> float:
    steps = x - np.roll(x, 1, axis=0) if closed else np.diff(x, axis=0)
    return float(np.hypot(*steps.T).sum())


def _check_counts_early(document: Any, resolved: dict, where: str) -> None:
    """The step and snapshot counts, before any curve is built, when every N is known.

    They depend on N only (the finest curve's, as in :func:`build_case`): a case with 1e6
    points and 1e13 steps is refused without building its points. A curve file without
    ``points`` has its N from the file: checked after it is read.
    """
    raw = document.get("curves") if "curves" in resolved else [document.get("curve")]
    sizes = []
    for (_, curve), given in zip(curve_sections(resolved), raw or [], strict=False):
        if curve["type"] == "file" and not (isinstance(given, dict) and "points" in given):
            return
        sizes.append(int(curve["points"]))
    if sizes:
        out = resolved["output"]
        check_snapshots(build_time(resolved["time"], max(sizes), where),
                        Cadence(every=out["every"], every_steps=out["every_steps"]), where)


def build_case(document: Any, file: Path, where: str, *, output: str | Path | None = None) -> Case:
    """Validate an already loaded document (see :func:`load_case`)."""
    directory = file.parent
    resolved = resolve_case(document, where, directory)
    _check_counts_early(document, resolved, where)
    initial = build_curves(document, resolved, where, directory)
    state = initial.state
    ends = build_ends(resolved, initial, where)
    law = build_law(resolved["velocity"], where, directory)
    if law.surface is not None:
        for c in range(state.curves):
            _check_surface(law, resolved["velocity"], state.curve(c), where)
    tangential = build_tangential(resolved["tangential"], where)
    # N in time formulas: the points of the finest curve (one curve: its N).
    time = build_time(resolved["time"], int(state.sizes.max()), where)
    out = resolved["output"]
    if output is None:
        output_dir = _inside(directory, out["directory"], where, "output.directory")
    else:
        output_dir = Path(output).resolve()
    cadence = Cadence(every=out["every"], every_steps=out["every_steps"])
    check_snapshots(time, cadence, where)
    return Case(file=file, resolved=resolved, state=state, law=law, tangential=tangential,
                time=time, cadence=cadence, fields=tuple(out["fields"]), output_dir=output_dir,
                reversed_curves=initial.reversed, turning=initial.turning,
                embedded=initial.embedded,
                topology=build_topology(resolved["topology"], initial), ends=ends)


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
                           # geodesic | sharp-image | expression | surface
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
