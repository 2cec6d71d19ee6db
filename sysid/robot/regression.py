r"""The rigid-body regression: regressor columns, their stacking, base parameters and least squares.

The equation of motion is linear in the standard inertial parameters ``theta`` (``10`` per body,
``[m, m cx, m cy, m cz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]``, inertia about the joint frame origin, see
:attr:`sysid.Robot.parameters`) and in optional friction coefficients ``phi``:

.. math::

    \tau = H(q)\ddot q + c(q, \dot q) + g(q) + \tau_f(\dot q)
         = Y(q, \dot q, \ddot q)\,\theta + F(\dot q)\,\phi = B u,

with ``Y`` Pinocchio's joint-torque regressor ``(nv, 10 nb)`` and ``F`` the friction columns: per joint
``j`` a viscous column ``qd_j`` (coefficient ``fv_j`` [N m s/rad or N s/m]) and/or a Coulomb column
``sign(qd_j)`` (or ``tanh(qd_j / friction_eps)``; coefficient ``fc_j`` [N m or N]) on row ``j``.

**Drive model** (:class:`DriveModel`, :func:`drive_columns`). A motor-driven robot adds, through the
transmission ``R`` ``(nm, nv)`` (``theta_motor = R q``, so motor torques ``tau_m`` give joint torques
``R^T tau_m``; ``R = 1`` when none is given):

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
motor the two are the same column (``fv_joint = r^2 fv_motor``). The Coulomb term is smoothed,
``tanh(theta_dot_k / (|R_kk| eps))`` (for a diagonal ``R``: ``tanh(qd_k / eps)``), ``eps`` =
:data:`FRICTION_EPS` = 0.01 rad/s of the joint by default: measured logs rest and reverse, where
``sign`` jumps on velocity noise; a joint faster than ``3 eps`` (0.03 rad/s) sees the full ``+-fc``.

**Columns (build).** Each group of columns is a *block*: a pure function of the state returning
``(..., nv, k)`` (:func:`inertial_columns`, :func:`friction_columns`) with its ``k`` names
(:func:`inertial_names`, :func:`friction_names`). :func:`build_regressor` concatenates the blocks and
:func:`parameter_names` their names, in the same order; the drive terms (friction, rotor inertia, torque
offsets, coupled motors) are the block of a :class:`DriveModel` (a friction model's name stands for
joint-side friction alone).

**Stacking.** Over ``N`` samples the rows of all ``nv`` joints are stacked (sample-major):
``W = [Y_1 F_1; ...; Y_N F_N]`` ``(M = N nv, p)`` (:func:`stack_rows`) and ``b = [B u_1; ...; B u_N]``
``(M,)`` (:func:`build_problem`). For an underactuated robot the rows of passive joints are kept: their
target is zero generalized force, and they constrain ``theta`` like any other row (the fit is on ``u``
through ``B``). Optional per-joint weights multiply the rows of each joint (weighted least squares).

**Base parameters.** Not every column combination of ``W`` is excited (some parameters never affect the
dynamics, others only in fixed combinations). A QR decomposition with column pivoting
``W P = Q [R11 R12; 0 R22]`` with ``|R_kk| > tol |R_00|`` for the first ``r`` pivots (``tol`` =
:data:`RANK_TOL` everywhere in sysid) splits the columns into ``r`` base (independent) columns ``W_1`` and
dependent ones ``W_2 = W_1 beta``, ``beta = R11^{-1} R12`` (:func:`build_base`). Then

.. math::

    W \theta_{\mathrm{all}} = W_1 \theta_b, \qquad \theta_b = \theta_1 + \beta\,\theta_2,

so ``theta_b`` (``r`` base parameters) is what the data determine. Solves may work on the ``p x p``
factor of ``[W b] = Q [R z; 0 rho]`` (:func:`compress`), which has the same column dependencies, condition
number and least-squares solutions as ``W``. Ordinary least squares solves ``min ||W_1 theta_b - b||^2``;
ridge solves ``min (1/M)||W_1 theta_b - b||^2 + lambda ||theta_b||^2`` (:func:`solve_least_squares`).
The condition number ``cond(W_1) = cond(R11)`` measures how well the data excite the base parameters.

**Identifiability** (:func:`parameter_uncertainty`). Under white residuals the base parameters' covariance
is ``sigma_e^2 (W_1^T W_1)^{-1}`` with ``sigma_e^2 = ||W_1 theta_b - b||^2 / (M - r)``; the relative
standard deviation ``%sigma_k = 100 sigma_k / |theta_b,k|`` flags the parameters the data hardly determine
(a common reading: above about 10-30 % a parameter is poorly identified).

**Structural rank.** The rank the columns can reach at all (with every state excited) is the rank of the
same columns stacked over random states (:func:`random_states`, :func:`structural_rank`); data whose rank is
lower leave some base parameters undetermined.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin
import scipy.linalg

from sysid.errors import ModelError

if TYPE_CHECKING:
    from sysid.robot.robot import Robot

__all__ = ["RANK_TOL", "FRICTION", "FRICTION_EPS", "FRICTION_SIDES", "BODY_PARAMETERS", "DriveModel", "as_drive",
           "drive_columns", "drive_names", "parameter_uncertainty", "inertial_columns", "inertial_names", "friction_columns",
           "friction_names", "parameter_names", "build_regressor", "stack_rows", "stacked_regressor",
           "RegressionProblem", "build_problem", "BaseParameters", "build_base", "condition_number", "compress",
           "solve_least_squares", "random_states", "structural_rank"]

#: relative rank tolerance of the pivoted QR: pivot ``k`` is independent if ``|R_kk| > RANK_TOL |R_00|``.
RANK_TOL = 1e-8
#: the friction models: which friction columns are added per joint.
FRICTION = ("none", "viscous", "coulomb", "both")
#: rows per block of the blocked QR of :func:`compress`.
_QR_BLOCK = 4096
#: default Coulomb smoothing of a :class:`DriveModel` [rad/s (m/s) of the joint]: ``tanh(qd / eps)``.
FRICTION_EPS = 0.01
#: where friction acts: per ``"joint"``, per ``"motor"`` through the transmission, or ``"auto"`` (motor when
#: a transmission is given, else joint).
FRICTION_SIDES = ("auto", "joint", "motor")
#: the names of a body's ten standard parameters, in :attr:`sysid.Robot.parameters` order.
BODY_PARAMETERS = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


# ====================================================================== column blocks (pure)
def inertial_columns(robot: Robot, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Pinocchio's joint-torque regressor ``Y(q, qd, qdd)``, ``(..., nv, 10 nbodies)`` (see :meth:`Robot.regressor`)."""
    return robot.regressor(q, qd, qdd)


