"""The drive-model options every identifier with drive terms takes, checked and resolved in one place.

Linear regression (:mod:`sysid.identifiers.linear`), DeLaN's drive part (:mod:`sysid.identifiers.delan.drive_net`)
and the grey-box model share these options and their measured-data defaults:

* ``friction``: ``"none"``, ``"viscous"``, ``"coulomb"``, ``"both"`` or ``None`` (by the data);
* ``friction_eps``: Coulomb smoothing ``tanh(v / eps)`` [rad/s of the joint]; ``0`` for ``sign``;
* ``friction_side``: ``"auto"`` (per motor through the transmission when there is one, else per joint),
  ``"joint"`` or ``"motor"``;
* ``offset``: a constant torque offset per joint (``None``: by the data);
* ``rotor_inertia``: a rotor inertia per motor, ``R^T diag(Ia) R qdd`` (``None``: by the data);
* ``drive``: the transmission ``R`` (``theta_motor = R q``): ``"auto"`` (from ``dataset.meta["drive"]`` when it
  is motor side), ``"none"`` (``R = 1``), a drive record (``Drive.to_meta()`` of a drive file) or an
  ``(nm, nv)`` matrix;
* ``drive_joints``: joint names that get drive terms (``None``: all).

Options left at ``None`` follow the data (:func:`resolve_drive`): measured data (``meta["source"] ==
"measured"``) get viscous + Coulomb friction and a torque offset per joint, and a rotor inertia per motor when
the transmission is known; simulated data get none of them (the rigid body alone).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from sysid.errors import ModelError
from sysid.robot.regression import FRICTION, FRICTION_EPS, FRICTION_SIDES, DriveModel

if TYPE_CHECKING:
    from sysid.data.dataset import Dataset
    from sysid.robot.robot import Robot

__all__ = ["DRIVE_DEFAULTS", "check_drive_options", "record_transmission", "resolve_transmission", "resolve_drive"]

#: the drive options and their defaults (``None``: by the data, see the module docstring).
DRIVE_DEFAULTS: Mapping[str, Any] = {"friction": None, "friction_eps": FRICTION_EPS, "friction_side": "auto",
                                     "offset": None, "rotor_inertia": None, "drive": "auto", "drive_joints": None}


def check_drive_options(robot: Robot, cfg: dict[str, Any]) -> dict[str, Any]:
    """Check the drive options in ``cfg`` (in place) and normalize them to JSON values; returns ``cfg``.

    Raises:
        ModelError: an unknown friction model or side, a non-boolean ``offset`` / ``rotor_inertia``, a negative
            ``friction_eps``, a drive record or matrix that does not fit ``robot``, unknown ``drive_joints``.
    """
    if cfg["friction"] is not None and cfg["friction"] not in FRICTION:
        raise ModelError(f"unknown friction model {cfg['friction']!r}; choose one of {', '.join(FRICTION)}")
    if cfg["friction_side"] not in FRICTION_SIDES:
        raise ModelError(f"unknown friction side {cfg['friction_side']!r}; choose one of "
                         f"{', '.join(FRICTION_SIDES)}")
    for key in ("offset", "rotor_inertia"):
        if cfg[key] is not None and not isinstance(cfg[key], (bool, np.bool_)):
            raise ModelError(f"{key} must be true, false or None (by the data), got {cfg[key]!r}")
    try:
        eps = float(cfg["friction_eps"])
    except (TypeError, ValueError):
        eps = np.nan
    if not np.isfinite(eps) or eps < 0:
        raise ModelError(f"friction_eps must be a finite number >= 0, got {cfg['friction_eps']!r}")
    cfg["friction_eps"] = eps
    drive = cfg["drive"]
    if isinstance(drive, dict):
        cfg["drive"] = dict(drive)
        record_transmission(cfg["drive"], robot)                     # checked now, one line if it does not fit
    elif not (isinstance(drive, str) and drive in ("auto", "none")):
        try:
            R = np.array(drive, dtype=float)
        except (TypeError, ValueError):
            R = np.zeros(0)
        if R.ndim != 2 or R.shape[1] != robot.nv or not np.all(np.isfinite(R)):
            raise ModelError(f"drive must be 'auto', 'none' or a (motors x {robot.nv}) matrix, got {drive!r}")
        cfg["drive"] = R.tolist()
    if cfg["drive_joints"] is not None:
        unknown = [j for j in cfg["drive_joints"] if j not in robot.joint_names]
        if unknown:
            raise ModelError(f"drive_joints {unknown} are not joints of {robot.name} {list(robot.joint_names)}")
        cfg["drive_joints"] = list(cfg["drive_joints"])
    return cfg


def record_transmission(meta: Mapping[str, Any], robot: Robot) -> np.ndarray | None:
    """``R S`` ``(nv, nv)`` of a drive record on the robot's joints (``None`` for a joint-side drive).

    A motor-side record says ``theta = R_drive S (q + offsets)`` on its joints; the robot's other joints keep
    ``R = 1`` rows.

    Raises:
        ModelError: the record is malformed or names joints the robot does not have.
    """
    if meta.get("side", "motor") != "motor":
        return None
    names = list(robot.joint_names)
    try:
        joints = list(meta["joints"])
        Rd = np.asarray(meta["position_matrix"], dtype=float)
        signs = np.asarray(meta.get("signs") or np.ones(len(joints)), dtype=float)
    except (KeyError, TypeError, ValueError):
        raise ModelError("the drive record is malformed (needs joints and position_matrix)") from None
    missing = [j for j in joints if j not in names]
    if missing or Rd.shape != (len(joints), len(joints)) or signs.shape != (len(joints),):
        raise ModelError(f"the drive does not fit {robot.name}: joints {missing or joints}, matrix {Rd.shape}")
    idx = [names.index(j) for j in joints]
    R = np.eye(robot.nv)
    R[idx, :] = 0.0
    R[np.ix_(idx, idx)] = Rd * signs
    return R


def resolve_transmission(robot: Robot, cfg: Mapping[str, Any], dataset: Dataset | None = None) -> np.ndarray | None:
    """The transmission ``R`` ``(nm, nv)`` of the ``drive`` option (``None``: none, ``R = 1``).

    ``"auto"`` reads ``dataset.meta["drive"]`` (the importer's record) when it is motor side.
    """
    drive = cfg["drive"]
    if isinstance(drive, list):
        return np.asarray(drive, dtype=float)
    if isinstance(drive, dict):
        return record_transmission(drive, robot)
    meta = (dataset.meta.get("drive") if dataset is not None else None) if drive == "auto" else None
    return record_transmission(meta, robot) if meta else None


def resolve_drive(robot: Robot, cfg: Mapping[str, Any], dataset: Dataset | None = None) -> DriveModel:
    """The :class:`~sysid.robot.regression.DriveModel` of the (checked) drive options ``cfg`` on ``dataset``.

    The options left at ``None`` by the data (module docstring; no dataset: simulated, no drive terms).
    """
    measured = dataset is not None and dataset.meta.get("source") == "measured"
    R = resolve_transmission(robot, cfg, dataset)
    friction = cfg["friction"] if cfg["friction"] is not None else ("both" if measured else "none")
    offset = bool(cfg["offset"]) if cfg["offset"] is not None else measured
    rotor = bool(cfg["rotor_inertia"]) if cfg["rotor_inertia"] is not None else (measured and R is not None)
    joints = None
    if cfg["drive_joints"] is not None:
        joints = tuple(list(robot.joint_names).index(j) for j in cfg["drive_joints"])
    return DriveModel(friction=friction, friction_eps=float(cfg["friction_eps"]), offset=offset,
                      rotor_inertia=rotor, transmission=None if R is None else tuple(map(tuple, R)),
                      friction_side=cfg["friction_side"], joints=joints)
