"""``flow study STUDY_DIR``: parameter sweeps of a case on Dask, gathered into tables.

A study directory holds ``study.yaml``::

    name: Tables 2-5                  # optional title
    case: case.yaml                   # the base case (file or case directory), relative path
    set: {time.end: 1.5}              # optional: overrides applied to every run
    sweep:                            # dotted case keys -> lists; every combination is a run
      curve.points: [16, 32, 64, 128, 256]
      tangential.epsilon: [0, 0.1, 0.5, 0.9]
    variants:                         # optional: named override sets, one more sweep axis
      column: phi                     # its column in results.csv (default: variant)
      values:
        uniform: {tangential.shape: smoothed, tangential.epsilon: 0}
        k^(2/3): {tangential.shape: power, tangential.p: 0.6666666666666666}
    measures:                         # what each run computes while it runs (flow.measures)
      errors: {exact: affine-ellipse, t_M: 1.5, M: 200}    # E_p*_q*
      eoc: {over: curve.points}                            # EOC_p*_q* between N/2 and N
      discrepancy: {exact: weighted-ellipse, T: 1, M: 200} # DL_q*, DA_q*
      defects: {}                                          # DL, DA of the initial polygon
      distance: {rescale: false}      # HD, MD, EL, EA against the case's exact solution at
                                      # time.end (curve.type exact, or a circle; issue 15)
    table:                            # the tables of table.md
      - title: Table 2 (eps = 0)
        layout: eoc                   # N x p rows, E/EOC columns as in Tables 2-5
        where: {tangential.epsilon: 0}
        published: {16: [[0.538022, null, ...], ...], ...}   # the paper's rows, if visible
      - title: Table 6
        layout: grid                  # rows x columns, each a study column or 'measure'
        rows: phi
        columns: measure
        measures: [DL_q1, DL_q2, DL_qinf, DA_q1, DA_q2, DA_qinf]

Everything is checked (:func:`load_study`) before any run starts; a problem is a
:class:`~flow.errors.CaseError` naming ``study.yaml``, the key path, the value and the rule.
A combination that makes the case itself invalid (``curve.points: 2``) is not a study error:
that run fails, with the case's message, and the others go on.

Every combination runs as its own :func:`flow.runner.run_case` (``write=False``) in one Dask
task: on a :class:`distributed.LocalCluster` with one single-threaded worker process per core
(``--workers N``), or on an existing cluster (``--scheduler ADDRESS``); the same code path, a
:class:`distributed.Client` either way. The workers must see the study's files under the same
paths (they receive the case document, but images and point files are read by the worker).

Output, in ``STUDY_DIR/output/``, rewritten atomically after every completed run:

* ``results.csv`` -- tidy: one row per run and measure; one column per swept parameter (named
  by its key, and the variant column), then ``measure`` and ``value``. Only finished runs have
  rows; the ``EOC_*`` rows are derived from two runs (N/2 and N) and recomputed every time.
* ``runs.csv`` -- one row per run: the parameter columns, ``status`` (``finished`` or
  ``failed``), ``message``, ``steps``, ``wall_time`` (seconds, of the run itself).
* ``table.md`` -- the tables as laid out in the paper, the published value in parentheses
  beside each computed one where the paper's table is visible, failed runs with their message.
* ``study.json`` -- the resolved study and a fingerprint of what the results depend on.

Rerunning a study skips the runs already finished in ``runs.csv`` (``--force`` reruns all);
failed runs are retried. The fingerprint covers the base case, ``set``, ``variants`` and
``measures``: if one of them changed, the old results are refused (``--force`` discards
them), while adding sweep values just adds runs.

Exit codes: 0 every run finished, 2 bad study file or arguments (CaseError), 3 some runs
failed (the others are complete), 130 stopped (``should_stop``; the CLI exits 143 for a
SIGTERM): pending runs are cancelled, completed ones are kept and a rerun resumes. With
``--scheduler`` a run already executing on an external worker cannot be interrupted; it
finishes there and its result is discarded; the local cluster's workers are killed.

Bounds (checked by :func:`load_study` before any work): :data:`MAX_RUNS` combinations,
:data:`MAX_SAMPLES` samples per measure, a ``table[].format`` at most
:data:`MAX_FORMAT_WIDTH` wide with at most :data:`MAX_FORMAT_PRECISION` digits. ``--scheduler``
is ``tcp://HOST:PORT`` (:func:`parse_scheduler`), probed with a bounded read of its handshake
(:func:`probe_scheduler`) before distributed connects. Every wait on the network or on Dask
has a deadline and polls ``should_stop`` every :data:`POLL` seconds (:func:`_wait`).
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import csv
import difflib
import hashlib
import io
import itertools
import json
import math
import os
import re
import signal
import socket
import struct
import threading
import time as _time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from flow import exact, measures
from flow.case import apply_overrides, build_case, case_file, read_document
from flow.schema import Checker, case_error, display_path, exact_solution_of
from flow.errors import CaseError, FlowError
from flow.expr import parse_expression
from flow.io.atomic import atomic_write_text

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
EXIT_OK, EXIT_BAD, EXIT_FAILED, EXIT_STOPPED = 0, 2, 3, 130
# Relative agreement with a published table that counts as reproduced (printed in table.md).
AGREEMENT = 1e-4

#: Most runs (combinations of the sweep and the variants) one study may have.
MAX_RUNS = 1000
#: Most samples (measures.*.M) a measure may take in one run.
MAX_SAMPLES = 100_000
#: Widest and most precise table cell a ``table[].format`` may ask for (characters).
MAX_FORMAT_WIDTH = 40
MAX_FORMAT_PRECISION = 20
#: Seconds to connect to a ``--scheduler`` and receive its handshake (each attempt).
CONNECT_TIMEOUT = 10.0
#: Seconds a local cluster may take to start its workers.
STARTUP_TIMEOUT = 120.0
#: Seconds to close the client and the local cluster; after a stop, when the workers are
#: killed first, the cluster gets STOP_CLOSE_TIMEOUT.
CLOSE_TIMEOUT = 2.0
STOP_CLOSE_TIMEOUT = 0.5
#: Seconds the connection to the scheduler may be lost before the study gives up.
LOST_TIMEOUT = 30.0
#: Largest handshake (bytes) a Dask scheduler sends on connect; anything else is not Dask.
MAX_HANDSHAKE_BYTES = 1 << 20
# How often waits poll for a stop (Ctrl-C, SIGTERM), in seconds.
POLL = 0.05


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
    names = set()
    if "errors" in chosen:
        names |= set(measures.ERROR_NAMES)
    if "eoc" in chosen:
        names |= set(measures.EOC_NAMES)
    if "discrepancy" in chosen:
        names |= set(measures.DISCREPANCY_NAMES)
    if "defects" in chosen:
        names |= set(measures.DEFECT_NAMES)
    if "distance" in chosen:
        names |= set(measures.DISTANCE_NAMES)
        if "eoc" in chosen:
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


# --------------------------------------------------------------------------------------------
# One run (a Dask task)


def build_measures(options: Mapping[str, dict], case: dict) -> list:
    """The measure objects of one run, from the study's options and the run's resolved case."""
    curve = case["curve"]
    if curve["type"] == "circle":
        a = b = float(curve["radius"])
    else:
        a, b = float(curve.get("a", 1.0)), float(curve.get("b", 1.0))
    center = curve.get("center", [0.0, 0.0])
    out = []
    for name, spec in options.items():
        if name == "errors":
            scale = measures.exact_scale(spec["exact"], a, b)
            out.append(measures.ErrorMeasure(scale, a, b,
                                             measures.sample_times(spec["t_M"], spec["M"]),
                                             center))
        elif name == "discrepancy":
            scale = measures.exact_scale(spec["exact"], a, b, spec["T"])
            out.append(measures.DiscrepancyMeasure(
                scale, exact.ellipse_length(a, b), exact.ellipse_area(a, b),
                measures.sample_times(spec["T"], spec["M"])))
        elif name == "defects":
            out.append(measures.DefectMeasure(exact.ellipse_length(a, b),
                                              exact.ellipse_area(a, b)))
        elif name == "distance":
            out.append(measures.DistanceMeasure(
                exact_solution_of(case), case["time"]["end"], t0=curve.get("t0", 0.0),
                rescale=spec["rescale"], reference_points=spec["points"]))
    return out


def execute_run(document: dict, file: str, where: str, overrides: dict,
                options: dict) -> dict:
    """Run one combination; the Dask task. Returns a plain dict (status, message, measures).

    A bad parameter (:class:`CaseError`) or a numerical breakdown is a ``failed`` run, as is a
    run that ends before its last sample time; other exceptions propagate to the client.
    """
    from flow.runner import run_case

    wall0 = _time.perf_counter()
    out = {"status": "failed", "message": "", "steps": 0, "wall_time": 0.0, "measures": {}}
    try:
        case = build_case(apply_overrides(document, overrides, where=where), Path(file), where)
        taken = build_measures(options, case.resolved)
        result = run_case(file, case=case, write=False, measures=taken)
    except FlowError as err:
        out.update(message=str(err), wall_time=_time.perf_counter() - wall0)
        return out
    out.update(steps=result.steps, wall_time=_time.perf_counter() - wall0)
    if result.status != "finished":
        out["message"] = result.message
        return out
    for m in taken:
        wanted = max(len(m.sample_times), 1)
        if m.reached < wanted:
            out["message"] = (f"{type(m).__name__} saw {m.reached} of {wanted} samples: "
                              f"the run ended first ({result.message})")
            return out
    out.update(status="finished", message=result.message, measures=result.measures)
    return out


# --------------------------------------------------------------------------------------------
# Output files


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


def _csv(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return buffer.getvalue()


def derived_eoc(study: Study, records: Sequence[Record]) -> dict[tuple, dict[str, float]]:
    """``EOC_*`` of every finished run whose N/2 run (all else equal) finished too."""
    if "eoc" not in study.measures:
        return {}
    over = study.columns.index(study.measures["eoc"]["over"])
    groups: dict[tuple, dict[int, Record]] = {}
    for r in records:
        if r.status != "finished":
            continue
        n = r.run.values[over]
        if isinstance(n, bool) or not isinstance(n, int):
            continue
        rest = r.run.key[:over] + r.run.key[over + 1:]
        groups.setdefault(rest, {})[n] = r
    out = {}
    for group in groups.values():
        values = measures.eoc_values({n: r.measures for n, r in group.items()})
        for n, eocs in values.items():
            out[group[n].run.key] = eocs
    return out


def write_outputs(study: Study, records: Sequence[Record]) -> None:
    """Rewrite ``results.csv``, ``runs.csv`` and ``table.md`` atomically."""
    out = study.output_dir
    out.mkdir(parents=True, exist_ok=True)
    eocs = derived_eoc(study, records)
    result_rows = []
    run_rows = []
    for r in records:
        if r.status == "pending":
            continue
        run_rows.append([*r.run.key, r.status, r.message, r.steps, f"{r.wall_time:.3f}"])
        if r.status != "finished":
            continue
        values = {**r.measures, **eocs.get(r.run.key, {})}
        for name in study.measure_names():
            if name in values:
                result_rows.append([*r.run.key, name, repr(float(values[name]))])
    atomic_write_text(out / "results.csv", _csv([*study.columns, "measure", "value"],
                                                 result_rows))
    atomic_write_text(out / "runs.csv", _csv([*study.columns, *RUN_COLUMNS], run_rows))
    atomic_write_text(out / "table.md", render_tables(study, records, eocs))


def read_previous(study: Study) -> dict[tuple, Record]:
    """Finished runs of an earlier invocation (``runs.csv`` + ``results.csv``), by run key."""
    out = study.output_dir
    where = display_path(study.file)
    runs_file, results_file, meta = out / "runs.csv", out / "results.csv", out / "study.json"
    if not runs_file.exists():
        return {}
    if meta.exists():
        try:
            previous = json.loads(meta.read_text(encoding="utf-8")).get("fingerprint")
        except (OSError, ValueError):
            previous = None
        if previous is not None and previous != study.fingerprint:
            raise case_error(where, "", ..., f"{display_path(out)} holds results of a different "
                            f"study (the base case, set, variants or measures changed): use "
                            f"--force to discard them")
    by_key = {r.key: r for r in study.runs}
    width = len(study.columns)
    records: dict[tuple, Record] = {}
    try:
        with runs_file.open(newline="", encoding="utf-8") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            if header != [*study.columns, *RUN_COLUMNS]:
                return {}
            for row in reader:
                key = tuple(row[:width])
                if key in by_key and row[width] == "finished":
                    records[key] = Record(by_key[key], "finished", row[width + 1],
                                          int(row[width + 2]), float(row[width + 3]),
                                          skipped=True)
        with results_file.open(newline="", encoding="utf-8") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            if header != [*study.columns, "measure", "value"]:
                return {}
            for row in reader:
                key = tuple(row[:width])
                name = row[width]
                if key in records and not name.startswith("EOC_"):
                    records[key].measures[name] = float(row[width + 1])
    except (OSError, ValueError, IndexError, StopIteration):
        return {}  # unreadable: rerun everything rather than trust it
    return {k: r for k, r in records.items() if r.measures}


# --------------------------------------------------------------------------------------------
# table.md

_DEFAULT_FORMATS = {"E": ".7f", "EOC": ".3f"}
_HEADERS = {**{f"E_p{p}_q{q}": f"E_{{{p},{q}}}" for p in measures.NORMS for q in measures.NORMS},
            **{f"EOC_p{p}_q{q}": f"EOC_{{{p},{q}}}" for p in measures.NORMS
               for q in measures.NORMS},
            **{f"D{s}_q{q}": f"Delta_{{{s},{q}}}" for s in "LA" for q in measures.NORMS},
            "DL": "Delta_L", "DA": "Delta_A",
            "HD": "d_H", "MD": "d_M", "EL": "|L_h/L - 1|", "EA": "|A_h/A - 1|",
            **{f"EOC_{n}": f"EOC({n})" for n in measures.DISTANCE_NAMES}}


def _row(cells: Sequence[str]) -> str:
    """A Markdown table row; a ``|`` inside a cell (``|k|^(2/3)``) is escaped."""
    return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"


def _fmt(value: float | None, name: str, fmt: str | None) -> str:
    if value is None or not math.isfinite(value):
        return "n/a" if value is not None else ""
    spec = fmt or _DEFAULT_FORMATS.get(name.split("_")[0], ".4e")
    return format(value, spec)


class _Agreement:
    """Largest relative difference between computed and published values of one table."""

    def __init__(self) -> None:
        self.worst = 0.0
        self.worst_eoc = 0.0
        self.count = 0
        self.missing = 0

    def add(self, computed: float | None, published: float | None, name: str) -> None:
        if published is None:
            return
        if computed is None or not math.isfinite(computed):
            self.missing += 1
            return
        self.count += 1
        if name.startswith("EOC"):
            # Published EOC are rounded to 3 decimals: compared in absolute terms, apart.
            self.worst_eoc = max(self.worst_eoc, abs(computed - published))
            return
        self.worst = max(self.worst, abs(computed - published) / abs(published))

    def line(self, source: str) -> str:
        if not self.count and not self.missing:
            return ""
        verdict = "reproduced" if self.worst <= AGREEMENT and not self.missing else "NOT reproduced"
        text = (f"Published values ({source or 'the paper'}) in parentheses. Largest relative "
                f"difference of the E values: {self.worst:.2e} ({verdict} to {AGREEMENT:g}; "
                f"{self.count} published values compared")
        if self.missing:
            text += f", {self.missing} not computed"
        text += ")."
        if self.worst_eoc:
            text += f" Largest absolute difference of the EOC values: {self.worst_eoc:.4f}."
        return text


def _select(study: Study, records: Sequence[Record], where: dict) -> list[Record]:
    want = {study.columns.index(c): format_cell(v) for c, v in where.items()}
    return [r for r in records if all(r.run.key[i] == v for i, v in want.items())]


def render_tables(study: Study, records: Sequence[Record], eocs: dict) -> str:
    """The Markdown of ``table.md``."""
    done = sum(r.status != "pending" for r in records)
    lines = [f"# {study.name}", "",
             f"Generated by `flow study` from `{study.file.name}`: {done} of {len(records)} "
             f"runs done ({sum(r.status == 'finished' for r in records)} finished, "
             f"{sum(r.status == 'failed' for r in records)} failed).", ""]
    for table in study.tables:
        lines += _render_table(study, table, _select(study, records, table.where), eocs)
    failed = [r for r in records if r.status == "failed"]
    if failed:
        lines += ["## Failed runs", ""]
        for r in failed:
            lines.append(f"- {_label(study, r.run)}: {r.message}")
        lines.append("")
    return "\n".join(lines)


def _label(study: Study, run: Run) -> str:
    return ", ".join(f"{c} = {v}" for c, v in zip(study.columns, run.key))


def _values(record: Record | None, eocs: dict) -> dict:
    if record is None or record.status != "finished":
        return {}
    return {**record.measures, **eocs.get(record.run.key, {})}


def _cell(record: Record | None, eocs: dict, name: str, published: float | None,
          fmt: str | None, agreement: _Agreement) -> str:
    if record is None:
        text = "not run"
        value = None
    elif record.status == "failed":
        text, value = "failed", None
    elif record.status == "pending":
        text, value = "pending", None
    else:
        value = _values(record, eocs).get(name)
        text = _fmt(value, name, fmt)
    agreement.add(value, published, name)
    if published is not None:
        text += f" ({_fmt(float(published), name, fmt)})"
    return text


def _render_table(study: Study, table: Table, records: list[Record], eocs: dict) -> list[str]:
    lines = [f"## {table.title}", ""]
    agreement = _Agreement()
    if table.layout == "eoc":
        # As printed in the paper: the row label (printed "p") is the temporal q and the
        # column pairs are the spatial p = 1, 2, inf (docs/method.md, "Reading Tables 2-5").
        over = study.columns.index(table.rows)
        by_n = {r.run.values[over]: r for r in records}
        header = ["N", "q"]
        for p in measures.NORMS:
            header += [f"E_{{{p},q}}", f"EOC_{{{p},q}}"]
        lines += [_row(header), "|" + "---|" * len(header)]
        for n in study.axes[table.rows]:
            record = by_n.get(n)
            published = (table.published or {}).get(format_cell(n))
            for i, q in enumerate(measures.NORMS):
                row = [str(n) if i == 0 else "", q]
                for k, p in enumerate(measures.NORMS):
                    for m, prefix in enumerate(("E", "EOC")):
                        name = f"{prefix}_p{p}_q{q}"
                        pub = published[i][2 * k + m] if published else None
                        if prefix == "EOC" and name not in _values(record, eocs):
                            cell = "" if pub is None else f"({_fmt(pub, name, None)})"
                            if pub is not None and record is not None and \
                                    record.status == "finished":
                                agreement.missing += 1
                        else:
                            cell = _cell(record, eocs, name, pub, table.format, agreement)
                        row.append(cell)
                lines.append(_row(row))
        lines += ["", "Rows: the temporal exponent q (printed as p in the paper); columns: the "
                  "spatial exponent p (docs/method.md, \"Reading Tables 2-5\")."]
    else:
        param = table.columns if table.rows == "measure" else table.rows
        index = study.columns.index(param)
        by_value = {r.run.key[index]: r for r in records}
        values = [format_cell(v) for v in study.axes[param]]
        names = list(table.measures)
        published = table.published or {}
        if table.rows == "measure":
            header = [""] + [table.labels.get(v, v) for v in values]
            lines += [_row(header), "|" + "---|" * len(header)]
            for name in names:
                pub = published.get(name) or [None] * len(values)
                row = [_HEADERS.get(name, name)]
                for j, v in enumerate(values):
                    row.append(_cell(by_value.get(v), eocs, name,
                                     pub[j] if j < len(pub) else None, table.format, agreement))
                lines.append(_row(row))
        else:
            header = [param] + [_HEADERS.get(n, n) for n in names]
            lines += [_row(header), "|" + "---|" * len(header)]
            for v in values:
                pub = published.get(v) or [None] * len(names)
                row = [table.labels.get(v, v)]
                for j, name in enumerate(names):
                    row.append(_cell(by_value.get(v), eocs, name,
                                     pub[j] if j < len(pub) else None, table.format, agreement))
                lines.append(_row(row))
    lines.append("")
    note = agreement.line(table.source)
    if note:
        lines += [note, ""]
    return lines


# --------------------------------------------------------------------------------------------
# The command


class _ArgumentParser(argparse.ArgumentParser):
    """argparse that raises CaseError instead of exiting (the CLI prints it in one line)."""

    def error(self, message: str):  # noqa: D102 - argparse API
        raise case_error("flow study", "", ..., f"{message} (see flow study --help)")


def _parser() -> argparse.ArgumentParser:
    parser = _ArgumentParser(
        prog="flow study",
        description="Run every combination of a study directory's sweep on Dask and write "
                    "STUDY_DIR/output/results.csv, runs.csv and table.md.")
    parser.add_argument("study", help="study directory (holding study.yaml) or study file")
    parser.add_argument("--workers", type=int, default=None,
                        help="worker processes of the local cluster (default: one per core)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="use an existing Dask cluster, e.g. tcp://127.0.0.1:8786")
    parser.add_argument("--force", action="store_true",
                        help="rerun every run, discarding earlier results")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    return parser


def _priority(study: Study, run: Run) -> int:
    """Expected cost ~ N^3 (N^2 steps of O(N)): long runs first, for a short makespan."""
    n = run.overrides.get("curve.points", study.document.get("curve", {}).get("points", 100))
    try:
        return int(n) ** 3
    except (TypeError, ValueError):
        return 0


class _Stopped(Exception):
    """A stop (SIGINT/SIGTERM) arrived while the study waited for Dask."""


def _wait(function: Callable[[], Any], timeout: float, should_stop: Callable[[], bool] | None,
          what: str, on_abandon: Callable[[Any], None] | None = None) -> Any:
    """``function()`` in a helper thread, waited for at most ``timeout`` seconds.

    The wait polls ``should_stop`` every :data:`POLL` seconds (raising :class:`_Stopped`), so
    a Ctrl-C is honoured while Dask connects or starts; past the deadline it raises
    ``TimeoutError(what)``. A result that arrives after the caller gave up is passed to
    ``on_abandon`` (to close a client or cluster nobody will use).
    """
    box: dict[str, Any] = {}
    abandoned = threading.Event()
    lock = threading.Lock()

    def target() -> None:
        try:
            value = function()
        except BaseException as err:  # noqa: BLE001 - handed to the waiting thread
            box["error"] = err
            return
        with lock:
            box["value"] = value
            late = abandoned.is_set()
        if late and on_abandon is not None:
            with contextlib.suppress(Exception):
                on_abandon(value)

    thread = threading.Thread(target=target, name=f"flow-study: {what}", daemon=True)
    thread.start()
    deadline = _time.monotonic() + timeout
    try:
        while thread.is_alive():
            thread.join(POLL)
            if not thread.is_alive():
                break
            if should_stop is not None and should_stop():
                raise _Stopped(what)
            if _time.monotonic() > deadline:
                raise TimeoutError(what)
    except BaseException:
        with lock:
            abandoned.set()
            value = box.pop("value", None)
        if value is not None and on_abandon is not None:
            with contextlib.suppress(Exception):
                on_abandon(value)
        raise
    if "error" in box:
        raise box["error"]
    return box["value"]


# --scheduler: tcp://HOST:PORT or HOST:PORT; HOST a name, an IPv4 address or [an IPv6 address].
_SCHEDULER = re.compile(r"(?:(?P<scheme>[A-Za-z][A-Za-z0-9+.-]*)://)?"
                        r"(?P<host>\[[^\]]*\]|[^:/\[\]]*):(?P<port>[^:/]*)")
_HOST_LABEL = re.compile(r"[A-Za-z0-9](?:[A-Za-z0-9-]{0,61}[A-Za-z0-9])?")
MAX_ADDRESS_CHARS = 300


def _scheduler_error(value: str, rule: str) -> CaseError:
    shown = value if len(value) <= 80 else value[:77] + "..."
    return case_error("flow study", "--scheduler", shown, rule)


def parse_scheduler(value: str) -> tuple[str, int]:
    """``(host, port)`` of a ``--scheduler`` address ``tcp://HOST:PORT`` (or ``HOST:PORT``).

    Raises
    ------
    CaseError
        Anything else (another scheme, no port, a port out of 1..65535, a malformed host),
        naming ``--scheduler`` and the rule.
    """
    import ipaddress

    rule = "must be tcp://HOST:PORT (e.g. tcp://127.0.0.1:8786), the address of a Dask scheduler"
    if not isinstance(value, str) or len(value) > MAX_ADDRESS_CHARS or not value.isprintable():
        raise _scheduler_error(str(value), rule)
    match = _SCHEDULER.fullmatch(value.strip())
    if match is None:
        raise _scheduler_error(value, rule)
    scheme, host, port = match["scheme"], match["host"], match["port"]
    if scheme is not None and scheme.lower() != "tcp":
        raise _scheduler_error(value, f"{rule}; flow connects to tcp:// schedulers only (not "
                                      f"{scheme}://)")
    if not port.isdigit() or not 1 <= int(port) <= 65535:
        raise _scheduler_error(value, f"{rule}; the port must be a number in 1..65535")
    if host.startswith("["):
        try:
            host = str(ipaddress.IPv6Address(host[1:-1]))
        except ValueError:
            raise _scheduler_error(value, f"{rule}; {host} is not an IPv6 address") from None
    elif not host or len(host) > 253 or not all(_HOST_LABEL.fullmatch(label)
                                                 for label in host.split(".")):
        raise _scheduler_error(value, f"{rule}; {host!r} is not a host name or IP address")
    return host, int(port)


def _receive(sock: socket.socket, size: int, deadline: float) -> bytes:
    data = bytearray()
    while len(data) < size:
        left = deadline - _time.monotonic()
        if left <= 0:
            raise TimeoutError
        sock.settimeout(left)
        chunk = sock.recv(min(size - len(data), 65536))
        if not chunk:
            raise ConnectionError("the connection was closed")
        data += chunk
    return bytes(data)


def probe_scheduler(host: str, port: int, timeout: float = CONNECT_TIMEOUT) -> None:
    """Check that ``host:port`` answers as a Dask scheduler, reading at most a bounded handshake.

    A Dask server sends its handshake first: an 8-byte length, then that many bytes of
    frames (an 8-byte frame count and the frame lengths first). Anything else -- nothing
    within ``timeout``, a length above :data:`MAX_HANDSHAKE_BYTES` (an HTTP proxy's
    ``HTTP/1.1`` read as a length is 3 EiB, which distributed would try to allocate) -- is
    refused before distributed reads from it. A refused connection is retried until
    ``timeout`` (a scheduler that is still starting), as distributed does.

    Raises
    ------
    CaseError
        Naming ``--scheduler``, the address and what happened.
    """
    address = f"tcp://{host}:{port}" if ":" not in host else f"tcp://[{host}]:{port}"
    deadline = _time.monotonic() + timeout
    pause = 0.05
    while True:
        try:
            head, body = _handshake(host, port, deadline)
            break
        except CaseError:
            raise
        except socket.gaierror as err:
            raise _scheduler_error(address, f"cannot resolve the host {host!r}: "
                                            f"{err.strerror}") from None
        except TimeoutError:
            raise _scheduler_error(address, f"no Dask scheduler answered within {timeout:g} s") \
                from None
        except (ConnectionRefusedError, ConnectionResetError) as err:
            if _time.monotonic() + pause >= deadline:
                raise _scheduler_error(address, f"cannot connect: {err.strerror} (for "
                                                f"{timeout:g} s; is a Dask scheduler running "
                                                f"there?)") from None
            _time.sleep(pause)
            pause = min(2 * pause, 1.0)
        except OSError as err:
            reason = err.strerror or str(err) or type(err).__name__
            raise _scheduler_error(address, f"cannot connect: {reason} (is a Dask scheduler "
                                            f"running there?)") from None
    if head is None:
        raise _scheduler_error(address, f"answered, but not as a Dask scheduler (it sent "
                                        f"{body!r})")
    (frames,) = struct.unpack("Q", body[:8])
    if not 1 <= frames <= 64 or 8 + 8 * frames > len(body):
        raise _scheduler_error(address, f"answered, but not as a Dask scheduler (it sent "
                                        f"{(head + body)[:16]!r})")


def _handshake(host: str, port: int, deadline: float) -> tuple[bytes | None, bytes]:
    """The first message of the server: ``(length bytes, body)``, or ``(None, first bytes)``
    when the length is not that of a Dask handshake."""
    left = deadline - _time.monotonic()
    if left <= 0:
        raise TimeoutError
    with socket.create_connection((host, port), timeout=left) as sock:
        head = _receive(sock, 8, deadline)
        (size,) = struct.unpack("Q", head)
        if not 16 <= size <= MAX_HANDSHAKE_BYTES:
            return None, head
        return head, _receive(sock, size, deadline)


def _client(args, pending: int, should_stop: Callable[[], bool] | None):
    """A Dask client on ``--scheduler`` or on a new LocalCluster: ``(client, cluster)``.

    Every wait has a deadline (:data:`CONNECT_TIMEOUT`, :data:`STARTUP_TIMEOUT`) and honours
    ``should_stop`` (raising :class:`_Stopped`).
    """
    from distributed import Client, LocalCluster

    if args.scheduler is not None:
        host, port = parse_scheduler(args.scheduler)
        address = f"tcp://[{host}]:{port}" if ":" in host else f"tcp://{host}:{port}"
        _wait(lambda: probe_scheduler(host, port), CONNECT_TIMEOUT + 1, should_stop,
              "connecting to the scheduler")
        try:
            client = _wait(lambda: Client(address, timeout=f"{CONNECT_TIMEOUT}s"),
                           2 * CONNECT_TIMEOUT, should_stop, "connecting to the scheduler",
                           on_abandon=lambda c: c.close(timeout=CLOSE_TIMEOUT))
        except (OSError, TimeoutError) as err:
            reason = str(err) or "no answer"
            raise _scheduler_error(address, f"cannot connect to the Dask scheduler: {reason} "
                                            f"(within {2 * CONNECT_TIMEOUT:g} s)") from None
        return client, None
    workers = max(1, min(args.workers or os.cpu_count() or 1, pending))
    local = _LocalCluster()
    try:
        # No workers yet: the scheduler starts in a fraction of a second; the workers are
        # added by scale() in the background, so every wait for them is in the polling loop.
        # The scheduler's HTTP server starts even without a dashboard, on port 8787 unless
        # told otherwise (a warning when another cluster holds it): a free port on localhost.
        local.cluster = _wait(lambda: LocalCluster(
            n_workers=0, threads_per_worker=1, processes=True,
            dashboard_address="127.0.0.1:0", host="127.0.0.1"),
            CONNECT_TIMEOUT, should_stop, "starting the local cluster",
            on_abandon=local.adopt_and_close)
        client = _wait(lambda: Client(local.cluster, timeout=f"{CONNECT_TIMEOUT}s"),
                       CONNECT_TIMEOUT, should_stop, "connecting to the local cluster",
                       on_abandon=lambda c: c.close(timeout=CLOSE_TIMEOUT))
        local.cluster.scale(workers)
    except TimeoutError:
        local.close(kill=True)
        raise FlowError(f"flow study: the local Dask cluster did not start within "
                        f"{CONNECT_TIMEOUT:g} s") from None
    except BaseException:
        local.close(kill=True)
        raise
    return client, local


class _LocalCluster:
    """A LocalCluster and the worker processes it started (killed on a stop)."""

    def __init__(self) -> None:
        import multiprocessing

        self.cluster = None
        # The worker processes are children of this process; those that exist now are not.
        self.before = set(multiprocessing.active_children())

    def workers(self) -> int:
        """Workers connected to the scheduler (in this process: no network)."""
        scheduler = getattr(self.cluster, "scheduler", None)
        return len(getattr(scheduler, "workers", ()))

    def adopt_and_close(self, cluster) -> None:
        self.cluster = cluster
        self.close(kill=True)

    def close(self, *, kill: bool) -> None:
        """Close within :data:`CLOSE_TIMEOUT`; with ``kill``, kill the workers first.

        A worker inside a compiled loop cannot be interrupted, and a polite close waits for
        the nannies' timeouts (10 s and more), where a stop must take about a second. The
        processes killed are the children started since this cluster was created (the
        workers, also those still starting, before the cluster knows their pids).
        """
        import logging
        import multiprocessing

        if kill:
            # The nannies log the killed workers as tracebacks: not news after a stop.
            for name in ("distributed", "tornado", "tornado.application"):
                logging.getLogger(name).setLevel(logging.CRITICAL)
            for child in multiprocessing.active_children():
                if child not in self.before and child.pid:
                    with contextlib.suppress(OSError):
                        os.kill(child.pid, signal.SIGKILL)
        cluster = self.cluster
        if cluster is None:
            return
        timeout = STOP_CLOSE_TIMEOUT if kill else CLOSE_TIMEOUT
        with contextlib.suppress(Exception):
            _wait(lambda: cluster.close(timeout=timeout), timeout + 0.25, None,
                  "closing the local cluster")
        if kill:
            # Nothing of it is left to close at exit (distributed would wait up to 10 s).
            cluster.shutdown_on_close = False


def _close(client, local: _LocalCluster | None, *, kill: bool = False) -> None:
    """Close the client and the local cluster, each within :data:`CLOSE_TIMEOUT`."""
    if client is not None:
        with contextlib.suppress(Exception):
            _wait(lambda: client.close(timeout=CLOSE_TIMEOUT), CLOSE_TIMEOUT + 0.5, None,
                  "closing the client")
    if local is not None:
        local.close(kill=kill)


def _lost(client, how_long: str) -> FlowError:
    return FlowError(f"flow study: lost the connection to the Dask scheduler{how_long} (client "
                     f"{client.status}); completed runs are kept, rerun to resume")


def _worker_count(client, local: _LocalCluster | None,
                  should_stop: Callable[[], bool] | None = None) -> int:
    """Workers the cluster has now (asks an external scheduler, with a deadline)."""
    if local is not None:
        return local.workers()
    info = _wait(lambda: client.scheduler_info(n_workers=0), CONNECT_TIMEOUT, should_stop,
                 "asking the scheduler for its workers")
    return int(info.get("n_workers", len(info.get("workers", ()))))


def main(argv: Sequence[str], should_stop: Callable[[], bool] | None = None) -> int:
    """``flow study STUDY_DIR [--workers N] [--scheduler ADDRESS] [--force] [--quiet]``.

    Returns
    -------
    int
        0 all runs finished, 3 some failed, 130 (:data:`EXIT_STOPPED`) stopped by
        ``should_stop`` (the CLI exits 143 instead when the stop was a SIGTERM).

    Raises
    ------
    CaseError
        A bad study file or bad arguments, before any run starts (the CLI exits 2).
    """
    args = _parser().parse_args(list(argv))
    if args.workers is not None and args.workers < 1:
        raise case_error("flow study", "--workers", args.workers, "must be >= 1")
    if args.workers is not None and args.scheduler is not None:
        raise case_error("flow study", "--workers", args.workers,
                        "applies to the local cluster only; the --scheduler's cluster has its "
                        "own workers")
    if args.scheduler is not None:
        parse_scheduler(args.scheduler)  # a malformed address is refused before any work
    wall0 = _time.perf_counter()
    study = load_study(args.study)
    say = (lambda text: None) if args.quiet else (lambda text: print(text, flush=True))
    previous = {} if args.force else read_previous(study)
    records = [previous.get(run.key) or Record(run) for run in study.runs]
    out = study.output_dir
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "study.json", json.dumps(
        {"fingerprint": study.fingerprint, "study": study.resolved}, indent=1, default=str)
        + "\n")
    write_outputs(study, records)
    pending = [r for r in records if r.status != "finished"]
    skipped = len(records) - len(pending)
    total = len(records)
    if skipped:
        say(f"{study.name}: {skipped} of {total} runs already done, skipped "
            f"(use --force to rerun them)")
    stopped = False
    if pending:
        stopped = _execute(study, args, records, pending, skipped, say, should_stop)
    finished = sum(r.status == "finished" for r in records)
    failed = sum(r.status == "failed" for r in records)
    state = "stopped" if stopped else "done"
    say(f"{study.name}: {state}: {total} runs, {finished} finished, {failed} failed, "
        f"{skipped} skipped, {total - finished - failed} pending; wall time "
        f"{_time.perf_counter() - wall0:.1f} s; wrote {display_path(out)}/results.csv, runs.csv, "
        f"table.md")
    if stopped:
        return EXIT_STOPPED
    return EXIT_FAILED if failed else EXIT_OK


def _execute(study: Study, args, records: list[Record], pending: list[Record], done: int,
             say: Callable[[str], None], should_stop: Callable[[], bool] | None) -> bool:
    """Submit the pending runs, record them as they complete; True if stopped.

    Every wait on Dask has a deadline: connecting and starting (:func:`_client`), fetching a
    result (:data:`CONNECT_TIMEOUT`), a lost connection (:data:`LOST_TIMEOUT`), closing
    (:data:`CLOSE_TIMEOUT`); a stop is seen within :data:`POLL` seconds at every wait.
    """
    from distributed import as_completed

    def stop(message: str) -> bool:
        write_outputs(study, records)
        say(f"{study.name}: stopped{message}; completed runs are kept, rerun to resume")
        return True

    try:
        client, cluster = _client(args, len(pending), should_stop)
    except _Stopped:
        return stop(" before the cluster was ready")
    stopped = False
    try:
        where = display_path(study.case_file)
        futures = {}
        for record in pending:
            future = client.submit(execute_run, study.document, str(study.case_file), where,
                                   record.run.overrides, study.measures, pure=False,
                                   priority=_priority(study, record.run))
            futures[future] = record
        total = len(records)
        completed = as_completed(list(futures))
        last_seen = started = _time.monotonic()
        has_workers, asked = False, 0.0
        while not completed.is_empty():
            if should_stop is not None and should_stop():
                stopped = True
                with contextlib.suppress(Exception):
                    _wait(lambda: client.cancel([f for f in futures if not f.done()]),
                          CLOSE_TIMEOUT, None, "cancelling")
                return stop("")
            if client.status == "running":
                last_seen = _time.monotonic()
            elif _time.monotonic() - last_seen > LOST_TIMEOUT:
                write_outputs(study, records)
                raise _lost(client, f" for {LOST_TIMEOUT:g} s")
            if not has_workers and _time.monotonic() - asked > 1.0:
                try:
                    has_workers = _worker_count(client, cluster, should_stop) > 0
                except _Stopped:
                    continue  # the stop is taken at the top of the loop
                except (TimeoutError, OSError):
                    has_workers = False
                asked = _time.monotonic()
                if not has_workers and asked - started > STARTUP_TIMEOUT:
                    write_outputs(study, records)
                    raise FlowError(f"flow study: no Dask worker joined within "
                                    f"{STARTUP_TIMEOUT:g} s; completed runs are kept")
            if not completed.has_ready():
                _time.sleep(POLL)
                continue
            for future in completed.next_batch(block=False):
                record = futures[future]
                if future.status == "cancelled":
                    # Not by this study (it returns on a stop): the client lost the
                    # scheduler and gave up, or the cluster cancelled the run.
                    if client.status != "running":
                        write_outputs(study, records)
                        raise _lost(client, "")
                    record.status, record.message = "failed", "cancelled by the Dask cluster"
                try:
                    if future.status == "cancelled":
                        pass
                    elif future.status == "finished":
                        data = future.result(timeout=CONNECT_TIMEOUT)
                        record.status = data["status"]
                        record.message = data["message"]
                        record.steps = int(data["steps"])
                        record.wall_time = float(data["wall_time"])
                        record.measures = dict(data["measures"])
                    else:
                        error = future.exception(timeout=CONNECT_TIMEOUT)
                        record.status = "failed"
                        record.message = f"{type(error).__name__}: {error}"
                except TimeoutError:
                    record.status = "failed"
                    record.message = (f"its result could not be fetched from the cluster "
                                      f"within {CONNECT_TIMEOUT:g} s")
                done += 1
                write_outputs(study, records)
                text = f"[{done}/{total}] {_label(study, record.run)}: {record.status} in " \
                       f"{record.wall_time:.1f} s"
                if record.status != "finished":
                    text += f": {record.message}"
                say(text)
        return False
    finally:
        _close(client, cluster, kill=stopped)
