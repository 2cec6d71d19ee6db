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


def test_mimic_joint_refused_unless_locked():
    """The Panda's second finger mimics the first: its registry entry locks both fingers (a 7-joint arm).

    Unlocked, the mimic joint is refused rather than silently made independent.
    """
    panda = sysid.load_robot("panda")
    assert panda.nv == 7 and not any("finger" in j for j in panda.joint_names)
    path = sysid.robot.loading.resolve_urdf("panda")[1]
    with pytest.raises(RobotError, match="'panda_finger_joint2' mimics joint 'panda_finger_joint1'.*lock"):
        sysid.load_robot(path)
    assert sysid.load_robot(path, lock={"panda_finger_joint2": 0.0}).nv == 8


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
    with pytest.raises(RobotError, match=r"passive joint\(s\) \['elbow'\] \(--passive\) not in the robot's joints"):
        sysid.load_robot("double_pendulum", passive=["elbow"])


def test_an_unknown_passive_joint_in_the_urdf_names_the_file(tmp_path):
    text = (Path(sysid.__file__).resolve().parent.parent / "robots" / "cartpole.urdf").read_text()
    path = tmp_path / "ghost.urdf"
    path.write_text(text.replace('<passive joint="pole_hinge"/>', '<passive joint="ghost"/>'))
    with pytest.raises(RobotError, match=r"ghost.urdf: <passive joint=...> names \['ghost'\], not among"):
        sysid.load_robot(path)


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
        (lambda s: s.replace('value="0.0764525993883792"', 'value="abc"'), "malformed <mass value='abc'>"),
        (lambda s: s.replace("</robot>", ""), "malformed URDF XML"),
        (lambda s: s.replace('type="revolute"', 'type="floating"', 1), "fixed-base"),
    ],
)
def test_bad_urdfs_get_one_clear_error(tmp_path, edit, message):
    path = _write(tmp_path, edit(REACHER))
    with pytest.raises(RobotError, match=message) as info:
        sysid.load_robot(path)
    assert "\n" not in str(info.value)
    assert str(path) in str(info.value)                                 # the line names the file


CARTPOLE = (Path(__file__).resolve().parent.parent / "robots" / "cartpole.urdf").read_text()
_POLE_COM = '<origin xyz="0 0 0.5" rpy="0 0 0"/>'
_EXTRA_JOINT = ('<joint name="j4" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
                '<axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>')


@pytest.mark.parametrize(
    "edit, message",
    [
        # urdfdom drops these inertials with a printed warning: the pole would be massless, H singular
        (lambda s: s.replace(_POLE_COM, '<origin xyz="0 0 nan" rpy="0 0 0"/>'), "<origin xyz='0 0 nan'>"),
        (lambda s: s.replace(_POLE_COM, '<origin xyz="0 0 0.5" rpy="inf 0 0"/>'), "rpy='inf 0 0'"),
        (lambda s: s.replace('<mass value="0.2"/>', '<mass value="1e400"/>'), "too large"),
        (lambda s: s.replace('<mass value="0.2"/>', '<mass value="0.2 "/>'), "<mass value='0.2 '>"),
        (lambda s: s.replace('<mass value="0.2"/>', '<mass value="0_2"/>'), "<mass value='0_2'>"),
        (lambda s: s.replace('<mass value="0.2"/>', ''), "has no <mass"),
        (lambda s: s.replace('ixx="0.016666666666666666" ixy="0" ', 'ixx="0.016666666666666666" '),
         "lacks ixy"),
        # XML turns the tab into a space, urdfdom does not: its own error line is raised
        (lambda s: s.replace(_POLE_COM, '<origin xyz="0 0\t0.5" rpy="0 0 0"/>'), "Unable to parse component"),
        (lambda s: s.replace(_POLE_COM, '<origin xyz="0 0.5" rpy="0 0 0"/>'), "expected 3 decimal numbers"),
        # accepted by Pinocchio today, with wrong physics
        (lambda s: s.replace('<axis xyz="0 1 0"/>', '<axis xyz="0 0 0"/>'), "'pole_hinge' has a zero axis"),
        (lambda s: s.replace('lower="-3.0" upper="3.0"', 'lower="3.0" upper="-3.0"'),
         "'slider': limit lower=3 is greater than upper=-3"),
        (lambda s: s.replace('velocity="10.0"', 'velocity="-10.0"'), "limit velocity=-10 is negative"),
        (lambda s: s.replace('<mass value="0.2"/>', '<mass value="1e300"/>'), "implausibly large mass"),
        (lambda s: s.replace('<axis xyz="0 1 0"/>', '<axis xyz="0 1 0"/><mimic joint="slider"/>'),
         "joint 'pole_hinge' mimics joint 'slider'; mimic joints are not supported"),
        (lambda s: s.replace("</robot>", _EXTRA_JOINT.format(parent="cart", child="pole")),
         "link 'pole' has two parents: joints 'pole_hinge' and 'j4'"),
        (lambda s: s.replace("</robot>", _EXTRA_JOINT.format(parent="tip", child="rail")),
         "closed kinematic loop 'rail' -> 'cart' -> 'pole' -> 'tip' -> 'rail'"),
        (lambda s: s.replace('<link name="tip"/>', '<link name="tip"/><link name="tip"/>'),
         "two <link> elements are named 'tip'"),
        (lambda s: s.replace('name="pole_hinge" type', 'name="" type'), "a <joint> has no name"),
        (lambda s: s.replace('<link name="tip"/>', '<link name="tip"/><link name="stray"/>'),
         "2 separate trees"),
        (lambda s: s.replace('<parent link="pole"/>', '<parent link="nolink"/>'),
         "joint 'tip_joint' names parent link 'nolink', which is not defined"),
        (lambda s: s.replace('<axis xyz="0 1 0"/>', '<axis xyz="0 1 0"/><axis xyz="1 0 0"/>'),
         "has 2 <axis> elements"),
    ],
)
def test_what_urdfdom_and_pinocchio_let_through_is_refused(tmp_path, edit, message):
    text = edit(CARTPOLE)
    assert text != CARTPOLE
    with pytest.raises(RobotError, match=message) as info:
        sysid.load_robot(_write(tmp_path, text))
    assert "\n" not in str(info.value)