def inertial_names(robot: Robot) -> list[str]:
    """``<joint>.<m|mcx|...|Izz>`` for each body, ``10 nbodies`` names."""
    return [f"{j}.{k}" for j in robot.joint_names for k in BODY_PARAMETERS]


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
        """Names of :meth:`columns`: ``<joint>.fv|fc`` (joint side) or ``motor_<k>.fv|fc`` (motor side, from
        1), ``<joint>.off``, ``motor_<k>.Ia``.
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

    def nonnegative(self, joint_names: list[str]) -> np.ndarray:
        """``(k,)`` bool: the coefficients that are physically ``>= 0`` (friction, rotor inertia; not offsets)."""
        return np.array([not n.endswith(".off") for n in self.names(joint_names)], dtype=bool)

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
    """A :class:`DriveModel` from one, or from a friction model's name (joint-side friction only, ``eps``
    ``friction_eps``: the plain friction columns of :func:`friction_columns`).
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


def parameter_names(robot: Robot, friction: DriveModel | str = "none") -> list[str]:
    """Names of the ``p`` columns of :func:`build_regressor`, block by block."""
    return inertial_names(robot) + drive_names(robot, friction)


def build_regressor(robot: Robot, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                    friction: DriveModel | str = "none", friction_eps: float = 0.0) -> np.ndarray:
    """The regression's columns ``[Y(q, qd, qdd)  D(qd, qdd)]``, ``(..., nv, p)``, ``p = 10 nbodies + nd``.

    Args:
        robot: the robot.
        q: ``(..., nq)`` positions.
        qd: ``(..., nv)`` velocities.
        qdd: ``(..., nv)`` accelerations.
        friction: a :class:`DriveModel`, or a friction model's name (see :func:`as_drive`).
        friction_eps: the Coulomb smoothing of a friction name, see :func:`friction_columns`.
    """
    Y = inertial_columns(robot, q, qd, qdd)
    F = drive_columns(np.broadcast_to(np.asarray(qd, dtype=float), Y.shape[:-1]),
                      np.broadcast_to(np.asarray(qdd, dtype=float), Y.shape[:-1]), friction, friction_eps)
    blocks = [block for block in (Y, F) if block.shape[-1]]
    return blocks[0] if len(blocks) == 1 else np.concatenate(blocks, axis=-1)


