"""The paper's published table values, read from the study files that hold them.

They are typed once, in ``cases/table*/study.yaml`` (``table[].published``), and read here
through :func:`flow.study.load_study`, so a test compares with exactly what ``flow study``
prints beside its results.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

from flow.study import load_study

CASES = Path(__file__).resolve().parents[1] / "cases"
EOC_STUDY = CASES / "table2-5-eoc-affine"


@cache
def eoc_tables() -> dict[float, dict[int, list[list[float | None]]]]:
    """Tables 2-5: ``eps -> N -> three rows (q = 1, 2, inf)`` of
    ``[E_{1,q}, EOC_{1,q}, E_{2,q}, EOC_{2,q}, E_{inf,q}, EOC_{inf,q}]`` as printed."""
    out: dict[float, dict[int, list]] = {}
    for table in load_study(EOC_STUDY).tables:
        if table.published is None:  # a table the paper does not print (or withheld)
            continue
        eps = float(table.where["tangential.epsilon"])
        out[eps] = {int(n): rows for n, rows in table.published.items()}
    return out


def errors(eps: float, n: int) -> list[list[float]]:
    """``E[q][p]`` of Tables 2-5, q and p in (1, 2, inf)."""
    return [row[0::2] for row in eoc_tables()[eps][n]]


def eoc(eps: float, n: int) -> list[list[float | None]]:
    """``EOC[q][p]`` of Tables 2-5 (None for the first N)."""
    return [row[1::2] for row in eoc_tables()[eps][n]]
