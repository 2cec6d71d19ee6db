"""The template of the torch identifiers (DeLaN, feed-forward): one ``fit``, one model skeleton.

:class:`TorchIdentifier` does what every torch identifier does, in this order (the order fixes the random
numbers, so a given seed always gives the same weights):

1. check the dataset's robot and resolve the options (:meth:`TorchIdentifier.resolve_config`: the class's
   :attr:`~TorchIdentifier.defaults`, the caller's options over them);
2. seed torch and build the untrained model (:meth:`~TorchIdentifier.build_model`);
3. hold out ``validation`` of the trajectories (whole trajectories, seeded);
4. turn the fields the loss reads (:meth:`~TorchIdentifier.loss_fields`) into tensors of the model's dtype;
5. let the subclass set the normalization statistics from the training data (:meth:`~TorchIdentifier.prepare`);
6. train with :func:`~sysid.identifiers.training.train` on :meth:`~TorchIdentifier.loss`.

A subclass gives its defaults, its model class, and the hooks ``loss`` (and, where it needs them,
``loss_fields``, ``prepare``, ``resolve_config``). :class:`TorchModel` holds the network as ``module`` (on
``device``, of ``dtype``), turns arrays into checked tensors and saves/loads ``weights.pt``.
"""

from __future__ import annotations

import numbers
import reprlib
from abc import abstractmethod
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import torch
from torch import nn

from sysid.errors import ModelError, ShapeError
from sysid.identifiers.base import Identifier, Model
from sysid.identifiers.registry import TORCH_DEFAULTS
from sysid.identifiers.training import LossFn, TrainConfig, resolve_device, save_atomic, seed_everything, train
from sysid.robot.robot import as_float_array

if TYPE_CHECKING:
    from sysid.data import Dataset
    from sysid.robot import Robot

__all__ = ["TorchModel", "TorchIdentifier", "DTYPES", "split_validation", "check_hidden"]

#: the dataset fields a torch identifier's loss reads unless it says otherwise.
_LOSS_FIELDS = ("q", "qd", "qdd", "u")

#: the ``dtype`` option's values.
DTYPES = {"float32": torch.float32, "float64": torch.float64}


def check_hidden(value: Any, who: str) -> list[int]:
    """The ``hidden`` option (the widths of a network's hidden layers) as a list of ints.

    Raises:
        ModelError: not a non-empty sequence of integers >= 1 (a string, an empty list, a width of 0, -3 or
            2.5), in one line naming ``who`` (the identifier) and the value.
    """
    if (isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)) or len(value) == 0
            or not all(isinstance(h, numbers.Integral) and not isinstance(h, bool) and h >= 1 for h in value)):
        raise ModelError(f"{who} hidden must be a non-empty list of layer widths, integers >= 1 (e.g. [64, 64]), "
                         f"got {reprlib.repr(value)}")
    return [int(h) for h in value]


