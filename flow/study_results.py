"""A study's results on disk: ``results.csv``, ``runs.csv`` and ``table.md``, and resuming.

:func:`write_outputs` rewrites them atomically after every completed run;
:func:`read_previous` reads back the finished runs of an earlier invocation (refused when the
study's fingerprint changed), so that a rerun skips them.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Sequence
from typing import Any

from flow import measures
from flow.io.atomic import atomic_write_text
from flow.schema import case_error, display_path
from flow.study_spec import RUN_COLUMNS, Record, Study
from flow.study_tables import render_tables

# --------------------------------------------------------------------------------------------
# Output files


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
