r"""Grey-box identifier: the physically consistent rigid-body + drive model plus a small, gated learned residual.

.. math::

    \tau = \underbrace{H(q)\ddot q + c(q, \dot q) + g(q) + \tau_d(\dot q, \ddot q)}_{\texttt{lr-consistent}}
        + \alpha \circ r(q, \dot q, \ddot q)

**Linear part.** :class:`~sysid.identifiers.linear.LinearRegression` with ``method="consistent"`` and its
options and measured-data defaults (friction, offsets, rotor inertia through the transmission on measured
data; the rigid body alone on simulated data), fitted first, on the whole dataset: it *is* the ``lr-consistent``
model of the same data.

**Residual.** A feed-forward net ``r`` (the feed-forward identifier's standardized MLP,
:class:`sysid.identifiers.ffnn.FeedForward`'s, on ``(cos q, sin q, qd, qdd)``) trained afterwards, with the
linear part fixed, on the linear model's residual ``e = B u - tau_lin`` (or ``tau - tau_lin`` with
``target="tau"``), by the shared training loop. Loss, per joint normalized by the residual's standard deviation
``s_j`` on the training part:

.. math::

    \frac{1}{N n}\sum_{n, j} \Bigl(\frac{r_j - e_j}{s_j}\Bigr)^2 + \lambda \frac{1}{N n}\sum_{n, j}
        \Bigl(\frac{r_j}{s_j}\Bigr)^2,

an L2 penalty on the residual's *output* with weight ``lambda = residual_weight`` (default
:data:`RESIDUAL_WEIGHT` = 0.1): pointwise its minimizer is ``r = e / (1 + lambda)``, so the residual keeps at
most ``1 / (1 + lambda)`` (91 %) of any systematic part and shrinks toward zero what it cannot fit consistently.
Adam's ``weight_decay`` (default 0) can add a ridge on the weights.

**Validation gate.** The residual is trained on the first part of the data and judged on a held-out part
(``validation``: that fraction of the trajectories, or of the samples at the end of a single trajectory, as
:meth:`sysid.data.Dataset.split_tail`). Per joint the scale ``alpha_j in [0, 1]`` minimizing the held-out
squared error of ``e_j - alpha_j r_j`` is taken (least squares, clipped), and kept only if it lowers that
joint's held-out MSE by at least the fraction ``gate_gain`` (default :data:`GATE_GAIN` = 5 %: the held-out part
of a measured log is a short slice of a correlated time series, on which gains of a few percent are within its
noise); otherwise ``alpha_j = 0``. A joint whose residual RMS is below :data:`NEGLIGIBLE` of its target's RMS gets
``alpha_j = 0`` without a test (the consistent solve's own accuracy leaves residuals of about ``1e-8`` of the torque on
exact data, which a net can learn, but which are no model error), and with every joint so, nothing is trained. So on
data the rigid-body model explains the prediction *equals* ``lr-consistent``'s (bit for bit: the residual is not
evaluated when every ``alpha_j`` is zero), and no joint gets a residual that did not help on held-out data.

**What the model provides.** ``tau`` (and ``u = B^+ tau``) include the residual. The residual is a torque
correction only: ``H``, ``dH/dt``, ``c``, ``C``, ``g``, the forward dynamics and the energy are the consistent
model's (the residual depends on ``qdd``, and has no structure), so every diagnostic of a physically consistent
model still applies, and :attr:`GreyModel.provides` is the linear model's set.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from torch import nn

from sysid._io import read_json_object
from sysid.errors import ModelError
from sysid.identifiers.base import Prediction, register_model
from sysid.identifiers.ffnn import _MLP
from sysid.identifiers.linear import LINEAR_DEFAULTS, LinearModel, LinearRegression
from sysid.identifiers.registry import TORCH_DEFAULTS
from sysid.identifiers.torch_base import TorchIdentifier, TorchModel
from sysid.identifiers.training import TrainConfig, train

if TYPE_CHECKING:
    from sysid.data import Dataset
    from sysid.robot import Robot

__all__ = ["GreyBox", "GreyModel", "GREY_DEFAULTS", "RESIDUAL_WEIGHT", "GATE_GAIN", "NEGLIGIBLE"]

#: default weight ``lambda`` of the L2 penalty on the residual's output (see the module docstring).
RESIDUAL_WEIGHT = 0.1
#: default least relative lowering of a joint's held-out MSE for its residual to be kept (see the module docstring).
GATE_GAIN = 0.05
#: a joint whose residual RMS is below this fraction of its target's RMS gets no residual (see the module docstring).
NEGLIGIBLE = 1e-6

#: the linear part's options (:class:`~sysid.identifiers.linear.LinearRegression`'s, method fixed).
_LINEAR_KEYS = tuple(k for k in LINEAR_DEFAULTS if k not in ("method", "label"))

#: default options of :class:`GreyBox`: the residual's, the linear part's, the training ones.
GREY_DEFAULTS: Mapping[str, Any] = {
    "hidden": [32, 32], "activation": "tanh", "angle_features": True, "residual_weight": RESIDUAL_WEIGHT,
    "gate_gain": GATE_GAIN, **{k: LINEAR_DEFAULTS[k] for k in _LINEAR_KEYS},
    **TORCH_DEFAULTS, "epochs": 200, "validation": 0.2,
}


class _Residual(nn.Module):
    """The residual MLP ``(q, qd, qdd) -> (N, nv)`` and its per-joint gate ``alpha`` (a buffer, saved)."""

    def __init__(self, mlp: _MLP, nv: int):
        super().__init__()
        self.mlp = mlp
        self.register_buffer("gate", torch.zeros(nv))

    def forward(self, q: torch.Tensor, qd: torch.Tensor, qdd: torch.Tensor) -> torch.Tensor:
        return self.gate * self.mlp(q, qd, qdd)


@register_model
class GreyModel(TorchModel):
    """A fitted grey-box model: :attr:`linear` (the consistent model) plus the gated residual ``module``.

    Saved as ``weights.pt`` (the residual and its gate) and the linear part in the subfolder ``linear/``.

    Attributes:
        linear: the :class:`~sysid.identifiers.linear.LinearModel` (``method="consistent"``).
        gate: ``(nv,)`` the residual's scale per joint (zero: that joint is the linear model's).
        info: fit facts (``gate``, held-out MSE per joint without and with the residual, ``trained``).
    """

    type_name = "grey"

    def __init__(self, robot: Robot, config: dict[str, Any], module: _Residual | None = None,
                 linear: LinearModel | None = None):
        super().__init__(robot, {**GREY_DEFAULTS, **config}, module)
        self.info: dict[str, Any] = dict(self.config.get("info") or {})
        self.linear: LinearModel | None = None
        if linear is not None:
            self.attach(linear)

    def attach(self, linear: LinearModel) -> None:
        """Set the linear part (and :attr:`provides`, its set: the residual is a torque correction only)."""
        if linear.method != "consistent":
            raise ModelError(f"the grey-box model's linear part must be a consistent fit, got {linear.method!r}")
        linear.check_robot(self.robot)
        self.linear = linear
        self.provides = linear.provides

    def build_module(self) -> _Residual:
        """The untrained gated residual net ``(q, qd, qdd) -> r`` ``(N, nv)`` for :attr:`robot` and :attr:`config`."""
        r, cfg = self.robot, self.config
        if cfg["activation"] not in ("relu", "tanh", "softplus", "elu"):
            raise ModelError(f"unknown grey activation {cfg['activation']!r}; choose relu, tanh, softplus or elu")
        flags = r.revolute if cfg["angle_features"] and r.nq == r.nv else [False] * r.nq
        return _Residual(_MLP(list(flags), r.nv, r.nv, [int(h) for h in cfg["hidden"]], cfg["activation"]), r.nv)

    @property
    def gate(self) -> np.ndarray:
        """``(nv,)`` the residual's scale ``alpha_j`` per joint (zero: that joint is the linear model's)."""
        return self.module.gate.to("cpu", torch.float64).numpy().copy()

    # ------------------------------------------------------------------ predictions
    @torch.no_grad()
    def residual_torque(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """``(N, nv)`` the gated residual ``alpha * r(q, qd, qdd)`` (exact zeros when every gate is zero)."""
        x = self.states(q, qd, qdd)
        if not self.module.gate.any():
            return np.zeros(tuple(x[1].shape))
        return self.module(*x).to("cpu", torch.float64).numpy()

    def predict(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> Prediction:
        """``tau = tau_consistent + alpha * r`` ``(N, nv)`` and ``u = B^+ tau`` ``(N, nu)``."""
        lin = self.linear.predict(q, qd, qdd)
        if not self.module.gate.any():
            return lin
        tau = lin.tau + self.residual_torque(q, qd, qdd)
        return Prediction(u=self.robot.actuator_inputs(tau), tau=tau)

    # the structured quantities: the consistent model's (the residual is a torque correction only)
    def _structured(self, quantity: str, *args: np.ndarray | None) -> np.ndarray:
        """The consistent model's ``quantity`` at ``args`` (H, c, C, g, their derivatives, energy, drive)."""
        return getattr(self.linear, quantity)(*args)

    def drive_torque(self, qd: np.ndarray, qdd: np.ndarray | None = None) -> np.ndarray:
        """``(N, nv)`` the consistent model's drive forces (friction, offsets; rotor inertia with ``qdd``)."""
        return self._structured("drive_torque", qd, qdd)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """``(N, nv, nv)`` the consistent model's ``H(q) + R^T diag(Ia) R``."""
        return self._structured("mass_matrix", q)

    def mass_matrix_dot(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``(N, nv, nv)`` the consistent model's ``dH/dt``."""
        return self._structured("mass_matrix_dot", q, qd)

    def coriolis(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``(N, nv)`` the consistent model's ``c``."""
        return self._structured("coriolis", q, qd)

    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``(N, nv, nv)`` the consistent model's ``C``."""
        return self._structured("coriolis_matrix", q, qd)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """``(N, nv)`` the consistent model's ``g``."""
        return self._structured("gravity", q)

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``(N, nv)`` the consistent model's forward dynamics (without the residual)."""
        return self._structured("forward_dynamics", q, qd, u)

    def energy(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``(N,)`` the consistent model's energy [J]."""
        return self._structured("energy", q, qd)

    # ------------------------------------------------------------------ persistence
    def _save(self, directory: Path) -> None:
        super()._save(directory)
        self.linear.save(directory / "linear")

    @classmethod
    def _load(cls, robot: Robot, config: dict[str, Any], directory: Path) -> GreyModel:
        model = super()._load(robot, config, directory)
        sub = Path(directory) / "linear"
        meta = read_json_object(sub / "config.json", ModelError, f"no linear part in {sub} (config.json missing)")
        if meta.get("type") != LinearModel.type_name or not isinstance(meta.get("config"), dict):
            raise ModelError(f"{sub / 'config.json'} is not a saved linear model")
        model.attach(LinearModel._load(robot, meta["config"], sub))
        return model


def _residual_loss(weight: float):
    """``mean(((r - e) / s)^2) + weight * mean((r / s)^2)`` of a :class:`_Residual` (ungated net)."""
    def loss(module: _Residual, b: Mapping[str, torch.Tensor]):
        out = module.mlp(b["q"], b["qd"], b["qdd"])
        fit = (((out - b["e"]) / module.mlp.u_std) ** 2).mean()
        penalty = ((out / module.mlp.u_std) ** 2).mean()
        return fit + weight * penalty, {"fit": fit, "penalty": penalty}
    return loss


class GreyBox(TorchIdentifier):
    """Grey-box identifier: ``lr-consistent`` plus a gated learned torque residual (module docstring).

    Options (defaults in :data:`GREY_DEFAULTS`):
        hidden (list[int]): widths of the residual MLP, ``[32, 32]`` (a small net: a correction).
        activation (str): ``tanh`` (default; smooth), ``relu``, ``softplus`` or ``elu``.
        angle_features (bool): revolute angles fed as ``(cos q, sin q)`` (default ``True``).
        residual_weight (float): ``lambda >= 0`` of the L2 penalty on the residual's output, default
            :data:`RESIDUAL_WEIGHT` = 0.1 (the residual keeps at most ``1 / (1 + lambda)`` of what it fits).
        gate_gain (float): in ``[0, 1)``; a joint keeps its residual only if the held-out MSE drops by this
            fraction, default :data:`GATE_GAIN` = 0.05.
        validation (float): in ``(0, 1)``; the held-out fraction the gate judges on, default 0.2.
        friction, friction_eps, friction_side, offset, rotor_inertia, drive, drive_joints, tol, target,
        joint_weights, prior, prior_weight, epsilon, solver, mass_range, total_mass, com_box: the linear
            part's (:class:`~sysid.identifiers.linear.LinearRegression`, ``method="consistent"``).
        epochs (default 200), batch_size, lr, lr_schedule, lr_final, lr_warmup, weight_decay, seed, threads, device,
        dtype, time_budget (seconds of training; it ends after the epoch that exceeds it), patience,
        checkpoint_every: the residual's training (:class:`~sysid.identifiers.training.TrainConfig`).

    Raises:
        ModelError: an unknown option or a bad value (``residual_weight < 0``, ``validation`` not in (0, 1), a
            bad linear option), in one line.
    """

    name = "grey"
    defaults = GREY_DEFAULTS
    model_cls = GreyModel

    def __init__(self, robot: Robot, **config: Any):
        super().__init__(robot, **config)
        cfg = {**self.defaults, **config}
        weight = cfg["residual_weight"]
        if not _finite_at_least(weight, 0.0):
            raise ModelError(f"residual_weight must be a finite number >= 0, got {weight!r}")
        if not _finite_at_least(cfg["gate_gain"], 0.0) or cfg["gate_gain"] >= 1:
            raise ModelError(f"gate_gain must be a number in [0, 1), got {cfg['gate_gain']!r}")
        if not cfg["validation"] > 0:
            raise ModelError(f"validation must be a fraction in (0, 1) (the gate's held-out part), got "
                             f"{cfg['validation']!r}")
        self._linear = LinearRegression(robot, method="consistent", **{k: cfg[k] for k in _LINEAR_KEYS})

    def data_fields(self) -> tuple[str, ...]:
        """The dataset fields the fit reads: ``q, qd, qdd`` and the linear part's target (``u`` or ``tau``)."""
        return ("q", "qd", "qdd", "u" if self.option_values()["target"] == "u" else "tau")

    def loss(self, model: GreyModel):
        """The residual's loss ``mean(((r - e) / s)^2) + residual_weight * mean((r / s)^2)`` (ungated net)."""
        return _residual_loss(float(model.config["residual_weight"]))

    def fit(self, dataset: Dataset, progress: bool = False) -> GreyModel:
        """Fit the consistent model on ``dataset``, then the residual on its error, then the gate.

        Raises:
            DatasetError: no Dataset (a file path, an array), one of another robot, or one too short to hold out
                the gate's part.
            ModelError: the consistent solve failed, or training diverged.
        """
        robot = self.robot
        self.check_dataset(dataset, self.data_fields())
        cfg0 = self.resolve_config()
        linear = self._linear.fit(dataset)
        linear.config["label"] = f"{cfg0['label']}.linear"
        linear.name = linear.config["label"]
        model = self.build_model()
        cfg = model.config
        fit_set, val_set = dataset.split_holdout(float(cfg["validation"]), int(cfg["seed"]))

        def target(ds: Dataset) -> np.ndarray:
            return ds.u @ robot.actuation.T if cfg["target"] == "u" else ds.tau

        def error(ds: Dataset) -> np.ndarray:
            return target(ds) - linear.predict(ds.q, ds.qd, ds.qdd).tau

        e_fit, e_val = error(fit_set), error(val_set)
        rms = np.sqrt(np.mean(e_fit ** 2, axis=0))
        significant = rms > NEGLIGIBLE * np.sqrt(np.mean(target(fit_set) ** 2, axis=0))
        info: dict[str, Any] = {"linear_fit_seconds": linear.info.get("fit_seconds"), "trained": False,
                                "residual_rms": rms.tolist(),
                                "validation_samples": len(val_set)}
        gate = np.zeros(robot.nv)
        if significant.any():
            data = {k: torch.tensor(getattr(fit_set, k), dtype=model.dtype, device=model.device)
                    for k in ("q", "qd", "qdd")}
            data["e"] = torch.tensor(e_fit, dtype=model.dtype, device=model.device)
            self._standardize(model, data)
            model.train_result = train(model.module, self.loss(model), data, TrainConfig.from_options(cfg, progress))
            model.module.eval()
            with torch.no_grad():
                r_val = model.module.mlp(*model.states(val_set.q, val_set.qd, val_set.qdd)).to(
                    "cpu", torch.float64).numpy()
            gate, mse0, mse1 = _gate(e_val, r_val, float(cfg["gate_gain"]))
            gate = np.where(significant, gate, 0.0)
            mse1 = np.where(significant, mse1, mse0)
            info.update({"trained": True, "train_seconds": model.train_result.seconds,
                         "validation_mse_linear": mse0.tolist(), "validation_mse_grey": mse1.tolist()})
        model.module.gate.copy_(torch.as_tensor(gate))
        info["gate"] = gate.tolist()
        model.config["info"] = info
        model.info = info
        model.attach(linear)
        return model

    @staticmethod
    def _standardize(model: GreyModel, data: Mapping[str, torch.Tensor]) -> None:
        """Input standardization by the fit part's mean and std; output scale ``s_j`` = the residual's RMS.

        The output mean is zero (so the scale is the RMS about zero, not the std): the residual is a correction
        around the linear model.
        """
        m = model.module.mlp
        with torch.no_grad():
            x = m.features(data["q"], data["qd"], data["qdd"])
            std = x.std(0)
            m.x_mean.copy_(x.mean(0))
            m.x_std.copy_(torch.where(std > 1e-8, std, torch.ones_like(std)))
            se = data["e"].pow(2).mean(0).sqrt()
            m.u_mean.zero_()
            m.u_std.copy_(torch.where(se > 1e-12 * se.max(), se, torch.ones_like(se)))


def _gate(e: np.ndarray, r: np.ndarray, gain: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per joint ``alpha = clip(<e, r> / <r, r>, 0, 1)`` on the held-out part, and the MSEs without and with it.

    ``alpha`` is zeroed unless ``MSE(e - alpha r) <= (1 - gain) MSE(e)``; returns ``(alpha, MSE without, MSE with)``.
    """
    rr = (r * r).sum(0)
    alpha = np.clip(np.divide((e * r).sum(0), rr, out=np.zeros_like(rr), where=rr > 0), 0.0, 1.0)
    mse0 = (e ** 2).mean(0)
    mse1 = ((e - alpha * r) ** 2).mean(0)
    keep = mse1 <= (1.0 - gain) * mse0
    alpha = np.where(keep, alpha, 0.0)
    return alpha, mse0, np.where(keep, mse1, mse0)


def _finite_at_least(value: Any, low: float) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(value) and value >= low
