r"""A robot's URDF with other inertial parameters and joint friction: :func:`build_urdf` (pure, text in, text out).

**Inertials.** sysid's standard parameters of a body (:attr:`sysid.Robot.parameters`, Pinocchio's order
``[m, hx, hy, hz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]``) are taken about the origin of the moving joint's frame and
expressed in it; in a URDF that frame *is* the joint's child link frame (a link's frame is where its parent
joint puts it). A URDF ``<inertial>`` holds the mass ``m``, the centre of mass ``c`` (its ``<origin xyz>``) and
the rotational inertia about ``c`` in the axes of ``<origin rpy>``. :func:`build_urdf` writes, per moving joint,

.. math::

    c = h / m, \qquad I_c = \bar I - m\,(\lVert c\rVert^2 1_3 - c c^\top)
    \qquad (\text{``origin rpy="0 0 0"'': } I_c \text{ in the link frame})

into the child link's ``<inertial>`` (added when the link has none). Pinocchio merges the bodies a moving
joint carries through fixed joints (and through joints sysid locks, :mod:`sysid.robot.reduce`) into that
joint's body: the parameters of a body are the *composite*. The composite is written onto the moving joint's
child link, and the ``<inertial>`` of every link rigidly attached below it is removed (a comment says where
it went), so that reading the URDF again gives the same bodies; links rigidly attached to the base keep theirs
(they do not move and are not identified).

**Locked joints** become ``fixed`` joints at their lock positions (``<origin>`` moved by the joint's motion at
the locked position, ``<axis>``, ``<limit>``, ``<dynamics>`` ... dropped, the ``<locked>`` declarations removed),
so that readers other than sysid (simulators) see the same moving joints.

**Joint dynamics.** ``damping`` (viscous, ``tau = -d qd`` [N m s/rad or N s/m]) and ``friction`` (Coulomb
[N m or N]) go into each moving joint's ``<dynamics damping=".." friction="..">``; ``None`` leaves the
attribute as the URDF had it. URDF cannot say how the Coulomb term is smoothed, nor rotor inertia, torque
offsets or the friction of a motor that turns several joints: those belong in a sidecar
(:mod:`sysid.identifiers.export`, which decides what goes where).

Everything else of the URDF (visuals, collisions, limits, transmissions, comments, sysid's ``<passive>``
elements) is left as it was. A moving body with (almost) no mass is refused (:data:`MIN_MASS`): a URDF could
hold ``m = 0``, but a simulator cannot move such a link (MuJoCo refuses it) and writing a made-up mass would
change the model; a body that is not physically valid is refused by :func:`sysid.robot.check_inertia`.
"""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from sysid.errors import RobotError, ShapeError
from sysid.robot.loading import check_inertia
from sysid.robot.reduce import declared_locks, reduce_robot
from sysid.robot.robot import body_inertial

if TYPE_CHECKING:
    from sysid.robot.robot import Robot

__all__ = ["MIN_MASS", "body_inertial", "build_urdf", "urdf_parameters", "urdf_joint_dynamics"]

#: the smallest mass [kg] of a moving body :func:`build_urdf` writes; below it the body counts as massless.
MIN_MASS = 1e-12

_DROP_WHEN_FIXED = ("axis", "limit", "dynamics", "mimic", "safety_controller", "calibration")


def _fmt(x: float) -> str:
    return repr(float(x))  # shortest text that reads back as the same double


def _vec(v: np.ndarray) -> str:
    return " ".join(_fmt(x) for x in v)


def _parse(text: str) -> ET.Element:
    for _, (prefix, uri) in ET.iterparse(io.StringIO(text), events=("start-ns",)):
        if prefix:
            ET.register_namespace(prefix, uri)  # keep e.g. xacro: prefixes as written
    return ET.fromstring(text, parser=ET.XMLParser(target=ET.TreeBuilder(insert_comments=True)))


def _joints(root: ET.Element) -> dict[str, ET.Element]:
    """The URDF's kinematic joints by name (not the ``<joint>`` references inside ``<transmission>``)."""
    return {j.get("name"): j for j in root.iter("joint") if j.find("child") is not None}