def stack_rows(A: np.ndarray) -> np.ndarray:
    """Stack per-sample regressors ``(N, nv, p)`` into ``W (N nv, p)``, sample-major."""
    return A.reshape(-1, A.shape[-1])


def stacked_regressor(robot: Robot, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                      friction: DriveModel | str = "none",
                      friction_eps: float = 0.0) -> np.ndarray:
    """``W (N nv, p)``: :func:`build_regressor` over ``N`` samples, stacked by :func:`stack_rows`."""
    return stack_rows(build_regressor(robot, q, qd, qdd, friction, friction_eps))


@dataclass
class RegressionProblem:
    """The stacked linear regression ``W x ~ b``.

    Attributes:
        W: ``(M, p)`` weighted stacked regressor (``M = N nv`` rows, sample-major).
        b: ``(M,)`` weighted stacked targets ``B u`` (or ``tau``) [N m or N].
        row_weights: ``(M,)`` the weight each row was multiplied by.
        n_samples: ``N``.
        nbodies: number of bodies (the first ``10 nbodies`` columns are inertial).
        names: ``p`` column names.
    """

    W: np.ndarray
    b: np.ndarray
    row_weights: np.ndarray
    n_samples: int
    nbodies: int
    names: list[str]


def build_problem(robot: Robot, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, tau: np.ndarray,
                  friction: DriveModel | str = "none", friction_eps: float = 0.0,
                  joint_weights: np.ndarray | None = None) -> RegressionProblem:
    """Assemble the stacked regression for samples ``(N, nq)``, ``(N, nv)``, ``(N, nv)``, ``tau = B u (N, nv)``.

    Args:
        robot: the robot.
        q: ``(N, nq)`` positions.
        qd: ``(N, nv)`` velocities.
        qdd: ``(N, nv)`` accelerations.
        tau: ``(N, nv)`` targets [N m or N].
        friction: a :class:`DriveModel` or a friction model's name, see :func:`build_regressor`.
        friction_eps: the Coulomb smoothing of a friction name, see :func:`friction_columns`.
        joint_weights: ``(nv,)`` positive weights of each joint's rows (default all ones).

    Raises:
        ModelError: targets of the wrong shape or not finite, or bad weights.
    """
    tau = np.asarray(tau, dtype=float)
    if tau.ndim != 2 or tau.shape[1] != robot.nv:
        raise ModelError(f"targets must have shape (N, {robot.nv}), got {tau.shape}")
    if not np.all(np.isfinite(tau)):
        raise ModelError("targets (tau or u) contain NaN or infinite values")
    A = build_regressor(robot, q, qd, qdd, friction, friction_eps)
    if A.shape[:-1] != tau.shape:
        raise ModelError(f"states give {A.shape[0]} samples but targets have shape {tau.shape}")
    w = np.ones(robot.nv) if joint_weights is None else np.asarray(joint_weights, dtype=float)
    if w.shape != (robot.nv,) or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise ModelError(f"joint_weights must be {robot.nv} positive numbers, got {joint_weights!r}")
    rw = np.tile(w, tau.shape[0])
    return RegressionProblem(stack_rows(A) * rw[:, None], tau.reshape(-1) * rw, rw, tau.shape[0], robot.nbodies,
                             parameter_names(robot, as_drive(friction, friction_eps)))


# ====================================================================== base parameters
@dataclass
class BaseParameters:
    """A base-parameter basis from a pivoted QR: ``W x = W[:, base] (x[base] + beta @ x[dep])``.

    Attributes:
        base: ``(r,)`` indices of the base (independent) columns, in pivot order.
        dependent: ``(p - r,)`` indices of the dependent columns.
        beta: ``(r, p - r)``: ``W[:, dependent] = W[:, base] @ beta``.
        rank: ``r``.
        condition_number: ``cond(W[:, base]) = cond(R11)``.
    """

    base: np.ndarray
    dependent: np.ndarray
    beta: np.ndarray
    rank: int
    condition_number: float

    def project(self, theta: np.ndarray) -> np.ndarray:
        """Base parameters ``theta_b = theta[base] + beta @ theta[dependent]`` of full parameters ``(p,)``."""
        theta = np.asarray(theta, dtype=float)
        return theta[self.base] + self.beta @ theta[self.dependent]

    def projection(self, p: int) -> np.ndarray:
        """``(r, p)`` matrix ``P`` with ``theta_b = P theta``."""
        P = np.zeros((self.rank, p))
        P[:, self.base] = np.eye(self.rank)
        P[:, self.dependent] = self.beta
        return P

    def realize(self, theta_base: np.ndarray, p: int) -> np.ndarray:
        """The full vector ``(p,)`` with ``theta[base] = theta_base`` and zeros for the dependent columns."""
        full = np.zeros(p)
        full[self.base] = theta_base
        return full


