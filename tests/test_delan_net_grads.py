"""LagrangianNet's analytic derivative path: gradients w.r.t. q and every parameter against plain autograd."""

from __future__ import annotations

import pytest
import torch

from sysid.identifiers.delan_net import ACTIVATIONS, LagrangianNet


def _reference_tau(net: LagrangianNet, q, qd, qdd):
    """``tau`` from plain autograd: ``L(q)``, ``g(q)`` by the layers, ``dL/dq`` by ``create_graph``."""
    n, k = net.n, net.n * net.n
    x, _ = net.features(q)
    h = x
    for lin in net.layers:
        h = ACTIVATIONS[net.activation](lin(h))[0]
    y = net.head(h)
    zL = y[:, :k]
    L = torch.where(net.diag_mask, torch.nn.functional.softplus(zL) + net.diag_offset, zL * net.lower_mask)
    L = L.view(-1, n, n)
    if net.potential:
        g = torch.autograd.grad(y[:, k].sum(), q, create_graph=True)[0]
    else:
        g = y[:, k:]
    dL = torch.stack([torch.autograd.grad(L[:, i, j].sum(), q, create_graph=True)[0]
                      for i in range(n) for j in range(n)], 1).view(-1, n, n, n)      # (N, i, j, k)
    H = L @ L.transpose(1, 2)
    dH = torch.einsum("bilk,bjl->bijk", dL, L) + torch.einsum("bil,bjlk->bijk", L, dL)
    c = torch.einsum("bijk,bk,bj->bi", dH, qd, qd) - 0.5 * torch.einsum("bjlk,bj,bl->bk", dH, qd, qd)
    return torch.einsum("bij,bj->bi", H, qdd) + c + g


@pytest.mark.parametrize("activation", ["tanh", "softplus", "elu", "sin"])
@pytest.mark.parametrize("potential", [False, True])
def test_parameter_gradients_match_autograd(activation, potential):
    torch.manual_seed(0)
    net = LagrangianNet(3, [True, False, True], hidden=(16, 12), activation=activation,
                        potential=potential).double()
    net.q_mean.fill_(0.3)
    net.q_std.fill_(0.7)
    g = torch.Generator().manual_seed(4)
    q0, qd, qdd, w = (torch.randn(9, 3, generator=g, dtype=torch.float64) for _ in range(4))
    params = list(net.parameters())
    grads = []
    for fn in (lambda q: net(q, qd, qdd)["tau"],                                  # inverse model only
               lambda q: net(q, qd, qdd, tau_in=w, power=True)["tau"],            # with forward model and power
               lambda q: _reference_tau(net, q, qd, qdd)):                        # plain autograd
        q = q0.clone().requires_grad_(True)
        tau = fn(q)
        loss = (tau * w).sum() + (tau * tau).sum()
        grads.append(torch.autograd.grad(loss, [q, *params]))
    for got in grads[:2]:
        for a, b in zip(got, grads[2]):
            assert float((a - b).abs().max() / b.abs().max().clamp_min(1e-30)) < 1e-10
