"""The Deep Lagrangian Network as a :class:`torch.nn.Module`, with analytic derivatives in the forward pass.

Structure (Lutter et al., ICLR 2019; paper sections 3.2-3.2.4)::

    x = phi(q)                     input features: (cos q_i, sin q_i) for revolute joints, (q_i - m_i) / s_i else
    h = sigma(W_k ... sigma(W_1 x))   shared trunk
    l_d = softplus(W_d h + b_d) + offset      diagonal of L           (n,)
    l_o = W_o h + b_o                         strictly lower part of L (n (n - 1) / 2,)
    g   = W_g h + b_g          or   g = dV/dq with V = w_V h + b_V     (n,)
    H = L L^T                                 positive definite because diag(L) >= offset > 0

Every layer also propagates the Jacobian of its output with respect to ``q`` (``J_{k+1} = sigma'(z_k) W_k J_k``,
batched), so ``dL/dq`` is known in closed form and the Euler-Lagrange terms follow without autograd::

    Ldot = sum_k dL/dq_k qd_k,   Hdot = Ldot L^T + L Ldot^T
    d(qd^T H qd)/dq_k = 2 (L^T qd) . (dL/dq_k^T qd)
    c = Hdot qd - 1/2 d(qd^T H qd)/dq
    tau = H qdd + c + g
    dE/dt = qd^T (H qdd + 1/2 Hdot qd + g)            (= qd^T tau identically)
    qdd = H^-1 (B u - c - g)                           (forward model, via the Cholesky factor L)

Shapes: ``q``, ``qd``, ``qdd`` are ``(N, n)``; ``L``, ``H`` are ``(N, n, n)``; ``dL/dq`` is ``(N, n, n, n)``
with the derivative index last.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["LagrangianNet", "ACTIVATIONS"]


def _tanh(z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    t = torch.tanh(z)
    return t, 1.0 - t * t


def _softplus(z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    return F.softplus(z), torch.sigmoid(z)


def _relu(z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.relu(z), (z > 0).to(z.dtype)


def _elu(z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    e = F.elu(z)
    return e, torch.where(z > 0, torch.ones_like(z), e + 1.0)


def _sin(z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.sin(z), torch.cos(z)


#: activation name -> function returning (sigma(z), sigma'(z)). ``relu`` has sigma'' = 0 (piecewise linear
#: Jacobians), so the smooth ``softplus`` / ``tanh`` are the better choices for DeLaN.
ACTIVATIONS = {"softplus": _softplus, "tanh": _tanh, "relu": _relu, "elu": _elu, "sin": _sin}


class LagrangianNet(nn.Module):
    """``L(q)`` and ``g(q)`` networks with analytic ``dL/dq``; the Euler-Lagrange terms from them.

    Args:
        n: number of generalized coordinates (``nq == nv``).
        revolute: ``(n,)`` flags; revolute coordinates are fed as ``(cos q, sin q)`` when ``angle_features``.
        hidden: widths of the shared hidden layers, e.g. ``(64, 64)``.
        activation: a key of :data:`ACTIVATIONS`.
        diag_offset: ``b > 0`` added to ``softplus`` on the diagonal of ``L``; ``H >= b^2 I``.
        potential: learn a potential ``V(q)`` and take ``g = dV/dq`` instead of a ``g`` head.
        angle_features: feed revolute coordinates as ``(cos, sin)``.
        init: ``"xavier_normal"``, ``"xavier_uniform"``, ``"orthogonal"`` or ``"kaiming"`` for the weights
            (biases zero).
        init_gain: gain of the weight initialization.
        diag_bias: initial bias of the diagonal head (``softplus(diag_bias) + offset`` is the initial ``L_ii``).
    """

    def __init__(self, n: int, revolute: Sequence[bool], hidden: Sequence[int] = (64, 64),
                 activation: str = "softplus", diag_offset: float = 1e-3, potential: bool = False,
                 angle_features: bool = True, init: str = "xavier_normal", init_gain: float = 1.0,
                 diag_bias: float = 0.0):
        super().__init__()
        if activation not in ACTIVATIONS:
            raise ValueError(f"unknown activation {activation!r}; choose from {sorted(ACTIVATIONS)}")
        self.n = int(n)
        self.activation = activation
        self._act = ACTIVATIONS[activation]
        self.diag_offset = float(diag_offset)
        self.potential = bool(potential)
        rev = torch.tensor([bool(r) and angle_features for r in revolute], dtype=torch.bool)
        self.register_buffer("revolute", rev, persistent=False)
        self.register_buffer("q_mean", torch.zeros(n))
        self.register_buffer("q_std", torch.ones(n))
        n_in = int(n + rev.sum().item())
        widths = [n_in, *[int(h) for h in hidden]]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(widths[:-1], widths[1:]))
        m = n * (n - 1) // 2
        self.head_diag = nn.Linear(widths[-1], n)
        self.head_lower = nn.Linear(widths[-1], m)
        self.head_g = nn.Linear(widths[-1], 1 if potential else n)
        # constant maps from (l_d, l_o) to row-major L
        rows, cols = torch.tril_indices(n, n, offset=-1)
        P_d = torch.zeros(n, n * n)
        P_d[torch.arange(n), torch.arange(n) * (n + 1)] = 1.0
        P_o = torch.zeros(m, n * n)
        P_o[torch.arange(m), rows * n + cols] = 1.0
        self.register_buffer("P_d", P_d, persistent=False)
        self.register_buffer("P_o", P_o, persistent=False)
        self._init(init, init_gain, diag_bias)

    def _init(self, init: str, gain: float, diag_bias: float) -> None:
        fns = {"xavier_normal": lambda w: nn.init.xavier_normal_(w, gain),
               "xavier_uniform": lambda w: nn.init.xavier_uniform_(w, gain),
               "orthogonal": lambda w: nn.init.orthogonal_(w, gain),
               "kaiming": lambda w: nn.init.kaiming_normal_(w, nonlinearity="relu")}
        if init not in fns:
            raise ValueError(f"unknown init {init!r}; choose from {sorted(fns)}")
        for lin in [*self.layers, self.head_diag, self.head_lower, self.head_g]:
            fns[init](lin.weight)
            nn.init.zeros_(lin.bias)
        nn.init.constant_(self.head_diag.bias, diag_bias)

    # ------------------------------------------------------------------ pieces
    def features(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Input features ``x = phi(q)`` ``(N, d)`` and their Jacobian ``dx/dq`` ``(N, d, n)``."""
        N = q.shape[0]
        rev = self.revolute
        lin = (q - self.q_mean) / self.q_std
        cos, sin = torch.cos(q), torch.sin(q)
        d_lin = torch.where(rev, -sin, 1.0 / self.q_std.expand_as(q))
        first = torch.where(rev, cos, lin)
        x = torch.cat([first, sin[:, rev]], dim=1)
        dx = torch.zeros(N, x.shape[1], self.n, dtype=q.dtype, device=q.device)
        idx = torch.arange(self.n, device=q.device)
        dx[:, idx, idx] = d_lin
        k = torch.nonzero(rev).flatten()
        dx[:, self.n + torch.arange(k.numel(), device=q.device), k] = cos[:, rev]
        return x, dx

    def trunk(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Last hidden layer ``h`` ``(N, w)`` and ``dh/dq`` ``(N, w, n)``."""
        h, J = self.features(q)
        for lin in self.layers:
            z = lin(h)
            h, dsig = self._act(z)
            J = dsig.unsqueeze(-1) * torch.matmul(lin.weight, J)
        return h, J

    def lower(self, q: torch.Tensor, need_grad: bool = True) -> dict[str, torch.Tensor]:
        """``L`` ``(N, n, n)``, ``dL/dq`` ``(N, n, n, n)`` (derivative index last) and ``g`` ``(N, n)``."""
        N, n = q.shape[0], self.n
        h, J = self.trunk(q)
        zd = self.head_diag(h)
        l_d = F.softplus(zd) + self.diag_offset
        l_o = self.head_lower(h)
        L = (l_d @ self.P_d + l_o @ self.P_o).view(N, n, n)
        out = {"L": L}
        if need_grad:
            dl_d = torch.sigmoid(zd).unsqueeze(-1) * torch.matmul(self.head_diag.weight, J)   # (N, n, n)
            dl_o = torch.matmul(self.head_lower.weight, J)                                   # (N, m, n)
            dL = (torch.matmul(self.P_d.T, dl_d) + torch.matmul(self.P_o.T, dl_o)).view(N, n, n, n)
            out["dL"] = dL
        if self.potential:
            out["V"] = self.head_g(h).squeeze(-1)
            out["g"] = torch.matmul(self.head_g.weight, J).squeeze(1)
        else:
            out["g"] = self.head_g(h)
        return out

    # ------------------------------------------------------------------ dynamics
    def forward(self, q: torch.Tensor, qd: torch.Tensor, qdd: torch.Tensor | None = None,
                tau_in: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """The Euler-Lagrange terms at ``(q, qd)``.

        Args:
            q: ``(N, n)`` positions [rad or m].
            qd: ``(N, n)`` velocities.
            qdd: ``(N, n)`` accelerations; gives ``tau`` and ``power``.
            tau_in: ``(N, n)`` applied generalized forces ``B u``; gives the forward model ``qdd_fwd``.

        Returns:
            dict with ``L``, ``H`` ``(N, n, n)``, ``c``, ``g`` ``(N, n)``, ``kinetic`` ``(N,)``, and where
            asked ``tau = H qdd + c + g``, ``power = dE/dt`` ``(N,)``, ``qdd_fwd = H^-1 (tau_in - c - g)``.
        """
        out = self.lower(q)
        L, dL, g = out["L"], out["dL"], out["g"]
        Ldot = torch.einsum("bijk,bk->bij", dL, qd)                 # dL/dt
        a = torch.einsum("bji,bj->bi", L, qd)                      # L^T qd
        Ldot_t_qd = torch.einsum("bji,bj->bi", Ldot, qd)           # Ldot^T qd
        dLt_qd = torch.einsum("bijk,bi->bjk", dL, qd)              # (dL/dq_k)^T qd, (N, n, n_k)
        half_dquad = torch.einsum("bj,bjk->bk", a, dLt_qd)         # 1/2 d(qd^T H qd)/dq
        Hdot_qd = torch.einsum("bij,bj->bi", Ldot, a) + torch.einsum("bij,bj->bi", L, Ldot_t_qd)
        c = Hdot_qd - half_dquad
        out.update(H=L @ L.transpose(1, 2), c=c, kinetic=0.5 * (a * a).sum(-1))
        if qdd is not None:
            Lt_qdd = torch.einsum("bji,bj->bi", L, qdd)
            Hqdd = torch.einsum("bij,bj->bi", L, Lt_qdd)
            out["tau"] = Hqdd + c + g
            # dE/dt = qd^T H qdd + 1/2 qd^T Hdot qd + qd^T g,  with qd^T Hdot qd = 2 a . Ldot^T qd
            out["power"] = (a * Lt_qdd).sum(-1) + (a * Ldot_t_qd).sum(-1) + (qd * g).sum(-1)
        if tau_in is not None:
            out["qdd_fwd"] = cholesky_solve(L, tau_in - c - g)
        return out


def cholesky_solve(L: torch.Tensor, rhs: torch.Tensor) -> torch.Tensor:
    """``(L L^T)^-1 rhs`` for lower-triangular ``L`` ``(N, n, n)`` and ``rhs`` ``(N, n)``."""
    y = torch.linalg.solve_triangular(L, rhs.unsqueeze(-1), upper=False)
    return torch.linalg.solve_triangular(L.transpose(1, 2), y, upper=True).squeeze(-1)
