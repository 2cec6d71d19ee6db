"""DeLaN's Euler-Lagrange terms from one tangent and one reverse pass, without the Jacobian ``dL/dq``.

The inverse, forward and energy losses need only ``L``, ``Ldot = sum_k (dL/dq_k) qd_k`` (a directional
derivative: one tangent row pushed forward through the network, a JVP) and ``h = dT/dq`` with
``T = 1/2 |L^T qd|^2`` (the gradient of one scalar: one reverse pass, a VJP). With ``a = L^T qd``::

    x = phi(q),   xdot = phi'(q) qd                      features and their tangent      (N, d)
    z_l = W_l h_{l-1} + b_l,  h_l = sigma(z_l),  hdot_l = sigma'(z_l) (W_l hdot_{l-1})   value and tangent rows
    y = W h_L + b,  zdot = W_L hdot_L                    head (L entries, g or V) and the L entries' tangent
    L = chol(z),  Ldot = s * zdot                         s = dL/dz: sigmoid(z) on the diagonal, 1 below, 0 above
    dT/dz_ij = s_ij qd_i a_j                              the cotangent of T at the head's L entries
    gbar_L = [W_L^T (s * qd a^T); W_V^T]                  reverse rows at the last hidden layer: T's (and V's)
    gbar_{l-1} = W_l^T (sigma'(z_l) * gbar_l)             down the trunk,   [dT/dq; dV/dq] = phi'(q)^T gbar_0
    c + g = L (Ldot^T qd) + Ldot a - dT/dq + g
    tau = L (L^T qdd + Ldot^T qd) + Ldot a - dT/dq + g

(``g = dV/dq`` with a potential: its own reverse row, stacked with ``T``'s.) The result is the same as the full
Jacobian path's to float rounding. Per sample and ``[64, 64]`` this
pushes 2 rows forward and 1-2 rows back through the trunk, against ``n + 1`` rows forward through trunk and head
for the full Jacobian (:mod:`sysid.identifiers.delan.jacobian_mlp`). (Evaluating the head on ``L``'s lower triangle
only, ``n (n + 1) / 2`` of its ``n^2`` rows, saves a few multiply-adds but costs more in gathers and scatters than
it saves at these sizes.) The cost analysis is in
``benchmarks/results/tx40_networks.md``.

The parameters' gradients need the second derivatives through the trunk (``Ldot`` and ``dT/dq`` are first
derivatives). They are written out as the reverse pass of one autograd node (:class:`_Tangent`: the network,
its tangent and reverse rows, the per-joint scales, ``phi'(q)^T`` and the Euler-Lagrange terms; the bodies are
in :mod:`sysid.identifiers.delan.tangent_kernels`), first order only like the Jacobian path's;
``tests/test_delan_net_grads.py`` checks values and gradients (``q`` and every parameter) against the Jacobian
path, plain autograd through the layers and finite differences.
"""

from __future__ import annotations

import torch
from torch.autograd.function import once_differentiable

from sysid.identifiers.delan.tangent_kernels import el_backward, el_forward, net_backward, net_forward

__all__ = ["tangent_terms"]


def _add(x, y):
    return y if x is None else x if y is None else x + y


