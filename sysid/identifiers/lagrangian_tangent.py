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
from torch.autograd.function import once_differentiable

from sysid.identifiers.tangent_kernels import scripted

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


# ---------------------------------------------------------------------------------------------- hand-written
#: ``sigma''(z)`` from ``(sigma(z), sigma'(z))``; ``None`` where it is zero.
_CURVATURE = {
    "tanh": lambda h, d: -2.0 * h * d,
    "softplus": lambda h, d: d * (1.0 - d),
    "relu": None,
    "elu": lambda h, d: (h < 0).to(h.dtype) * d,
    "sin": lambda h, d: -h,
}


class TangentNet(torch.autograd.Function):
    """The network part of :func:`tangent_terms` as one autograd node, with its reverse pass written out.

    ``apply(x, xdot, v, tri, rows, diag_t, offset, potential, activation, *params)``: features ``x`` and their
    tangent ``xdot`` ``(N, d)``, ``v = qd^T`` ``(n, N)`` (data), ``tri`` the row-major indices of ``L``'s lower
    triangle (``n (n + 1) / 2``; the head rows above the diagonal are never evaluated: those ``L`` entries are 0),
    ``rows`` = ``tri`` and the head's ``g`` / ``V`` rows, ``diag_t`` ``(n (n+1)/2, 1)`` the triangle's diagonal,
    ``params = [W_1, b_1, ..., W_head, b_head]``. Returns, component-major, ``L`` and ``Ldot`` ``(n^2, N)``
    (row-major), ``a = L^T qd`` ``(n, N)``, the head's ``g`` or ``V`` rows ``(n or 1, N)`` and the reverse rows at
    the features ``gbar_0`` ``(R, N, d)`` (``dT/dq = phi'(q)^T gbar_0[0]``, with a potential
    ``dV/dq = phi'(q)^T gbar_0[1]``).

    The trunk pushes value and tangent rows as one stacked ``(2N, w)`` product per layer; the reverse rows
    (``gbar_L = [W_L^T (s * qd a^T); W_V]``, ``gbar_{l-1} = W_l^T (d_l * gbar_l)``, ``d_l = sigma'(z_l)``) follow.
    Reverse pass (``X~ = d loss / d X``), for the reverse rows first (``e_l = d_l * gbar_l``)::

        e~_l = gbar~_{l-1} W_l^T,  W~_l += e_l^T gbar~_{l-1},  d~_l = sum_R e~_l * gbar_l,  gbar~_l = e~_l * d_l
        (s * qd a^T)~ = W_L gbar~_L[0]^T,  W~_L += (s * qd a^T) gbar~_L[0],  W~_V += sum_N gbar~_L[1]
        a = L^T qd:  L~ += qd a~^T;    Ldot = s * P:  P~ = s * Ldot~,  s~ += P * Ldot~
        z~ = s * L~ + s (1 - s) [diagonal] * s~,   [Y~ | P~] = [z~, other outputs~ | P~, 0]
        W~_head += [Y~ | P~] [h_L; hdot_L],   [h~_L; hdot~_L] = [Y~ | P~]^T W_head

    then down the trunk (``hdot_l = d_l * u_l``, ``u_l = hdot_{l-1} W_l^T``; ``sigma'' = c rho sigma'`` as in
    :data:`~sysid.identifiers.jacobian_mlp.SLOPE_RATIOS`)::

        u~ = hdot~ * d,   z~ = h~ * d + sigma''(z) (hdot~ * u + d~)
        W~_l += [z~; u~]^T [h_{l-1}; hdot_{l-1}],  b~_l = sum z~,  [h~_{l-1}; hdot~_{l-1}] = [z~; u~] W_l
    """

    @staticmethod
    def forward(ctx, x, xdot, v, tri, rows, diag_t, offset, potential, activation, *params):
        Ws, bs = list(params[0:-2:2]), list(params[1:-2:2])
        res = scripted("net_forward")(x, xdot, v, tri, rows, diag_t, float(offset), bool(potential), activation,
                                      Ws, bs, params[-2], params[-1])
        ctx.set_materialize_grads(False)
        ctx.meta = (potential, activation, len(res) - 5)
        ctx.save_for_backward(*res[5:], v, tri, rows, *params)
        return tuple(res[:5])

    @staticmethod
    @once_differentiable
    def backward(ctx, gL, gLd, ga, gY, gc0):
        potential, activation, n_saved = ctx.meta
        sv = ctx.saved_tensors
        saved, (v, tri, rows), params = list(sv[:n_saved]), sv[n_saved:n_saved + 3], sv[n_saved + 3:]
        if ctx.needs_input_grad[2]:
            raise RuntimeError("LagrangianNet: gradients with respect to qd / qdd are not implemented on the "
                               "hand-written path")
        need_in = ctx.needs_input_grad[0] or ctx.needs_input_grad[1]
        grads = scripted("net_backward")(gL, gLd, ga, gY, gc0, saved, v, tri, rows, bool(potential), activation,
                                         list(params[0:-2:2]), params[-2], need_in)
        return (grads[0], grads[1], None, None, None, None, None, None, None, *grads[2:])


