"""A sweep's results on disk: the durable JSON-lines log, the tidy CSV, and their summaries.

:func:`sysid.experiments.sweep.run_sweep` appends one row per finished task to the log (``results.jsonl``,
one write, flushed and ``fsync``-ed) and rewrites the CSV (``results.csv``) atomically from it. This module
reads them back (:func:`read_results`: the latest row per key, an ok row never replaced by a later error),
repairs a log whose last line an interruption cut (:class:`SweepWarning`), and summarizes a metric per group
with a 95 % confidence interval (:func:`summarize`).
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from sysid._io import json_default
from sysid.errors import SysidError

__all__ = ["read_results", "results_paths", "summarize", "SweepError", "SweepWarning", "RUNNER_FIELDS"]

RUNNER_FIELDS = ("key", "status", "error", "elapsed_s", "attempts", "finished_at", "host", "pid")
"""Fields :func:`sysid.experiments.sweep.run_sweep` adds to every row; they override the task's or result's."""

_LOG_NAME = "results.jsonl"
_CSV_NAME = "results.csv"


class SweepError(SysidError, ValueError):
    """A sweep is misconfigured: bad tasks (not JSON, duplicate keys), executor, paths or arguments."""


class SweepWarning(UserWarning):
    """A results log has an unparsable line (e.g. a write cut short by an interruption)."""


def results_paths(results_path: str | os.PathLike[str]) -> tuple[Path, Path]:
    """The durable JSON-lines log and the tidy CSV for a ``results_path``.

    Args:
        results_path: ``*.jsonl`` (the log; the CSV is beside it), ``*.csv`` (the CSV; the log is beside
            it), or a directory, existing or not, without a suffix (``results.jsonl``, ``results.csv``).

    Returns:
        ``(log_path, csv_path)``.

    Raises:
        SweepError: For any other suffix.
    """
    p = Path(results_path)
    if p.suffix == ".jsonl":
        return p, p.with_suffix(".csv")
    if p.suffix == ".csv":
        return p.with_suffix(".jsonl"), p
    if p.is_dir() or p.suffix == "":
        return p / _LOG_NAME, p / _CSV_NAME
    raise SweepError(f"results_path {str(p)!r} must be a directory, a .jsonl or a .csv file")


def _read_log(log: Path, *, repair: bool = False) -> list[dict[str, Any]]:
    """The records of a log, in order; warns about unparsable lines.

    With ``repair``, an unterminated unparsable last line is cut off the file, and a missing final
    newline is added, so that appends start on a fresh line.
    """
    if not log.is_file():
        return []
    data = log.read_bytes()
    rows: list[dict[str, Any]] = []
    lines = data.split(b"\n")
    tail = lines.pop()            # b"" if the file ends with a newline, else the unterminated last line
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
            if not isinstance(rec, dict) or "key" not in rec:
                raise ValueError("not a row")
        except ValueError:
            warnings.warn(f"{log}: skipping unparsable line {n}", SweepWarning, stacklevel=3)
            continue
        rows.append(rec)
    if tail.strip():
        try:
            rec = json.loads(tail)
            if not isinstance(rec, dict) or "key" not in rec:
                raise ValueError("not a row")
            rows.append(rec)
            if repair:
                with open(log, "ab") as f:
                    f.write(b"\n")
        except ValueError:
            warnings.warn(f"{log}: ignoring a partially written last line (interrupted write)",
                          SweepWarning, stacklevel=3)
            if repair:
                with open(log, "r+b") as f:
                    f.truncate(len(data) - len(tail))
    return rows


def _latest(rows: Iterable[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """The latest row per key, except that a later error never replaces an ok row."""
    out: dict[str, dict[str, Any]] = {}
    for r in rows:
        prev = out.get(r["key"])
        if prev is None or prev.get("status") != "ok" or r.get("status") == "ok":
            out[r["key"]] = r
    return out


def _frame(rows: Sequence[dict[str, Any]]) -> pd.DataFrame:
    """A DataFrame of rows with the runner's fields first and ``error`` etc. last."""
    df = pd.DataFrame(list(rows))
    if df.empty:
        return pd.DataFrame(columns=list(RUNNER_FIELDS))
    first = [c for c in ("key", "status") if c in df.columns]
    last = [c for c in RUNNER_FIELDS[2:] if c in df.columns]
    middle = [c for c in df.columns if c not in first and c not in last]
    return df[first + middle + last].reset_index(drop=True)


def read_results(results_path: str | os.PathLike[str]) -> pd.DataFrame:
    """The latest row per key of a sweep's log (what ``results.csv`` holds, with Python values).

    Args:
        results_path: As for :func:`run_sweep`.

    Returns:
        One row per key, in the order keys first appear in the log.
    """
    log, _ = results_paths(results_path)
    return _frame(list(_latest(_read_log(log)).values()))


def _write_csv(log: Path, csv: Path) -> None:
    """Rewrites the tidy CSV from the whole log, atomically (temporary file + rename)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SweepWarning)   # already warned when the log was read
        df = _frame(list(_latest(_read_log(log)).values()))
    for c in df.columns:   # nested values (lists, dicts) as JSON text
        if df[c].dtype == object and df[c].map(lambda v: isinstance(v, (list, dict))).any():
            df[c] = df[c].map(lambda v: json.dumps(v) if isinstance(v, (list, dict)) else v)
    tmp = csv.with_name(csv.name + ".tmp")
    df.to_csv(tmp, index=False)
    os.replace(tmp, csv)


class _Log:
    """Appends rows to the JSON-lines log: one write per line, then flush and fsync."""

    def __init__(self, path: Path) -> None:
        self._f = open(path, "ab")

    def append(self, row: dict[str, Any]) -> None:
        line = json.dumps(row, default=json_default).encode("utf-8") + b"\n"
        self._f.write(line)
        self._f.flush()
        os.fsync(self._f.fileno())

    def close(self) -> None:
        self._f.close()



def summarize(df: pd.DataFrame, by: str | Sequence[str], metric: str) -> pd.DataFrame:
    """Count, mean, standard deviation and 95 % confidence interval of the mean of a metric per group.

    The interval is ``mean ± t.ppf(0.975, n - 1) * std / sqrt(n)`` (Student t, sample std with
    ``ddof=1``); it is NaN for groups of one. Only rows with ``status == "ok"`` (when the column exists)
    and a non-missing metric count.

    Args:
        df: Rows, e.g. from :func:`run_sweep`.
        by: Column or columns to group by.
        metric: The numeric column to summarize.

    Returns:
        One row per group: the ``by`` columns, ``count``, ``mean``, ``std``, ``ci95`` (half-width),
        ``ci_low`` and ``ci_high``.

    Raises:
        SweepError: If a column is missing.
    """
    from scipy import stats

    by = [by] if isinstance(by, str) else list(by)
    missing = [c for c in [*by, metric] if c not in df.columns]
    if missing:
        raise SweepError(f"summarize: no column(s) {', '.join(map(repr, missing))} in the results")
    d = df[df["status"] == "ok"] if "status" in df.columns else df
    d = d[d[metric].notna()]
    g = d.groupby(by, sort=True, dropna=False)[metric]
    out = g.agg(count="count", mean="mean", std="std").reset_index()
    n = out["count"].to_numpy(dtype=float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        t = stats.t.ppf(0.975, n - 1)
        half = t * out["std"].to_numpy(dtype=float) / n ** 0.5
    out["ci95"] = half
    out["ci_low"] = out["mean"] - half
    out["ci_high"] = out["mean"] + half
    return out