class _Tangent(torch.autograd.Function):
    """The whole tangent path as one autograd node, its reverse pass written out.

    The network, the per-joint scales and the Euler-Lagrange terms, their reverse passes composed by hand.

    ``apply(S0, dfeat, coord, v, w, row_scale, g_scale, lower, offset, potential, need_cg, activation,
    *params)``: as :func:`tangent_terms` takes them, ``v = qd^T``, ``w = qdd^T`` ``(n, N)`` (``w`` may be ``None``,
    both data), ``row_scale`` ``(n,)`` and ``g_scale`` ``(n,)`` / ``(1,)`` or ``None``. Returns, component-major,
    ``(L, a, g, cg, tau, V)``: ``L`` ``(n^2, N)`` (the scaled factor), the rest ``(n, N)`` (``V`` ``(1, N)``),
    ``None`` where not computed.

    The scales (``L = S L~``, ``g = G g~``) are folded into the head: its rows ``W' = diag(c) W``, ``b' = c b``
    with ``c = [s_0 (n times), ..., s_(n-1) (n times), g_s]`` (``L``'s row-major rows, then ``g``'s or ``V``'s), so the
    head gives the scaled ``L`` below the diagonal, the scaled ``Ldot``, ``g`` (or ``V`` and its reverse row)
    directly; only the diagonal is not linear in the scale, ``L_ii = s_i (softplus(z'_ii / s_i) + offset)``.
    Reverse pass: ``W~ = diag(c) W'~``, ``b~ = c b'~``, ``c~ = sum_cols(W'~ * W) + b'~ * b``, ``s~_i = sum_j
    c~_(i n + j)`` plus the diagonal's own part (:func:`~sysid.identifiers.delan.tangent_kernels.net_backward`),
    ``g_s~ = c~[n^2:]``. No tensor of ``L``'s size is scaled, forward or backward, and the velocity stays ``qd``:
    one node instead of two and the autograd steps of the scaling between them, fewer kernels per training step.

    **The network part** (:func:`~sysid.identifiers.delan.tangent_kernels.net_forward`, ``net_backward``) takes the
    stacked rows ``S0 = [x; xdot]`` ``(2N, d)``, the velocity ``v`` ``(n, N)``, the
    ``(n^2, 1)`` 0/1 mask of ``L``'s strict lower triangle (its diagonal: the rows ``i (n + 1)``) and ``params``;
    it gives, component-major, ``L`` and ``Ldot`` ``(n^2, N)`` (row-major), ``a = L^T qd`` ``(n, N)``, the head's
    ``g`` or ``V`` rows ``(n or 1, N)`` and the reverse rows at the features ``gbar_0`` ``(R, N, d)``
    (``dT/dq = phi'(q)^T gbar_0[0]``, with a potential ``dV/dq = phi'(q)^T gbar_0[1]``).

    The trunk pushes value and tangent rows as one stacked ``(2N, w)`` product per layer; the reverse rows
    (``gbar_L = [W_L^T (s * qd a^T); W_V]``, ``gbar_{l-1} = W_l^T (d_l * gbar_l)``, ``d_l = sigma'(z_l)``) follow.
    Reverse pass (``X~ = d loss / d X``), for the reverse rows first (``e_l = d_l * gbar_l``)::

        e~_l = gbar~_{l-1} W_l^T,  W~_l += e_l^T gbar~_{l-1},  d~_l = sum_R e~_l * gbar_l,  gbar~_l = e~_l * d_l
        (s * qd a^T)~ = W_L gbar~_L[0]^T,  W~_L += (s * qd a^T) gbar~_L[0],  W~_V += sum_N gbar~_L[1]
        a = L^T qd:  L~ += qd a~^T;    Ldot = s * P:  P~ = s * Ldot~,  s~ += P * Ldot~
        z~ = s * L~ + s (1 - s) [diagonal] * s~,   [Y~ | P~] = [z~, other outputs~ | P~, 0]
        W~_head += [Y~ | P~] [h_L; hdot_L],   [h~_L; hdot~_L] = [Y~ | P~]^T W_head

    then down the trunk (``hdot_l = d_l * u_l``, ``u_l = hdot_{l-1} W_l^T``; ``sigma'' = c rho sigma'`` as in
    :data:`~sysid.identifiers.delan.jacobian_mlp.SLOPE_RATIOS`)::

        u~ = hdot~ * d,   z~ = h~ * d + sigma''(z) (hdot~ * u + d~)
        W~_l += [z~; u~]^T [h_{l-1}; hdot_{l-1}],  b~_l = sum z~,  [h~_{l-1}; hdot~_{l-1}] = [z~; u~] W_l

    **The Euler-Lagrange part** (:func:`~sysid.identifiers.delan.tangent_kernels.el_forward`, ``el_backward``) takes the
    scaled ``L``, ``Ld`` ``(n^2, N)``, ``a``, ``v = qd^T``, ``w = qdd^T`` ``(n, N)`` (``w`` may be ``None``), the
    reverse rows at the features ``c0`` ``(R, N, d)``, the features' derivatives ``dfeat`` ``(N, d)``
    (``dx_f / dq_coord[f]``; ``coord`` ``None`` for paired features ``[f(q), f'(q)]``), the head's scaled ``g``
    rows ``Yg`` ``(n, N)`` (without a potential), and gives ``(cg, tau, g)`` ``(n, N)`` (``None`` where not asked;
    ``g`` only with a potential)::

        hq = phi'(q)^T c0:  hq[r, :, i] = sum_(f: coord f = i) dfeat[:, f] c0[r, :, f]
        dT/dq = hq[0],   g = hq[1] (potential) or Yg
        Ldtv = Ldot^T qd,   base = Ldot a - dT/dq + g,   cg = L Ldtv + base,   r = L^T qdd + Ldtv,   tau = L r + base

    Reverse pass (``G = tau~``, ``K = cg~``, ``B = G + K``)::

        r~ = L^T G,   Ldtv~ = r~ + L^T K,   L~ = G r^T + qdd r~^T + K Ldtv^T,   Ldot~ = B a^T + qd Ldtv~^T
        a~ = Ldot^T B,   (dT/dq)~ = -B,   g~ = B (+ g's own gradient),   c0~ = dfeat * hq~[coord],
        dfeat~ = sum_r c0 * hq~[coord]
    """

    @staticmethod
    def forward(ctx, S0, dfeat, coord, v, w, rs, gs, lower, offset, potential, need_cg, activation, *params):
        n, N = v.shape
        k = n * n
        potential, need_cg = bool(potential), bool(need_cg)
        Ws, bs = list(params[0:-2:2]), list(params[1:-2:2])
        WH, bH = params[-2], params[-1]
        scaled = rs is not None or gs is not None
        rsv = rowscale = None
        if scaled:   # the head's rows pre-scaled: L's row i by rs_i, the g rows (V's) by g_scale
            rsv = rs if rs is not None else v.new_ones(n)
            gsv = gs if gs is not None else v.new_ones(WH.shape[0] - k)
            rowscale = torch.cat([rsv.repeat_interleave(n), gsv])
            WH, bH = WH * rowscale.unsqueeze(1), bH * rowscale
        res = net_forward(S0, v, lower, float(offset), potential, activation, Ws, bs, WH, bH, rsv)
        L, Ld, a, Yg, c0 = res[:5]
        cg, tau, g, Ldtv, r, hq = el_forward(L, Ld, a, c0, dfeat, coord, Yg, v, w, need_cg, potential)
        ctx.set_materialize_grads(False)
        ctx.meta = (potential, activation, float(offset))
        saved = res[5:]
        saved[2] = None                                         # a, an output: saved below
        # intermediates (not outputs: no reference cycle) on ctx; inputs and outputs through save_for_backward
        ctx.intermediates = (saved, Ldtv, r, Ld, c0, WH, rowscale, rsv)
        ctx.save_for_backward(v, w, dfeat, coord, L, a, *params)
        return L, a, (g if potential else Yg), cg, tau, (Yg if potential else None)

    @staticmethod
    @once_differentiable
    def backward(ctx, gL, ga, gg, K, G, gV):
        potential, activation, offset = ctx.meta
        if ctx.needs_input_grad[3] or ctx.needs_input_grad[4]:
            raise RuntimeError("LagrangianNet: gradients with respect to qd / qdd are not implemented on the "
                               "hand-written path")
        v, w, dfeat, coord, L, a, *params = ctx.saved_tensors
        saved, Ldtv, r, Ld, c0, WHs, rowscale, rsv = ctx.intermediates
        n, N = v.shape
        k = n * n
        # the Euler-Lagrange terms (tau~ = G, cg~ = K; g~ reaches the potential's reverse row inside)
        L_bar = Ld_bar = a_bar = c0_bar = dfeat_bar = Yg_bar = None
        if K is not None or G is not None or (potential and gg is not None):
            L_bar, Ld_bar, a_bar, c0_bar, dfeat_bar, Yg_bar = el_backward(
                K, G, gg if potential else None, L, Ld, a, c0, dfeat, coord, v, w, Ldtv, r, potential,
                ctx.needs_input_grad[1])
        if gL is not None:
            L_bar = _add(L_bar, gL.reshape(k, N))
        a_bar = _add(a_bar, ga)
        Yg_bar = gV if potential else _add(Yg_bar, gg)
        need_in = ctx.needs_input_grad[0]
        grads = net_backward(L_bar, Ld_bar, a_bar, Yg_bar, c0_bar, saved, v, potential, activation,
                             list(params[0:-2:2]), WHs, need_in, None, None, rsv, offset)
        gWH, gbH, rs_diag = grads[-4], grads[-3], grads[-1]
        rs_bar = gs_bar = None
        if rowscale is not None:   # the scaled head W' = diag(rowscale) W: W~ = rowscale W'~, rowscale~ by rows
            WH, bH = params[-2], params[-1]
            if ctx.needs_input_grad[5] or ctx.needs_input_grad[6]:
                rsc = (gWH * WH).sum(1).add_(gbH * bH)                          # (m,)
                if ctx.needs_input_grad[5]:
                    rs_bar = rsc[:k].view(n, n).sum(1)
                    if rs_diag is not None:
                        rs_bar = rs_bar + rs_diag
                if ctx.needs_input_grad[6]:
                    gs_bar = rsc[k:]
            gWH, gbH = gWH * rowscale.unsqueeze(1), gbH * rowscale
        return (grads[0], dfeat_bar, None, None, None, rs_bar, gs_bar, None, None, None, None, None,
                *grads[1:-4], gWH, gbH)


