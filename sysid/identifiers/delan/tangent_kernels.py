"""The forward and reverse passes of :mod:`sysid.identifiers.delan.tangent`'s autograd node.

The maths is in :class:`~sysid.identifiers.delan.tangent._Tangent` (its network part and its
Euler-Lagrange part); these are their bodies, on plain tensors (no
autograd inside). Activations: those of :data:`~sysid.identifiers.delan.jacobian_mlp.ACTIVATIONS` (``sigma''`` from
:data:`~sysid.identifiers.delan.jacobian_mlp.SLOPE_RATIOS`, and ``-sin`` for ``sin``). (Compiled with
``torch.jit.script`` they measured no faster: the time goes to the kernels, not to Python.)
"""

from __future__ import annotations

from typing import Optional

import torch

from sysid.identifiers.delan.euler_lagrange import lower_factor
from sysid.identifiers.delan.jacobian_mlp import ACTIVATIONS, SLOPE_RATIOS

__all__ = ["net_forward", "net_backward", "el_forward", "el_backward"]

_tanh_grad = torch.ops.aten.tanh_backward               # (x, h) -> x * (1 - h^2): one kernel for sigma'(z) x
_tanh_grad_ = torch.ops.aten.tanh_backward.grad_input   # the same, written into ``grad_input`` (may be ``x``)
_sigmoid_grad = torch.ops.aten.sigmoid_backward         # (x, s) -> x * s (1 - s), one kernel


