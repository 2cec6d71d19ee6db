"""The feed-forward baseline of the paper: a plain MLP from ``(q, qd, qdd)`` to the actuator inputs ``u``.

``u_hat = u_mean + u_std * MLP((x - x_mean) / x_std)`` with ``x = (phi(q), qd, qdd)``, ``phi`` optionally
``(cos q, sin q)`` for revolute joints; two hidden layers of 64 SiLU by default, trained in batches of 64.
It knows no physics: it provides ``tau = B u`` only when the robot is fully actuated, and no ``H``, ``c``,
``g`` or energy. Why the defaults are what they are: ``benchmarks/results/ffnn_baseline.md``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from torch import nn

from sysid.errors import ModelError
from sysid.identifiers.base import Prediction, register_model
from sysid.identifiers.registry import TORCH_DEFAULTS
from sysid.identifiers.torch_base import TorchIdentifier, TorchModel
from sysid.identifiers.training import LossFn
from sysid.robot.symmetry import resolve_invariant

if TYPE_CHECKING:
    from sysid.data import Dataset
    from sysid.robot import Robot

__all__ = ["FeedForward", "FeedForwardModel", "FFNN_DEFAULTS", "FFNN_TRAIN_DEFAULTS"]

#: the training options in which the feed-forward net departs from the shared ones: batches of 64 (8x the
#: Adam steps per epoch of the shared 512).
FFNN_TRAIN_DEFAULTS: Mapping[str, Any] = {"batch_size": 64}

#: default options of :class:`FeedForward`: the network's, then the training options every torch identifier
#: shares (:data:`sysid.identifiers.registry.TORCH_DEFAULTS`) with :data:`FFNN_TRAIN_DEFAULTS` over them.
#: A saved model keeps the options it was fitted with (``config.json``), whatever these become.
FFNN_DEFAULTS: Mapping[str, Any] = {"hidden": [64, 64], "activation": "silu", "angle_features": False,
                                    "invariant": False, **TORCH_DEFAULTS, **FFNN_TRAIN_DEFAULTS}
_ACT = {"relu": nn.ReLU, "tanh": nn.Tanh, "softplus": nn.Softplus, "elu": nn.ELU, "silu": nn.SiLU,
        "gelu": nn.GELU}


class _MLP(nn.Module):
    """Standardized MLP ``(N, nq + 2 nv) -> (N, nu)``; the statistics are buffers (saved with the weights).

    ``invariant``: position coordinates left out of the input (cyclic ones, whose value the dynamics does not
    depend on; their velocity and acceleration stay in).
    """

    def __init__(self, revolute: list[bool], nv: int, nu: int, hidden: list[int], activation: str,
                 invariant: tuple[int, ...] = ()):
        super().__init__()
        keep = [k for k in range(len(revolute)) if k not in set(invariant)]
        self._removed = len(keep) < len(revolute)
        self.register_buffer("keep_index", torch.tensor(keep, dtype=torch.long), persistent=False)
        revolute = [revolute[k] for k in keep]
        self.register_buffer("revolute", torch.tensor(revolute, dtype=torch.bool), persistent=False)
        n_in = len(revolute) + int(sum(revolute)) + 2 * nv
        widths = [n_in, *hidden]
        layers: list[nn.Module] = []
        for a, b in zip(widths[:-1], widths[1:]):
            layers += [nn.Linear(a, b), _ACT[activation]()]
        layers.append(nn.Linear(widths[-1], nu))
        self.mlp = nn.Sequential(*layers)
        self.register_buffer("x_mean", torch.zeros(n_in))
        self.register_buffer("x_std", torch.ones(n_in))
        self.register_buffer("u_mean", torch.zeros(nu))
        self.register_buffer("u_std", torch.ones(nu))

    def features(self, q: torch.Tensor, qd: torch.Tensor, qdd: torch.Tensor) -> torch.Tensor:
        rev = self.revolute
        if self._removed:
            q = q.index_select(1, self.keep_index)
        return torch.cat([torch.where(rev, torch.cos(q), q), torch.sin(q[:, rev]), qd, qdd], dim=1)

    def forward(self, q: torch.Tensor, qd: torch.Tensor, qdd: torch.Tensor) -> torch.Tensor:
        x = (self.features(q, qd, qdd) - self.x_mean) / self.x_std
        return self.u_mean + self.u_std * self.mlp(x)


@register_model
class FeedForwardModel(TorchModel):
    """A trained feed-forward net: predicts ``u`` (and ``tau = B u`` if fully actuated)."""

    type_name = "ffnn"
    provides = frozenset({"tau"})

    def __init__(self, robot: Robot, config: dict[str, Any], module: _MLP | None = None):
        config = {**FFNN_DEFAULTS, **config}
        if config["activation"] not in _ACT:
            raise ModelError(f"unknown ffnn activation {config['activation']!r}; choose from {sorted(_ACT)}")
        super().__init__(robot, config, module)
        B = np.asarray(robot.actuation, dtype=float)
        self.fully_actuated = B.shape[0] == B.shape[1] and np.linalg.matrix_rank(B) == B.shape[0]
        if not self.fully_actuated:
            self.provides = frozenset()

    def build_module(self) -> _MLP:
        """The untrained MLP ``(q, qd, qdd) -> u`` for :attr:`robot` and :attr:`config`."""
        r, cfg = self.robot, self.config
        flags = r.revolute if cfg["angle_features"] and r.nq == r.nv else [False] * r.nq
        invariant = resolve_invariant(r, cfg.get("invariant"))
        if invariant and r.nq != r.nv:
            raise ModelError(f"ffnn: invariant needs nq == nv (no continuous joints); {r.name!r} has nq={r.nq}, "
                             f"nv={r.nv}")
        return _MLP(flags, r.nv, r.nu, [int(h) for h in cfg["hidden"]], cfg["activation"], invariant)

    @torch.no_grad()
    def predict(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> Prediction:
        """The net's ``u`` ``(N, nu)``, and ``tau = B u`` ``(N, nv)`` on a fully actuated robot (else ``None``)."""
        u = self.module(*self.states(q, qd, qdd)).to("cpu", torch.float64).numpy()
        return Prediction(u=u, tau=u @ self.robot.actuation.T if self.fully_actuated else None)


