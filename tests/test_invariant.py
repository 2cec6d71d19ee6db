"""Cyclic coordinates (:func:`sysid.robot.invariant_coordinates`) and the networks' ``invariant`` option.

The robot function is checked against Pinocchio's dynamics (rnea, crba at shifted coordinates); the networks
without the invariant coordinates' features against plain autograd (both paths, scaled and unscaled) and for
exact independence of those coordinates.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

import sysid
from sysid.errors import ModelError
from sysid.identifiers.delan.net import LagrangianNet
from sysid.robot import invariant_coordinates

# the expected cyclic coordinates, computed by hand from the URDFs: vertical base joints, the cart's rail, and
# the reacher's base joint about a horizontal axis (a vertical plane: gravity acts through q_1)
EXPECTED = {"ur5": (0,), "panda": (0,), "cartpole": (0,), "asr_twodof": (0,), "reacher": (),
            "double_pendulum": ()}


def _states(robot, rng, N=5):
    lo, hi = robot.bounded_position_limits()
    q = rng.uniform(np.maximum(lo, -3), np.minimum(hi, 3), size=(N, robot.nq))
    return q, rng.normal(size=(N, robot.nv)), rng.normal(size=(N, robot.nv))


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_invariant_coordinates_are_cyclic_in_the_dynamics(name):
    robot = sysid.load_robot(name)
    named = invariant_coordinates(robot)
    assert named == EXPECTED[name]
    rng = np.random.default_rng(3)
    q, qd, qdd = _states(robot, rng)
    tau, H = robot.inverse_dynamics(q, qd, qdd), robot.mass_matrix(q)
    scale_tau, scale_H = np.abs(tau).max(), np.abs(H).max()
    for k in range(robot.nv):
        shifted = q.copy()
        shifted[:, k] += rng.uniform(0.3, 2.0, size=len(q))
        d_tau = np.abs(robot.inverse_dynamics(shifted, qd, qdd) - tau).max() / scale_tau
        d_H = np.abs(robot.mass_matrix(shifted) - H).max() / scale_H
        if k in named:
            assert d_tau < 1e-10 and d_H < 1e-10, (name, k, d_tau, d_H)
        else:
            assert max(d_tau, d_H) > 1e-4, (name, k, d_tau, d_H)


def test_tx40_base_joint_is_cyclic(reference_data):
    robot = sysid.load_robot(reference_data / "real" / "staubli_tx40" / "tx40_mdh_modified.urdf")
    assert invariant_coordinates(robot) == (0,)
    rng = np.random.default_rng(0)
    q, qd, qdd = _states(robot, rng)
    shifted = q + np.eye(robot.nv)[0] * 1.3
    tau = robot.inverse_dynamics(q, qd, qdd)
    assert np.abs(robot.inverse_dynamics(shifted, qd, qdd) - tau).max() < 1e-10 * np.abs(tau).max()


def test_gravity_direction_decides():
    """The UR5's base joint is cyclic under vertical gravity, not when gravity is horizontal."""
    robot = sysid.load_robot("ur5")
    robot.model.gravity.linear = np.array([9.81, 0.0, 0.0])
    assert invariant_coordinates(robot) == ()
    robot.model.gravity.linear = np.zeros(3)
    assert invariant_coordinates(robot) == (0,)
    assert invariant_coordinates(sysid.load_robot("cartpole"), prismatic=False) == ()


def _reference_tau(net, q, qd, qdd, s=None, sg=None):
    """``tau`` by plain autograd through ``net.inputs`` and the layers (``create_graph``)."""
    n, k = net.n, net.n * net.n
    h = net.inputs(q)
    for lin in net.layers:
        h = torch.tanh(lin(h))
    y = net.head(h)
    zL = y[:, :k]
    L = torch.where(net.diag_mask, torch.nn.functional.softplus(zL) + net.diag_offset, zL * net.lower_mask)
    L = L.view(-1, n, n)
    g = torch.autograd.grad(y[:, k].sum(), q, create_graph=True)[0] if net.potential else y[:, k:]
    if s is not None:
        L, g = s[:, None] * L, sg * g
    H = L @ L.transpose(1, 2)
    dH = torch.stack([torch.autograd.grad(H[:, i, j].sum(), q, create_graph=True)[0]
                      for i in range(n) for j in range(n)], 1).view(-1, n, n, n)    # (N, i, j, k)
    c = torch.einsum("bijk,bk,bj->bi", dH, qd, qd) - 0.5 * torch.einsum("bjlk,bj,bl->bk", dH, qd, qd)
    return torch.einsum("bij,bj->bi", H, qdd) + c + g