def _per_joint(values: np.ndarray | None, robot: Robot, what: str) -> np.ndarray | None:
    if values is None:
        return None
    arr = np.asarray(values, dtype=float)
    if arr.shape != (robot.nv,):
        raise ShapeError(f"{what} must have shape ({robot.nv},) (one value per joint), got {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        bad = [j for j, x in zip(robot.joint_names, arr) if not (np.isfinite(x) and x >= 0)]
        raise RobotError(f"{what} must be finite and >= 0 to go into a URDF; joints {bad} are not")
    return arr


def _origin(joint: ET.Element) -> pin.SE3:
    el = joint.find("origin")
    xyz = np.fromstring(el.get("xyz", "0 0 0"), sep=" ") if el is not None else np.zeros(3)
    rpy = np.fromstring(el.get("rpy", "0 0 0"), sep=" ") if el is not None else np.zeros(3)
    if xyz.shape != (3,) or rpy.shape != (3,):
        raise RobotError(f"joint {joint.get('name')!r} has a malformed <origin>")
    return pin.SE3(pin.rpy.rpyToMatrix(*rpy), xyz)


def _fix_joint(joint: ET.Element, position: float) -> None:
    """Turn a locked 1-DoF joint into a fixed one at ``position`` [rad or m] (same child placement)."""
    axis_el = joint.find("axis")
    axis = np.fromstring(axis_el.get("xyz", "1 0 0"), sep=" ") if axis_el is not None else np.array([1.0, 0, 0])
    axis = axis / np.linalg.norm(axis)
    if joint.get("type") == "prismatic":
        motion = pin.SE3(np.eye(3), position * axis)
    else:
        motion = pin.SE3(pin.AngleAxis(position, axis).matrix(), np.zeros(3))
    placement = _origin(joint) * motion
    for tag in _DROP_WHEN_FIXED:
        for el in joint.findall(tag):
            joint.remove(el)
    origin = joint.find("origin")
    if origin is None:
        origin = ET.SubElement(joint, "origin")
    origin.set("xyz", _vec(placement.translation))
    origin.set("rpy", _vec(pin.rpy.matrixToRpy(placement.rotation)))
    joint.set("type", "fixed")


def _set_inertial(link: ET.Element, m: float, c: np.ndarray, I: np.ndarray) -> None:
    inertial = link.find("inertial")
    if inertial is None:
        inertial = ET.Element("inertial")
        link.insert(0, inertial)
    for child in list(inertial):
        inertial.remove(child)
    ET.SubElement(inertial, "origin", xyz=_vec(c), rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=_fmt(m))
    ET.SubElement(inertial, "inertia", ixx=_fmt(I[0, 0]), ixy=_fmt(I[0, 1]), ixz=_fmt(I[0, 2]),
                  iyy=_fmt(I[1, 1]), iyz=_fmt(I[1, 2]), izz=_fmt(I[2, 2]))


def build_urdf(robot: Robot, parameters: np.ndarray, damping: np.ndarray | None = None,
               friction: np.ndarray | None = None, comment: str | None = None) -> str:
    """The robot's URDF text with other inertial parameters and joint friction (see the module docstring).

    Args:
        robot: the :class:`sysid.Robot` (its :attr:`~sysid.Robot.urdf_text` is the starting point).
        parameters: ``(10 nbodies,)`` standard parameters, ordered as :attr:`sysid.Robot.parameters`.
        damping: ``(nv,)`` viscous friction per joint [N m s/rad or N s/m], ``>= 0``, or ``None``.
        friction: ``(nv,)`` Coulomb friction per joint [N m or N], ``>= 0``, or ``None``.
        comment: a line put as an XML comment at the top of ``<robot>``.

    Returns:
        The URDF text (with an XML declaration).

    Raises:
        ShapeError: arrays of the wrong shape or non-finite parameters.
        RobotError: a body that is massless (``m < MIN_MASS``) or physically invalid, negative friction,
            a moving joint missing from the URDF.
    """
    theta = np.asarray(parameters, dtype=float)
    if theta.shape != (10 * robot.nbodies,):
        raise ShapeError(f"parameters must have shape ({10 * robot.nbodies},), got {theta.shape}")
    if not np.all(np.isfinite(theta)):
        raise ShapeError("parameters contain NaN or infinite values")
    damping = _per_joint(damping, robot, "damping (viscous friction)")
    friction = _per_joint(friction, robot, "friction (Coulomb)")
    root = _parse(robot.urdf_text)
    joints = _joints(root)
    links = {link.get("name"): link for link in root.iter("link")}
    children: dict[str, list[ET.Element]] = {}
    for j in joints.values():
        if j.find("parent") is not None:
            children.setdefault(j.find("parent").get("link"), []).append(j)
    moving = set(robot.joint_names)
    missing = [name for name in robot.joint_names if name not in joints]
    if missing:
        raise RobotError(f"the robot's URDF has no joint(s) {missing}")

    for k, (name, (m, c, I)) in enumerate(zip(robot.joint_names, robot.body_inertials(theta))):
        joint = joints[name]
        child = joint.find("child").get("link")
        if m < MIN_MASS:
            raise RobotError(f"the body of joint {name!r} (link {child!r}) has mass {m:.3g} kg: a moving link "
                             f"without a positive mass (>= {MIN_MASS:g} kg) cannot be simulated, so no URDF is written")
        check_inertia(child, m, I)
        _set_inertial(links[child], m, c, I)
        stack = list(children.get(child, []))  # links rigidly attached below: their mass is in the composite
        while stack:
            below = stack.pop()
            if below.get("name") in moving:
                continue
            link = links.get(below.find("child").get("link"))
            if link is None:
                continue
            for inertial in link.findall("inertial"):
                link.remove(inertial)
                link.insert(0, ET.Comment(f" inertial merged into link {child!r} by sysid export "))
            stack.extend(children.get(link.get("name"), []))
        for value, attr in ((damping, "damping"), (friction, "friction")):
            if value is None:
                continue
            dyn = joint.find("dynamics")
            if dyn is None:
                dyn = ET.SubElement(joint, "dynamics")
            dyn.set(attr, _fmt(value[k]))

    for name, position in declared_locks(root).items():
        if name in joints:
            _fix_joint(joints[name], position)
    for parent in list(root.iter()):
        for el in parent.findall("locked"):
            parent.remove(el)
    if comment:
        root.insert(0, ET.Comment(f" {comment} "))
    ET.indent(root, space="  ")
    return '<?xml version="1.0"?>\n' + _prolog(robot.urdf_text) + ET.tostring(root, encoding="unicode") + "\n"


def _prolog(text: str) -> str:
    """The comments before a document's root element (ElementTree keeps only the root's subtree)."""
    rest, kept = text.lstrip(), []
    if rest.startswith("<?xml"):
        rest = rest[rest.find("?>") + 2:].lstrip()
    while rest.startswith("<!--") and "-->" in rest:
        end = rest.find("-->") + 3
        kept.append(rest[:end])
        rest = rest[end:].lstrip()
    return "".join(c + "\n" for c in kept)


def urdf_parameters(robot: Robot, text: str) -> np.ndarray:
    """The standard parameters ``(10 nbodies,)`` that a URDF ``text`` gives ``robot``'s moving joints.

    The text is read by Pinocchio as :func:`sysid.load_robot` does (with sysid's locked joints), and the bodies
    are matched to ``robot``'s by joint name, so ``urdf_parameters(robot, build_urdf(robot, theta))``
    equals ``theta`` up to rounding.

    Raises:
        RobotError: Pinocchio cannot read the text, or it lacks a moving joint of ``robot``.
    """
    try:
        model = pin.buildModelFromXML(text)
    except Exception as exc:  # Pinocchio raises plain RuntimeError/ValueError
        raise RobotError(f"Pinocchio cannot read the URDF: {str(exc).splitlines()[0]}") from None
    model, _, _ = reduce_robot(model, text, None)
    missing = [n for n in robot.joint_names if not model.existJointName(n)]
    if missing:
        raise RobotError(f"the URDF has no moving joint(s) {missing}")
    return np.concatenate([model.inertias[model.getJointId(n)].toDynamicParameters() for n in robot.joint_names])


def urdf_joint_dynamics(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """The ``<dynamics damping friction>`` of the robot's URDF per moving joint (0 where absent).

    Returns:
        ``(damping (nv,) [N m s/rad or N s/m], friction (nv,) [N m or N])``, in joint order.

    Raises:
        RobotError: a non-numeric value.
    """
    joints = _joints(_parse(robot.urdf_text))
    out = np.zeros((2, robot.nv))
    for k, name in enumerate(robot.joint_names):
        dyn = joints[name].find("dynamics") if name in joints else None
        for row, attr in enumerate(("damping", "friction")):
            try:
                out[row, k] = float(dyn.get(attr, 0.0)) if dyn is not None else 0.0
            except ValueError:
                raise RobotError(f"joint {name!r} has a non-numeric <dynamics {attr}>") from None
    return out[0], out[1]
