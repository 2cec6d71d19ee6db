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

**Drive model** (:class:`~sysid.robot.drive_model.DriveModel`, in :mod:`sysid.robot.drive_model`, which
also holds the maths): joint or motor-side friction, rotor inertia and torque offsets through a
transmission ``R``; re-exported here.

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
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
import scipy.linalg

from sysid.errors import ModelError
from sysid.robot.drive_model import (
    FRICTION,
    FRICTION_EPS,
    FRICTION_SIDES,
    DriveModel,
    as_drive,
    drive_columns,
    drive_names,
    friction_columns,
    friction_names,
)

if TYPE_CHECKING:
    from sysid.robot.robot import Robot

__all__ = ["RANK_TOL", "FRICTION", "FRICTION_EPS", "FRICTION_SIDES", "BODY_PARAMETERS", "DriveModel", "as_drive",
           "drive_columns", "drive_names", "parameter_uncertainty", "inertial_columns", "inertial_names",
           "friction_columns", "friction_names", "parameter_names", "build_regressor", "stack_rows",
           "stacked_regressor", "RegressionProblem", "build_problem", "BaseParameters", "build_base",
           "condition_number", "compress", "solve_least_squares", "random_states", "structural_rank",
           "BASE_PREFIX", "BETA_TOL", "parameter_units", "base_parameter_names", "base_definitions",
           "base_known_values"]

#: relative rank tolerance of the pivoted QR: pivot ``k`` is independent if ``|R_kk| > RANK_TOL |R_00|``.
RANK_TOL = 1e-8
#: rows per block of the blocked QR of :func:`compress`.
_QR_BLOCK = 4096
#: the names of a body's ten standard parameters, in :attr:`sysid.Robot.parameters` order.
BODY_PARAMETERS = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


# ====================================================================== column blocks (pure)
def inertial_columns(robot: Robot, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Pinocchio's joint-torque regressor ``Y(q, qd, qdd)``, ``(..., nv, 10 nbodies)`` (see :meth:`Robot.regressor`)."""
    return robot.regressor(q, qd, qdd)


def inertial_names(robot: Robot) -> list[str]:
    """``<joint>.<m|mcx|...|Izz>`` for each body, ``10 nbodies`` names."""
    return [f"{j}.{k}" for j in robot.joint_names for k in BODY_PARAMETERS]


def parameter_names(robot: Robot, friction: DriveModel | str = "none") -> list[str]:
    """Names of the ``p`` columns of :func:`build_regressor`, block by block."""
    return inertial_names(robot) + drive_names(robot, friction)


#: the units of a body's ten standard parameters (:data:`BODY_PARAMETERS`; about the joint frame's origin).
_BODY_UNITS = ("kg",) + ("kg m",) * 3 + ("kg m^2",) * 6


def parameter_units(robot: Robot, friction: DriveModel | str = "none") -> list[tuple[str, str]]:
    """``(unit, side)`` of each of the ``p`` columns of :func:`parameter_names`, in their order.

    The inertial parameters' side is ``"body"`` (the body its joint moves: mass [kg], first moment ``m c`` [kg m]
    and inertia [kg m^2] about the joint frame's origin); the drive terms' are ``"joint"`` or ``"motor"``
    (:meth:`DriveModel.units`).
    """
    body = [(u, "body") for _ in robot.joint_names for u in _BODY_UNITS]
    return body + as_drive(friction).units(list(robot.revolute))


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


#: prefix of a base parameter's name: ``base.<the name of its leading (base) column>``.
BASE_PREFIX = "base."


def base_parameter_names(basis: BaseParameters, names: list[str]) -> list[str]:
    """The names of the ``r`` base parameters: ``base.<name>`` of each one's leading column ``names[base[k]]``.

    ``theta_b,k = theta[base[k]] + beta[k] @ theta[dependent]`` is that column's standard parameter only when
    ``beta[k]`` is zero; the prefix says it is the combination (:func:`base_definitions` writes it out). Every
    table of base parameters (:meth:`sysid.identifiers.LinearModel.identifiability`, the export's
    ``parameters.csv``, the measured report) names them so.
    """
    return [BASE_PREFIX + str(names[b]) for b in basis.base]


def _base_terms(basis: BaseParameters, tol: float) -> list[list[tuple[int, float]]]:
    """Per base parameter its ``(column, coefficient)`` terms, the leading column first.

    The leading column's coefficient is 1; the dependent columns follow where ``|beta| > tol`` (smaller ones are
    the pivoted QR's rounding).
    """
    return [[(int(b), 1.0)] + [(int(j), float(c)) for j, c in zip(basis.dependent, basis.beta[i]) if abs(c) > tol]
            for i, b in enumerate(basis.base)]


#: ``|beta|`` at or below this is left out of a base parameter's written terms (and its URDF value), as the pivoted
#: QR's rounding. On the TX40's measured regressor (condition number 5.6e5) the rounding reaches 1e-11 and the
#: smallest structural coefficient is 1e-6 (a squared length in m^2, a reduction's 1 / r^2): nothing falls between.
#: A real coefficient this small (a 30 um CAD offset's d^2 m) is dropped too; its share of the value is below 1e-9.
BETA_TOL = 1e-9


def base_definitions(basis: BaseParameters, names: list[str], tol: float = BETA_TOL) -> list[str]:
    """Each base parameter written out: ``"<leading> +0.000977 <dependent> ..."`` (coefficients ``|beta| > tol``)."""
    return [" ".join([str(names[lead[0]])] + [f"{c:+.6g} {names[j]}" for j, c in rest])
            for lead, *rest in _base_terms(basis, tol)]


def base_known_values(basis: BaseParameters, values: np.ndarray, tol: float = BETA_TOL
                      ) -> tuple[np.ndarray, list[list[int]]]:
    """The base combinations of full parameters ``values (p,)`` some of which are unknown (NaN).

    The terms are those of :func:`base_definitions` (coefficients ``|beta| > tol``; smaller ones are the pivoted
    QR's rounding). Unknown terms count 0 (what a model without them has: the URDF's nominal model has no rotor
    inertia, offsets or motor-side friction); a combination none of whose terms is known is NaN.

    Returns:
        ``((r,) values, per base parameter the column indices of its unknown terms)``.
    """
    values = np.asarray(values, dtype=float)
    known = np.isfinite(values)
    beta = np.where(np.abs(basis.beta) > tol, basis.beta, 0.0)
    full = np.where(known, values, 0.0)
    combo = full[basis.base] + beta @ full[basis.dependent]
    lacks: list[list[int]] = []
    for i, terms in enumerate(_base_terms(basis, tol)):
        lacks.append([j for j, _ in terms if not known[j]])
        if len(lacks[-1]) == len(terms):
            combo[i] = np.nan
    return combo, lacks


def condition_number(A: np.ndarray) -> float:
    """2-norm condition number ``s_max / s_min`` of ``A (M, r)`` from its singular values; ``inf`` if singular."""
    s = np.linalg.svd(A, compute_uv=False)
    return float(s[0] / s[-1]) if s.size and s[-1] > 0 else float("inf")


def build_base(W: np.ndarray, tol: float = RANK_TOL) -> BaseParameters:
    """Base parameters of a stacked regressor ``W (M, p)`` by QR with column pivoting.

    The pivots are LAPACK's (``geqp3``) on the matrix given. Columns of equal norm (frequent in regressors)
    are tie-broken by rounding, so ``W`` and its factor :func:`compress` may give different, equally valid
    base columns; with many rows, pass the factor (``p`` rows, fast), as
    :class:`sysid.identifiers.LinearRegression` does.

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
