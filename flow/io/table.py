"""CSV tables written a row at a time: ``history.csv`` (one row per snapshot), ``curves.csv``
(one row per curve per snapshot), ``events.csv``.

Every :meth:`HistoryWriter.append` hands one complete line to the kernel (one ``write`` call,
flushed), so a killed process (``kill -9``) leaves a valid CSV up to its last complete line: the
page cache outlives the process. Durability against a power loss costs an ``fsync``, done only in
:meth:`HistoryWriter.flush` and :meth:`~HistoryWriter.close` (pass ``history.flush`` as the
series writer's ``before_index`` to sync both together). A torn last line (no ``\\n``) is
ignored by :func:`read_history` and removed when the writer resumes. Floats are written with
``repr`` and read back bit for bit. The file is plain CSV with a header line
(``pandas.read_csv`` reads it).
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, Self, TextIO

import numpy as np
import numpy.typing as npt

from flow.io.atomic import atomic_write_text
from flow.io.series import SeriesError, output_file

__all__ = ["HistoryWriter", "read_history"]

Cell = float | int | str


def _format_cell(column: str, value: Any) -> str:
    # bool is an int: written as 0/1 so the column stays numeric.
    if isinstance(value, int | np.integer | bool | np.bool_):
        return str(int(value))
    if isinstance(value, float | np.floating):
        return repr(float(value))  # shortest string that round-trips; 'nan', 'inf' for pandas too
    if isinstance(value, str):
        if "\n" in value or "\r" in value:
            raise ValueError(
                f"history column {column!r} = {value!r}: must not contain a line break"
            )
        return value
    raise ValueError(f"history column {column!r} = {value!r}: must be an int, a float or a str")


def _csv_line(cells: Sequence[str]) -> str:
    line = ",".join(cells)
    # No cell that csv.writer would quote (a comma, a quote, a line break; a lone empty cell):
    # its line is the cells joined.
    if (line.count(",") == len(cells) - 1 and '"' not in line and "\n" not in line
            and "\r" not in line and line):
        return line + "\n"
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow(cells)
    return buffer.getvalue()


def _complete_lines(path: Path) -> list[str]:
    """The lines of ``path`` that end in ``\\n`` (a torn last line from a crash is dropped)."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SeriesError(f"{path}: no such history file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SeriesError(f"{path}: cannot read the history file: {exc}") from None
    lines = text.splitlines(keepends=True)
    if lines and not lines[-1].endswith("\n"):
        lines.pop()
    return lines


def _parse(path: Path, lines: list[str]) -> tuple[list[str], list[list[str]]]:
    if not lines:
        raise SeriesError(f"{path}: empty history file (no header line)")
    rows = list(csv.reader(lines))
    header, body = rows[0], rows[1:]
    for k, row in enumerate(body, start=2):
        if len(row) != len(header):
            raise SeriesError(
                f"{path}: line {k} has {len(row)} fields, the header has {len(header)}"
            )
    return header, body


