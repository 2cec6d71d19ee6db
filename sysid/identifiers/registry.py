"""Identifier names as small data: what ``--models delan,ffnn,lr`` means.

Each name is an :class:`IdentifierEntry`: where its class lives, the preset options it adds and the type of the
model it fits. Nothing is imported until an entry is used, so listing names (or loading a linear model) never
imports torch. A new identifier goes in its own module under ``sysid/identifiers/`` and gets one entry here.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from sysid.errors import ModelError

if TYPE_CHECKING:
    from sysid.identifiers.base import Identifier
    from sysid.robot import Robot

__all__ = ["IdentifierEntry", "IDENTIFIERS", "TRAIN_DEFAULTS", "TORCH_DEFAULTS", "SHARED_OPTIONS", "DRIVE_OPTIONS",
           "make_identifier", "identifier_names", "model_entry"]

#: the training options of the torch identifiers and their defaults, defined here once:
#: :class:`sysid.identifiers.training.TrainConfig` takes its defaults from this table (see it for the meaning).
TRAIN_DEFAULTS: Mapping[str, Any] = {
    "epochs": 200, "batch_size": 512, "lr": 3e-3, "lr_schedule": "cosine", "lr_final": 0.01,
    "lr_warmup": 0.0, "weight_decay": 0.0, "seed": 0, "patience": None, "checkpoint": None, "checkpoint_every": 50,
    "device": "cpu", "threads": 1, "time_budget": None,
}

#: the options every torch identifier takes: the training ones, plus ``validation`` (fraction of trajectories
#: held out for early stopping), ``dtype`` (``float32`` or ``float64``) and ``label`` (the model's name).
TORCH_DEFAULTS: Mapping[str, Any] = {**TRAIN_DEFAULTS, "validation": 0.0, "dtype": "float32", "label": None}

#: the drive-model options (friction, offsets, rotor inertia; see :class:`sysid.robot.regression.DriveModel`):
#: the CLI passes them to every identifier, those that model no drive drop them.
DRIVE_OPTIONS = ("friction", "friction_eps", "offset", "rotor_inertia", "drive", "drive_joints")

#: options a caller may pass to every identifier (the CLI passes ``epochs``, ``seed``, ``device``); dropped
#: for an identifier that does not take them (linear regression has no epochs).
SHARED_OPTIONS = frozenset(TORCH_DEFAULTS) - {"label"} | {"progress"} | frozenset(DRIVE_OPTIONS)


@dataclass(frozen=True)
class IdentifierEntry:
    """One identifier name.

    Attributes:
        name: the name given to :func:`make_identifier` and ``--models``.
        module: the module defining the class, under ``sysid.identifiers``.
        cls: the identifier's class name in that module.
        model_type: ``type_name`` of the model it fits (the ``type`` in a saved model's ``config.json``).
        preset: options the name sets over the class defaults.
        description: one line for listings.
    """

    name: str
    module: str
    cls: str
    model_type: str
    preset: Mapping[str, Any] = field(default_factory=dict)
    description: str = ""

    def load(self) -> type[Identifier]:
        """The identifier class (importing its module, which registers its model type)."""
        return getattr(importlib.import_module(f"sysid.identifiers.{self.module}"), self.cls)


def _family(module: str, cls: str, model_type: str,
            *variants: tuple[str, Mapping[str, Any], str]) -> list[IdentifierEntry]:
    """The entries of one class: ``(name, preset, description)`` per variant."""
    return [IdentifierEntry(name, module, cls, model_type, preset, text) for name, preset, text in variants]


#: every identifier name, in listing order.
IDENTIFIERS: dict[str, IdentifierEntry] = {e.name: e for e in [
    *_family("delan", "DeLaN", "delan",
             ("delan", {}, "DeLaN; on underactuated robots the principled mode"),
             ("delan-free", {"mode": "free"}, "DeLaN trained on tau with zeros for passive joints"),
             ("delan-zero", {"mode": "passive_zero"}, "DeLaN with passive tau set to 0 (paper)"),
             ("delan-projected", {"mode": "projected"}, "DeLaN with u = (B^T B)^-1 B^T tau (paper eq. 16)"),
             ("delan-principled", {"mode": "principled"}, "DeLaN trained on u through B and the forward model")),
    *_family("ffnn", "FeedForward", "ffnn",
             ("ffnn", {}, "feed-forward net (q, qd, qdd) -> u, the paper's baseline"),
             ("ffnn-angles", {"angle_features": True},
              "feed-forward net with revolute angles fed as (cos, sin), like DeLaN's input")),
    *_family("linear", "LinearRegression", "lr",
             ("lr", {"method": "ols"}, "least squares on Pinocchio's regressor (base parameters)"),
             ("lr-ridge", {"method": "ridge"}, "ridge least squares on the regressor"),
             ("lr-consistent", {"method": "consistent"}, "physically consistent least squares (pseudo-inertia LMI)")),
    *_family("grey", "GreyBox", "grey",
             ("grey", {}, "lr-consistent plus a small learned torque residual, kept where it helps on held-out data")),
    *_family("exact", "Exact", "exact",
             ("exact", {}, "the robot's exact model (a reference, not an identifier)")),
]}


def identifier_names() -> list[str]:
    """The names :func:`make_identifier` knows, in listing order."""
    return list(IDENTIFIERS)


def model_entry(model_type: str) -> IdentifierEntry | None:
    """The first entry whose fitted model has ``type_name == model_type`` (None: no built-in one)."""
    return next((e for e in IDENTIFIERS.values() if e.model_type == model_type), None)


def make_identifier(name: str, robot: Robot | str | os.PathLike, **options: Any) -> Identifier:
    """Build the identifier called ``name`` for ``robot`` with ``options`` over its preset.

    ``robot`` is a :class:`sysid.Robot`, or a robot name or URDF path, loaded with :func:`sysid.load_robot`.

    The shared training options (:data:`SHARED_OPTIONS`: ``epochs``, ``seed``, ``device``, ...) are dropped for
    an identifier that does not take them (linear regression has no epochs); any other unknown option is an
    error, so a misspelt one is never silently ignored. ``None`` values are dropped (the default applies).

    Raises:
        ModelError: unknown name, unknown option or a bad option value (e.g. ``epochs < 1``).
        RobotError: ``robot`` is a name or path that does not load.
        NotARobotError: ``robot`` is neither a :class:`sysid.Robot` nor a name or path (a ``TypeError`` too).
    """
    if name not in IDENTIFIERS:
        raise ModelError(f"unknown identifier {name!r}; known: {', '.join(IDENTIFIERS)}")
    if isinstance(robot, (str, os.PathLike)):
        from sysid.robot import load_robot

        robot = load_robot(robot)
    entry = IDENTIFIERS[name]
    cls = entry.load()
    config = {**entry.preset, **{k: v for k, v in options.items() if v is not None}}
    if cls.options is not None:
        config = {k: v for k, v in config.items() if k in cls.options or k not in SHARED_OPTIONS}
    config.setdefault("label", name)
    return cls(robot, **config)
