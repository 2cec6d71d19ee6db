"""Loading robots: names, paths, actuation, and one clear error for each kind of bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import sysid
from sysid.errors import RobotError
from sysid.robot import BUNDLED, EXAMPLE_ROBOT_DATA

REACHER = (Path(__file__).resolve().parent.parent / "robots" / "reacher.urdf").read_text()


def test_every_listed_robot_loads():
    assert {"reacher", "cartpole", "double_pendulum", "ur5", "panda"} <= set(sysid.robot_names())
    for name in sysid.robot_names():
        robot = sysid.load_robot(name)
        assert robot.nv >= 1 and robot.actuation.shape == (robot.nv, robot.nu)


def test_attributes_of_bundled_robots(reacher, cartpole):
    assert (reacher.nq, reacher.nv, reacher.nu) == (2, 2, 2)
    np.testing.assert_array_equal(reacher.actuation, np.eye(2))
    assert (cartpole.nq, cartpole.nv, cartpole.nu) == (2, 2, 1)
    np.testing.assert_array_equal(cartpole.actuation, [[1.0], [0.0]])
    assert cartpole.passive_joints == ["pole_hinge"]
    assert cartpole.effort_limits[0] == 20.0 and cartpole.effort_limits[1] == 0.0
    lo, hi = reacher.position_limits
    assert np.all(lo < hi) and np.all(reacher.velocity_limits > 0)


def test_passive_joint_by_caller_makes_an_acrobot():
    acrobot = sysid.load_robot("double_pendulum", passive=["joint1"])
    np.testing.assert_array_equal(acrobot.actuation, [[0.0], [1.0]])
    with pytest.raises(RobotError, match="not in the robot's joints"):
        sysid.load_robot("double_pendulum", passive=["elbow"])


def test_path_spec_and_bundled_files_exist(tmp_path):
    path = tmp_path / "arm.urdf"
    path.write_text(REACHER)
    robot = sysid.load_robot(path)
    assert robot.name == "arm" and robot.nv == 2
    assert all(sysid.robot.registry.bundled_dir().joinpath(e.path).is_file() for e in BUNDLED.values())
    assert all(sysid.robot.registry.example_robot_data_dir().joinpath(e.path).is_file()
               for e in EXAMPLE_ROBOT_DATA.values())


def _write(tmp_path, text, name="bad.urdf"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda s: s.replace('value="0.0764525993883792"', 'value="-1.0"'), "negative mass"),
        (lambda s: s.replace('iyy="0.21180418577981652" iyz="0" izz="0.21180418577981652"',
                             'iyy="-0.2" iyz="0" izz="0.2"'), "not positive semi-definite"),
        (lambda s: s.replace('iyy="0.21180418577981652" iyz="0" izz="0.21180418577981652"',
                             'iyy="0.01" iyz="0" izz="0.5"'), "triangle inequality"),
        (lambda s: s.replace('value="0.0764525993883792"', 'value="abc"'), "malformed <mass>"),
        (lambda s: s.replace("</robot>", ""), "malformed URDF XML"),
        (lambda s: s.replace('type="revolute"', 'type="floating"', 1), "fixed-base"),
    ],
)
def test_bad_urdfs_get_one_clear_error(tmp_path, edit, message):
    with pytest.raises(RobotError, match=message) as info:
        sysid.load_robot(_write(tmp_path, edit(REACHER)))
    assert "\n" not in str(info.value)


def test_massless_frames_are_fine(tmp_path):
    text = REACHER.replace('<link name="pen"/>', '<link name="pen"><inertial><mass value="0"/>'
                                                 '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>')
    assert sysid.load_robot(_write(tmp_path, text)).nv == 2


def test_unknown_name_missing_file_and_floating_base(tmp_path):
    with pytest.raises(RobotError, match="unknown robot 'nosuchbot'"):
        sysid.load_robot("nosuchbot")
    with pytest.raises(RobotError, match="not found"):
        sysid.load_robot(tmp_path / "missing.urdf")
    with pytest.raises(RobotError, match="floating base"):
        sysid.load_robot("solo12")
    with pytest.raises(RobotError, match="not a URDF"):
        sysid.load_robot(_write(tmp_path, "<sdf/>"))
