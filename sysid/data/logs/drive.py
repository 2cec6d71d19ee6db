"""The drive model: from what a controller logs (motor side) to what the dynamics sees (joint side).

For ``n`` joints and ``n`` motors, with motor positions ``theta`` ``(n,)`` [rad], motor torques ``tau_m``
``(n,)`` [N m] (or currents ``i`` [A] with torque constants ``k``: ``tau_m = k * i``):

* positions: ``theta = R q_raw``, so ``q = S R^-1 theta - offsets``;
* velocities, accelerations: ``qd = S R^-1 theta_dot`` (no offset);
* torques: ``tau = S R_tau tau_m`` (by power conservation ``R_tau = R^T``, its default).

``R`` ``(n, n)`` is the reduction matrix (diagonal ratios plus coupling terms: on the Stäubli TX40 wrist motor
6 turns with joints 5 and 6, ``R[5, 4] = r6``), ``S = diag(signs)`` flips joint directions to the URDF's, and
``offsets`` move the encoder zero to the URDF's zero. A joint-side log (``side = "joint"``) has ``R = I`` and
still gets signs, offsets and torque constants.

The drive file is TOML::

    name = "tx40"
    side = "motor"                  # "motor" or "joint": the side the log's signals are on
    joints = ["joint_1", ...]       # URDF joint names, in the order of the matrices' rows
    ratios = [32, 32, 45, -48, 45, 32]          # shorthand for a diagonal R
    position_matrix = [[...], ...]  # R (n x n), overrides ratios
    torque_matrix = [[...], ...]    # R_tau (n x n), default R^T
    signs = [1, 1, 1, 1, 1, 1]      # default all +1
    offsets = [0, 1.5707963, ...]   # [rad or m], default 0
    torque_constants = [...]        # k [N m / A] per motor, default 1 (the log's currents are torques)

    [nominal]                       # a data sheet's drive terms, for reference only (see below)
    fv = [...]                      # viscous friction [N m s/rad] per joint
    fs = [...]                      # Coulomb friction [N m] per joint
    Ia = [...]                      # rotor inertia [kg m^2] per joint
    offset = [...]                  # torque offset [N m] per joint
    reduction_ratio = [...]         # the ratios, as the data sheet gives them
    Iam6 = 0.0096                   # Iam<k>, fvm<k>, fsm<k>: the same terms of motor k (from 1), e.g. a coupled one

``[nominal]`` is checked (known keys, a motor key's ``k`` from 1 to ``n``, sizes, finite values, friction and
inertia not negative, ratios not zero) and kept as it is in ``dataset.meta["drive"]["nominal"]``, so a
dataset records the data sheet's values beside its samples. No sysid code reads it: the importer does not use
it, and the drive model of the identifiers (friction, rotor inertia, offsets) estimates its own terms from
the data, without these values as priors or starting points; compare them with the identified ones yourself.

The importer applies :meth:`Drive.joint_positions`, :meth:`Drive.joint_velocities` and
:meth:`Drive.joint_torques`, and keeps :meth:`Drive.to_meta` in ``dataset.meta["drive"]``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sysid.data.logs._toml import read_toml
from sysid.errors import DatasetError

__all__ = ["Drive", "DriveError", "bundled_drives", "resolve_drive_file"]

_KEYS = {"name", "side", "joints", "ratios", "position_matrix", "torque_matrix", "signs", "offsets",
         "torque_constants", "nominal"}
#: the entries that make a drive file more than the identity (at least one is needed; ``side = "joint"`` will do).
_TRANSMISSION_KEYS = {"side", "ratios", "position_matrix", "torque_matrix", "signs", "offsets", "torque_constants"}
_COND_MAX = 1e12
#: the keys of ``[nominal]``: per-joint lists (``n`` numbers) and, for motor ``k`` (from 1), single numbers.
_NOMINAL_JOINT_KEYS = ("fv", "fs", "Ia", "offset", "reduction_ratio")
_NOMINAL_MOTOR_KEYS = ("Iam", "fvm", "fsm")
#: the ``[nominal]`` terms that are never negative (per joint, and per motor ``<key><k>``), by what they are.
_NOMINAL_NONNEGATIVE = {"fv": "a viscous friction", "fs": "a Coulomb friction", "Ia": "a rotor inertia",
                        "Iam": "a rotor inertia", "fvm": "a viscous friction", "fsm": "a Coulomb friction"}


class DriveError(DatasetError):
    """A drive file is unreadable or inconsistent (wrong size, singular matrix, unknown key)."""


def _matrix(value: Any, n: int, what: str) -> np.ndarray:
    try:
        m = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise DriveError(f"{what} is not a matrix of numbers") from None
    if m.shape != (n, n):
        raise DriveError(f"{what} is {'x'.join(map(str, m.shape)) or 'a scalar'}, expected {n}x{n} "
                         f"(one row per joint)")
    bad = np.argwhere(~np.isfinite(m))
    if len(bad):
        i, j = (int(x) for x in bad[0])
        raise DriveError(f"{what} has NaN or infinite entries: row {i + 1}, column {j + 1} is {m[i, j]:g}")
    if np.linalg.cond(m) > _COND_MAX:
        raise DriveError(f"{what} is singular (condition number {np.linalg.cond(m):.3g}); "
                         "every joint needs its own motor")
    return m


def _entry(k: int, names: Any) -> str:
    """``"entry 3 (joint 'joint_3')"``: entry ``k`` (from 0) of a per-joint list, counted from 1.

    ``names``: the joints' names, or ``"motor"`` for a per-motor list (``"entry 3 (motor 3)"``), or ``None``.
    """
    if isinstance(names, str):   # "motor"
        return f"entry {k + 1} (motor {k + 1})"
    return f"entry {k + 1}" + (f" (joint {names[k]!r})" if names is not None and k < len(names) else "")


def _vector(value: Any, n: int, what: str, default: float, names: Any = None) -> np.ndarray:
    """A per-joint list of ``n`` finite numbers (``default`` everywhere when absent); ``names`` name its entries."""
    if value is None:
        return np.full(n, float(default))
    try:
        v = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise DriveError(f"{what} is not a list of numbers") from None
    if v.shape != (n,):
        per = "motor" if names == "motor" else "joint"
        raise DriveError(f"{what} has {v.size} entries, expected {n} (one per {per})")
    bad = np.flatnonzero(~np.isfinite(v))
    if len(bad):
        raise DriveError(f"{what} has NaN or infinite entries: {_entry(int(bad[0]), names)} is {v[bad[0]]:g}")
    return v


def _nonzero(v: np.ndarray, what: str, names: Any, why: str) -> np.ndarray:
    """``v`` unless an entry is 0: then one line naming it and ``why`` it must not be."""
    zero = np.flatnonzero(v == 0)
    if len(zero):
        raise DriveError(f"{what} {_entry(int(zero[0]), names)} is 0: {why}")
    return v


def _nominal(table: Any, n: int, source: str, names: Any = None) -> dict[str, Any]:
    """``[nominal]`` checked: known keys only, a per-joint key ``n`` numbers, a motor key one number.

    Motor keys name one of the ``n`` motors (``Iam1`` .. ``Iam<n>``); friction and inertia terms are
    non-negative (:data:`_NOMINAL_NONNEGATIVE`), a reduction ratio non-zero; ``names`` name the joints.
    """
    if not isinstance(table, dict):
        raise DriveError(f"{source}: [nominal] must be a table")

    def motor_key(key: str) -> bool:
        return any(key.startswith(p) and key[len(p):].isdecimal() and 1 <= int(key[len(p):]) <= n
                   for p in _NOMINAL_MOTOR_KEYS)

    unknown = sorted(k for k in table if k not in _NOMINAL_JOINT_KEYS and not motor_key(k))
    if unknown:
        raise DriveError(f"{source}: unknown key(s) {unknown} in [nominal]; keys: {sorted(_NOMINAL_JOINT_KEYS)} "
                         f"and {', '.join(p + '<k>' for p in _NOMINAL_MOTOR_KEYS)} for motor k (from 1 to {n})")
    for key, value in table.items():
        what = f"{source}: [nominal] {key}"
        if key in _NOMINAL_JOINT_KEYS:
            v = _vector(value, n, what, 0.0, names)
            if key == "reduction_ratio":
                _nonzero(v, what, names, "a reduction ratio is non-zero")
            elif key in _NOMINAL_NONNEGATIVE and np.any(v < 0):
                k = int(np.argmax(v < 0))
                raise DriveError(f"{what} {_entry(k, names)} is {v[k]:g}: {_NOMINAL_NONNEGATIVE[key]} is not "
                                 "negative")
        elif isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
            raise DriveError(f"{what} must be one finite number (a motor's term)")
        elif value < 0:
            term = _NOMINAL_NONNEGATIVE[key.rstrip("0123456789")]
            raise DriveError(f"{what} is {value:g}: {term} is not negative")
    return dict(table)


@dataclass(frozen=True, eq=False)
class Drive:
    """Transmission from motors to joints (see the module docstring for the maths).

    Attributes:
        joints: URDF joint names, the order of every row/entry below (``n`` of them).
        side: ``"motor"`` or ``"joint"``: which side the log's positions and torques are on.
        position_matrix: ``R`` ``(n, n)``: ``theta = R q_raw``.
        torque_matrix: ``R_tau`` ``(n, n)``: ``tau_raw = R_tau tau_m``.
        signs: ``(n,)`` +1 or -1 per joint (``S``).
        offsets: ``(n,)`` [rad or m], subtracted from the joint positions.
        torque_constants: ``(n,)`` [N m / A] per motor, ``tau_m = k * i``.
        name: a label.
        nominal: the data sheet's drive terms (``[nominal]``: friction, rotor inertia, ...), checked and kept in
            the metadata for reference; nothing in sysid reads them (the identifiers estimate their own).
    """

    joints: tuple[str, ...]
    side: str
    position_matrix: np.ndarray
    torque_matrix: np.ndarray
    signs: np.ndarray
    offsets: np.ndarray
    torque_constants: np.ndarray
    name: str = ""
    nominal: dict[str, Any] = field(default_factory=dict)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_dict(cls, spec: dict[str, Any], joints: list[str] | None = None, source: str = "drive",
                  locked: Sequence[str] = ()) -> Drive:
        """Build and validate a drive from a parsed drive file.

        Args:
            spec: the TOML's content (keys of the module docstring).
            joints: the robot's joint names, used when ``spec`` has no ``joints`` and checked against it.
            source: the file's name, for messages.
            locked: the URDF's joints locked out of ``joints`` (``load_robot(..., lock=)``), for messages.

        Raises:
            DriveError: an unknown key (also in ``[nominal]``), a joint listed twice, wrong sizes, a singular
                matrix, a NaN or infinite entry, a zero ratio or torque constant, a sign other than +-1, an
                unknown side.
        """
        unknown = sorted(set(spec) - _KEYS)
        if unknown:
            raise DriveError(f"{source}: unknown key(s) {unknown}; keys: {sorted(_KEYS)}")
        names = spec.get("joints", joints)
        if not names or not all(isinstance(j, str) for j in names):
            raise DriveError(f"{source}: 'joints' must list the URDF joint names")
        repeated = sorted({j for j in names if list(names).count(j) > 1}, key=list(names).index)
        if repeated:
            raise DriveError(f"{source}: 'joints' lists {', '.join(map(repr, repeated))} more than once; each row of "
                             f"the drive is one joint: {list(names)}")
        if joints is not None:
            missing = [j for j in names if j not in joints]
            fixed = [j for j in missing if j in locked]
            if fixed:
                raise DriveError(f"{source}: joint(s) {fixed} are locked (--lock), so no drive moves them; give the "
                                 f"drive of the moving joints {list(joints)} only")
            if missing:
                raise DriveError(f"{source}: joint(s) {missing} not in the robot's joints {list(joints)}")
        n = len(names)
        side = spec.get("side", "motor")
        if side not in ("motor", "joint"):
            raise DriveError(f"{source}: side must be 'motor' or 'joint', got {side!r}")
        uncovered = [j for j in joints or () if j not in names]
        if side == "motor" and uncovered:   # their motor-side signals would pass as joint-side ones
            raise DriveError(f"{source}: a motor-side drive covers every joint of the log; it lacks {uncovered} "
                             "(a joint logged on the joint side: ratio 1, torque constant 1)")
        if "position_matrix" in spec:
            R = _matrix(spec["position_matrix"], n, f"{source}: position_matrix")
        elif "ratios" in spec:
            r = _nonzero(_vector(spec["ratios"], n, f"{source}: ratios", 1.0, names), f"{source}: ratios", names,
                         "a reduction ratio is non-zero (negative when the motor turns the other way; 1 for a "
                         "direct drive)")
            R = _matrix(np.diag(r), n, f"{source}: ratios")
        else:
            R = np.eye(n)
        if side == "joint" and not np.array_equal(R, np.eye(n)):
            raise DriveError(f"{source}: a joint-side drive has no reduction (drop ratios/position_matrix)")
        R_tau = _matrix(spec["torque_matrix"], n, f"{source}: torque_matrix") if "torque_matrix" in spec else R.T.copy()
        signs = _vector(spec.get("signs"), n, f"{source}: signs", 1.0, names)
        if not np.all(np.abs(signs) == 1):
            raise DriveError(f"{source}: signs must be +1 or -1, got {signs.tolist()}")
        nominal = _nominal(spec.get("nominal", {}), n, source, names)
        arrays = dict(position_matrix=R, torque_matrix=R_tau, signs=signs,
                      offsets=_vector(spec.get("offsets"), n, f"{source}: offsets", 0.0, names),
                      torque_constants=_nonzero(
                          _vector(spec.get("torque_constants"), n, f"{source}: torque_constants", 1.0, "motor"),
                          f"{source}: torque_constants", "motor",
                          "that motor's current would give no torque (a torque constant is non-zero; 1 when the "
                          "log's currents are torques already)"))
        for a in arrays.values():
            a.setflags(write=False)
        return cls(joints=tuple(names), side=side, name=str(spec.get("name", "")), nominal=dict(nominal), **arrays)

    @classmethod
    def from_toml(cls, path: str | Path, joints: list[str] | None = None, locked: Sequence[str] = ()) -> Drive:
        """Read a drive file (see the module docstring): a path, or the name of a bundled one (``"tx40"``).

        Raises:
            DriveError: missing, malformed or empty file, a file with none of the transmission's entries (only
                ``name``, ``joints`` or ``[nominal]``: the identity, most likely not the file meant), or an
                inconsistent drive (see :meth:`from_dict`).
        """
        path = resolve_drive_file(path)
        spec = read_toml(path, DriveError, "drive")
        entries = ", ".join(sorted(_TRANSMISSION_KEYS))
        if not spec:
            raise DriveError(f"drive file {path} is empty (or only comments); a drive gives at least one of {entries} "
                             "(side = \"joint\" for a joint-side log)")
        drive = cls.from_dict(spec, joints, source=str(path), locked=locked)
        if not _TRANSMISSION_KEYS & set(spec):   # the identity: most likely not the file meant
            raise DriveError(f"drive file {path} gives none of the drive's entries {entries} (only "
                             f"{sorted(spec)}), so it would change nothing; a joint-side log's drive says "
                             "side = \"joint\"")
        return drive

    @classmethod
    def identity(cls, joints: list[str]) -> Drive:
        """A joint-side drive that changes nothing (``R = R_tau = I``, no sign, offset or gain)."""
        return cls.from_dict({"side": "joint"}, joints)

    @property
    def n(self) -> int:
        """The number of joints."""
        return len(self.joints)

    # ------------------------------------------------------------------ motor side -> joint side
    def _rows(self, x: np.ndarray, what: str) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.ndim == 0 or x.shape[-1] != self.n:
            raise DriveError(f"{what} must have shape (..., {self.n}) for drive {self.name or self.joints}, "
                             f"got {x.shape}")
        return x

    def joint_positions(self, theta: np.ndarray) -> np.ndarray:
        """``q = S R^-1 theta - offsets``; ``theta`` ``(..., n)`` log positions -> ``(..., n)`` joint positions."""
        return self._unreduce(self._rows(theta, "positions")) - self.offsets

    def joint_velocities(self, theta_dot: np.ndarray) -> np.ndarray:
        """``qd = S R^-1 theta_dot`` (also accelerations); ``(..., n)`` -> ``(..., n)``."""
        return self._unreduce(self._rows(theta_dot, "velocities"))

    def _unreduce(self, x: np.ndarray) -> np.ndarray:
        """``S R^-1 x`` row by row."""
        return np.linalg.solve(self.position_matrix, x.reshape(-1, self.n).T).T.reshape(x.shape) * self.signs

    def joint_torques(self, tau_m: np.ndarray) -> np.ndarray:
        """``tau = S R_tau tau_m``; ``tau_m`` ``(..., n)`` log torques -> ``(..., n)`` joint torques [N m or N]."""
        tau_m = self._rows(tau_m, "torques")
        return (tau_m @ self.torque_matrix.T) * self.signs

    def motor_torques(self, current: np.ndarray) -> np.ndarray:
        """``tau_m = k * i``; ``(..., n)`` currents [A] -> ``(..., n)`` motor torques [N m]."""
        return self._rows(current, "currents") * self.torque_constants

    def to_meta(self) -> dict[str, Any]:
        """The drive as JSON-ready data (kept in ``dataset.meta["drive"]``); ``from_dict`` reads it back."""
        return {"name": self.name, "side": self.side, "joints": list(self.joints),
                "position_matrix": self.position_matrix.tolist(), "torque_matrix": self.torque_matrix.tolist(),
                "signs": self.signs.tolist(), "offsets": self.offsets.tolist(),
                "torque_constants": self.torque_constants.tolist(), "nominal": self.nominal}


def bundled_drives() -> dict[str, Path]:
    """The drive files shipped with sysid (``robots/drives/NAME.toml``), by ``NAME``."""
    from sysid.robot.registry import bundled_dir

    folder = bundled_dir() / "drives"
    return {p.stem: p for p in sorted(folder.glob("*.toml"))} if folder.is_dir() else {}


def resolve_drive_file(spec: str | Path) -> Path:
    """``spec`` as a drive file: an existing path, else the bundled drive of that name (``"tx40"``).

    Raises:
        DriveError: neither a file nor a bundled drive's name (the line lists the bundled ones).
    """
    path = Path(spec)
    if path.is_file():
        return path
    bundled = bundled_drives()
    if str(spec) in bundled:
        return bundled[str(spec)]
    names = ", ".join(bundled) or "none"
    raise DriveError(f"drive file not found: {path} (a path to a TOML file, or a bundled drive: {names})")