def test_a_non_unit_axis_is_normalized(tmp_path):
    robot = sysid.load_robot(_write(tmp_path, CARTPOLE.replace('<axis xyz="0 1 0"/>', '<axis xyz="0 5 0"/>')))
    q = np.array([0.3, 0.7])
    np.testing.assert_allclose(robot.mass_matrix(q), sysid.load_robot("cartpole").mass_matrix(q), rtol=1e-12)


def test_urdfdom_errors_are_not_ignored(tmp_path, monkeypatch):
    """An error urdfdom prints but then ignores is raised, with urdfdom's line.

    Here: an unparsable inertial the XML checks let pass, simulated by skipping them.
    """
    from sysid.robot import loading

    monkeypatch.setattr(loading, "_check_link", lambda path, link: None)
    with pytest.raises(RobotError, match="mass \\[abc\\] is not a float"):
        sysid.load_robot(_write(tmp_path, CARTPOLE.replace('<mass value="0.2"/>', '<mass value="abc"/>')))


def test_a_directory_is_not_called_missing(tmp_path):
    folder = tmp_path / "arm.urdf"
    folder.mkdir()
    for spec in (folder, tmp_path):
        with pytest.raises(RobotError, match="is a directory, not a URDF file"):
            sysid.load_robot(spec)


def test_massless_frames_are_fine(tmp_path):
    text = REACHER.replace('<link name="pen"/>',
                           '<link name="pen"><inertial><mass value="0"/>'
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


def test_a_joint_that_moves_no_mass_is_accepted():
    """A link whose mass sits on its joint's axis with no rotational inertia is a valid model.

    Like the TX40's CAD link 6: H(q) is singular along that joint, and identification (rotor inertia, friction) still
    applies.
    """
    from sysid.robot.registry import bundled_dir

    cart = (bundled_dir() / "cartpole.urdf").read_text()
    massless = cart.replace('<mass value="0.2"/>', '<mass value="0"/>').replace(
        'ixx="0.016666666666666666" ixy="0" ixz="0" iyy="0.016666666666666666" iyz="0" izz="1e-06"',
        'ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"')
    assert massless != cart
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "cartpole_massless_pole.urdf"
        path.write_text(massless)
        robot = sysid.load_robot(path)
    H = robot.mass_matrix(robot.neutral())
    assert np.linalg.eigvalsh(H)[0] == pytest.approx(0.0, abs=1e-12)
