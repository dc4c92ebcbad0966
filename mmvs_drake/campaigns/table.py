"""A campaign's table: one row per run, in Parquet (pyarrow).

While a campaign runs, finished rows are appended in small part files,
``DIR/parts/part-*.parquet``, each written whole (to a temporary name, then renamed),
so an interrupted campaign keeps every row it wrote. When it ends the rows are
gathered into ``DIR/runs.parquet``, sorted by controller and index, and the parts
removed. :func:`read_table` reads both (a row's latest copy wins), so a rerun finds
the runs it has (:func:`done_run_ids`) whether or not the last campaign ended.
"""

from __future__ import annotations

import math
import os
import uuid
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

TABLE_FILE = "runs.parquet"
PARTS_DIR = "parts"
#: Columns that differ between two runs of the same case (timing, where it ran).
VOLATILE_COLUMNS = ("wall_time_s", "sim_wall_time_s", "realtime_factor", "worker")
KEY_COLUMNS = ("controller", "index")


def _write_atomic(table: pa.Table, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def _to_arrow(rows: list[dict]) -> pa.Table:
    """The rows as one Arrow table; a column whose values do not share a type is text."""
    try:
        return pa.Table.from_pylist(rows)
    except (pa.ArrowInvalid, pa.ArrowTypeError, TypeError):
        columns = {key for row in rows for key in row}
        fixed = []
        for row in rows:
            fixed.append({k: row.get(k) for k in columns})
        for key in columns:
            try:
                pa.array([r[key] for r in fixed])
            except (pa.ArrowInvalid, pa.ArrowTypeError, TypeError):
                for r in fixed:
                    r[key] = None if _missing(r[key]) else str(r[key])
        return pa.Table.from_pylist(fixed)


def _missing(value) -> bool:
    """None, pandas' NA or a float NaN (what a frame's row holds for a missing value)."""
    return value is None or value is pd.NA or (isinstance(value, float) and math.isnan(value))


def write_part(rows: list[dict], out_dir: Path) -> Path | None:
    """Appends ``rows`` to the campaign in ``out_dir`` as one part file (None: no rows)."""
    if not rows:
        return None
    parts = Path(out_dir) / PARTS_DIR
    parts.mkdir(parents=True, exist_ok=True)
    path = parts / f"part-{uuid.uuid4().hex}.parquet"
    _write_atomic(_to_arrow(rows), path)
    return path


def _files(out_dir: Path) -> list[Path]:
    out = Path(out_dir)
    table = [out / TABLE_FILE] if (out / TABLE_FILE).is_file() else []
    parts = sorted((out / PARTS_DIR).glob("part-*.parquet"), key=lambda p: p.stat().st_mtime)
    return table + parts


def read_table(out_dir: str | Path) -> pd.DataFrame:
    """Every row of the campaign in ``out_dir``, one per (controller, index), sorted.

    An empty frame when the campaign has no rows yet.
    """
    tables = [pq.read_table(path) for path in _files(Path(out_dir))]
    if not tables:
        return pd.DataFrame(columns=list(KEY_COLUMNS))
    table = pa.concat_tables(tables, promote_options="permissive")
    frame = table.to_pandas()
    frame = frame.drop_duplicates(subset=list(KEY_COLUMNS), keep="last")
    frame = frame.sort_values(list(KEY_COLUMNS), kind="stable").reset_index(drop=True)
    return frame[_column_order(list(frame.columns))]


def _column_order(columns: list[str]) -> list[str]:
    """The table's columns in one order, whichever row came first: the run's identity, the
    sampled values, the outcome, then the metrics by name."""
    first = [c for c in (*KEY_COLUMNS, "seed") if c in columns]
    first += sorted(c for c in columns if c.startswith("vary:"))
    first += [c for c in ("completed", "passed", "error") if c in columns]
    return first + sorted(c for c in columns if c not in first)


def done_run_ids(out_dir: str | Path) -> set[tuple[str, int]]:
    """The (controller, index) of every run the campaign in ``out_dir`` has a row for."""
    frame = read_table(out_dir)
    return {(str(c), int(i)) for c, i in zip(frame["controller"], frame["index"], strict=True)}


def consolidate(out_dir: str | Path) -> Path | None:
    """Gathers every row into ``runs.parquet`` (sorted) and removes the part files."""
    out = Path(out_dir)
    parts = _files(out)
    if not parts:
        return None
    frame = read_table(out)
    _write_atomic(pa.Table.from_pandas(frame, preserve_index=False), out / TABLE_FILE)
    for path in parts:
        if path.name != TABLE_FILE:
            path.unlink()
    return out / TABLE_FILE


def comparable(frame: pd.DataFrame) -> pd.DataFrame:
    """The table without :data:`VOLATILE_COLUMNS`: what two runs of a campaign share."""
    return frame.drop(columns=[c for c in VOLATILE_COLUMNS if c in frame.columns])
