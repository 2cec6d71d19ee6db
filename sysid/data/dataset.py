"""The dataset format every generator writes and every identifier, the CLI and the notebooks read.

A :class:`Dataset` is a set of trajectories held as one pandas DataFrame, one row per sample::

    traj  kind  t  q_0 .. q_{nq-1}  qd_0 ..  qdd_0 ..  tau_0 .. tau_{nv-1}  u_0 .. u_{nu-1}

``traj`` (int) identifies a trajectory, ``kind`` (str) its type (a character letter, a cartpole task, ...),
``t`` is time [s] from the trajectory's start, ``tau`` the generalized forces (``tau = B u``) and ``u``
the actuator inputs. :attr:`Dataset.meta` holds the provenance: robot name, URDF hash, sizes, sample rate,
generator, seed, noise. Saved as Parquet with ``meta`` as JSON in the file's schema metadata.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sysid._io import atomic_path, json_default
from sysid.errors import DatasetError

__all__ = ["Dataset", "Trajectory", "FIELDS"]

#: the per-sample arrays and which size ("nq", "nv" or "nu") their last dimension has.
FIELDS = {"q": "nq", "qd": "nv", "qdd": "nv", "tau": "nv", "u": "nu"}
_META_KEY = b"sysid"
_FORMAT = 1
#: the fewest samples a trajectory may have: one time step, which the input-driven rollouts integrate over
#: and the finite-difference diagnostics differentiate across.
MIN_SAMPLES = 2


@dataclass
class Trajectory:
    """One trajectory, arrays of ``T`` samples.

    Attributes:
        kind: its type (``"a"``, ``"swingup"``, ...).
        t: ``(T,)`` time [s].
        q: ``(T, nq)`` positions [rad or m].
        qd: ``(T, nv)`` velocities.
        qdd: ``(T, nv)`` accelerations.
        tau: ``(T, nv)`` generalized forces [N m or N].
        u: ``(T, nu)`` actuator inputs.
        info: free per-trajectory facts (target, weights, ...), kept in the dataset's metadata.
    """

    kind: str
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    u: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t)


def _columns(prefix: str, n: int) -> list[str]:
    return [f"{prefix}_{i}" for i in range(n)]


class Dataset:
    """Trajectories of one robot: a DataFrame of samples plus provenance metadata.

    Args:
        frame: the samples (see the module docstring for the columns).
        meta: provenance; must hold ``robot``, ``nq``, ``nv``, ``nu``.

    Raises:
        DatasetError: missing columns, non-finite values, sizes that disagree with ``meta``, a trajectory
            of fewer than :data:`MIN_SAMPLES` samples, or times ``t`` not strictly increasing within a
            trajectory.
    """

    def __init__(self, frame: pd.DataFrame, meta: dict[str, Any]):
        self.meta = dict(meta)
        self.frame = frame.reset_index(drop=True)
        self._validate()

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_trajectories(cls, trajectories: Sequence[Trajectory], robot: Any, **meta: Any) -> Dataset:
        """Build a dataset from trajectories of ``robot`` (a :class:`sysid.Robot`).

        Keyword arguments go into :attr:`meta` (``rate``, ``generator``, ``seed``, ``noise``, ...).
        """
        from sysid.robot import urdf_hash

        if not trajectories:
            raise DatasetError("no trajectories to build a dataset from")
        sizes = {"nq": robot.nq, "nv": robot.nv, "nu": robot.nu}
        parts = []
        for k, tr in enumerate(trajectories):
            cols: dict[str, Any] = {"traj": np.full(len(tr), k, dtype=np.int64), "kind": [str(tr.kind)] * len(tr),
                                    "t": np.asarray(tr.t, dtype=float)}
            for name, size in FIELDS.items():
                arr = np.asarray(getattr(tr, name), dtype=float)
                if arr.shape != (len(tr), sizes[size]):
                    raise DatasetError(f"trajectory {k} ({tr.kind}): {name} has shape {arr.shape}, "
                                       f"expected ({len(tr)}, {sizes[size]})")
                cols.update(dict(zip(_columns(name, sizes[size]), arr.T)))
            parts.append(pd.DataFrame(cols))
        full = {"format": _FORMAT, "robot": robot.name, "urdf_hash": urdf_hash(robot.urdf_text),
                "joint_names": list(robot.joint_names), "actuated_joints": list(robot.actuated_joints), **sizes,
                "info": {str(k): tr.info for k, tr in enumerate(trajectories)}, **meta}
        return cls(pd.concat(parts, ignore_index=True), full)

    # ------------------------------------------------------------------ validation
    def _validate(self) -> None:
        for key in ("robot", "nq", "nv", "nu"):
            if key not in self.meta:
                raise DatasetError(f"dataset metadata lacks {key!r}")
        for key in ("nq", "nv", "nu"):
            if isinstance(self.meta[key], bool) or not isinstance(self.meta[key], int) or self.meta[key] < 0:
                raise DatasetError(f"dataset metadata {key!r} must be a non-negative integer, got {self.meta[key]!r}")
        needed = ["traj", "kind", "t"] + [c for n, s in FIELDS.items() for c in _columns(n, self.meta[s])]
        missing = [c for c in needed if c not in self.frame.columns]
        if missing:
            raise DatasetError(f"dataset lacks columns {missing[:6]}{' ...' if len(missing) > 6 else ''} "
                               f"(robot {self.meta['robot']!r}: nq={self.meta['nq']}, nv={self.meta['nv']}, "
                               f"nu={self.meta['nu']})")
        if len(self.frame) == 0:
            raise DatasetError("dataset is empty")
        numeric = self._numbers(needed[2:])
        if not np.all(np.isfinite(numeric)):
            bad = sorted({needed[2 + j] for j in np.nonzero(~np.isfinite(numeric))[1]})
            raise DatasetError(f"dataset has NaN or infinite values in columns {bad[:6]}")
        for j, col in enumerate(needed[2:]):
            if self.frame[col].dtype != np.float64:
                self.frame[col] = numeric[:, j]
        traj = self._numbers(["traj"])[:, 0]
        if not np.all(np.isfinite(traj) & (traj == np.round(traj)) & (np.abs(traj) < 2.0**53)):
            raise DatasetError("dataset column 'traj' must hold integer trajectory ids")
        self.frame["traj"] = traj.astype(np.int64)
        self.frame["kind"] = self.frame["kind"].astype(str)
        self._validate_times()

    def _numbers(self, columns: list[str]) -> np.ndarray:
        """``(N, len(columns))`` float values of ``columns``; a column holding non-numbers is a DatasetError."""
        try:
            return self.frame[columns].to_numpy(dtype=float)
        except (TypeError, ValueError, OverflowError):
            for col in columns:
                values = pd.to_numeric(self.frame[col], errors="coerce")
                bad = self.frame[col][values.isna() & self.frame[col].notna()]
                if len(bad):
                    raise DatasetError(f"dataset column {col!r} holds non-numbers, e.g. {bad.iloc[0]!r} "
                                       f"(row {bad.index[0]})") from None
            raise DatasetError(f"dataset columns {columns[:6]} do not convert to numbers") from None

    def _validate_times(self) -> None:
        """Each trajectory has at least :data:`MIN_SAMPLES` samples and strictly increasing times ``t``."""
        traj = self.frame["traj"].to_numpy()
        order = np.argsort(traj, kind="stable")  # each trajectory's samples together, in file order
        tr, t = traj[order], self.frame["t"].to_numpy(dtype=float)[order]
        starts = np.flatnonzero(np.r_[True, tr[1:] != tr[:-1]])
        counts = np.diff(np.r_[starts, len(tr)])
        short = np.flatnonzero(counts < MIN_SAMPLES)
        if len(short):
            raise DatasetError(f"trajectory {tr[starts[short[0]]]} has {counts[short[0]]} sample(s); each needs at "
                               f"least {MIN_SAMPLES} (a time step, for rollouts and finite differences)"
                               + (f"; {len(short)} trajectories are that short" if len(short) > 1 else ""))
        bad = np.flatnonzero((tr[1:] == tr[:-1]) & ~(np.diff(t) > 0)) + 1
        if len(bad):
            k = bad[0]
            start = starts[np.searchsorted(starts, k, side="right") - 1]
            raise DatasetError(f"trajectory {tr[k]}: time t is not strictly increasing at sample {k - start} "
                               f"(t = {t[k - 1]:.6g} then {t[k]:.6g} s)")

    def check_robot(self, robot: Any) -> None:
        """Raise :class:`DatasetError` unless this dataset was made for ``robot`` (name, sizes, URDF hash)."""
        from sysid.robot import urdf_hash

        mine = (self.meta["nq"], self.meta["nv"], self.meta["nu"])
        theirs = (robot.nq, robot.nv, robot.nu)
        if mine != theirs:
            raise DatasetError(f"dataset is for robot {self.meta['robot']!r} (nq, nv, nu = {mine}), "
                               f"not for {robot.name!r} {theirs}")
        actuated = self.meta.get("actuated_joints")
        if actuated is not None and list(actuated) != list(robot.actuated_joints):
            raise DatasetError(f"dataset's inputs u drive joints {actuated}, robot {robot.name!r} actuates "
                               f"{robot.actuated_joints}")
        h = self.meta.get("urdf_hash")
        if h is not None and h != urdf_hash(robot.urdf_text):
            raise DatasetError(f"dataset was made with another URDF of {self.meta['robot']!r} "
                               f"(hash {h}) than {robot.urdf_path}")

    # ------------------------------------------------------------------ arrays
    def array(self, name: str) -> np.ndarray:
        """One field over all samples: ``(N, size)`` for ``q, qd, qdd, tau, u``, ``(N,)`` for ``t``."""
        if name == "t":
            return self.frame["t"].to_numpy(dtype=float)
        if name not in FIELDS:
            raise DatasetError(f"unknown dataset field {name!r}; fields: t, {', '.join(FIELDS)}")
        return self.frame[_columns(name, self.meta[FIELDS[name]])].to_numpy(dtype=float)

    q = property(lambda self: self.array("q"), doc="``(N, nq)`` positions.")
    qd = property(lambda self: self.array("qd"), doc="``(N, nv)`` velocities.")
    qdd = property(lambda self: self.array("qdd"), doc="``(N, nv)`` accelerations.")
    tau = property(lambda self: self.array("tau"), doc="``(N, nv)`` generalized forces.")
    u = property(lambda self: self.array("u"), doc="``(N, nu)`` actuator inputs.")
    t = property(lambda self: self.array("t"), doc="``(N,)`` time [s].")
    traj = property(lambda self: self.frame["traj"].to_numpy(), doc="``(N,)`` trajectory id per sample.")

    def __len__(self) -> int:
        return len(self.frame)

    def __repr__(self) -> str:
        return (f"Dataset(robot={self.meta['robot']!r}, samples={len(self)}, trajectories={self.n_trajectories}, "
                f"kinds={self.kinds})")

    @property
    def kinds(self) -> list[str]:
        """The distinct kinds, in order of first appearance."""
        return list(dict.fromkeys(self.frame["kind"]))

    @property
    def trajectory_ids(self) -> list[int]:
        return list(dict.fromkeys(self.frame["traj"].tolist()))

    @property
    def n_trajectories(self) -> int:
        return int(self.frame["traj"].nunique())

    def trajectories(self) -> Iterator[Trajectory]:
        """Iterate over the trajectories, in order of first appearance."""
        info = self.meta.get("info", {})
        arrays = {name: self.array(name) for name in ("t", *FIELDS)}
        traj, kinds = self.frame["traj"].to_numpy(), self.frame["kind"].to_numpy()
        for tid in self.trajectory_ids:
            rows = np.flatnonzero(traj == tid)
            yield Trajectory(kind=str(kinds[rows[0]]), info=dict(info.get(str(tid), {})),
                             **{name: a[rows] for name, a in arrays.items()})

    # ------------------------------------------------------------------ selection
    def _subset(self, mask: np.ndarray, what: str) -> Dataset:
        if not mask.any():
            raise DatasetError(f"empty selection: {what} (dataset has kinds {self.kinds})")
        frame = self.frame[mask]
        meta = dict(self.meta)
        keep = {str(t) for t in frame["traj"].unique()}
        meta["info"] = {k: v for k, v in self.meta.get("info", {}).items() if k in keep}
        return Dataset(frame, meta)

    def select(self, kinds: Iterable[str] | None = None, trajectories: Iterable[int] | None = None) -> Dataset:
        """The trajectories of the given kinds and/or ids. Raises :class:`DatasetError` if none match."""
        mask = np.ones(len(self), dtype=bool)
        if kinds is not None:
            kinds = [str(k) for k in kinds]
            mask &= self.frame["kind"].isin(kinds).to_numpy()
        if trajectories is not None:
            mask &= self.frame["traj"].isin(list(trajectories)).to_numpy()
        return self._subset(mask, f"kinds={kinds}, trajectories={trajectories}")

    def exclude(self, kinds: Iterable[str]) -> Dataset:
        """All trajectories whose kind is not in ``kinds``."""
        kinds = [str(k) for k in kinds]
        return self._subset(~self.frame["kind"].isin(kinds).to_numpy(), f"all kinds but {kinds}")

    def sample_per_kind(self, n: int, seed: int = 0, kinds: Iterable[str] | None = None) -> Dataset:
        """``n`` trajectories drawn at random (without replacement) from each kind.

        Raises:
            DatasetError: a kind has fewer than ``n`` trajectories.
        """
        rng = np.random.default_rng(seed)
        chosen: list[int] = []
        groups = self.frame.groupby("kind", sort=False)["traj"].unique()
        for kind in (list(kinds) if kinds is not None else self.kinds):
            if kind not in groups.index:
                raise DatasetError(f"kind {kind!r} not in dataset (kinds: {self.kinds})")
            ids = np.sort(groups[kind])
            if len(ids) < n:
                raise DatasetError(f"kind {kind!r} has {len(ids)} trajectories, fewer than the {n} asked for")
            chosen.extend(rng.choice(ids, size=n, replace=False).tolist())
        return self.select(trajectories=chosen)

    def leave_one_kind_out(self, kind: str) -> tuple[Dataset, Dataset]:
        """``(train, test)``: every other kind, and ``kind`` alone."""
        return self.exclude([kind]), self.select(kinds=[kind])

    def split(self, test_fraction: float = 0.2, seed: int = 0) -> tuple[Dataset, Dataset]:
        """Random ``(train, test)`` split by whole trajectories, at least one in each part."""
        ids = np.array(self.trajectory_ids)
        if len(ids) < 2:
            raise DatasetError("need at least two trajectories to split into train and test")
        rng = np.random.default_rng(seed)
        n_test = min(len(ids) - 1, max(1, int(round(test_fraction * len(ids)))))
        test = rng.choice(ids, size=n_test, replace=False)
        return self.select(trajectories=np.setdiff1d(ids, test)), self.select(trajectories=test)

    @staticmethod
    def concat(datasets: Sequence[Dataset]) -> Dataset:
        """Join datasets of the same robot, renumbering trajectories."""
        if not datasets:
            raise DatasetError("nothing to concatenate")
        first = datasets[0]
        frames, info, offset = [], {}, 0
        for ds in datasets:
            if (ds.meta["robot"], ds.meta["nq"], ds.meta["nv"], ds.meta["nu"]) != \
                    (first.meta["robot"], first.meta["nq"], first.meta["nv"], first.meta["nu"]):
                raise DatasetError(f"cannot join datasets of {first.meta['robot']!r} and {ds.meta['robot']!r}")
            ids = {old: offset + i for i, old in enumerate(ds.trajectory_ids)}
            f = ds.frame.copy()
            f["traj"] = f["traj"].map(ids)
            frames.append(f)
            info.update({str(ids[int(k)]): v for k, v in ds.meta.get("info", {}).items() if int(k) in ids})
            offset += len(ids)
        return Dataset(pd.concat(frames, ignore_index=True), {**first.meta, "info": info})

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path, overwrite: bool = False) -> Path:
        """Write the dataset as Parquet (atomically), metadata inside the file.

        Raises:
            DatasetError: ``path`` exists and ``overwrite`` is false.
        """
        import pyarrow as pa
        import pyarrow.parquet as pq

        path = Path(path)
        if path.is_dir():
            raise DatasetError(f"{path} is a directory, not a dataset file")
        if path.exists() and not overwrite:
            raise DatasetError(f"{path} exists; refusing to overwrite it")
        table = pa.Table.from_pandas(self.frame, preserve_index=False)
        meta = dict(table.schema.metadata or {})
        meta[_META_KEY] = json.dumps(self.meta, default=json_default).encode()
        table = table.replace_schema_metadata(meta)
        with atomic_path(path) as tmp:
            pq.write_table(table, tmp)
        return path

    @classmethod
    def load(cls, path: str | Path, robot: Any = None) -> Dataset:
        """Read a dataset written by :meth:`save`; with ``robot``, check that it matches.

        Raises:
            DatasetError: missing file, not a sysid Parquet file, malformed content, or another robot's data.
        """
        import pyarrow.parquet as pq

        path = Path(path)
        if not path.is_file():
            raise DatasetError(f"dataset file not found: {path}")
        try:
            table = pq.read_table(path)
        except Exception as exc:  # pyarrow raises several types for corrupt files
            raise DatasetError(f"{path} is not a readable Parquet file: {str(exc).splitlines()[0]}") from None
        raw = (table.schema.metadata or {}).get(_META_KEY)
        if raw is None:
            raise DatasetError(f"{path} is a Parquet file but not a sysid dataset (no sysid metadata)")
        try:
            meta = json.loads(raw)
        except json.JSONDecodeError:
            raise DatasetError(f"{path}: its sysid metadata is not valid JSON") from None
        if not isinstance(meta, dict):
            raise DatasetError(f"{path}: its sysid metadata is not a JSON object")
        try:
            ds = cls(table.to_pandas(), meta)
        except DatasetError as exc:
            raise DatasetError(f"{path}: {exc}") from None
        if robot is not None:
            ds.check_robot(robot)
        return ds

