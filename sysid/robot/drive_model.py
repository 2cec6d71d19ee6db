r"""The drive terms of the rigid-body regression: joint friction, rotor inertia, torque offsets, transmissions.

Friction columns ``F(qd)`` (:func:`friction_columns`): per joint ``j`` a viscous column ``qd_j`` (coefficient
``fv_j`` [N m s/rad or N s/m]) and/or a Coulomb column ``sign(qd_j)`` (or ``tanh(qd_j / friction_eps)``;
coefficient ``fc_j`` [N m or N]) on row ``j``: ``tau_f = F(qd) phi``.

A motor-driven robot adds, through the transmission ``R`` ``(nm, nv)`` (``theta_motor = R q``, so motor
torques ``tau_m`` give joint torques ``R^T tau_m``; ``R = 1`` when none is given):

.. math::

    \tau_{\mathrm{drive}} = R^\top \operatorname{diag}(I_a) R \ddot q
        + R^\top \bigl(f_v \circ \dot\theta + f_c \circ \tanh(\dot\theta / (|R_{kk}|\,\varepsilon))\bigr)
        + \tau_0, \qquad \dot\theta = R \dot q,

per motor ``k`` a rotor (armature) inertia ``Ia_k`` [kg m^2, motor side], viscous ``fv_k`` [N m s/rad,
motor side] and Coulomb ``fc_k`` [N m, motor side] friction, and per joint a constant torque offset
``tau0_j`` [N m or N]. A coupled motor (the Stäubli TX40's motor 6 turns with joints 5 and 6:
``R[5] = r6 (e5 + e6)``) thus puts its inertia and friction on both joints. Friction is *motor side* when a
transmission is given (``friction_side="auto"``): on a coupled wrist it is the physical model (the motor's
bearings and gears see ``theta_dot``); without one it is *joint side* (``R = 1``, the columns of
:func:`friction_columns`), which is what a URDF's ``<dynamics damping friction>`` can say. For an uncoupled
motor the two are the same column (``fv_joint = r^2 fv_motor``); a coupled motor's friction is not a function of
one joint's velocity, so the joints it turns have no per-joint friction (:meth:`DriveModel.per_joint_friction`).
The Coulomb term is smoothed, ``tanh(theta_dot_k / (|R_kk| eps))`` (for a diagonal ``R``: ``tanh(qd_k / eps)``),
``eps`` = :data:`FRICTION_EPS` = 0.01 rad/s of the joint by default: measured logs rest and reverse, where
``sign`` jumps on velocity noise; a joint faster than ``3 eps`` (0.03 rad/s) sees the full ``+-fc``.

The columns of a :class:`DriveModel` follow the inertial block in :func:`sysid.robot.regression.build_regressor`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from sysid.errors import ModelError

if TYPE_CHECKING:
    from sysid.robot.robot import Robot

__all__ = ["FRICTION", "FRICTION_EPS", "FRICTION_SIDES", "DriveModel", "as_drive", "drive_columns", "drive_names",
           "friction_columns", "friction_names"]

#: the friction models: which friction columns are added per joint.
FRICTION = ("none", "viscous", "coulomb", "both")
#: default Coulomb smoothing of a :class:`DriveModel` [rad/s (m/s) of the joint]: ``tanh(qd / eps)``.
FRICTION_EPS = 0.01
#: where friction acts: per ``"joint"``, per ``"motor"`` through the transmission, or ``"auto"`` (motor when
#: a transmission is given, else joint).
FRICTION_SIDES = ("auto", "joint", "motor")


def _check_friction(friction: str) -> None:
    if friction not in FRICTION:
        raise ModelError(f"unknown friction model {friction!r}; choose one of {', '.join(FRICTION)}")


def friction_columns(qd: np.ndarray, friction: str = "none", friction_eps: float = 0.0) -> np.ndarray:
    """Friction columns ``F(qd)``: ``tau_f = F(qd) @ phi``.

    Args:
        qd: ``(..., nv)`` velocities.
        friction: one of :data:`FRICTION`; ``"both"`` puts the ``nv`` viscous columns before the ``nv``
            Coulomb ones.
        friction_eps: ``0`` for ``sign(qd)``, else the Coulomb column is ``tanh(qd / friction_eps)``
            [rad/s or m/s].

    Returns:
        ``(..., nv, nf)`` with ``nf`` = 0, ``nv`` or ``2 nv``.

    Raises:
        ModelError: an unknown friction model.
    """
    _check_friction(friction)
    qd = np.asarray(qd, dtype=float)
    eye = np.eye(qd.shape[-1])
    blocks = []
    if friction in ("viscous", "both"):
        blocks.append(qd[..., None, :] * eye)
    if friction in ("coulomb", "both"):
        s = np.sign(qd) if friction_eps <= 0 else np.tanh(qd / friction_eps)
        blocks.append(s[..., None, :] * eye)
    if not blocks:
        return np.zeros(qd.shape + (0,))
    return np.concatenate(blocks, axis=-1)


def friction_names(robot: Robot, friction: str = "none") -> list[str]:
    """Names of the friction columns of :func:`friction_columns`: ``<joint>.fv`` then ``<joint>.fc``."""
    _check_friction(friction)
    names = []
    if friction in ("viscous", "both"):
        names += [f"{j}.fv" for j in robot.joint_names]
    if friction in ("coulomb", "both"):
        names += [f"{j}.fc" for j in robot.joint_names]
    return names


@dataclass(frozen=True)
class DriveModel:
    """Which drive terms the regression models (see the module docstring for the maths).

    Attributes:
        friction: one of :data:`FRICTION`.
        friction_eps: Coulomb smoothing ``eps`` [rad/s or m/s of the joint]; ``0`` for ``sign``.
        offset: a constant torque offset per joint.
        rotor_inertia: a rotor (armature) inertia per motor.
        transmission: ``R`` ``(nm, nv)`` as nested tuples (``theta_motor = R q``), or ``None`` for ``R = 1``.
        friction_side: one of :data:`FRICTION_SIDES`.
        joints: indices of the joints that get drive terms (``None``: all); a motor is modelled when its row of
            ``R`` reaches one of them.

    Raises:
        ModelError: an unknown friction model or side, a negative ``eps``, a malformed transmission.
    """

    friction: str = "none"
    friction_eps: float = FRICTION_EPS
    offset: bool = False
    rotor_inertia: bool = False
    transmission: tuple[tuple[float, ...], ...] | None = None
    friction_side: str = "auto"
    joints: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        _check_friction(self.friction)
        if self.friction_side not in FRICTION_SIDES:
            raise ModelError(f"unknown friction side {self.friction_side!r}; choose one of {', '.join(FRICTION_SIDES)}")
        eps = float(self.friction_eps)
        if not np.isfinite(eps) or eps < 0:
            raise ModelError(f"friction_eps must be a finite number >= 0, got {self.friction_eps!r}")
        object.__setattr__(self, "friction_eps", eps)
        if self.transmission is not None:
            try:
                R = np.array(self.transmission, dtype=float)
            except (TypeError, ValueError):
                raise ModelError("the transmission must be a matrix of numbers") from None
            if R.ndim != 2 or R.size == 0 or not np.all(np.isfinite(R)):
                raise ModelError(f"the transmission must be a finite (motors x joints) matrix, got shape {R.shape}")
            if np.any(~R.any(axis=1)):
                raise ModelError("the transmission has a motor (row) that moves no joint")
            object.__setattr__(self, "transmission", tuple(tuple(float(v) for v in row) for row in R))
        if self.joints is not None:
            object.__setattr__(self, "joints", tuple(sorted({int(j) for j in self.joints})))

    # ------------------------------------------------------------------ structure
    @property
    def empty(self) -> bool:
        """No drive column at all."""
        return self.friction == "none" and not self.offset and not self.rotor_inertia

    @property
    def side(self) -> str:
        """``"motor"`` or ``"joint"``: where the friction acts (``"auto"`` resolved)."""
        if self.friction_side == "auto":
            return "motor" if self.transmission is not None else "joint"
        return self.friction_side

    def matrix(self, nv: int) -> np.ndarray:
        """``R`` ``(nm, nv)`` (the identity when no transmission is given).

        Raises:
            ModelError: the transmission does not have ``nv`` columns, or a selected joint is out of range.
        """
        if self.joints is not None and (min(self.joints) < 0 or max(self.joints) >= nv):
            raise ModelError(f"drive joints {list(self.joints)} out of range for {nv} joints")
        if self.transmission is None:
            return np.eye(nv)
        R = np.array(self.transmission)
        if R.shape[1] != nv:
            raise ModelError(f"the transmission has {R.shape[1]} columns, the robot {nv} joints")
        return R

    def selected_joints(self, nv: int) -> np.ndarray:
        """Indices of the joints with drive terms."""
        return np.arange(nv) if self.joints is None else np.asarray(self.joints, dtype=int)

    def selected_motors(self, nv: int) -> np.ndarray:
        """Indices of the motors (rows of ``R``) reaching a selected joint."""
        R = self.matrix(nv)
        return np.flatnonzero(R[:, self.selected_joints(nv)].any(axis=1))

    def _smoothing(self, R: np.ndarray) -> np.ndarray:
        """``|R_kk| eps`` per motor (the largest ``|R_kj|`` of a row whose diagonal entry is 0 or absent)."""
        d = np.array([abs(R[k, k]) if k < R.shape[1] and R[k, k] != 0 else np.abs(R[k]).max()
                      for k in range(R.shape[0])])
        return d * self.friction_eps

    def _coulomb(self, v: np.ndarray, eps: np.ndarray | float) -> np.ndarray:
        return np.sign(v) if self.friction_eps <= 0 else np.tanh(v / eps)

    def columns(self, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """The drive columns ``D(qd, qdd)`` ``(..., nv, k)``: ``tau_drive = D @ phi`` (order of :meth:`names`).

        Args:
            qd: ``(..., nv)`` velocities.
            qdd: ``(..., nv)`` accelerations.
        """
        qd = np.asarray(qd, dtype=float)
        qdd = np.broadcast_to(np.asarray(qdd, dtype=float), qd.shape)
        nv = qd.shape[-1]
        R = self.matrix(nv)
        joints, motors = self.selected_joints(nv), self.selected_motors(nv)
        eye = np.eye(nv)[:, joints]
        Rt = R.T[:, motors]                                          # (nv, nm') row k: R^T e_k
        blocks = []
        if self.friction != "none":
            if self.side == "joint":
                v, lever, eps = qd[..., joints], eye, self.friction_eps
            else:
                v, lever, eps = (qd @ R.T)[..., motors], Rt, self._smoothing(R)[motors]
            if self.friction in ("viscous", "both"):
                blocks.append(v[..., None, :] * lever)
            if self.friction in ("coulomb", "both"):
                blocks.append(self._coulomb(v, eps)[..., None, :] * lever)
        if self.offset:
            blocks.append(np.broadcast_to(eye, qd.shape[:-1] + eye.shape))
        if self.rotor_inertia:
            blocks.append((qdd @ R.T)[..., None, motors] * Rt)
        if not blocks:
            return np.zeros(qd.shape + (0,))
        return np.concatenate(blocks, axis=-1)

    def names(self, joint_names: list[str]) -> list[str]:
        """Names of :meth:`columns`, in their order.

        ``<joint>.fv|fc`` (joint side) or ``motor_<k>.fv|fc`` (motor side, from 1), ``<joint>.off``,
        ``motor_<k>.Ia``.
        """
        nv = len(joint_names)
        joints = [joint_names[j] for j in self.selected_joints(nv)]
        motors = [f"motor_{k + 1}" for k in self.selected_motors(nv)]
        owners = joints if self.side == "joint" else motors
        out: list[str] = []
        if self.friction in ("viscous", "both"):
            out += [f"{o}.fv" for o in owners]
        if self.friction in ("coulomb", "both"):
            out += [f"{o}.fc" for o in owners]
        if self.offset:
            out += [f"{j}.off" for j in joints]
        if self.rotor_inertia:
            out += [f"{m}.Ia" for m in motors]
        return out

    def units(self, revolute: list[bool]) -> list[tuple[str, str]]:
        """``(unit, side)`` of each coefficient of :meth:`names`, in their order.

        ``side`` is ``"joint"`` (joint-side friction, torque offsets: the torque at the joint) or ``"motor"``
        (motor-side friction, rotor inertia: the torque and inertia at the motor, before the transmission).
        Joint side: ``fv`` [N m s/rad] (prismatic joint [N s/m]), ``fc`` and ``off`` [N m] ([N]). Motor side with a
        transmission the motor turns: ``fv`` [N m s/rad], ``fc`` [N m], ``Ia`` [kg m^2]; without one (``R = 1``)
        motor ``k`` is joint ``k``, and a prismatic joint's are [N s/m], [N] and [kg].

        Args:
            revolute: ``(nv,)`` True for the revolute joints (:attr:`sysid.Robot.revolute`).
        """
        nv = len(revolute)
        joints, motors = self.selected_joints(nv), self.selected_motors(nv)

        def at(rotary: bool, side: str) -> dict[str, tuple[str, str]]:
            u = ("N m s/rad", "N m", "kg m^2") if rotary else ("N s/m", "N", "kg")
            return {"fv": (u[0], side), "fc": (u[1], side), "off": (u[1], side), "Ia": (u[2], side)}

        at_joint = [at(bool(revolute[j]), "joint") for j in joints]
        at_motor = [at(self.transmission is not None or bool(revolute[k]), "motor") for k in motors]
        owners = at_joint if self.side == "joint" else at_motor
        out: list[tuple[str, str]] = []
        if self.friction in ("viscous", "both"):
            out += [o["fv"] for o in owners]
        if self.friction in ("coulomb", "both"):
            out += [o["fc"] for o in owners]
        if self.offset:
            out += [o["off"] for o in at_joint]
        if self.rotor_inertia:
            out += [o["Ia"] for o in at_motor]
        return out

    def nonnegative(self, joint_names: list[str]) -> np.ndarray:
        """``(k,)`` bool: the coefficients that are physically ``>= 0`` (friction, rotor inertia; not offsets)."""
        return np.array([not n.endswith(".off") for n in self.names(joint_names)], dtype=bool)

    def _friction_levers(self, nv: int) -> np.ndarray:
        """``(no, nv)`` the joints each friction owner turns: ``e_j`` (joint side) or the motor's row of ``R``."""
        if self.friction == "none":
            return np.zeros((0, nv))
        if self.side == "joint":
            return np.eye(nv)[self.selected_joints(nv)]
        return self.matrix(nv)[self.selected_motors(nv)]

    def coupled_friction_groups(self, nv: int) -> list[list[int]]:
        """The joints whose friction is coupled: the sets of joints that friction-carrying motors turn together.

        A motor with friction columns whose row of ``R`` turns several joints links them; the groups are the
        connected sets of linked joints (the TX40's motor 6 gives ``[[4, 5]]``). Joint-side friction is never
        coupled.

        Returns:
            Sorted lists of joint indices, one per group (``[]`` when no friction is coupled).
        """
        group = list(range(nv))  # union-find: group[j] is j's representative

        def find(j: int) -> int:
            while group[j] != j:
                j = group[j]
            return j

        linked: set[int] = set()
        for row in self._friction_levers(nv):
            turned = np.flatnonzero(row)
            if len(turned) > 1:
                linked.update(int(j) for j in turned)
                for j in turned[1:]:
                    group[find(int(j))] = find(int(turned[0]))
        groups: dict[int, list[int]] = {}
        for j in sorted(linked):
            groups.setdefault(find(j), []).append(j)
        return sorted(groups.values())

    def per_joint_friction(self, phi: np.ndarray, nv: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r"""The drive's friction as per-joint viscous and Coulomb coefficients, where it can be written so.

        A joint's friction is *per joint* when every friction term reaching it is: the joint's own columns
        (joint side), or motors whose row of ``R`` turns that joint alone (``r`` the one non-zero entry), which
        act on it as ``r^2 fv`` (viscous, ``R^T fv R qd``) and ``|r| fc`` (Coulomb,
        ``r fc tanh(r qd / (|r| eps)) = |r| fc tanh(qd / eps)``; several such motors add up). A joint of a
        :meth:`coupled_friction_groups` group is not: a coupled motor's friction acts on several joints at once
        (``R^T fc tanh(R qd / ...)`` does not split into functions of one joint's velocity), and keeping only the
        uncoupled part of a group's friction is not the model either; every friction term reaching such a joint
        is left out and its coefficients are ``0``.

        Args:
            phi: ``(k,)`` drive coefficients, in the order of :meth:`names`.
            nv: number of joints.

        Returns:
            ``(fv (nv,) [N m s/rad or N s/m], fc (nv,) [N m or N], folded (k,) bool)``: ``folded`` marks the
            coefficients of ``phi`` that went into ``fv`` and ``fc``.

        Raises:
            ModelError: ``phi`` does not have one coefficient per drive column.
        """
        phi = np.asarray(phi, dtype=float)
        k = len(self.names([str(j) for j in range(nv)]))
        if phi.shape != (k,):
            raise ModelError(f"the drive model has {k} coefficients, got an array of shape {phi.shape}")
        levers = self._friction_levers(nv)
        coupled = {j for g in self.coupled_friction_groups(nv) for j in g}
        fv, fc, folded = np.zeros(nv), np.zeros(nv), np.zeros(k, dtype=bool)
        blocks = [b for b in ("viscous", "coulomb") if self.friction in (b, "both")]
        for b, kind in enumerate(blocks):
            for o, row in enumerate(levers):
                turned = np.flatnonzero(row)
                if len(turned) != 1 or int(turned[0]) in coupled:
                    continue
                j, r, col = int(turned[0]), float(row[turned[0]]), b * len(levers) + o
                if kind == "viscous":
                    fv[j] += r * r * phi[col]
                else:
                    fc[j] += abs(r) * phi[col]
                folded[col] = True
        return fv, fc, folded

    def rotor_mass_matrix(self, phi: np.ndarray, nv: int) -> np.ndarray:
        """``R^T diag(Ia) R`` ``(nv, nv)`` of the drive coefficients ``phi`` (zero without rotor inertia)."""
        if not self.rotor_inertia:
            return np.zeros((nv, nv))
        R = self.matrix(nv)[self.selected_motors(nv)]
        Ia = np.asarray(phi, dtype=float)[-R.shape[0]:]
        return R.T @ (Ia[:, None] * R)

    # ------------------------------------------------------------------ persistence
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields (:meth:`from_dict` reads them back)."""
        return {"friction": self.friction, "friction_eps": self.friction_eps, "offset": self.offset,
                "rotor_inertia": self.rotor_inertia,
                "transmission": None if self.transmission is None else [list(r) for r in self.transmission],
                "friction_side": self.friction_side, "joints": None if self.joints is None else list(self.joints)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DriveModel:
        """The drive model of :meth:`to_dict`'s fields.

        Raises:
            ModelError: an unknown field or a bad value.
        """
        unknown = sorted(set(d) - set(cls.__dataclass_fields__))
        if unknown:
            raise ModelError(f"unknown drive model field(s) {unknown}")
        d = dict(d)
        if d.get("transmission") is not None:
            d["transmission"] = tuple(tuple(r) for r in d["transmission"])
        if d.get("joints") is not None:
            d["joints"] = tuple(d["joints"])
        return cls(**d)


def as_drive(drive: DriveModel | str = "none", friction_eps: float = 0.0) -> DriveModel:
    """A :class:`DriveModel` from one, or from a friction model's name.

    A name gives joint-side friction only, with ``eps`` ``friction_eps``: the plain friction columns of
    :func:`friction_columns`.
    """
    if isinstance(drive, DriveModel):
        return drive
    return DriveModel(friction=drive, friction_eps=friction_eps, friction_side="joint")


def drive_columns(qd: np.ndarray, qdd: np.ndarray, drive: DriveModel | str = "none",
                  friction_eps: float = 0.0) -> np.ndarray:
    """``(..., nv, k)`` the drive columns of ``drive`` (see :meth:`DriveModel.columns`, :func:`as_drive`)."""
    return as_drive(drive, friction_eps).columns(qd, qdd)


def drive_names(robot: Robot, drive: DriveModel | str = "none") -> list[str]:
    """Names of :func:`drive_columns` for ``robot``."""
    return as_drive(drive).names(list(robot.joint_names))
