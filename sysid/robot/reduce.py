"""Reduced robots: joints locked at fixed positions (Pinocchio's ``buildReducedModel``).

A 7-joint log of the Franka Panda fits the 9-joint example-robot-data model once its two finger joints are
locked::

    load_robot("panda", lock={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0})

A locked joint becomes a fixed joint at the given position; the bodies it carried are merged into their
parent, so the reduced model's dynamics are those of the full model with ``q_locked`` held constant (and
``qd_locked = qdd_locked = 0``). The lock is written into the robot's URDF text as sysid elements
``<locked joint="..." position="..."/>`` (beside ``<passive joint="..."/>``, ignored by other URDF readers):
the reduced robot's URDF hash therefore differs from the full one's, datasets of the reduced robot match only
the reduced robot, and a saved model (which stores the URDF text) reloads the reduced robot.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping

import numpy as np
import pinocchio as pin

from sysid.errors import RobotError

__all__ = ["reduce_robot", "declared_locks", "lock_joints", "with_lock_elements", "parse_lock"]


#: how far a lock position may pass a joint's URDF limit, as a fraction of its range (limits rounded in the URDF: the
#: TX40's joint 1 is limited to 3.14 rad and locks at pi)
LIMIT_TOL = 0.01


def parse_lock(items: list[str] | None) -> dict[str, float]:
    """Parse CLI ``--lock name=value`` items into ``{joint: position}`` (position in rad or m).

    Raises:
        RobotError: an item is not ``name=number``.
    """
    lock: dict[str, float] = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        try:
            lock[name.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep or not name.strip():
            raise RobotError(f"--lock {item!r}: expected JOINT=POSITION, e.g. panda_finger_joint1=0")
    return lock


def declared_locks(root: ET.Element) -> dict[str, float]:
    """The ``<locked joint="..." position="..."/>`` elements of a URDF, as ``{joint: position}``.

    Raises:
        RobotError: an element lacks its joint name or has a non-numeric position.
    """
    out: dict[str, float] = {}
    for el in root.iter("locked"):
        try:
            out[el.get("joint", "")] = float(el.get("position", "0"))
        except ValueError:
            raise RobotError(f"<locked joint={el.get('joint')!r}> has a non-numeric position "
                             f"{el.get('position')!r}") from None
    if "" in out:
        raise RobotError("a <locked> element has no joint attribute")
    return out


def lock_joints(model: pin.Model, lock: Mapping[str, float], checked: frozenset[str] | None = None) -> pin.Model:
    """The model with the joints of ``lock`` fixed at their positions.

    Args:
        model: the full Pinocchio model.
        lock: ``{joint name: position}`` [rad or m]; a continuous joint's position is its angle.
        checked: the joints whose position must lie within their URDF limits (``None``: all of ``lock``); a URDF's
            own ``<locked>`` elements, which a saved model's ``robot.urdf`` carries, are taken as they are.

    Returns:
        The reduced model (``model`` itself when ``lock`` is empty).

    Raises:
        RobotError: a joint not in the model, a non-finite position, a position of ``checked`` outside the joint's
            URDF limits by more than :data:`LIMIT_TOL` of its range (a bounded joint), or every moving joint locked.
    """
    if not lock:
        return model
    names = list(model.names)[1:]
    unknown = [j for j in lock if j not in names]
    if unknown:
        raise RobotError(f"cannot lock joint(s) {unknown}: not in the robot's joints {names}")
    if len(lock) == len(names):
        raise RobotError(f"locking every joint ({names}) leaves no moving joint")
    q_ref = pin.neutral(model)
    ids = []
    for joint, value in lock.items():
        if not math.isfinite(value):
            raise RobotError(f"lock position of {joint!r} is not finite ({value})")
        jid = model.getJointId(joint)
        j = model.joints[jid]
        if j.nq == 1:
            lo, hi = model.lowerPositionLimit[j.idx_q], model.upperPositionLimit[j.idx_q]
            tol = LIMIT_TOL * (hi - lo)
            if (checked is None or joint in checked) and lo < hi and not lo - tol <= value <= hi + tol:
                raise RobotError(f"lock position of {joint!r} is {value:g}, outside its URDF limits "
                                 f"[{lo:g}, {hi:g}] (rad or m)")
            q_ref[j.idx_q] = value
        else:  # continuous joint: (cos, sin)
            q_ref[j.idx_q:j.idx_q + 2] = (np.cos(value), np.sin(value))
        ids.append(jid)
    return pin.buildReducedModel(model, sorted(ids), q_ref)


def with_lock_elements(text: str, lock: Mapping[str, float]) -> str:
    """``text`` (a URDF) with one ``<locked joint="..." position="..."/>`` element per entry of ``lock``.

    Already declared locks are left as they are; new ones go just before the closing ``</robot>``.
    """
    root = ET.fromstring(text)
    declared = declared_locks(root)
    new = {j: v for j, v in lock.items() if j not in declared}
    if not new:
        return text
    end = text.rstrip().rfind("</robot>")
    lines = "".join(f'  <locked joint="{j}" position="{float(v)!r}"/>\n' for j, v in new.items())
    return text[:end] + lines + text[end:]


def reduce_robot(model: pin.Model, text: str, lock: Mapping[str, float] | None) -> tuple[pin.Model, str, list[str]]:
    """Apply the URDF's declared locks and ``lock`` to ``model``; record ``lock`` in the URDF ``text``.

    Returns:
        ``(reduced model, URDF text with every lock declared, names of the locked joints)``.

    Raises:
        RobotError: ``lock`` gives a joint the URDF already locks another position, or see :func:`lock_joints`.
    """
    lock = dict(lock or {})
    declared = declared_locks(ET.fromstring(text))
    clash = [j for j, v in lock.items() if j in declared and declared[j] != v]
    if clash:
        raise RobotError(f"the URDF already locks {clash} at other positions ({[declared[j] for j in clash]})")
    every = {**declared, **lock}
    return lock_joints(model, every, frozenset(lock)), with_lock_elements(text, lock), list(every)
