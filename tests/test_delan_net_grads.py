"""LagrangianNet's analytic derivative path: gradients w.r.t. q and every parameter against plain autograd."""

from __future__ import annotations

import pytest
import torch

from sysid.identifiers.delan.net import ACTIVATIONS, LagrangianNet


def _reference_terms(net: LagrangianNet, q):
    """``L`` ``(N, n, n)``, ``dL`` ``(N, n, n, n)`` and ``g`` by plain autograd through the layers.

    ``dL[b, i, j, k] = dL_ij/dq_k``; with ``create_graph``, so their parameter gradients are autograd's too.
    """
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
    return L, dL, g


def _reference_tau(net: LagrangianNet, q, qd, qdd):
    """``tau`` from plain autograd: ``L(q)``, ``g(q)`` by the layers, ``dL/dq`` by ``create_graph``."""
    L, dL, g = _reference_terms(net, q)
    H = L @ L.transpose(1, 2)
    dH = torch.einsum("bilk,bjl->bijk", dL, L) + torch.einsum("bil,bjlk->bijk", L, dL)
    c = torch.einsum("bijk,bk,bj->bi", dH, qd, qd) - 0.5 * torch.einsum("bjlk,bj,bl->bk", dH, qd, qd)
    return torch.einsum("bij,bj->bi", H, qdd) + c + g


@pytest.mark.parametrize("activation", ["tanh", "softplus", "elu", "sin", "relu"])
@pytest.mark.parametrize("potential", [False, True])
@pytest.mark.parametrize("revolute,hidden", [([True, False, True], (16, 12)),   # mixed joints, two layers
                                             ([True, True, True], (16, 12)),    # the all-angle features path
                                             ([False, True, False], (7,))])     # one hidden layer
def test_parameter_gradients_match_autograd(activation, potential, revolute, hidden):
    torch.manual_seed(0)
    net = LagrangianNet(3, revolute, hidden=hidden, activation=activation, potential=potential).double()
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


@pytest.mark.parametrize("potential", [False, True])
def test_lower_gradients_match_autograd(potential):
    """``lower()`` (no velocities: the Euler-Lagrange part idle) back to ``q`` and every parameter."""
    torch.manual_seed(1)
    net = LagrangianNet(3, [True, False, True], hidden=(10, 9), potential=potential).double()
    g = torch.Generator().manual_seed(5)
    q0 = torch.randn(7, 3, generator=g, dtype=torch.float64)
    R = [torch.randn(7, 3, 3, generator=g, dtype=torch.float64), torch.randn(7, 3, 3, 3, generator=g,
         dtype=torch.float64), torch.randn(7, 3, generator=g, dtype=torch.float64)]
    params = list(net.parameters())
    grads = []
    for terms in (lambda q: (lambda o: (o["L"], o["dL"].permute(1, 2, 3, 0), o["g"]))(net.lower(q)),
                  lambda q: _reference_terms(net, q)):
        q = q0.clone().requires_grad_(True)
        loss = sum((t * r).sum() for t, r in zip(terms(q), R))
        grads.append(torch.autograd.grad(loss, [q, *params]))
    for a, b in zip(*grads):
        assert float((a - b).abs().max() / b.abs().max().clamp_min(1e-30)) < 1e-10


# ---------------------------------------------------------------- the hand-written reverse passes, alone
from sysid.identifiers.delan.jacobian_mlp import mlp_forward, stack_rows  # noqa: E402
from sysid.identifiers.delan.net import _Lagrangian  # noqa: E402


def _node_inputs(n, N, d, widths, potential, seed):
    """Random float64 inputs of the fused node: stacked rows ``S0``, ``qd``, ``qdd``, the lower mask, parameters."""
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(N, d, generator=g, dtype=torch.float64)
    dx = torch.randn(n, N, d, generator=g, dtype=torch.float64)
    S0 = stack_rows(x, dx).requires_grad_(True)
    v, w = (torch.randn(n, N, generator=g, dtype=torch.float64) for _ in range(2))
    lower = torch.ones(n, n, dtype=torch.float64).tril(-1).reshape(-1, 1)
    sizes = [d, *widths, n * n + (1 if potential else n)]
    params = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        params += [torch.randn(b, a, generator=g, dtype=torch.float64, requires_grad=True),
                   0.3 * torch.randn(b, generator=g, dtype=torch.float64).requires_grad_(True)]
    return S0, v, w, lower, params


@pytest.mark.parametrize("activation", sorted(ACTIVATIONS))
@pytest.mark.parametrize("potential", [False, True])
def test_fused_node_gradcheck(activation, potential):
    """Every output of the fused node back to its stacked input rows and every weight and bias.

    The outputs (network, Jacobian, Euler-Lagrange terms) are checked against finite differences (float64).
    """
    n, N = 2, 4
    S0, v, w, lower, params = _node_inputs(n, N, 3, (4, 5), potential, seed=2)

    def outputs(S, *p):
        outs = _Lagrangian.apply(S, N, v, w, lower, 1e-3, potential, True, activation, *p)
        return tuple(o for o in outs if o is not None)

    assert torch.autograd.gradcheck(outputs, (S0, *params))


