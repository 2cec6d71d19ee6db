"""The one interface every identifier implements.

An *identifier* is configured with a robot (its sizes, joint types and actuation ``B``) and options, and
``fit(dataset)`` returns a fitted :class:`Model`. A model predicts actuator inputs from states::

    model.predict(q, qd, qdd) -> Prediction(u=(N, nu), tau=(N, nv) or None)

Structured models also give ``mass_matrix(q)`` (N, nv, nv), ``coriolis(q, qd)`` (N, nv), ``gravity(q)``
(N, nv), and where they can ``coriolis_matrix(q, qd)`` (N, nv, nv), ``forward_dynamics(q, qd, u)`` (N, nv) and
``energy(q, qd)`` (N,). What a model has is one declared set, :attr:`Model.provides` (``model.has(name)``
asks); a quantity it does not have raises :class:`~sysid.errors.NotAvailable`, which the diagnostics report
as "not available". Nothing is faked. ``mass_matrix_dot(q, qd)`` (``dH/dt``) comes with ``mass_matrix``: by
central finite differences unless the model overrides it with an analytic one.

Every model saves to a directory (``config.json`` + weights + the robot's URDF) and :func:`load_model`
reads it back; a loaded model predicts bit-identically. ``config.json`` records the robot's sizes (``nq, nv, nu,
nbodies``), which :func:`load_model` checks against the saved URDF.
"""

from __future__ import annotations

import json
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from sysid._io import json_default, read_json_object
from sysid.errors import ModelError, NotARobotError, NotAvailable
from sysid.identifiers.registry import IDENTIFIERS, model_entry

if TYPE_CHECKING:
    from sysid.data import Dataset
    from sysid.robot import Robot

__all__ = ["Identifier", "Model", "Prediction", "NotAvailable", "QUANTITIES", "FD_STEP", "register_model",
           "load_model", "model_types"]

#: the structured quantities a model may provide, beyond ``predict`` (``mass_matrix_dot`` comes with
#: ``mass_matrix``).
QUANTITIES = ("tau", "mass_matrix", "coriolis", "coriolis_matrix", "gravity", "forward_dynamics", "energy")

