"""Robots: URDF loading, exact rigid-body dynamics and its linear regression (Pinocchio). The ground layer.

* :mod:`~sysid.robot.robot` — :class:`Robot`: batched ``H``, ``C``, ``g``, inverse/forward dynamics, energies,
  the torque and energy regressors, ``q ⊕ v`` / ``q1 ⊖ q0`` and an RK4 step;
* :mod:`~sysid.robot.regression` — the regressor's column blocks, their stacking, base parameters by pivoted
  QR, ``compress`` and least squares (used by the linear identifiers and the excitation design);
* :mod:`~sysid.robot.drive_model` — :class:`DriveModel`: the drive columns (joint or motor-side friction, rotor
  inertia, torque offsets, a coupled transmission) that follow the inertial ones;
* :mod:`~sysid.robot.loading` — URDF → :class:`Robot` (:func:`load_robot`), checks of the inertias;
* :mod:`~sysid.robot.urdf_export` — the robot's URDF with other inertial parameters and joint friction
  (:func:`build_urdf`);
* :mod:`~sysid.robot.registry` — the names :func:`load_robot` knows, as small data;
* :mod:`~sysid.robot.symmetry` — the cyclic coordinates the dynamics cannot depend on (:func:`invariant_coordinates`).
"""

from sysid.robot.drive_model import DriveModel
from sysid.robot.loading import check_inertia, load_robot, resolve_urdf, urdf_hash
from sysid.robot.registry import BUNDLED, EXAMPLE_ROBOT_DATA, robot_names
from sysid.robot.robot import Robot
from sysid.robot.symmetry import invariant_coordinates
from sysid.robot.urdf_export import build_urdf

__all__ = ["Robot", "DriveModel", "load_robot", "resolve_urdf", "urdf_hash", "check_inertia", "robot_names", "BUNDLED",
           "EXAMPLE_ROBOT_DATA", "build_urdf", "invariant_coordinates"]
