"""Output of a run: the VTP/PVD curve series, the history CSV and the run record.

Writers get arrays and compute nothing; every file is replaced atomically or appended one
durable line at a time, so a run killed at any moment leaves readable output.
"""

from flow.io.atomic import atomic_write_bytes, atomic_write_text
from flow.io.record import read_run_record, write_run_record
from flow.io.series import Series, SeriesError, SeriesWriter, read_series
from flow.io.table import HistoryWriter, read_history

__all__ = [
    "HistoryWriter",
    "Series",
    "SeriesError",
    "SeriesWriter",
    "atomic_write_bytes",
    "atomic_write_text",
    "read_history",
    "read_run_record",
    "read_series",
    "write_run_record",
]
