"""The run dataset: one Parquet row per finished run, written as runs finish.

Layout: a directory of part files, `part-<time>-<pid>-<n>.parquet`, each a batch of rows,
written under a temporary name and renamed (a reader, or a study killed mid-write, never sees a
half part). `pyarrow.dataset.dataset(DIR)` or `pandas.read_parquet(DIR)` read them as one
table. Rows are kept in memory too (a few hundred bytes each: 10^5 runs are tens of MB), which
is what a resuming study consults.

A run_id that appears twice (two studies that ran the same run into one directory, or a crash
between writing a compacted part and removing the old ones) is read once: an "ok" row wins
over a failed one, and otherwise the first read.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from firmware_py.core.errors import ConfigError, UsageError


def _pa() -> Any:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as err:  # the study extra is not installed
        raise UsageError("the run dataset needs pyarrow: pip install "
                         "'active-truck-seat[study]'") from err
    return pa, pq


class RunDataset:
    """Rows by run_id, persisted as Parquet parts in `directory` (module docstring).

    flush_rows / flush_s: a part is written once this many rows wait, or this long after the
    oldest waiting row; `flush()` writes what waits (a study calls it when it ends, however).
    """

    def __init__(self, directory: Path, flush_rows: int = 200, flush_s: float = 1.0) -> None:
        self.directory = Path(directory)
        self.flush_rows = flush_rows
        self.flush_s = flush_s
        self.rows: dict[str, dict[str, Any]] = {}
        self._pending: list[dict[str, Any]] = []
        self._pending_since = 0.0
        self._parts = 0
        self.directory.mkdir(parents=True, exist_ok=True)
        for row in self._read_parts():
            self._keep(row)

    def _read_parts(self) -> Iterable[dict[str, Any]]:
        pa, pq = _pa()
        for path in sorted(self.directory.glob("part-*.parquet")):
            try:
                table = pq.read_table(path)
            except (OSError, pa.ArrowInvalid) as err:
                raise ConfigError(f"run dataset {path}: unreadable ({err}); move it away to "
                                  "resume without it") from err
            yield from table.to_pylist()

    def _keep(self, row: dict[str, Any]) -> None:
        old = self.rows.get(row["run_id"])
        if old is None or (old["status"] != "ok" and row["status"] == "ok"):
            self.rows[row["run_id"]] = row

    def __contains__(self, run_id: object) -> bool:
        return run_id in self.rows

    def __len__(self) -> int:
        return len(self.rows)

    def is_finished(self, run_id: str) -> bool:
        """Stored and not to be run again: "ok" or "failed" (a "lost" run is tried again)."""
        row = self.rows.get(run_id)
        return row is not None and row["status"] != "lost"

    def add(self, row: dict[str, Any]) -> None:
        """Keep `row` and write it with the next part (soon: see flush_rows / flush_s)."""
        self._keep(row)
        if not self._pending:
            self._pending_since = time.monotonic()
        self._pending.append(row)
        if (len(self._pending) >= self.flush_rows
                or time.monotonic() - self._pending_since >= self.flush_s):
            self.flush()

    def flush(self) -> None:
        """Write the waiting rows as one part (nothing to do when none wait)."""
        if not self._pending:
            return
        pa, pq = _pa()
        rows = _union_columns(self._pending)
        table = pa.Table.from_pylist(rows, schema=_schema(pa, rows[0]))
        self._parts += 1
        name = f"part-{time.time_ns():020d}-{os.getpid()}-{self._parts:05d}.parquet"
        tmp = self.directory / f".{name}.tmp"
        try:
            pq.write_table(table, tmp)
            os.replace(tmp, self.directory / name)
        except OSError as err:
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise UsageError(f"run dataset {self.directory}: cannot write "
                             f"({err.strerror or err})") from err
        self._pending = []

    def compact(self, min_parts: int = 20) -> None:
        """Rewrite the directory as one part when it holds at least `min_parts` (a long study
        writes one a second or so; readers prefer few files). The new part is written before
        the old ones are removed: a crash in between leaves duplicates, which are read once."""
        self.flush()
        old = sorted(self.directory.glob("part-*.parquet"))
        if len(old) < min_parts:
            return
        self._pending = list(self.rows.values())
        self.flush()
        newest = sorted(self.directory.glob("part-*.parquet"))[-1]
        for path in old:
            if path != newest:
                path.unlink()

    def table(self, run_ids: Iterable[str] | None = None) -> Any:
        """The rows (all, or those of `run_ids` in their order) as one pyarrow Table."""
        pa, _ = _pa()
        rows = list(self.rows.values()) if run_ids is None else [
            self.rows[r] for r in run_ids if r in self.rows]
        rows = _union_columns(rows)
        return pa.Table.from_pylist(rows, schema=_schema(pa, rows[0]) if rows else None)


_TEXT = {"run_id", "controller", "label", "set_name", "vehicle", "road", "road_class", "config",
         "status", "error", "worker"}
_INT = {"trial", "set_seed", "index", "draw", "scenario_seed", "endstop_hits"}


def _schema(pa: Any, row: dict[str, Any]) -> Any:
    """Every part with the same column types (a batch of failed rows has no number to infer a
    metric's type from); the columns this module does not know are figures (float64)."""
    return pa.schema([(k, pa.string() if k in _TEXT else pa.int64() if k in _INT
                       else pa.float64()) for k in row])


def _union_columns(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows with every column any of them has (None where missing): sets differ in their
    plant_error columns."""
    keys: dict[str, None] = {}
    for row in rows:
        keys.update(dict.fromkeys(row))
    return [{k: row.get(k) for k in keys} for row in rows]