class TorchModel(Model):
    """A :class:`Model` whose state is a torch ``module`` on ``device``: saved as ``weights.pt``.

    Subclasses implement :meth:`build_module` (the untrained network for their robot and options).

    Attributes:
        module: the network (in eval mode).
        dtype: its ``torch`` dtype (the ``dtype`` option).
        device: its ``torch.device`` (the ``device`` option).
        train_result: what training did (``None`` for a loaded model).
    """

    def __init__(self, robot: Robot, config: dict[str, Any], module: nn.Module | None = None):
        super().__init__(robot, config)
        if "hidden" in self.config:
            check_hidden(self.config["hidden"], self.type_name)
        dtype = self.config.get("dtype", TORCH_DEFAULTS["dtype"])
        if dtype not in DTYPES:
            raise ModelError(f"unknown dtype {dtype!r}; choose float32 or float64")
        self.dtype = DTYPES[dtype]
        self.device = resolve_device(self.config.get("device"))
        self.module = module if module is not None else self.build_module()
        self.module.to(device=self.device, dtype=self.dtype).eval()
        self.train_result = None

    @abstractmethod
    def build_module(self) -> nn.Module:
        """The untrained network for :attr:`robot` and :attr:`config` (initialized from torch's global RNG)."""

    def tensor(self, x: np.ndarray, size: int, what: str, n: int | None = None) -> torch.Tensor:
        """``x`` ``(N, size)`` as a tensor of the model's dtype and device.

        Raises:
            ShapeError: another shape (or ``N != n``), or NaN/infinite values.
        """
        x = as_float_array(x, what)
        if x.ndim != 2 or x.shape[1] != size:
            raise ShapeError(f"{what} must have shape (N, {size}), got {x.shape}")
        if n is not None and x.shape[0] != n:
            raise ShapeError(f"{what} has {x.shape[0]} samples, q has {n}")
        if not np.all(np.isfinite(x)):
            raise ShapeError(f"{what} contains NaN or infinite values")
        return torch.tensor(np.ascontiguousarray(x), dtype=self.dtype, device=self.device)   # row-major

    def states(self, q: np.ndarray, qd: np.ndarray | None = None, qdd: np.ndarray | None = None,
               u: np.ndarray | None = None) -> list[torch.Tensor]:
        """Checked tensors of ``q (N, nq)`` and those of ``qd, qdd (N, nv)``, ``u (N, nu)`` that are given."""
        r = self.robot
        out = [self.tensor(q, r.nq, "q")]
        for x, size, what in ((qd, r.nv, "qd"), (qdd, r.nv, "qdd"), (u, r.nu, "u")):
            if x is not None:
                out.append(self.tensor(x, size, what, out[0].shape[0]))
        return out

    def _save(self, directory: Path) -> None:
        save_atomic(self.module.state_dict(), directory / "weights.pt")

    @classmethod
    def _load(cls, robot: Robot, config: dict[str, Any], directory: Path) -> TorchModel:
        path = Path(directory) / "weights.pt"
        if not path.is_file():
            raise ModelError(f"no weights.pt in {directory}")
        if path.stat().st_size == 0:
            raise ModelError(f"{path} is empty (an interrupted save?)")
        model = cls(robot, config)
        try:
            state = torch.load(path, map_location=model.device, weights_only=True)
        except Exception as exc:  # truncated, empty or foreign file: torch raises many types
            why = _one_line(exc)
            if "weights_only" in str(exc):   # torch's advice to load it unsafely does not apply to a garbage file
                why = f"{type(exc).__name__}: not a tensor state dict"
            raise ModelError(f"{path}: not a readable weights file, corrupt, truncated or not saved by sysid "
                             f"({why})") from None
        if not isinstance(state, Mapping):
            raise ModelError(f"{path}: not a weights file of a {cls.type_name} model (a {type(state).__name__})")
        own = model.module.state_dict()
        for key, value in state.items():
            if key in own and isinstance(value, torch.Tensor) and tuple(value.shape) != tuple(own[key].shape):
                raise ModelError(f"{path} does not fit the {cls.type_name} model of {Path(directory) / 'config.json'} "
                                 f"for robot {robot.name!r} (nq, nv, nu = {robot.nq}, {robot.nv}, {robot.nu}): "
                                 f"{key} has shape {tuple(value.shape)} in the file, {tuple(own[key].shape)} in the "
                                 "model (another model's weights or another robot's, or an edited config)")
        try:
            model.module.load_state_dict(state)
        except (RuntimeError, TypeError, ValueError, KeyError) as exc:
            raise ModelError(f"{path} does not fit the {cls.type_name} model of {Path(directory) / 'config.json'} "
                             f"(another model's weights, or an edited config): {_one_line(exc)}") from None
        return model


