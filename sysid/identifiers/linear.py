r"""Linear regression identifiers: OLS / ridge on the base parameters, and the physically consistent LMI fit.

The maths of the regression (the columns ``[Y(q, qd, qdd) D(qd, qdd)]`` and their names, ``D`` the drive
model's friction, torque offsets and rotor inertia (:class:`sysid.robot.regression.DriveModel`), the stacked problem
``W x ~ b``, the base parameters ``theta_b = theta_1 + beta theta_2`` by pivoted QR, ``compress`` and the
least-squares solves) is in :mod:`sysid.robot.regression`; this module fits and wraps it as identifiers.

**Fit.** ``W`` is built from the dataset (targets ``B u``, or ``tau``), compressed to its ``p x p`` factor,
and its base columns found with the relative rank tolerance ``tol``. OLS solves
``min ||W_1 theta_b - b||^2``; ridge solves ``min (1/M)||W_1 theta_b - b||^2 + lambda ||theta_b||^2``. The
condition number ``cond(W_1) = cond(R11)`` is reported in the model's :attr:`LinearModel.info` (and
``config.json``). For OLS and ridge the stored full vector is *one realization*: ``theta_1 = theta_b``,
``theta_2 = 0`` (not physical in general: a link may get zero or negative mass; it reproduces
``W_1 theta_b`` exactly).

**Drive model.** Options left at ``None`` follow the data: measured data (``meta["source"] ==
"measured"``) get viscous + Coulomb friction (smooth, ``tanh``) and a torque offset per joint, and a rotor
inertia per motor when the importer's drive record (``meta["drive"]``) has a motor-side transmission;
friction is then per motor through the transmission (so the TX40's coupled wrist motor acts on joints 5
and 6). Simulated data get none of them (the rigid body alone, as before).

**Physically consistent.** With ``method="consistent"`` the full standard parameters are fitted under
the LMI "every link's pseudo-inertia ``J(theta_i) >= eps 1``", friction and rotor inertia ``>= 0`` and
optional bounds, regularized toward the URDF's parameters (``prior="urdf"``, weight
:data:`PRIOR_WEIGHT`), and the solution is verified; see :mod:`sysid.identifiers.consistent` (and why an
LMI was chosen).

**Identifiability.** ``info["sigma"]`` and ``info["percent_sigma"]`` hold the base parameters' standard
deviations and relative standard deviations (:func:`sysid.robot.regression.parameter_uncertainty`),
:meth:`LinearModel.identifiability` the table, ``info["condition_number"]`` ``cond(W_1)``.

**What the models give.** ``tau`` and ``u = (B^T B)^{-1} B^T tau`` always. The consistent model, whose
parameters are a physically valid set, also gives ``H``, ``c``, ``g``, forward dynamics (ABA) and energy
through Pinocchio (:meth:`sysid.Robot.with_parameters`). For OLS/ridge the dynamics functions ``H(q)``,
``c``, ``g`` are determined by ``theta_b`` only if the data's column dependencies are the structural ones
(checked at fit time against the regressor at random states: ``info["structural"]``, see
:func:`sysid.robot.regression.structural_rank`); then they are computed from the regressor with the
realization above (``H`` need not be positive definite!), and the energy (from
:meth:`sysid.Robot.energy_regressor`) up to a constant; otherwise only ``tau`` is available. ``c`` and
``g`` never contain friction; ``tau`` and the forward dynamics do. ``H`` includes the rotor inertia
``R^T diag(Ia) R`` (the diagonal part is what Pinocchio's ``armature`` can hold; a coupled motor's is not).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from sysid.errors import ModelError
from sysid.identifiers.base import Identifier, Model, Prediction, register_model
from sysid.identifiers.consistent import (
    Bounds,
    pseudo_inertia_eigenvalues,
    solve_consistent,
)
from sysid.identifiers.drive_options import (
    DRIVE_DEFAULTS,
    check_drive_options,
    resolve_drive,
    resolve_transmission,
)
from sysid.robot.regression import (
    RANK_TOL,
    BaseParameters,
    DriveModel,
    build_base,
    build_problem,
    build_regressor,
    compress,
    parameter_uncertainty,
    solve_least_squares,
    structural_rank,
)

if TYPE_CHECKING:
    from sysid.data.dataset import Dataset
    from sysid.robot.robot import Robot

__all__ = ["LinearRegression", "LinearModel", "METHODS", "PRIOR_WEIGHT", "LINEAR_DEFAULTS"]

#: the solve methods of :class:`LinearRegression`.
METHODS = ("ols", "ridge", "consistent")
#: default relative weight of the prior of the consistent fit (see :class:`LinearRegression`, ``prior_weight``).
PRIOR_WEIGHT = 0.1
#: the regularization weight without a prior (toward zero) and of the drive coefficients: only picks one
#: realization among equally good fits.
_TINY_WEIGHT = 1e-10


# ====================================================================== model
@register_model
class LinearModel(Model):
    """A fitted linear-regression model (see the module docstring for what each method provides).

    Attributes:
        theta_base: ``(r,)`` identified base parameters (drive coefficients included when excited).
        theta: ``(10 nbodies + nd,)`` a full realization (consistent: the physically valid solution; OLS /
            ridge: base values and zeros).
        base: the :class:`BaseParameters` basis.
        drive: the :class:`~sysid.robot.regression.DriveModel` of the drive columns.
        inertial: ``(10 nbodies,)`` the rigid-body part of :attr:`theta`.
        drive_parameters: ``(nd,)`` the drive part (order of ``drive.names``; alias ``friction_coefficients``).
        info: fit facts: ``rank``, ``condition_number``, ``structural``, ``rms_residual`` per joint,
            ``parameter_names``, ``base_columns`` with their ``sigma`` and ``percent_sigma``, ...

    ``mass_matrix`` *includes* the rotor inertia: it is ``H(q) + R^T diag(Ia) R``, the inertia the forward
    dynamics inverts (:meth:`rigid_mass_matrix` is ``H(q)`` alone, :meth:`rotor_mass_matrix` the drive part).
    ``gravity`` and ``coriolis`` are rigid-body only; the friction and torque offsets are in ``tau`` and the
    forward dynamics (:meth:`drive_torque`), the rotor's kinetic energy ``qd^T R^T diag(Ia) R qd / 2`` in
    ``energy``.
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
        if self.config.get("drive_model") is not None:
            self.drive = DriveModel.from_dict(self.config["drive_model"])
        else:  # saved before the drive model: joint-side friction of the given name
            self.drive = DriveModel(friction=str(self.config.get("friction") or "none"),
                                    friction_eps=float(self.config.get("friction_eps") or 0.0), friction_side="joint")
        self.friction, self.friction_eps = self.drive.friction, self.drive.friction_eps
        self._ni = 10 * robot.nbodies
        self.inertial = self.theta[: self._ni]
        self.drive_parameters = self.theta[self._ni:]
        self.friction_coefficients = self.drive_parameters
        self._rotor = self.drive.rotor_mass_matrix(self.drive_parameters, robot.nv)
        provides = {"tau"}
        self._robot_hat = None
        if self.method == "consistent":
            self._robot_hat = robot.with_parameters(self.inertial)
            provides |= {"mass_matrix", "coriolis", "coriolis_matrix", "gravity", "forward_dynamics", "energy"}
        elif self.info.get("structural", False):
            provides |= {"mass_matrix", "coriolis", "gravity", "forward_dynamics", "energy"}
        self.provides = frozenset(provides)

    # ------------------------------------------------------------------ predictions
    def drive_torque(self, qd: np.ndarray, qdd: np.ndarray | None = None) -> np.ndarray:
        """``(N, nv)`` drive forces ``D(qd, qdd) phi`` [N m or N].

        Friction and offsets, plus the rotor inertia's ``R^T diag(Ia) R qdd`` when ``qdd`` is given (zero without drive
        columns).
        """
        qd = self.robot.check_velocities(qd)
        qdd = np.zeros(qd.shape) if qdd is None else np.asarray(qdd, dtype=float)
        D = self.drive.columns(qd, qdd)
        return D @ self.drive_parameters if D.shape[-1] else np.zeros(qd.shape)

    def friction_torque(self, qd: np.ndarray) -> np.ndarray:
        """``(N, nv)`` the velocity-dependent drive forces: friction and torque offsets [N m or N]."""
        return self.drive_torque(qd)

    def rotor_mass_matrix(self) -> np.ndarray:
        """``(nv, nv)`` ``R^T diag(Ia) R``, the identified rotor inertia seen at the joints (zero without it)."""
        return self._rotor.copy()

    def rigid_mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """``(N, nv, nv)`` the rigid-body ``H(q)`` alone (without the rotor inertia)."""
        return self.mass_matrix(q) - self._rotor

    def identifiability(self):
        """The base parameters as a :class:`pandas.DataFrame`: ``name``, ``value``, ``sigma``, ``percent_sigma``.

        See :func:`sysid.robot.regression.parameter_uncertainty`.
        """
        import pandas as pd

        n = len(self.theta_base)
        names = self.info.get("base_columns") or [f"base_{k}" for k in range(n)]
        sigma = self.info.get("sigma") or [np.nan] * n
        pct = self.info.get("percent_sigma") or [np.nan] * n
        return pd.DataFrame({"name": names, "value": self.theta_base, "sigma": np.asarray(sigma, dtype=float),
                             "percent_sigma": np.asarray(pct, dtype=float)})

    def predict(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> Prediction:
        """``tau = Y_b(q, qd, qdd) theta_b`` ``(N, nv)`` (drive forces included) and ``u = B^+ tau`` ``(N, nu)``."""
        if self._robot_hat is not None:
            tau = self._robot_hat.inverse_dynamics(q, qd, qdd) + self.drive_torque(qd, qdd)
        else:
            A = build_regressor(self.robot, q, qd, qdd, self.drive)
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
        """``(N, nv)`` gravity torque ``g(q)`` of the identified bodies [N m or N]."""
        self._need("gravity", "gravity term")
        if self._robot_hat is not None:
            return self._robot_hat.gravity(q)
        z = np.zeros(np.shape(q)[:-1] + (self.robot.nv,))
        return self._inertial_torque(q, z, z)

    def coriolis(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``(N, nv)`` Coriolis and centrifugal forces ``c(q, qd)`` of the identified bodies [N m or N]."""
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
        """``(N, nv, nv)`` ``H(q) + R^T diag(Ia) R`` (rotor inertia included, see the class docstring)."""
        self._need("mass_matrix", "mass matrix")
        if self._robot_hat is not None:
            return self._robot_hat.mass_matrix(q) + self._rotor
        return self._regressor_terms(q)[0]

    def _regressor_terms(self, q: np.ndarray, qd: np.ndarray | None = None
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """``(H + rotor, g, c or None)`` of the OLS / ridge realization from one batched regressor call.

        ``g = Y(q, 0, 0) theta``, the columns ``H e_k = Y(q, 0, e_k) theta - g`` (symmetrized) and, given ``qd``,
        ``c = Y(q, qd, 0) theta - g``: the ``nv + 1`` (or ``nv + 2``) evaluations per state stacked into one call
        (the per-call overhead, not Pinocchio, dominates small batches such as a rollout's).
        """
        q = self.robot.check_positions(q)
        lead, nv = q.shape[:-1], self.robot.nv
        qf = q.reshape(-1, q.shape[-1])
        vf = None if qd is None else np.broadcast_to(np.asarray(qd, dtype=float), lead + (nv,)).reshape(-1, nv)
        n = qf.shape[0]
        k = nv + 1 + (qd is not None)
        H, g = np.empty((n, nv, nv)), np.empty((n, nv))
        c = None if qd is None else np.empty((n, nv))
        step = max(1, 4096 // k)  # bounds the regressor's memory: (k * step, nv, 10 nbodies)
        for a in range(0, n, step):
            qa = qf[a: a + step]
            m = len(qa)
            acc = np.zeros((k, m, nv))
            acc[1: nv + 1] = np.eye(nv)[:, None, :]
            vel = np.zeros((k, m, nv))
            if vf is not None:
                vel[-1] = vf[a: a + step]
            tau = self._inertial_torque(np.broadcast_to(qa, (k,) + qa.shape), vel, acc)
            g[a: a + m] = tau[0]
            H[a: a + m] = np.moveaxis(tau[1: nv + 1] - tau[0], 0, -1)
            if c is not None:
                c[a: a + m] = tau[-1] - tau[0]
        H = 0.5 * (H + np.swapaxes(H, -1, -2)) + self._rotor
        return (H.reshape(lead + (nv, nv)), g.reshape(lead + (nv,)),
                None if c is None else c.reshape(lead + (nv,)))

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``(N, nv)`` ``qdd = (H + R^T diag(Ia) R)^-1 (B u - tau_f(qd) - c - g)`` for inputs ``u`` ``(N, nu)``."""
        self._need("forward_dynamics", "forward model")
        tau = np.asarray(u, dtype=float) @ self.robot.actuation.T - self.friction_torque(qd)
        if self._robot_hat is not None and not self._rotor.any():
            return self._robot_hat.forward_dynamics(q, qd, tau)
        if self._robot_hat is not None:
            H, rhs = self.mass_matrix(q), tau - self.coriolis(q, qd) - self.gravity(q)
        else:
            H, g, c = self._regressor_terms(q, qd)
            rhs = tau - c - g
        try:
            return np.linalg.solve(H, rhs[..., None])[..., 0]
        except np.linalg.LinAlgError:
            raise ModelError(f"model {self.name!r}: identified mass matrix is singular") from None

    def energy(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``(N,)`` total energy ``T + V`` of the identified bodies plus the rotors' kinetic energy [J]."""
        self._need("energy", "energy")
        if self._robot_hat is not None:
            rigid = self._robot_hat.kinetic_energy(q, qd) + self._robot_hat.potential_energy(q)
        else:
            rigid = self.robot.energy_regressor(q, qd) @ self.inertial
        qd = np.asarray(qd, dtype=float)
        return rigid + 0.5 * np.einsum("...i,ij,...j->...", qd, self._rotor, qd)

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
#: the options of :class:`LinearRegression` and their defaults (the drive ones:
#: :data:`sysid.identifiers.drive_options.DRIVE_DEFAULTS`).
LINEAR_DEFAULTS: dict[str, Any] = {"method": "ols", "ridge": 1e-4, **DRIVE_DEFAULTS, "tol": RANK_TOL, "target": "u",
                                   "joint_weights": None, "prior": "urdf", "prior_weight": None, "epsilon": 1e-8,
                                   "solver": "CLARABEL", "mass_range": None, "total_mass": None, "com_box": None,
                                   "label": None}


def _pairs(value: Any, n: int, what: str, width: int) -> np.ndarray | None:
    """``value`` as ``(n, 2, width)`` ranges (one ``[lo, hi]`` for all, or one per body; ``None`` for none)."""
    if value is None:
        return None
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ModelError(f"{what} must be [lo, hi] numbers (or one pair per link)") from None
    shape = (2, width) if width > 1 else (2,)
    if a.shape == shape:
        a = np.broadcast_to(a, (n,) + shape).copy()
    if a.shape != (n,) + shape:
        raise ModelError(f"{what} must have shape {shape} or {(n,) + shape}, got {a.shape}")
    lo, hi = a[:, 0], a[:, 1]
    lo[np.isnan(lo)], hi[np.isnan(hi)] = -np.inf, np.inf          # nan: no bound on that side
    if np.any(a[:, 0] > a[:, 1]):
        raise ModelError(f"{what}: a lower bound is above its upper bound")
    return a


class LinearRegression(Identifier):
    """Least squares on the rigid-body regressor and the drive model (module docstring has the maths).

    The drive options left at ``None`` follow the data: on measured data (``dataset.meta["source"] ==
    "measured"``) viscous + Coulomb friction and torque offsets are on, and rotor inertia when the dataset's
    drive (written by the importer) has a transmission; on simulated data all are off (the rigid body alone).

    Args:
        robot: the :class:`sysid.Robot`.
        method: ``"ols"``, ``"ridge"`` or ``"consistent"``.
        ridge: ``lambda`` of ridge regression on the base parameters (per-row-mean data term, so
            [(N m)^2 / parameter unit^2]; default ``1e-4``; used by ``method="ridge"`` only).
        friction: ``"none"``, ``"viscous"``, ``"coulomb"``, ``"both"``, or ``None`` (by the data, see above).
        friction_eps: Coulomb smoothing ``tanh(qd / eps)`` [rad/s of the joint], default
            :data:`~sysid.robot.regression.FRICTION_EPS` (0.01); ``0`` for ``sign(qd)``.
        friction_side: ``"auto"`` (per motor through the transmission when there is one, else per joint),
            ``"joint"`` or ``"motor"``.
        offset: a constant torque offset per joint (``None``: by the data).
        rotor_inertia: a rotor inertia per motor, ``R^T diag(Ia) R qdd`` (``None``: by the data).
        drive: the transmission ``R`` (``theta_motor = R q``): ``"auto"`` (from ``dataset.meta["drive"]``
            when it is motor side, mapped to the robot's joint order with its signs), ``"none"`` (``R = 1``),
            a drive record of that form (``Drive.to_meta()`` of a drive file) or an ``(nm, nv)`` matrix.
        drive_joints: joint names that get drive terms (``None``: all).
        tol: relative rank tolerance of the pivoted QR (default :data:`sysid.robot.regression.RANK_TOL`).
        target: ``"u"`` (fit ``B u``, default) or ``"tau"`` (the dataset's generalized forces).
        joint_weights: ``(nv,)`` row weights per joint, or ``None``.
        prior: consistent method: ``"urdf"`` (default: the robot's own inertial parameters), parameters
            ``(10 nbodies,)`` or ``(p,)``, or ``None`` for zeros. Drive coefficients have prior 0.
        prior_weight: consistent method: relative weight ``w > 0`` of the prior, per parameter
            ``w ||W e_k||^2 / M (theta_k - prior_k)^2`` (see :func:`sysid.identifiers.consistent.solve_consistent`).
            Default with a prior :data:`PRIOR_WEIGHT` = 0.1, by this rule: along a parameter whose column the
            data excite independently of the others the fit moves ``1 / (1 + w)`` (91 %) of the way from the
            prior to the data's least-squares value; a direction the data excite by less than ``w`` = 10 % of its
            columns' power (a poorly identified one, large ``%sigma``) stays near the prior. Smaller weights let
            noise move such parameters (on the TX40 log ``w = 1e-3`` sends link 6's mass from CAD 0.2 kg to 0).
            Without a prior ``1e-10`` (picks one realization). Drive coefficients always get ``1e-10``.
        epsilon: consistent method: ``J(theta_i) >= epsilon 1`` [kg m^2], verified after the solve.
        solver: consistent method: cvxpy solver tried first (``"CLARABEL"``; retried tighter, then ``"SCS"``).
        mass_range: consistent method: ``[lo, hi]`` [kg] for every link, or one pair per link (``nan``: none).
        total_mass: consistent method: ``[lo, hi]`` [kg] of the links' summed mass.
        com_box: consistent method: ``[[xlo, ylo, zlo], [xhi, yhi, zhi]]`` [m] box of every link's centre of
            mass in its joint frame, or one per link.
        label: the model's display name (default ``"lr-<method>"``).

    Raises:
        ModelError: an unknown option or value; bounds that exclude the URDF's own parameters (naming the link).
    """

    name = "lr"
    #: the options it takes (:func:`sysid.identifiers.registry.make_identifier` drops the others).
    options = frozenset(LINEAR_DEFAULTS)

    def __init__(self, robot: Robot, **config: Any):
        cfg = {**LINEAR_DEFAULTS, **config}  # unknown options are refused by Identifier.__init__ at the end
        if cfg["method"] not in METHODS:
            raise ModelError(f"unknown method {cfg['method']!r}; choose one of {', '.join(METHODS)}")
        if cfg["target"] not in ("u", "tau"):
            raise ModelError(f"target must be 'u' or 'tau', got {cfg['target']!r}")
        for key in ("ridge", "tol", "epsilon") + (("prior_weight",) if cfg["prior_weight"] is not None
                                                                   else ()):
            try:
                value = float(cfg[key])
            except (TypeError, ValueError):
                value = np.nan
            if not np.isfinite(value) or value < 0:
                raise ModelError(f"{key} must be a finite number >= 0, got {cfg[key]!r}")
            cfg[key] = value
        if cfg["prior_weight"] is not None and cfg["prior_weight"] <= 0:
            raise ModelError(f"prior_weight must be > 0, got {cfg['prior_weight']!r}")
        check_drive_options(robot, cfg)
        try:
            if isinstance(cfg["prior"], (np.ndarray, list, tuple)):
                cfg["prior"] = np.asarray(cfg["prior"], dtype=float).tolist()
            if cfg["joint_weights"] is not None:
                cfg["joint_weights"] = np.asarray(cfg["joint_weights"], dtype=float).tolist()
        except (TypeError, ValueError):
            raise ModelError("prior and joint_weights must be arrays of numbers") from None
        nb = robot.nbodies
        mass = _pairs(cfg["mass_range"], nb, "mass_range", 1)
        com = _pairs(cfg["com_box"], nb, "com_box", 3)
        total = None
        if cfg["total_mass"] is not None:
            total = _pairs(cfg["total_mass"], 1, "total_mass", 1)[0]
        for key, v in (("mass_range", mass), ("com_box", com), ("total_mass", total)):
            cfg[key] = None if v is None else v.tolist()
        self._bounds = Bounds(mass=mass, total_mass=None if total is None else (float(total[0]), float(total[1])),
                              com=com)
        if not self._bounds.empty:
            bad = self._bounds.violations(robot.parameters, list(robot.joint_names))
            if bad:
                raise ModelError(f"the bounds exclude the URDF's own parameters: {bad[0]}")
        super().__init__(robot, **cfg)

    # ------------------------------------------------------------------ drive model
    def transmission(self, dataset: Dataset | None = None) -> np.ndarray | None:
        """The transmission ``R`` ``(nm, nv)`` the fit uses (``None``: none, ``R = 1``).

        ``drive="auto"``: from ``dataset.meta["drive"]`` (the importer's :meth:`~sysid.data.logs.Drive.to_meta`)
        when it is motor side: ``theta = R_drive S (q + offsets)``, so ``R = R_drive S`` on the drive's joints
        (the robot's other joints keep ``R = 1`` rows); see
        :func:`sysid.identifiers.drive_options.resolve_transmission`.

        Raises:
            ModelError: the dataset's drive names joints the robot does not have, or is malformed.
        """
        return resolve_transmission(self.robot, self.config, dataset)

    def drive_model(self, dataset: Dataset | None = None) -> DriveModel:
        """The :class:`~sysid.robot.regression.DriveModel` the fit on ``dataset`` uses (defaults resolved)."""
        return resolve_drive(self.robot, self.config, dataset)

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

    def _weights(self, p: int) -> np.ndarray:
        cfg, ni = self.config, 10 * self.robot.nbodies
        w = cfg["prior_weight"]
        if w is None:
            w = PRIOR_WEIGHT if cfg["prior"] is not None else _TINY_WEIGHT
        out = np.full(p, _TINY_WEIGHT)
        out[:ni] = float(w)
        return out

    def fit(self, dataset: Dataset, progress: bool = False) -> LinearModel:
        """Fit on ``dataset`` (of :attr:`robot`); returns a :class:`LinearModel`.

        Raises:
            DatasetError: the dataset is of another robot.
            ModelError: nothing excited, or the consistent solve failed or was not verified.
        """
        t0 = time.perf_counter()
        robot, cfg = self.robot, self.config
        dataset.check_robot(robot)
        drive = self.drive_model(dataset)
        target = dataset.u @ robot.actuation.T if cfg["target"] == "u" else dataset.tau
        prob = build_problem(robot, dataset.q, dataset.qd, dataset.qdd, target, drive,
                             joint_weights=cfg["joint_weights"])
        R, z = compress(prob.W, prob.b)
        basis = build_base(R, float(cfg["tol"]))
        p = prob.W.shape[1]
        # structural rank: the same columns at random states (does the data excite all it could?)
        structural = structural_rank(robot, drive, tol=float(cfg["tol"]))
        M = prob.W.shape[0]
        info: dict[str, Any] = {"rank": basis.rank, "n_parameters": p, "structural_rank": structural,
                                "structural": bool(basis.rank == structural), "samples": prob.n_samples,
                                "rows": int(prob.W.shape[0]), "condition_number": basis.condition_number,
                                "parameter_names": list(prob.names),
                                "base_columns": [prob.names[k] for k in basis.base]}
        if cfg["method"] == "consistent":
            sol = solve_consistent(R, z, M, robot.nbodies, drive.nonnegative(list(robot.joint_names)),
                                   self._prior(p), self._weights(p), float(cfg["epsilon"]), str(cfg["solver"]),
                                   self._bounds, list(robot.joint_names))
            theta = sol.theta
            theta_base = basis.project(theta)
            info.update({"solver": sol.solver, "status": sol.status, "objective": sol.objective,
                         "min_pseudo_inertia_eigenvalue": sol.min_eigenvalue, "verified": True,
                         "solver_attempts": sol.attempts})
            resid = prob.W @ theta - prob.b
        else:
            theta_base = solve_least_squares(R[:, basis.base], z,
                                             float(cfg["ridge"]) if cfg["method"] == "ridge" else 0.0, M)
            theta = basis.realize(theta_base, p)
            resid = prob.W[:, basis.base] @ theta_base - prob.b
        sigma, pct = parameter_uncertainty(R[:, basis.base], theta_base, float(resid @ resid), M)
        info["sigma"], info["percent_sigma"] = sigma.tolist(), pct.tolist()
        resid = (resid / prob.row_weights).reshape(prob.n_samples, robot.nv)
        info["rms_residual"] = np.sqrt(np.mean(resid ** 2, axis=0)).tolist()
        info["fit_seconds"] = time.perf_counter() - t0
        config = {**cfg, "label": cfg["label"] or f"lr-{cfg['method']}", "drive_model": drive.to_dict(),
                  "info": info}
        arrays = {"theta_base": theta_base, "theta": theta, "base": basis.base, "dependent": basis.dependent,
                  "beta": basis.beta}
        return LinearModel(robot, config, arrays)
