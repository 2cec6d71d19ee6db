"""Deep Lagrangian Networks (DeLaN) behind the identifier interface, with four underactuated modes.

The network (:class:`sysid.identifiers.delan.net.LagrangianNet`) learns the Cholesky factor ``L(q)`` of the
inertia matrix ``H = L L^T`` (plus a small constant floor, option ``inertia_floor``) and the gravity force
``g(q)`` (or a potential ``V`` with ``g = dV/dq``); the Euler-Lagrange equation gives the inverse model
``tau = H qdd + c(q, qd) + g`` with the derivatives computed analytically in the forward pass.

Losses (each weighted; ``0`` switches one off), all MSEs normalized per component by the training targets'
standard deviation when ``normalize`` is on:

* inverse model: ``tau_hat`` against ``tau`` (or ``u_hat`` against ``u``, see the modes);
* forward model: ``qdd_hat = H^-1 (B u - c - g)`` against ``qdd``;
* energy balance: ``dE/dt = qd^T (H qdd + 1/2 Hdot qd + g)`` against the input power ``qd^T B u``;
* ridge ``lambda (theta^T theta + phi^T phi)`` through Adam's ``weight_decay = 2 lambda``.

**Per-joint scales** (option ``scale``): ``H = S L~ L~^T S`` and ``g = G g~`` with learned constant diagonals ``S``,
``G``; the inertia and gravity of a 6- or 7-joint arm span three orders of magnitude between the base and the
wrist, which the network's order-1 outputs then need not.

Underactuated modes (``mode``; a fully actuated robot always trains the plain inverse model on ``tau``):

* ``"free"``: targets ``tau`` with zeros for the passive joints; the net must learn to output zero there
  (the paper's first method). ``predict`` returns the raw ``tau_hat``.
* ``"passive_zero"``: the passive components of ``tau_hat`` are set to zero at the end of the forward pass,
  trained on ``tau``.
* ``"projected"``: ``u_hat = (B^T B)^-1 B^T tau_hat`` (the paper's eq. 16), trained on ``u``.
* ``"principled"``: ``B`` known; trained on ``u`` through the forward model and the energy balance, plus the
  actuated rows of the inverse model (Lutter et al., IROS 2019), and (``w_passive``) the passive rows of the
  Euler-Lagrange equation, whose right-hand side ``N^T B u`` is exactly zero when ``B`` is known.

In the last three modes ``predict`` returns ``tau = B u_hat`` (the generalized forces the actuators apply;
zero on passive joints).

**Drive terms** (options ``friction``, ``friction_eps``, ``friction_side``, ``offset``, ``rotor_inertia``,
``drive``, ``drive_joints``, the same as linear regression's, with the same measured-data defaults: see
:mod:`sysid.identifiers.drive_options`). Real joint torques are dominated by friction, rotor inertia and offsets,
which a Lagrangian network cannot represent (friction is not conservative; ``c`` is quadratic in ``qd``). A
structured drive part (:class:`sysid.identifiers.delan.drive_net.DriveTerms`, a plain autograd add-on beside the fused
network node) adds, learned jointly with the network,

    tau = H qdd + c + g + tau_d,   tau_d = A^T (f_v v + f_c tanh(v / eps)) + tau_0 + H_r qdd,   v = A qd,

with ``f_v, f_c >= 0`` (friction per motor through the transmission ``R`` or per joint), ``H_r = R^T diag(I_a) R``
with ``I_a >= 0`` (signs guaranteed by a softplus) and free offsets ``tau_0``. The forward model inverts all of it,
``qdd = (H + H_r)^-1 (B u - tau_f(qd) - c - g)`` (``tau_f``: friction and offsets); the energy loss compares
``qd^T tau`` of the whole model with the input power ``qd^T B u``: the rigid body's and rotor's energy rate, the
offsets' (a linear potential) and the dissipated power ``v^T (f_v v + f_c tanh(v / eps)) >= 0``. On simulated data
the defaults add nothing (no parameter, no change to training). Adam's ``weight_decay`` also pulls the drive part's
raw parameters toward zero (the softplus' ``0.69`` of their scale).

**A prior** (option ``prior="urdf"``, fully actuated robots): the robot's own rigid-body model, its URDF's inertial
parameters (usually CAD), is the prior Lagrangian, and the network learns a correction to it,

    tau = RNEA_urdf(q, qd, qdd) + H_net qdd + c_net + g_net + tau_d,    H = H_urdf + H_net + H_r,

trained on the residual ``tau - RNEA_urdf`` with the inverse loss plus ``prior_weight`` times the mean square of the
network's own torque over the torque scale (the correction stays small where the data do not ask for one; large
weights give the URDF plus the drive part). The drive part starts from its
bounded least-squares fit of the residual (:meth:`DriveTerms.start_from`), and the correction from about zero
(the head's weights zero: a constant ``L = (softplus(diag_bias) + diag_offset) I`` with ``diag_bias``
:data:`PRIOR_DIAG_BIAS`, and ``g = 0``). ``H_net >= 0``: the correction can add inertia to the URDF's, not remove
it (a CAD heavier than the arm cannot be corrected). The kinetic energies add, so every diagnostic applies to the
whole model (:class:`DeLaNModel`; a Lagrangian sum with ``potential=True``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
import torch.nn.functional as F

from sysid.errors import ModelError
from sysid.identifiers.drive_options import (
    DRIVE_DEFAULTS,
    check_drive_options,
    resolve_drive,
)
from sysid.identifiers.torch_base import TorchIdentifier, split_validation
from sysid.identifiers.training import LossFn
from sysid.robot.regression import DriveModel
from sysid.robot.symmetry import resolve_invariant

if TYPE_CHECKING:
    from sysid.data import Dataset
    from sysid.robot import Robot

from sysid.identifiers.delan.model import (
    DELAN_DEFAULTS,
    MODES,
    DeLaNModel,
    DeLaNModule,
    check_inertia_floor,
    check_nonnegative,
    check_prior,
    fully_actuated,
    resolve_config,
)

__all__ = ["DeLaN", "DeLaNModel", "DELAN_DEFAULTS", "MODES", "MODE_WEIGHTS", "PRIOR_DIAG_BIAS", "AUTO_PRIOR_WEIGHTS",
           "AUTO_HOLDOUT", "SCALE_SPREAD", "SCALED_LR", "SCALED_WARMUP", "SCALED_FLOOR", "SCALED_LAST_GAIN",
           "initial_scales",
           "resolve_scale", "torque_spread"]

#: per mode, the default ``(w_inverse, w_forward, w_energy, w_passive)`` (see :class:`DeLaN`).
MODE_WEIGHTS: dict[str, tuple[float, float, float, float]] = {
    "free": (1.0, 0.0, 0.0, 0.0), "passive_zero": (1.0, 0.0, 0.0, 0.0), "projected": (1.0, 0.0, 0.0, 0.0),
    "principled": (1.0, 1.0, 1.0, 10.0),
}


def _weights(mode: str, cfg: Mapping[str, Any]) -> tuple[float, float, float, float]:
    """``(w_inverse, w_forward, w_energy, w_passive)``: the configured ones, else the mode's defaults.

    ``w_passive`` only acts in the ``principled`` mode (the other modes' inverse losses already decide what
    the passive rows get).
    """
    default = MODE_WEIGHTS[mode]
    w = [float(d if cfg.get(k) is None else cfg[k])
         for k, d in zip(("w_inverse", "w_forward", "w_energy", "w_passive"), default)]
    if mode != "principled":
        w[3] = 0.0
    return tuple(w)


def _varies(s: np.ndarray) -> np.ndarray:
    """Which of the standard deviations ``s`` are not round-off of a constant (relative to the largest)."""
    return s > 1e-8 * max(1.0, float(s.max(initial=0.0)))


def _std(x: np.ndarray) -> np.ndarray:
    s = np.atleast_1d(x.std(axis=0))
    return np.where(_varies(s), s, 1.0)


SCALE_SPREAD = 10.0  #: ``scale="auto"`` turns scaling on above this spread of the per-joint torque std
SCALED_LR = 1e-2     #: a scaled DeLaN's learning rate when ``lr`` is not given (benchmarks/results/delan_arms.md)
#: a scaled DeLaN's ``lr_warmup`` when it is not given: the first 10 % of the schedule ramps the lr up from 0
#: (``TrainConfig.lr_warmup``; benchmarks/results/delan_arms.md, "Warm-up")
SCALED_WARMUP = 0.1
#: a scaled DeLaN's ``inertia_floor`` when it is not given and there is no prior: ``H = S (L~ L~^T + 0.1 I) S``
#: (benchmarks/results/delan_arms.md, "The floor as a prior"); with a prior the correction keeps the small default,
#: since a floor there adds inertia to the prior's
SCALED_FLOOR = 0.1
#: a scaled DeLaN's gain on its last joint's input features when ``feature_scale`` is not given and there is no
#: prior: the last joint of an arm turns only the hand about its own axis, on which the dynamics depends weakly
#: (benchmarks/results/delan_arms.md, "The last joint's features")
SCALED_LAST_GAIN = 0.3
#: ``diag_bias`` with a prior when not given: ``softplus(-5) = 0.0067``, so the correction starts near zero inertia
PRIOR_DIAG_BIAS = -5.0
#: the ``prior_weight`` values ``"auto"`` chooses from, and the fraction of the data it holds out to choose
AUTO_PRIOR_WEIGHTS = (0.0, 0.1, 1.0, 10.0, 100.0)
AUTO_HOLDOUT = 0.2


def torque_spread(tau: np.ndarray) -> float:
    """``max_j std(tau_j) / min_j std(tau_j)`` over the joints whose torque varies (1 if fewer than two do)."""
    s = np.atleast_1d(np.asarray(tau, dtype=float).std(axis=0))
    s = s[_varies(s)]
    return float(s.max() / s.min()) if len(s) > 1 else 1.0


def initial_scales(qdd: np.ndarray, tau: np.ndarray, potential: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The scales ``(h, g)`` a scaled DeLaN starts from (both are then learned), from the training data.

    ``h_j = min(1, sqrt(std(tau_j) / std(qdd_j)))``: the square root of the inertia joint ``j`` would have if its
    torque were all inertial (an upper bound on the scale of ``H_jj``; gravity-loaded joints overestimate it, hence
    the cap at the unscaled network's 1). ``g_j = std(tau_j)`` (with a potential one value for all joints, their
    root mean square, so that ``g = dV/dq`` holds).

    Args:
        qdd: ``(N, n)`` training accelerations.
        tau: ``(N, n)`` training generalized forces.
        potential: the network learns a potential.

    Returns:
        ``(h, g)``: ``(n,)`` each, or ``g`` ``(1,)`` with a potential; positive.
    """
    st = _std(tau)
    h = np.minimum(1.0, np.sqrt(st / _std(qdd)))
    g = np.sqrt(np.mean(st ** 2, keepdims=True)) if potential else st
    return h, g