class HistoryWriter:
    """Append rows to a CSV table, one complete line per call (see the module docstring).

    Parameters
    ----------
    path : path-like
        The CSV file; its directory is created if missing.
    columns : sequence of str
        Column names, in order; every row must give exactly these.
    resume : bool, default False
        False starts a new file (an existing one is replaced). True keeps the rows of an existing
        file, whose header must equal ``columns``; a missing file is started afresh.

    Raises
    ------
    SeriesError
        ``resume=True`` and the existing file has another header or malformed lines.

    Notes
    -----
    Use as a context manager, or call :meth:`close`.
    """

    def __init__(
        self, path: str | os.PathLike[str], columns: Sequence[str], *, resume: bool = False
    ) -> None:
        self._path = Path(path)
        self._columns = tuple(columns)
        if not self._columns or len(set(self._columns)) != len(self._columns):
            raise ValueError(
                f"history columns {list(self._columns)}: must be non-empty and distinct"
            )
        for c in self._columns:
            if not isinstance(c, str) or not c or "\n" in c or "\r" in c:
                raise ValueError(f"history column name {c!r}: must be a non-empty one-line str")
        self._path.parent.mkdir(parents=True, exist_ok=True)
        self._column_set = frozenset(self._columns)
        self._header = _csv_line(self._columns)
        if resume and self._path.exists():
            lines = _complete_lines(self._path)
            header, _ = _parse(self._path, lines)
            if tuple(header) != self._columns:
                raise SeriesError(
                    f"{self._path}: header {header} differs from the columns "
                    f"{list(self._columns)}: "
                    "cannot resume this history"
                )
            if "".join(lines) != self._path.read_text(encoding="utf-8"):
                atomic_write_text(self._path, "".join(lines))  # drop a torn last line
        else:
            atomic_write_text(self._path, self._header)
        self._file: TextIO | None = self._open()

    def _open(self) -> TextIO:
        return open(self._path, "a", encoding="utf-8", newline="")  # kept open for append()

    @property
    def path(self) -> Path:
        """The CSV file."""
        return self._path

    @property
    def columns(self) -> tuple[str, ...]:
        """Column names, in order."""
        return self._columns

    def append(self, row: Mapping[str, Cell]) -> None:
        """Write one row (a value for every column) as one complete line, flushed to the kernel.

        Not synced to disk: a killed process keeps the line, a power loss may lose the rows
        since the last :meth:`flush`.

        Raises
        ------
        ValueError
            A missing or unknown column, or a value that is not an int, float or str.
        """
        if self._file is None:
            raise ValueError(f"{self._path}: the history writer is closed")
        if row.keys() != self._column_set:
            missing = [c for c in self._columns if c not in row]
            unknown = [c for c in row if c not in self._columns]
            raise ValueError(f"history row: missing columns {missing}, unknown columns {unknown}")
        self._file.write(_csv_line([_format_cell(c, row[c]) for c in self._columns]))
        self._file.flush()

    def flush(self) -> None:
        """Make the rows written so far durable (``fsync``). A no-op on a closed writer."""
        if self._file is not None:
            self._file.flush()
            os.fsync(self._file.fileno())

    def truncate_after(self, time: float, time_column: str = "time") -> int:
        """Drop the rows whose ``time_column`` is larger than ``time``; return how many went."""
        if time_column not in self._columns:
            raise ValueError(f"time_column {time_column!r}: not a column of {list(self._columns)}")
        self.close()
        lines = _complete_lines(self._path)
        _, body = _parse(self._path, lines)
        j = self._columns.index(time_column)
        try:
            kept = [
                line for line, row in zip(lines[1:], body, strict=True) if float(row[j]) <= time
            ]
        except ValueError as exc:
            raise SeriesError(f"{self._path}: column {time_column!r}: {exc}") from None
        atomic_write_text(self._path, lines[0] + "".join(kept))
        self._file = self._open()
        return len(body) - len(kept)

    def close(self) -> None:
        """Flush and ``fsync`` the file and close it; further appends fail."""
        if self._file is not None:
            try:
                self.flush()
            finally:
                self._file.close()
                self._file = None

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def _column(values: list[str]) -> npt.NDArray[Any]:
    for kind in (int, float):
        try:
            return np.array(
                [kind(v) for v in values], dtype=np.int64 if kind is int else np.float64
            )
        except (ValueError, OverflowError):
            continue
    return np.array(values, dtype=str)


def read_history(path: str | os.PathLike[str]) -> dict[str, npt.NDArray[Any]]:
    """Read a history table into ``{column: ndarray}``, columns in file order.

    A column is int64 if every value is an integer, float64 if every value is a number
    (``nan``, ``inf`` included), else str. A torn last line (no ``\\n``) is ignored.

    ``path`` is the CSV file, an output directory or a case directory (``output/history.csv``).

    Raises
    ------
    SeriesError
        The file is missing, empty or has lines with a wrong number of fields.
    """
    p = output_file(path, "history.csv", "history file")
    header, body = _parse(p, _complete_lines(p))
    if not body:
        return {name: np.empty(0, dtype=np.float64) for name in header}
    return {name: _column([row[j] for row in body]) for j, name in enumerate(header)}
