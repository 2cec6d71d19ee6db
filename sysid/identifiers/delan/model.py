"""The fitted DeLaN model: the network with the robot's actuation, its drive part, predictions and persistence.

Made by :class:`sysid.identifiers.delan.DeLaN` (whose module docstring has the losses, the underactuated modes
and the drive terms); the options and their defaults (:data:`DELAN_DEFAULTS`) and the network's construction
from them live here, since a saved model is rebuilt from its options.
"""

from __future__ import annotations

import numbers
import reprlib
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from torch import nn

from sysid.errors import ModelError
from sysid.identifiers.base import Prediction, register_model
from sysid.identifiers.delan.drive_net import DriveTerms
from sysid.identifiers.delan.net import LagrangianNet, cholesky_solve, spd_solve
from sysid.identifiers.drive_options import (
    DRIVE_DEFAULTS,
)
from sysid.identifiers.registry import TORCH_DEFAULTS
from sysid.identifiers.torch_base import TorchModel
from sysid.robot.regression import DriveModel
from sysid.robot.symmetry import resolve_invariant

if TYPE_CHECKING:
    from sysid.robot import Robot

__all__ = ["DeLaNModel", "DELAN_DEFAULTS", "MODES", "PRIORS", "CHUNK", "resolve_config", "check_inertia_floor",
           "resolve_feature_scale",
           "check_prior", "fully_actuated"]

MODES = ("free", "passive_zero", "projected", "principled")
CHUNK = 16384  #: samples per forward pass when predicting (bounds the (n, N, width) Jacobians' memory)

#: default options of :class:`DeLaN` (see the class docstring): the network's and the loss's, then the
#: training options every torch identifier shares (:data:`sysid.identifiers.registry.TORCH_DEFAULTS`).
DELAN_DEFAULTS: Mapping[str, Any] = {
    "hidden": [64, 64], "activation": "tanh", "diag_offset": 1e-3, "inertia_floor": 1e-6, "potential": None,
    "angle_features": True, "init": "xavier_normal", "init_gain": 1.0, "diag_bias": 0.0,
    "mode": "principled", "w_inverse": None, "w_forward": None, "w_energy": None, "w_passive": None,
    "passive_scale": 1.0, "normalize": True, "scale": "auto", "invariant": False, "prior": None,
    "prior_weight": "auto", "feature_scale": None,
    **DRIVE_DEFAULTS, **TORCH_DEFAULTS,
}

#: the values of the ``prior`` option: none, or the robot's own rigid-body model (its URDF's inertial parameters)
PRIORS = (None, "urdf")


