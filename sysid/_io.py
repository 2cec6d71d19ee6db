"""Small file helpers shared by every layer: atomic writes and JSON for numpy values."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
import json
from datetime import datetime
from pathlib import Path
from typing import Any

__all__ = ["atomic_path", "atomic_write_bytes", "json_default", "read_json_object"]


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` atomically.

    A reader never sees a half-written file, and on an error the previous ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_path`)."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def read_json_object(path: str | Path, error: type[Exception], missing: str) -> dict[str, Any]:
    """Read a JSON object from ``path``; raise ``error`` with a one-line message if it cannot.

    Args:
        path: the JSON file.
        error: the exception class to raise (e.g. :class:`sysid.errors.ModelError`).
        missing: the message when ``path`` is not a file.
    """
    path = Path(path)
    if not path.is_file():
        raise error(missing)
    try:
        obj = json.loads(path.read_text())
    except json.JSONDecodeError:
        raise error(f"{path} is not valid JSON") from None
    if not isinstance(obj, dict):
        raise error(f"{path} must hold a JSON object")
    return obj


def json_default(obj: Any) -> Any:
    """``json.dumps(default=...)`` for numpy arrays and scalars, paths and datetimes."""
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if isinstance(obj, datetime):
        return obj.isoformat()
    if hasattr(obj, "tolist"):  # numpy arrays and scalars (a scalar's tolist() is the Python scalar)
        return obj.tolist()
    raise TypeError(f"{type(obj).__name__} is not JSON-serializable")