def _one_line(exc: BaseException) -> str:
    """``Type: first non-empty line`` of an exception's message."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    return f"{type(exc).__name__}: {lines[0]}" if lines else type(exc).__name__


def split_validation(dataset: Dataset, fraction: float, seed: int) -> tuple[Dataset, Dataset | None]:
    """``(train, validation or None)``, splitting whole trajectories (``fraction = 0``: no validation).

    Raises:
        ModelError: validation asked for on a dataset of one trajectory.
    """
    if not fraction:
        return dataset, None
    if dataset.n_trajectories < 2:
        raise ModelError("validation needs a dataset of at least two trajectories")
    return dataset.split(fraction, seed=seed)


class TorchIdentifier(Identifier):
    """An identifier that trains a :class:`TorchModel` by mini-batch Adam (see the module docstring).

    The options are the keys of the class's :attr:`defaults` (which include
    :data:`~sysid.identifiers.registry.TORCH_DEFAULTS`); the training ones are checked when the identifier is
    made (``epochs >= 1``, ``lr > 0``, ...), before any work.

    Raises:
        ModelError: an unknown option, a bad training option or bad ``hidden`` widths.
    """

    #: every option the identifier takes, with its default (a subclass's :attr:`options` are its keys).
    defaults: ClassVar[Mapping[str, Any]] = TORCH_DEFAULTS
    options: ClassVar[frozenset[str] | None] = frozenset(TORCH_DEFAULTS)
    #: the model class it fits.
    model_cls: ClassVar[type[TorchModel]]

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls.options = frozenset(cls.defaults)

    def __init__(self, robot: Robot, **config: Any):
        super().__init__(robot, **config)
        cfg = {**self.defaults, **config}
        if "hidden" in cfg:
            check_hidden(cfg["hidden"], self.name)
        TrainConfig.from_options(cfg)
        if cfg["dtype"] not in DTYPES:
            raise ModelError(f"unknown dtype {cfg['dtype']!r}; choose float32 or float64")
        fraction = cfg["validation"]
        if not isinstance(fraction, (int, float)) or isinstance(fraction, bool) or not 0 <= fraction < 1:
            raise ModelError(f"validation must be a fraction in [0, 1), got {fraction!r}")

    def option_values(self) -> dict[str, Any]:
        """Every option's value as given: :attr:`defaults` with the caller's over them, nothing resolved yet."""
        return {**self.defaults, **self.config}

    def resolve_config(self) -> dict[str, Any]:
        """The options the model is fitted with.

        :meth:`option_values`, ``hidden`` as ints and ``label`` defaulting to :attr:`name`.
        """
        cfg = self.option_values()
        if "hidden" in cfg:
            cfg["hidden"] = check_hidden(cfg["hidden"], self.name)
        cfg["label"] = cfg["label"] or self.name
        return cfg

    def build_model(self) -> TorchModel:
        """The untrained model, its weights initialized from ``seed`` (what :meth:`fit` starts from)."""
        cfg = self.resolve_config()
        seed_everything(cfg["seed"])
        return self.model_cls(self.robot, cfg)

    def data_fields(self) -> tuple[str, ...]:
        """The dataset fields :meth:`fit` reads, checked to be finite before anything is trained.

        Default: those of the default :meth:`loss_fields` (:data:`_LOSS_FIELDS`).
        """
        return _LOSS_FIELDS

    def loss_fields(self, model: TorchModel) -> tuple[str, ...]:
        """The dataset fields :meth:`loss` reads (default :data:`_LOSS_FIELDS`, ``q, qd, qdd, u``)."""
        return _LOSS_FIELDS

    def prepare(self, model: TorchModel, train_set: Dataset, data: Mapping[str, torch.Tensor]) -> None:
        """Set the model's normalization statistics from the training data (default: none).

        Args:
            model: the untrained model.
            train_set: the training trajectories.
            data: their :meth:`loss_fields` as tensors of the model's dtype.
        """

    @abstractmethod
    def loss(self, model: TorchModel) -> LossFn:
        """The training loss ``(module, batch) -> (total, {part: value})`` of ``model.module``."""

    def fit(self, dataset: Dataset, progress: bool | str = False) -> TorchModel:
        """Train on ``dataset`` (of :attr:`robot`); returns the trained model with its ``train_result``.

        ``progress``: show a progress bar (a string: the bar's label, e.g. which of several fits this is).

        Raises:
            DatasetError: no Dataset (a file path, an array), one of another robot, or NaN or infinite values in
                the fields it reads (:meth:`data_fields`).
            ModelError: bad options, a validation split of one trajectory, or a diverging loss.
        """
        self.check_dataset(dataset, self.data_fields())
        model = self.build_model()
        cfg = model.config
        train_set, val_set = split_validation(dataset, cfg["validation"], cfg["seed"])
        fields = self.loss_fields(model)

        def tensors(ds: Dataset | None) -> dict[str, torch.Tensor] | None:
            return None if ds is None else {k: torch.tensor(getattr(ds, k), dtype=model.dtype, device=model.device)
                                            for k in fields}

        data = tensors(train_set)
        self.prepare(model, train_set, data)
        model.train_result = train(model.module, self.loss(model), data, TrainConfig.from_options(cfg, progress),
                                   tensors(val_set))
        model.module.eval()
        return model