class DeLaNModule(nn.Module):
    """The network plus the robot's actuation and the normalization statistics (saved as buffers).

    With ``scaled`` also the learned per-joint scales ``log_h`` ``(n,)`` and ``log_g`` ``(n,)`` (``(1,)`` with a
    potential), parameters beside the network's: ``H = S H~ S`` and ``g = G g~`` with ``S = diag(exp(log_h))``,
    ``G = diag(exp(log_g))`` (see :meth:`terms`). A ``weight_decay`` pulls them toward 1.

    The inertia matrix is ``H = S (L~ L~^T + eps I) S`` (``S = I`` unscaled), ``eps = inertia_floor``: positive
    definite with ``lambda_min(H) >= eps min_i s_i^2`` on every state. ``L~``'s diagonal alone (``>= diag_offset``)
    bounds ``det H`` but not ``lambda_min``: a large off-diagonal entry makes ``L~ L~^T`` as near singular as it
    likes, and in directions the data leave unconstrained a trained network's ``lambda_min`` fell to 1e-15
    (``benchmarks/results/delan_arms.md``). ``eps S^2`` is constant in ``q``, so it adds ``eps S^2 qdd`` to the
    inverse model and nothing to ``c``: :meth:`terms` adds it to the network's terms, like the rotor inertia.
    """

    def __init__(self, net: LagrangianNet, B: np.ndarray, mode: str, drive: DriveTerms | None = None,
                 scaled: bool = False, inertia_floor: float = 0.0):
        super().__init__()
        self.net = net
        self.scaled = bool(scaled)
        self.inertia_floor = float(inertia_floor)
        self.mode = mode
        self.drive = drive
        nv, nu = B.shape
        Bt = torch.tensor(np.array(B, dtype=np.float64))
        self.register_buffer("B", Bt.clone())
        self.register_buffer("B_pinv", torch.linalg.pinv(Bt))
        self.register_buffer("actuated", (Bt.abs().sum(1) > 0).to(torch.float64))
        # orthonormal basis N of null(B^T) (nv, nv - nu): N^T (H qdd + c + g) = N^T B u = 0, the passive rows
        U = torch.linalg.svd(Bt, full_matrices=True)[0]
        rank = int(torch.linalg.matrix_rank(Bt))
        self.register_buffer("passive_basis", U[:, rank:].clone(), persistent=False)
        for name, size in (("tau_scale", nv), ("u_scale", nu), ("qdd_scale", nv), ("power_scale", 1)):
            self.register_buffer(name, torch.ones(size, dtype=torch.float64))
        if self.scaled:   # only then (a model saved without scaling loads as before)
            self.log_h = nn.Parameter(torch.zeros(nv, dtype=torch.float64))
            self.log_g = nn.Parameter(torch.zeros(1 if net.potential else nv, dtype=torch.float64))

    @property
    def h_scale(self) -> torch.Tensor:
        """``(n,)`` the learned per-joint scale of ``L``'s rows, ``exp(log_h)`` (scaled modules only)."""
        return torch.exp(self.log_h)

    @property
    def g_scale(self) -> torch.Tensor:
        """``(n,)`` or ``(1,)`` the learned scale of ``g``, ``exp(log_g)`` (scaled modules only)."""
        return torch.exp(self.log_g)

    def floor_diagonal(self) -> torch.Tensor | None:
        """``(n,)`` the diagonal ``eps s_i^2`` added to ``L L^T`` (class docstring); ``None`` when ``eps = 0``."""
        if not self.inertia_floor:
            return None
        if not self.scaled:
            return torch.full((self.B.shape[0],), self.inertia_floor, dtype=self.B.dtype, device=self.B.device)
        return self.inertia_floor * self.h_scale ** 2

    def solve_mass(self, L: torch.Tensor, rhs: torch.Tensor) -> torch.Tensor:
        """``(N, n)`` ``(L L^T + eps S^2 + H_r)^-1 rhs`` for ``L`` ``(N, n, n)`` and ``rhs`` ``(N, n)``.

        The Cholesky factor ``L`` itself when there is neither a floor nor a rotor inertia, else one Cholesky
        factorization of the sum (positive definite; :func:`~sysid.identifiers.delan.net.spd_solve`).
        """
        d = self.floor_diagonal()
        rotor = self.drive is not None and "Ia" in self.drive.terms
        if d is None and not rotor:
            return cholesky_solve(L, rhs)
        constant = self.drive.rotor_mass_matrix() if rotor else None           # (n, n), the same for every sample
        if d is not None:
            constant = torch.diag(d) if constant is None else constant + torch.diag(d)
        return spd_solve(L, constant.to(L.dtype), rhs)

    # ------------------------------------------------------------------ the scaled Euler-Lagrange terms
    def lower(self, q: torch.Tensor, need_grad: bool = True) -> dict[str, torch.Tensor]:
        """The network's :meth:`~LagrangianNet.lower` (``L``, ``g``, ``dL``, ``V``), scaled when :attr:`scaled`.

        Scaled: ``L = S L~``, ``dL/dq_k = S dL~/dq_k`` (``S = diag(h_scale)``, so ``H = S H~ S``),
        ``g = diag(g_scale) g~`` and ``V = g_scale[0] V~`` (with a potential ``g_scale`` is uniform, so
        ``g = dV/dq`` still holds).
        """
        out = self.net.lower(q, need_grad)
        if not self.scaled:
            return out
        s = self.h_scale
        out = dict(out, L=s[:, None] * out["L"], g=self.g_scale * out["g"])
        if "dL" in out:
            out["dL"] = s[:, None] * out["dL"]
        if "V" in out:
            out["V"] = self.g_scale[0] * out["V"]
        return out

    def terms(self, q: torch.Tensor, qd: torch.Tensor, qdd: torch.Tensor | None = None,
              tau_in: torch.Tensor | None = None, power: bool = False) -> dict[str, torch.Tensor]:
        """The Euler-Lagrange terms, as :meth:`LagrangianNet.forward` returns them (same arguments and keys).

        Without scaling the network's fused forward pass. Scaled, the terms of ``H = S H~ S``, ``g = G g~``:
        a diagonal ``S`` cannot be moved onto the network's inputs (``c`` of ``S H~ S`` is not ``S c~(q, S qd)``:
        ``Hdot`` differentiates along ``qd``, and the gradient term is not multiplied by ``S``), so the scales go
        into the network's tangent path (``row_scale``, ``g_scale``), which forms the scaled terms from ``L = S L~``
        and ``T = 1/2 |L^T qd|^2`` without ``dL/dq``, at any number of coordinates.

        The floor ``eps S^2`` of ``H`` (class docstring) is added here: ``tau += eps S^2 qdd``,
        ``power += qd^T eps S^2 qdd`` and ``qdd_fwd = (L L^T + eps S^2)^-1 (tau_in - c - g)``; ``L`` and ``a = L^T qd``
        stay the network's (``T = 1/2 |a|^2 + 1/2 qd^T eps S^2 qd``).
        """
        eps = self.inertia_floor
        # with a floor the forward model is solved here, with (L L^T + eps S^2), not by the network with L
        net_tau_in = tau_in if not eps else None
        need_c = tau_in is not None
        s = None
        if not self.scaled:
            out = self.net(q, qd, qdd, tau_in=net_tau_in, power=power, need_c=need_c)
        else:
            s = self.h_scale.to(q.dtype)
            out = self.net(q, qd, qdd, tau_in=net_tau_in, power=power, method="tangent", row_scale=s,
                           g_scale=self.g_scale.to(q.dtype), need_c=need_c)
        if not eps:
            return out
        if "tau" in out:   # few kernels: this is on the training step's hot path
            ss = None if s is None else s * s
            out["tau"] = (torch.add(out["tau"], qdd, alpha=eps) if ss is None
                          else torch.addcmul(out["tau"], ss, qdd, value=eps))
            if "power" in out:
                out["power"] = out["power"] + eps * (qd * qdd * (1.0 if ss is None else ss)).sum(-1)
        if tau_in is not None:
            out["qdd_fwd"] = self.solve_mass(out["L"], tau_in - out["c"] - out["g"])
        return out

    def add_drive(self, out: dict[str, torch.Tensor], qd: torch.Tensor, qdd: torch.Tensor | None,
                  tau_in: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """The network's Euler-Lagrange terms ``out`` with the drive part added, in place.

        ``out`` is the result of ``net(q, qd, qdd, tau_in, power)``; nothing is added without a drive part (see
        :mod:`sysid.identifiers.delan.drive_net`):

        * ``tau += tau_d(qd, qdd)`` (friction, offsets, rotor inertia ``H_r qdd``);
        * ``power += qd^T tau_d`` (the rotor's kinetic energy rate, the offsets' and the dissipated power);
        * ``qdd_fwd = (H + H_r)^-1 (tau_in - tau_f(qd) - c - g)`` (``tau_f``: friction and offsets; ``H`` with its
          floor, :meth:`solve_mass`).
        """
        if self.drive is None:
            return out
        if "tau" in out:
            tau_d = self.drive(qd, qdd)
            out["tau"] = out["tau"] + tau_d
            if "power" in out:
                out["power"] = out["power"] + (qd * tau_d).sum(-1)
        if tau_in is not None:
            out["qdd_fwd"] = self.solve_mass(out["L"], tau_in - self.drive.velocity_torque(qd) - out["c"] - out["g"])
        return out

    def inverse(self, q: torch.Tensor, qd: torch.Tensor, qdd: torch.Tensor) -> torch.Tensor:
        """``(N, nv)`` the inverse model's generalized forces: the network's, plus the drive part's."""
        return self.add_drive(self.terms(q, qd, qdd), qd, qdd)["tau"]

    def outputs(self, tau_hat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(u_hat, tau)`` reported for the network's generalized forces ``tau_hat``, by mode."""
        if self.mode == "passive_zero":
            tau_hat = tau_hat * self.actuated
        u = tau_hat @ self.B_pinv.T
        if self.mode in ("projected", "principled"):
            return u, u @ self.B.T
        return u, tau_hat


@register_model
class DeLaNModel(TorchModel):
    """A trained DeLaN.

    It provides ``tau``, ``H``, analytic ``dH/dt``, ``c``, ``g``, forward dynamics (and energy with
    ``potential=True``).

    ``mass_matrix`` is ``L L^T + eps S^2`` with the constant floor of :class:`DeLaNModule` (``lambda_min >= eps
    min_i s_i^2``). With a drive part (:attr:`drive` not ``None``) the conventions are
    :class:`~sysid.identifiers.linear.LinearModel`'s: ``mass_matrix`` also includes the rotor inertia ``H_r``,
    ``coriolis`` and ``gravity`` are the network's alone, ``tau`` and the forward dynamics include friction and offsets
    (:meth:`drive_torque`), and ``energy`` the rotor's kinetic energy.

    With ``prior="urdf"`` the network is a correction to the robot's own rigid-body model (the URDF's inertias,
    e.g. from CAD; Pinocchio's RNEA, CRBA, Coriolis matrix and energies): every quantity is the sum of the two
    models', ``tau = tau_urdf + H_net qdd + c_net + g_net + tau_d``, ``H = H_urdf + L L^T + eps S^2 + H_r``,
    ``c = c_urdf + c_net``, ``g = g_urdf + g_net`` and, with ``potential=True``, ``E = E_urdf + E_net``; the forward
    dynamics solve with the whole ``H``. The kinetic energies add, so ``dH/dt - 2C`` stays skew; with
    ``potential=True`` both parts are Lagrangians and the energy balance holds (without it ``g_net`` is a free
    output, as in a DeLaN without a prior). ``L L^T >= 0``: the correction can add inertia, not remove it.

    Attributes:
        drive: the :class:`~sysid.robot.regression.DriveModel` of the drive part, or ``None``.
        prior: the robot whose rigid-body model is the prior (its inertial parameters as fitted, saved with the
            model in ``config["prior_parameters"]``), or ``None``.
    """

    type_name = "delan"
    provides = frozenset({"tau", "mass_matrix", "coriolis", "gravity", "forward_dynamics", "energy"})

    def __init__(self, robot: Robot, config: dict[str, Any], module: DeLaNModule | None = None):
        super().__init__(robot, resolve_config(robot, config), module)
        self.drive = None if self.module.drive is None else self.module.drive.drive
        self.prior = None
        if check_prior(self.config["prior"]):
            saved = self.config.get("prior_parameters")
            self.prior = robot if saved is None else robot.with_parameters(np.asarray(saved, dtype=float))
        if not self.config["potential"]:  # without a potential there is no V: no energy, nothing faked
            self.provides = frozenset(self.provides - {"energy"})

    def build_module(self) -> DeLaNModule:
        """The untrained DeLaN network (and drive part) for :attr:`robot` and :attr:`config`."""
        return _build_module(self.robot, self.config)

    @classmethod
    def _load(cls, robot: Robot, config: dict[str, Any], directory):
        # a model saved before the option existed was trained with H = L L^T: it loads as it was trained
        return super()._load(robot, {"inertia_floor": 0.0, **config}, directory)

    @torch.no_grad()
    def _eval(self, fn, *xs: torch.Tensor) -> list[np.ndarray]:
        """``fn(*chunk) -> tuple of tensors`` over chunks of :data:`CHUNK` samples, as float64 arrays.

        No sample: ``fn`` of one zero sample, sliced to none (the shapes without a special case per quantity).
        """
        if len(xs[0]) == 0:
            out = fn(*(torch.zeros((1, *x.shape[1:]), dtype=x.dtype, device=x.device) for x in xs))
            return [o[:0].to("cpu", torch.float64).numpy() for o in out]
        parts = [fn(*(x[i:i + CHUNK] for x in xs)) for i in range(0, len(xs[0]), CHUNK)]
        return [torch.cat([p[k] for p in parts]).to("cpu", torch.float64).numpy() for k in range(len(parts[0]))]

    # ------------------------------------------------------------------ quantities
    def predict(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> Prediction:
        """``u_hat`` ``(N, nu)`` and ``tau`` ``(N, nv)`` (by mode, see the module docstring)."""
        m = self.module
        u, tau = self._eval(lambda *x: m.outputs(m.inverse(*x)), *self.states(q, qd, qdd))
        if self.prior is not None:                 # fully actuated: u = B^-1 tau
            tau = tau + self.prior.inverse_dynamics(q, qd, qdd)
            u = self.robot.actuator_inputs(tau)
        return Prediction(u=u, tau=tau)

    # ------------------------------------------------------------------ drive part
    @property
    def drive_parameters(self) -> np.ndarray:
        """``(k,)`` the drive part's coefficients in the order of ``drive.names`` (empty without one)."""
        return np.zeros(0) if self.module.drive is None else self.module.drive.parameters_vector()

    def drive_torque(self, qd: np.ndarray, qdd: np.ndarray | None = None) -> np.ndarray:
        """``(N, nv)`` the drive part's forces: friction and offsets, plus ``H_r qdd`` when ``qdd`` is given."""
        qd_t = self.tensor(qd, self.robot.nv, "qd")
        if self.module.drive is None:
            return np.zeros(tuple(qd_t.shape))
        qdd_t = None if qdd is None else self.tensor(qdd, self.robot.nv, "qdd", qd_t.shape[0])
        return self._eval(lambda *x: (self.module.drive(*x),), *([qd_t] if qdd_t is None else [qd_t, qdd_t]))[0]

    def rotor_mass_matrix(self) -> np.ndarray:
        """``(nv, nv)`` ``H_r = R^T diag(Ia) R`` (zero without rotor inertia)."""
        if self.module.drive is None:
            return np.zeros((self.robot.nv, self.robot.nv))
        with torch.no_grad():
            return self.module.drive.rotor_mass_matrix().to("cpu", torch.float64).numpy()

    def floor_diagonal(self) -> np.ndarray:
        """``(nv,)`` the floor ``eps s_i^2`` of ``H`` (:class:`DeLaNModule`; zeros with ``inertia_floor = 0``)."""
        with torch.no_grad():
            d = self.module.floor_diagonal()
        return np.zeros(self.robot.nv) if d is None else d.to("cpu", torch.float64).numpy()

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """``H = L L^T + eps S^2 + H_r`` ``(N, nv, nv)``, positive definite: ``lambda_min >= eps min_i s_i^2``.

        The product is formed in float64 from the network's ``L`` (of the model's dtype): a float32 product of a
        nearly singular ``L`` can round to a matrix with an eigenvalue of ``-1e-8``, the float64 one cannot.
        """
        def fn(q):
            return (self.module.lower(q, need_grad=False)["L"],)
        return self._mass(self._eval(fn, *self.states(q))[0], q)

    def _mass(self, L: np.ndarray, q) -> np.ndarray:
        """``H`` ``(N, nv, nv)`` in float64 from the network's ``L``: ``L L^T + eps S^2 + H_r``, plus the prior's."""
        H = L @ L.transpose(0, 2, 1) + np.diag(self.floor_diagonal()) + self.rotor_mass_matrix()
        return H if self.prior is None else H + self.prior.mass_matrix(np.asarray(q, dtype=float))

    def mass_matrix_dot(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``dH/dt = Ldot L^T + L Ldot^T`` with ``Ldot = sum_k dL/dq_k qd_k`` (analytic), ``(N, nv, nv)``.

        The diagnostics use this instead of finite differences, which float32 rounding would swamp.
        """
        def fn(q, qd):
            out = self.module.lower(q)
            Ldot = (out["dL"] * qd.T[:, :, None, None]).sum(0)
            LLd = out["L"] @ Ldot.transpose(1, 2)
            return (LLd + LLd.transpose(1, 2),)
        Hdot = self._eval(fn, *self.states(q, qd))[0]
        if self.prior is None:
            return Hdot
        C = self.prior.coriolis_matrix(np.asarray(q, dtype=float), np.asarray(qd, dtype=float))
        return Hdot + C + C.transpose(0, 2, 1)              # Pinocchio's C: dH/dt = C + C^T

    def coriolis(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``c = Hdot qd - 1/2 d(qd^T H qd)/dq`` ``(N, nv)`` (plus the prior's)."""
        c = self._eval(lambda q, qd: (self.module.terms(q, qd)["c"],), *self.states(q, qd))[0]
        return c if self.prior is None else c + self.prior.coriolis(q, qd)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """``g`` ``(N, nv)`` (``dV/dq`` with ``potential``; plus the prior's)."""
        g = self._eval(lambda q: (self.module.lower(q, need_grad=False)["g"],), *self.states(q))[0]
        return g if self.prior is None else g + self.prior.gravity(q)

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, u: np.ndarray) -> np.ndarray:
        """``qdd = (H + H_r)^-1 (B u - tau_f(qd) - c - g)`` ``(N, nv)`` for actuator inputs ``u`` ``(N, nu)``.

        ``H_r``, ``tau_f``: the drive part's rotor inertia, friction and offsets; zero without one. With a prior,
        ``qdd = H^-1 (B u - tau(q, qd, 0))`` with the whole ``H`` and inverse model (``tau`` is affine in ``qdd``).

        The network gives ``L`` and ``c + g + tau_f`` in its dtype, in one pass; ``H`` is formed (as
        :meth:`mass_matrix` forms it) and factored (Cholesky) in float64: a float32 factorization of a trained ``H``
        whose smallest eigenvalue is ~1e-7 of its largest fails (a 7-joint arm's DeLaN did), the float64 one does
        not. Without a floor, rotor inertia or prior ``H = L L^T`` is solved with ``L`` itself (no factorization).
        """
        m = self.module

        def fn(q, qd):
            out = m.terms(q, qd)
            bias = out["c"] + out["g"]
            return out["L"], bias if m.drive is None else bias + m.drive.velocity_torque(qd)
        q_t, qd_t, _ = self.states(q, qd, None, u)                               # checks u's shape too
        L, bias = self._eval(fn, q_t, qd_t)
        bare = self.prior is None and not (self.floor_diagonal().any() or self.rotor_mass_matrix().any())
        # H = L L^T: L is its Cholesky factor
        F = torch.as_tensor(L) if bare else torch.linalg.cholesky(torch.as_tensor(self._mass(L, q)))
        if self.prior is not None:
            qd = np.asarray(qd, dtype=float)
            bias = bias + self.prior.inverse_dynamics(np.asarray(q, dtype=float), qd, np.zeros(qd.shape))
        rhs = torch.as_tensor(np.asarray(u, dtype=float) @ self.robot.actuation.T - bias)
        return torch.cholesky_solve(rhs.unsqueeze(-1), F)[..., 0].numpy()

    def energy(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """``E = 1/2 qd^T (H + H_r) qd + V(q)`` ``(N,)`` [J], up to a constant (only with ``potential=True``).

        ``H`` with its floor: ``1/2 qd^T H qd = 1/2 |L^T qd|^2 + 1/2 qd^T eps S^2 qd``.
        """
        if not self.has("energy"):
            raise self._missing("energy (train with potential=True)")

        def fn(q, qd):
            out = self.module.terms(q, qd)
            return (0.5 * (out["a"] * out["a"]).sum(-1) + out["V"],)
        qd = np.asarray(qd, dtype=float)
        constant = np.diag(self.floor_diagonal()) + self.rotor_mass_matrix()
        E = self._eval(fn, *self.states(q, qd))[0] + 0.5 * np.einsum("ni,ij,nj->n", qd, constant, qd)
        if self.prior is not None:
            q = np.asarray(q, dtype=float)
            E = E + self.prior.kinetic_energy(q, qd) + self.prior.potential_energy(q)
        return E


def fully_actuated(robot: Robot) -> bool:
    """Whether every joint of ``robot`` has its own actuator (``B`` square and invertible)."""
    B = np.asarray(robot.actuation, dtype=float)
    return B.shape[0] == B.shape[1] and np.linalg.matrix_rank(B) == B.shape[0]


def resolve_config(robot: Robot, cfg: Mapping[str, Any]) -> dict[str, Any]:
    """``cfg`` over :data:`DELAN_DEFAULTS`, with the robot-dependent default filled in.

    ``potential=None`` becomes ``True`` for the ``principled`` mode on an underactuated robot, else ``False`` (see
    :class:`DeLaN`).
    """
    cfg = {**DELAN_DEFAULTS, **cfg}
    if cfg.get("potential") is None:
        cfg["potential"] = bool(cfg["mode"] == "principled" and not fully_actuated(robot))
    return cfg


def check_nonnegative(name: str, value: Any) -> float:
    """The option ``name`` as a float ``>= 0`` (any real number type: int, float, numpy scalars; not bool).

    Raises:
        ModelError: not a finite number ``>= 0``, in one line.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(value) or value < 0:
        raise ModelError(f"DeLaN {name} must be a finite number >= 0, got {reprlib.repr(value)}")
    return float(value)


def check_inertia_floor(value: Any) -> float:
    """The ``inertia_floor`` option as a float ``>= 0``.

    Raises:
        ModelError: not a finite number ``>= 0``.
    """
    return check_nonnegative("inertia_floor", value)


def check_prior(value: Any) -> bool:
    """Whether the ``prior`` option asks for the robot's own rigid-body model (``"urdf"``) or for none (``None``).

    Raises:
        ModelError: any other value.
    """
    if value is None or (isinstance(value, str) and value in PRIORS):
        return value is not None
    raise ModelError(f"DeLaN prior must be None or 'urdf' (the robot's own rigid-body model), got "
                     f"{reprlib.repr(value)}")


def resolve_feature_scale(robot: Robot, value: Any) -> list[float] | None:
    """The ``feature_scale`` option as ``n`` gains in joint order (``None``: none).

    ``value``: ``None``; a sequence of ``n`` numbers (joint order); or ``{joint name: gain}`` (the others 1).

    Raises:
        ModelError: another type, a wrong length, an unknown joint, a gain that is not a finite number > 0.
    """
    if value is None:
        return None
    names = list(robot.joint_names)
    if isinstance(value, Mapping):
        unknown = [k for k in value if k not in names]
        if unknown:
            raise ModelError(f"DeLaN feature_scale names {unknown}, not joints of {robot.name!r} ({names})")
        gains = [value.get(k, 1.0) for k in names]
    elif isinstance(value, (list, tuple, np.ndarray)) and len(value) == len(names):
        gains = list(value)
    else:
        raise ModelError(f"DeLaN feature_scale takes {len(names)} gains (one per joint) or {{joint: gain}}, got "
                         f"{reprlib.repr(value)}")
    for k, x in zip(names, gains):
        if isinstance(x, bool) or not isinstance(x, numbers.Real) or not np.isfinite(x) or x <= 0:
            raise ModelError(f"DeLaN feature_scale of {k!r} must be a finite number > 0, got {reprlib.repr(x)}")
    return [float(x) for x in gains]


def _build_module(robot: Robot, cfg: Mapping[str, Any]) -> DeLaNModule:
    if robot.nq != robot.nv:
        raise ModelError(f"DeLaN needs nq == nv (no continuous joints); robot {robot.name!r} has "
                         f"nq={robot.nq}, nv={robot.nv}")
    if cfg["mode"] not in MODES:
        raise ModelError(f"unknown DeLaN mode {cfg['mode']!r}; choose from {MODES}")
    try:
        net = LagrangianNet(robot.nv, robot.revolute, hidden=cfg["hidden"], activation=cfg["activation"],
                            diag_offset=cfg["diag_offset"], potential=cfg["potential"],
                            angle_features=cfg["angle_features"], init=cfg["init"], init_gain=cfg["init_gain"],
                            diag_bias=cfg["diag_bias"], invariant=resolve_invariant(robot, cfg.get("invariant")),
                            feature_scale=resolve_feature_scale(robot, cfg.get("feature_scale")))
    except ValueError as exc:
        raise ModelError(str(exc)) from None
    B = np.asarray(robot.actuation, dtype=float)
    return DeLaNModule(net, B, "free" if fully_actuated(robot) else cfg["mode"], _build_drive(robot, cfg),
                       scaled=cfg.get("scale") is True, inertia_floor=check_inertia_floor(cfg["inertia_floor"]))


def _build_drive(robot: Robot, cfg: Mapping[str, Any]) -> DriveTerms | None:
    """The drive part of the resolved ``cfg["drive_model"]`` (``None``: none, or no drive term)."""
    spec = cfg.get("drive_model")
    if spec is None:
        return None
    drive = DriveModel.from_dict(spec)
    if drive.empty:
        return None
    try:
        return DriveTerms(drive, robot.nv)
    except ModelError as exc:
        raise ModelError(f"DeLaN cannot represent this drive on {robot.name!r}: {exc}") from None
