"""Robot definitions as small data: the names :func:`sysid.load_robot` knows.

Bundled robots live in the top-level ``robots/`` folder (shipped in the wheel as ``sysid/_robots``).
Example-robot-data models are found under the installed ``cmeel.prefix/share/example-robot-data/robots``.
Only fixed-base models are listed; a floating-base one is named in :data:`FLOATING_BASE` so that
asking for it gives a clear error rather than a silently welded model.
"""

from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass
from pathlib import Path

__all__ = ["RobotEntry", "BUNDLED", "EXAMPLE_ROBOT_DATA", "FLOATING_BASE", "robot_names", "bundled_dir",
           "example_robot_data_dir"]


@dataclass(frozen=True)
class RobotEntry:
    """Where a named robot's URDF lies and what it is.

    Attributes:
        name: the name given to :func:`sysid.load_robot`.
        source: ``"bundled"`` or ``"example-robot-data"``.
        path: URDF path relative to the source's root folder.
        description: one line for ``sysid robots``.
        lock: joints held fixed by default, ``((joint, position [rad or m]), ...)`` (e.g. a gripper's fingers,
            which an arm's identification log does not record); a caller's ``lock`` adds to or overrides it.
    """

    name: str
    source: str
    path: str
    description: str
    lock: tuple[tuple[str, float], ...] = ()


BUNDLED = {
    e.name: e
    for e in (
        RobotEntry("reacher", "bundled", "reacher.urdf",
                   "planar two-link arm of the DeLaN character data (2 revolute, fully actuated)"),
        RobotEntry("cartpole", "bundled", "cartpole.urdf",
                   "cart on a rail with a passive pole (1 prismatic + 1 revolute, underactuated)"),
    )
}

EXAMPLE_ROBOT_DATA = {
    e.name: e
    for e in (
        RobotEntry("double_pendulum", "example-robot-data", "double_pendulum_description/urdf/double_pendulum.urdf",
                   "double pendulum (2 revolute)"),
        RobotEntry("double_pendulum_simple", "example-robot-data",
                   "double_pendulum_description/urdf/double_pendulum_simple.urdf",
                   "simple double pendulum (2 revolute)"),
        RobotEntry("double_pendulum_continuous", "example-robot-data",
                   "double_pendulum_description/urdf/double_pendulum_continuous.urdf",
                   "double pendulum with continuous joints (nq = 4, nv = 2)"),
        RobotEntry("asr_twodof", "example-robot-data", "asr_twodof_description/urdf/TwoDofs.urdf", "ASR two-DoF arm"),
        RobotEntry("finger_edu", "example-robot-data", "finger_edu_description/robots/finger_edu.urdf",
                   "TriFinger-edu finger (3 revolute)"),
        RobotEntry("ur3", "example-robot-data", "ur_description/urdf/ur3_robot.urdf",
                   "Universal Robots UR3 (6 revolute)"),
        RobotEntry("ur5", "example-robot-data", "ur_description/urdf/ur5_robot.urdf",
                   "Universal Robots UR5 (6 revolute)"),
        RobotEntry("ur10", "example-robot-data", "ur_description/urdf/ur10_robot.urdf",
                   "Universal Robots UR10 (6 revolute)"),
        RobotEntry("panda", "example-robot-data", "panda_description/urdf/panda.urdf",
                   "Franka Emika Panda arm (7 revolute; the 2 prismatic fingers locked at 0)",
                   lock=(("panda_finger_joint1", 0.0), ("panda_finger_joint2", 0.0))),
        RobotEntry("kinova", "example-robot-data", "kinova_description/robots/kinova.urdf", "Kinova arm"),
        RobotEntry("xarm7", "example-robot-data", "xarm_description/urdf/xarm7.urdf", "UFactory xArm7 (7 revolute)"),
        RobotEntry("z1", "example-robot-data", "z1_description/urdf/z1.urdf", "Unitree Z1 arm"),
        RobotEntry("so100", "example-robot-data", "so_arm_description/urdf/so100.urdf", "SO-100 arm"),
        RobotEntry("so101", "example-robot-data", "so_arm_description/urdf/so101.urdf", "SO-101 arm"),
    )
}

#: example-robot-data models with a floating base (legged robots, humanoids, drones): refused for now.
FLOATING_BASE = frozenset({
    "a1", "anymal", "anymal_c", "b1", "bolt", "cassie", "go1", "go2", "hyq", "icub", "laikago", "quadruped",
    "romeo", "simple_humanoid", "solo", "solo12", "talos", "hector", "iris", "g1", "alex", "tiago", "pr2",
})


def robot_names() -> list[str]:
    """All names :func:`sysid.load_robot` accepts, bundled first."""
    return list(BUNDLED) + list(EXAMPLE_ROBOT_DATA)


def bundled_dir() -> Path:
    """The folder of the bundled URDFs, from an installed wheel or from a source checkout."""
    here = Path(__file__).resolve().parent.parent  # sysid/
    for candidate in (here / "_robots", here.parent / "robots"):
        if (candidate / "reacher.urdf").is_file():
            return candidate
    raise FileNotFoundError(f"bundled robots not found next to {here}")  # a broken install, not user input


def example_robot_data_dir() -> Path:
    """The ``robots`` folder of the installed ``example-robot-data`` distribution."""
    dist = importlib.metadata.distribution("example-robot-data")
    return Path(dist.locate_file("cmeel.prefix/share/example-robot-data/robots"))