def _dot0(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``sum_r a[r] * b[r]`` over the first dimension."""
    p = a[0] * b[0]
    for r in range(1, a.shape[0]):
        p = p + a[r] * b[r]
    return p


def net_forward(S0: torch.Tensor, v: torch.Tensor, lower: torch.Tensor,
                offset: float, potential: bool, activation: str, Ws: list[torch.Tensor], bs: list[torch.Tensor],
                WH: torch.Tensor, bH: torch.Tensor, rs: Optional[torch.Tensor] = None) -> list[torch.Tensor]:
    """``[L, Ld, a, Yg, gbar_0]`` and then what :func:`net_backward` needs (see ``_Tangent``, network part).

    ``rs`` ``(n,)``: the head's ``L`` rows come scaled (row ``i`` of ``L`` by ``rs_i``, ``z' = rs_i z``), so
    ``L_ii = rs_i (softplus(z'_ii / rs_i) + offset)``, ``dL_ii / dz'_ii = sigmoid(z'_ii / rs_i)``; the scaled ``L``
    below the diagonal is ``z'`` itself.
    """
    n, N = v.shape[0], v.shape[1]
    k = n * n
    S = S0                                                                   # (2N, d): value and tangent rows
    Ss: list[torch.Tensor] = [S]
    ds: list[torch.Tensor] = []
    us: list[torch.Tensor] = []
    tanh = activation == "tanh"
    for i in range(len(Ws)):
        Z = torch.mm(S, Ws[i].t())                                           # both rows in one product
        z = Z[:N]
        z.add_(bs[i])
        if tanh:                            # ds[i] is h itself: sigma'(z) x = tanh_backward(x, h), one kernel
            z.tanh_()
            _tanh_grad_(Z[N:], z, grad_input=Z[N:])                          # hdot = (1 - h^2) * (W hdot)
            Ss.append(Z)
            ds.append(z)
            S = Z
            continue
        else:
            h, d = ACTIVATIONS[activation](z)
            z.copy_(h)
        if activation == "sin":
            us.append(Z[N:].clone())                                         # W hdot, before the scaling
        Z[N:].mul_(d)                                                        # hdot = sigma'(z) * (W hdot)
        Ss.append(Z)
        ds.append(d)
        S = Z
    W_L = WH[:k]
    YP = torch.mm(WH, S.t())                                                 # (m, 2N): head values | tangents
    Y = YP[:, :N]
    Y.add_(bH.unsqueeze(1))
    zL, P = Y[:k], YP[:k, N:]
    L, scale, zd = lower_factor(zL, lower, n, offset, rs)                   # dL/dz: s, 1 below, 0 above
    Ld = scale * P
    a = (L.view(n, n, N) * v.unsqueeze(1)).sum(0)                            # L^T qd
    va = (v.unsqueeze(1) * a).view(k, N)                                     # qd_i a_j
    Gs = scale * va
    cT = torch.mm(Gs.t(), W_L)                                               # (N, w): dT/dh_L
    if potential:
        c = torch.stack([cT, WH[k].expand_as(cT)])
    else:
        c = cT.unsqueeze(0)
    cs: list[torch.Tensor] = [c]
    es: list[torch.Tensor] = []
    for j in range(len(Ws)):
        i = len(Ws) - 1 - j
        e = _tanh_grad(c, ds[i]) if tanh else c * ds[i]
        c = torch.matmul(e, Ws[i])
        es.insert(0, e)
        cs.insert(0, c)
    return [L, Ld, a, Y[k:], cs[0], scale, P, a, va, Gs] + Ss + ds + us + cs + es + ([] if rs is None else [zd])


def net_backward(gL: Optional[torch.Tensor], gLd: Optional[torch.Tensor], ga: Optional[torch.Tensor],
                 gY: Optional[torch.Tensor], gc0: Optional[torch.Tensor], saved: list[torch.Tensor],
                 v: torch.Tensor, potential: bool, activation: str,
                 Ws: list[torch.Tensor], WH: torch.Tensor, need_in: bool, L: Optional[torch.Tensor] = None,
                 a: Optional[torch.Tensor] = None, rs: Optional[torch.Tensor] = None,
                 offset: float = 0.0) -> list[Optional[torch.Tensor]]:
    """``[S0~, W_1~, b_1~, ..., W_head~, b_head~, v~]`` from the output gradients (``_Tangent``, network part).

    ``S0~ = [x~; xdot~]`` ``(2N, d)`` (``None`` unless ``need_in``). With ``rs`` (the head's ``L`` rows pre-scaled,
    :func:`net_forward`; ``WH`` then the scaled head) a last entry ``rs~`` ``(n,)``: the part of the scales' gradient
    through the diagonal's ``z'_ii / rs_i`` (the part through the scaled head's rows is the caller's),
    ``sum_N [L~_ii (softplus(zd) + offset - s zd) - s (1 - s) s~ zd / rs]``, ``zd = z'_ii / rs_i``; and the
    diagonal's ``z'~`` gets ``s (1 - s) s~ / rs``.

    ``v~`` (the velocities' gradient) only when ``L`` and ``a`` (the node's outputs) are given, else ``None``:
    ``a = L^T v`` gives ``v~_i = sum_j L_ij a~_j`` and the cotangent ``s * v a^T`` gives
    ``v~_i += sum_j s_ij M~_ij a_j`` (``M~`` the gradient of that cotangent).
    """
    nl = len(Ws)
    n, N = v.shape[0], v.shape[1]
    k = n * n
    scale, P, va, Gs = saved[0], saved[1], saved[3], saved[4]
    nu = nl if activation == "sin" else 0
    Ss = saved[5:6 + nl]
    ds = saved[6 + nl:6 + 2 * nl]
    us = saved[6 + 2 * nl:6 + 2 * nl + nu]
    cs = saved[6 + 2 * nl + nu:7 + 3 * nl + nu]
    es = saved[7 + 3 * nl + nu:7 + 4 * nl + nu]
    W_L = WH[:k]
    gW: list[Optional[torch.Tensor]] = []
    dbar: list[Optional[torch.Tensor]] = []
    grads: list[Optional[torch.Tensor]] = []
    for _ in range(nl):
        gW.append(None)
        dbar.append(None)
        grads.append(None)
        grads.append(None)
    a_bar = ga
    v_bar: Optional[torch.Tensor] = None
    scale_bar: Optional[torch.Tensor] = None
    gW_t: Optional[torch.Tensor] = None
    gW_V: Optional[torch.Tensor] = None
    tanh = activation == "tanh"                                              # ds[i] is then h (net_forward)
    dg = n + 1                                                               # L's diagonal: rows i (n + 1)
    if gc0 is not None:
        cbar = gc0                                                           # the reverse rows, upwards
        for i in range(nl):
            e_bar = torch.matmul(cbar, Ws[i].t())
            gW[i] = cbar
            dbar[i] = _dot0(e_bar, cs[i + 1])
            cbar = _tanh_grad(e_bar, ds[i]) if tanh else e_bar * ds[i]
        Gs_bar = torch.mm(W_L, cbar[0].t())                                  # (k, N)
        gW_t = cbar[0]                                                       # W_L~ += Gs cbar_0, below
        if potential:
            gW_V = cbar[1].sum(0)
        scale_bar = Gs_bar[::dg] * va[::dg]                                  # only the diagonal's s varies
        sG = (scale * Gs_bar).view(n, n, N)
        ag = (sG * v.unsqueeze(1)).sum(0)
        a_bar = ag if a_bar is None else a_bar + ag
        if a is not None:
            v_bar = (sG * a.unsqueeze(0)).sum(1)
    L_bar: Optional[torch.Tensor] = None
    if gL is not None:
        L_bar = gL.reshape(n, n, N)
    if a_bar is not None:
        la = v.unsqueeze(1) * a_bar                                          # qd_i a~_j
        L_bar = la if L_bar is None else L_bar + la
        if L is not None:
            vl = (L.view(n, n, N) * a_bar.unsqueeze(0)).sum(1)               # sum_j L_ij a~_j
            v_bar = vl if v_bar is None else v_bar + vl
    YPb = torch.empty(WH.shape[0], 2 * N, dtype=v.dtype, device=v.device)   # [Y~ | P~], every block written
    zb = YPb[:k, :N]
    if L_bar is not None:
        torch.mul(L_bar.reshape(k, N), scale, out=zb)
    else:
        zb.zero_()
    if gLd is not None:
        gLd2 = gLd.reshape(k, N)
        torch.mul(gLd2, scale, out=YPb[:k, N:])
        scale_bar = P[::dg] * gLd2[::dg] if scale_bar is None else scale_bar.addcmul_(P[::dg], gLd2[::dg])
    else:
        YPb[:k, N:].zero_()
    rs_bar: Optional[torch.Tensor] = None
    if rs is not None:                                  # the diagonal's rs_i through z'_ii / rs_i
        r1 = rs.unsqueeze(1)
        zd = saved[-1]
        sd = scale[::dg]
        if L_bar is not None:
            sp = torch.addcmul(torch.nn.functional.softplus(zd).add_(offset), sd, zd, value=-1.0)
            rs_bar = (L_bar.reshape(k, N)[::dg] * sp).sum(1)
        if scale_bar is not None:
            t = _sigmoid_grad(scale_bar, sd)
            zb[::dg].addcdiv_(t, r1)
            tz = (t * zd).sum(1).div_(rs)
            rs_bar = -tz if rs_bar is None else rs_bar.sub_(tz)
    elif scale_bar is not None:                         # d scale / dz = s (1 - s) on the diagonal, 0 elsewhere
        zb[::dg].add_(_sigmoid_grad(scale_bar, scale[::dg]))
    if gY is not None:
        YPb[k:, :N] = gY
    else:
        YPb[k:, :N].zero_()
    YPb[k:, N:].zero_()                                                      # g / V have no tangent rows
    gWH = torch.mm(YPb, Ss[nl])                                              # (m, w)
    if gW_t is not None:
        gWH[:k].addmm_(Gs, gW_t)
    if gW_V is not None:
        gWH[k].add_(gW_V)
    gbH = YPb[:, :N].sum(1)
    gS = torch.mm(YPb.t(), WH)                                              # (2N, w): [h~_L; hdot~_L]
    for j in range(nl):
        i = nl - 1 - j
        d, out = ds[i], Ss[i + 1]
        db = dbar[i]
        g_t = gS[N:]
        # z~ = h~ sigma' + (hdot~ * u + d~) sigma'',  with sigma'' = c rho sigma' and hdot = sigma' u
        p: Optional[torch.Tensor] = None
        if tanh:                            # d is h: sigma' = 1 - h^2, sigma'' = -2 h sigma'
            p = g_t * out[N:] if db is None else _tanh_grad(db, d).addcmul_(g_t, out[N:])
            gS3 = gS.view(2, N, -1)
            _tanh_grad_(gS3, d, grad_input=gS3)                              # [h~ * sigma'; u~]
            gS[:N].addcmul_(p, d, value=-2.0)
        elif activation == "sin":                                            # sigma'' = -sin z = -h
            p = g_t * us[i] if db is None else torch.addcmul(db, g_t, us[i])
        elif activation != "relu":
            p = g_t * out[N:]
            if db is not None:
                p.addcmul_(db, d)
        if not tanh:
            gS.view(2, N, -1).mul_(d)                                        # [h~ * sigma'; u~]
        if p is not None and not tanh:
            if activation == "sin":
                gS[:N].addcmul_(p, out[:N], value=-1.0)
            else:
                rho, c = SLOPE_RATIOS[activation](out[:N], d)     # sigma'' = c rho sigma'
                gS[:N].addcmul_(p, rho, value=c)
        Sin = Ss[i]
        if Sin.shape[1] < gS.shape[1]:
            g = torch.mm(Sin.t(), gS).t()
        else:
            g = torch.mm(gS.t(), Sin)
        cb = gW[i]
        if cb is not None:
            g = g.addmm(es[i].reshape(-1, es[i].shape[-1]).t(), cb.reshape(-1, cb.shape[-1]))
        grads[2 * i] = g
        grads[2 * i + 1] = gS[:N].sum(0)
        if i > 0 or need_in:
            gS = torch.mm(gS, Ws[i])
    out: list[Optional[torch.Tensor]] = [gS if need_in else None]           # [x~; xdot~]
    for g_ in grads:
        out.append(g_)
    out.append(gWH)
    out.append(gbH)
    out.append(v_bar)
    out.append(rs_bar)
    return out


def el_forward(L: torch.Tensor, Ld: torch.Tensor, a: torch.Tensor, c0: torch.Tensor, dfeat: torch.Tensor,
               coord: Optional[torch.Tensor], Yg: torch.Tensor, v: torch.Tensor, w: Optional[torch.Tensor],
               need_cg: bool, potential: bool) -> list[Optional[torch.Tensor]]:
    """``[cg, tau, g, Ldtv, r, hq]`` (``_Tangent``, Euler-Lagrange part); all ``(n, N)`` but ``hq`` ``(R, N, n)``."""
    n, N = v.shape[0], v.shape[1]
    L3, Ld3 = L.view(n, n, N), Ld.view(n, n, N)
    R = c0.shape[0]
    if coord is None:                   # features [f(q), f'(q)]: feature i and n + i depend on coordinate i
        hq = (c0 * dfeat).view(R, N, 2, n).sum(2)
    else:
        assert coord is not None
        hq = torch.zeros(R, N, n, dtype=c0.dtype, device=c0.device).index_add_(2, coord, c0 * dfeat)
    g = hq[1].t() if potential else Yg
    Ldtv = (Ld3 * v.unsqueeze(1)).sum(0)
    cg: Optional[torch.Tensor] = None
    r: Optional[torch.Tensor] = None
    tau: Optional[torch.Tensor] = None
    if need_cg:
        base = (Ld3 * a).sum(1).add_(g).sub_(hq[0].t())                    # Ldot a + g - dT/dq
        cg = (L3 * Ldtv).sum(1).add_(base)
        if w is not None:
            r = (L3 * w.unsqueeze(1)).sum(0).add_(Ldtv)
            tau = (L3 * r).sum(1).add_(base)
    elif w is not None:
        r = (L3 * w.unsqueeze(1)).sum(0).add_(Ldtv)
        tau = torch.addcmul(Ld3 * a, L3, r).sum(1).add_(g).sub_(hq[0].t())  # L r + Ldot a + g - dT/dq
    return [cg, tau, g if potential else None, Ldtv, r, hq]


def el_backward(K: Optional[torch.Tensor], G: Optional[torch.Tensor], gg: Optional[torch.Tensor], L: torch.Tensor,
                Ld: torch.Tensor, a: torch.Tensor, c0: torch.Tensor, dfeat: torch.Tensor, coord: Optional[torch.Tensor],
                v: torch.Tensor, w: Optional[torch.Tensor], Ldtv: torch.Tensor, r: Optional[torch.Tensor],
                potential: bool, need_dfeat: bool) -> list[Optional[torch.Tensor]]:
    """``[L~, Ld~, a~, c0~, dfeat~, Yg~]`` (see ``_Tangent``, Euler-Lagrange part)."""
    n, N = v.shape[0], v.shape[1]
    L3, Ld3 = L.view(n, n, N), Ld.view(n, n, N)
    L_bar: Optional[torch.Tensor] = None
    Ld_bar: Optional[torch.Tensor] = None
    a_bar: Optional[torch.Tensor] = None
    B: Optional[torch.Tensor] = None
    if G is not None or K is not None:
        if G is not None:
            G = G.contiguous()
            r_bar = (L3 * G.unsqueeze(1)).sum(0)
            L_bar = torch.addcmul(G.unsqueeze(1) * r, w.unsqueeze(1), r_bar)
            Ldtv_bar, B = r_bar, G
            if K is not None:
                K = K.contiguous()
                Ldtv_bar = Ldtv_bar + (L3 * K.unsqueeze(1)).sum(0)
                L_bar.addcmul_(K.unsqueeze(1), Ldtv)
                B = G + K
        else:
            K = K.contiguous()
            Ldtv_bar = (L3 * K.unsqueeze(1)).sum(0)
            L_bar = K.unsqueeze(1) * Ldtv
            B = K
        Ld_bar = torch.addcmul(B.unsqueeze(1) * a, v.unsqueeze(1), Ldtv_bar).view(n * n, N)
        a_bar = (Ld3 * B.unsqueeze(1)).sum(0)
        L_bar = L_bar.view(n * n, N)
    # d/dhq: -B for dT/dq; B (+ g's own gradient) for g = dV/dq with a potential, else g is the head's
    Yg_bar: Optional[torch.Tensor] = None
    rows: list[torch.Tensor] = []
    if B is not None:
        rows.append(-B.t())
    else:
        rows.append(torch.zeros(N, n, dtype=c0.dtype, device=c0.device))
    if potential:
        gb = B if gg is None else (gg if B is None else B + gg)
        rows.append(torch.zeros(N, n, dtype=c0.dtype, device=c0.device) if gb is None else gb.t())
    else:
        Yg_bar = B
    R = len(rows)
    if coord is None:                   # paired features (el_forward): hq~ reaches features i and n + i
        hq_bar = (rows[0].unsqueeze(0) if R == 1 else torch.stack(rows)).unsqueeze(2)      # (R, N, 1, n)
        c0_bar = (hq_bar * dfeat.view(N, 2, n)).view(R, N, 2 * n)
        dfeat_bar: Optional[torch.Tensor] = None
        if need_dfeat:
            dfeat_bar = (hq_bar * c0.view(R, N, 2, n)).sum(0).view(N, 2 * n)
    else:
        assert coord is not None
        hq_bar = torch.stack(rows).index_select(2, coord)                  # (R, N, d)
        c0_bar = hq_bar * dfeat
        dfeat_bar = None
        if need_dfeat:
            dfeat_bar = (hq_bar * c0).sum(0)
    return [L_bar, Ld_bar, a_bar, c0_bar, dfeat_bar, Yg_bar]
