r"""Linear regression on the rigid-body regressor: base parameters, OLS / ridge, physically consistent LMI.

The equation of motion is linear in the standard inertial parameters ``theta`` (``10`` per body,
``[m, m cx, m cy, m cz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]``, inertia about the joint frame origin, see
:attr:`sysid.Robot.parameters`) and in optional friction coefficients ``phi``:

.. math::

    \tau = H(q)\ddot q + c(q, \dot q) + g(q) + \tau_f(\dot q)
         = Y(q, \dot q, \ddot q)\,\theta + F(\dot q)\,\phi = B u,

with ``Y`` Pinocchio's joint-torque regressor ``(nv, 10 nb)`` and ``F`` the friction columns: per joint
``j`` a viscous column ``qd_j`` (coefficient ``fv_j`` [N m s/rad or N s/m]) and/or a Coulomb column
``sign(qd_j)`` (or ``tanh(qd_j / friction_eps)``; coefficient ``fc_j`` [N m or N]) on row ``j``.

**Stacking (build).** Over ``N`` samples the rows of all ``nv`` joints are stacked:
``W = [Y_1 F_1; ...; Y_N F_N]`` ``(M = N nv, p)`` and ``b = [B u_1; ...; B u_N]`` ``(M,)``. For an
underactuated robot the rows of passive joints are kept: their target is zero generalized force, and they
constrain ``theta`` like any other row (the fit is on ``u`` through ``B``). Optional per-joint weights
multiply the rows of each joint (weighted least squares).

**Base parameters.** Not every column combination of ``W`` is excited (some parameters never affect the
dynamics, others only in fixed combinations). A QR decomposition with column pivoting
``W P = Q [R11 R12; 0 R22]`` with ``|R_kk| > tol |R_00|`` for the first ``r`` pivots splits the columns
into ``r`` base (independent) columns ``W_1`` and dependent ones ``W_2 = W_1 beta``,
``beta = R11^{-1} R12``. Then

.. math::

    W \theta_{\mathrm{all}} = W_1 \theta_b, \qquad \theta_b = \theta_1 + \beta\,\theta_2,

so ``theta_b`` (``r`` base parameters) is what the data determine. All solves work on the ``p x p``
factor of ``[W b] = Q [R z; 0 rho]`` (:func:`compress`), which has the same column dependencies, condition
number and least-squares solutions as ``W``. OLS solves ``min ||W_1 theta_b - b||^2``;
ridge solves ``min (1/M)||W_1 theta_b - b||^2 + lambda ||theta_b||^2``. The condition number
``cond(W_1) = cond(R11)`` is reported in the model's :attr:`LinearModel.info` (and ``config.json``).
For OLS and ridge the stored full vector is *one realization*: ``theta_1 = theta_b``, ``theta_2 = 0``
(not physical in general: a link may get zero or negative mass; it reproduces ``W_1 theta_b`` exactly).

**Physically consistent.** With ``method="consistent"`` the full standard parameters are fitted under
the LMI "every link's pseudo-inertia ``J(theta_i) >= eps 1``" and ``phi >= 0``, with a small
regularization toward a prior; see :mod:`sysid.identifiers.consistent` (and why an LMI was chosen).

**What the models give.** ``tau`` and ``u = (B^T B)^{-1} B^T tau`` always. The consistent model, whose
parameters are a physically valid set, also gives ``H``, ``c``, ``g``, forward dynamics (ABA) and energy
through Pinocchio (:meth:`sysid.Robot.with_parameters`). For OLS/ridge the dynamics functions ``H(q)``,
``c``, ``g`` are determined by ``theta_b`` only if the data's column dependencies are the structural ones
(checked at fit time against the regressor at random states: ``info["structural"]``); then they are
computed from the regressor with the realization above (``H`` need not be positive definite!), and the
energy up to a constant; otherwise only ``tau`` is available. ``c`` and ``g`` never contain friction;
``tau`` and the forward dynamics do.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import scipy.linalg

from sysid.errors import ModelError
from sysid.identifiers.base import Identifier, Model, Prediction, register_model
from sysid.identifiers.consistent import pseudo_inertia_eigenvalues, solve_consistent

__all__ = ["LinearRegression", "LinearModel", "RegressionProblem", "BaseParameters", "METHODS", "FRICTION",
           "friction_columns", "parameter_names", "build_regressor", "build_problem", "compress",
           "build_base", "solve_least_squares"]

#: the solve methods of :class:`LinearRegression`.
METHODS = ("ols", "ridge", "consistent")
#: the friction models: which friction columns are added per joint.
FRICTION = ("none", "viscous", "coulomb", "both")
_BODY_PARAMS = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


# ====================================================================== build (pure)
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
    """
    if friction not in FRICTION:
        raise ModelError(f"unknown friction model {friction!r}; choose one of {', '.join(FRICTION)}")
    qd = np.asarray(qd, dtype=float)
    nv = qd.shape[-1]
    eye = np.eye(nv)
    blocks = []
    if friction in ("viscous", "both"):
        blocks.append(qd[..., None, :] * eye)
    if friction in ("coulomb", "both"):
        s = np.sign(qd) if friction_eps <= 0 else np.tanh(qd / friction_eps)
        blocks.append(s[..., None, :] * eye)
    if not blocks:
        return np.zeros(qd.shape + (0,))
    return np.concatenate(blocks, axis=-1)


