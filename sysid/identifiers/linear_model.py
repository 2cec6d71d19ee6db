r"""The fitted linear-regression model: predictions, the identified dynamics, identifiability, persistence.

Made by :class:`sysid.identifiers.linear.LinearRegression` (whose module docstring has the maths of the fit).

**What the model gives.** ``tau`` and ``u = (B^T B)^{-1} B^T tau`` always. The consistent model, whose
parameters are a physically valid set, also gives ``H``, ``c``, ``g``, forward dynamics (ABA) and energy
through Pinocchio (:meth:`sysid.Robot.with_parameters`). For OLS/ridge the dynamics functions ``H(q)``,
``c``, ``g`` are determined by ``theta_b`` only if the data's column dependencies are the structural ones
(checked at fit time against the regressor at random states: ``info["structural"]``, see
:func:`sysid.robot.regression.structural_rank`); then they are computed from the regressor with the
realization stored (``H`` need not be positive definite!), and the energy (from
:meth:`sysid.Robot.energy_regressor`) up to a constant; otherwise only ``tau`` is available. ``c`` and
``g`` never contain friction; ``tau`` and the forward dynamics do. ``H`` includes the rotor inertia
``R^T diag(Ia) R`` (the diagonal part is what Pinocchio's ``armature`` can hold; a coupled motor's is not).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from sysid.errors import ModelError
from sysid.identifiers.base import Model, Prediction, register_model
from sysid.identifiers.consistent import (
    pseudo_inertia_eigenvalues,
)
from sysid.robot.regression import (
    BaseParameters,
    DriveModel,
    base_definitions,
    base_parameter_names,
    build_regressor,
    parameter_names,
    parameter_units,
)

if TYPE_CHECKING:
    from sysid.robot.robot import Robot

__all__ = ["LinearModel"]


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
        self._check_sizes(robot)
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

    def _check_sizes(self, robot: Robot) -> None:
        """Raise :class:`_SizeMismatch` unless the parameters are those of ``robot``'s regressor with :attr:`drive`.

        ``theta`` has ``10 nbodies + nd`` entries and the base indices split them; parameters of another robot (a
        saved model whose ``robot.urdf`` was swapped) would otherwise index past ``robot``'s regressor.
        """
        nb, nv = robot.nbodies, robot.nv
        try:
            p = len(parameter_names(robot, self.drive))
        except Exception as exc:  # a drive of another robot (its transmission, its joints) can fail anywhere
            text = str(exc).strip().splitlines()
            raise _SizeMismatch(f"its drive model does not fit robot {robot.name!r} (nv = {nv}): "
                                f"{text[0] if text else type(exc).__name__}") from None
        if self.theta.shape != (p,):
            raise _SizeMismatch(f"{self.theta.size} parameters, but robot {robot.name!r} ({nb} bodies, nv = {nv}) "
                                f"with its drive model takes {p} (10 per body + {p - 10 * nb} drive terms): "
                                "the parameters are another robot's")
        b = self.base
        split = np.sort(np.concatenate([b.base, b.dependent]))
        if (self.theta_base.shape != b.base.shape or b.beta.shape != (len(b.base), len(b.dependent))
                or not np.array_equal(split, np.arange(p))):
            raise _SizeMismatch(f"the base parameters (theta_base {self.theta_base.shape}, base {b.base.shape}, "
                                f"dependent {b.dependent.shape}, beta {b.beta.shape}) do not split the {p} "
                                "parameters")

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

    def column_names(self) -> list[str]:
        """The ``p`` names of :attr:`theta`'s entries (the regressor's columns, ``info["parameter_names"]``).

        Raises:
            ModelError: a saved model whose names do not match its parameters.
        """
        names = self.info.get("parameter_names") or parameter_names(self.robot, self.drive)
        if len(names) != self.theta.shape[0]:
            raise ModelError(f"model {self.name!r}: {self.theta.shape[0]} parameters but {len(names)} column names")
        return [str(n) for n in names]

    def urdf_values(self) -> np.ndarray:
        """``(p,)`` the source URDF's value of each entry of :attr:`theta`, NaN for a term a URDF cannot hold.

        The inertial parameters (:attr:`sysid.Robot.parameters`) and joint-side ``<joint>.fv|fc`` from the URDF's
        ``<dynamics damping friction>`` (0 where it declares none); rotor inertia, offsets and motor-side friction
        are NaN.
        """
        from sysid.robot.urdf_export import urdf_joint_dynamics

        robot, ni = self.robot, 10 * self.robot.nbodies
        index = {n: k for k, n in enumerate(self.column_names())}
        out = np.full(self.theta.shape, np.nan)
        out[:ni] = robot.parameters
        for k, pair in enumerate(zip(*urdf_joint_dynamics(robot))):
            for suffix, value in zip(("fv", "fc"), pair):
                if f"{robot.joint_names[k]}.{suffix}" in index:
                    out[index[f"{robot.joint_names[k]}.{suffix}"]] = value
        return out

    def identifiability(self):
        """The base parameters as a :class:`pandas.DataFrame`, one row each, in the order of :attr:`theta_base`.

        Columns ``name, value, sigma, percent_sigma`` (see :func:`sysid.robot.regression.parameter_uncertainty`),
        for a consistent fit ``least_squares, shift_sigma`` (below), then ``unit, side, definition``:

        * ``name`` is ``base.<leading column>`` (:func:`sysid.robot.regression.base_parameter_names`, as the
          export's ``parameters.csv``): ``base.motor_1.Ia`` is the combination ``definition`` (``"motor_1.Ia
          +0.000977 joint_1.Izz ..."``, :func:`~sysid.robot.regression.base_definitions`), the standard
          ``motor_1.Ia`` only when ``definition`` has no other term;
        * ``unit`` is the leading column's (the coefficients carry the others' units) and ``side`` where it acts
          (``body``: the body the joint moves, about the joint frame's origin; ``joint``; ``motor``: before the
          transmission, :func:`~sysid.robot.regression.parameter_units`);
        * a consistent fit's ``least_squares`` is the unconstrained least-squares value of the same base parameter
          and ``shift_sigma = (value - least_squares) / sigma_ls`` (``sigma_ls`` that fit's standard deviation;
          NaN where it is infinite or zero): how far the consistency constraint and the prior moved the parameter
          from what the data alone say. A shift of many ``sigma_ls`` on a well-identified parameter means the data
          ask for a non-physical value there (the body is then usually at the constraint's bound,
          ``info["bodies_at_bound"]``), and its ``percent_sigma``, taken relative to a value the constraint chose,
          is no measure of identification.
        """
        import pandas as pd

        n = len(self.theta_base)
        names = self.column_names()
        units = parameter_units(self.robot, self.drive)
        sigma = self.info.get("sigma") or [np.nan] * n
        pct = self.info.get("percent_sigma") or [np.nan] * n
        frame = pd.DataFrame({"name": base_parameter_names(self.base, names), "value": self.theta_base,
                              "sigma": np.asarray(sigma, dtype=float), "percent_sigma": np.asarray(pct, dtype=float)})
        ls, ls_sigma = self.info.get("least_squares_base"), self.info.get("least_squares_sigma")
        if ls is not None and ls_sigma is not None and len(ls) == n:
            ls, ls_sigma = np.asarray(ls, dtype=float), np.asarray(ls_sigma, dtype=float)
            ok = np.isfinite(ls_sigma) & (ls_sigma > 0)
            frame["least_squares"] = ls
            frame["shift_sigma"] = np.where(ok, (self.theta_base - ls) / np.where(ok, ls_sigma, 1.0), np.nan)
        frame["unit"] = [units[b][0] for b in self.base.base]
        frame["side"] = [units[b][1] for b in self.base.base]
        frame["definition"] = base_definitions(self.base, names)
        return frame

    def predict(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> Prediction:
        """``tau = Y_b(q, qd, qdd) theta_b`` ``(N, nv)`` (drive forces included) and ``u = B^+ tau`` ``(N, nu)``."""
        if self._robot_hat is not None:
            tau = self._robot_hat.inverse_dynamics(q, qd, qdd) + self.drive_torque(qd, qdd)
        else:
            A = build_regressor(self.robot, q, qd, qdd, self.drive)
            tau = A[..., self.base.base] @ self.theta_base
        return Prediction(u=self.robot.actuator_inputs(tau), tau=tau)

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
        keys = ("theta_base", "theta", "base", "dependent", "beta")
        try:
            with np.load(path, allow_pickle=False) as f:
                missing = [k for k in keys if k not in f.files]
                if missing:
                    raise ModelError(f"{path}: not the parameters of a linear model (no {', '.join(missing)})")
                arrays = {k: f[k] for k in keys}
        except ModelError:
            raise
        except Exception as exc:  # truncated or foreign file: numpy and zipfile raise many types
            raise ModelError(f"{path}: not a readable parameters file, corrupt or truncated "
                             f"({type(exc).__name__})") from None
        try:
            return cls(robot, config, arrays)
        except _SizeMismatch as exc:
            raise ModelError(f"{path} does not fit the robot of {Path(directory) / 'robot.urdf'}: {exc}") from None


class _SizeMismatch(ModelError):
    """Parameters of another size than the robot's regressor (:meth:`LinearModel._check_sizes`)."""

