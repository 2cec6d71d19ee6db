"""Robots: URDF loading and exact rigid-body dynamics (Pinocchio). The ground layer of sysid."""

from sysid.robot.loading import check_inertia, load_robot, resolve_urdf, urdf_hash
from sysid.robot.registry import BUNDLED, EXAMPLE_ROBOT_DATA, robot_names
from sysid.robot.robot import Robot

__all__ = ["Robot", "load_robot", "resolve_urdf", "urdf_hash", "check_inertia", "robot_names", "BUNDLED",
           "EXAMPLE_ROBOT_DATA"]
