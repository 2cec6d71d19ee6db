r"""Linear regression identifiers: OLS / ridge on the base parameters, and the physically consistent LMI fit.

The maths of the regression (the columns ``[Y(q, qd, qdd) F(qd)]`` and their names, the stacked problem
``W x ~ b``, the base parameters ``theta_b = theta_1 + beta theta_2`` by pivoted QR, ``compress`` and the
least-squares solves) is in :mod:`sysid.robot.regression`; this module fits and wraps it as identifiers.

**Fit.** ``W`` is built from the dataset (targets ``B u``, or ``tau``), compressed to its ``p x p`` factor,
and its base columns found with the relative rank tolerance ``tol``. OLS solves
``min ||W_1 theta_b - b||^2``; ridge solves ``min (1/M)||W_1 theta_b - b||^2 + lambda ||theta_b||^2``. The
condition number ``cond(W_1) = cond(R11)`` is reported in the model's :attr:`LinearModel.info` (and
``config.json``). For OLS and ridge the stored full vector is *one realization*: ``theta_1 = theta_b``,
``theta_2 = 0`` (not physical in general: a link may get zero or negative mass; it reproduces
``W_1 theta_b`` exactly).

**Physically consistent.** With ``method="consistent"`` the full standard parameters are fitted under
the LMI "every link's pseudo-inertia ``J(theta_i) >= eps 1``" and ``phi >= 0``, with a small
regularization toward a prior; see :mod:`sysid.identifiers.consistent` (and why an LMI was chosen).

**What the models give.** ``tau`` and ``u = (B^T B)^{-1} B^T tau`` always. The consistent model, whose
parameters are a physically valid set, also gives ``H``, ``c``, ``g``, forward dynamics (ABA) and energy
through Pinocchio (:meth:`sysid.Robot.with_parameters`). For OLS/ridge the dynamics functions ``H(q)``,
``c``, ``g`` are determined by ``theta_b`` only if the data's column dependencies are the structural ones
(checked at fit time against the regressor at random states: ``info["structural"]``, see
:func:`sysid.robot.regression.structural_rank`); then they are computed from the regressor with the
realization above (``H`` need not be positive definite!), and the energy (from
:meth:`sysid.Robot.energy_regressor`) up to a constant; otherwise only ``tau`` is available. ``c`` and
``g`` never contain friction; ``tau`` and the forward dynamics do.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from sysid.errors import ModelError
from sysid.identifiers.base import Identifier, Model, Prediction, register_model
from sysid.identifiers.consistent import pseudo_inertia_eigenvalues, solve_consistent
from sysid.robot.regression import (FRICTION, RANK_TOL, BaseParameters, build_base, build_problem, build_regressor,
                                    compress, friction_columns, solve_least_squares, structural_rank)

if TYPE_CHECKING:
    from sysid.data.dataset import Dataset
    from sysid.robot.robot import Robot

__all__ = ["LinearRegression", "LinearModel", "METHODS"]

#: the solve methods of :class:`LinearRegression`.
METHODS = ("ols", "ridge", "consistent")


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

    def __init__(self, robot: Robot, config: dict[str, Any], arrays: dict[str, np.ndarray]):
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
        qd = self.robot.check_velocities(qd)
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
        q = self.robot.check_positions(q)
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
        return self.robot.energy_regressor(q, qd) @ self.inertial

    def pseudo_inertia_eigenvalues(self) -> np.ndarray:
        """``(nbodies, 4)`` eigenvalues of the pseudo-inertias of :attr:`theta` (all > 0: physically valid)."""
        return pseudo_inertia_eigenvalues(self.inertial)

    # ------------------------------------------------------------------ persistence
    def _save(self, directory: Path) -> None:
        np.savez(directory / "parameters.npz", theta_base=self.theta_base, theta=self.theta, base=self.base.base,
                 dependent=self.base.dependent, beta=self.base.beta)

    @classmethod
    def _load(cls, robot: Robot, config: dict[str, Any], directory: Path) -> LinearModel:
        path = directory / "parameters.npz"
        if not path.is_file():
            raise ModelError(f"no parameters.npz in {directory}")
        with np.load(path) as f:
            arrays = {k: f[k] for k in ("theta_base", "theta", "base", "dependent", "beta")}
        return cls(robot, config, arrays)


# ====================================================================== identifier
_DEFAULTS: dict[str, Any] = {"method": "ols", "ridge": 1e-4, "friction": "none", "friction_eps": 0.0,
                             "tol": RANK_TOL, "target": "u", "joint_weights": None, "prior": None,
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
        tol: relative rank tolerance of the pivoted QR (default :data:`sysid.robot.regression.RANK_TOL`).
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

    def __init__(self, robot: Robot, **config: Any):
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

    def fit(self, dataset: Dataset, progress: bool = False) -> LinearModel:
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
        structural = structural_rank(robot, cfg["friction"], float(cfg["friction_eps"]), float(cfg["tol"]))
        M = prob.W.shape[0]
        info: dict[str, Any] = {"rank": basis.rank, "n_parameters": p, "structural_rank": structural,
                                "structural": bool(basis.rank == structural), "samples": prob.n_samples,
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