class TangentEL(torch.autograd.Function):
    """The Euler-Lagrange terms of :func:`tangent_terms` from the network's, as one autograd node.

    ``apply(L, Ld, a, c0, dfeat, coord, Yg, v, w, need_cg, potential)``: ``L``, ``Ld`` ``(n^2, N)``, ``a``,
    ``v = qd^T``, ``w = qdd^T`` ``(n, N)`` (``w`` may be ``None``), the reverse rows at the features ``c0``
    ``(R, N, d)``, the features' derivatives ``dfeat`` ``(N, d)`` (``dx_f / dq_coord[f]``), the head's ``g`` rows
    ``Yg`` ``(n, N)`` (without a potential). Returns ``(cg, tau, g)`` ``(n, N)`` (``None`` where not asked; ``g``
    only with a potential)::

        hq = phi'(q)^T c0:  hq[r, :, i] = sum_(f: coord f = i) dfeat[:, f] c0[r, :, f]
        dT/dq = hq[0],   g = hq[1] (potential) or Yg
        Ldtv = Ldot^T qd,   base = Ldot a - dT/dq + g,   cg = L Ldtv + base,   r = L^T qdd + Ldtv,   tau = L r + base

    Reverse pass (``G = tau~``, ``K = cg~``, ``B = G + K``)::

        r~ = L^T G,   Ldtv~ = r~ + L^T K,   L~ = G r^T + qdd r~^T + K Ldtv^T,   Ldot~ = B a^T + qd Ldtv~^T
        a~ = Ldot^T B,   (dT/dq)~ = -B,   g~ = B (+ g's own gradient),   c0~ = dfeat * hq~[coord],
        dfeat~ = sum_r c0 * hq~[coord]
    """

    @staticmethod
    def forward(ctx, L, Ld, a, c0, dfeat, coord, Yg, v, w, need_cg, potential):
        cg, tau, g, Ldtv, r, hq = scripted("el_forward")(L, Ld, a, c0, dfeat, coord, Yg, v, w, bool(need_cg),
                                                         bool(potential))
        ctx.set_materialize_grads(False)
        ctx.potential = bool(potential)
        ctx.save_for_backward(L, Ld, a, c0, dfeat, coord, v, w, Ldtv, r)
        return cg, tau, g

    @staticmethod
    @once_differentiable
    def backward(ctx, K, G, gg):
        if K is None and G is None and gg is None:
            return (None,) * 11
        if ctx.needs_input_grad[7] or ctx.needs_input_grad[8]:
            raise RuntimeError("LagrangianNet: gradients with respect to qd / qdd are not implemented on the "
                               "hand-written path")
        L, Ld, a, c0, dfeat, coord, v, w, Ldtv, r = ctx.saved_tensors
        L_bar, Ld_bar, a_bar, c0_bar, dfeat_bar, Yg_bar = scripted("el_backward")(
            K, G, gg, L, Ld, a, c0, dfeat, coord, v, w, Ldtv, r, ctx.potential, ctx.needs_input_grad[4])
        return L_bar, Ld_bar, a_bar, c0_bar, dfeat_bar, None, Yg_bar, None, None, None, None


def _dot0(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``sum_r a[r] * b[r]`` over the first dimension."""
    p = a[0] * b[0]
    for r in range(1, a.shape[0]):
        p.addcmul_(a[r], b[r])
    return p


def tangent_terms_fused(x, xdot, dfeat, coord, v, w, params, activation, tri, rows, diag_t, offset, potential,
                        need_cg):
    """:func:`tangent_terms` through :class:`TangentNet` and :class:`TangentEL` (the same values, sample-major).

    ``x``, ``xdot``, ``dfeat`` ``(N, d)``: features, their tangent along ``qd`` and their derivatives
    ``dx_f / dq_coord[f]``; ``params = [W_1, b_1, ..., W_head, b_head]``; ``tri``, ``rows``, ``diag_t`` as
    :class:`TangentNet` takes them; ``v``, ``w`` ``(N, n)``.
    """
    N, n = v.shape
    vT = v.t().contiguous()
    L, Ld, a, Yg, c0 = TangentNet.apply(x, xdot, vT, tri, rows, diag_t, offset, potential, activation, *params)
    cg, tau, g = TangentEL.apply(L, Ld, a, c0, dfeat, coord, Yg, vT, None if w is None else w.t().contiguous(),
                                 need_cg, potential)
    out = {"L": L.view(n, n, N).permute(2, 0, 1), "g": (g if potential else Yg).t(), "a": a.t()}
    if cg is not None:
        out["cg"] = cg.t()
    if tau is not None:
        out["tau"] = tau.t()
    if potential:
        out["V"] = Yg[0]
    return out
