"""ROS bags and MCAP files with sensor_msgs/JointState, written here with rosbags' own writers (no network)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sysid.data import Dataset, SignalOptions, import_logs
from sysid.data.logs import read_joint_states
from sysid.errors import DatasetError

RATE = 100.0


def states(robot, n: int = 400):
    """Joint states of a smooth motion, ``(t, q, qd, tau)``, and the names in a shuffled (reversed) order."""
    t = np.arange(n) / RATE
    w = 2 * np.pi * np.array([0.4, 0.7])
    q = np.array([0.5, 0.3]) * np.sin(w * t[:, None])
    qd = np.array([0.5, 0.3]) * w * np.cos(w * t[:, None])
    qdd = -np.array([0.5, 0.3]) * w**2 * np.sin(w * t[:, None])
    return t, q, qd, robot.inverse_dynamics(q, qd, qdd)


def write_bag(path: Path, robot, kind: str = "ros2", storage: str = "sqlite3", msgtype: str = "joint_state",
              t0: int = 1_700_000_000, extra: bool = False, effort: bool = True, velocity_scale: float = 1.0,
              swap: tuple[int, ...] = ()):
    """Write ``states(robot)`` as a bag; the messages ``k`` in ``swap`` are received after message ``k + 1``."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE if kind == "ros2" else Stores.ROS1_NOETIC)
    JointState = store.types["sensor_msgs/msg/JointState"]
    Header = store.types["std_msgs/msg/Header"]
    String = store.types["std_msgs/msg/String"]
    t, q, qd, tau = states(robot)
    names = list(reversed(robot.joint_names))        # not the URDF's order: matched by name
    if extra:                                         # a gripper the URDF does not have
        names.append("gripper_finger_joint")
    def stamp(sec: float):
        s = int(np.floor(t0 + sec))
        ns = int(round((t0 + sec - s) * 1e9))
        return s, ns

    if kind == "ros2":
        from rosbags.rosbag2 import StoragePlugin, Writer
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        writer = Writer(path, version=9, storage_plugin=plugin)
        serialize = store.serialize_cdr
        Time = store.types["builtin_interfaces/msg/Time"]
        header = lambda k: Header(stamp=Time(sec=stamp(t[k])[0], nanosec=stamp(t[k])[1]), frame_id="")
    else:
        from rosbags.rosbag1 import Writer
        writer = Writer(path)
        serialize = store.serialize_ros1
        Time = store.types["builtin_interfaces/msg/Time"]
        header = lambda k: Header(seq=k, stamp=Time(sec=stamp(t[k])[0], nanosec=stamp(t[k])[1]), frame_id="")
    with writer:
        typ = "std_msgs/msg/String" if msgtype == "string" else "sensor_msgs/msg/JointState"
        conn = writer.add_connection("/joint_states" if msgtype != "string" else "/chatter", typ, typestore=store)
        order = list(range(len(t)))
        for k in swap:
            order[k], order[k + 1] = order[k + 1], order[k]
        for slot, k in enumerate(order):   # received at the slot's time, stamped with its own
            if msgtype == "string":
                msg = String(data="hello")
            else:
                pad = [0.01] if extra else []
                msg = JointState(header=header(k), name=names, position=np.r_[q[k, ::-1], pad],
                                 velocity=np.r_[velocity_scale * qd[k, ::-1], pad],
                                 effort=np.r_[tau[k, ::-1], pad] if effort else np.zeros(0))
            writer.write(conn, int((t0 + t[slot]) * 1e9), serialize(msg, typ))
    return t, q, qd, tau


@pytest.mark.parametrize("kind,storage", [("ros2", "sqlite3"), ("ros2", "mcap"), ("ros1", "")])
def test_joint_states_are_matched_by_name(reacher, tmp_path, kind, storage):
    path = tmp_path / ("run.bag" if kind == "ros1" else "run")
    t, q, qd, tau = write_bag(path, reacher, kind, storage)
    table = read_joint_states(path)
    np.testing.assert_allclose(table["t"], t, atol=1e-6)
    np.testing.assert_allclose(table[["q_joint1", "q_joint2"]], q)
    ds = import_logs(reacher, [path], options=SignalOptions(cutoff=10.0, tau_cutoff="same"))
    assert ds.kinds == ["run"] and ds.meta["source"] == "measured"
    assert ds.meta["info"]["0"]["t0"] == pytest.approx(1_700_000_000, abs=1e-3)
    inner = slice(30, -30)
    np.testing.assert_allclose(ds.q[inner], q[inner], atol=1e-4)
    np.testing.assert_allclose(ds.qd[inner], qd[inner], atol=1e-3)   # the recorded velocities
    np.testing.assert_allclose(ds.tau[inner], tau[inner], atol=1e-3)


def test_bare_mcap_file(reacher, tmp_path):
    write_bag(tmp_path / "bag", reacher, "ros2", "mcap")
    mcap = next((tmp_path / "bag").glob("*.mcap"))
    ds = import_logs(reacher, [mcap], options=SignalOptions(cutoff=10.0))
    assert len(ds) == 400