def resolve_scale(value: Any, tau: np.ndarray | None) -> bool:
    """The ``scale`` option as a bool.

    ``"auto"`` is on when :func:`torque_spread` of ``tau`` exceeds :data:`SCALE_SPREAD` (off without data).

    Raises:
        ModelError: a value other than ``True``, ``False`` or ``"auto"``.
    """
    if isinstance(value, bool):
        return value
    if value != "auto":
        raise ModelError(f"DeLaN scale must be true, false or 'auto', got {value!r}")
    return tau is not None and torque_spread(tau) > SCALE_SPREAD


def _mse(pred: torch.Tensor, target: torch.Tensor | None, scale) -> torch.Tensor:
    """``mean(((pred - target) / scale)^2)`` (``target`` ``None``: zero)."""
    if target is None:
        return F.mse_loss(pred / scale, torch.zeros_like(pred))
    return F.mse_loss(pred / scale, target / scale)


def _loss_fn(w_inv: float, w_fwd: float, w_en: float, w_pas: float = 0.0, passive_scale: float = 1.0,
             w_prior: float = 0.0):
    """The training loss of a :class:`DeLaNModule`.

    ``w_inv * inverse + w_fwd * forward + w_en * energy + w_pas * passive + w_prior * prior`` (``passive``: the
    mean square of ``N^T tau_hat / passive_scale``, ``N`` a basis of ``null(B^T)``, whose true value is
    ``N^T B u = 0``; ``prior``: the mean square of the network's own torque ``H_net qdd + c_net + g_net`` over the
    torque scale, which keeps a correction to a prior small where the data do not ask for one).
    """
    if not (w_inv or w_fwd or w_en):   # the passive loss alone never sees a measured input
        raise ModelError("every DeLaN loss weight on the measurements (w_inverse, w_forward, w_energy) is "
                         "zero; nothing to train")

    def loss(module: DeLaNModule, b: dict[str, torch.Tensor]):
        Bu = b["u"] @ module.B.T if (w_fwd or w_en) else None
        out = module.terms(b["q"], b["qd"], b["qdd"], tau_in=Bu if w_fwd else None, power=bool(w_en))
        tau_net = out["tau"]
        if module.drive is not None:
            out = module.add_drive(out, b["qd"], b["qdd"], Bu if w_fwd else None)
        tau_hat = out["tau"]
        parts: dict[str, torch.Tensor] = {}
        if w_inv:
            if module.mode in ("projected", "principled"):   # u_hat = (B^T B)^-1 B^T tau_hat against u
                parts["inverse"] = _mse(tau_hat @ module.B_pinv.T, b["u"], module.u_scale)
            else:
                if module.mode == "passive_zero":
                    tau_hat = tau_hat * module.actuated
                parts["inverse"] = _mse(tau_hat, b["tau"], module.tau_scale)
        if w_fwd:
            parts["forward"] = _mse(out["qdd_fwd"], b["qdd"], module.qdd_scale)
        if w_en:
            parts["energy"] = _mse(out["power"], (b["qd"] * Bu).sum(-1), module.power_scale)
        if w_pas and module.passive_basis.shape[1]:
            parts["passive"] = _mse(tau_hat @ module.passive_basis, None, passive_scale)
        if w_prior:
            parts["prior"] = _mse(tau_net, None, module.tau_scale)
        weights = {"inverse": w_inv, "forward": w_fwd, "energy": w_en, "passive": w_pas, "prior": w_prior}
        total = None
        for name, part in parts.items():
            term = part if weights[name] == 1.0 else weights[name] * part
            total = term if total is None else total + term
        return total, parts

    return loss


