"""The exact model: the robot's own Pinocchio dynamics behind the identifier interface.

Not an identifier of anything: it is the reference the diagnostics compare against, and a model with
every quantity, which makes it the natural test double for the diagnostics and the report.

With ``joint_friction=True`` in its config (the URDF's nominal model on measured data) it adds the URDF's
``<dynamics damping friction>`` per joint, ``tau_f = d qd + f sign(qd)`` [N m or N], which Pinocchio's
``rnea``/``aba`` leave out: a CAD prior that declares joint friction is scored with it.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from sysid.identifiers.base import Identifier, Model, Prediction, register_model

if TYPE_CHECKING:
    from sysid.data import Dataset
    from sysid.robot import Robot

__all__ = ["ExactModel", "Exact"]


@register_model
class ExactModel(Model):
    """The robot's exact dynamics (``H``, ``c``, Pinocchio's ``C``, ``g``, ``tau``, forward dynamics, energy).

    ``dH/dt`` is the base class's finite difference of ``H`` (the diagnostics' reference numbers).
    """

    type_name = "exact"
    provides = frozenset({"tau", "mass_matrix", "coriolis", "coriolis_matrix", "gravity", "forward_dynamics",
                          "energy"})

    def _joint_friction(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(damping (nv,), friction (nv,))`` of the URDF when the config asks for them and one is non-zero."""
        if not self.config.get("joint_friction"):
            return None
        if not hasattr(self, "_friction"):
            from sysid.robot.urdf_export import urdf_joint_dynamics

            d, f = urdf_joint_dynamics(self.robot)
            self._friction = (d, f) if np.any(d) or np.any(f) else None
        return self._friction

    def drive_torque(self, qd: np.ndarray, qdd: np.ndarray | None = None) -> np.ndarray:
        """``(N, nv)`` the URDF's joint friction ``d qd + f sign(qd)`` [N m or N] (zero unless ``joint_friction``)."""
        qd = np.asarray(qd, dtype=float)
        friction = self._joint_friction()
        return np.zeros(qd.shape) if friction is None else friction[0] * qd + friction[1] * np.sign(qd)

    def predict(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> Prediction:
        """The robot's ``tau = rnea(q, qd, qdd) + drive_torque(qd)`` ``(N, nv)`` and ``u`` ``(N, nu)`` [N m or N].

        ``u = (B^T B)^-1 B^T tau``; :meth:`drive_torque` is zero unless ``joint_friction``.
        """
        tau = self.robot.inverse_dynamics(q, qd, qdd)
        if self._joint_friction() is not None:
            tau = tau + self.drive_torque(np.asarray(qd, dtype=float).reshape(tau.shape))
        return Prediction(u=self.robot.actuator_inputs(tau), tau=tau)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """``(N, nv, nv)`` the robot's inertia matrix ``H(q)``."""
        return self.robot.mass_matrix(q)

    def coriolis(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``(N, nv)`` the robot's Coriolis and centrifugal forces ``c(q, qd)`` [N m or N]."""
        return self.robot.coriolis(q, qd)

    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``(N, nv, nv)`` Pinocchio's Coriolis matrix ``C(q, qd)`` of the robot (``c = C qd``)."""
        return self.robot.coriolis_matrix(q, qd)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """``(N, nv)`` the robot's gravity torque ``g(q)`` [N m or N]."""
        return self.robot.gravity(q)

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``(N, nv)`` accelerations ``aba(q, qd, B u - tau_f)`` under actuator inputs ``u`` ``(N, nu)``."""
        tau = np.asarray(u) @ self.robot.actuation.T
        if self._joint_friction() is not None:
            tau = tau - self.drive_torque(np.asarray(qd, dtype=float).reshape(tau.shape))
        return self.robot.forward_dynamics(q, qd, tau)

    def energy(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``(N,)`` the robot's total energy ``T(q, qd) + V(q)`` [J]."""
        return self.robot.kinetic_energy(q, qd) + self.robot.potential_energy(q)

    def _save(self, directory: Path) -> None:
        pass

    @classmethod
    def _load(cls, robot: Robot, config: dict[str, Any], directory: Path) -> ExactModel:
        return cls(robot, config)


class Exact(Identifier):
    """'Fits' nothing: returns the robot's exact model."""

    name = "exact"

    def fit(self, dataset: Dataset, progress: bool = False) -> ExactModel:
        """The exact model of :attr:`robot` (nothing is fitted; ``dataset`` is only checked against the robot)."""
        self.check_dataset(dataset)
        return ExactModel(self.robot, {"label": "exact", **self.config})
