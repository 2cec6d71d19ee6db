"""The feed-forward baseline of the paper: a plain MLP from ``(q, qd, qdd)`` to the actuator inputs ``u``.

``u_hat = u_mean + u_std * MLP((x - x_mean) / x_std)`` with ``x = (phi(q), qd, qdd)``, ``phi`` optionally
``(cos q, sin q)`` for revolute joints; two hidden layers of 64 ReLU by default. It knows no physics: it
provides ``tau = B u`` only when the robot is fully actuated, and no ``H``, ``c``, ``g`` or energy.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from sysid.errors import ModelError, ShapeError
from sysid.identifiers.base import Identifier, Prediction, register_model
from sysid.identifiers.training import (TorchModel, TrainConfig, resolve_device, seed_everything,
                                       train)

__all__ = ["FeedForward", "FeedForwardModel", "FFNN_DEFAULTS"]

#: default options of :class:`FeedForward`.
FFNN_DEFAULTS: dict[str, Any] = {
    "hidden": [64, 64], "activation": "relu", "angle_features": False,
    "epochs": 200, "batch_size": 512, "lr": 3e-3, "lr_schedule": "cosine", "lr_final": 0.01,
    "weight_decay": 0.0, "seed": 0, "validation": 0.0, "patience": None, "checkpoint": None,
    "checkpoint_every": 50, "device": "cpu", "threads": 1, "dtype": "float32", "label": None,
}
_ACT = {"relu": nn.ReLU, "tanh": nn.Tanh, "softplus": nn.Softplus, "elu": nn.ELU}
_DTYPES = {"float32": torch.float32, "float64": torch.float64}


class _MLP(nn.Module):
    """Standardized MLP ``(N, nq + 2 nv) -> (N, nu)``; the statistics are buffers (saved with the weights)."""

    def __init__(self, revolute: list[bool], nv: int, nu: int, hidden: list[int], activation: str):
        super().__init__()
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
        return torch.cat([torch.where(rev, torch.cos(q), q), torch.sin(q[:, rev]), qd, qdd], dim=1)

    def forward(self, q: torch.Tensor, qd: torch.Tensor, qdd: torch.Tensor) -> torch.Tensor:
        x = (self.features(q, qd, qdd) - self.x_mean) / self.x_std
        return self.u_mean + self.u_std * self.mlp(x)


@register_model
class FeedForwardModel(TorchModel):
    """A trained feed-forward net: predicts ``u`` (and ``tau = B u`` if fully actuated)."""

    type_name = "ffnn"
    provides = frozenset({"tau"})

    def __init__(self, robot: Any, config: dict[str, Any]):
        super().__init__(robot, config)
        if config.get("dtype", "float32") not in _DTYPES or config.get("activation", "relu") not in _ACT:
            raise ModelError(f"bad ffnn options: dtype={config.get('dtype')!r}, "
                             f"activation={config.get('activation')!r}")
        self.dtype = _DTYPES[self.config["dtype"]]
        self.device = resolve_device(self.config.get("device"))
        flags = robot.revolute if self.config["angle_features"] and robot.nq == robot.nv \
            else [False] * robot.nq
        self.module = _MLP(flags, robot.nv, robot.nu, [int(h) for h in self.config["hidden"]],
                           self.config["activation"]).to(device=self.device, dtype=self.dtype).eval()
        B = np.asarray(robot.actuation, dtype=float)
        self.fully_actuated = B.shape[0] == B.shape[1] and np.linalg.matrix_rank(B) == B.shape[0]
        if not self.fully_actuated:
            self.provides = frozenset()
        self.train_result = None

    def _tensor(self, x: np.ndarray, size: int, what: str, n: int | None = None) -> torch.Tensor:
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != size or (n is not None and x.shape[0] != n):
            raise ShapeError(f"{what} must have shape ({n if n is not None else 'N'}, {size}), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ShapeError(f"{what} contains NaN or infinite values")
        return torch.tensor(x, dtype=self.dtype, device=self.device)

    @torch.no_grad()
    def predict(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> Prediction:
        r = self.robot
        q = self._tensor(q, r.nq, "q")
        qd, qdd = self._tensor(qd, r.nv, "qd", q.shape[0]), self._tensor(qdd, r.nv, "qdd", q.shape[0])
        u = self.module(q, qd, qdd).to("cpu", torch.float64).numpy()
        return Prediction(u=u, tau=u @ r.actuation.T if self.fully_actuated else None)



def _loss(module: _MLP, b: dict[str, torch.Tensor]):
    err = ((module(b["q"], b["qd"], b["qdd"]) - b["u"]) / module.u_std) ** 2
    mse = err.mean()
    return mse, {"inverse": mse}


class FeedForward(Identifier):
    """Feed-forward baseline identifier (options: :data:`FFNN_DEFAULTS`; training ones as for DeLaN)."""

    name = "ffnn"
    #: the option names it takes (the registry drops others).
    options = frozenset(FFNN_DEFAULTS)

    def fit(self, dataset: Any, progress: bool = False) -> FeedForwardModel:
        dataset.check_robot(self.robot)
        cfg = {**FFNN_DEFAULTS, **self.config}
        cfg["hidden"] = [int(h) for h in cfg["hidden"]]
        cfg["label"] = cfg["label"] or "ffnn"
        seed_everything(cfg["seed"])
        model = FeedForwardModel(self.robot, cfg)
        m = model.module
        if cfg["validation"]:
            if dataset.n_trajectories < 2:
                raise ModelError("validation needs a dataset of at least two trajectories")
            train_set, val_set = dataset.split(cfg["validation"], seed=cfg["seed"])
        else:
            train_set, val_set = dataset, None

        def tensors(ds):
            return None if ds is None else {k: torch.tensor(getattr(ds, k), dtype=model.dtype,
                                                            device=model.device)
                                            for k in ("q", "qd", "qdd", "u")}

        data = tensors(train_set)
        with torch.no_grad():
            x = m.features(data["q"], data["qd"], data["qdd"])
            std = x.std(0)
            m.x_mean.copy_(x.mean(0))
            m.x_std.copy_(torch.where(std > 1e-8, std, torch.ones_like(std)))
            su = data["u"].std(0) if len(data["u"]) > 1 else torch.ones_like(m.u_std)
            m.u_mean.copy_(data["u"].mean(0))
            m.u_std.copy_(torch.where(su > 1e-8, su, torch.ones_like(su)))
        tcfg = TrainConfig(**{k: cfg[k] for k in ("epochs", "batch_size", "lr", "lr_schedule", "lr_final",
                                                  "weight_decay", "seed", "patience", "checkpoint",
                                                  "checkpoint_every", "device", "threads")}, progress=progress)
        model.train_result = train(m, _loss, data, tcfg, tensors(val_set))
        return model
