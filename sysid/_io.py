"""Small file helpers shared by every layer: atomic writes and JSON for numpy values.

An atomic write goes to a hidden temporary file beside the target, named
``.<name>.sysid-tmp-<pid>-<random>`` (:data:`TMP_MARK`), created with the user's umask (``0644`` by
default, not ``mkstemp``'s ``0600``) and renamed over the target when complete. A writer killed in between
(``SIGKILL``) leaves only such a file: nothing reads it as data (see :func:`is_temporary`), and the next
write into the same folder removes it once its writer's process is gone or it is older than
:data:`STALE_AFTER` seconds (:func:`clean_stale_temporaries`).
"""

from __future__ import annotations

import errno
import json
import os
import re
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import datetime
from pathlib import Path
from typing import Any

__all__ = ["atomic_path", "atomic_write_bytes", "check_writable_folder", "json_default", "read_json_object",
           "same_file", "is_temporary", "clean_stale_temporaries", "file_mode", "TMP_MARK", "STALE_AFTER"]

#: what every sysid temporary file's name holds, between the target's name and the writer's pid.
TMP_MARK = ".sysid-tmp-"
#: a temporary file older than this [s] is stale even if a process with its writer's pid is running.
STALE_AFTER = 6 * 3600.0
_TMP_NAME = re.compile(r"^\..*" + re.escape(TMP_MARK) + r"(\d+)-[^/]*$")
_NAME_KEPT = 80  # characters of the target's name kept in its temporary's name (a long name stays legal)


def _umask() -> int:
    """The process's umask, read without changing it where Linux allows (``/proc/self/status``)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """The permission bits of a new regular file: ``0o666 & ~umask`` (``0o644`` for the usual umask 022)."""
    return 0o666 & ~_umask()


def is_temporary(path: str | Path) -> bool:
    """Whether ``path`` is a sysid temporary file (a write in progress or left by a killed writer)."""
    return _TMP_NAME.match(Path(path).name) is not None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


def clean_stale_temporaries(folder: str | Path, name: str | None = None, max_age: float = STALE_AFTER) -> list[Path]:
    """Remove the sysid temporary files in ``folder`` whose writer is gone or that are older than ``max_age``.

    Args:
        folder: the folder to clean (not recursive).
        name: only the temporaries of this target file name (default: all).
        max_age: age [s] after which a temporary is stale whatever its pid says (pids are reused, and a
            writer on another host sharing the folder is not visible).

    Returns:
        The removed files. Errors (a file already gone, no permission) are ignored.
    """
    folder = Path(folder)
    prefix = f".{name[:_NAME_KEPT]}{TMP_MARK}" if name is not None else "."
    removed = []
    try:
        entries = [e for e in os.scandir(folder) if e.name.startswith(prefix)]
    except OSError:
        return removed
    now = time.time()
    for entry in entries:
        match = _TMP_NAME.match(entry.name)
        if match is None:
            continue
        try:
            stale = not _alive(int(match.group(1))) or now - entry.stat(follow_symlinks=False).st_mtime > max_age
            if stale:
                os.unlink(entry.path)
                removed.append(Path(entry.path))
        except OSError:
            continue
    return removed


def _renamed(exc: OSError, tmp: str, path: Path) -> OSError:
    """``exc`` about ``path`` instead of its hidden temporary (the error a user should read)."""
    if exc.filename not in (tmp, Path(tmp)) or exc.errno is None:
        return exc
    return type(exc)(exc.errno, exc.strerror, str(path))


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path`` atomically.

    A reader never sees a half-written file, and on an error the previous ``path`` is left as it was. The
    result has the mode of a newly created file (:func:`file_mode`); stale temporaries of ``path`` left by
    killed writers are removed first (:func:`clean_stale_temporaries`).

    Raises:
        OSError: the folder cannot be created or written (naming ``path`` or its folder, not the temporary).
    """
    path = Path(path)
    parent = path.parent
    if parent.exists() and not parent.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR), str(parent))
    parent.mkdir(parents=True, exist_ok=True)
    clean_stale_temporaries(parent, name=path.name)
    try:
        fd, tmp = tempfile.mkstemp(dir=parent, prefix=f".{path.name[:_NAME_KEPT]}{TMP_MARK}{os.getpid()}-")
    except OSError as exc:
        raise type(exc)(exc.errno, exc.strerror, str(path)) from None
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, file_mode())
        os.replace(tmp, path)
    except OSError as exc:
        raise _renamed(exc, tmp, path) from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def check_writable_folder(path: str | Path, error: type[Exception], option: str = "--out") -> Path:
    """Refuse (one line) a ``path`` whose nearest existing folder cannot take a new file: try one there.

    Args:
        path: the file or folder to be written (it and its parents may not exist yet).
        error: the exception class to raise (e.g. :class:`sysid.errors.DatasetError`).
        option: the option's name, for messages.

    Returns:
        The nearest existing folder of ``path`` (``path`` itself when it is a folder), absolute.

    Raises:
        error: a name in the path is too long, the nearest existing ancestor of ``path`` is not a folder, or
            creating a file in it fails (read-only, full, ``/proc``, ...).
    """
    path = Path(path).absolute()
    if any(len(part.encode()) > 255 for part in path.parts):
        raise error(f"{option} {path}: a name in the path is too long")
    folder = path if path.is_dir() else next(p for p in path.parents if p.exists())
    if not folder.is_dir():
        raise error(f"{option} {path}: {folder} is not a directory")
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise error(f"{option} {path}: cannot write in {folder} ({exc.strerror or exc})") from None
    return folder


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


def same_file(a: str | Path, b: str | Path) -> bool:
    """Whether ``a`` and ``b`` name one file: the same resolved path, or the same inode (a hard link)."""
    a, b = Path(a), Path(b)
    if a.resolve() == b.resolve():
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False
