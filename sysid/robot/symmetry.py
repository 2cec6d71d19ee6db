"""Cyclic coordinates: joint coordinates the rigid-body dynamics cannot depend on.

A root joint (its parent is the fixed universe) moves its whole subtree rigidly. On a fixed base in a uniform
gravity field ``g0`` the subtree's kinetic energy does not change under such a motion, and its potential energy
``-sum_b m_b g0 . p_b`` changes by a constant when

* the joint is revolute about an axis ``a`` parallel to ``g0`` (``|a x g0| <= tol |g0|``; the heights of all
  bodies are kept), or any axis when ``g0 = 0``;
* the joint is prismatic (every body moves by the same vector ``d``: ``V`` changes by ``-M g0 . d``, which does
  not depend on the configuration, so ``g = dV/dq`` is unchanged).

The Lagrangian ``T(q, qd) - V(q)`` then does not depend on that coordinate ``q_k`` except through a constant,
so neither do ``H(q)``, ``c(q, qd)``, ``g(q)`` nor the inverse-dynamics torque: ``q_k`` is cyclic. The other
subtrees of the base do not interact with it (fixed base), so several root joints can each be cyclic.

Examples: the vertical base joint of the UR5, the Panda and the Staubli TX40; the cart of the cartpole
(prismatic). Not: the reacher (its base joint's axis is horizontal: it moves in a vertical plane).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from sysid.errors import ModelError

if TYPE_CHECKING:
    from sysid.robot.robot import Robot

__all__ = ["invariant_coordinates", "resolve_invariant"]


def _axis(model: pin.Model, joint: int) -> tuple[str, np.ndarray] | None:
    """``(kind, axis in the parent frame)`` of a 1-DoF revolute or prismatic joint, ``None`` otherwise."""
    jm = model.joints[joint]
    data = jm.createData()
    q = pin.neutral(model)[jm.idx_q:jm.idx_q + jm.nq]
    jm.calc(data, q)
    S = np.asarray(data.S).reshape(6, -1)              # motion subspace in the joint frame: [linear; angular]
    if S.shape[1] != 1:
        return None
    lin, ang = S[:3, 0], S[3:, 0]
    R = model.jointPlacements[joint].rotation
    if np.linalg.norm(ang) > 0 and np.linalg.norm(lin) == 0:
        return "revolute", R @ ang
    if np.linalg.norm(ang) == 0 and np.linalg.norm(lin) > 0:
        return "prismatic", R @ lin
    return None


def invariant_coordinates(robot: Robot, tol: float = 1e-5, prismatic: bool = True) -> tuple[int, ...]:
    """Velocity indices of the coordinates the robot's dynamics does not depend on (cyclic coordinates).

    A coordinate is named when its joint's parent is the universe and the joint is revolute about an axis
    parallel to the model's gravity (``|a x g0| <= tol |a| |g0|``, any axis with zero gravity) or, with
    ``prismatic``, prismatic (see the module docstring for why). For a named ``k``, ``H``, ``c``, ``g`` and
    ``tau = rnea(q, qd, qdd)`` at ``q`` and at ``q + delta e_k`` agree for every ``delta``.

    Args:
        robot: a fixed-base :class:`~sysid.robot.robot.Robot`.
        tol: tolerance of the parallelism test, the sine of the angle between axis and gravity. The default
            admits the rounding of a URDF's ``rpy`` of ``pi/2`` written as ``1.5708`` (a tilt of ``7e-6`` rad: the
            gravity torques then vary with ``q_k`` by that fraction of their size).
        prismatic: also name prismatic root joints.

    Returns:
        The sorted velocity indices (``idx_v``), e.g. ``(0,)`` for the UR5; ``()`` if none.
    """
    model = robot.model
    g0 = np.asarray(model.gravity.linear, dtype=float)
    gnorm = float(np.linalg.norm(g0))
    out = []
    for j in range(1, model.njoints):
        if model.parents[j] != 0:
            continue
        kind_axis = _axis(model, j)
        if kind_axis is None:
            continue
        kind, a = kind_axis
        if kind == "prismatic":
            ok = prismatic
        else:
            ok = gnorm == 0.0 or np.linalg.norm(np.cross(a, g0)) <= tol * np.linalg.norm(a) * gnorm
        if ok:
            out.append(int(model.joints[j].idx_v))
    return tuple(sorted(out))


def resolve_invariant(robot: Robot, value: Any) -> tuple[int, ...]:
    """The coordinates a network option ``invariant`` names, as sorted velocity indices.

    ``False`` or ``None``: none; ``True`` or ``"auto"``: :func:`invariant_coordinates`; a list of indices: those
    (each must be cyclic, so that a network without their features can still be exact).

    Raises:
        ModelError: another value, an index out of range, or an index that is not cyclic.
    """
    if value is None or value is False:
        return ()
    if value is True or value == "auto":
        return invariant_coordinates(robot)
    if not (isinstance(value, (list, tuple))
            and all(isinstance(k, (int, np.integer)) and not isinstance(k, bool) for k in value)):
        raise ModelError(f"invariant must be false, true, 'auto' or a list of joint indices, got {value!r}")
    cyclic = invariant_coordinates(robot)
    bad = [int(k) for k in value if int(k) not in cyclic]
    if bad:
        raise ModelError(f"invariant: coordinate(s) {bad} of {robot.name!r} are not cyclic (the dynamics depends "
                         f"on them); its cyclic coordinates are {list(cyclic)}")
    return tuple(sorted({int(k) for k in value}))