#: finite-difference displacement along qd (in configuration units, rad or m) of the default ``dH/dt``.
FD_STEP = 1e-5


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
    :meth:`_save` and :meth:`_load`, override the quantities they have and declare them in :attr:`provides`
    (a class attribute, or an instance attribute set in ``__init__`` when it depends on the fit).

    Attributes:
        robot: the :class:`sysid.Robot` the model was fitted for.
        config: the options it was fitted with (saved in ``config.json``).
        name: display name (the ``label`` option, else :attr:`type_name`).
        provides: the names of :data:`QUANTITIES` the model has; every other one raises
            :class:`~sysid.errors.NotAvailable`.
    """

    type_name: ClassVar[str] = ""
    provides: frozenset[str] = frozenset()

    def __init__(self, robot: Robot, config: dict[str, Any]):
        self.robot = robot
        self.config = dict(config)
        self.name: str = str(self.config.get("label") or self.type_name)

    def has(self, quantity: str) -> bool:
        """Whether the model provides ``quantity`` (one of :data:`QUANTITIES`)."""
        return quantity in self.provides

    def check_robot(self, robot: Robot) -> None:
        """Raise :class:`ModelError` unless the model was fitted for ``robot`` (sizes, actuated joints, URDF)."""
        mine = self.robot
        if mine is robot:
            return
        sizes, theirs = (mine.nq, mine.nv, mine.nu), (robot.nq, robot.nv, robot.nu)
        if sizes != theirs:
            raise ModelError(f"model {self.name!r} was fitted for robot {mine.name!r} (nq, nv, nu = {sizes}), "
                             f"not for {robot.name!r} {theirs}")
        if list(mine.actuated_joints) != list(robot.actuated_joints):
            raise ModelError(f"model {self.name!r} drives joints {list(mine.actuated_joints)}, robot "
                             f"{robot.name!r} actuates {list(robot.actuated_joints)}")
        if mine.urdf_text != robot.urdf_text:
            raise ModelError(f"model {self.name!r} was fitted with another URDF of {mine.name!r} than "
                             f"{robot.urdf_path}")

    @abstractmethod
    def predict(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> Prediction:
        """Actuator inputs (and generalized forces where the model has them) for states ``(N, nq)``, ``(N, nv)``."""

    def _missing(self, what: str) -> NotAvailable:
        return NotAvailable(f"model {self.name!r} ({self.type_name}) has no {what}")

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """``(N, nv, nv)`` learned inertia matrix."""
        raise self._missing("mass matrix")

    def mass_matrix_dot(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``(N, nv, nv)`` ``dH/dt = dH/dq · qd``; by default central finite differences of :meth:`mass_matrix`.

        With ``d = qd / |qd|`` and ``δ =`` :data:`FD_STEP`: ``Ḣ ≈ |qd| (H(q ⊕ δ d) − H(q ⊖ δ d)) / (2 δ)``,
        truncation error ``O(δ²)`` independent of the speed; samples with ``qd = 0`` give ``Ḣ = 0``. A float32
        model's rounding error ``eps / δ`` would dominate: such a model overrides this with an analytic one.

        Args:
            q: ``(N, nq)`` positions.
            qd: ``(N, nv)`` velocities.

        Raises:
            NotAvailable: the model has no mass matrix.
        """
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        speed = np.linalg.norm(qd, axis=-1)
        d = np.divide(qd, speed[:, None], out=np.zeros_like(qd), where=speed[:, None] > 0)
        Hp = np.asarray(self.mass_matrix(self.robot.integrate(q, FD_STEP * d)), dtype=float)
        Hm = np.asarray(self.mass_matrix(self.robot.integrate(q, -FD_STEP * d)), dtype=float)
        return (Hp - Hm) * (speed / (2.0 * FD_STEP))[:, None, None]

    def coriolis(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``(N, nv)`` learned Coriolis and centrifugal forces ``c``."""
        raise self._missing("Coriolis term")

    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``(N, nv, nv)`` a Coriolis matrix ``C`` with ``c = C qd`` (few models have one)."""
        raise self._missing("Coriolis matrix")

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """``(N, nv)`` learned gravity forces ``g``."""
        raise self._missing("gravity term")

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``(N, nv)`` accelerations under actuator inputs ``u`` ``(N, nu)``."""
        raise self._missing("forward model")

    def drive_torque(self, qd: np.ndarray, qdd: np.ndarray | None = None) -> np.ndarray:
        """``(N, nv)`` the model's drive forces [N m or N]: friction, torque offsets (rotor inertia with ``qdd``).

        The part of the torque that is no rigid-body dynamics (with ``qdd`` also the rotor inertia's ``H_r qdd``).
        The power balance spends ``qd^T drive_torque(qd)`` on them (:mod:`sysid.diagnostics.energy`). Default:
        zero, a model without a drive part; the linear models, DeLaN with drive terms, the grey box and the
        URDF's nominal model with its joint friction override it.
        """
        qd = np.asarray(qd, dtype=float)
        return np.zeros(qd.shape)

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
                "passive": list(self.robot.passive_joints), "sizes": _sizes(self.robot), "config": self.config,
                "urdf_sha256": _sha256((directory / "robot.urdf").read_bytes())}
        (directory / "config.json").write_text(json.dumps(meta, indent=2, default=json_default))
        self._save(directory)
        return directory

    @abstractmethod
    def _save(self, directory: Path) -> None:
        """Write the model's weights/parameters into ``directory``."""

    @classmethod
    @abstractmethod
    def _load(cls, robot: Robot, config: dict[str, Any], directory: Path) -> Model:
        """Rebuild the model from ``directory`` (:class:`ModelError` naming the file if it cannot)."""


class Identifier(ABC):
    """An unfitted identifier: a robot and options; :meth:`fit` trains or solves.

    Args:
        robot: the :class:`sysid.Robot` whose data will be fitted (sizes, joint types, actuation ``B``).
        **config: options of the identifier (JSON-serializable; stored with the fitted model).

    Raises:
        NotARobotError: ``robot`` is not a :class:`sysid.Robot` (a ``TypeError``; :func:`make_identifier` also
            takes a name or path).
        ModelError: an unknown option.
    """

    name: ClassVar[str] = ""
    #: the option names the identifier takes (None: any); others raise ModelError, and the registry drops them.
    options: ClassVar[frozenset[str] | None] = None

    def __init__(self, robot: Robot, **config: Any):
        self.check_robot_argument(robot)
        if self.options is not None:
            unknown = sorted(set(config) - self.options)
            if unknown:
                raise ModelError(f"unknown {self.name} option(s) {unknown}; options: {sorted(self.options)}")
        self.robot = robot
        self.config = config

    @classmethod
    def check_robot_argument(cls, robot: Any) -> None:
        """Raise :class:`~sysid.errors.NotARobotError` (a ``TypeError``, one line) unless ``robot`` is a Robot.

        A subclass that reads the robot before calling ``Identifier.__init__`` calls this first.
        """
        from sysid.robot import Robot as RobotClass

        if not isinstance(robot, RobotClass):
            raise NotARobotError(f"the {cls.name or cls.__name__} identifier takes a sysid Robot (make_identifier also "
                            f"takes a robot name or URDF path), got {_describe(robot)}")

    def check_dataset(self, dataset: Any, fields: tuple[str, ...] = ()) -> Dataset:
        """``dataset`` if it is a :class:`sysid.data.Dataset` of :attr:`robot` (what every ``fit`` checks first).

        Args:
            dataset: what ``fit`` was given.
            fields: the fields the fit reads (``q``, ``qd``, ``qdd``, ``tau``, ``u``): checked to be finite, since
                a dataset's frame may have been edited after it was made.

        Raises:
            DatasetError: no Dataset (a file path, an array: one line saying so), one of another robot, or NaN or
                infinite values in ``fields`` (naming the columns).
        """
        from sysid.data.dataset import check_dataset

        label = self.config.get("label")   # "lr-consistent" (its class's name is lr's)
        what = f"the {label or self.name or type(self).__name__} identifier's fit"
        dataset = check_dataset(dataset, self.robot, what)
        dataset.check_finite(fields, what)
        return dataset

    @abstractmethod
    def fit(self, dataset: Dataset, progress: bool = False) -> Model:
        """Fit on a :class:`sysid.data.Dataset` of ``self.robot`` and return the fitted model."""


_MODEL_TYPES: dict[str, type[Model]] = {}


def register_model(cls: type[Model]) -> type[Model]:
    """Class decorator: make ``cls`` loadable by :func:`load_model` under ``cls.type_name``."""
    _MODEL_TYPES[cls.type_name] = cls
    return cls


def model_types() -> list[str]:
    """The model types :func:`load_model` knows: the built-in ones and those registered since."""
    return sorted(set(_MODEL_TYPES) | {e.model_type for e in IDENTIFIERS.values()})


def _model_class(model_type: Any, cfg_path: Path) -> type[Model]:
    """The class saved as ``model_type``, importing a built-in one's module on first use."""
    if isinstance(model_type, str) and model_type not in _MODEL_TYPES:
        entry = model_entry(model_type)
        if entry is not None:
            entry.load()  # importing the module registers its model type
    cls = _MODEL_TYPES.get(model_type) if isinstance(model_type, str) else None
    if cls is None:
        raise ModelError(f"{cfg_path}: unknown or missing model type {model_type!r} (known: {model_types()})")
    return cls


def _describe(value: Any) -> str:
    """``value``'s type for an error message, with a short repr (``str 'ur5'``, ``NoneType``)."""
    import reprlib

    return type(value).__name__ if value is None else f"{type(value).__name__} {reprlib.repr(value)}"


#: the robot's sizes a saved model records (``"sizes"`` in ``config.json``) and :func:`load_model` compares.
_SIZE_KEYS = ("nq", "nv", "nu", "nbodies")


def _sizes(robot: Robot) -> dict[str, int]:
    return {k: int(getattr(robot, k)) for k in _SIZE_KEYS}


def _check_sizes(directory: Path, cfg_path: Path, saved: Any, robot: Robot) -> None:
    """Raise :class:`ModelError` unless ``saved`` (``config.json``'s ``"sizes"``) are ``robot``'s (absent: no check).

    The parameters and networks of a model are sized for the robot it was fitted for: a ``robot.urdf`` swapped for
    another robot's would otherwise load, and fail deep inside the first prediction.
    """
    if saved is None:                       # saved before the sizes were recorded
        return
    if not (isinstance(saved, dict) and all(isinstance(saved.get(k), int) and not isinstance(saved.get(k), bool)
                                            for k in _SIZE_KEYS)):
        raise ModelError(f"{cfg_path}: 'sizes' must give the robot's {', '.join(_SIZE_KEYS)} as integers, "
                         f"got {saved!r}")
    mine, theirs = tuple(saved[k] for k in _SIZE_KEYS), tuple(_sizes(robot).values())
    if mine != theirs:
        raise ModelError(f"the model in {directory} was fitted for a robot of (nq, nv, nu, bodies) = {mine}, but its "
                         f"robot.urdf ({robot.name!r}) has {theirs}: the model's parameters belong to the robot it "
                         "was fitted for (robot.urdf replaced by another robot's?)")


def _sha256(data: bytes) -> str:
    import hashlib

    return hashlib.sha256(data).hexdigest()


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def load_model(directory: str | Path) -> Model:
    """Load a model saved by :meth:`Model.save`.

    Raises:
        ModelError: missing directory or files, unknown model type, a malformed or edited ``config.json``,
            weights that are corrupt, truncated or of another model, a ``robot.urdf`` of another robot than the
            one the model was fitted for (its sizes, or its parameters', differ) (one line naming the file).
        RobotError: the saved ``robot.urdf`` cannot be loaded.
    """
    from sysid.robot import load_robot

    directory = Path(directory)
    if not directory.is_dir():
        raise ModelError(f"model directory {directory} does not exist" if not directory.exists() else
                         f"{directory} is not a model directory (a saved model is a folder with config.json)")
    cfg_path = directory / "config.json"
    meta = read_json_object(cfg_path, ModelError, f"no saved model in {directory} (config.json missing)")
    if not isinstance(meta.get("config"), dict):
        hint = (f"; {directory} looks like a run directory: its models are in {directory / 'models'}/NAME"
                if (directory / "models").is_dir() else "")
        raise ModelError(f"{cfg_path} is not a saved sysid model (no 'config' object){hint}")
    cls = _model_class(meta.get("type"), cfg_path)
    passive = meta.get("passive", [])
    if not (isinstance(passive, list) and all(isinstance(p, str) for p in passive)):
        raise ModelError(f"{cfg_path}: 'passive' must be a list of joint names, got {passive!r}")
    urdf = directory / "robot.urdf"
    saved_hash = meta.get("urdf_sha256")
    if isinstance(saved_hash, str) and urdf.is_file() and _sha256(urdf.read_bytes()) != saved_hash:
        raise ModelError(f"{urdf} was changed after the model was saved (its SHA-256 is not the one in {cfg_path}); "
                         "the model's parameters belong to the URDF it was fitted with")
    robot = load_robot(urdf, passive=passive, name=meta.get("robot"))
    _check_sizes(directory, cfg_path, meta.get("sizes"), robot)
    try:
        return cls._load(robot, meta["config"], directory)
    except ModelError as exc:
        if str(directory) in str(exc):
            raise
        raise ModelError(f"{cfg_path}: {_first_line(exc).split(': ', 1)[-1]}") from None
    except Exception as exc:  # a corrupt or edited file can make a loader raise anything: one line naming it
        raise ModelError(f"{cfg_path}: cannot rebuild the {meta.get('type')} model from it "
                         f"({_first_line(exc)})") from None
