"""ROS bags and MCAP files: ``sensor_msgs/JointState`` messages as a table of samples.

Read with ``rosbags`` (no ROS install needed): ROS 1 ``.bag`` files, ROS 2 bag directories (``metadata.yaml``
with SQLite3 or MCAP storage) and bare ``.mcap`` / ``.db3`` files. Each message gives one row::

    t  q_<name> ...  qd_<name> ...  tau_<name> ...

named by the message's ``name`` field (joints are matched to the URDF by name, never by position), with
``t`` [s] the header stamp (the bag's receive time when the stamp is zero) from the first message, the rows
in stamp order (a message received after one stamped later, as transport reorders them, is put back in place).
``velocity`` and ``effort`` columns appear when messages fill them; a value some message lacks is NaN
(the importer names it, or drops the row with ``drop_nonfinite``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from sysid.errors import DatasetError

__all__ = ["read_joint_states", "is_bag"]

_JOINT_STATE = "sensor_msgs/msg/JointState"


def is_bag(path: Path) -> bool:
    """Whether ``path`` is a ROS bag or MCAP file (or a ROS 2 bag directory)."""
    return (path.is_dir() and (path / "metadata.yaml").is_file()) or path.suffix.lower() in (".bag", ".mcap", ".db3")


def read_joint_states(path: str | Path, topic: str | None = None) -> pd.DataFrame:
    """The ``sensor_msgs/JointState`` messages of a bag, one row per message.

    Args:
        path: the bag (file or ROS 2 directory).
        topic: the topic to read; needed only when several topics carry JointState messages.

    Returns:
        A DataFrame with ``t`` and ``q_``/``qd_``/``tau_`` columns named after the joints; ``attrs["t0"]`` is the
        absolute time of its first row [s], ``attrs["from_joint_states"]`` is ``True`` (the importer then leaves
        out the joints the robot does not have, e.g. a gripper's, instead of refusing them),
        ``attrs["reordered"]`` how many messages came after one stamped later (put in stamp order).

    Raises:
        DatasetError: unreadable bag, no JointState messages (or not on ``topic``), several candidate topics,
            or messages whose name and value lists disagree in length.
    """
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    if not path.exists():
        raise DatasetError(f"log file not found: {path}")
    rows: list[dict[str, float]] = []
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
            states = [c for c in reader.connections if c.msgtype == _JOINT_STATE]
            topics = sorted({c.topic for c in states})
            if topic is not None:
                states = [c for c in states if c.topic == topic]
            if not states:
                where = f" on topic {topic!r} (JointState topics: {topics})" if topic else ""
                all_topics = sorted({f"{c.topic} ({c.msgtype})" for c in reader.connections})
                raise DatasetError(f"{path} has no sensor_msgs/JointState messages{where}; its topics: {all_topics}")
            if len(topics) > 1 and topic is None:
                raise DatasetError(f"{path} has JointState messages on several topics {topics}; choose one")
            for conn, stamp_ns, raw in reader.messages(connections=states):
                rows.append(_row(reader.deserialize(raw, conn.msgtype), stamp_ns, path))
    except AnyReaderError as exc:
        raise DatasetError(f"cannot read bag {path}: {exc}") from None
    if not rows:
        raise DatasetError(f"{path} has a JointState topic but no messages on it")
    frame = pd.DataFrame(rows)
    t_read = frame["t"].to_numpy()
    late = int(np.count_nonzero(np.diff(t_read) < 0))   # received after a message stamped later
    if late:
        frame = frame.iloc[np.argsort(t_read, kind="stable")].reset_index(drop=True)
    t_abs = frame["t"].to_numpy()
    frame["t"] = t_abs - t_abs[0]
    frame = frame.dropna(axis=1, how="all")
    frame.attrs["t0"] = float(t_abs[0])
    frame.attrs["from_joint_states"] = True   # columns named by the messages' joint names
    frame.attrs["reordered"] = late
    return frame


def _row(msg: object, stamp_ns: int, path: Path) -> dict[str, float]:
    names = list(msg.name)
    stamp = msg.header.stamp
    t = stamp.sec + 1e-9 * stamp.nanosec if (stamp.sec or stamp.nanosec) else 1e-9 * stamp_ns
    row = {"t": float(t)}
    for field, prefix in (("position", "q"), ("velocity", "qd"), ("effort", "tau")):
        values = np.asarray(getattr(msg, field), dtype=float)
        if values.size == 0:
            continue
        if values.size != len(names):
            raise DatasetError(f"{path}: a JointState message has {len(names)} names but {values.size} {field} values")
        row.update({f"{prefix}_{n}": float(v) for n, v in zip(names, values)})
    return row