def parameter_names(robot: Any, friction: str = "none") -> list[str]:
    """Names of the ``p`` columns: ``<joint>.<m|mcx|...|Izz>`` per body, then ``<joint>.fv`` / ``<joint>.fc``."""
    names = [f"{j}.{k}" for j in robot.joint_names for k in _BODY_PARAMS]
    if friction in ("viscous", "both"):
        names += [f"{j}.fv" for j in robot.joint_names]
    if friction in ("coulomb", "both"):
        names += [f"{j}.fc" for j in robot.joint_names]
    return names


def build_regressor(robot: Any, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, friction: str = "none",
                    friction_eps: float = 0.0) -> np.ndarray:
    """``[Y(q, qd, qdd)  F(qd)]``, ``(..., nv, 10 nbodies + nf)``: the columns of the regression."""
    Y = robot.regressor(q, qd, qdd)
    F = friction_columns(np.broadcast_to(np.asarray(qd, dtype=float), Y.shape[:-1]), friction, friction_eps)
    return np.concatenate([Y, F], axis=-1) if F.shape[-1] else Y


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


def build_problem(robot: Any, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, tau: np.ndarray,
                  friction: str = "none", friction_eps: float = 0.0,
                  joint_weights: np.ndarray | None = None) -> RegressionProblem:
    """Assemble the stacked regression for samples ``(N, nq)``, ``(N, nv)``, ``(N, nv)``, ``tau = B u (N, nv)``.

    Args:
        joint_weights: ``(nv,)`` positive weights of each joint's rows (default all ones).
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
    n = tau.shape[0]
    rw = np.tile(w, n)
    W = A.reshape(n * robot.nv, A.shape[-1]) * rw[:, None]
    return RegressionProblem(W, tau.reshape(-1) * rw, rw, n, robot.nbodies,
                             parameter_names(robot, friction))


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


def build_base(W: np.ndarray, tol: float = 1e-8) -> BaseParameters:
    """Base parameters of a stacked regressor ``W (M, p)`` by QR with column pivoting.

    Args:
        W: ``(M, p)``.
        tol: relative rank tolerance: pivot ``k`` is independent if ``|R_kk| > tol |R_00|``.

    Raises:
        ModelError: ``W`` is zero (nothing excited).
    """
    p = W.shape[1]
    if W.shape[0] > p:  # W = Q0 R0 (fast, blocked), then pivot the small R0: W P = Q0 (R0 P) has R0's pivots
        W = np.linalg.qr(W, mode="r")
    _, R, piv = scipy.linalg.qr(W, mode="economic", pivoting=True)
    diag = np.abs(np.diag(R))
    if diag.size == 0 or diag[0] == 0:
        raise ModelError("the regressor is zero: the data excite no parameter")
    r = int(np.sum(diag > tol * diag[0]))
    R11, R12 = R[:r, :r], R[:r, r:p]
    beta = scipy.linalg.solve_triangular(R11, R12) if p > r else np.zeros((r, 0))
    s = np.linalg.svd(R11, compute_uv=False)
    return BaseParameters(piv[:r].copy(), piv[r:].copy(), beta, r, float(s[0] / s[-1]))


def compress(W: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(R, z)`` with ``||W x - b||^2 = ||R x - z||^2 + const`` for all ``x``: ``[W b] = Q [R z; 0 rho]``.

    ``R`` is ``(p, p)`` upper triangular (if ``M > p``; else ``W`` and ``b`` are returned), so every solve
    and the pivoted QR work on ``p`` rows whatever the number of samples. Column dependencies, condition
    numbers and least-squares solutions of ``R`` are those of ``W``.
    """
    p = W.shape[1]
    if W.shape[0] <= p:
        return W, b
    Rb = np.linalg.qr(np.column_stack([W, b]), mode="r")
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
    """
    if ridge < 0:
        raise ModelError(f"ridge must be >= 0, got {ridge}")
    if ridge == 0:
        return np.linalg.lstsq(W_base, b, rcond=None)[0]
    r = W_base.shape[1]
    m = W_base.shape[0] if n_rows is None else n_rows
    A = np.vstack([W_base / np.sqrt(m), np.sqrt(ridge) * np.eye(r)])
    return np.linalg.lstsq(A, np.concatenate([b / np.sqrt(m), np.zeros(r)]), rcond=None)[0]


def _random_states(robot: Any, n: int, seed: int = 12345) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    lo, hi = robot.bounded_position_limits((-np.pi, np.pi), big=10.0)
    q = rng.uniform(lo, hi, size=(n, robot.nq))
    if robot.nq != robot.nv:  # continuous joints (cos, sin): build valid configurations
        q = np.stack([np.asarray(pin.randomConfiguration(robot.model)) for _ in range(n)])
    return q, rng.standard_normal((n, robot.nv)), rng.standard_normal((n, robot.nv))


# ====================================================================== model
@register_model
class LinearModel(Model):
    """A fitted linear-regression model (see the module docstring for what each method provides).

    Attributes:
        theta_base: ``(r,)`` identified base parameters (friction coefficients included when excited).
        theta: ``(10 nbodies + nf,)`` a full realization (consistent: the physically valid solution; OLS /
            ridge: base values and zeros).
        base: the :class:`BaseParameters` basis.
        info: fit facts: ``rank``, ``condition_number``, ``structural``, ``rms_residual`` per joint, ...
    """

    type_name = "lr"

    def __init__(self, robot: Any, config: dict[str, Any], arrays: dict[str, np.ndarray]):
        super().__init__(robot, config)
        self.theta_base = np.asarray(arrays["theta_base"], dtype=float)
        self.theta = np.asarray(arrays["theta"], dtype=float)
        self.base = BaseParameters(np.asarray(arrays["base"], dtype=np.int64),
                                   np.asarray(arrays["dependent"], dtype=np.int64),
                                   np.asarray(arrays["beta"], dtype=float), int(len(arrays["base"])),
                                   float(self.config.get("info", {}).get("condition_number", np.nan)))
        self.info: dict[str, Any] = dict(self.config.get("info", {}))
        self.method = str(self.config.get("method", "ols"))
        self.friction = str(self.config.get("friction", "none"))
        self.friction_eps = float(self.config.get("friction_eps", 0.0))
        self._ni = 10 * robot.nbodies
        self.inertial = self.theta[: self._ni]
        self.friction_coefficients = self.theta[self._ni:]
        provides = {"tau"}
        self._robot_hat = None
        if self.method == "consistent":
            self._robot_hat = robot.with_parameters(self.inertial)
            provides |= {"mass_matrix", "coriolis", "coriolis_matrix", "gravity", "forward_dynamics", "energy"}
        elif self.info.get("structural", False):
            provides |= {"mass_matrix", "coriolis", "gravity", "forward_dynamics", "energy"}
        self.provides = frozenset(provides)

    # ------------------------------------------------------------------ predictions
    def friction_torque(self, qd: np.ndarray) -> np.ndarray:
        """``(N, nv)`` friction forces ``F(qd) phi`` [N m or N] (zero without friction columns)."""
        qd = self.robot._check(qd, self.robot.nv, "qd")
        F = friction_columns(qd, self.friction, self.friction_eps)
        return F @ self.friction_coefficients if F.shape[-1] else np.zeros(qd.shape)

    def predict(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> Prediction:
        if self._robot_hat is not None:
            tau = self._robot_hat.inverse_dynamics(q, qd, qdd) + self.friction_torque(qd)
        else:
            A = build_regressor(self.robot, q, qd, qdd, self.friction, self.friction_eps)
            tau = A[..., self.base.base] @ self.theta_base
        u = np.linalg.lstsq(self.robot.actuation, tau.reshape(-1, self.robot.nv).T, rcond=None)[0].T
        return Prediction(u=u.reshape(tau.shape[:-1] + (self.robot.nu,)), tau=tau)

    def _need(self, quantity: str, what: str) -> None:
        if not self.has(quantity):
            why = ("" if self.method == "consistent" else
                   f" (method {self.method!r}: the data's parameter dependencies are not the structural ones, "
                   "so the base parameters do not determine it)")
            raise self._missing(what + why)

    def _inertial_torque(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        return self.robot.regressor(q, qd, qdd) @ self.inertial

    def gravity(self, q: np.ndarray) -> np.ndarray:
        self._need("gravity", "gravity term")
        if self._robot_hat is not None:
            return self._robot_hat.gravity(q)
        z = np.zeros(np.shape(q)[:-1] + (self.robot.nv,))
        return self._inertial_torque(q, z, z)

    def coriolis(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        self._need("coriolis", "Coriolis term")
        if self._robot_hat is not None:
            return self._robot_hat.coriolis(q, qd)
        qd = np.asarray(qd, dtype=float)
        return self._inertial_torque(q, qd, np.zeros_like(qd)) - self.gravity(q)

    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``(N, nv, nv)`` Pinocchio's Coriolis matrix of the identified bodies (consistent fits only)."""
        if not self.has("coriolis_matrix"):
            raise self._missing("Coriolis matrix (only the physically consistent fit has bodies)")
        return self._robot_hat.coriolis_matrix(q, qd)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        self._need("mass_matrix", "mass matrix")
        if self._robot_hat is not None:
            return self._robot_hat.mass_matrix(q)
        q = self.robot._check(q, self.robot.nq, "q")
        lead, nv = q.shape[:-1], self.robot.nv
        z = np.zeros(lead + (nv,))
        g = self._inertial_torque(q, z, z)
        cols = [self._inertial_torque(q, z, np.broadcast_to(np.eye(nv)[k], lead + (nv,))) - g for k in range(nv)]
        H = np.stack(cols, axis=-1)
        return 0.5 * (H + np.swapaxes(H, -1, -2))

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray) -> np.ndarray:
        self._need("forward_dynamics", "forward model")
        tau = np.asarray(u, dtype=float) @ self.robot.actuation.T - self.friction_torque(qd)
        if self._robot_hat is not None:
            return self._robot_hat.forward_dynamics(q, qd, tau)
        H = self.mass_matrix(q)
        rhs = tau - self.coriolis(q, qd) - self.gravity(q)
        try:
            return np.linalg.solve(H, rhs[..., None])[..., 0]
        except np.linalg.LinAlgError:
            raise ModelError(f"model {self.name!r}: identified mass matrix is singular") from None

    def energy(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        self._need("energy", "energy")
        if self._robot_hat is not None:
            return self._robot_hat.kinetic_energy(q, qd) + self._robot_hat.potential_energy(q)
        r = self.robot
        lead, flat = r._inputs((q, r.nq, "q"), (qd, r.nv, "qd"))
        m, d = r.model, r.model.createData()
        out = np.array([(pin.computeKineticEnergyRegressor(m, d, qk, vk)
                         + pin.computePotentialEnergyRegressor(m, d, qk)) @ self.inertial for qk, vk in zip(*flat)])
        return out.reshape(lead)

    def pseudo_inertia_eigenvalues(self) -> np.ndarray:
        """``(nbodies, 4)`` eigenvalues of the pseudo-inertias of :attr:`theta` (all > 0: physically valid)."""
        return pseudo_inertia_eigenvalues(self.inertial)

    # ------------------------------------------------------------------ persistence
    def _save(self, directory: Path) -> None:
        np.savez(directory / "parameters.npz", theta_base=self.theta_base, theta=self.theta, base=self.base.base,
                 dependent=self.base.dependent, beta=self.base.beta)

    @classmethod
    def _load(cls, robot: Any, config: dict[str, Any], directory: Path) -> LinearModel:
        path = directory / "parameters.npz"
        if not path.is_file():
            raise ModelError(f"no parameters.npz in {directory}")
        with np.load(path) as f:
            arrays = {k: f[k] for k in ("theta_base", "theta", "base", "dependent", "beta")}
        return cls(robot, config, arrays)


# ====================================================================== identifier
_DEFAULTS: dict[str, Any] = {"method": "ols", "ridge": 1e-4, "friction": "none", "friction_eps": 0.0,
                             "tol": 1e-8, "target": "u", "joint_weights": None, "prior": None,
                             "prior_weight": 1e-10, "epsilon": 1e-8, "solver": "CLARABEL", "label": None}


class LinearRegression(Identifier):
    """Least squares on the rigid-body regressor (module docstring has the maths).

    Args:
        robot: the :class:`sysid.Robot`.
        method: ``"ols"``, ``"ridge"`` or ``"consistent"``.
        ridge: ``lambda`` of ridge regression on the base parameters (per-row-mean data term, so
            [(N m)^2 / parameter unit^2]; default ``1e-4``; used by ``method="ridge"`` only).
        friction: ``"none"``, ``"viscous"``, ``"coulomb"`` or ``"both"``: friction columns per joint.
        friction_eps: ``0`` for ``sign(qd)`` Coulomb columns, else ``tanh(qd / friction_eps)``.
        tol: relative rank tolerance of the pivoted QR.
        target: ``"u"`` (fit ``B u``, default) or ``"tau"`` (the dataset's generalized forces).
        joint_weights: ``(nv,)`` row weights per joint, or ``None``.
        prior: consistent method: parameters ``(10 nbodies,)`` or ``(p,)`` to regularize toward, ``"urdf"``
            for the robot's own, or ``None`` for zeros.
        prior_weight: consistent method: relative weight ``w`` of ``lambda ||theta - prior||^2``,
            ``lambda = w ||W||_F^2 / (M p)`` (see :func:`sysid.identifiers.consistent.solve_consistent`).
        epsilon: consistent method: ``J(theta_i) >= epsilon 1`` [kg m^2].
        solver: consistent method: cvxpy solver (``"CLARABEL"``, fallback ``"SCS"``).
        label: the model's display name (default ``"lr-<method>"``).

    Raises:
        ModelError: an unknown option or value.
    """

    name = "lr"
    #: the options it takes (:func:`sysid.identifiers.registry.make_identifier` drops the others).
    options = frozenset(_DEFAULTS)

    def __init__(self, robot: Any, **config: Any):
        cfg = {**_DEFAULTS, **config}  # unknown options are refused by Identifier.__init__ at the end
        if cfg["method"] not in METHODS:
            raise ModelError(f"unknown method {cfg['method']!r}; choose one of {', '.join(METHODS)}")
        if cfg["friction"] not in FRICTION:
            raise ModelError(f"unknown friction model {cfg['friction']!r}; choose one of {', '.join(FRICTION)}")
        if cfg["target"] not in ("u", "tau"):
            raise ModelError(f"target must be 'u' or 'tau', got {cfg['target']!r}")
        for key in ("ridge", "tol", "prior_weight", "epsilon", "friction_eps"):
            try:
                value = float(cfg[key])
            except (TypeError, ValueError):
                value = np.nan
            if not np.isfinite(value) or value < 0:
                raise ModelError(f"{key} must be a finite number >= 0, got {cfg[key]!r}")
            cfg[key] = value
        try:
            if isinstance(cfg["prior"], (np.ndarray, list, tuple)):
                cfg["prior"] = np.asarray(cfg["prior"], dtype=float).tolist()
            if cfg["joint_weights"] is not None:
                cfg["joint_weights"] = np.asarray(cfg["joint_weights"], dtype=float).tolist()
        except (TypeError, ValueError):
            raise ModelError("prior and joint_weights must be arrays of numbers") from None
        super().__init__(robot, **cfg)

    def _prior(self, p: int) -> np.ndarray:
        prior = self.config["prior"]
        if prior is None:
            return np.zeros(p)
        if isinstance(prior, str):
            if prior != "urdf":
                raise ModelError(f"prior must be None, 'urdf' or an array, got {prior!r}")
            prior = self.robot.parameters
        prior = np.asarray(prior, dtype=float)
        ni = 10 * self.robot.nbodies
        if prior.shape == (ni,):
            prior = np.concatenate([prior, np.zeros(p - ni)])
        if prior.shape != (p,) or not np.all(np.isfinite(prior)):
            raise ModelError(f"prior must have shape ({ni},) or ({p},) and be finite, got {prior.shape}")
        return prior

    def fit(self, dataset: Any, progress: bool = False) -> LinearModel:
        """Fit on ``dataset`` (of :attr:`robot`); returns a :class:`LinearModel`.

        Raises:
            DatasetError: the dataset is of another robot.
            ModelError: nothing excited, or the consistent solve failed.
        """
        t0 = time.perf_counter()
        robot, cfg = self.robot, self.config
        dataset.check_robot(robot)
        target = dataset.u @ robot.actuation.T if cfg["target"] == "u" else dataset.tau
        prob = build_problem(robot, dataset.q, dataset.qd, dataset.qdd, target, cfg["friction"],
                             float(cfg["friction_eps"]), cfg["joint_weights"])
        R, z = compress(prob.W, prob.b)
        basis = build_base(R, float(cfg["tol"]))
        p = prob.W.shape[1]
        # structural rank: the same columns at random states (does the data excite all it could?)
        n_rand = max(32, 3 * p // robot.nv + 8)
        Wr = build_problem(robot, *_random_states(robot, n_rand), np.zeros((n_rand, robot.nv)), cfg["friction"],
                           float(cfg["friction_eps"])).W
        structural_rank = build_base(Wr, float(cfg["tol"])).rank
        M = prob.W.shape[0]
        info: dict[str, Any] = {"rank": basis.rank, "n_parameters": p, "structural_rank": structural_rank,
                                "structural": bool(basis.rank == structural_rank), "samples": prob.n_samples,
                                "rows": int(prob.W.shape[0]), "condition_number": basis.condition_number,
                                "base_columns": [prob.names[k] for k in basis.base]}
        if cfg["method"] == "consistent":
            nf = p - 10 * robot.nbodies
            sol = solve_consistent(R, z, M, robot.nbodies, np.ones(nf, dtype=bool), self._prior(p),
                                   float(cfg["prior_weight"]), float(cfg["epsilon"]), str(cfg["solver"]))
            theta = sol.theta
            theta_base = basis.project(theta)
            info.update({"solver": sol.solver, "status": sol.status, "objective": sol.objective,
                         "min_pseudo_inertia_eigenvalue": sol.min_eigenvalue})
            resid = prob.W @ theta - prob.b
        else:
            theta_base = solve_least_squares(R[:, basis.base], z,
                                             float(cfg["ridge"]) if cfg["method"] == "ridge" else 0.0, M)
            theta = basis.realize(theta_base, p)
            resid = prob.W[:, basis.base] @ theta_base - prob.b
        resid = (resid / prob.row_weights).reshape(prob.n_samples, robot.nv)
        info["rms_residual"] = np.sqrt(np.mean(resid ** 2, axis=0)).tolist()
        info["fit_seconds"] = time.perf_counter() - t0
        config = {**cfg, "label": cfg["label"] or f"lr-{cfg['method']}", "info": info}
        arrays = {"theta_base": theta_base, "theta": theta, "base": basis.base, "dependent": basis.dependent,
                  "beta": basis.beta}
        return LinearModel(robot, config, arrays)
