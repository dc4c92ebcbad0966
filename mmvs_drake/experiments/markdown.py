"""Markdown tables: pandas' ``DataFrame.to_markdown`` (tabulate's pipe format), one cell format.

The tables of ``mmvs compare`` (``comparison.md``), ``mmvs faults`` (``faults.md``) and
``mmvs report`` (``report.md``) format their cells alike, so that a missing value or a
``|`` in a name reads the same in each and never breaks a row.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import pandas as pd


def cell(value, digits: int = 3) -> str:
    """The text of a table cell.

    ``—`` for None, NaN and ±inf; a float to ``digits`` significant digits; anything else
    as ``str``, on one line (a newline becomes a space), each ``|`` escaped as ``\\|`` so
    that it does not split the row.
    """
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value).replace("\n", " ").replace("|", "\\|")


def markdown_table(header: Sequence, rows: Iterable[Sequence]) -> str:
    """A pipe table of ``rows`` under ``header``, each cell through :func:`cell`.

    Texts stay as given (``disable_numparse``: tabulate would reformat ``"0.0500"``).
    """
    frame = pd.DataFrame([[cell(c) for c in row] for row in rows], columns=list(map(cell, header)))
    return frame.to_markdown(index=False, disable_numparse=True)
