"""The handwritten-character data files.

The UCI Character Trajectories records, their download, and the DeLaN paper's joint-space reference data.

* **UCI Character Trajectories** (Williams, 2008; CC BY 4.0): 2858 pen-tip velocity recordings of 20
  characters, from a WACOM tablet at 200 Hz. Read the original ``mixoutALL_shifted.mat``
  (:func:`read_uci_mat`, downloaded once into a cache by :func:`download_uci_characters`) or the
  labelled-half NumPy archive (:func:`read_uci_npz`); both give a list of ``(label, velocity)`` records,
  ``velocity`` of shape ``(3, T)``: rows pen-tip x velocity, y velocity [tablet units per 200 Hz sample] and
  pen force. :func:`sysid.data.characters.characters_to_dataset` turns them into reacher trajectories.
* **The DeLaN reference data** (``delan_characters.npz``, one trajectory per character, already in joint
  space with torques): :func:`read_delan_characters` returns its arrays unchanged as a :class:`Dataset`.

Nothing here unpickles (``allow_pickle=False``); every malformed file is a one-line :class:`DatasetError`.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import urllib.request
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from sysid._io import atomic_path
from sysid.data.dataset import Dataset, Trajectory
from sysid.errors import DatasetError

if TYPE_CHECKING:
    from sysid.robot import Robot

__all__ = ["UCI_URL", "UCI_SHA256", "CharacterRecord", "read_uci_mat", "read_uci_npz", "read_delan_characters",
           "uci_cache_path", "download_uci_characters"]

#: where the UCI repository serves the original file.
UCI_URL = ("https://archive.ics.uci.edu/ml/machine-learning-databases/character-trajectories/"
           "mixoutALL_shifted.mat")
#: SHA-256 of ``mixoutALL_shifted.mat``, checked on every download and cached copy. Not known here (it could
#: not be computed from a verified copy when this was written): until it is filled in, pass the checksum
#: you trust to :func:`download_uci_characters`; without one a file is checked for size and format only.
UCI_SHA256: str | None = None

#: a record: the character's label and its ``(3, T)`` pen velocities (x, y, force).
CharacterRecord = tuple[str, np.ndarray]

_DELAN_FIELDS = ("t", "qp", "qv", "qa", "tau")


# ====================================================================== reading
def _npz(path: str | Path) -> tuple[Path, Any]:
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"character data file not found: {path}")
    try:
        return path, np.load(path, allow_pickle=False)
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise DatasetError(f"{path} is not a readable NumPy .npz archive: {str(exc).splitlines()[0]}") from None


def _get(data: Any, key: str, path: Path) -> np.ndarray:
    if key not in data.files:
        raise DatasetError(f"{path} lacks the array {key!r}")
    try:
        return data[key]
    except ValueError as exc:  # object arrays need pickle, which is refused
        raise DatasetError(f"{path}: array {key!r} cannot be read without pickle: {exc}") from None


def _check_records(records: list[CharacterRecord], source: str) -> list[CharacterRecord]:
    if not records:
        raise DatasetError(f"{source} holds no character trajectories")
    for k, (label, v) in enumerate(records):
        if v.ndim != 2 or v.shape[0] != 3 or v.shape[1] < 2:
            raise DatasetError(f"{source}: trajectory {k} ({label!r}) has shape {v.shape}, expected (3, T)")
        if not np.all(np.isfinite(v)):
            raise DatasetError(f"{source}: trajectory {k} ({label!r}) has NaN or infinite values")
    return records


def read_uci_npz(path: str | Path) -> list[CharacterRecord]:
    """Read ``uci_characters_labelled_half.npz``: ``labels`` ``(N,)`` and arrays ``0000`` ... ``(3, T)``.

    Returns:
        ``[(label, velocity (3, T)), ...]`` in file order; velocities in tablet units per 200 Hz sample.

    Raises:
        DatasetError: missing or unreadable file, missing keys, wrong shapes, NaN.
    """
    path, data = _npz(path)
    with data:
        labels = _get(data, "labels", path)
        if labels.ndim != 1 or labels.dtype.kind not in "US":
            raise DatasetError(f"{path}: 'labels' must be a 1-D array of strings, got {labels.dtype} {labels.shape}")
        records = [(str(lab), np.asarray(_get(data, f"{k:04d}", path), dtype=float))
                   for k, lab in enumerate(labels)]
    return _check_records(records, str(path))


def read_uci_mat(path: str | Path) -> list[CharacterRecord]:
    """Read the original UCI ``mixoutALL_shifted.mat``.

    The file holds a cell array ``mixout`` of ``(3, T)`` pen velocity arrays and a struct ``consts`` with
    ``charlabels`` (1-based indices into ``key``) and ``key`` (the character of each index).

    Returns:
        ``[(label, velocity (3, T)), ...]`` in file order.

    Raises:
        DatasetError: missing or unreadable file, missing variables, wrong shapes, labels out of range, NaN.
    """
    import scipy.io

    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"character data file not found: {path}")
    try:
        mat = scipy.io.loadmat(path, simplify_cells=True)
    except Exception as exc:  # scipy raises ValueError, TypeError, MatReadError... for malformed files
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise DatasetError(f"{path} is not a readable MATLAB file: {msg}") from None
    if "mixout" not in mat or "consts" not in mat:
        raise DatasetError(f"{path} lacks the variables 'mixout' and 'consts' of the UCI character file")
    consts = mat["consts"]
    if not isinstance(consts, dict) or "charlabels" not in consts or "key" not in consts:
        raise DatasetError(f"{path}: 'consts' lacks the fields 'charlabels' and 'key'")
    mixout = mat["mixout"]
    if isinstance(mixout, np.ndarray) and mixout.dtype != object:
        mixout = [mixout]  # a single trajectory, squeezed out of its cell
    elif not isinstance(mixout, (list, tuple, np.ndarray)):
        raise DatasetError(f"{path}: 'mixout' is not a cell array of (3, T) trajectories")
    mixout = list(mixout)
    key = consts["key"]
    key = [key] if isinstance(key, str) else [str(k) for k in np.atleast_1d(np.asarray(key, dtype=object))]
    labels = np.atleast_1d(np.asarray(consts["charlabels"]))
    if labels.dtype.kind not in "iuf" or len(labels) != len(mixout):
        raise DatasetError(f"{path}: {len(labels)} labels for {len(mixout)} trajectories")
    if np.any(labels != np.round(labels)) or labels.min() < 1 or labels.max() > len(key):
        raise DatasetError(f"{path}: 'charlabels' must be 1-based indices into the {len(key)} keys")
    records = [(key[int(lab) - 1], np.asarray(v, dtype=float)) for lab, v in zip(labels, mixout)]
    return _check_records(records, str(path))


def read_delan_characters(path: str | Path, robot: Robot) -> Dataset:
    """Read ``delan_characters.npz`` (the DeLaN paper's reacher data) as a :class:`Dataset`, values unchanged.

    One trajectory per character, ``kind`` its letter, in the file's ``labels`` order: ``t`` = ``<c>/t``,
    ``q`` = ``<c>/qp``, ``qd`` = ``<c>/qv``, ``qdd`` = ``<c>/qa``, ``tau`` = ``u`` = ``<c>/tau``. Metadata:
    ``generator="delan_reference"``, ``rate`` from the time stamps (25 Hz).

    Args:
        path: the archive.
        robot: the reacher (2 DoF, fully actuated with ``B = I``).

    Raises:
        DatasetError: missing or unreadable file, missing keys, wrong shapes, NaN, or a robot that does not fit.
    """
    path, data = _npz(path)
    if robot.nq != 2 or robot.nv != 2 or robot.nu != 2 or not np.array_equal(robot.actuation, np.eye(2)):
        raise DatasetError(f"robot {robot.name!r} does not fit the DeLaN character data (2 DoF, u = tau)")
    trajs = []
    with data:
        labels = _get(data, "labels", path)
        if labels.ndim != 1 or labels.dtype.kind not in "US" or len(labels) == 0:
            raise DatasetError(f"{path}: 'labels' must be a non-empty 1-D array of strings")
        for c in labels:
            c = str(c)
            arr = {f: np.asarray(_get(data, f"{c}/{f}", path), dtype=float) for f in _DELAN_FIELDS}
            n = len(arr["t"])
            if arr["t"].shape != (n,) or n < 2:
                raise DatasetError(f"{path}: '{c}/t' has shape {arr['t'].shape}, expected (T,) with T >= 2")
            for f in _DELAN_FIELDS[1:]:
                if arr[f].shape != (n, 2):
                    raise DatasetError(f"{path}: '{c}/{f}' has shape {arr[f].shape}, expected ({n}, 2)")
            for f, a in arr.items():
                if not np.all(np.isfinite(a)):
                    raise DatasetError(f"{path}: '{c}/{f}' has NaN or infinite values")
            trajs.append(Trajectory(kind=c, t=arr["t"], q=arr["qp"], qd=arr["qv"], qdd=arr["qa"],
                                    tau=arr["tau"], u=arr["tau"].copy()))
    dt = np.median(np.concatenate([np.diff(tr.t) for tr in trajs]))
    return Dataset.from_trajectories(trajs, robot, rate=float(np.round(1.0 / dt, 9)), generator="delan_reference",
                                     seed=None, noise=None, source=path.name)


# ====================================================================== download
def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _cache_dir(cache_dir: str | Path | None) -> Path:
    if cache_dir is not None:
        return Path(cache_dir)
    env = os.environ.get("SYSID_CACHE")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "sysid"


def uci_cache_path(cache_dir: str | Path | None = None) -> Path:
    """Where :func:`download_uci_characters` keeps ``mixoutALL_shifted.mat`` (the file may not exist)."""
    return _cache_dir(cache_dir) / "mixoutALL_shifted.mat"


def download_uci_characters(cache_dir: str | Path | None = None, sha256: str | None = UCI_SHA256,
                            url: str = UCI_URL, force: bool = False, timeout: float = 60.0) -> Path:
    """Download the original UCI ``mixoutALL_shifted.mat`` once, into a cache, and return its path.

    The file is fetched to a temporary file, checked, and moved into place atomically; a cached file is
    checked again and reused. **Checks:** with ``sha256`` given, the file's SHA-256 must equal it. With
    ``sha256=None`` (the default: the checksum of the published file is not pinned, because it could not be
    verified when this was written) only its size (non-empty) and format are checked — it must read with
    :func:`read_uci_mat` — which catches truncated or wrong downloads but not a tampered file. Pass the
    checksum you trust to pin it.

    Args:
        cache_dir: where to keep it; default ``$SYSID_CACHE``, else ``$XDG_CACHE_HOME/sysid`` or
            ``~/.cache/sysid``.
        sha256: expected SHA-256 hex digest, or ``None`` (format only).
        url: where to fetch it (any URL ``urllib`` opens, e.g. a ``file://`` mirror).
        force: download again even if a cached copy exists.
        timeout: network timeout [s].

    Returns:
        Path of the cached file (read it with :func:`read_uci_mat`).

    Raises:
        DatasetError: the download fails, or the file fails its checks (a bad cached file is reported,
            not silently replaced, unless ``force``).
    """
    target = uci_cache_path(cache_dir)

    def verify(path: Path, what: str) -> None:
        if path.stat().st_size == 0:
            raise DatasetError(f"{what} {path} is empty")
        if sha256 is not None:
            got = _sha256(path)
            if got.lower() != sha256.lower():
                raise DatasetError(f"{what} {path} has SHA-256 {got}, expected {sha256}")
        read_uci_mat(path)  # format check; raises DatasetError

    if target.is_file() and not force:
        verify(target, "cached file")
        return target
    with atomic_path(target) as tmp:  # a temporary file beside the target, moved into place once verified
        try:
            with urllib.request.urlopen(url, timeout=timeout) as resp, open(tmp, "wb") as out:  # noqa: S310
                shutil.copyfileobj(resp, out)
        except (OSError, ValueError) as exc:
            raise DatasetError(f"cannot download {url}: {exc}") from None
        verify(tmp, "downloaded file")
    return target