def _net(n, revolute, invariant, potential=False):
    torch.manual_seed(1)
    net = LagrangianNet(n, revolute, hidden=(16, 12), potential=potential, invariant=invariant).double()
    net.q_mean.fill_(0.3)
    net.q_std.fill_(0.7)
    with torch.no_grad():
        for p in net.parameters():
            p.add_(0.05 * torch.randn_like(p))
    return net


CASES = [(2, [True, True], (0,)), (2, [False, True], (0,)), (6, [True] * 6, (0,)),
         (7, [True] * 7, (0, 3)), (6, [False, True, True, False, True, True], (0,))]


@pytest.mark.parametrize("n,revolute,invariant", CASES)
@pytest.mark.parametrize("method", ["jacobian", "tangent"])
@pytest.mark.parametrize("potential", [False, True])
def test_network_without_invariant_features_matches_autograd(n, revolute, invariant, method, potential):
    net = _net(n, revolute, invariant, potential)
    assert net.layers[0].in_features == sum(1 + bool(r) for k, r in enumerate(revolute) if k not in invariant)
    gen = torch.Generator().manual_seed(5)
    q0, qd, qdd, w = (torch.randn(9, n, generator=gen, dtype=torch.float64) for _ in range(4))
    params = list(net.parameters())
    grads = []
    for fn in (lambda q: net(q, qd, qdd, method=method)["tau"], lambda q: _reference_tau(net, q, qd, qdd)):
        q = q0.clone().requires_grad_(True)
        tau = fn(q)
        grads.append((tau.detach(), *torch.autograd.grad((tau * w).sum() + (tau ** 2).sum(), [q, *params])))
    for a, b in zip(*grads):
        assert float((a - b).abs().max() / b.abs().max().clamp_min(1e-30)) < 1e-10
    # c and the forward model agree across the paths; everything is independent of the removed coordinates
    out = net(q0, qd, qdd, tau_in=w, method=method)
    other = net(q0, qd, qdd, tau_in=w, method="tangent" if method == "jacobian" else "jacobian")
    shifted = q0.clone()
    shifted[:, list(invariant)] += 1.7
    moved = net(shifted, qd, qdd, tau_in=w, method=method)
    for key in ("L", "g", "c", "tau", "qdd_fwd"):
        assert torch.allclose(out[key], other[key], rtol=1e-11, atol=1e-12), key
        assert torch.allclose(out[key], moved[key], rtol=1e-12, atol=1e-13), key
    assert float(out["dL"][list(invariant)].detach().abs().max()) == 0.0
    # a coordinate that is kept does move the terms
    kept = next(k for k in range(n) if k not in invariant)
    shifted = q0.clone()
    shifted[:, kept] += 1.7
    assert not torch.allclose(out["tau"], net(shifted, qd, qdd, method=method)["tau"])


@pytest.mark.parametrize("n,revolute,invariant", [(2, [True, True], (0,)), (6, [True] * 6, (0,)),
                                                  (7, [True, False, True, True, True, True, True], (0,))])
def test_scaled_network_without_invariant_features_matches_autograd(n, revolute, invariant):
    net = _net(n, revolute, invariant)
    gen = torch.Generator().manual_seed(6)
    q0, qd, qdd, w = (torch.randn(9, n, generator=gen, dtype=torch.float64) for _ in range(4))
    raw_s = torch.rand(n, dtype=torch.float64, requires_grad=True)
    raw_g = torch.rand(n, dtype=torch.float64, requires_grad=True)
    params = [raw_s, raw_g, *net.parameters()]
    grads = []
    for fn in (lambda q, s, sg: net(q, qd, qdd, method="tangent", row_scale=s, g_scale=sg)["tau"],
               lambda q, s, sg: _reference_tau(net, q, qd, qdd, s, sg)):
        q = q0.clone().requires_grad_(True)
        tau = fn(q, 0.1 + 2 * raw_s, 0.5 + raw_g)
        grads.append((tau.detach(), *torch.autograd.grad((tau * w).sum() + (tau ** 2).sum(), [q, *params])))
    for a, b in zip(*grads):
        assert float((a - b).abs().max() / b.abs().max().clamp_min(1e-30)) < 1e-10


