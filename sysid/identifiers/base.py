"""The one interface every identifier implements.

An *identifier* is configured with a robot (its sizes, joint types and actuation ``B``) and options, and
``fit(dataset)`` returns a fitted :class:`Model`. A model predicts actuator inputs from states::

    model.predict(q, qd, qdd) -> Prediction(u=(N, nu), tau=(N, nv) or None)

Structured models also give ``mass_matrix(q)`` (N, nv, nv), ``coriolis(q, qd)`` (N, nv), ``gravity(q)``
(N, nv), and where they can ``forward_dynamics(q, qd, u)`` (N, nv) and ``energy(q, qd)`` (N,).
A quantity a model does not have raises :class:`NotAvailable` (``model.has("mass_matrix")`` asks first);
the diagnostics report it as "not available". Nothing is faked.

Every model saves to a directory (``config.json`` + weights + the robot's URDF) and :func:`load_model`
reads it back; a loaded model predicts bit-identically.
"""

from __future__ import annotations

import json
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from sysid._io import json_default, read_json_object
from sysid.errors import ModelError

__all__ = ["Identifier", "Model", "Prediction", "NotAvailable", "QUANTITIES", "register_model", "load_model",
           "model_types"]

#: the structured quantities a model may provide, beyond ``predict``.
QUANTITIES = ("tau", "mass_matrix", "coriolis", "gravity", "forward_dynamics", "energy")


class NotAvailable(ModelError):
    """The model has no such quantity (a feed-forward net has no inertia matrix)."""


@dataclass
class Prediction:
    """What :meth:`Model.predict` returns.

    Attributes:
        u: ``(N, nu)`` predicted actuator inputs.
        tau: ``(N, nv)`` predicted generalized forces, or ``None`` if the model has none.
    """

    u: np.ndarray
    tau: np.ndarray | None = None


class Model(ABC):
    """A fitted identifier.

    Subclasses set :attr:`type_name` (the key in ``config.json``), implement :meth:`predict`,
    :meth:`_save` and :meth:`_load`, override the quantities they have and list them in :attr:`provides`.
    """

    type_name: ClassVar[str] = ""
    provides: ClassVar[frozenset[str]] = frozenset()

    def __init__(self, robot: Any, config: dict[str, Any]):
        self.robot = robot
        self.config = dict(config)
        self.name: str = str(self.config.get("label") or self.type_name)

    def has(self, quantity: str) -> bool:
        """Whether the model provides ``quantity`` (one of :data:`QUANTITIES`)."""
        return quantity in self.provides

    @abstractmethod
    def predict(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> Prediction:
        """Actuator inputs (and generalized forces where the model has them) for states ``(N, nq)``, ``(N, nv)``."""

    def _missing(self, what: str) -> NotAvailable:
        return NotAvailable(f"model {self.name!r} ({self.type_name}) has no {what}")

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """``(N, nv, nv)`` learned inertia matrix."""
        raise self._missing("mass matrix")

    def coriolis(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``(N, nv)`` learned Coriolis and centrifugal forces ``c``."""
        raise self._missing("Coriolis term")

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """``(N, nv)`` learned gravity forces ``g``."""
        raise self._missing("gravity term")

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``(N, nv)`` accelerations under actuator inputs ``u`` ``(N, nu)``."""
        raise self._missing("forward model")

    def energy(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``(N,)`` learned total energy ``T + V`` [J], up to a constant."""
        raise self._missing("energy")

    # ------------------------------------------------------------------ persistence
    def save(self, directory: str | Path) -> Path:
        """Write ``config.json``, the weights and ``robot.urdf`` into ``directory`` (created if needed)."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        (directory / "robot.urdf").write_text(self.robot.urdf_text)
        meta = {"type": self.type_name, "robot": self.robot.name,
                "passive": list(self.robot.passive_joints), "config": self.config}
        (directory / "config.json").write_text(json.dumps(meta, indent=2, default=json_default))
        self._save(directory)
        return directory

    @abstractmethod
    def _save(self, directory: Path) -> None:
        """Write the model's weights/parameters into ``directory``."""

    @classmethod
    @abstractmethod
    def _load(cls, robot: Any, config: dict[str, Any], directory: Path) -> Model:
        """Rebuild the model from ``directory``."""


class Identifier(ABC):
    """An unfitted identifier: a robot and options; :meth:`fit` trains or solves.

    Args:
        robot: the :class:`sysid.Robot` whose data will be fitted (sizes, joint types, actuation ``B``).
        **config: options of the identifier (JSON-serializable; stored with the fitted model).
    """

    name: ClassVar[str] = ""
    #: the option names the identifier takes (None: any); others raise ModelError, and the registry drops them.
    options: ClassVar[frozenset[str] | None] = None

    def __init__(self, robot: Any, **config: Any):
        if self.options is not None:
            unknown = sorted(set(config) - self.options)
            if unknown:
                raise ModelError(f"unknown {self.name} option(s) {unknown}; options: {sorted(self.options)}")
        self.robot = robot
        self.config = config

    @abstractmethod
    def fit(self, dataset: Any, progress: bool = False) -> Model:
        """Fit on a :class:`sysid.data.Dataset` of ``self.robot`` and return the fitted model."""


_MODEL_TYPES: dict[str, type[Model]] = {}


def register_model(cls: type[Model]) -> type[Model]:
    """Class decorator: make ``cls`` loadable by :func:`load_model` under ``cls.type_name``."""
    _MODEL_TYPES[cls.type_name] = cls
    return cls


def model_types() -> list[str]:
    return sorted(_MODEL_TYPES)


def load_model(directory: str | Path) -> Model:
    """Load a model saved by :meth:`Model.save`.

    Raises:
        ModelError: missing directory or files, unknown model type, malformed config.
    """
    from sysid.robot import load_robot

    import sysid.identifiers  # noqa: F401  (registers the built-in model types)

    directory = Path(directory)
    cfg_path = directory / "config.json"
    meta = read_json_object(cfg_path, ModelError, f"no saved model in {directory} (config.json missing)")
    if not isinstance(meta.get("config"), dict):
        raise ModelError(f"{cfg_path} is not a saved sysid model (no 'config' object)")
    cls = _MODEL_TYPES.get(meta.get("type"))
    if cls is None:
        raise ModelError(f"{cfg_path}: unknown or missing model type {meta.get('type')!r} (known: {model_types()})")
    robot = load_robot(directory / "robot.urdf", passive=meta.get("passive", []), name=meta.get("robot"))
    return cls._load(robot, meta["config"], directory)

