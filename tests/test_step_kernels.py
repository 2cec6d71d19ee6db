"""The training step's fused kernels: values and gradients against plain autograd, gradcheck in float64.

* :func:`~sysid.identifiers.delan.euler_lagrange.lower_factor` (softplus and sigmoid on ``L``'s diagonal rows only);
* the tangent path's single autograd node (:class:`sysid.identifiers.delan.tangent._Tangent`: network,
  per-joint scales and Euler-Lagrange terms), by finite differences with respect to its stacked input rows, the
  features' derivatives, both scales and every weight, for paired ``(cos, sin)`` features (``coord=None``) and
  indexed ones;
* :meth:`LagrangianNet.tangent_rows`' one-buffer build (``q`` without gradient) against its autograd build.
"""

from __future__ import annotations

import pytest
import torch

from sysid.identifiers.delan.euler_lagrange import lower_factor
from sysid.identifiers.delan.net import LagrangianNet
from sysid.identifiers.delan.tangent import _Tangent


@pytest.mark.parametrize("n", [1, 2, 7])
def test_lower_factor_matches_the_masked_formula(n):
    """``L`` and ``dL/dz`` from the strided diagonal rows equal the masked full-matrix formula."""
    g = torch.Generator().manual_seed(n)
    N, k = 5, n * n
    z = 3.0 * torch.randn(k, N, generator=g, dtype=torch.float64)
    lower = torch.ones(n, n, dtype=torch.float64).tril(-1).reshape(-1, 1)
    diag = torch.zeros(k, 1, dtype=torch.bool)
    diag[torch.arange(n) * (n + 1)] = True
    L, s, zd = lower_factor(z, lower, n, 1e-3)
    assert torch.equal(zd, z[::n + 1])
    want_L = torch.where(diag, torch.nn.functional.softplus(z) + 1e-3, z * lower)
    want_s = torch.where(diag, torch.sigmoid(z), lower)
    # (to rounding: the strided rows may take another vectorized path than the full matrix)
    assert torch.allclose(L, want_L, rtol=1e-15, atol=0) and torch.allclose(s, want_s, rtol=1e-15, atol=0)
    # s is dL/dz: autograd through the reference formula agrees
    zr = z.clone().requires_grad_(True)
    ref = torch.where(diag, torch.nn.functional.softplus(zr) + 1e-3, zr * lower)
    assert torch.allclose(torch.autograd.grad(ref.sum(), zr)[0], s, rtol=0, atol=1e-15)
    # a strided (non-contiguous) z, as the Jacobian path hands it over, gives the same
    wide = torch.zeros(k, 2 * N, dtype=torch.float64)
    wide[:, ::2] = z
    L2, s2, _ = lower_factor(wide[:, ::2], lower, n, 1e-3)
    assert torch.allclose(L2, L, rtol=1e-15, atol=0) and torch.allclose(s2, s, rtol=1e-15, atol=0)
    # rows pre-scaled by rs (the tangent path's head): L = diag(rs) L(z), s the same as unscaled z's
    rs = 0.5 + torch.rand(n, generator=g, dtype=torch.float64)
    zs = z * rs.repeat_interleave(n).unsqueeze(1)
    L3, s3, zd3 = lower_factor(zs, lower, n, 1e-3, rs)
    assert torch.allclose(L3, L * rs.repeat_interleave(n).unsqueeze(1), rtol=1e-14, atol=1e-15)
    assert torch.allclose(s3, s, rtol=1e-14, atol=0) and torch.allclose(zd3, z[::n + 1], rtol=1e-14, atol=0)


def _node_case(n, paired, potential, seed):
    """Random float64 inputs of :class:`_Tangent` with small widths."""
    g = torch.Generator().manual_seed(seed)
    N = 3
    d = 2 * n if paired else n + 1                      # paired: (f, f') per coordinate; else one extra feature
    coord = None if paired else torch.cat([torch.arange(n), torch.tensor([0])])
    S0 = torch.randn(2 * N, d, generator=g, dtype=torch.float64, requires_grad=True)
    dfeat = torch.randn(N, d, generator=g, dtype=torch.float64, requires_grad=True)
    v, w = (torch.randn(n, N, generator=g, dtype=torch.float64) for _ in range(2))
    rs = (0.5 + torch.rand(n, generator=g, dtype=torch.float64)).requires_grad_(True)
    gs = (0.5 + torch.rand(1 if potential else n, generator=g, dtype=torch.float64)).requires_grad_(True)
    lower = torch.ones(n, n, dtype=torch.float64).tril(-1).reshape(-1, 1)
    sizes = [d, 4, 3, n * n + (1 if potential else n)]
    params = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        params += [(0.7 * torch.randn(b, a, generator=g, dtype=torch.float64)).requires_grad_(True),
                   (0.3 * torch.randn(b, generator=g, dtype=torch.float64)).requires_grad_(True)]
    return S0, dfeat, coord, v, w, rs, gs, lower, params