@pytest.mark.parametrize("potential", [False, True])
@pytest.mark.parametrize("need_cg,with_w,with_v", [(True, True, True), (False, True, True), (True, False, True),
                                                  (False, False, False)])
def test_fused_node_gradcheck_for_each_set_of_outputs(potential, need_cg, with_w, with_v):
    """The outputs that are computed (and only they), with 3 coordinates and one hidden layer."""
    n, N = 3, 4
    S0, v, w, lower, params = _node_inputs(n, N, 3, (5,), potential, seed=3)

    def outputs(S, *p):
        outs = _Lagrangian.apply(S, N, v if with_v else None, w if with_w else None, lower, 1e-3,
                                 potential, need_cg, "tanh", *p)
        return tuple(o for o in outs if o is not None)

    got = outputs(S0, *params)
    assert len(got) == 3 + with_v + (need_cg and with_v) + (with_w and with_v) + potential
    assert torch.autograd.gradcheck(outputs, (S0, *params))


def test_jacobian_rows_match_the_autograd_jacobian():
    """:func:`mlp_forward`'s ``dy/dq`` is the Jacobian of its ``y``, by autograd through the plain layers."""
    torch.manual_seed(0)
    net = LagrangianNet(3, [True, False, True], hidden=(8, 8), activation="tanh").double()
    q = torch.randn(4, 3, dtype=torch.float64)
    params = [p.detach() for lin in [*net.layers, net.head] for p in (lin.weight, lin.bias)]
    Y, _ = mlp_forward(net.stacked_features(q), 4, "tanh", params)
    y_of_q = lambda q1: net.head(net.trunk(q1.unsqueeze(0)))[0]            # noqa: E731
    J = torch.stack([torch.autograd.functional.jacobian(y_of_q, qi) for qi in q])   # (N, m, n)
    assert torch.allclose(Y[:, 0].T, torch.stack([y_of_q(qi) for qi in q]), atol=1e-12)
    assert torch.allclose(Y[:, 1:].permute(2, 0, 1), J, atol=1e-12)


def test_gradients_of_the_data_are_refused():
    net = LagrangianNet(2, [True, True], hidden=(4,)).double()
    q = torch.randn(3, 2, dtype=torch.float64)
    qd = torch.randn(3, 2, dtype=torch.float64, requires_grad=True)
    with pytest.raises(ValueError, match="qd / qdd"):                      # at the call, by the net
        net(q, qd, torch.randn(3, 2, dtype=torch.float64))
    with torch.no_grad():
        net(q, qd, torch.randn(3, 2, dtype=torch.float64))                 # fine without autograd
    S0, _, w, lower, params = _node_inputs(2, 3, 3, (4,), False, seed=6)   # and by the bare node
    out = _Lagrangian.apply(S0, 3, qd.t(), w, lower, 1e-3, False, False, "tanh", *params)
    with pytest.raises(RuntimeError, match="qd / qdd"):
        out[5].sum().backward()


# ---------------------------------------------------------------- the tangent path (no dL/dq in training)
_ALL_OUTPUTS = ("L", "g", "a", "c", "tau", "power", "qdd_fwd")


def _revolute(n, kind):
    return [True] * n if kind == "revolute" else [i % 3 != 1 for i in range(n)]     # mixed: some prismatic


def _tangent_net(n, kind, activation, potential, seed=0):
    torch.manual_seed(seed)
    net = LagrangianNet(n, _revolute(n, kind), hidden=(16, 12), activation=activation,
                        potential=potential).double()
    net.q_mean.fill_(0.3)
    net.q_std.fill_(0.7)
    with torch.no_grad():                        # a nonzero bias everywhere, so every term is exercised
        for p in net.parameters():
            p.add_(0.05 * torch.randn_like(p))
    return net


