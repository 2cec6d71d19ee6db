"""Load a robot by name or URDF path: :func:`load_robot`.

A URDF is read twice: once as XML by sysid, to check what Pinocchio would silently accept (malformed
XML, floating joints, physically invalid inertias, the ``<passive joint="..."/>`` declarations), and once
by Pinocchio, which builds the model.
"""

from __future__ import annotations

import hashlib
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pinocchio as pin

from sysid.errors import RobotError
from sysid.robot.registry import (BUNDLED, EXAMPLE_ROBOT_DATA, FLOATING_BASE, bundled_dir,
                                  example_robot_data_dir, robot_names)
from sysid.robot.reduce import reduce_robot
from sysid.robot.robot import Robot

__all__ = ["load_robot", "resolve_urdf", "urdf_hash", "check_inertia"]

_TOL = 1e-12


def urdf_hash(text: str) -> str:
    """SHA-256 of a URDF's text, the first 16 hex digits (stored in datasets)."""
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def resolve_urdf(spec: str | Path) -> tuple[str, Path]:
    """Turn a robot spec (bundled name, example-robot-data name, or URDF path) into ``(name, path)``.

    Raises:
        RobotError: unknown name, missing file, or a floating-base example-robot-data model.
    """
    text = str(spec)
    if text in BUNDLED:
        return text, bundled_dir() / BUNDLED[text].path
    if text in EXAMPLE_ROBOT_DATA:
        return text, example_robot_data_dir() / EXAMPLE_ROBOT_DATA[text].path
    if text in FLOATING_BASE:
        raise RobotError(f"robot {text!r} has a floating base; sysid supports fixed-base robots only")
    path = Path(text).expanduser()
    if path.suffix.lower() == ".urdf" or path.exists() or "/" in text:
        if not path.is_file():
            raise RobotError(f"URDF file not found: {path}")
        return path.stem, path
    raise RobotError(f"unknown robot {text!r}; known robots: {', '.join(robot_names())} (or give a .urdf path)")


def check_inertia(link: str, mass: float, inertia: np.ndarray) -> None:
    """Check one link's inertial parameters are physically valid.

    A massless frame (``m = 0`` with zero inertia) is fine. Otherwise ``m > 0`` and the rotational inertia
    about the centre of mass (symmetric, ``3 x 3`` [kg m^2]) must be positive semi-definite with principal
    moments satisfying the triangle inequality ``I_i + I_j >= I_k``.

    Raises:
        RobotError: naming the link and the violated condition.
    """
    if not np.isfinite(mass) or not np.all(np.isfinite(inertia)):
        raise RobotError(f"link {link!r} has a non-finite mass or inertia")
    if mass < 0:
        raise RobotError(f"link {link!r} has a negative mass ({mass:g} kg)")
    scale = max(np.abs(inertia).max(), 1e-300)
    if mass == 0:
        if np.abs(inertia).max() > 0:
            raise RobotError(f"link {link!r} has zero mass but a non-zero rotational inertia")
        return
    eig = np.linalg.eigvalsh(inertia)
    if eig[0] < -_TOL * scale:
        raise RobotError(f"link {link!r}: rotational inertia is not positive semi-definite "
                         f"(principal moments {np.array2string(eig, precision=4)} kg m^2)")
    if eig[0] + eig[1] < eig[2] - _TOL * scale:
        raise RobotError(f"link {link!r}: principal moments {np.array2string(eig, precision=4)} kg m^2 "
                         "violate the triangle inequality")


def _read_urdf(path: Path) -> tuple[str, ET.Element]:
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise RobotError(f"cannot read URDF {path}: {exc}") from None
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise RobotError(f"malformed URDF XML in {path}: {exc}") from None
    if root.tag != "robot":
        raise RobotError(f"{path} is not a URDF: its root element is <{root.tag}>, not <robot>")
    return text, root


def _validate(path: Path, root: ET.Element) -> list[str]:
    """Check the URDF's links and joints; return the joints declared passive."""
    for joint in root.iter("joint"):
        if joint.get("type") in ("floating", "planar"):
            raise RobotError(f"{path}: joint {joint.get('name')!r} is {joint.get('type')}; "
                             "sysid supports fixed-base robots with 1-DoF joints only")
    for link in root.iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        name = link.get("name", "?")
        mass_el, inertia_el = inertial.find("mass"), inertial.find("inertia")
        try:
            mass = float(mass_el.get("value")) if mass_el is not None else 0.0
            keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
            v = {k: float(inertia_el.get(k, 0.0)) if inertia_el is not None else 0.0 for k in keys}
        except (TypeError, ValueError):
            raise RobotError(f"{path}: link {name!r} has a malformed <mass> or <inertia> value") from None
        inertia = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]],
                            [v["ixz"], v["iyz"], v["izz"]]])
        check_inertia(name, mass, inertia)
    return [p.get("joint", "") for p in root.iter("passive")]


def load_robot(spec: str | Path, passive: Sequence[str] | None = None, name: str | None = None,
               lock: Mapping[str, float] | None = None) -> Robot:
    """Load a fixed-base robot.

    Args:
        spec: a bundled name (``"reacher"``, ``"cartpole"``), an example-robot-data name (see
            ``sysid.robot_names()``), or a path to a ``.urdf`` file.
        passive: joints without an actuator, added to those the URDF declares with
            ``<passive joint="..."/>``. ``load_robot("double_pendulum", passive=["joint2"])`` is an acrobot.
        name: the robot's name; by default the registry name or the URDF file's stem.
        lock: joints fixed at a position ``{joint: rad or m}`` (see :mod:`sysid.robot.reduce`), added to
            those the URDF declares with ``<locked joint="..." position="..."/>``.

    Returns:
        The :class:`Robot`, with actuation ``B`` selecting the actuated joints.

    Raises:
        RobotError: unknown name, missing file, malformed XML, floating base, invalid inertia, unknown
            passive joint, unknown or conflicting locked joint.
    """
    default_name, path = resolve_urdf(spec)
    text, root = _read_urdf(path)
    declared = _validate(path, root)
    try:
        model = pin.buildModelFromXML(text)
    except Exception as exc:  # Pinocchio raises plain RuntimeError/ValueError for bad URDFs
        raise RobotError(f"Pinocchio cannot build a model from {path}: {str(exc).splitlines()[0]}") from None
    model, text, locked = reduce_robot(model, text, lock)
    if model.nv == 0:
        raise RobotError(f"{path}: the robot has no moving joint")
    joint_names = list(model.names)[1:]
    if any(model.joints[i].nv != 1 for i in range(1, model.njoints)):
        raise RobotError(f"{path}: only 1-DoF joints (revolute, continuous, prismatic) are supported")
    passive_all = list(declared) + list(passive or [])
    unknown = [j for j in passive_all if j not in joint_names and j not in locked]
    if unknown:
        raise RobotError(f"passive joint(s) {unknown} not in the robot's joints {joint_names}")
    actuated = [j for j in joint_names if j not in passive_all]
    return Robot(model, name or default_name, path, text, actuated)