@pytest.mark.parametrize("activation", ["tanh", "softplus", "sin"])
@pytest.mark.parametrize("paired", [True, False])
@pytest.mark.parametrize("potential", [False, True])
@pytest.mark.parametrize("need_cg,with_w", [(False, True), (True, True), (True, False)])
def test_tangent_node_gradcheck(activation, paired, potential, need_cg, with_w):
    """Every output of the one tangent node back to its rows, feature derivatives, both scales and weights."""
    n = 3
    S0, dfeat, coord, v, w, rs, gs, lower, params = _node_case(n, paired, potential, seed=11)

    def outputs(S, df, r, sg, *p):
        outs = _Tangent.apply(S, df, coord, v, w if with_w else None, r, sg, lower, 1e-3, potential, need_cg,
                              activation, *p)
        return tuple(o for o in outs if o is not None)

    assert torch.autograd.gradcheck(outputs, (S0, dfeat, rs, gs, *params))


@pytest.mark.parametrize("potential", [False, True])
def test_tangent_node_without_scales_gradcheck(potential):
    """The unscaled node (``row_scale``, ``g_scale`` ``None``), tanh's one-kernel ``sigma'`` included."""
    S0, dfeat, coord, v, w, _, _, lower, params = _node_case(4, True, potential, seed=12)

    def outputs(S, df, *p):
        outs = _Tangent.apply(S, df, coord, v, w, None, None, lower, 1e-3, potential, True, "tanh", *p)
        return tuple(o for o in outs if o is not None)

    assert torch.autograd.gradcheck(outputs, (S0, dfeat, *params))


def test_paired_and_indexed_features_agree():
    """``coord=None`` (paired features) gives what the general index path gives for the same layout."""
    n = 3
    S0, dfeat, _, v, w, rs, gs, lower, params = _node_case(n, True, False, seed=13)
    coord = torch.cat([torch.arange(n), torch.arange(n)])
    got, want = [], []
    for c, out in ((None, got), (coord, want)):
        res = _Tangent.apply(S0, dfeat, c, v, w, rs, gs, lower, 1e-3, False, True, "tanh", *params)
        loss = sum((o * (1.0 + i)).sum() for i, o in enumerate(res) if o is not None)
        out.append([o.detach() for o in res if o is not None])
        out.append(torch.autograd.grad(loss, (S0, dfeat, rs, gs, *params)))
    for a, b in zip([*got[0], *got[1]], [*want[0], *want[1]]):
        assert torch.allclose(a, b, rtol=1e-12, atol=1e-12)


def test_gradients_of_the_data_are_refused_by_the_node():
    S0, dfeat, coord, v, w, rs, gs, lower, params = _node_case(2, True, False, seed=14)
    vg = v.clone().requires_grad_(True)
    out = _Tangent.apply(S0, dfeat, coord, vg, w, rs, gs, lower, 1e-3, False, False, "tanh", *params)
    with pytest.raises(RuntimeError, match="qd / qdd"):
        out[4].sum().backward()


@pytest.mark.parametrize("revolute", [[True] * 4, [True, False, True, True]])
def test_tangent_rows_one_buffer_matches_autograd_build(revolute):
    """Training's buffer build of ``[x; xdot]`` (``q`` data) equals the build that carries ``q``'s gradient."""
    torch.manual_seed(0)
    net = LagrangianNet(len(revolute), revolute, hidden=(5,)).double()
    g = torch.Generator().manual_seed(15)
    q, qd = (torch.randn(6, len(revolute), generator=g, dtype=torch.float64) for _ in range(2))
    S0, dfeat = net.tangent_rows(q, qd)
    S0g, dfeatg = net.tangent_rows(q.clone().requires_grad_(True), qd)
    assert torch.equal(S0, S0g.detach()) and torch.equal(dfeat, dfeatg.detach())
    x = net.inputs(q)
    xdot = net.feature_derivatives(q) * qd.index_select(1, net.feature_coord)
    assert torch.allclose(S0, torch.cat([x, xdot]), rtol=0, atol=1e-15)


@pytest.mark.parametrize("n, invariant, gain, revolute", [
    (7, (0,), [1, 1, 1, 1, 1, 1, 0.3], [True] * 7), (7, (), [1, 1, 1, 1, 1, 1, 0.3], [True] * 7),
    (6, (0,), None, [True] * 6), (3, (), None, [True, False, True]), (2, (), None, [True, True])])
def test_tangent_rows_equal_the_general_features(n, invariant, gain, revolute):
    """The angles' one-buffer rows (gains and invariant joints included) equal ``[x; phi'(q) qd]`` in general."""
    from sysid.identifiers.delan.net import LagrangianNet

    net = LagrangianNet(n, revolute, invariant=invariant, feature_scale=gain).double()
    g = torch.Generator().manual_seed(n)
    q, qd = (torch.randn(5, n, generator=g, dtype=torch.float64) for _ in range(2))
    dfeat = net.feature_derivatives(q)
    want = torch.cat([net.inputs(q), dfeat * qd.index_select(1, net.feature_coord)])
    for qq in (q, q.clone().requires_grad_(True)):                  # the buffer, and the differentiable form
        S0, df = net.tangent_rows(qq, qd)
        assert torch.allclose(S0, want, rtol=0, atol=1e-15) and torch.allclose(df, dfeat, rtol=0, atol=1e-15)