def _loss(module: _MLP, b: Mapping[str, torch.Tensor]):
    err = ((module(b["q"], b["qd"], b["qdd"]) - b["u"]) / module.u_std) ** 2
    mse = err.mean()
    return mse, {"inverse": mse}


class FeedForward(TorchIdentifier):
    """Feed-forward baseline identifier.

    Options (defaults in :data:`FFNN_DEFAULTS`): ``hidden`` (widths, ``[64, 64]``), ``activation``
    (``silu``, i.e. ``x sigmoid(x)``, the default; ``tanh``, ``relu``, ``softplus``, ``elu``, ``gelu``),
    ``angle_features`` (revolute angles as ``(cos q, sin q)``), ``invariant`` (``False``; ``True``/``"auto"``
    leaves the robot's cyclic coordinates, :func:`sysid.robot.invariant_coordinates`, out of the position input,
    or a list of joint indices), and the training options of every torch
    identifier (as for :class:`~sysid.identifiers.delan.DeLaN`), except ``batch_size``: 64
    (:data:`FFNN_TRAIN_DEFAULTS`). A model saved with the earlier defaults (ReLU, batches of 512) keeps them:
    they are in its ``config.json``.
    """

    name = "ffnn"
    defaults = FFNN_DEFAULTS
    model_cls = FeedForwardModel

    def resolve_config(self) -> dict[str, Any]:
        """The options (see :meth:`TorchIdentifier.resolve_config`), ``invariant`` as a list of indices."""
        cfg = super().resolve_config()
        cfg["invariant"] = list(resolve_invariant(self.robot, cfg["invariant"]))
        return cfg

    def prepare(self, model: FeedForwardModel, train_set: Dataset, data: Mapping[str, torch.Tensor]) -> None:
        """Standardization of the net's input ``x`` and output ``u`` by the training data's mean and std.

        The mean and standard deviation are in the model's dtype and saved with the weights.
        """
        m = model.module
        with torch.no_grad():
            x = m.features(data["q"], data["qd"], data["qdd"])
            std = x.std(0)
            m.x_mean.copy_(x.mean(0))
            m.x_std.copy_(torch.where(std > 1e-8, std, torch.ones_like(std)))
            su = data["u"].std(0) if len(data["u"]) > 1 else torch.ones_like(m.u_std)
            m.u_mean.copy_(data["u"].mean(0))
            m.u_std.copy_(torch.where(su > 1e-8, su, torch.ones_like(su)))

    def loss(self, model: FeedForwardModel) -> LossFn:
        """The training loss ``mean(((u_hat - u) / u_std)^2)``: the inverse-model error over the training std."""
        return _loss
