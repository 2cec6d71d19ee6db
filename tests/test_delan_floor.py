"""DeLaN's inertia floor: ``H = S (L~ L~^T + eps I) S`` keeps ``lambda_min(H) >= eps min s^2`` on every state.

A network whose ``L~`` has its diagonal at ``diag_offset`` and a large off-diagonal entry is nearly singular
(``lambda_min(L L^T)`` ~ 1e-18, below float64 rounding of an ``H`` of norm 1e6); the floor bounds it away from
zero, and every quantity the model reports (torque, forward dynamics, energy, the training loss' terms) is that
of the same floored ``H``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

import sysid
from sysid.errors import ModelError, ShapeError
from sysid.identifiers import DeLaN, load_model
from sysid.identifiers.delan.model import DeLaNModel


@pytest.fixture(scope="module")
def ur5() -> sysid.Robot:
    return sysid.load_robot("ur5")


def near_singular(robot, **config) -> DeLaNModel:
    """An untrained float64 DeLaN whose ``L~`` is ``diag_offset`` on the diagonal and 1e3 below it."""
    torch.manual_seed(0)
    model = DeLaNModel(robot, {"dtype": "float64", **config})
    net = model.module.net
    n = robot.nv
    with torch.no_grad():
        net.head.weight.zero_()
        bias = net.head.bias
        bias[: n * n] = 0.0
        bias[: n * n][net.diag_mask] = -40.0                 # softplus(-40) ~ 4e-18: L_ii = diag_offset
        bias[: n * n][net.lower_mask.bool()] = 1e3
        if model.module.scaled:
            model.module.log_h.copy_(torch.linspace(-2.0, 0.5, n, dtype=torch.float64))
    return model


def states(robot, N=50, seed=0):
    rng = np.random.default_rng(seed)
    return (rng.uniform(-2, 2, (N, robot.nv)) for _ in range(3))


@pytest.mark.parametrize("scale", [False, True])
def test_floor_bounds_the_smallest_eigenvalue(ur5, scale):
    q, qd, qdd = states(ur5)
    bare = near_singular(ur5, inertia_floor=0.0, scale=scale)
    assert np.linalg.eigvalsh(bare.mass_matrix(q))[:, 0].min() < 1e-9      # numerically singular without it
    eps = 1e-6
    model = near_singular(ur5, inertia_floor=eps, scale=scale)
    s2 = np.exp(2 * model.module.log_h.detach().numpy()) if scale else np.ones(ur5.nv)
    np.testing.assert_allclose(model.floor_diagonal(), eps * s2, rtol=1e-12)
    H = model.mass_matrix(q)
    assert np.linalg.eigvalsh(H)[:, 0].min() >= 0.999 * eps * s2.min()
    # the torque is that of the floored H; the forward model inverts it
    pred = model.predict(q, qd, qdd).tau
    rigid = np.einsum("nij,nj->ni", H, qdd) + model.coriolis(q, qd) + model.gravity(q)
    np.testing.assert_allclose(pred, rigid, rtol=1e-9, atol=1e-9 * np.abs(pred).max())
    u = model.predict(q, qd, qdd).u
    np.testing.assert_allclose(model.forward_dynamics(q, qd, u), qdd, rtol=1e-6, atol=1e-6)


def test_floor_in_the_training_terms(reacher):
    """``terms``: ``tau``, ``power`` and ``qdd_fwd`` of ``L L^T + eps I``, against the dense formulas."""
    model = near_singular(reacher, inertia_floor=1e-4, potential=True)
    m = model.module
    q, qd, qdd = (torch.as_tensor(x) for x in states(reacher, 20))
    tau_in = torch.randn(20, 2, dtype=torch.float64)
    with torch.no_grad():
        out = m.terms(q, qd, qdd, tau_in=tau_in, power=True)
        bare = m.net(q, qd, qdd, tau_in=tau_in, power=True)
    np.testing.assert_allclose(out["tau"], bare["tau"] + 1e-4 * qdd, rtol=1e-12)
    np.testing.assert_allclose(out["power"], (qd * out["tau"]).sum(-1), rtol=1e-10)
    H = out["L"] @ out["L"].transpose(1, 2) + 1e-4 * torch.eye(2, dtype=torch.float64)
    ref = torch.linalg.solve(H, tau_in - out["c"] - out["g"])
    np.testing.assert_allclose(out["qdd_fwd"], ref, rtol=1e-8, atol=1e-10)
    energy = model.energy(q.numpy(), qd.numpy())
    kinetic = 0.5 * np.einsum("ni,nij,nj->n", qd.numpy(), H.numpy(), qd.numpy())
    np.testing.assert_allclose(energy, kinetic + out["V"].detach().numpy(), rtol=1e-10)


def test_default_floor_and_a_model_saved_before_the_option(reacher, tmp_path):
    from test_delan import reacher_data
    model = DeLaN(reacher, epochs=1, dtype="float64").fit(reacher_data(reacher, 200, np.random.default_rng(0)))
    assert model.config["inertia_floor"] == 1e-6
    np.testing.assert_array_equal(model.floor_diagonal(), np.full(2, 1e-6))
    path = model.save(tmp_path / "m")
    cfg_path = path / "config.json"
    cfg = json.loads(cfg_path.read_text())
    cfg_key = "config" if "config" in cfg else None
    (cfg[cfg_key] if cfg_key else cfg).pop("inertia_floor")
    cfg_path.write_text(json.dumps(cfg))
    old = load_model(path)                      # trained as H = L L^T: loads that way
    np.testing.assert_array_equal(old.floor_diagonal(), np.zeros(2))
    q, qd, qdd = states(reacher, 10)
    diff = model.predict(q, qd, qdd).tau - old.predict(q, qd, qdd).tau
    np.testing.assert_allclose(diff, 1e-6 * qdd, rtol=1e-6, atol=1e-13)
    # H = L L^T without the floor: the forward model solves with L itself and inverts the inverse model
    u = old.predict(q, qd, qdd).u
    np.testing.assert_allclose(old.forward_dynamics(q, qd, u), qdd, rtol=1e-8, atol=1e-8)


@pytest.mark.parametrize("bad", [-1e-6, float("nan"), float("inf"), "small", True])
def test_bad_floor_is_one_line(reacher, bad):
    with pytest.raises(ModelError, match="inertia_floor") as info:
        DeLaN(reacher, inertia_floor=bad)
    assert "\n" not in str(info.value)


def test_spd_solve_values_and_gradients():
    """One factorization, its own backward: against ``torch.linalg.solve`` and by gradcheck (float64)."""
    from sysid.identifiers.delan.net import spd_solve
    torch.manual_seed(0)
    N, n = 6, 4
    L = (torch.randn(N, n, n, dtype=torch.float64).tril() + 2 * torch.eye(n, dtype=torch.float64)).requires_grad_()
    A = torch.randn(n, n, dtype=torch.float64)
    C = (0.1 * A @ A.T + 1e-3 * torch.eye(n, dtype=torch.float64)).requires_grad_()
    rhs = torch.randn(N, n, dtype=torch.float64, requires_grad=True)
    x = spd_solve(L, C, rhs)
    ref = torch.linalg.solve(L @ L.transpose(1, 2) + C, rhs)
    np.testing.assert_allclose(x.detach(), ref.detach(), rtol=1e-12)
    w = torch.randn(N, n, dtype=torch.float64)
    got = torch.autograd.grad((x * w).sum(), (L, C, rhs))
    want = torch.autograd.grad((ref * w).sum(), (L, C, rhs))
    for g, r in zip(got, want):
        np.testing.assert_allclose(g, r, rtol=1e-10, atol=1e-12)
    sym = lambda L, C, b: spd_solve(L.tril(), 0.5 * (C + C.T), b)               # noqa: E731 (inputs kept valid)
    assert torch.autograd.gradcheck(sym, (L, C, rhs))


def test_a_scaled_delan_without_a_prior_gets_the_larger_floor(ur5, reacher):
    """``SCALED_FLOOR`` for a scaled network without a prior.

    The unscaled reacher, a floor given by the caller and a prior keep the small default.
    """
    from sysid.data import generate_excitation
    from sysid.identifiers.delan import SCALED_FLOOR

    data = generate_excitation(ur5, count=1, duration=2.0, rate=40.0, seed=0)
    model = DeLaN(ur5, epochs=1, seed=0).fit(data)
    assert model.config["scale"] is True and model.config["inertia_floor"] == SCALED_FLOOR == 0.1
    np.testing.assert_allclose(model.floor_diagonal(), SCALED_FLOOR * np.exp(2 * model.module.log_h.detach().numpy()),
                               rtol=1e-6)
    assert DeLaN(ur5, epochs=1, seed=0, inertia_floor=1e-6).fit(data).config["inertia_floor"] == 1e-6
    prior = DeLaN(ur5, epochs=1, seed=0, scale=True, prior="urdf", prior_weight=1.0).fit(data)  # residual 0: forced
    assert prior.config["scale"] is True and prior.config["inertia_floor"] == 1e-6
    small = generate_excitation(reacher, count=1, duration=2.0, rate=40.0, seed=0)
    model = DeLaN(reacher, epochs=1, seed=0).fit(small)
    assert model.config["scale"] is False and model.config["inertia_floor"] == 1e-6


@pytest.mark.parametrize("scale", [False, True])
def test_forward_dynamics_of_a_nearly_singular_float32_model(ur5, scale):
    """A float32 network with ``lambda_min(H) / lambda_max(H)`` ~1e-14: the forward model is solved in float64.

    (A trained 7-joint DeLaN's float32 Cholesky factorization of ``L L^T + eps S^2`` failed, "not
    positive-definite", on such states.) ``H qdd + tau(q, qd, 0) = B u`` must then hold to float64 rounding of the
    model's own ``H`` (``mass_matrix``, formed in float64) and bias; a float32 solve leaves a residual ~1e-8 of
    ``|B u|``, 1e4 times this test's bound.
    """
    model = near_singular(ur5, inertia_floor=1e-6, scale=scale, dtype="float32")
    q, qd, qdd = states(ur5, 40)
    H = model.mass_matrix(q)
    eig = np.linalg.eigvalsh(H)
    assert (eig[:, 0] / eig[:, -1]).max() < 1e-12                           # beyond float32's reach
    u = model.predict(q, qd, qdd).u
    qdd_fwd = model.forward_dynamics(q, qd, u)
    assert np.isfinite(qdd_fwd).all()
    bias = model.predict(q, qd, np.zeros_like(qd)).tau
    residual = np.einsum("nij,nj->ni", H, qdd_fwd) + bias - u @ ur5.actuation.T
    assert np.abs(residual).max() <= 1e-12 * np.abs(u).max()
    with pytest.raises(ShapeError, match="u must have shape"):
        model.forward_dynamics(q, qd, u[:, :3])