def test_bag_without_joint_states(reacher, tmp_path):
    write_bag(tmp_path / "chat", reacher, msgtype="string")
    with pytest.raises(DatasetError, match=r"no sensor_msgs/JointState messages.*'/chatter \(std_msgs/msg/String\)'"):
        import_logs(reacher, [tmp_path / "chat"])
    with pytest.raises(DatasetError, match="no sensor_msgs/JointState messages on topic '/js'"):
        write_bag(tmp_path / "b", reacher)
        import_logs(reacher, [tmp_path / "b"], topic="/js")


def test_bag_joint_names_must_match_the_urdf(cartpole, reacher, tmp_path):
    write_bag(tmp_path / "b", reacher)
    with pytest.raises(DatasetError, match=r"its JointState messages name the joints \['joint1', 'joint2'\], none of "
                                           r"the robot's joints \['slider', 'pole_hinge'\]"):
        import_logs(cartpole, [tmp_path / "b"])


def test_a_joint_the_urdf_lacks_is_left_out_and_efforts_are_needed(reacher, tmp_path):
    """A gripper on /joint_states beside the arm: its joint is left out (and recorded), not an error."""
    t, q, _, _ = write_bag(tmp_path / "g", reacher, extra=True)
    ds = import_logs(reacher, [tmp_path / "g"], options=SignalOptions(cutoff=10.0))
    assert ds.meta["info"]["0"]["ignored_joints"] == ["gripper_finger_joint"]
    np.testing.assert_allclose(ds.q[30:-30], q[30:-30], atol=1e-4)
    write_bag(tmp_path / "n", reacher, effort=False)
    with pytest.raises(DatasetError, match="its JointState messages carry no effort values"):
        import_logs(reacher, [tmp_path / "n"], options=SignalOptions(cutoff=10.0))


def test_cli_imports_a_bag(reacher, tmp_path):
    write_bag(tmp_path / "b", reacher)
    out = tmp_path / "d.parquet"
    r = subprocess.run([sys.executable, "-m", "sysid.cli", "import", "reacher", str(tmp_path / "b"), "--out", str(out),
                        "--cutoff", "10"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "cutoff" in r.stdout and Dataset.load(out, reacher).measured


def test_a_topic_for_a_csv_is_refused(reacher, tmp_path):
    import pandas as pd

    pd.DataFrame({"t": [0.0, 0.01, 0.02], "q_0": 0.0, "q_1": 0.0, "tau_0": 0.0, "tau_1": 0.0}).to_csv(
        tmp_path / "a.csv", index=False)
    with pytest.raises(DatasetError, match=r"a.csv: a topic \('/joint_states'\) applies to ROS bags and MCAP files"):
        import_logs(reacher, [tmp_path / "a.csv"], topic="/joint_states")


def test_a_bags_velocity_field_is_checked_against_its_positions(reacher, tmp_path):
    """A driver that fills ``velocity`` with zeros (or degrees/s) is refused, not imported as a robot at rest.

    ``recorded="ignore"`` imports it with velocities estimated from the positions.
    """
    t, q, qd, tau = write_bag(tmp_path / "good", reacher)
    good = import_logs(reacher, [tmp_path / "good"], options=SignalOptions(cutoff=5.0))
    assert max(good.meta["info"]["0"]["signals"]["derivatives"]["mismatch"]["qd"]) < 0.05
    for scale in (0.0, 180 / np.pi):
        path = tmp_path / f"scaled{scale:.0f}"
        write_bag(path, reacher, velocity_scale=scale)
        with pytest.raises(DatasetError, match=rf"{path.name}: the recorded velocities of joint 'joint\d' disagree"):
            import_logs(reacher, [path], options=SignalOptions(cutoff=5.0))
        ds = import_logs(reacher, [path], options=SignalOptions(cutoff=5.0, recorded="ignore"))
        inner = slice(20, -20)
        np.testing.assert_allclose(ds.qd[inner], qd[inner], atol=2e-3)


def test_messages_received_out_of_stamp_order_are_put_back_in_place(reacher, tmp_path):
    """Transport can deliver a message after a later-stamped one: the rows follow the stamps, and the import says so."""
    t, q, qd, tau = write_bag(tmp_path / "late", reacher, swap=(10, 50, 200))
    write_bag(tmp_path / "inorder", reacher)
    table = read_joint_states(tmp_path / "late")
    assert table.attrs["reordered"] == 3 and read_joint_states(tmp_path / "inorder").attrs["reordered"] == 0
    np.testing.assert_allclose(table["t"], t, atol=1e-6)
    np.testing.assert_allclose(table[["q_joint1", "q_joint2"]], q)
    ds = import_logs(reacher, [tmp_path / "late"], options=SignalOptions(cutoff=5.0))
    np.testing.assert_array_equal(ds.q, import_logs(reacher, [tmp_path / "inorder"],
                                                    options=SignalOptions(cutoff=5.0)).q)
    assert any("3 message(s) were received after one stamped later" in n for n in ds.meta["info"]["0"]["notes"])
