"""Which log column is which signal: the column convention and explicit mappings.

Convention (names are case-sensitive)::

    t                 time [s] (optional: without it the importer needs a sample rate)
    q_<joint>         position of a joint [rad or m]       <joint>: a URDF joint name, or its index 0..nv-1
    qd_<joint>        velocity (optional: estimated from q when absent)
    qdd_<joint>       acceleration (optional)
    tau_<joint>       torque / force [N m or N] of a joint (motor side when the drive says so)
    i_<joint>         motor current [A], turned into torque by the drive's torque constants

Other columns are ignored; so are a named joint's (``q_gripper``) the robot lacks, when the robot's own joints
have all their columns (the import notes them; else they are refused as misnamed). An explicit mapping renames
log columns to the convention first, written ``TARGET=SOURCE`` on the command line (``--columns t=stamp,q_0=pos1``)
or as a TOML file (a TARGET that is no name of the convention, ``zz=t``, is refused naming it)::

    [columns]
    t = "stamp"
    q_joint1 = "pos1"
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import pandas as pd

from sysid.data.logs._toml import read_toml
from sysid.errors import DatasetError

__all__ = ["SIGNALS", "TARGETS", "parse_columns", "check_targets", "check_target_joints", "is_target",
           "rename_columns", "find_signals", "role_columns", "name_list"]

#: the per-joint signals of a log, by column prefix.
SIGNALS = ("q", "qd", "qdd", "tau", "i")
#: names a message lists in full; a longer list shows this many and says how many more there are.
LISTED = 24


def name_list(names: Sequence[object], limit: int = LISTED) -> str:
    """``"['a', 'b', 'c']"``, or with more than ``limit`` names the first ``limit`` and ``"... and 3 more"``."""
    names = [str(n) for n in names]
    if len(names) <= limit:
        return str(names)
    return f"{str(names[:limit])[:-1]}, ... and {len(names) - limit} more]"


#: what a mapping's target may be, for messages.
TARGETS = "t, " + ", ".join(f"{s}_<joint>" for s in SIGNALS) + " (<joint>: a URDF joint name or its index)"


def is_target(name: str) -> bool:
    """Whether ``name`` is a name of the convention: ``t`` or ``<signal>_<joint>`` (the joint not checked here)."""
    prefix, sep, key = str(name).partition("_")
    return name == "t" or (bool(sep) and prefix in SIGNALS and key != "")


def check_targets(mapping: Mapping[str, str], what: str = "column mapping") -> dict[str, str]:
    """``mapping`` as a dict, unless a target is no name of the convention (``zz=t``; :func:`is_target`).

    Raises:
        DatasetError: naming the first unknown target, its entry and the valid targets.
    """
    for target, source in mapping.items():
        if not is_target(target):
            raise DatasetError(f"{what}: unknown target {target!r} (in {target}={source}); targets: {TARGETS}")
    return dict(mapping)


def check_target_joints(mapping: Mapping[str, str], joints: Sequence[str], others: Iterable[str] = (),
                        what: str = "column mapping") -> None:
    """Refuse a mapping whose target names no joint (``q_elbow=pos2``; no ``elbow``), before any log is read.

    Args:
        mapping: ``{target: log column}``, targets already of the convention (:func:`check_targets`).
        joints: the robot's joint names (index = position in this list).
        others: further joint keys a log may name and the import drops (a URDF's locked joints).
        what: the mapping's name, for messages.

    Raises:
        DatasetError: naming the entries whose joint is unknown, and the robot's joints.
    """
    known = set(joints) | set(others)
    unknown = [f"{target}={source}" for target, source in mapping.items() if target != "t"
               and (key := str(target).partition("_")[2]) not in known
               and not (key.isdecimal() and int(key) < len(joints))]
    if unknown:
        raise DatasetError(f"{what}: {name_list(unknown)} name no joint of the robot; its joints: {list(joints)} "
                           f"(or indices 0..{len(joints) - 1})")


def parse_columns(spec: str | Path | None) -> dict[str, str]:
    """``{target: source}`` from ``"t=stamp,q_0=pos1"`` or from a TOML file's ``[columns]`` table.

    Raises:
        DatasetError: malformed items, an unreadable TOML file, non-string entries, a target named twice, or a
            target that is no name of the convention (``zz``; see :func:`check_targets`).
    """
    if spec is None or str(spec).strip() == "":
        return {}
    text = str(spec)
    if text.endswith(".toml"):
        path = Path(text)
        table = read_toml(path, DatasetError, "column mapping")
        table = table.get("columns", table)
        if not isinstance(table, dict) or not all(isinstance(v, str) for v in table.values()):
            raise DatasetError(f"column mapping {path}: every entry must be TARGET = \"log column\"")
        return check_targets(table, f"column mapping {path}")
    out = {}
    for item in text.split(","):
        target, sep, source = item.partition("=")
        if not sep or not target.strip() or not source.strip():
            raise DatasetError(f"--columns item {item!r}: expected TARGET=SOURCE, e.g. q_0=pos1")
        if target.strip() in out:
            raise DatasetError(f"--columns names target {target.strip()!r} twice ({text})")
        out[target.strip()] = source.strip()
    return check_targets(out, "--columns")


def rename_columns(frame: pd.DataFrame, mapping: dict[str, str], source: str) -> pd.DataFrame:
    """``frame`` with its columns renamed by ``{target: source}``.

    Raises:
        DatasetError: a mapped source column is absent from the log, or mapped to two targets (a renaming gives
            one column one name; the other target would silently be missing).
    """
    targets: dict[str, list[str]] = {}
    for t, s in mapping.items():
        targets.setdefault(s, []).append(t)
    twice = {s: ts for s, ts in targets.items() if len(ts) > 1}
    if twice:
        s, ts = next(iter(twice.items()))
        raise DatasetError(f"{source}: the column mapping maps log column {s!r} to {' and '.join(map(repr, ts))}; "
                           "each log column can take one target")
    missing = [s for s in mapping.values() if s not in frame.columns]
    if missing:
        raise DatasetError(f"{source}: the column mapping names column(s) {missing} the log lacks "
                           f"(its columns: {name_list(frame.columns)})")
    return frame.rename(columns={s: t for t, s in mapping.items()})


def role_columns(frame: pd.DataFrame, role: str, n: int, source: str) -> pd.DataFrame:
    """A file holding one signal only (``--currents FILE``): its columns become the role's.

    Its columns but ``t``, in order, become ``<role>_0 .. <role>_{n-1}``.

    Raises:
        DatasetError: the file does not have ``n`` such columns.
    """
    cols = [c for c in frame.columns if c != "t"]
    if len(cols) != n:
        raise DatasetError(f"{source}: {len(cols)} columns {name_list(cols)}, expected {n} "
                           f"({role} of each joint, in order)")
    renamed = frame.rename(columns={c: f"{role}_{j}" for j, c in enumerate(cols)})
    return renamed


def find_signals(columns: Sequence[str], joints: Sequence[str], source: str) -> dict[str, dict[int, str]]:
    """Match the convention's columns to joints.

    Args:
        columns: the log's column names.
        joints: the robot's joint names (index = position in this list).
        source: the log's name, for messages.

    Returns:
        ``{signal: {joint index: column}}`` for the signals present.

    Raises:
        DatasetError: a column names no joint of the robot (naming it and the robot's joints), or two columns
            give the same signal of one joint.
    """
    found: dict[str, dict[int, str]] = {}
    unknown: list[str] = []
    for col in columns:
        prefix, sep, key = str(col).partition("_")
        if not sep or prefix not in SIGNALS:
            continue
        if key in joints:
            j = list(joints).index(key)
        elif key.isdecimal() and int(key) < len(joints):
            j = int(key)
        else:
            unknown.append(str(col))
            continue
        slot = found.setdefault(prefix, {})
        if j in slot:
            raise DatasetError(f"{source}: columns {slot[j]!r} and {col!r} both give {prefix} of joint {joints[j]!r}")
        slot[j] = str(col)
    if unknown:
        raise DatasetError(f"{source}: column(s) {name_list(unknown)} name no joint of the robot; "
                           f"its joints: {list(joints)} (or indices 0..{len(joints) - 1})")
    return found
