"""DeLaN's Euler-Lagrange terms from the network head and its Jacobian, with the backward pass written out.

Input: the head's outputs and their derivatives ``Y`` ``(m, n+1, N)`` (``Y[:, 0]`` values, ``Y[:, 1 + k]``
derivatives along ``q_k``; :func:`sysid.identifiers.delan.jacobian_mlp.jacobian_mlp`). The first ``n^2`` outputs
``z`` are ``L`` row-major; then ``g`` (``n``) or, with a potential, ``V`` (``g = dV/dq``)::

    L_ii = softplus(z_ii) + offset,   L_ij = z_ij (i > j),   L_ij = 0 (i < j)
    dL_ij/dq_k = s_ij dz_ij/dq_k      with s = sigmoid(z) on the diagonal, 1 below, 0 above

Everything is component-major (the samples last and contiguous, so a contraction over ``n <= 7`` components
is one vectorized multiply-and-sum): ``L[i, j, s]`` ``(n, n, N)``, ``dL[i, j, k, s] = dL_ij/dq_k``
``(n, n, n, N)``, ``g``, ``qd = v``, ``qdd = w`` ``(n, N)``. With ``Ldot = sum_k dL_k v_k`` and
``a = L^T v``::

    h_k = v^T dL_k a = 1/2 d(v^T H v)/dq_k
    b   = Ldot a - h + g
    cg  = L (Ldot^T v) + b                          = c + g
    tau = L (L^T w + Ldot^T v) + b = H w + c + g    (r = L^T w + Ldot^T v)

The reverse pass (``G = dl/dtau``, ``K = dl/dcg``, ``B = G + K``, plus the gradients arriving at ``L``,
``dL``, ``g``, ``a`` directly)::

    dl/dg    = B
    dl/dLdot = B a^T + v (L^T B)^T
    dl/da    = Ldot^T B - (sum_ik v_i dL_ijk B_k)_j
    dl/dL    = G r^T + w (L^T G)^T + K (Ldot^T v)^T + v (dl/da)^T
    dl/ddL   = (dl/dLdot)_ij v_k - v_i a_j B_k
    dl/dz    = s * dl/dL + s (1 - s) [diagonal] * sum_k dl/ddL_k dz_k,    dl/d(dz) = s * dl/ddL

which is a fraction of what autograd records for the same expressions (``tests/test_delan_net_grads.py``
checks it against plain autograd to 1e-10 in float64).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F

__all__ = ["cholesky_rows", "lower_factor", "el_forward", "el_backward"]


def cholesky_rows(z: torch.Tensor, diag: torch.Tensor, lower: torch.Tensor, offset: float) -> torch.Tensor:
    """``L`` row-major ``(n^2, N)`` from head outputs ``z`` ``(n^2, N)``, differentiable by autograd.

    The same ``L`` as :func:`lower_factor` (which writes into views and so serves the hand-written passes only):
    ``softplus(z) + offset`` on the diagonal (``diag``: ``(n^2, 1)`` bool), ``z`` below (``lower``: ``(n^2, 1)`` 0/1),
    ``0`` above.
    """
    return torch.where(diag, F.softplus(z) + offset, z * lower)


def lower_factor(z: torch.Tensor, lower: torch.Tensor, n: int, offset: float, rs: torch.Tensor | None = None
                 ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``L``, ``s = dL/dz`` ``(n^2, N)`` and ``zd`` ``(n, N)`` from the head's ``L`` entries ``z`` ``(n^2, N)``.

    Row-major ``(n^2, N)``: entry ``(i, j)`` of ``L`` in row ``i n + j``.

    ``L_ii = softplus(z_ii) + offset``, ``L_ij = z_ij`` below the diagonal, ``0`` above; ``s = sigmoid(z)`` on the
    diagonal, ``1`` below, ``0`` above (``lower``: the ``(n^2, 1)`` 0/1 mask of the strict lower triangle). The
    diagonal entries are the rows ``i (n + 1)``, a strided view: softplus and sigmoid run on those ``n`` rows
    only.

    With ``rs`` ``(n,)`` the rows of ``z`` come scaled (row ``i`` by ``rs_i``, ``z' = rs_i z``, the tangent path's
    head): then ``zd = z'_ii / rs_i``, ``L_ii = rs_i (softplus(zd) + offset)`` and ``s_ii = sigmoid(zd)``; below
    the diagonal the scaled ``L`` is ``z'`` itself. Without, ``zd`` is the view of ``z``'s diagonal rows.
    """
    L = z * lower
    Ldiag = L[::n + 1]
    zd = z[::n + 1] if rs is None else z[::n + 1] / rs.unsqueeze(1)
    torch._C._nn.softplus(zd, 1, 20, out=Ldiag)
    Ldiag.add_(offset)
    if rs is not None:
        Ldiag.mul_(rs.unsqueeze(1))
    scale = lower.expand_as(z).clone()
    torch.sigmoid(zd, out=scale[::n + 1])
    return L, scale, zd


_sigmoid_grad = torch.ops.aten.sigmoid_backward         # (x, s) -> x * s (1 - s), one kernel


def _add(x: torch.Tensor | None, y: torch.Tensor | None) -> torch.Tensor | None:
    return y if x is None else x if y is None else x + y


