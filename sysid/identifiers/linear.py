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

**What the model gives** (H, c, g, forward dynamics, energy, depending on the method): see
:mod:`sysid.identifiers.linear_model`.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np

from sysid.errors import ModelError
from sysid.identifiers.base import Identifier
from sysid.identifiers.consistent import (
    Bounds,
    bodies_at_bound,
    realizability_margin,
    solve_consistent,
)
from sysid.identifiers.drive_options import (
    DRIVE_DEFAULTS,
    check_drive_options,
    resolve_drive,
    resolve_transmission,
)
from sysid.identifiers.linear_model import LinearModel
from sysid.robot.regression import (
    RANK_TOL,
    DriveModel,
    build_base,
    build_problem,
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
        self.check_robot_argument(robot)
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
        if isinstance(cfg["prior"], str) and cfg["prior"] != "urdf":      # refused now, not at the consistent fit
            raise ModelError(f"prior must be None, 'urdf' or an array, got {cfg['prior']!r}")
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
            DatasetError: no Dataset (a file path, an array), or one of another robot.
            ModelError: nothing excited, or the consistent solve failed or was not verified.
        """
        t0 = time.perf_counter()
        robot, cfg = self.robot, self.config
        self.check_dataset(dataset, ("q", "qd", "qdd", "u" if cfg["target"] == "u" else "tau"))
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
            # the unconstrained least-squares base parameters beside them: how far the constraint (and the prior)
            # moved each one, in its own standard deviation, and which bodies the constraint holds at its bound
            ls_base = solve_least_squares(R[:, basis.base], z, 0.0, M)
            ls_resid = prob.W[:, basis.base] @ ls_base - prob.b
            ls_sigma = parameter_uncertainty(R[:, basis.base], ls_base, float(ls_resid @ ls_resid), M)[0]
            bodies = [str(b) for b in list(robot.model.names)[1: robot.nbodies + 1]]
            at_bound = bodies_at_bound(theta, robot.nbodies, float(cfg["epsilon"]))
            # with bodies at the bound: do the data themselves ask for non-physical bodies? (one more conic solve)
            margin = None
            if at_bound.size:
                try:
                    margin = realizability_margin(basis.projection(p), ls_base, robot.nbodies,
                                                  solver=str(cfg["solver"]))
                except ModelError:
                    margin = None
            info.update({"solver": sol.solver, "status": sol.status, "objective": sol.objective,
                         "min_pseudo_inertia_eigenvalue": sol.min_eigenvalue, "verified": True,
                         "solver_attempts": sol.attempts, "least_squares_base": ls_base.tolist(),
                         "least_squares_sigma": ls_sigma.tolist(),
                         "bodies_at_bound": [bodies[i] for i in at_bound], "least_squares_margin": margin})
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
