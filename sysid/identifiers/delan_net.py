"""The Deep Lagrangian Network as a :class:`torch.nn.Module`, with analytic derivatives in the forward pass.

Structure (Lutter et al., ICLR 2019; paper sections 3.2-3.2.4)::

    x = phi(q)                     input features: (cos q_i, sin q_i) for revolute joints, (q_i - m_i) / s_i else
    h = sigma(W_k ... sigma(W_1 x))   shared trunk
    z = W_L h + b_L                           one head entry per element of L (row-major, n^2)
    L_ii = softplus(z_ii) + offset            diagonal of L
    L_ij = z_ij (i > j),  L_ij = 0 (i < j)    strictly lower part of L (the upper entries are masked)
    g = W_g h + b_g            or   g = dV/dq with V = w_V h + b_V     (n,)
    H = L L^T                                 positive definite because diag(L) >= offset > 0

(the diagonal, lower and g heads share one ``nn.Linear`` for speed; each part is initialized as a layer of
its own).

Every layer also propagates the Jacobian of its output with respect to ``q`` (``J_{k+1} = sigma'(z_k) W_k J_k``,
batched), so ``dL/dq`` is known in closed form and the Euler-Lagrange terms follow without autograd::

    Ldot = sum_k dL/dq_k qd_k,   Hdot = Ldot L^T + L Ldot^T
    d(qd^T H qd)/dq_k = 2 (L^T qd) . (dL/dq_k^T qd)
    c = Hdot qd - 1/2 d(qd^T H qd)/dq
    tau = H qdd + c + g
    dE/dt = qd^T (H qdd + 1/2 Hdot qd + g)            (= qd^T tau identically)
    qdd = H^-1 (B u - c - g)                           (forward model, via the Cholesky factor L)

Shapes: ``q``, ``qd``, ``qdd`` are ``(N, n)``; ``L``, ``H`` are ``(N, n, n)``; ``dL/dq`` is ``(n, N, n, n)``
with the derivative index first (``dL[k] = dL/dq_k``), and hidden-layer Jacobians ``(n, N, width)``. The
2nd-derivative terms reach the parameters' gradients by ordinary (first-order) backward through these
analytic expressions; there is no double backward.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn

__all__ = ["LagrangianNet", "ACTIVATIONS", "cholesky_solve"]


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
        diag_offset: ``b > 0`` added to ``softplus`` on the diagonal of ``L``; ``L`` is invertible, so ``H = L L^T``
            is positive definite (``det H >= b^(2n)``; ``lambda_min`` is not bounded by ``b^2``).
        potential: learn a potential ``V(q)`` and take ``g = dV/dq`` instead of a ``g`` head.
        angle_features: feed revolute coordinates as ``(cos, sin)``.
        init: ``"xavier_normal"``, ``"xavier_uniform"``, ``"orthogonal"`` or ``"kaiming"`` for the weights
            (biases zero).
        init_gain: gain of the weight initialization.
        diag_bias: initial bias of the diagonal head (``softplus(diag_bias) + offset`` is the initial ``L_ii``).
    """

    def __init__(self, n: int, revolute: Sequence[bool], hidden: Sequence[int] = (64, 64),
                 activation: str = "tanh", diag_offset: float = 1e-3, potential: bool = False,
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
        self.register_buffer("rev_index", torch.nonzero(rev).flatten(), persistent=False)
        # feature_of[k, i] = 1 if input feature i depends on coordinate k (features: n firsts, then sines)
        feature_of = torch.cat([torch.eye(n), torch.eye(n)[:, rev]], dim=1)
        self.register_buffer("feature_of", feature_of, persistent=False)
        self.register_buffer("q_mean", torch.zeros(n))
        self.register_buffer("q_std", torch.ones(n))
        n_in = int(n + rev.sum().item())
        widths = [n_in, *[int(h) for h in hidden]]
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(widths[:-1], widths[1:]))
        nn_ = n * n
        # one linear head: [L in row-major order (n^2; the upper triangle is masked out) | g (n) or V (1)]
        self.head = nn.Linear(widths[-1], nn_ + (1 if potential else n))
        diag = torch.zeros(nn_, dtype=torch.bool)
        diag[torch.arange(n) * (n + 1)] = True
        self.register_buffer("diag_mask", diag, persistent=False)
        self.register_buffer("lower_mask", torch.ones(n, n).tril(-1).flatten(), persistent=False)
        self._init(init, init_gain, diag_bias)

    def _init(self, init: str, gain: float, diag_bias: float) -> None:
        fns = {"xavier_normal": lambda w: nn.init.xavier_normal_(w, gain),
               "xavier_uniform": lambda w: nn.init.xavier_uniform_(w, gain),
               "orthogonal": lambda w: nn.init.orthogonal_(w, gain),
               "kaiming": lambda w: nn.init.kaiming_normal_(w, nonlinearity="relu")}
        if init not in fns:
            raise ValueError(f"unknown init {init!r}; choose from {sorted(fns)}")
        nn_ = self.n * self.n
        diag, lower = self.diag_mask, self.lower_mask.bool()
        with torch.no_grad():
            for lin in self.layers:
                fns[init](lin.weight)
            W = self.head.weight
            W.zero_()
            # each part of the head (diagonal, lower triangle, g) initialized as a layer of its own
            for rows in (diag.nonzero().flatten(), lower.nonzero().flatten(), torch.arange(nn_, W.shape[0])):
                if rows.numel():
                    W[rows] = fns[init](torch.empty(rows.numel(), W.shape[1]))
            for lin in [*self.layers, self.head]:
                lin.bias.zero_()
            self.head.bias[:nn_][diag] = diag_bias

    # ------------------------------------------------------------------ pieces
    def features(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Input features ``x = phi(q)`` ``(N, d)`` and their Jacobian, derivative first: ``(n, N, d)``."""
        rev, idx = self.revolute, self.rev_index
        cos, sin = torch.cos(q), torch.sin(q)
        x = torch.cat([torch.where(rev, cos, (q - self.q_mean) / self.q_std), sin.index_select(1, idx)], dim=1)
        dfeat = torch.cat([torch.where(rev, -sin, 1.0 / self.q_std), cos.index_select(1, idx)], dim=1)
        return x, self.feature_of.unsqueeze(1) * dfeat                  # feature_of: (n, d) 0/1 mask

    def trunk(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Last hidden layer ``h`` ``(N, w)`` and ``dh/dq`` ``(n, N, w)`` (``J[k] = dh/dq_k``).

        Each layer ``h' = sigma(W h + b)`` maps the Jacobian as ``J'[k] = sigma'(W h + b) * (J[k] W^T)``.
        """
        h, J = self.features(q)
        for lin in self.layers:
            h, dsig = self._act(lin(h))
            J = dsig * torch.matmul(J, lin.weight.T)
        return h, J

    def lower(self, q: torch.Tensor, need_grad: bool = True) -> dict[str, torch.Tensor]:
        """``L`` ``(N, n, n)``, ``dL`` ``(n, N, n, n)`` with ``dL[k] = dL/dq_k``, and ``g`` ``(N, n)``.

        From the head's outputs ``z``: ``L_ii = softplus(z_ii) + offset`` (so ``dL_ii/dq = sigmoid(z_ii)
        dz_ii/dq``), ``L_ij = z_ij`` for ``i > j``, ``0`` above the diagonal. With ``potential`` also ``V``
        ``(N,)`` and ``g = dV/dq``.
        """
        N, n, k = q.shape[0], self.n, self.n * self.n
        h, J = self.trunk(q)
        y = self.head(h)
        zL = y[:, :k]
        L = torch.where(self.diag_mask, F.softplus(zL) + self.diag_offset, zL * self.lower_mask).view(N, n, n)
        out = {"L": L}
        if need_grad or self.potential:
            yJ = torch.matmul(J, self.head.weight.T)                           # (n, N, n^2 + .)
            scale = torch.where(self.diag_mask, torch.sigmoid(zL), self.lower_mask)
            out["dL"] = (yJ[..., :k] * scale).view(n, N, n, n)
        if self.potential:
            out["V"] = y[:, k]
            out["g"] = yJ[..., k].T
        else:
            out["g"] = y[:, k:]
        return out

    # ------------------------------------------------------------------ dynamics
    def forward(self, q: torch.Tensor, qd: torch.Tensor, qdd: torch.Tensor | None = None,
                tau_in: torch.Tensor | None = None, power: bool = False) -> dict[str, torch.Tensor]:
        """The Euler-Lagrange terms at ``(q, qd)``.

        With ``Ldot = sum_k (dL/dq_k) qd_k`` and ``a = L^T qd``::

            1/2 d(qd^T H qd)/dq_k = qd^T (dL/dq_k) a
            c = Hdot qd - 1/2 d(qd^T H qd)/dq = Ldot a + L Ldot^T qd - (qd^T (dL/dq_k) a)_k
            tau = L (L^T qdd + Ldot^T qd) + Ldot a - (qd^T (dL/dq_k) a)_k + g
            dE/dt = qd^T (H qdd + 1/2 Hdot qd + g) = a . (L^T qdd + Ldot^T qd) + qd . g

        Args:
            q: ``(N, n)`` positions [rad or m].
            qd: ``(N, n)`` velocities.
            qdd: ``(N, n)`` accelerations; gives ``tau`` [N m or N] (and ``power`` [W] if asked).
            tau_in: ``(N, n)`` applied generalized forces ``B u``; gives the forward model ``qdd_fwd``.
            power: also return ``power = dE/dt`` ``(N,)`` (needs ``qdd``).

        Returns:
            dict with ``L`` ``(N, n, n)``, ``dL`` ``(n, N, n, n)``, ``g`` ``(N, n)``, ``a = L^T qd``, and
            ``c`` (when ``qdd`` is not given, or with ``tau_in``), ``tau``, ``power``, ``qdd_fwd`` as asked.
        """
        out = self.lower(q)
        L, dL, g = out["L"], out["dL"], out["g"]
        Ldot = (dL * qd.T[:, :, None, None]).sum(0)                      # dL/dt = sum_k dL/dq_k qd_k
        Lt = L.transpose(1, 2)
        a = torch.bmm(Lt, qd.unsqueeze(-1)).squeeze(-1)                   # L^T qd, (N, n)
        Ldot_t_qd = torch.bmm(Ldot.transpose(1, 2), qd.unsqueeze(-1)).squeeze(-1)
        half_dquad = (dL * (qd.unsqueeze(2) * a.unsqueeze(1))).sum((-1, -2)).T   # qd^T dL_k a = 1/2 d(qd^T H qd)/dq_k
        base = torch.bmm(Ldot, a.unsqueeze(-1)).squeeze(-1) - half_dquad + g       # Ldot a - 1/2 d(..)/dq + g
        out["a"] = a
        if qdd is None or tau_in is not None:
            cg = torch.bmm(L, Ldot_t_qd.unsqueeze(-1)).squeeze(-1) + base           # c + g
            out["c"] = cg - g
            if tau_in is not None:
                out["qdd_fwd"] = cholesky_solve(L, tau_in - cg)
        if qdd is not None:
            r = torch.bmm(Lt, qdd.unsqueeze(-1)).squeeze(-1) + Ldot_t_qd           # L^T qdd + Ldot^T qd
            out["tau"] = torch.bmm(L, r.unsqueeze(-1)).squeeze(-1) + base
            if power:
                out["power"] = (a * r).sum(-1) + (qd * g).sum(-1)
        return out


def cholesky_solve(L: torch.Tensor, rhs: torch.Tensor) -> torch.Tensor:
    """``(L L^T)^-1 rhs`` for lower-triangular ``L`` ``(N, n, n)`` and ``rhs`` ``(N, n)``."""
    y = torch.linalg.solve_triangular(L, rhs.unsqueeze(-1), upper=False)
    return torch.linalg.solve_triangular(L.transpose(1, 2), y, upper=True).squeeze(-1)
