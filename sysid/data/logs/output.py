"""Where an import writes its dataset: ``--out`` checked before any log is read, then written.

:func:`check_output` runs first (no log is read, nothing is created): ``--out`` must not be one of the
import's inputs (compared as resolved paths, so a symlink or another relative spelling of an input is caught,
whatever ``overwrite`` says), must not be a folder, must end in ``.parquet`` when asked (``sysid import``),
may exist only with ``overwrite`` (a symlink, even a dangling one, exists), and its nearest existing
ancestor must be a writable folder. Missing parent folders are created by :func:`write_dataset` (so
``--out runs/x/log.parquet`` works) and reported; on a failed write the folders it created are removed again.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from sysid._io import check_writable_folder, same_file
from sysid.data.logs.drive import DriveError, bundled_drives
from sysid.errors import DatasetError

if TYPE_CHECKING:
    from sysid.data.dataset import Dataset

__all__ = ["import_inputs", "check_output", "write_dataset", "missing_parents"]


def import_inputs(robot: str | Path | None = None, files: Sequence[str | Path] = (), *,
                  positions: Sequence[str | Path] = (), torques: Sequence[str | Path] = (),
                  currents: Sequence[str | Path] = (), columns: str | Path | Mapping[str, str] | None = None,
                  drive: str | Path | object | None = None) -> list[tuple[str, Path]]:
    """``(what, path)`` of every file an import reads (the arguments of :func:`import_logs`, by CLI name).

    ``robot`` counts when it is a URDF file (not a robot name), ``columns`` when it is a ``.toml`` file and
    ``drive`` when it is a path (not a :class:`Drive`).

    Raises:
        DriveError: ``drive`` is a folder (``--drive ""`` reads as the working directory).
    """
    out: list[tuple[str, Path]] = [("log file", Path(f)) for f in files]
    for what, paths in (("--positions", positions), ("--torques", torques), ("--currents", currents)):
        out += [(f"{what} file", Path(f)) for f in paths]
    if isinstance(drive, (str, Path)):
        if Path(drive).is_dir():   # an empty --drive "" is the working directory
            raise DriveError(f"--drive {drive} is a folder; give a drive TOML file or a bundled drive's name "
                             f"({', '.join(bundled_drives()) or 'none'})")
        out.append(("--drive file", Path(drive)))
    if isinstance(columns, (str, Path)) and str(columns).endswith(".toml"):
        out.append(("--columns file", Path(columns)))
    if robot is not None and (str(robot).endswith(".urdf") or Path(robot).is_file()):
        out.append(("URDF", Path(robot)))
    return out


def check_output(out: str | Path, inputs: Iterable[tuple[str, str | Path | None]] = (),
                 overwrite: bool = False, suffix: str | None = None) -> list[Path]:
    """Refuse, before any work, an ``--out`` the import cannot (or must not) write.

    Args:
        out: the dataset file to write.
        inputs: ``(what, path)`` of every file the import reads (``("--positions file", "pos.csv")``, the drive
            file, the URDF, a column mapping ...); ``None`` paths are skipped.
        overwrite: whether an existing ``out`` (that is not an input) may be replaced.
        suffix: the ending ``out`` must have (any case), e.g. ``".parquet"``; ``None``: any.

    Returns:
        The missing parent folders of ``out`` that :func:`write_dataset` will create, outermost first.

    Raises:
        DatasetError: ``out`` is one of the inputs (even with ``overwrite``), a folder, a name without ``suffix``,
            an existing file or symlink (even a dangling one) without ``overwrite``, or its nearest existing
            ancestor is not a writable folder.
    """
    out = Path(out)
    for what, path in inputs:
        if path is None or not Path(path).exists():
            continue
        path = Path(path)
        if same_file(out, path):
            raise DatasetError(f"--out {out} is the input {what} {path}; choose another --out "
                               "(an input is never replaced, even with --overwrite)")
        if path.is_dir() and path.resolve() in out.resolve().parents:
            raise DatasetError(f"--out {out} is inside the input {what} {path}; choose another --out")
    if out.is_dir():
        raise DatasetError(f"--out {out} is a directory; give a file name, e.g. {out / 'data.parquet'}")
    if suffix is not None and out.suffix.lower() != suffix.lower():
        raise DatasetError(f"--out {out}: a dataset is a {suffix.lstrip('.').capitalize()} file; give a name "
                           f"ending in {suffix}")
    if os.path.lexists(out) and not overwrite:   # a symlink counts, dangling too: never replaced unasked
        what = "exists" if out.exists() else "exists (a symlink to nothing)"
        raise DatasetError(f"{out} {what}; pass --overwrite to replace it")
    check_writable_folder(out, DatasetError)
    return missing_parents(out)


def write_dataset(ds: Dataset, out: str | Path, overwrite: bool = False) -> list[Path]:
    """Save ``ds`` to ``out`` (atomically, see :meth:`Dataset.save`), creating its missing parent folders.

    Returns:
        The folders created, outermost first (empty when ``out``'s folder existed).

    Raises:
        DatasetError: ``out`` exists without ``overwrite``; OSError: the write fails. The folders this call
            created are removed again on any failure.
    """
    out = Path(out)
    created = missing_parents(out)
    try:
        ds.save(out, overwrite=overwrite)
    except BaseException:
        for folder in reversed(created):
            with contextlib.suppress(OSError):
                folder.rmdir()
        raise
    return created


def missing_parents(out: str | Path) -> list[Path]:
    """The parent folders of ``out`` that do not exist, outermost first, spelled as ``out`` is."""
    missing = []
    parent = Path(out).parent
    while parent != parent.parent and not parent.exists():
        missing.append(parent)
        parent = parent.parent
    return missing[::-1]