def condition_number(A: np.ndarray) -> float:
    """2-norm condition number ``s_max / s_min`` of ``A (M, r)`` from its singular values; ``inf`` if singular."""
    s = np.linalg.svd(A, compute_uv=False)
    return float(s[0] / s[-1]) if s.size and s[-1] > 0 else float("inf")


def build_base(W: np.ndarray, tol: float = RANK_TOL) -> BaseParameters:
    """Base parameters of a stacked regressor ``W (M, p)`` by QR with column pivoting.

    The pivots are LAPACK's (``geqp3``) on the matrix given. Columns of equal norm (frequent in regressors)
    are tie-broken by rounding, so ``W`` and its factor :func:`compress` may give different, equally valid
    base columns; with many rows, pass the factor (``p`` rows, fast), as :class:`sysid.identifiers.LinearRegression` does.

    Args:
        W: ``(M, p)`` (or its compressed factor, :func:`compress`).
        tol: relative rank tolerance: pivot ``k`` is independent if ``|R_kk| > tol |R_00|``.

    Raises:
        ModelError: ``W`` is zero (nothing excited).
    """
    p = W.shape[1]
    R, piv = scipy.linalg.qr(W, mode="r", pivoting=True)
    diag = np.abs(np.diag(R))
    if diag.size == 0 or diag[0] == 0:
        raise ModelError("the regressor is zero: the data excite no parameter")
    r = int(np.sum(diag > tol * diag[0]))
    R11, R12 = R[:r, :r], R[:r, r:p]
    beta = scipy.linalg.solve_triangular(R11, R12) if p > r else np.zeros((r, 0))
    return BaseParameters(piv[:r].copy(), piv[r:].copy(), beta, r, condition_number(R11))


