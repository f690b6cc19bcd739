"""The study file: ``study.yaml`` checked into a :class:`Study` of runs (:func:`load_study`).

The keys of a study file and their rules; every problem is a :func:`flow.schema.case_error`
line from the one validator (:class:`flow.schema.Checker`), naming ``study.yaml``, the key
path, the value and the rule. See :mod:`flow.study` for the file's format.
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flow import exact, measures
from flow.case import apply_overrides, build_case, case_file, read_document
from flow.expr import parse_expression
from flow.schema import Checker, case_error, display_path, exact_solution_of

STUDY_FILE = "study.yaml"
OUTPUT = "output"
TOP_KEYS = ("name", "description", "case", "set", "sweep", "variants", "measures", "table")
MEASURE_KEYS = {
    "errors": {"exact": "affine-ellipse", "t_M": None, "M": 200},
    "eoc": {"over": "curve.points"},
    "discrepancy": {"exact": "weighted-ellipse", "T": 1.0, "M": 200},
    "defects": {},
    "distance": {"rescale": False, "points": None},
}
TABLE_KEYS = ("title", "layout", "where", "rows", "columns", "measures", "labels", "published",
              "source", "format")
LAYOUTS = ("eoc", "grid")
RUN_COLUMNS = ("status", "message", "steps", "wall_time")
#: Most runs (combinations of the sweep and the variants) one study may have.
MAX_RUNS = 1000
#: Most samples (measures.*.M) a measure may take in one run.
MAX_SAMPLES = 100_000
#: Widest and most precise table cell a ``table[].format`` may ask for (characters).
MAX_FORMAT_WIDTH = 40
MAX_FORMAT_PRECISION = 20

# --------------------------------------------------------------------------------------------
# The study file


@dataclass(frozen=True)
class Run:
    """One combination of the sweep.

    Attributes
    ----------
    values : tuple
        The value of each study column (the variant column holds the variant's name).
    overrides : dict
        Dotted case keys -> values for this run (``set``, the sweep, the variant).
    """

    values: tuple
    overrides: dict

    @property
    def key(self) -> tuple[str, ...]:
        """The values as written in the CSV files: identifies the run across reruns."""
        return tuple(format_cell(v) for v in self.values)


@dataclass(frozen=True)
class Table:
    """One table of ``table.md`` (see the module docstring)."""

    title: str
    layout: str
    where: dict
    rows: str
    columns: str
    measures: tuple[str, ...]
    labels: dict
    published: Any
    source: str
    format: str | None


@dataclass(frozen=True)
class Study:
    """A validated study.

    Attributes
    ----------
    file : Path
        ``study.yaml``.
    case_file : Path
        The base case file.
    document : dict
        The base case document with ``set`` applied (sent to the workers).
    columns : tuple of str
        The study columns: the swept keys in file order, then the variant column.
    runs : tuple of Run
    measures : dict
        ``name -> options`` with defaults filled in.
    tables : tuple of Table
    fingerprint : str
    """

    file: Path
    case_file: Path
    document: dict
    columns: tuple[str, ...]
    axes: dict
    runs: tuple[Run, ...]
    measures: dict
    tables: tuple[Table, ...]
    fingerprint: str
    name: str
    resolved: dict = field(default_factory=dict)

    @property
    def directory(self) -> Path:
        return self.file.parent

    @property
    def output_dir(self) -> Path:
        return self.directory / OUTPUT

    def measure_names(self) -> tuple[str, ...]:
        """Names of the measures every finished run reports, then the derived EOC names."""
        names: list[str] = []
        if "errors" in self.measures:
            names += measures.ERROR_NAMES
        if "discrepancy" in self.measures:
            names += measures.DISCREPANCY_NAMES
        if "defects" in self.measures:
            names += measures.DEFECT_NAMES
        if "distance" in self.measures:
            names += measures.DISTANCE_NAMES
        if "eoc" in self.measures:
            if "errors" in self.measures:
                names += measures.EOC_NAMES
            if "distance" in self.measures:
                names += measures.DISTANCE_EOC_NAMES
        return tuple(names)


def format_cell(value: Any) -> str:
    """A parameter value as written to the CSV files (``0.0`` and ``0`` are the same)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return str(int(value)) if value.is_integer() else repr(value)
    return str(value)


def study_file(path: str | Path) -> Path:
    """The ``study.yaml`` of a study directory (or the file itself)."""
    path = Path(path)
    return path / STUDY_FILE if path.is_dir() else path


def load_study(path: str | Path) -> Study:
    """Read and validate a study directory (or its ``study.yaml``); nothing runs.

    Raises
    ------
    CaseError
        The file, the key path, the value and the rule of the first problem found; the base
        case is loaded (with ``set``) and its problems are reported the same way.
    """
    file = study_file(path)
    where = display_path(file)
    check = Checker(where)
    doc = read_document(file, where)
    doc = check.mapping("", doc, TOP_KEYS)
    if "case" not in doc:
        raise check.error("case", ..., "is required: the base case file or directory, "
                          "relative to the study directory")
    if not isinstance(doc["case"], str) or not doc["case"]:
        raise check.error("case", doc["case"], "must be a path (string)")
    base = case_file(file.parent / doc["case"])
    if not base.exists():
        raise check.error("case", doc["case"], f"file not found ({display_path(base)})")
    fixed = check.mapping("set", doc.get("set"))
    for name, value in fixed.items():
        check.case_key("set", name)
    sweep = check.mapping("sweep", doc.get("sweep"))
    axes: dict[str, list] = {}
    for name, values in sweep.items():
        check.case_key("sweep", name)
        if name in fixed:
            raise check.error(f"sweep.{name}", values, "is also in set: give it in one place")
        if not isinstance(values, list) or not values:
            raise check.error(f"sweep.{name}", values, "must be a non-empty list of values")
        for i, value in enumerate(values):
            check.scalar(f"sweep.{name}[{i}]", value)
        cells = [format_cell(v) for v in values]
        if len(set(cells)) != len(cells):
            raise check.error(f"sweep.{name}", values, "must not repeat a value")
        axes[name] = list(values)
    variants, variant_column = _variants(check, doc.get("variants"), fixed, axes)
    if variant_column is not None:
        axes[variant_column] = list(variants)
    if not axes:
        raise check.error("sweep", ..., "is required: at least one key with a list of values "
                          "(or variants)")
    runs_count = math.prod(len(v) for v in axes.values())
    if runs_count > MAX_RUNS:
        sizes = " x ".join(f"{len(v)} ({k})" for k, v in axes.items())
        raise check.error("sweep", ..., f"has {sizes} = {runs_count} combinations: at most "
                          f"{MAX_RUNS} runs in one study (split it, or sweep fewer values)")
    case_where = display_path(base)
    document = read_document(base, case_where)
    if not isinstance(document, dict):
        raise case_error(case_where, "", document, "must be a mapping of sections")
    document = apply_overrides(document, fixed, where=where)
    # The base case must be valid on its own: its problems are the study's, not one run's.
    case = build_case(copy.deepcopy(document), base, case_where)
    chosen = _measures(check, doc.get("measures"), axes, case.resolved)
    columns = tuple(axes)
    runs = []
    for combo in itertools.product(*axes.values()):
        overrides: dict[str, Any] = {}
        for name, value in zip(columns, combo):
            if name == variant_column:
                overrides.update(variants[value])
            else:
                overrides[name] = value
        runs.append(Run(values=tuple(combo), overrides=overrides))
    study_name = doc.get("name") if isinstance(doc.get("name"), str) else file.parent.name
    tables = _tables(check, doc.get("table"), axes, chosen, variant_column)
    fingerprint = hashlib.sha256(json.dumps(
        {"case": case.resolved, "variants": variants, "measures": chosen},
        sort_keys=True, default=str).encode()).hexdigest()[:16]
    resolved = {"name": study_name, "case": str(doc["case"]), "set": fixed, "sweep": sweep,
                "variants": {"column": variant_column, "values": variants} if variants else {},
                "measures": chosen, "case_resolved": case.resolved}
    return Study(file=file, case_file=base, document=document, columns=columns, axes=axes,
                 runs=tuple(runs), measures=chosen, tables=tuple(tables),
                 fingerprint=fingerprint, name=study_name, resolved=resolved)


def _variants(check: Checker, value: Any, fixed: dict, axes: dict) -> tuple[dict, str | None]:
    if value is None:
        return {}, None
    spec = check.mapping("variants", value, ("column", "values"))
    column = spec.get("column", "variant")
    if not isinstance(column, str) or not column:
        raise check.error("variants.column", column, "must be a column name")
    if column in axes or column in ("measure", "value", *RUN_COLUMNS):
        raise check.error("variants.column", column, "is already a column of results.csv")
    values = check.mapping("variants.values", spec.get("values"))
    if not values:
        raise check.error("variants.values", ..., "must name at least one variant")
    out: dict[str, dict] = {}
    for name, overrides in values.items():
        key = f"variants.values.{name}"
        if not isinstance(name, str):
            raise check.error(key, name, "a variant name must be a string")
        overrides = check.mapping(key, overrides)
        for case_key in overrides:
            check.case_key(key, case_key)
            if case_key in fixed or case_key in axes:
                raise check.error(f"{key}.{case_key}", overrides[case_key],
                                  "is also in set or sweep: give it in one place")
            check.scalar(f"{key}.{case_key}", overrides[case_key])
        out[name] = dict(overrides)
    return out, column


def _measures(check: Checker, value: Any, axes: dict, case: dict) -> dict:
    spec = check.mapping("measures", value, tuple(MEASURE_KEYS))
    if not spec:
        raise check.error("measures", ..., f"must name at least one of {', '.join(MEASURE_KEYS)}")
    out: dict[str, dict] = {}
    for name, options in spec.items():
        options = check.mapping(f"measures.{name}", options, tuple(MEASURE_KEYS[name]))
        full = {**MEASURE_KEYS[name], **options}
        key = f"measures.{name}"
        if "exact" in full and full["exact"] not in measures.EXACT_SOLUTIONS:
            raise check.error(f"{key}.exact", full["exact"],
                              f"must be one of {', '.join(measures.EXACT_SOLUTIONS)}")
        if "M" in full:
            full["M"] = check.count(f"{key}.M", full["M"])
            if full["M"] > MAX_SAMPLES:
                raise check.error(f"{key}.M", full["M"], f"must be <= {MAX_SAMPLES}")
        if name == "errors":
            if full["t_M"] is None:
                raise check.error(f"{key}.t_M", ..., "is required: samples at t_j = t_M j / M")
            full["t_M"] = check.positive(f"{key}.t_M", full["t_M"])
        if name == "discrepancy":
            full["T"] = check.positive(f"{key}.T", full["T"])
        if name == "eoc":
            if "errors" not in spec and "distance" not in spec:
                raise check.error(key, options, "needs measures.errors or measures.distance "
                                  "(EOC compares errors)")
            if full["over"] not in axes:
                raise check.error(f"{key}.over", full["over"],
                                  f"must be a swept key (one of {', '.join(axes)})")
        if name in ("errors", "discrepancy") and case["curve"]["type"] != "ellipse":
            raise case_error(check.where, key, ..., f"compares with an exact ellipse, but the "
                            f"base case has curve.type {case['curve']['type']}")
        if name == "distance":
            _check_distance(check, key, full, case)
        if name == "defects" and case["curve"]["type"] not in ("ellipse", "circle"):
            raise case_error(check.where, key, ..., "needs curve.type ellipse or circle (the "
                            "exact length and area)")
        out[name] = full
    return out


def _check_distance(check: Checker, key: str, full: dict, case: dict) -> None:
    """The options of ``measures.distance`` and whether the base case has an exact solution."""
    if not isinstance(full["rescale"], bool):
        raise check.error(f"{key}.rescale", full["rescale"], "must be true or false")
    if full["points"] is not None:
        full["points"] = check.count(f"{key}.points", full["points"])
        if full["points"] < 3:
            raise check.error(f"{key}.points", full["points"], "must be >= 3")
    solution = exact_solution_of(case, check.where)
    if solution is None:
        raise case_error(check.where, key, ..., "needs an exact solution: curve.type exact, or "
                        "curve.type circle with velocity.law curvature or power")
    end = case["time"]["end"]
    if end is None:
        raise case_error(check.where, key, ..., "compares at time.end: the base case must set it")
    t0 = case["curve"].get("t0", 0.0)
    if not t0 + end < solution.t_max:
        raise case_error(check.where, key, ..., f"the exact solution {solution.name} vanishes at "
                        f"t = {solution.t_max:g}, before curve.t0 + time.end = {t0 + end:g}")
    law = case["velocity"]["law"]
    needed = {"angenent-oval": ("curvature",), "abresch-langer": ("curvature",),
              "circle-power": ("curvature", "power"), "wulff": ("anisotropic",)}[solution.name]
    if law not in needed:
        raise case_error(check.where, key, ..., f"{solution.name} solves {solution.law}, but "
                        f"velocity.law is {law}")
    if solution.name == "wulff" and not full["rescale"]:
        # Only with the mobility sigma is the Wulff shape self-similar (flow.exact.wulff_shape).
        nu = np.linspace(0.0, 2.0 * np.pi, 97)
        want = exact.wulff_law_weight(case["curve"]["sigma"])
        w = parse_expression(case["velocity"]["w"], ("x1", "x2", "nu", "k"))
        got = np.broadcast_to(w.evaluate(x1=0.0 * nu, x2=0.0 * nu, nu=nu, k=1.0 + 0.0 * nu),
                              nu.shape)
        ref = np.broadcast_to(parse_expression(want, ("nu",)).evaluate(nu=nu), nu.shape)
        if not np.allclose(got, ref, rtol=1e-12, atol=0.0):
            raise case_error(check.where, key, ..., f"the Wulff shape of sigma keeps its shape "
                            f"and size only under velocity.w = {want}: set it, or compare "
                            f"shapes only with rescale: true")


def _tables(check: Checker, value: Any, axes: dict, chosen: dict,
            variant_column: str | None) -> list[Table]:
    if value is None:
        return []
    if not isinstance(value, list):
        raise check.error("table", value, "must be a list of tables")
    produced = {"errors": measures.ERROR_NAMES, "eoc": measures.EOC_NAMES,
                "discrepancy": measures.DISCREPANCY_NAMES, "defects": measures.DEFECT_NAMES,
                "distance": measures.DISTANCE_NAMES}
    names = {name for measure in chosen if measure in produced for name in produced[measure]}
    if "distance" in chosen and "eoc" in chosen:
        names |= set(measures.DISTANCE_EOC_NAMES)
    cells = {name: {format_cell(v) for v in values} for name, values in axes.items()}
    tables = []
    for i, spec in enumerate(value):
        key = f"table[{i}]"
        spec = check.mapping(key, spec, TABLE_KEYS)
        layout = spec.get("layout", "grid")
        if layout not in LAYOUTS:
            raise check.error(f"{key}.layout", layout, f"must be one of {', '.join(LAYOUTS)}")
        where = check.mapping(f"{key}.where", spec.get("where"))
        for name, v in where.items():
            if name not in axes:
                raise check.unknown(f"{key}.where", name, list(axes))
            if format_cell(v) not in cells[name]:
                raise check.error(f"{key}.where.{name}", v,
                                  f"is not a swept value ({', '.join(sorted(cells[name]))})")
        if layout == "eoc":
            if "eoc" not in chosen:
                raise check.error(f"{key}.layout", layout, "needs measures.eoc")
            rows, columns = chosen["eoc"]["over"], "measure"
            table_measures = measures.ERROR_NAMES + measures.EOC_NAMES
        else:
            rows = spec.get("rows", "measure")
            columns = spec.get("columns", "measure")
            for part, name in (("rows", rows), ("columns", columns)):
                if name != "measure" and name not in axes:
                    raise check.error(f"{key}.{part}", name,
                                      f"must be 'measure' or a study column ({', '.join(axes)})")
            if (rows == "measure") == (columns == "measure"):
                raise check.error(f"{key}.rows", rows, "exactly one of rows and columns must be "
                                  "'measure'")
            table_measures = spec.get("measures")
            if table_measures is None:
                table_measures = sorted(names)
            if not isinstance(table_measures, list) or not table_measures:
                raise check.error(f"{key}.measures", table_measures, "must be a list of names")
            for name in table_measures:
                if name not in names:
                    close = difflib.get_close_matches(str(name), sorted(names), n=1)
                    hint = f" (did you mean {close[0]!r}?)" if close else ""
                    raise check.error(f"{key}.measures", name,
                                      f"is not a measure of this study{hint}")
        free = [c for c in axes if c not in where and c not in (rows, columns)
                and len(axes[c]) > 1]
        if free:
            raise check.error(f"{key}.where", where, f"must fix {', '.join(free)} (more than "
                              f"one value is swept and the table shows neither)")
        labels = check.mapping(f"{key}.labels", spec.get("labels"))
        published = spec.get("published")
        if published is not None:
            published = _published(check, f"{key}.published", published, layout)
        fmt = spec.get("format")
        if fmt is not None:
            _check_format(check, f"{key}.format", fmt)
        title = spec.get("title", f"Table {i + 1}")
        tables.append(Table(title=str(title), layout=layout, where=dict(where), rows=rows,
                            columns=columns, measures=tuple(table_measures),
                            labels={format_cell(k): str(v) for k, v in labels.items()},
                            published=published, source=str(spec.get("source", "")),
                            format=fmt))
    return tables


# A Python format spec for floats: [[fill]align][sign][z][#][0][width][grouping][.precision][type]
_FORMAT_SPEC = re.compile(r"(?:.?[<>=^])?[-+ ]?z?#?0?(?P<width>[0-9]*)[,_]?"
                          r"(?:\.(?P<precision>[0-9]+))?[eEfFgGn%]?", re.DOTALL)


def _check_format(check: Checker, key: str, fmt: Any) -> None:
    """A float format spec whose cells are at most :data:`MAX_FORMAT_WIDTH` wide.

    The width and precision are read from the text before the spec is ever used: ``format``
    itself would allocate a ``'>1500000000'`` cell.
    """
    rule = "must be a Python format spec for numbers like '.7f' or '>12.4e'"
    if not isinstance(fmt, str) or len(fmt) > 30:
        raise check.error(key, fmt if isinstance(fmt, (str, int, float)) else ..., rule)
    match = _FORMAT_SPEC.fullmatch(fmt)
    if match is None:
        raise check.error(key, fmt, rule)
    width = int(match["width"] or 0)
    precision = int(match["precision"] or 0)
    if width > MAX_FORMAT_WIDTH:
        raise check.error(key, fmt, f"asks for cells {width} characters wide: at most "
                          f"{MAX_FORMAT_WIDTH}")
    if precision > MAX_FORMAT_PRECISION:
        raise check.error(key, fmt, f"asks for {precision} digits: at most "
                          f"{MAX_FORMAT_PRECISION}")
    try:
        format(1.0, fmt)
    except (ValueError, TypeError):
        raise check.error(key, fmt, rule) from None


def _published(check: Checker, key: str, value: Any, layout: str) -> dict:
    """``eoc``: N -> three rows (p = 1, 2, inf) of six numbers (E, EOC for q = 1, 2, inf);
    ``grid``: row label -> a list of numbers, one per column (null where not published)."""
    value = check.mapping(key, value)
    out: dict[str, Any] = {}
    for row, entries in value.items():
        where = f"{key}.{row}"
        if layout == "eoc":
            if isinstance(row, bool) or not isinstance(row, int):
                raise check.error(where, row, "must be keyed by N (an integer)")
            if not (isinstance(entries, list) and len(entries) == 3
                    and all(isinstance(r, list) and len(r) == 6 for r in entries)):
                raise check.error(where, entries, "must be three rows (p = 1, 2, inf) of six "
                                  "values: E, EOC for q = 1, 2, inf")
            flat = [v for r in entries for v in r]
        else:
            if not isinstance(entries, list):
                raise check.error(where, entries, "must be a list of values, one per column")
            flat = entries
        for v in flat:
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))):
                raise check.error(where, v, "published values must be numbers or null")
        out[format_cell(row)] = entries
    return out


@dataclass
class Record:
    """What is known about one run."""

    run: Run
    status: str = "pending"
    message: str = ""
    steps: int = 0
    wall_time: float = 0.0
    measures: dict = field(default_factory=dict)
    skipped: bool = False
