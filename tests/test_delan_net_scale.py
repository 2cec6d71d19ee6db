"""The tangent path's scaled terms (``L = S L~``, ``g = G g~``, learned ``S``, ``G``) against autograd.

The reference builds the Euler-Lagrange terms of the scaled factor from the network's ``L~``, ``dL~/dq`` and
``g~`` (the full Jacobian path, plain autograd between): values and the gradients with respect to the
parameters and to both scales must agree to float64 rounding.
"""

from __future__ import annotations

import pytest
import torch

from sysid.identifiers.delan.net import LagrangianNet, cholesky_solve


def reference_terms(net, q, qd, qdd, tau_in, s, sg):
    out = net.lower(q)
    L, dL, g = s[:, None] * out["L"], s[:, None] * out["dL"], sg * out["g"]
    Ld = (dL * qd.T[:, :, None, None]).sum(0)                                    # sum_k dL/dq_k qd_k
    a = (L * qd[:, :, None]).sum(1)                                              # L^T qd
    grad = torch.einsum("kNij,Ni,Nj->Nk", dL, qd, a)                             # qd^T dL/dq_k a
    c = (Ld @ a[..., None])[..., 0] + (L @ (Ld.transpose(1, 2) @ qd[..., None]))[..., 0] - grad
    tau = (L @ (L.transpose(1, 2) @ qdd[..., None]))[..., 0] + c + g
    ref = {"L": L, "g": g, "c": c, "tau": tau, "a": a, "qdd_fwd": cholesky_solve(L, tau_in - c - g), "dL": dL}
    if "V" in out:                                                               # g = dV/dq with V = s_g V~
        ref["V"] = sg[0] * out["V"]
    return ref


@pytest.mark.parametrize("revolute, potential", [([True] * 6, False),
                                                ([True, False, True, True, True, True, True], False),
                                                ([True] * 2, False), ([True] * 5, True)])
def test_scaled_tangent_terms_match_autograd(revolute, potential):
    torch.manual_seed(0)
    n, N = len(revolute), 9
    net = LagrangianNet(n, revolute, activation="tanh", potential=potential).double()
    q, qd, qdd, tau_in, w = (torch.randn(N, n, dtype=torch.float64) for _ in range(5))
    raw_s = torch.rand(n, dtype=torch.float64, requires_grad=True)
    raw_g = torch.rand(1 if potential else n, dtype=torch.float64, requires_grad=True)
    s, sg = 0.1 + 2 * raw_s, 0.5 + raw_g
    out = net(q, qd, qdd, tau_in=tau_in, method="tangent", row_scale=s, g_scale=sg)
    ref = reference_terms(net, q, qd, qdd, tau_in, s, sg)
    keys = ["L", "g", "c", "tau", "a", "qdd_fwd", "dL"] + (["V"] if potential else [])
    for key in keys:
        assert torch.allclose(out[key], ref[key], rtol=1e-10, atol=1e-10), key

    def loss(d):
        extra = (d["V"] ** 2).sum() if potential else 0.0
        return (d["tau"] * w).sum() + (d["c"] ** 2).sum() + (d["qdd_fwd"] * w).sum() + (d["a"] ** 2).sum() + extra

    params = [raw_s, raw_g, *net.parameters()]
    got_all = torch.autograd.grad(loss(out), params, retain_graph=True)
    for got, want in zip(got_all, torch.autograd.grad(loss(ref), params)):
        assert torch.allclose(got, want, rtol=1e-9, atol=1e-10)


def test_scales_need_the_tangent_path():
    net = LagrangianNet(2, [True, True]).double()
    q = torch.zeros(3, 2, dtype=torch.float64)
    with pytest.raises(ValueError, match="tangent path"):
        net(q, q, q, method="jacobian", row_scale=torch.ones(2, dtype=torch.float64))