def compress(W: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(R, z)`` with ``||W x - b||^2 = ||R x - z||^2 + const`` for all ``x``: ``[W b] = Q [R z; 0 rho]``.

    ``R`` is ``(p, p)`` upper triangular (if ``M > p``; else ``W`` and ``b`` are returned), so every solve
    and the pivoted QR work on ``p`` rows whatever the number of samples. Column dependencies, condition
    numbers and least-squares solutions of ``R`` are those of ``W``.
    """
    p = W.shape[1]
    if W.shape[0] <= p:
        return W, b
    # blocked ("tall-skinny") QR: each block of rows to its triangle, then the stacked triangles; the same R up
    # to row signs, 3-4x faster than one Householder QR of a tall matrix (which streams it from memory p times)
    step = max(_QR_BLOCK, 4 * (p + 1))
    parts = [np.linalg.qr(np.column_stack([W[i:i + step], b[i:i + step]]), mode="r")
             for i in range(0, W.shape[0], step)]
    Rb = parts[0] if len(parts) == 1 else np.linalg.qr(np.vstack(parts), mode="r")
    if Rb.shape[0] < p + 1:
        Rb = np.vstack([Rb, np.zeros((p + 1 - Rb.shape[0], p + 1))])
    return Rb[:p, :p], Rb[:p, p]


# ====================================================================== solve
def solve_least_squares(W_base: np.ndarray, b: np.ndarray, ridge: float = 0.0,
                        n_rows: int | None = None) -> np.ndarray:
    """``argmin (1/M)||W_base x - b||^2 + ridge ||x||^2`` (``ridge = 0``: ordinary least squares).

    Args:
        W_base: ``(M', r)`` base regressor (or its compressed factor, see :func:`compress`).
        b: ``(M',)`` targets.
        ridge: ``lambda >= 0``.
        n_rows: ``M``, the number of data rows (default ``M'``; give it when passing a compressed factor).

    Raises:
        ModelError: ``ridge < 0``.
    """
    if ridge < 0:
        raise ModelError(f"ridge must be >= 0, got {ridge}")
    if ridge == 0:
        return np.linalg.lstsq(W_base, b, rcond=None)[0]
    r = W_base.shape[1]
    m = W_base.shape[0] if n_rows is None else n_rows
    A = np.vstack([W_base / np.sqrt(m), np.sqrt(ridge) * np.eye(r)])
    return np.linalg.lstsq(A, np.concatenate([b / np.sqrt(m), np.zeros(r)]), rcond=None)[0]


def parameter_uncertainty(R_base: np.ndarray, theta_base: np.ndarray, residual_ss: float,
                          n_rows: int) -> tuple[np.ndarray, np.ndarray]:
    r"""Standard deviations and relative standard deviations [%] of the base parameters.

    .. math::

        \sigma^2 = \frac{\lVert W_1 \theta_b - b \rVert^2}{M - r}\,
            \operatorname{diag}\bigl((W_1^\top W_1)^{-1}\bigr), \qquad
        \%\sigma = 100\,\sigma / |\theta_b|,

    with ``W_1^T W_1 = R_1^T R_1`` for the compressed factor ``R_1 = R[:, base]`` of :func:`compress`
    (the diagonal of the inverse is the squared row norms of ``T^{-1}``, ``R_1 = Q T``).

    Args:
        R_base: ``(M', r)`` the base columns of the (compressed) regressor.
        theta_base: ``(r,)`` the base parameters.
        residual_ss: ``||W_1 theta_b - b||^2`` over the ``M`` data rows.
        n_rows: ``M``.

    Returns:
        ``(sigma (r,), percent_sigma (r,))``: ``inf`` where ``W_1`` is singular or ``M <= r``, and
        ``percent_sigma`` is ``inf`` for a zero parameter.
    """
    theta_base = np.asarray(theta_base, dtype=float)
    r = theta_base.size
    if r == 0:
        return np.zeros(0), np.zeros(0)
    T = np.linalg.qr(np.asarray(R_base, dtype=float), mode="r")
    sigma = np.full(r, np.inf)
    diag = np.abs(np.diag(T)) if T.shape[0] >= r else np.zeros(r)
    if n_rows > r and diag.size == r and diag.min() > np.finfo(float).tiny / np.finfo(float).eps:
        with np.errstate(over="ignore", invalid="ignore"):
            Tinv = scipy.linalg.solve_triangular(T[:r, :r], np.eye(r))
            var = np.sum(Tinv ** 2, axis=1) * float(residual_ss) / (n_rows - r)
        sigma = np.where(np.isfinite(var), np.sqrt(np.abs(var)), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        pct = np.where(np.abs(theta_base) > 0, 100.0 * sigma / np.abs(theta_base), np.inf)
    return sigma, pct


# ====================================================================== structural rank
def random_states(robot: Robot, n: int, seed: int = 12345) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` random states ``(q (n, nq), qd (n, nv), qdd (n, nv))`` spread over the joint ranges.

    ``q`` is uniform within the position limits (unbounded ones, and any beyond 10 rad or m, replaced by
    ``+-pi``), or Pinocchio's random configurations for a robot with continuous joints; ``qd``, ``qdd`` are
    standard normal.
    """
    rng = np.random.default_rng(seed)
    lo, hi = robot.bounded_position_limits((-np.pi, np.pi), big=10.0)
    q = rng.uniform(lo, hi, size=(n, robot.nq))
    if robot.nq != robot.nv:  # continuous joints (cos, sin): build valid configurations
        q = np.stack([np.asarray(pin.randomConfiguration(robot.model)) for _ in range(n)])
    return q, rng.standard_normal((n, robot.nv)), rng.standard_normal((n, robot.nv))


def structural_rank(robot: Robot, friction: DriveModel | str = "none", friction_eps: float = 0.0,
                    tol: float = RANK_TOL) -> int:
    """The rank of the regression's columns at :func:`random_states` (``max(32, 3 p / nv + 8)`` of them).

    Data that excite everything the columns can express reach this rank.
    """
    p = 10 * robot.nbodies + len(drive_names(robot, as_drive(friction, friction_eps)))
    n = max(32, 3 * p // robot.nv + 8)
    return build_base(stacked_regressor(robot, *random_states(robot, n), friction, friction_eps), tol).rank