def tangent_terms(S0, dfeat, coord, v, w, params, activation, lower, offset, potential, need_cg,
                  row_scale=None, g_scale=None):
    """``L``, ``g``, ``a``, ``cg = c + g``, ``tau``, ``V`` (sample-major) by one autograd node (:class:`_Tangent`).

    ``S0 = [x; xdot]`` ``(2 N, d)``: the features and their tangent along ``qd``; ``dfeat`` ``(N, d)`` their
    derivatives ``dx_f / dq_coord[f]`` (``coord`` ``None``: ``d = 2 n`` features ``[f(q), f'(q)]``, features ``i``
    and ``n + i`` of coordinate ``i``, as the angles' ``(cos, sin)``); ``params = [W_1, b_1, ..., W_head, b_head]``;
    ``lower`` as :class:`_Tangent` takes it; ``v``, ``w`` ``(N, n)``.

    ``row_scale`` ``(n,)`` and ``g_scale`` ``(n,)`` (``(1,)`` with a potential: ``V = g_s V~``, so ``g = dV/dq``
    still holds), optional and differentiable: the terms of ``L = S L~``, ``g = G g~`` (``S``, ``G`` their
    diagonal matrices, ``L~``, ``g~`` the network's), through the head's rows (:class:`_Tangent`): ``Ldot = S Ldot~``
    (the tangent is along ``qd``), ``a = L^T qd``, ``T = 1/2 |a|^2`` of the scaled ``L``.
    """
    N, n = v.shape
    if w is None:   # row-major strides even for N = 1 (``v.t().contiguous()`` keeps (1, n) there)
        vT, wT = torch.empty((n, N), dtype=v.dtype, device=v.device).copy_(v.t()), None
    else:
        vT, wT = torch.stack([v.t(), w.t()])                                   # one copy
    L, a, g, cg, tau, V = _Tangent.apply(S0, dfeat, coord, vT, wT, row_scale, g_scale, lower, offset,
                                         potential, need_cg, activation, *params)
    out = {"L": L.view(n, n, N).permute(2, 0, 1), "g": g.t(), "a": a.t()}
    if cg is not None:
        out["cg"] = cg.t()
    if tau is not None:
        out["tau"] = tau.t()
    if potential:
        out["V"] = V[0]
    return out
