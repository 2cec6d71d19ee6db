"""DeLaN's Euler-Lagrange terms from one tangent and one reverse pass, without the Jacobian ``dL/dq``.

The inverse, forward and energy losses need only ``L``, ``Ldot = sum_k (dL/dq_k) qd_k`` (a directional
derivative: one tangent row pushed forward through the network, a JVP) and ``h = dT/dq`` with
``T = 1/2 |L^T qd|^2`` (the gradient of one scalar: one reverse pass, a VJP). With ``a = L^T qd``::

    x = phi(q),   xdot = phi'(q) qd                      features and their tangent      (N, d)
    z_l = W_l h_{l-1} + b_l,  h_l = sigma(z_l),  hdot_l = sigma'(z_l) (W_l hdot_{l-1})   value and tangent rows
    y = W h_L + b,  zdot = W_L hdot_L                    head (L entries, g or V) and the L entries' tangent
    L = chol(z),  Ldot = s * zdot                         s = dL/dz: sigmoid(z) on the diagonal, 1 below, 0 above
    dT/dz_ij = s_ij qd_i a_j                              the cotangent of T at the head's L entries
    gbar_L = W_L^T (s * qd a^T) [- W_V^T]                 at the last hidden layer (with a potential: of T - V)
    gbar_{l-1} = W_l^T (sigma'(z_l) * gbar_l)             down the trunk,   dT/dq [- dV/dq] = phi'(q)^T gbar_0
    c + g = L (Ldot^T qd) + Ldot a - dT/dq + g
    tau = L (L^T qdd + Ldot^T qd) + Ldot a - dT/dq + g

(``g = dV/dq`` with a potential: its own reverse row, stacked with ``T``'s.) Per sample and ``[64, 64]`` this
pushes 2 rows forward and 1-2 rows back through the trunk, against ``n + 1`` rows forward through trunk and head
for the full Jacobian (:mod:`sysid.identifiers.jacobian_mlp`); the cost analysis is in
``benchmarks/results/tx40_networks.md``. Everything above is written with ordinary differentiable torch
operations, so autograd takes the parameters' gradients (the second-order terms included) without double
backward; ``tests/test_delan_net_tangent.py`` checks values and gradients against the Jacobian path and plain
autograd.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F

__all__ = ["SLOPES", "tangent_terms"]


def _d_tanh(z, h):
    return 1.0 - h * h


#: activation name -> ``(sigma, sigma')`` with ``sigma'`` from ``(z, sigma(z))``, differentiable (autograd takes
#: ``sigma''`` through it).
SLOPES = {
    "tanh": (torch.tanh, _d_tanh),
    "softplus": (F.softplus, lambda z, h: torch.sigmoid(z)),
    "relu": (torch.relu, lambda z, h: (z > 0).to(z.dtype)),
    "elu": (F.elu, lambda z, h: torch.where(z > 0, torch.ones_like(z), h + 1.0)),
    "sin": (torch.sin, lambda z, h: torch.cos(z)),
}


def tangent_terms(x: torch.Tensor, xdot: torch.Tensor, back, v: torch.Tensor, w: torch.Tensor | None,
                  layers: Sequence[torch.nn.Linear], head: torch.nn.Linear, activation: str, diag: torch.Tensor,
                  lower: torch.Tensor, offset: float, potential: bool, need_cg: bool) -> dict[str, torch.Tensor]:
    """``L``, ``g``, ``a``, ``cg = c + g``, ``tau``, ``V`` at the samples' features (sample-major).

    Args:
        x: ``(N, d)`` input features ``phi(q)``; ``xdot`` ``(N, d)`` their tangent ``phi'(q) qd``.
        back: ``gbar_x (R, N, d) -> (R, N, n)``, the transpose ``phi'(q)^T`` applied to stacked cotangents.
        v, w: ``qd``, ``qdd`` ``(N, n)`` (``w`` may be ``None``: no ``tau``).
        layers, head: the trunk's ``nn.Linear`` layers and the head (``[L row-major (n^2) | g (n) or V (1)]``).
        diag, lower: ``(n^2,)`` masks, the diagonal (bool) and the strict lower triangle (0/1).
        need_cg: also return ``cg = c + g``.

    Returns:
        dict with ``L`` ``(N, n, n)``, ``g``, ``a = L^T qd`` ``(N, n)``, ``cg`` (``need_cg``), ``tau`` (with ``w``),
        ``V`` ``(N,)`` (``potential``).
    """
    act, slope = SLOPES[activation]
    N, n = v.shape
    k = n * n
    h, t, slopes = x, xdot, []
    for lin in layers:
        z = F.linear(h, lin.weight, lin.bias)
        h = act(z)
        d = slope(z, h)
        t = d * F.linear(t, lin.weight)
        slopes.append(d)
    # the head and the Euler-Lagrange terms component-major (samples last: contractions over n are vector ops)
    W_L = head.weight[:k]
    yT = torch.addmm(head.bias.unsqueeze(1), head.weight, h.t())          # (m, N)
    zL = yT[:k]
    s = torch.sigmoid(zL)
    scale = torch.where(diag.unsqueeze(1), s, lower.unsqueeze(1))          # dL/dz
    L = torch.where(diag.unsqueeze(1), F.softplus(zL) + offset, zL * lower.unsqueeze(1)).view(n, n, N)
    Ldot = (scale * torch.mm(W_L, t.t())).view(n, n, N)
    vT = v.t().contiguous()
    v1 = vT.unsqueeze(1)                                                    # (n, 1, N): qd_i along the first index
    a = (L * v1).sum(0)                                                     # L^T qd  (n, N)
    # cotangent of T at the last hidden layer; with a potential, T's and V's stacked (R = 2 rows)
    gT = torch.mm((scale * (v1 * a).view(k, N)).t(), W_L)                  # (N, w)
    if potential:
        gbar = torch.stack([gT, head.weight[k].expand_as(gT)])
    else:
        gbar = gT.unsqueeze(0)
    for lin, d in zip(reversed(layers), reversed(slopes)):
        gbar = torch.matmul(gbar * d, lin.weight)
    back_q = back(gbar)                                                     # (R, N, n): dT/dq [, dV/dq]
    if potential:
        g, V = back_q[1], yT[k]
        base_g = g.t()
    else:
        base_g, V = yT[k:], None
        g = base_g.t()
    Ldtv = (Ldot * v1).sum(0)                                               # Ldot^T qd
    base = (Ldot * a).sum(1) - back_q[0].t() + base_g                       # Ldot a - dT/dq + g
    out = {"L": L.permute(2, 0, 1), "g": g, "a": a.t()}
    if need_cg:
        out["cg"] = ((L * Ldtv).sum(1) + base).t()
    if w is not None:
        r = (L * w.t().contiguous().unsqueeze(1)).sum(0) + Ldtv                          # L^T qdd + Ldot^T qd
        out["tau"] = ((L * r).sum(1) + base).t()
    if potential:
        out["V"] = V
    return out
