"""Log files as tables: CSV, Parquet, NumPy ``.npz`` and ROS bags / MCAP, each read into a DataFrame.

* CSV (``.csv``, ``.tsv``, ``.txt``): a header row of column names, read by pandas' C parser (a tab-separated
  file by its ``.tsv`` suffix); on full-precision floats it is faster than pyarrow's CSV reader (see
  ``benchmarks/bench_import.py``);
* Parquet (``.parquet``, ``.pq``): read by pyarrow (a sysid dataset file is refused: it needs no import);
* ``.npz``: a 1-D array is one column named by its key, a 2-D ``(T, n)`` array ``key`` gives the columns
  ``key_0 .. key_{n-1}`` (so ``np.savez(f, t=t, q=q, tau=tau)`` follows the column convention);
* ROS 1/2 bags and ``.mcap``: their ``sensor_msgs/JointState`` messages (:mod:`sysid.data.logs.bags`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from sysid.data.dataset import _META_KEY
from sysid.data.logs.bags import is_bag, read_joint_states
from sysid.data.logs.columns import name_list
from sysid.errors import DatasetError

__all__ = ["read_table", "LOG_SUFFIXES"]

LOG_SUFFIXES = (".csv", ".tsv", ".txt", ".parquet", ".pq", ".npz", ".bag", ".mcap", ".db3")


def read_table(path: str | Path, topic: str | None = None) -> pd.DataFrame:
    """Read one log file into a DataFrame of numeric columns.

    Args:
        path: the file (or a ROS 2 bag directory).
        topic: the JointState topic of a bag (see :func:`read_joint_states`).

    Raises:
        DatasetError: missing file, unknown format, unreadable content, non-numeric columns, no rows, a topic for
            a file that is not a bag.
    """
    path = Path(path)
    if not path.exists():
        raise DatasetError(f"log file not found: {path}")
    suffix = path.suffix.lower()
    if is_bag(path):
        return read_joint_states(path, topic)
    if topic is not None:
        raise DatasetError(f"{path}: a topic ({topic!r}) applies to ROS bags and MCAP files, and this log is neither")
    if path.is_dir():
        raise DatasetError(f"{path} is a directory but not a ROS 2 bag (no metadata.yaml)")
    if suffix in (".csv", ".tsv", ".txt"):
        frame = _read_csv(path, "\t" if suffix == ".tsv" else ",")
    elif suffix in (".parquet", ".pq"):
        frame = _read_parquet(path)
    elif suffix == ".npz":
        frame = _read_npz(path)
    else:
        raise DatasetError(f"unknown log format {path.suffix or '(no suffix)'!r} of {path}; "
                           f"known: {', '.join(LOG_SUFFIXES)} or a ROS 2 bag directory")
    if len(frame) == 0:
        raise DatasetError(f"{path} has no rows")
    bad = [c for c in frame.columns if not pd.api.types.is_numeric_dtype(frame[c])]
    if bad:
        raise DatasetError(f"{path}: column(s) {name_list(bad)} are not numeric")
    return frame


def _read_csv(path: Path, delimiter: str) -> pd.DataFrame:
    try:
        return pd.read_csv(path, sep=delimiter, engine="c")
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, OSError) as exc:
        raise DatasetError(f"{path} is not a readable CSV file: {str(exc).splitlines()[0]}") from None


def _read_parquet(path: Path) -> pd.DataFrame:
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except Exception as exc:  # pyarrow raises several types for corrupt files
        raise DatasetError(f"{path} is not a readable Parquet file: {str(exc).splitlines()[0]}") from None
    raw = (table.schema.metadata or {}).get(_META_KEY)
    if raw is not None:
        try:
            robot = json.loads(raw).get("robot")
        except (ValueError, AttributeError):
            robot = None
        of = f" (of robot {robot!r})" if isinstance(robot, str) else ""
        raise DatasetError(f"{path} is a sysid dataset already{of}, not a log: use it as it is with "
                           f"`sysid identify ROBOT --data {path}`")
    return _numeric(table, path)


def _numeric(table, path: Path) -> pd.DataFrame:
    """Arrow table -> DataFrame of float64 columns (integers widened; an all-null column becomes NaN)."""
    import pyarrow as pa

    columns = {}
    for name, col in zip(table.column_names, table.columns):
        if pa.types.is_integer(col.type) or pa.types.is_floating(col.type) or pa.types.is_null(col.type):
            col = col.cast(pa.float64())
        columns[name] = col.to_numpy() if pa.types.is_floating(col.type) else col.to_pandas()
    return pd.DataFrame(columns, copy=False)


def _read_npz(path: Path) -> pd.DataFrame:
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (OSError, ValueError) as exc:
        raise DatasetError(f"{path} is not a readable .npz file: {str(exc).splitlines()[0]}") from None
    columns: dict[str, np.ndarray] = {}
    for key, a in arrays.items():
        if a.ndim == 1:
            columns[key] = a
        elif a.ndim == 2:
            columns.update({f"{key}_{j}": a[:, j] for j in range(a.shape[1])})
        else:
            raise DatasetError(f"{path}: array {key!r} has shape {a.shape}; expected (T,) or (T, n)")
    lengths = {k: len(v) for k, v in columns.items()}
    if len(set(lengths.values())) > 1:
        raise DatasetError(f"{path}: arrays of different lengths {lengths}")
    return pd.DataFrame(columns)
