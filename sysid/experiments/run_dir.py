"""The run directory: what ``sysid identify`` writes and ``sysid report`` reads, and the one place that knows it.

Layout::

    RUN/manifest.json          every file sysid wrote (path, size, SHA-256); written last: a run is complete
                               exactly when its manifest is there and lists only files that exist
    RUN/config.json            the run's configuration and data provenance
    RUN/data/train.parquet     the training and test datasets
    RUN/data/test.parquet
    RUN/models/<name>/         each fitted model (:func:`sysid.identifiers.load_model`)
    RUN/tables/*.csv           the diagnostics tables       } written by :func:`sysid.report.write_report`
    RUN/report.html            the self-contained report    }

Beside ``RUN`` (in its parent folder, hidden, named after it) sysid keeps ``.RUN.sysid-lock`` (an ``flock``
held while a process writes the run, so a second writer is refused with one line), and, while a run is being
written, ``.RUN.sysid-tmp-<id>/`` (the new run) and, for a moment during its commit, ``.RUN.sysid-old-<id>/``
(the previous run's files). Nothing else is ever created, moved or removed.

A write is one transaction (:meth:`RunDir.writer`):

1. the whole new run is written into ``.RUN.sysid-tmp-<id>/``, its manifest last;
2. commit: if ``RUN`` does not exist, the folder is renamed into place (atomic). Otherwise the previous
   run's manifest, then each file it lists, is moved into ``.RUN.sysid-old-<id>/``; each new file is moved
   into ``RUN``; the new manifest last (the commit point); the old folder is removed. Files the previous
   manifest does not list (the user's) are never moved, replaced or removed; a new file whose path holds
   such a file is refused before any work;
3. recovery (at the start of every writer and reader, under the lock): an old folder whose run has no
   manifest in ``RUN`` (a commit cut short) is moved back — the previous run is restored as it was — and
   leftover temporary folders are removed.

So at every instant ``RUN`` is either the previous complete run, the new complete run, or (after a kill
inside the commit, until the next sysid command) a folder without a manifest, which :meth:`RunDir.open`
refuses as incomplete.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import os
import shutil
import signal
import threading
import uuid
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sysid import _io
from sysid._io import atomic_write_bytes, json_default, read_json_object
from sysid.errors import ModelError, SysidError

if TYPE_CHECKING:
    from sysid.data import Dataset
    from sysid.identifiers import Model
    from sysid.robot import Robot

__all__ = ["RunDir", "RunWriter", "RunError", "check_writable_folder", "MANIFEST_NAME", "CONFIG_NAME"]

MANIFEST_NAME = "manifest.json"
CONFIG_NAME = "config.json"
DATA_DIR = "data"
MODELS_DIR = "models"
_FORMAT = "sysid-run/1"


class RunError(SysidError):
    """A run directory cannot be written (in use, unusable ``--out``, a user's file in the way) or read."""


def _move(src: Path, dst: Path) -> None:
    """Rename ``src`` to ``dst`` (same file system), creating ``dst``'s parent folders."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    os.replace(src, dst)


def _files_under(root: Path) -> list[str]:
    """Relative POSIX paths of every file under ``root``, sorted."""
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())


@contextlib.contextmanager
def _sigint_deferred() -> Iterator[None]:
    """Hold back Ctrl-C (SIGINT) for the duration: the commit's few renames are not cut in two by it."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def check_writable_folder(path: str | Path, option: str = "--out") -> None:
    """Refuse (one line) a ``path`` whose nearest existing folder cannot take a new file: try one there.

    Raises:
        RunError: the nearest existing ancestor of ``path`` is not a folder, or creating a file in it fails
            (read-only, full, ``/proc``, a name too long, ...).
    """
    _io.check_writable_folder(path, RunError, option)


class RunDir:
    """A run directory at ``root`` (which may not exist yet): its paths, lock, manifest and reading.

    Args:
        root: the run directory (``--out`` of ``sysid identify``).
    """

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)

    # ------------------------------------------------------------------------------------ paths
    @property
    def manifest_path(self) -> Path:
        """``RUN/manifest.json``: the files of a finished run, with sizes and SHA-256."""
        return self.root / MANIFEST_NAME

    @property
    def config_path(self) -> Path:
        """``RUN/config.json``: the options the run was made with."""
        return self.root / CONFIG_NAME

    @property
    def report_path(self) -> Path:
        """``RUN/report.html``."""
        from sysid.report import REPORT_NAME

        return self.root / REPORT_NAME

    def data_path(self, split: str) -> Path:
        """``RUN/data/<split>.parquet`` (``split`` is ``"train"`` or ``"test"``)."""
        return self.root / DATA_DIR / f"{split}.parquet"

    @property
    def models_dir(self) -> Path:
        """``RUN/models``: one saved model folder per identifier."""
        return self.root / MODELS_DIR

    def _sibling(self, kind: str, token: str = "") -> Path:
        return self.root.parent / f".{self.root.name}.sysid-{kind}{'-' + token if token else ''}"

    @property
    def lock_path(self) -> Path:
        """The lock file beside the run (``.<name>.sysid-lock``), held while the run is written or recovered."""
        return self._sibling("lock")

    # ------------------------------------------------------------------------------------ manifest
    def manifest(self) -> dict[str, Any] | None:
        """The run's manifest, or None if it has none (no run, or one that did not complete)."""
        if not self.manifest_path.is_file():
            return None
        return read_json_object(self.manifest_path, RunError, f"{self.manifest_path} is missing")

    def sysid_files(self) -> list[str]:
        """The relative paths sysid wrote: the manifest's files and the manifest (empty without one)."""
        m = self.manifest()
        return sorted([*m.get("files", {}), MANIFEST_NAME]) if m else []

    def write_manifest(self, files: Iterable[str] | None = None) -> None:
        """(Re)write the manifest listing ``files``, with their sizes and SHA-256.

        ``files`` are relative paths; the default is every file under ``root``, for the fresh folder a run is written
        into.
        """
        rels = _files_under(self.root) if files is None else sorted(set(files))
        entries = {}
        for rel in rels:
            if rel != MANIFEST_NAME and (self.root / rel).is_file():
                p = self.root / rel
                entries[rel] = {"size": p.stat().st_size, "sha256": hashlib.sha256(p.read_bytes()).hexdigest()}
        text = json.dumps({"format": _FORMAT, "files": entries}, indent=1, default=json_default)
        atomic_write_bytes(self.manifest_path, text.encode())

    # ------------------------------------------------------------------------------------ lock, recovery
    @contextlib.contextmanager
    def lock(self) -> Iterator[None]:
        """Hold the run's lock (refusing, with one line, when another process holds it), recovering first.

        The folders made for it above the run are removed again, when empty, if no run was written (a failed or
        interrupted first run leaves nothing behind).
        """
        made, parent = [], self.root.parent
        while parent != parent.parent and not parent.exists():
            made.append(parent)
            parent = parent.parent
        self.root.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                os.close(fd)
                if exc.errno in (errno.EWOULDBLOCK, errno.EACCES):
                    raise RunError(f"another sysid process is writing {self.root} (lock {self.lock_path}); "
                                   "wait for it or choose another --out") from None
                raise
            try:
                same = os.fstat(fd).st_ino == os.stat(self.lock_path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)  # the lock file was replaced between open and flock: take the new one
        try:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
            self.recover()
            yield
        finally:
            with contextlib.suppress(OSError):
                os.unlink(self.lock_path)
            os.close(fd)
            if not self.root.exists():
                for folder in made:   # innermost first; one holding anything else stays
                    with contextlib.suppress(OSError):
                        folder.rmdir()

    def recover(self) -> None:
        """Finish or roll back what a killed writer left (call with the lock held); see the module docstring."""
        parent = self.root.parent
        if not parent.is_dir():
            return
        prefix = f".{self.root.name}.sysid-"
        for old in sorted(parent.glob(f"{prefix}old-*")):
            if not self.manifest_path.is_file():  # the commit was cut short: put the previous run back
                stage = self._sibling("tmp", old.name[len(f"{prefix}old-"):])
                staged = RunDir(stage).sysid_files() if stage.is_dir() else []
                for rel in staged:  # the new run's files already moved in: out again
                    if not (stage / rel).exists() and (self.root / rel).is_file():
                        (self.root / rel).unlink()
                for rel in sorted(_files_under(old), key=lambda r: r == MANIFEST_NAME):  # the manifest last
                    _move(old / rel, self.root / rel)
            shutil.rmtree(old, ignore_errors=True)
        for tmp in parent.glob(f"{prefix}tmp-*"):
            shutil.rmtree(tmp, ignore_errors=True)
        if self.root.is_dir():
            self._prune_empty_dirs()

    def _prune_empty_dirs(self) -> None:
        for top in (MODELS_DIR, "tables", DATA_DIR):
            d = self.root / top
            if d.is_dir():
                for sub in sorted((p for p in d.rglob("*") if p.is_dir()), key=lambda p: -len(p.parts)):
                    with contextlib.suppress(OSError):
                        sub.rmdir()
                with contextlib.suppress(OSError):
                    d.rmdir()

    # ------------------------------------------------------------------------------------ writing
    def check_writable(self, overwrite: bool, protect: Sequence[str | Path | None] = (),
                       models: Sequence[str] = ()) -> None:
        """Refuse, before any work, an ``--out`` that cannot take a new run.

        Args:
            overwrite: whether a previous run (the files its manifest lists) may be replaced.
            protect: files that must not be replaced (e.g. the ``--data`` input).
            models: the names of the models the run will save (their folders are checked too).

        Raises:
            RunError: ``root`` is a file or a dangling symlink (the user's: never replaced, even with
                ``overwrite``); a non-empty folder without ``overwrite``; not writable; a file of
                ``protect`` is one the run would replace; or a file sysid did not write lies where the run
                writes one.
        """
        root = self.root
        check_writable_folder(root)  # first: names too long, unwritable places
        if root.is_symlink() and not root.exists():
            raise RunError(f"--out {root} is a symlink to nothing; remove it or give another run directory")
        if root.exists() and not root.is_dir():
            raise RunError(f"--out {root} exists and is not a directory")
        check_writable_folder(root.absolute().parent)  # the lock and the temporary folder go beside it
        if root.is_dir() and any(root.iterdir()) and not overwrite:
            raise RunError(f"run directory {root} is not empty; pass --overwrite to replace the run sysid wrote there")
        ours = set(self.sysid_files())
        replaced = {(root / rel).resolve() for rel in ours}
        replaced |= {self.data_path(s).resolve() for s in ("train", "test")}
        for p in protect:
            if p is not None and Path(p).resolve() in replaced:
                raise RunError(f"{p} is a file the new run in {root} would replace; copy it out of the run first")
        if root.is_dir():
            from sysid.report import REPORT_NAME, TABLES_DIR

            fixed = [MANIFEST_NAME, CONFIG_NAME, REPORT_NAME, f"{DATA_DIR}/train.parquet", f"{DATA_DIR}/test.parquet"]
            mine = [root / rel for rel in fixed] + [p for m in models for p in (self.models_dir / m).rglob("*")]
            for p in mine:
                if p.is_file() and p.relative_to(root).as_posix() not in ours:
                    raise RunError(f"{p} was not written by sysid and would be replaced; move it away or "
                                   "choose another --out")
            for folder in (DATA_DIR, self.models_dir.relative_to(root).as_posix(), TABLES_DIR):
                if (root / folder).exists() and not (root / folder).is_dir():
                    raise RunError(f"{root / folder} is a file where sysid writes a folder; move it away or "
                                   "choose another --out")

    @contextlib.contextmanager
    def writer(self, overwrite: bool = False, protect: Sequence[str | Path | None] = (),
               models: Sequence[str] = ()) -> Iterator[RunWriter]:
        """Write a new run as one transaction.

        Checks and lock first, the files into a temporary folder, then the commit (see the module docstring). On an
        exception (or Ctrl-C) nothing in ``root`` has changed.

        Yields:
            A :class:`RunWriter` whose paths lie in the temporary folder.
        """
        with self.lock():  # recovers what a killed writer left first, so the checks see the restored run
            self.check_writable(overwrite, protect, models)
            token = uuid.uuid4().hex[:12]
            stage = self._sibling("tmp", token)
            stage.mkdir()
            try:
                writer = RunWriter(stage)
                yield writer
                RunDir(stage).write_manifest()
                self._commit(stage, token)
            finally:
                shutil.rmtree(stage, ignore_errors=True)

    def _occupied(self, rel: str) -> bool:
        """Whether something of the user's stands where the run writes ``rel``.

        That is the path itself, or a file where one of its folders would go (``tables`` a file, say).
        """
        if (self.root / rel).exists():
            return True
        return any((self.root / up).exists() and not (self.root / up).is_dir()
                   for up in Path(rel).parents if up != Path("."))

    def _commit(self, stage: Path, token: str) -> None:
        new_files = _files_under(stage)
        with _sigint_deferred():
            if not self.root.exists():
                os.rename(stage, self.root)
                return
            previous = self.sysid_files()
            taken = [rel for rel in new_files if rel not in previous and self._occupied(rel)]
            if taken:
                raise RunError(f"{self.root / taken[0]} was not written by sysid and would be replaced; "
                               "move it away or choose another --out")
            old = self._sibling("old", token)
            old.mkdir()
            if self.manifest_path.is_file():
                _move(self.manifest_path, old / MANIFEST_NAME)
            for rel in previous:
                if rel != MANIFEST_NAME and (self.root / rel).is_file():
                    _move(self.root / rel, old / rel)
            for rel in new_files:
                if rel != MANIFEST_NAME:
                    _move(stage / rel, self.root / rel)
            _move(stage / MANIFEST_NAME, self.manifest_path)  # the commit point
            shutil.rmtree(old, ignore_errors=True)
            self._prune_empty_dirs()

    # ------------------------------------------------------------------------------------ reading
    @classmethod
    def open(cls, root: str | Path) -> RunDir:
        """A complete run at ``root`` (after recovering what a killed writer left).

        Raises:
            RunError: ``root`` has no config or manifest (not a run, or an interrupted one), or a file the
                manifest lists is missing.
        """
        run = cls(root)
        if not run.root.exists():
            raise RunError(f"run directory not found: {run.root}")
        if not run.root.is_dir():
            raise RunError(f"{run.root} is a file, not a run directory")
        try:
            with run.lock():
                pass
        except PermissionError:  # a read-only parent folder: nothing to recover there, read as it is
            pass
        if not run.config_path.is_file() and not run.manifest_path.is_file():
            raise RunError(f"{run.root} is not a run directory (config.json missing)")
        m = run.manifest()
        if m is None:
            raise RunError(f"{run.root} is not a complete sysid run (no {MANIFEST_NAME}: interrupted, or not "
                           "written by sysid identify)")
        if not run.config_path.is_file():
            raise RunError(f"{run.root} is incomplete: {run.config_path.name} is missing")
        missing = [rel for rel in m.get("files", {}) if not (run.root / rel).is_file()]
        if missing:
            raise RunError(f"{run.root} is incomplete: {missing[0]} is missing (listed in {MANIFEST_NAME})")
        return run

    def config(self) -> dict[str, Any]:
        """The run's ``config.json``."""
        return read_json_object(self.config_path, RunError, f"{self.root} is not a run directory (config.json missing)")

    def load_models(self, order: Sequence[str] | None = None) -> list[Model]:
        """The saved models, in ``order`` (default: the config's ``models``).

        Models whose names collide are renamed after their folder.

        Raises:
            ModelError: none (of ``order``) is saved, or one cannot be loaded.
        """
        from sysid.identifiers import load_model

        dirs = sorted(p for p in self.models_dir.glob("*") if (p / "config.json").is_file()) \
            if self.models_dir.is_dir() else []
        if not dirs:
            raise ModelError(f"no saved models under {self.models_dir}")
        order = [str(n) for n in (self.config().get("models", []) if order is None else order) or []]
        if order:  # the run's own models only, not whatever else lies in models/
            dirs = [p for p in dirs if p.name in order]
            if not dirs:
                raise ModelError(f"none of the run's models {order} is saved under {self.models_dir}")
        dirs.sort(key=lambda p: (order.index(p.name) if p.name in order else len(order), p.name))
        models = [load_model(p) for p in dirs]
        names = [m.name for m in models]
        for m, p in zip(models, dirs):
            if names.count(m.name) > 1:
                m.name = p.name
        return models

    def load_data(self, robot: Robot) -> tuple[Dataset, Dataset | None]:
        """``(test, train)``; ``train`` is None when the run has no training set saved.

        Raises:
            DatasetError: the test set is missing, malformed, or does not match ``robot``.
        """
        from sysid.data import Dataset

        test = Dataset.load(self.data_path("test"), robot=robot)
        train_path = self.data_path("train")
        train = Dataset.load(train_path, robot=robot) if train_path.is_file() else None
        return test, train


class RunWriter(RunDir):
    """The run being written (its root is the transaction's temporary folder): save data, models, config."""

    def save_dataset(self, split: str, dataset: Dataset) -> Path:
        """Save ``dataset`` as the ``split`` data (``"train"`` or ``"test"``); return its path."""
        return dataset.save(self.data_path(split))

    def save_model(self, name: str, model: Model) -> Path:
        """Save ``model`` into ``RUN/models/<name>``; return its folder."""
        return model.save(self.models_dir / name)

    def save_config(self, config: dict[str, Any]) -> Path:
        """Write ``config`` (JSON, atomically) as the run's configuration; return its path."""
        atomic_write_bytes(self.config_path, json.dumps(config, indent=2, default=str).encode())
        return self.config_path
