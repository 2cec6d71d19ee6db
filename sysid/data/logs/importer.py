"""Measured logs to a :class:`~sysid.data.Dataset`: :func:`import_logs` reads, :func:`build_trajectory` computes.

Per trajectory (one log file, or one set of files that split a log by signal):

1. read the file(s) into one table (:func:`read_log`: the column mapping applied, the single-signal files of
   ``positions`` / ``torques`` / ``currents`` joined column-wise);
2. match the columns to the URDF's joints by name or index (:mod:`sysid.data.logs.columns`); positions of
   every joint and torques (or currents) of every actuated joint are required;
3. reject NaN/inf samples (naming the file and its own column, and the data row counted from 1), or drop
   those rows (``drop_nonfinite``);
4. motor side to joint side through the :class:`~sysid.data.logs.drive.Drive` (``q = S R^-1 theta - offsets``,
   ``tau = S R_tau k i``), before filtering: the map is linear and constant, so it commutes with the filter;
5. uniform time, cutoff, zero-phase filtering of ``q`` and ``tau`` alike, derivatives, decimation, rest
   (:func:`sysid.data.signals.process_signals`);
6. ``u = B^T tau`` (the actuated joints' torques; a passive joint's torque is 0 unless logged).

The dataset's ``meta["source"]`` is ``"measured"``, ``meta["drive"]`` the drive, ``meta["files"]`` the logs, and
each trajectory's ``info`` holds its files, its absolute start time ``t0`` and every signal-processing choice
(``info["signals"]``: rate, resampling, cutoff and its rule, filter, decimation, rest segments).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from sysid.data.dataset import Dataset, Trajectory
from sysid.data.logs.columns import (
    SIGNALS,
    check_target_joints,
    check_targets,
    find_signals,
    parse_columns,
    rename_columns,
    role_columns,
)
from sysid.data.logs.drive import Drive
from sysid.data.logs.tables import read_table
from sysid.errors import DatasetError

if TYPE_CHECKING:
    from sysid.robot import Robot

__all__ = ["SignalOptions", "read_log", "build_trajectory", "import_logs"]

#: the single-signal file roles of :func:`import_logs` and the column prefix each becomes.
ROLES = {"positions": "q", "torques": "tau", "currents": "i"}


@dataclass(frozen=True)
class SignalOptions:
    """How the importer turns samples into identification data (see :func:`sysid.data.signals.process_signals`).

    Attributes:
        rate: sample rate [Hz] of a log without a ``t`` column; with one, the uniform rate to resample to
            (``None``: the median stamp step's).
        cutoff: low-pass cutoff [Hz]; ``None``: chosen from the positions' spectrum.
        tau_cutoff: the torque's cutoff [Hz], ``"same"`` (the positions') or ``None`` (the signal
            processing's default).
        band: the excitation's known highest frequency [Hz] for the automatic cutoff, or ``None``.
        decimate: keep every ``decimate``-th sample after filtering.
        rest: ``"keep"`` or ``"trim"`` the segments at rest.
        drop_nonfinite: drop samples with NaN/inf values instead of refusing the log (the gaps they leave are
            interpolated across, within ``max_gap``).
        max_gap: the longest stamp step [s] interpolated across (``None``: 10 median steps; ``math.inf``: any).
        recorded: a log's own velocities / accelerations (``qd_*``, ``qdd_*``, a bag's ``velocity``):
            ``"check"`` them against the positions' derivatives and use them, or ``"ignore"`` them (both are
            then estimated from the positions).
    """

    rate: float | None = None
    cutoff: float | None = None
    tau_cutoff: float | str | None = None
    band: float | None = None
    decimate: int = 1
    rest: str = "keep"
    drop_nonfinite: bool = False
    max_gap: float | None = None
    recorded: str = "check"

    def __post_init__(self) -> None:
        """Refuse a bad ``rest``, ``decimate`` or ``recorded`` when the options are made, before any log is read.

        Raises:
            DatasetError: ``rest`` not ``"keep"`` / ``"trim"``, ``decimate`` not a positive integer, ``recorded``
                not ``"check"`` / ``"ignore"``.
        """
        from sysid.data.signals import check_recorded, check_rest_decimate

        check_rest_decimate(self.rest, self.decimate)
        check_recorded(self.recorded)


#: the share of a trajectory at rest above which the import notes it (a log of a robot that barely moves)
REST_NOTE = 0.9


def read_log(path: str | Path | None, *, columns: Mapping[str, str] | None = None, topic: str | None = None,
             roles: Mapping[str, str | Path] | None = None, n: int = 0) -> tuple[pd.DataFrame, str]:
    """One trajectory's table: ``path`` read and renamed, joined with its single-signal files.

    Args:
        path: the main log file (CSV, Parquet, ``.npz``, bag, MCAP), or ``None`` when ``roles`` give it all.
        columns: ``{convention name: log column}`` renames (applied to the main file).
        topic: the JointState topic of a bag.
        roles: ``{"positions" | "torques" | "currents": file}``: files holding one signal of every joint, as
            many columns as joints in joint order (a ``t`` column among them is kept as time).
        n: the number of joints (the column count of a single-signal file).

    Returns:
        ``(table, name)``, ``name`` the files for messages; ``table.attrs["t0"]`` is the absolute time [s] of
        ``t = 0`` when the file knows it (a bag's stamps), else 0; ``table.attrs["reordered"]`` the bag's messages
        put back in stamp order (:func:`~sysid.data.logs.bags.read_joint_states`); ``table.attrs["origin"]`` is
        ``{column: (file, column in that file)}``, for messages naming what the user wrote.

    Raises:
        DatasetError: unreadable files, a mapping naming absent columns, files of different lengths, or the
            same column from two files.
    """
    parts: list[pd.DataFrame] = []
    names: list[str] = []
    origin: dict[str, tuple[str, str]] = {}
    t0, reordered = 0.0, 0
    if path is not None:
        frame = read_table(path, topic)
        t0 = float(frame.attrs.get("t0", 0.0))
        reordered = int(frame.attrs.get("reordered", 0))
        renamed = rename_columns(frame, dict(columns or {}), str(path))
        parts.append(renamed)
        names.append(str(path))
        origin.update({str(new): (str(path), str(old)) for new, old in zip(renamed.columns, frame.columns)})
    for role, file in (roles or {}).items():
        if role not in ROLES:
            raise DatasetError(f"unknown signal file role {role!r}; roles: {list(ROLES)}")
        table = read_table(file)
        renamed = role_columns(table, ROLES[role], n, str(file))
        parts.append(renamed)
        names.append(str(file))
        for new, old in zip(renamed.columns, table.columns):
            origin.setdefault(str(new), (str(file), str(old)))
    if not parts:
        raise DatasetError("no log file given")
    name = " + ".join(names)
    lengths = {nm: len(p) for nm, p in zip(names, parts)}
    if len(set(lengths.values())) > 1:
        raise DatasetError(f"files of one trajectory have different numbers of rows: {lengths}")
    seen: dict[str, str] = {}
    for nm, p in zip(names, parts):
        for c in p.columns:
            if c in seen and c != "t":
                raise DatasetError(f"column {c!r} comes from both {seen[c]} and {nm}")
            seen.setdefault(c, nm)
    frame = parts[0]
    for p in parts[1:]:
        extra = p.drop(columns=[c for c in p.columns if c in frame.columns])
        frame = pd.concat([frame.reset_index(drop=True), extra.reset_index(drop=True)], axis=1)
    frame.attrs["t0"] = t0
    frame.attrs["reordered"] = reordered
    frame.attrs["origin"] = origin
    return frame, name


def _signal_of(column: Any) -> str:
    """A convention column's signal: ``"q_joint_3"`` -> ``"q"`` (what precedes the first ``_``)."""
    return str(column).partition("_")[0]


def _joint_of(column: Any) -> str:
    """A convention column's joint key: ``"q_joint_3"`` -> ``"joint_3"``.

    What follows the first ``_``, as :func:`~sysid.data.logs.columns.find_signals` reads it (``""`` without one).
    """
    return str(column).partition("_")[2]


def _named_like(frame: pd.DataFrame, words: Sequence[str]) -> list[str]:
    """The frame's columns whose names contain one of ``words`` (any case): candidates for a hint."""
    return [str(c) for c in frame.columns if any(w in str(c).lower() for w in words)]


def _complete(found: dict[str, dict[int, str]], robot: Robot) -> bool:
    """Whether ``found`` (:func:`find_signals`) gives every joint's position and every actuated one's torque."""
    joints = list(robot.joint_names)
    actuated = {joints.index(j) for j in robot.actuated_joints}
    return (set(found.get("q", {})) >= set(range(len(joints)))
            and any(actuated <= set(found.get(sig, {})) for sig in ("tau", "i")))


def _gather(frame: pd.DataFrame, robot: Robot,
            source: str) -> tuple[dict[str, np.ndarray | None], dict[str, dict[int, str]], list[str]]:
    """The log's per-joint signals as ``(T, nv)`` arrays in the robot's joint order (``None`` if absent).

    Returns ``(arrays, columns, ignored)``: ``columns`` is ``{signal: {joint index: frame column}}`` (and
    ``{"t": {0: "t"}}``), for messages; ``ignored`` the joints the robot does not have: a bag's, or a table's
    named joints (``q_gripper``) when the robot's own joints are all there without them.
    """
    joints = list(robot.joint_names)
    locked = set(robot.locked_joints())
    cols = [c for c in frame.columns if _joint_of(c) not in locked]
    ignored: list[str] = []
    if frame.attrs.get("from_joint_states"):   # a bag names its joints: the ones the URDF lacks (a gripper) are others'
        named = {_joint_of(c) for c in cols if str(c) != "t"}
        if not named & set(joints):
            raise DatasetError(f"{source}: its JointState messages name the joints {sorted(named)}, none of the "
                               f"robot's joints {joints}: another robot's log, or renamed joints?")
        ignored = sorted(named - set(joints))
        cols = [c for c in cols if _joint_of(c) not in ignored]
    else:   # a table's columns of a joint by a name the robot lacks (q_gripper) are another device's, if nothing is
        # missing without them; else they are the missing joints misnamed, and find_signals says so
        extra = sorted({key for c in cols if _signal_of(c) in SIGNALS
                        and (key := _joint_of(c)) and key not in joints and not key.isdecimal()})
        kept = [c for c in cols if _joint_of(c) not in extra]
        if extra and _complete(find_signals(kept, joints, source), robot):
            ignored, cols = extra, kept
    found = find_signals(cols, joints, source)
    if "tau" in found and "i" in found:
        raise DatasetError(f"{source} has both torque (tau_*) and current (i_*) columns; keep one")
    out: dict[str, np.ndarray | None] = {}
    for sig in ("q", "qd", "qdd", "tau", "i"):
        slot = found.get(sig)
        if not slot:
            out[sig] = None
            continue
        need = joints if sig in ("q", "qd", "qdd") else list(robot.actuated_joints)
        missing = [j for j in need if joints.index(j) not in slot]
        if missing:
            idx = [joints.index(j) for j in missing]
            raise DatasetError(f"{source} lacks column(s) for {sig} of joint(s) {missing} "
                               f"({', '.join(f'{sig}_{j} or {sig}_{k}' for j, k in zip(missing, idx))})")
        arr = np.zeros((len(frame), len(joints)))
        for j, c in slot.items():
            arr[:, j] = frame[c].to_numpy(dtype=float)
        out[sig] = arr
    if out["q"] is None:
        raise DatasetError(f"{source} has no position columns (q_<joint> or q_<index>; joints {joints})")
    if out["tau"] is None and out["i"] is None:
        if frame.attrs.get("from_joint_states"):
            raise DatasetError(f"{source}: its JointState messages carry no effort values: sysid needs the joints' "
                               "torques (effort), or motor currents in a separate file (--currents)")
        hint = _named_like(frame, ("effort", "torque", "current"))
        raise DatasetError(f"{source} has no torque (tau_<joint>) or current (i_<joint>) columns"
                           + (f"; map yours with --columns, e.g. tau_0={hint[0]}" if hint else ""))
    out["t"] = frame["t"].to_numpy(dtype=float) if "t" in frame.columns else None
    return out, {**found, "t": {0: "t"}}, ignored


def _where(frame: pd.DataFrame, column: str, what: str | None, source: str) -> str:
    """``"pos.csv column 'Joint_3' (q of joint 'joint_3')"``: a frame column as the user's file names it.

    ``what`` it holds follows in brackets, if given.
    """
    file, name = frame.attrs.get("origin", {}).get(column, (source, column))
    return f"{file} column {name!r}" + (f" ({what})" if what else "")


def _finite_rows(arrays: dict[str, np.ndarray | None], source: str, drop: bool,
                 where: Callable[[str, int], str] | None = None) -> dict[str, np.ndarray | None]:
    """Refuse (or with ``drop``, drop) the rows with a NaN/inf value.

    ``where(signal, joint index)`` names the offending column for the message (default ``<signal>_<index>``);
    rows are counted as in the file: data rows from 1, the header not counted.
    """
    used = {k: v for k, v in arrays.items() if v is not None}
    bad_rows = np.zeros(len(used["q"]), dtype=bool)
    first: tuple[int, str, int] | None = None
    for name, a in used.items():
        bad = ~np.isfinite(a) if a.ndim == 1 else ~np.all(np.isfinite(a), axis=1)
        if bad.any():
            row = int(np.argmax(bad))
            col = 0 if a.ndim == 1 else int(np.argmax(~np.isfinite(a[row])))
            if first is None or row < first[0]:
                first = (row, name, col)
        bad_rows |= bad
    if first is None:
        return arrays
    if not drop:
        row, name, col = first
        place = where(name, col) if where is not None else f"{source}: {name}" + ("" if name == "t" else f"_{col}")
        raise DatasetError(f"{place}: NaN or infinite value at data row {row + 1} (counted from 1, the header "
                           f"not counted; {int(bad_rows.sum())} row(s) in all); pass --drop-nonfinite "
                           "(SignalOptions(drop_nonfinite=True)) to drop them")
    if bad_rows.all():
        raise DatasetError(f"{source}: every row has a NaN or infinite value")
    return {k: None if v is None else v[~bad_rows] for k, v in arrays.items()}


def _through_drive(arrays: dict[str, np.ndarray | None], robot: Robot, drive: Drive | None,
                   source: str) -> dict[str, np.ndarray | None]:
    """Motor side to joint side on the drive's joints; currents to torques."""
    if arrays["i"] is not None and drive is None:
        raise DatasetError(f"{source} logs currents (i_*): give a drive file with their torque_constants")
    out = dict(arrays)
    if drive is None:
        return out
    missing = [j for j in drive.joints if j not in robot.joint_names]
    if missing:
        raise DatasetError(f"drive {drive.name or ''} names joint(s) {missing} not in the robot's joints "
                           f"{list(robot.joint_names)}")
    idx = [list(robot.joint_names).index(j) for j in drive.joints]
    for name in ("q", "qd", "qdd"):
        if out[name] is not None:
            a = out[name].copy()
            a[:, idx] = drive.joint_positions(a[:, idx]) if name == "q" else drive.joint_velocities(a[:, idx])
            out[name] = a
    torque = out.pop("i")
    if torque is not None:
        torque = torque.copy()
        torque[:, idx] = drive.motor_torques(torque[:, idx])
    else:
        torque = out["tau"].copy()
    torque[:, idx] = drive.joint_torques(torque[:, idx])
    out["tau"] = torque
    return out


def _to_configuration(robot: Robot, z: np.ndarray) -> np.ndarray:
    """Velocity-coordinate positions ``(T, nv)`` to configurations ``(T, nq)`` (continuous joints as cos, sin)."""
    if robot.nq == robot.nv:
        return z
    return robot.integrate(np.broadcast_to(robot.neutral(), (len(z), robot.nq)), z)   # from the zero configuration


def build_trajectory(frame: pd.DataFrame, robot: Robot, *, drive: Drive | None = None,
                     options: SignalOptions = SignalOptions(), kind: str = "log", source: str = "log") -> Trajectory:
    """One log table to one :class:`Trajectory` of ``robot`` (steps 2-6 of the module docstring).

    Args:
        frame: the samples, columns by the convention (see :mod:`sysid.data.logs.columns`).
        robot: the :class:`sysid.Robot` (possibly reduced with ``load_robot(..., lock=...)``).
        drive: the motor-to-joint transmission, or ``None`` for a joint-side log in SI units.
        options: rate, cutoff, decimation, rest, non-finite handling.
        kind: the trajectory's kind.
        source: the log's name, for messages and ``info["files"]``.

    Returns:
        The trajectory, ``t`` relative to the log's first stamp (from 0 unless rest was trimmed at the start);
        ``info = {"files", "t0", "signals", "beyond_limits", "ignored_joints", "notes"}`` (``t0``: the log's
        first stamp [s], so ``t0 + t`` is absolute; ``notes``: what the user should know, one sentence each).

    Raises:
        DatasetError: unmatched or missing columns, NaN/inf samples, no time column and no rate, currents
            without a drive, bad time stamps or a cutoff the rate cannot carry (from the signal processing).
    """
    from sysid.data.signals import process_signals

    dropped = []
    if options.recorded == "ignore":   # before anything reads them: partial or non-finite ones do not matter then
        recorded = [c for c in frame.columns if _signal_of(c) in ("qd", "qdd")]
        dropped = [sig for sig in ("qd", "qdd") if sig in {_signal_of(c) for c in recorded}]
        frame = frame.drop(columns=recorded)
    arrays, columns, ignored = _gather(frame, robot, source)
    if arrays["t"] is None:  # the stamps of a uniform log, before any row is dropped (a gap keeps its time)
        if options.rate is None:
            times = _named_like(frame, ("time", "stamp"))
            hint = f", or map your time column: --columns t={times[0]} (in seconds)" if times else ""
            raise DatasetError(f"{source} has no time column 't'; give the sample rate (--rate HZ; from Python "
                               f"SignalOptions(rate=HZ)){hint}")
        if not (np.isfinite(options.rate) and options.rate > 0):
            raise DatasetError(f"rate must be a positive number of Hz, got {options.rate!r}")
        arrays["t"] = np.arange(len(arrays["q"])) / float(options.rate)
    joints = list(robot.joint_names)
    motor_side = drive is not None and drive.side == "motor"

    def where(signal: str, j: int) -> str:
        column = columns.get(signal, {}).get(j, f"{signal}_{j}")
        if signal == "t":
            what = None
        elif motor_side:   # before the drive: motor j's signal, not yet joint j's
            what = f"motor-side {signal} of motor {j + 1}, before the drive"
        else:
            what = f"{signal} of joint {joints[j]!r}"
        return _where(frame, column, what, source)

    arrays = _finite_rows(arrays, source, options.drop_nonfinite, where)
    t = arrays.pop("t")
    notes = []
    if frame.attrs.get("reordered"):
        notes.append(f"{frame.attrs['reordered']} message(s) were received after one stamped later; put in the "
                     "order of their stamps")
    if drive is not None and arrays["i"] is None and np.any(drive.torque_constants != 1.0):
        notes.append("the log gives torques (tau_*), so the drive's torque_constants are not used; if these "
                     "columns are motor currents, name them i_* (--columns i_0=...)")
    arrays = _through_drive(arrays, robot, drive, source)
    try:
        res = process_signals(t, arrays["q"], arrays["tau"], qd=arrays["qd"], qdd=arrays["qdd"], rate=options.rate,
                              cutoff=options.cutoff, tau_cutoff=options.tau_cutoff,
                              band=options.band, decimate=options.decimate, rest=options.rest,
                              max_gap=options.max_gap, recorded=options.recorded, names=joints)
    except DatasetError as exc:
        raise DatasetError(f"{source}: {exc}") from None
    res.info["derivatives"]["ignored"] = dropped
    beyond = _check_limits(robot, res.q, source)
    rest = res.info["rest"]
    if rest["detected"] and rest["mode"] == "keep" and rest["samples"] >= REST_NOTE * len(res.t):
        why = "; a joint-side log read through a motor-side drive (its ratios divide the motion)?" if motor_side else ""
        notes.append(f"{rest['samples'] / len(res.t):.0%} of it is at rest (every joint slower than "
                     f"{rest['speed']:g} rad/s or m/s): little to identify from{why}")
    B = np.asarray(robot.actuation, dtype=float)
    info = {"files": source, "t0": float(frame.attrs.get("t0", 0.0)) + float(t[0]),
            "signals": res.info, "beyond_limits": beyond, "ignored_joints": ignored, "notes": notes}
    return Trajectory(kind=str(kind), t=res.t - t[0], q=_to_configuration(robot, res.q), qd=res.qd, qdd=res.qdd,
                      tau=res.tau, u=res.tau @ B, info=info)


def _check_limits(robot: Robot, q: np.ndarray, source: str) -> dict[str, float]:
    """``{joint: how far [rad or m] its positions go beyond the URDF's limits}`` for the joints that do.

    Raises:
        DatasetError: a joint beyond a limit by more than its whole range (``hi - lo``): not a calibration
            offset but a unit or a side (degrees, motor-side positions without a drive, a wrong offset).
    """
    if robot.nq != robot.nv:           # continuous joints: unwrapped angles have no limits to hold
        return {}
    lo, hi = (np.asarray(x, dtype=float) for x in robot.position_limits)
    out = {}
    for j, name in enumerate(robot.joint_names):
        if not (np.isfinite(lo[j]) and np.isfinite(hi[j]) and hi[j] > lo[j]):
            continue
        a, b = float(q[:, j].min()), float(q[:, j].max())
        over = max(lo[j] - a, b - hi[j], 0.0)
        if over > hi[j] - lo[j]:
            raise DatasetError(f"{source}: joint {name!r}'s positions span [{a:.4g}, {b:.4g}], far outside its URDF "
                               f"limits [{lo[j]:.4g}, {hi[j]:.4g}] (more than a whole range beyond): degrees instead "
                               "of radians? motor-side positions without their drive (--drive)? a wrong offset?")
        if over > 0:
            out[name] = over
    return out


def _sources(files: Sequence[str | Path], roles: Mapping[str, Sequence[str | Path]]) -> list[tuple[Any, dict]]:
    counts = {"FILE": len(files), **{f"--{r}": len(v) for r, v in roles.items() if v}}
    if not any(counts.values()):
        raise DatasetError("no log file given")
    n = max(counts.values())
    uneven = {k: c for k, c in counts.items() if c not in (0, n)}
    if uneven:
        raise DatasetError(f"one file of each kind per trajectory: got {counts}")
    return [(files[k] if files else None, {r: v[k] for r, v in roles.items() if v}) for k in range(n)]


def import_logs(robot: Robot, files: Sequence[str | Path] = (), *, positions: Sequence[str | Path] = (),
                torques: Sequence[str | Path] = (), currents: Sequence[str | Path] = (),
                labels: Sequence[str] | None = None, columns: str | Path | Mapping[str, str] | None = None,
                drive: Drive | str | Path | None = None, topic: str | None = None,
                options: SignalOptions = SignalOptions()) -> Dataset:
    """Import measured logs of ``robot`` as a dataset, one trajectory per file (or per set of files).

    Args:
        robot: the :class:`sysid.Robot` the logs were recorded on.
        files: log files (CSV, Parquet, ``.npz``, ROS bag, MCAP) with columns by the convention of
            :mod:`sysid.data.logs.columns` (after ``columns``).
        positions: single-signal position files (one column per joint, in joint order), the ``k``-th joined
            to the ``k``-th trajectory; e.g. the Stäubli TX40's ``pos_read_data.csv``.
        torques: single-signal torque files, likewise.
        currents: single-signal motor-current files, likewise; e.g. the TX40's ``curr_data.csv``.
        labels: the trajectories' kinds; default each first file's stem.
        columns: ``{convention name: log column}``, or its ``"t=stamp,q_0=pos1"`` / TOML-file form.
        drive: a :class:`Drive` or a drive TOML file, for motor-side logs, signs, offsets, current gains.
        topic: the JointState topic of bags.
        options: the signal processing's settings.

    Returns:
        The :class:`Dataset` with ``meta["source"] = "measured"``, ``meta["files"]``, ``meta["drive"]``,
        ``meta["rate"]`` (the final rate when all trajectories share it).

    Raises:
        DatasetError: any bad input (see :func:`read_log` and :func:`build_trajectory`), wrong label count.
    """
    locked = sorted(robot.locked_joints())
    if isinstance(drive, (str, Path)):
        drive = Drive.from_toml(drive, list(robot.joint_names), locked=locked)
    mapping = check_targets(columns) if isinstance(columns, Mapping) else parse_columns(columns)
    check_target_joints(mapping, list(robot.joint_names), locked)
    sources = _sources(list(files), {"positions": list(positions), "torques": list(torques),
                                     "currents": list(currents)})
    if labels is not None and len(labels) != len(sources):
        raise DatasetError(f"{len(labels)} label(s) for {len(sources)} trajectories")
    if labels is not None and not all(str(label).strip() for label in labels):
        raise DatasetError(f"a trajectory label is empty ({list(labels)}); a label is the trajectory's kind, which "
                           "the held-out split selects by name")
    trajectories = []
    for k, (path, roles) in enumerate(sources):
        frame, name = read_log(path, columns=mapping, topic=topic, roles=roles, n=robot.nv)
        first = Path(path if path is not None else next(iter(roles.values())))
        kind = labels[k] if labels is not None else first.stem
        trajectories.append(build_trajectory(frame, robot, drive=drive, options=options, kind=kind, source=name))
    rates = {tr.info["signals"]["rate"] for tr in trajectories}
    return Dataset.from_trajectories(
        trajectories, robot, source="measured", generator="import",
        rate=rates.pop() if len(rates) == 1 else None, files=[tr.info["files"] for tr in trajectories],
        drive=drive.to_meta() if drive is not None else None,
        signal_options={k: getattr(options, k) for k in SignalOptions.__dataclass_fields__})