def _needed(mode: str, w: tuple[float, ...]) -> tuple[str, ...]:
    """The dataset fields the loss of a module in ``mode`` with weights ``w`` reads."""
    keys = ["q", "qd", "qdd"]
    if w[0] and mode in ("free", "passive_zero"):
        keys.append("tau")
    if (w[0] and mode in ("projected", "principled")) or w[1] or w[2]:
        keys.append("u")
    return tuple(keys)


class DeLaN(TorchIdentifier):
    """Deep Lagrangian Network identifier.

    Why each default is what it is, with the measurements behind it: ``benchmarks/results/delan_defaults.md``.

    Options (defaults in :data:`DELAN_DEFAULTS`):
        hidden (list[int]): widths of the shared trunk, ``[64, 64]``.
        activation (str): ``tanh`` (default), ``softplus``, ``elu``, ``sin`` or ``relu`` (zero second
            derivative: ``dL/dq`` is piecewise constant in ``q``; not recommended). ``tanh``'s derivative
            ``1 - tanh^2`` also costs less than softplus' separate sigmoid.
        diag_offset (float): ``b`` in ``L_ii = softplus(.) + b``: ``L`` is invertible, so ``H = L L^T`` is
            positive definite with ``det H >= b^(2 n)`` (this does not bound ``lambda_min(H)`` from below: a large
            off-diagonal ``L_ij`` can make it small). Default ``1e-3``.
        inertia_floor (float): ``eps >= 0`` in ``H = S (L~ L~^T + eps I) S`` (``S = I`` unscaled): ``lambda_min(H) >=
            eps min_i s_i^2`` on every state, which ``diag_offset`` alone does not give. Default ``1e-6`` [kg m^2
            unscaled; relative to ``S^2`` scaled], and :data:`SCALED_FLOOR` (``0.1``) for a scaled network without a
            prior: there the floor is a constant part ``eps s_i^2`` of each ``H_ii`` beside the network's, the scales
            ``s_i`` learned so that ``S^-1 H S^-1 - eps I`` stays representable, and it keeps ``lambda_min(H)`` of a
            7-joint arm at the arm's own (5.7e-3) instead of collapsing to 2.5e-7, which made the forward model
            unusable (``benchmarks/results/delan_arms.md``, "The floor as a prior"). ``0``: ``H = L L^T`` (how a
            model saved before this option loads).
        potential (bool | None): learn ``V(q)`` and take ``g = dV/dq`` (then ``energy`` is available).
            ``None`` (default): ``True`` for the ``principled`` mode on an underactuated robot (it helps there),
            else ``False`` (it hurts the fully actuated reacher).
        angle_features (bool): feed revolute angles as ``(cos q, sin q)``; prismatic coordinates standardized.
        invariant (bool | str | list[int]): leave the robot's cyclic coordinates out of the network's input
            (:func:`sysid.robot.invariant_coordinates`: a vertical base joint, a prismatic root): ``L``, ``g`` and so
            ``H``, ``c``, ``g`` are then exactly independent of them, a symmetry prior. ``True``/``"auto"``: those
            coordinates, ``False``: none, or a list of (cyclic) joint indices; saved as the list.
        feature_scale (list[float] | dict[str, float] | None): gains of each joint's input features (``None``: 1
            for all; a list in joint order, or ``{joint name: gain}``), see :class:`LagrangianNet`: below 1, the
            network starts less sensitive to that joint. When not given, a scaled network without a prior gives
            its last joint :data:`SCALED_LAST_GAIN` (``0.3``) and the others 1 (saved as the list): on the Panda's
            dynamic working-range protocol that lowered the held-out max (``benchmarks/results/delan_arms.md``,
            "The last joint's features"); unscaled networks (the reacher, the cartpole, the TX40) are unchanged.
        init, init_gain, diag_bias: weight initialization (see :class:`LagrangianNet`).
        mode (str): underactuated handling, one of :data:`MODES` (module docstring); default ``principled``
            (irrelevant for fully actuated robots, which always train the plain inverse model).
        w_inverse, w_forward, w_energy (float | None): loss weights; ``None`` = the mode's default
            (:data:`MODE_WEIGHTS`: ``1, 0, 0``; ``principled``: ``1, 1, 1``).
        w_passive (float | None): ``principled`` only: weight of the passive rows of the Euler-Lagrange
            equation, ``N^T (H qdd + c + g) = N^T B u = 0`` with ``N`` an orthonormal basis of ``null(B^T)``
            (for the cartpole: the pole's torque is zero). ``B`` known makes this an exact equation, not a
            guess; the projection ``(B^T B)^-1 B^T`` of the actuated inverse loss throws it away.
            ``None`` = the mode's default (:data:`MODE_WEIGHTS`: ``10`` for ``principled``).
        passive_scale (float): the passive residual is divided by this [N or N m] (it has no training
            target to take a standard deviation of); ``1``.
        normalize (bool): divide each loss component by the training targets' standard deviation.
        scale (bool | str): per-joint scales of the network's outputs, ``H = S H~ S`` (``S = diag(h)``, the rows of
            ``L`` scaled) and ``g = diag(g_s) g~``, with ``log h`` and ``log g_s`` learned beside the weights
            (started by :func:`initial_scales` from the training data). ``H`` stays positive definite and the
            Euler-Lagrange terms are those of the scaled ``H`` (:meth:`DeLaNModule.terms`, through the network's
            tangent path, since a diagonal ``S`` cannot be moved onto the network's inputs). ``"auto"`` (default):
            on when the training torques' per-joint standard deviations span more than :data:`SCALE_SPREAD`
            (a 6- or 7-joint arm: 1000x; the reacher 1.3x and the cartpole's single actuated joint stay on the
            fused unscaled network); ``True`` / ``False`` force it. The unscaled network must learn entries of
            ``L`` and ``g`` three orders of magnitude apart from an initialization of order 1, and underfits the
            gravity-loaded joints (``benchmarks/results/delan_arms.md``). A scaled DeLaN trains with
            ``lr`` :data:`SCALED_LR` (``1e-2``) unless ``lr`` is given, and a linear warm-up over the first
            :data:`SCALED_WARMUP` (``0.1``) of the schedule unless ``lr_warmup`` is given: at ``1e-2`` without
            it a UR5 run can sit on a loss plateau too long for its schedule (the base joint unfitted).
        epochs, batch_size, lr, lr_schedule, lr_final, lr_warmup, weight_decay, seed, patience, checkpoint,
        checkpoint_every, device, threads, time_budget: see :class:`sysid.identifiers.training.TrainConfig`; defaults
            :data:`sysid.identifiers.registry.TRAIN_DEFAULTS` (200 epochs of batch 512, Adam lr 3e-3 with a
            cosine decay to 3e-5, no warm-up, one thread, no time budget), except ``lr`` 1e-2 and
            ``lr_warmup`` 0.1 for a scaled network.
        validation (float): fraction of trajectories held out for early stopping (``0``: none).
        dtype (str): ``float32`` (fast) or ``float64``.
        prior (str | None): ``"urdf"``: the network learns a correction to the robot's own rigid-body model (module
            docstring; fully actuated robots, inverse loss only; the correction's ``H_net >= 0`` can only add
            inertia); ``None`` (default): no prior.
        prior_weight (float | str): with a prior, the weight ``w`` of the correction's mean square torque (over
            the torque scale) beside the inverse loss: a ridge in torque space, which shrinks a correction the data
            ask for everywhere by about ``1 / (1 + w)``; ``0``: the correction is free, the prior its structure and
            starting point; larger trusts the URDF more. ``"auto"`` (default): chosen from
            :data:`AUTO_PRIOR_WEIGHTS` on held-out data (:meth:`select_prior_weight`; six trainings instead of
            one, each with the whole ``time_budget``), saved with its scores: on the TX40's short log with good
            CAD inertias it chooses 10-100, on a UR5 with a wrong CAD 0.1 (``benchmarks/results/tx40_networks.md``).
            A correction can add inertia, not remove it: a CAD heavier than the arm stays too heavy.
        friction, friction_eps, friction_side, offset, rotor_inertia, drive, drive_joints: the drive part
            (module docstring; :mod:`sysid.identifiers.drive_options`). Defaults: by the data (``None`` /
            ``"auto"``): on measured data viscous + Coulomb friction (``eps`` 0.01 rad/s), offsets, and rotor
            inertia when the dataset's drive record gives the transmission; on simulated data none.
    """

    name = "delan"
    defaults = DELAN_DEFAULTS
    model_cls = DeLaNModel

    def __init__(self, robot: Robot, **config: Any):
        super().__init__(robot, **config)
        drive = check_drive_options(robot, {**DRIVE_DEFAULTS, **{k: config[k] for k in DRIVE_DEFAULTS
                                                                   if k in config}})
        self.config.update({k: drive[k] for k in DRIVE_DEFAULTS if k in config})
        options = self.option_values()
        resolve_scale(options["scale"], None)   # a bad value fails now
        check_inertia_floor(options["inertia_floor"])
        self._check_prior()
        self._dataset: Dataset | None = None
        self.drive_model()                   # an explicit drive that cannot be built fails now, in one line

    def resolve_config(self) -> dict[str, Any]:
        """The options (see :meth:`TorchIdentifier.resolve_config`) with ``potential`` and the drive resolved.

        The robot-dependent ``potential`` and the drive model are resolved on the dataset being fitted
        (``drive_model``; none before a fit).
        """
        cfg = resolve_config(self.robot, super().resolve_config())
        cfg["drive_model"] = self.drive_model(self._dataset).to_dict()
        # decided on the trajectories trained on (fit's own validation split), as the initial scales are
        train_set = None
        if self._dataset is not None and cfg["scale"] == "auto":
            train_set = split_validation(self._dataset, cfg["validation"], cfg["seed"])[0]
        cfg["scale"] = resolve_scale(cfg["scale"], None if train_set is None else train_set.tau)
        cfg["invariant"] = list(resolve_invariant(self.robot, cfg["invariant"]))     # saved as indices
        if cfg["scale"] and "lr" not in self.config:
            cfg["lr"] = SCALED_LR
        if cfg["scale"] and "lr_warmup" not in self.config:
            cfg["lr_warmup"] = SCALED_WARMUP
        if cfg["scale"] and "inertia_floor" not in self.config and not cfg["prior"]:
            cfg["inertia_floor"] = SCALED_FLOOR
        if cfg["scale"] and "feature_scale" not in self.config and not cfg["prior"]:
            cfg["feature_scale"] = [1.0] * (self.robot.nv - 1) + [SCALED_LAST_GAIN]
        if cfg["prior"]:
            if "diag_bias" not in self.config:
                cfg["diag_bias"] = PRIOR_DIAG_BIAS
            # saved with the model: the prior is the robot's inertias now, even if they differ from its URDF text
            cfg["prior_parameters"] = np.asarray(self.robot.parameters, dtype=float).tolist()
        return cfg

    def _check_prior(self) -> None:
        """The ``prior`` and ``prior_weight`` options, in one line each (see the class docstring)."""
        cfg = self.option_values()
        auto = isinstance(cfg["prior_weight"], str) and cfg["prior_weight"] == "auto"
        w = 1.0 if auto else check_nonnegative("prior_weight", cfg["prior_weight"])
        if not check_prior(cfg["prior"]):
            if "prior_weight" in self.config and w > 0:      # the default ("auto") only acts with a prior
                raise ModelError("DeLaN prior_weight weights the correction to a prior; set prior='urdf' or leave "
                                 "it 0")
            return
        if not fully_actuated(self.robot):
            raise ModelError(f"DeLaN prior='urdf' needs a fully actuated robot; {self.robot.name!r} has passive joints")
        if any(cfg[k] for k in ("w_forward", "w_energy")):
            raise ModelError("DeLaN prior='urdf' trains the inverse model only; leave w_forward and w_energy "
                             "unset or 0")

    def prior_residual(self, dataset: Dataset) -> Dataset:
        """``dataset`` with the prior's torque taken out: ``tau - RNEA_urdf(q, qd, qdd)`` (``u`` to match).

        The network and the drive part of ``prior="urdf"`` train on this; without a prior it is ``dataset``.
        """
        if not check_prior(self.option_values()["prior"]):
            return dataset
        dataset.check_robot(self.robot)
        tau = dataset.tau - self.robot.inverse_dynamics(dataset.q, dataset.qd, dataset.qdd)
        return dataset.replace(tau=tau, u=self.robot.actuator_inputs(tau))

    def drive_model(self, dataset: Dataset | None = None) -> DriveModel:
        """The :class:`~sysid.robot.regression.DriveModel` a fit on ``dataset`` uses (defaults resolved).

        Raises:
            ModelError: a drive the network cannot represent (a malformed transmission, a record that does not
                fit the robot), in one line.
        """
        try:
            return resolve_drive(self.robot, self.option_values(), dataset)
        except ModelError as exc:
            raise ModelError(f"DeLaN cannot represent this drive on {self.robot.name!r}: {exc}") from None

    def fit(self, dataset: Dataset, progress: bool | str = False) -> DeLaNModel:
        """Train on ``dataset`` (see :meth:`TorchIdentifier.fit`); the drive options resolve on it.

        With ``prior="urdf"`` the network and the drive part train on :meth:`prior_residual`.
        """
        self.check_dataset(dataset, self.data_fields())
        cfg = self.option_values()
        if check_prior(cfg["prior"]) and isinstance(cfg["prior_weight"], str):          # "auto"
            w, scores = self.select_prior_weight(dataset, progress)
            model = DeLaN(self.robot, **{**self.config, "prior_weight": w}).fit(
                dataset, f"training, prior_weight {w:g} (chosen)" if progress else False)
            model.config["prior_weight_auto"] = {"weights": list(AUTO_PRIOR_WEIGHTS), "scores": scores}
            return model
        dataset = self.prior_residual(dataset)
        self._dataset = dataset
        try:
            return super().fit(dataset, progress)
        finally:
            self._dataset = None

    def select_prior_weight(self, dataset: Dataset, progress: bool | str = False) -> tuple[float, list[float]]:
        """``prior_weight="auto"``: the weight of :data:`AUTO_PRIOR_WEIGHTS` that predicts held-out data best.

        Each weight trains on the data less :data:`AUTO_HOLDOUT` of it (whole trajectories, or the tail of a
        single one: :meth:`Dataset.split_holdout`) and is scored by ``mean_j (RMSE_j / std_j)^2`` of the torque on
        the held-out part; the smallest wins (ties: the larger weight).

        Returns:
            ``(weight, scores)``, ``scores`` in the order of :data:`AUTO_PRIOR_WEIGHTS`.
        """
        cfg = self.option_values()
        fit_set, held = dataset.split_holdout(AUTO_HOLDOUT, int(cfg["seed"]))
        scores = []
        for k, w in enumerate(AUTO_PRIOR_WEIGHTS):
            label = f"choosing prior_weight: {w:g} ({k + 1}/{len(AUTO_PRIOR_WEIGHTS)})" if progress else False
            model = DeLaN(self.robot, **{**self.config, "prior_weight": w}).fit(fit_set, label)
            err = model.predict(held.q, held.qd, held.qdd).tau - held.tau
            scores.append(float(np.mean(np.mean(err ** 2, axis=0) / _std(held.tau) ** 2)))
        best = min(range(len(scores)), key=lambda k: (scores[k], -AUTO_PRIOR_WEIGHTS[k]))
        return AUTO_PRIOR_WEIGHTS[best], scores

    def loss_fields(self, model: DeLaNModel) -> tuple[str, ...]:
        """The dataset fields the loss reads: ``q, qd, qdd``, plus ``tau`` and/or ``u`` as its weights and mode need."""
        return _needed(model.module.mode, _weights(model.module.mode, model.config))

    def data_fields(self) -> tuple[str, ...]:
        """The dataset fields a fit reads: its loss's, ``tau`` and, with ``normalize``, ``u``.

        ``tau`` always: ``scale="auto"``, the initial scales, the drive part and a prior read the torques; ``u`` for
        the loss scales of ``normalize`` (default on) or a loss on the inputs.
        """
        cfg = self.option_values()
        mode = "free" if fully_actuated(self.robot) else cfg["mode"]     # as the module is built
        try:
            fields = {*_needed(mode, _weights(mode, cfg)), "tau"}
        except (KeyError, TypeError, ValueError):   # a bad mode or weight: the fit refuses it, after this check
            return ("q", "qd", "qdd", "tau", "u")
        if cfg["normalize"]:
            fields.add("u")
        return tuple(k for k in ("q", "qd", "qdd", "tau", "u") if k in fields)

    def prepare(self, model: DeLaNModel, train_set: Dataset, data: Mapping[str, torch.Tensor]) -> None:
        """Position normalization of the net's input, and (``normalize``) the loss scales.

        The loss scales are the training targets' standard deviations; all are saved with the weights.
        """
        module, net = model.module, model.module.net
        q = train_set.q
        rev = net.revolute.cpu().numpy()
        net.q_mean.copy_(torch.as_tensor(np.where(rev, 0.0, q.mean(0))))
        net.q_std.copy_(torch.as_tensor(np.where(rev, 1.0, _std(q))))
        if model.config["normalize"]:
            u = train_set.u
            module.tau_scale.copy_(torch.as_tensor(_std(train_set.tau)))
            module.u_scale.copy_(torch.as_tensor(_std(u)))
            module.qdd_scale.copy_(torch.as_tensor(_std(train_set.qdd)))
            power = (train_set.qd * (u @ self.robot.actuation.T)).sum(1)
            module.power_scale.copy_(torch.as_tensor(_std(power)))
        if module.scaled:
            h, g = initial_scales(train_set.qdd, train_set.tau, bool(net.potential))
            with torch.no_grad():
                module.log_h.copy_(torch.as_tensor(np.log(h)))
                module.log_g.copy_(torch.as_tensor(np.log(g)))
        if model.prior is not None:               # the correction starts at L = (softplus(diag_bias) + b) I, g = 0
            with torch.no_grad():
                net.head.weight.zero_()
        if module.drive is not None:
            module.drive.set_scales(train_set.qd, train_set.qdd, _std(train_set.tau))
            if model.prior is not None:          # the prior's residual is mostly the drive's: start from its fit
                module.drive.start_from(train_set.qd, train_set.qdd, train_set.tau, _std(train_set.tau))

    def loss(self, model: DeLaNModel) -> LossFn:
        """The weighted DeLaN loss (inverse, forward, energy, passive) of ``model.module`` (see :func:`_loss_fn`)."""
        return _loss_fn(*_weights(model.module.mode, model.config),
                        passive_scale=float(model.config["passive_scale"]),
                        w_prior=float(model.config["prior_weight"]) if model.prior is not None else 0.0)