def el_forward(Y: torch.Tensor, v: torch.Tensor | None, w: torch.Tensor | None, lower: torch.Tensor,
               offset: float, potential: bool, need_cg: bool):
    """``(L, dL, g, a, cg, tau, V)`` from the head's outputs ``Y`` ``(m, n+1, N)``, and what the reverse pass needs.

    ``v``, ``w`` are ``qd``, ``qdd`` ``(n, N)`` or ``None``; ``lower`` the ``(n^2, 1)`` mask of the strict lower
    triangle (as in :func:`cholesky_rows`; the diagonal rows are ``i (n + 1)``, :func:`lower_factor`).
    Returns ``L`` ``(n, n, N)``, ``dL`` ``(n, n, n, N)``, ``g`` ``(n, N)``; with ``v``:
    ``a = L^T v`` and (``need_cg``) ``cg = c + g``; with ``v`` and ``w``: ``tau`` (each ``(n, N)``); with
    ``potential``: ``V`` ``(N,)``; ``None`` where not computed.
    """
    _, n1, N = Y.shape
    n = n1 - 1
    k = n * n
    z, dz = Y[:k, 0], Y[:k, 1:]                          # (k, N), (k, n, N)
    L, scale, _ = lower_factor(z, lower, n, offset)      # and dL/dz
    L = L.view(n, n, N)
    dL = (dz * scale.unsqueeze(1)).view(n, n, n, N)
    g = Y[k, 1:] if potential else Y[k:, 0]              # views of Y (saved: an in-place change is caught)
    a = cg = tau = Ldot = Ldtv = r = va = None
    if v is not None:
        v1 = v.unsqueeze(1)                              # (n, 1, N): v_i along the first index
        Ldot = (dL * v).sum(2)                           # (n, n, N)
        a = (L * v1).sum(0)                              # L^T v
        Ldtv = (Ldot * v1).sum(0)                        # Ldot^T v
        va = v1 * a                                      # (n, n, N): v_i a_j
        h_g = g - (dL * va.unsqueeze(2)).sum((0, 1))     # g - h
        if need_cg:
            cg = torch.addcmul(Ldot * a, L, Ldtv).sum(1).add_(h_g)           # L Ldot^T v + Ldot a - h + g
        if w is not None:
            r = (L * w.unsqueeze(1)).sum(0).add_(Ldtv)   # L^T w + Ldot^T v
            tau = torch.addcmul(Ldot * a, L, r).sum(1).add_(h_g)             # L r + Ldot a - h + g
    outs = (L, dL, g, a, cg, tau, Y[k, 0].clone() if potential else None)
    return outs, (Y, v, w, scale, L, dL, Ldot, a, va, Ldtv, r)


def el_backward(grads: Sequence[torch.Tensor | None], saved: Sequence[torch.Tensor | None],
                potential: bool) -> torch.Tensor:
    """The reverse pass of :func:`el_forward`: ``dl/dY`` from the gradients of ``(L, dL, g, a, cg, tau, V)``.

    ``None`` where an output is unused; ``qd`` and ``qdd`` are data and get none.
    """
    g_L, g_dL, g_g, g_a, K, G, g_V = grads
    Y, v, w, scale, L, dL, Ldot, a, va, Ldtv, r = saved
    _, n1, N = Y.shape
    n = n1 - 1
    k = n * n
    G = None if G is None else G.contiguous()        # tau is handed out transposed: grads come strided
    K = None if K is None else K.contiguous()
    B = _add(G, K)
    v1 = None if v is None else v.unsqueeze(1)
    if B is not None:
        g_g = _add(g_g, B)
        B1 = B.unsqueeze(1)
        u = (L * B1).sum(0)                              # L^T B
        g_Ldot = torch.addcmul(B1 * a, v1, u)
        # (Ldot^T B)_j - sum_ik v_i dL_ijk B_k, the second contracted over k first (one-dim reductions)
        g_a = _add(g_a, (Ldot * B1).sum(0).sub_(((dL * B).sum(2) * v1).sum(0)))
        g_dL = _add(g_dL, torch.addcmul(g_Ldot.unsqueeze(2) * v, va.unsqueeze(2), B, value=-1.0))
    if G is not None:
        g_r = u if K is None else (L * G.unsqueeze(1)).sum(0)   # L^T G
        g_L = _add(g_L, torch.addcmul(G.unsqueeze(1) * r, w.unsqueeze(1), g_r))
    if K is not None:
        g_L = _add(g_L, K.unsqueeze(1) * Ldtv)
    if g_a is not None:
        g_L = v1 * g_a if g_L is None else torch.addcmul(g_L, v1, g_a)
    g_Y = torch.zeros_like(Y)
    g_z = g_Y[:k, 0]
    if g_L is not None:
        torch.mul(g_L.reshape(k, N), scale, out=g_z)
    if g_dL is not None:
        g_dL = g_dL.reshape(k, n, N)
        torch.mul(g_dL, scale.unsqueeze(1), out=g_Y[:k, 1:])
        # d scale / dz: s (1 - s) on the diagonal (rows i (n + 1)), 0 elsewhere (where scale is 0 or 1)
        dg = n + 1
        g_z[::dg].add_(_sigmoid_grad((g_dL[::dg] * Y[:k:dg, 1:]).sum(1), scale[::dg]))
    if g_g is not None:
        (g_Y[k, 1:] if potential else g_Y[k:, 0]).copy_(g_g)
    if g_V is not None:
        g_Y[k, 0].copy_(g_V)
    return g_Y