@pytest.mark.parametrize("n", [2, 6, 7])
@pytest.mark.parametrize("kind", ["revolute", "mixed"])
@pytest.mark.parametrize("potential", [False, True])
@pytest.mark.parametrize("activation", ["tanh", "softplus", "relu", "elu", "sin"])
def test_tangent_path_matches_jacobian_path_and_autograd(n, kind, potential, activation):
    """Every output and every gradient (``q`` and the parameters) of ``method="tangent"``.

    Values against the full-Jacobian path; the gradients of a loss on all outputs against the Jacobian path's,
    and of a loss on ``tau`` against plain autograd through the layers (``create_graph``).
    """
    net = _tangent_net(n, kind, activation, potential)
    g = torch.Generator().manual_seed(7)
    q0, qd, qdd, tau_in = (torch.randn(9, n, generator=g, dtype=torch.float64) for _ in range(4))
    R = {k: torch.randn(9, n, generator=g, dtype=torch.float64) for k in _ALL_OUTPUTS}
    R["L"] = torch.randn(9, n, n, generator=g, dtype=torch.float64)
    R["power"] = torch.randn(9, generator=g, dtype=torch.float64)
    params = list(net.parameters())
    outs, grads = [], []
    for method in ("tangent", "jacobian"):
        q = q0.clone().requires_grad_(True)
        out = net(q, qd, qdd, tau_in=tau_in, power=True, method=method)
        keys = [*_ALL_OUTPUTS, *(["V"] if potential else [])]
        loss = sum((out[k] * R.get(k, 1.0)).sum() for k in keys) + (out["tau"] ** 2).sum()
        outs.append({k: out[k].detach() for k in keys})
        grads.append(torch.autograd.grad(loss, [q, *params]))
    for k in outs[1]:
        assert float((outs[0][k] - outs[1][k]).abs().max() / outs[1][k].abs().max().clamp_min(1e-30)) < 1e-12, k
    for a, b in zip(*grads):
        assert float((a - b).abs().max() / b.abs().max().clamp_min(1e-30)) < 1e-10
    # tau's gradients against plain autograd
    w = R["tau"]
    got = []
    for fn in (lambda q: net(q, qd, qdd, method="tangent")["tau"], lambda q: _reference_tau(net, q, qd, qdd)):
        q = q0.clone().requires_grad_(True)
        tau = fn(q)
        got.append(torch.autograd.grad((tau * w).sum() + (tau * tau).sum(), [q, *params]))
    for a, b in zip(*got):
        assert float((a - b).abs().max() / b.abs().max().clamp_min(1e-30)) < 1e-10


@pytest.mark.parametrize("potential", [False, True])
@pytest.mark.parametrize("kind", ["revolute", "mixed"])
@pytest.mark.parametrize("asked", ["tau", "c", "tau_in", "all"])
def test_tangent_path_gradcheck(potential, kind, asked):
    """The tangent path's two hand-written nodes against finite differences, for each set of outputs."""
    n = 3
    torch.manual_seed(3)
    net = LagrangianNet(n, _revolute(n, kind), hidden=(5, 4), potential=potential).double()
    net.q_std.fill_(0.7)
    g = torch.Generator().manual_seed(8)
    q0, qd, qdd, tau_in = (torch.randn(4, n, generator=g, dtype=torch.float64) for _ in range(4))
    kw = {"tau": dict(qdd=qdd), "c": {}, "tau_in": dict(tau_in=tau_in),
          "all": dict(qdd=qdd, tau_in=tau_in, power=True)}[asked]
    names = [k for k, _ in net.named_parameters()]

    def outputs(q, *p):
        out = torch.func.functional_call(net, dict(zip(names, p)), (q, qd), dict(method="tangent", **kw))
        return tuple(out[k] for k in sorted(out))

    assert torch.autograd.gradcheck(outputs, (q0.clone().requires_grad_(True),
                                              *[p.detach().clone().requires_grad_(True) for p in net.parameters()]))


def test_dL_is_computed_on_demand():
    """The tangent path never forms ``dL/dq``; reading ``out["dL"]`` computes it (the Jacobian path's)."""
    net = _tangent_net(4, "mixed", "tanh", True)
    g = torch.Generator().manual_seed(9)
    q, qd, qdd = (torch.randn(5, 4, generator=g, dtype=torch.float64) for _ in range(3))
    out = net(q, qd, qdd, method="tangent")
    assert "dL" not in out
    ref = net(q, qd, qdd, method="jacobian")
    assert "dL" in ref
    assert torch.allclose(out["dL"], ref["dL"], rtol=0, atol=1e-13) and "dL" in out
    with pytest.raises(KeyError):
        out["nothing"]


def test_method_by_number_of_coordinates():
    """The default takes the Jacobian path up to ``JACOBIAN_MAX_N`` coordinates, the tangent path above."""
    small = LagrangianNet(LagrangianNet.JACOBIAN_MAX_N, [True] * LagrangianNet.JACOBIAN_MAX_N, hidden=(4,))
    big = LagrangianNet(LagrangianNet.JACOBIAN_MAX_N + 1, [True] * (LagrangianNet.JACOBIAN_MAX_N + 1), hidden=(4,))
    for net, has_dL in ((small, True), (big, False)):
        q = torch.zeros(2, net.n)
        assert ("dL" in net(q, q, q)) == has_dL
    with pytest.raises(ValueError, match="unknown method"):
        big(torch.zeros(2, big.n), torch.zeros(2, big.n), method="autograd")


def test_tangent_path_backward_twice_with_retained_graph():
    """``retain_graph=True``: a second backward through the tangent path gives the same gradients again."""
    net = _tangent_net(5, "mixed", "tanh", True)
    g = torch.Generator().manual_seed(10)
    q, qd, qdd = (torch.randn(6, 5, generator=g, dtype=torch.float64) for _ in range(3))
    loss = (net(q, qd, qdd, method="tangent")["tau"] ** 2).sum()
    first = torch.autograd.grad(loss, list(net.parameters()), retain_graph=True)
    second = torch.autograd.grad(loss, list(net.parameters()))
    for a, b in zip(first, second):
        assert torch.equal(a, b)
