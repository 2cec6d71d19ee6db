"""The exact model: the robot's own Pinocchio dynamics behind the identifier interface.

Not an identifier of anything: it is the reference the diagnostics compare against, and a model with
every quantity, which makes it the natural test double for the diagnostics and the report.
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

    def predict(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> Prediction:
        """The robot's ``tau = rnea(q, qd, qdd)`` ``(N, nv)`` and ``u = (B^T B)^-1 B^T tau`` ``(N, nu)`` [N m or N]."""
        tau = self.robot.inverse_dynamics(q, qd, qdd)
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
        """``(N, nv)`` accelerations ``aba(q, qd, B u)`` under actuator inputs ``u`` ``(N, nu)``."""
        return self.robot.forward_dynamics(q, qd, np.asarray(u) @ self.robot.actuation.T)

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
        dataset.check_robot(self.robot)
        return ExactModel(self.robot, {"label": "exact", **self.config})