def test_no_invariant_is_the_former_network():
    """``invariant=()`` builds the same layers and the same features as before the option."""
    a = LagrangianNet(3, [True, False, True])
    torch.manual_seed(0)
    q = torch.randn(4, 3)
    assert a.layers[0].in_features == 5 and a.invariant == ()
    assert torch.equal(a.inputs(q), torch.cat([torch.cos(q[:, :1]), q[:, 1:2], torch.cos(q[:, 2:]),
                                                torch.sin(q[:, [0, 2]])], 1))


def test_bad_invariant_values():
    with pytest.raises(ValueError, match="out of range"):
        LagrangianNet(2, [True, True], invariant=(2,))
    with pytest.raises(ValueError, match="every coordinate"):
        LagrangianNet(2, [True, True], invariant=(0, 1))
    robot = sysid.load_robot("ur5")
    from sysid.identifiers.registry import make_identifier
    for value, match in (([1], "not cyclic"), ("yes", "invariant must be")):
        with pytest.raises(ModelError, match=match):
            make_identifier("delan", robot, invariant=value).build_model()
        with pytest.raises(ModelError, match=match):
            make_identifier("ffnn", robot, invariant=value).build_model()


@pytest.mark.parametrize("name", ["delan", "ffnn"])
def test_identifiers_fit_save_and_load_with_the_option(tmp_path, name):
    from sysid.data import generate_excitation
    from sysid.identifiers.base import load_model
    from sysid.identifiers.registry import make_identifier

    robot = sysid.load_robot("ur5")
    data = generate_excitation(robot, count=1, duration=2.0, rate=50.0, seed=0)
    widths = {"delan": (10, 12), "ffnn": (5 + 12, 6 + 12)}[name]         # (cos, sin) of 5 or 6; or q, qd, qdd
    for value, width in zip(("auto", False), widths):
        model = make_identifier(name, robot, invariant=value, epochs=2, seed=0).fit(data)
        module = model.module.net if name == "delan" else model.module.mlp
        first = module.layers[0] if name == "delan" else module[0]
        assert first.in_features == width
        pred = model.predict(data.q, data.qd, data.qdd).tau
        q = data.q.copy()
        q[:, 0] += 0.9
        moved = model.predict(q, data.qd, data.qdd).tau
        assert np.allclose(pred, moved, rtol=0, atol=1e-5 * np.abs(pred).max()) == (value == "auto")
        model.save(tmp_path / f"{name}-{value}")
        again = load_model(tmp_path / f"{name}-{value}")
        assert np.array_equal(again.predict(data.q, data.qd, data.qdd).tau, pred)


@pytest.mark.parametrize("name", ["delan", "ffnn"])
def test_a_model_saved_before_the_option_loads_as_before(tmp_path, name):
    """A ``config.json`` without ``invariant`` (written before the option) rebuilds the network with every input."""
    import json

    from sysid.data import generate_excitation
    from sysid.identifiers.base import load_model
    from sysid.identifiers.registry import make_identifier

    robot = sysid.load_robot("ur5")
    data = generate_excitation(robot, count=1, duration=2.0, rate=50.0, seed=0)
    model = make_identifier(name, robot, invariant=False, epochs=1, seed=0).fit(data)
    assert model.config["invariant"] == []
    model.save(tmp_path / "m")
    path = tmp_path / "m" / "config.json"
    text = json.loads(path.read_text())
    cfg = text.get("config", text)
    assert "invariant" in cfg
    del cfg["invariant"]
    path.write_text(json.dumps(text))
    again = load_model(tmp_path / "m")
    assert np.array_equal(again.predict(data.q, data.qd, data.qdd).tau, model.predict(data.q, data.qd, data.qdd).tau)
