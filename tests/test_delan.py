"""DeLaN: analytic derivatives, positive definiteness, training on known robots, underactuated modes, I/O."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import random_states

from sysid.data.dataset import Dataset, Trajectory
from sysid.errors import ModelError, ShapeError
from sysid.identifiers.base import NotAvailable, load_model
from sysid.identifiers.delan import DELAN_DEFAULTS, MODES, DeLaN, DeLaNModel
from sysid.identifiers.delan.identifier import _loss_fn
from sysid.identifiers.delan.model import _build_module
from sysid.identifiers.delan.net import ACTIVATIONS, LagrangianNet

SMOOTH = ["tanh", "softplus", "elu", "sin"]


def _dataset(robot, trajectories):
    return Dataset.from_trajectories(trajectories, robot, generator="test")


def _traj(kind, q, qd, qdd, tau, u):
    return Trajectory(kind=kind, t=np.arange(len(q)) * 0.01, q=q, qd=qd, qdd=qdd, tau=tau, u=u)


def reacher_data(robot, n, rng, parts=2):
    """Random states with exact torques ``tau = robot.inverse_dynamics`` (fully actuated: ``u = tau``)."""
    q, qd, qdd = random_states(robot, n, rng, 3.0)
    tau = robot.inverse_dynamics(q, qd, qdd)
    idx = np.array_split(np.arange(n), parts)
    return _dataset(robot, [_traj("r", q[i], qd[i], qdd[i], tau[i], tau[i]) for i in idx])


def cartpole_data(robot, n, rng, parts=2):
    """Random states and inputs; ``qdd = forward_dynamics(q, qd, B u)``, ``tau = B u``."""
    q, qd = random_states(robot, n, rng, 3.0, accelerations=False)
    u = rng.normal(scale=2.0, size=(n, robot.nu))
    tau = u @ robot.actuation.T
    qdd = robot.forward_dynamics(q, qd, tau)
    idx = np.array_split(np.arange(n), parts)
    return _dataset(robot, [_traj("c", q[i], qd[i], qdd[i], tau[i], u[i]) for i in idx])


# ---------------------------------------------------------------------- analytic derivatives
def _net(activation, potential, seed=0):
    torch.manual_seed(seed)
    net = LagrangianNet(3, [True, False, True], hidden=(16, 16), activation=activation,
                        potential=potential).double()
    net.q_mean.fill_(0.3)
    net.q_std.fill_(0.7)
    return net


def _rel(a, b):
    a, b = a.detach(), b.detach()
    return float((a - b).abs().max() / b.abs().max().clamp_min(1e-30))


@pytest.mark.parametrize("activation", SMOOTH)
@pytest.mark.parametrize("potential", [False, True])
def test_analytic_derivatives_match_autograd(activation, potential):
    net = _net(activation, potential)
    g = torch.Generator().manual_seed(1)
    q = torch.randn(6, 3, generator=g, dtype=torch.float64, requires_grad=True)
    qd, qdd, tau_in = (torch.randn(6, 3, generator=g, dtype=torch.float64) for _ in range(3))
    out = net(q, qd, qdd, tau_in=tau_in, power=True)
    L, n = out["L"], 3
    H = L @ L.transpose(1, 2)
    # dL/dq by autograd, derivative index first like the net's
    dL = torch.stack([torch.autograd.grad(L[:, i, j].sum(), q, retain_graph=True)[0]
                      for i in range(n) for j in range(n)], 1).view(6, n, n, n).permute(3, 0, 1, 2)
    assert _rel(out["dL"], dL) < 1e-10
    # Euler-Lagrange terms from autograd: c = Hdot qd - dT/dq
    T = 0.5 * torch.einsum("bi,bij,bj->b", qd, H, qd)
    dTdq = torch.autograd.grad(T.sum(), q, retain_graph=True)[0]
    dH = torch.stack([torch.autograd.grad(H[:, i, j].sum(), q, retain_graph=True)[0]
                      for i in range(n) for j in range(n)], 1).view(6, n, n, n)
    c = torch.einsum("bijk,bk,bj->bi", dH, qd, qd) - dTdq
    assert _rel(out["c"], c) < 1e-10
    tau = torch.einsum("bij,bj->bi", H, qdd) + c + out["g"]
    assert _rel(out["tau"], tau) < 1e-10
    # dE/dt = qd^T (H qdd + 1/2 Hdot qd + g) equals qd^T tau
    assert _rel(out["power"], (qd * tau).sum(-1)) < 1e-10
    # forward model inverts the inverse model
    back = torch.einsum("bij,bj->bi", H, out["qdd_fwd"]) + c + out["g"]
    assert _rel(back, tau_in) < 1e-10
    if potential:
        assert _rel(out["g"], torch.autograd.grad(out["V"].sum(), q)[0]) < 1e-10


def test_analytic_derivatives_match_finite_differences():
    net = _net("tanh", True)
    g = torch.Generator().manual_seed(2)
    q, qd = (torch.randn(4, 3, generator=g, dtype=torch.float64) for _ in range(2))
    eps = 1e-6
    with torch.no_grad():
        out = net(q, qd)
        for k in range(3):
            e = torch.zeros(3, dtype=torch.float64)
            e[k] = eps
            fd = (net.lower(q + e)["L"] - net.lower(q - e)["L"]) / (2 * eps)
            assert _rel(out["dL"][k], fd) < 1e-7
            fdV = (net.lower(q + e)["V"] - net.lower(q - e)["V"]) / (2 * eps)
            assert _rel(out["g"][:, k], fdV) < 1e-7
        # Hdot along the motion: (H(q + eps qd) - H(q - eps qd)) / 2 eps
        H = lambda x: net.lower(x)["L"] @ net.lower(x)["L"].transpose(1, 2)  # noqa: E731
        Hdot_fd = (H(q + eps * qd) - H(q - eps * qd)) / (2 * eps)
        Ldot = (out["dL"] * qd.T[:, :, None, None]).sum(0)
        Hdot = Ldot @ out["L"].transpose(1, 2) + out["L"] @ Ldot.transpose(1, 2)
        assert _rel(Hdot, Hdot_fd) < 1e-7


def test_relu_is_available_but_has_zero_curvature():
    assert set(SMOOTH) | {"relu"} == set(ACTIVATIONS)
    _, d = ACTIVATIONS["relu"](torch.tensor([-1.0, 2.0]))
    assert d.tolist() == [0.0, 1.0]


# ---------------------------------------------------------------------- positive definiteness
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("activation", sorted(ACTIVATIONS))
def test_mass_matrix_positive_definite(cartpole, rng, mode, activation):
    model = DeLaNModel(cartpole, {**DELAN_DEFAULTS, "mode": mode, "activation": activation, "dtype": "float64",
                                  "diag_bias": -5.0})
    q, _, _ = random_states(cartpole, 200, rng, 3.0)
    q[:, 1] = rng.uniform(-10, 10, size=200)
    H = model.mass_matrix(q)
    assert H.shape == (200, 2, 2)
    assert np.allclose(H, H.transpose(0, 2, 1))
    assert np.linalg.eigvalsh(H).min() > 0


# ---------------------------------------------------------------------- training on a known robot
def test_learns_reacher_dynamics(reacher):
    rng = np.random.default_rng(0)
    train, test = reacher_data(reacher, 1000, rng), reacher_data(reacher, 300, rng)
    ident = DeLaN(reacher, epochs=80, batch_size=100, dtype="float32", seed=0)
    untrained = DeLaN(reacher, dtype="float32").build_model()
    model = ident.fit(train)
    p0 = untrained.predict(test.q, test.qd, test.qdd)
    p = model.predict(test.q, test.qd, test.qdd)
    err0 = ((p0.tau - test.tau) ** 2).sum(1).mean()
    err = ((p.tau - test.tau) ** 2).sum(1).mean()
    assert p.u.shape == (300, 2) and np.allclose(p.u, p.tau)
    assert err < 1e-2 * err0, (err, err0)
    # its physics is the robot's: gravity and inertia close to Pinocchio's
    g_err = np.abs(model.gravity(test.q) - reacher.gravity(test.q)).max()
    assert g_err < 0.2 * np.abs(reacher.gravity(test.q)).max()
    H, H_true = model.mass_matrix(test.q), reacher.mass_matrix(test.q)
    assert np.abs(H - H_true).max() < 0.1 * np.abs(H_true).max()


def test_fully_actuated_modes_reduce_to_inverse_model(reacher):
    for mode in MODES:
        assert _build_module(reacher, {**DELAN_DEFAULTS, "mode": mode}).mode == "free"


def test_forward_and_inverse_models_agree(reacher, rng):
    model = DeLaNModel(reacher, {**DELAN_DEFAULTS, "dtype": "float64"})
    q, qd, qdd = random_states(reacher, 50, rng, 3.0)
    pred = model.predict(q, qd, qdd)
    assert np.allclose(model.forward_dynamics(q, qd, pred.u), qdd, rtol=1e-9, atol=1e-9)
    H = model.mass_matrix(q)
    tau = np.einsum("bij,bj->bi", H, qdd) + model.coriolis(q, qd) + model.gravity(q)
    assert np.allclose(tau, pred.tau, rtol=1e-10, atol=1e-10)
    assert not model.has("energy")
    with pytest.raises(NotAvailable):
        model.energy(q, qd)


# ---------------------------------------------------------------------- underactuated modes
@pytest.fixture(scope="module")
def cart_sets(cartpole):
    rng = np.random.default_rng(5)
    return cartpole_data(cartpole, 600, rng), cartpole_data(cartpole, 300, rng)


@pytest.mark.parametrize("mode", MODES)
def test_underactuated_modes_train_on_cartpole(cartpole, cart_sets, mode):
    train, test = cart_sets
    model = DeLaN(cartpole, mode=mode, epochs=25, batch_size=60, dtype="float32").fit(train)
    hist = model.train_result.history
    assert hist[-1]["loss"] < 0.5 * hist[0]["loss"]
    if mode == "principled":
        assert {"inverse", "forward", "energy"} <= set(hist[0])
    pred = model.predict(test.q, test.qd, test.qdd)
    assert pred.u.shape == (300, 1) and pred.tau.shape == (300, 2)
    if mode == "free":
        assert np.any(pred.tau[:, 1] != 0)  # the net itself has to learn the passive zero
    else:
        assert np.all(pred.tau[:, 1] == 0)
    assert np.array_equal(pred.u[:, 0], pred.tau[:, 0])
    H = model.mass_matrix(test.q)
    assert np.linalg.eigvalsh(H).min() > 0
    assert model.forward_dynamics(test.q, test.qd, test.u).shape == (300, 2)


def test_principled_mode_learns_forward_model(cartpole, cart_sets):
    train, test = cart_sets
    model = DeLaN(cartpole, mode="principled", epochs=60, batch_size=60, dtype="float32").fit(train)
    qdd = model.forward_dynamics(test.q, test.qd, test.u)
    rel = ((qdd - test.qdd) ** 2).mean() / (test.qdd ** 2).mean()
    assert rel < 0.3


def test_energy_loss_reaches_the_gradient(cartpole, rng):
    torch.manual_seed(0)
    module = _build_module(cartpole, {**DELAN_DEFAULTS, "mode": "principled"}).double()
    q, qd = random_states(cartpole, 64, rng, 3.0, accelerations=False)
    u = rng.normal(scale=2.0, size=(64, cartpole.nu))
    b = {"q": q, "qd": qd, "u": u, "qdd": rng.normal(size=(64, 2)), "tau": u @ cartpole.actuation.T}
    b = {k: torch.tensor(v) for k, v in b.items()}
    loss, parts = _loss_fn(0.0, 0.0, 1.0)(module, b)
    assert set(parts) == {"energy"} and float(loss.detach()) > 0
    loss.backward()
    grads = [p.grad for p in module.parameters()]
    assert all(g is not None for g in grads)
    assert sum(float(g.abs().sum()) for g in grads) > 0
    assert float(module.net.layers[0].weight.grad.abs().sum()) > 0


# ---------------------------------------------------------------------- determinism, persistence, errors
def test_same_seed_same_weights(reacher, rng):
    data = reacher_data(reacher, 300, rng)
    a = DeLaN(reacher, epochs=3, batch_size=64, seed=7).fit(data)
    b = DeLaN(reacher, epochs=3, batch_size=64, seed=7).fit(data)
    c = DeLaN(reacher, epochs=3, batch_size=64, seed=8).fit(data)
    sa, sb, sc = a.module.state_dict(), b.module.state_dict(), c.module.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert not all(torch.equal(sa[k], sc[k]) for k in sa)


@pytest.mark.parametrize("potential", [False, True])
def test_save_load_bit_identical(tmp_path, cartpole, cart_sets, potential):
    train, test = cart_sets
    model = DeLaN(cartpole, mode="principled", potential=potential, epochs=2, batch_size=256,
                  label="dl").fit(train)
    model.save(tmp_path / "m")
    assert (tmp_path / "m" / "weights.pt").is_file()
    back = load_model(tmp_path / "m")
    assert isinstance(back, DeLaNModel) and back.name == "dl"
    p, r = model.predict(test.q, test.qd, test.qdd), back.predict(test.q, test.qd, test.qdd)
    assert np.array_equal(p.u, r.u) and np.array_equal(p.tau, r.tau)
    assert np.array_equal(model.mass_matrix(test.q), back.mass_matrix(test.q))
    assert np.array_equal(model.coriolis(test.q, test.qd), back.coriolis(test.q, test.qd))
    assert np.array_equal(model.gravity(test.q), back.gravity(test.q))
    assert np.array_equal(model.forward_dynamics(test.q, test.qd, test.u),
                          back.forward_dynamics(test.q, test.qd, test.u))
    assert back.has("energy") == potential
    if potential:
        assert np.array_equal(model.energy(test.q, test.qd), back.energy(test.q, test.qd))
    # the normalization statistics travel with the weights
    for k in ("net.q_mean", "net.q_std", "tau_scale", "u_scale", "qdd_scale", "power_scale"):
        assert torch.equal(model.module.state_dict()[k], back.module.state_dict()[k])


def test_validation_and_large_predictions(reacher, rng, monkeypatch):
    import sysid.identifiers.delan.model as delan_model

    data = reacher_data(reacher, 400, rng, parts=4)
    model = DeLaN(reacher, epochs=30, batch_size=50, validation=0.25, patience=2).fit(data)
    res = model.train_result
    assert len(res.val_history) == res.epochs_run and 0 <= res.best_epoch < res.epochs_run
    whole = model.predict(data.q, data.qd, data.qdd)
    monkeypatch.setattr(delan_model, "CHUNK", 7)  # chunked evaluation gives the same numbers
    chunked = model.predict(data.q, data.qd, data.qdd)
    assert np.allclose(whole.u, chunked.u, rtol=1e-6, atol=1e-6)
    assert model.mass_matrix(data.q).shape == (400, 2, 2)


def test_bad_input(reacher, cartpole, rng):
    model = DeLaNModel(reacher, {**DELAN_DEFAULTS})
    q, qd, qdd = random_states(reacher, 5, rng, 3.0)
    with pytest.raises(ShapeError):
        model.predict(q[:, :1], qd, qdd)
    with pytest.raises(ShapeError):
        model.predict(q, qd[:4], qdd)
    qdd[0, 0] = np.nan
    with pytest.raises(ShapeError):
        model.predict(q, qd, qdd)
    with pytest.raises(ModelError):
        DeLaN(reacher, widht=3)
    with pytest.raises(ModelError):
        DeLaN(cartpole, mode="magic").fit(cartpole_data(cartpole, 20, rng))
    with pytest.raises(ModelError):
        DeLaNModel(reacher, {**DELAN_DEFAULTS, "activation": "swish"})
    with pytest.raises(ModelError):
        DeLaN(cartpole, w_inverse=0, w_forward=0, w_energy=0).fit(cartpole_data(cartpole, 20, rng))
    with pytest.raises(ModelError):
        DeLaN(reacher, validation=0.5).fit(reacher_data(reacher, 20, rng, parts=1))
    if not torch.cuda.is_available():
        with pytest.raises(ModelError, match="CUDA"):
            DeLaNModel(reacher, {**DELAN_DEFAULTS, "device": "cuda"})


def test_registry_names_build_delan_and_ffnn(cartpole, cart_sets):
    from sysid.identifiers.ffnn import FeedForward
    from sysid.identifiers.registry import IDENTIFIERS, make_identifier

    modes = {"delan": "principled", "delan-free": "free", "delan-zero": "passive_zero",
             "delan-projected": "projected", "delan-principled": "principled"}
    for name, mode in modes.items():
        ident = make_identifier(name, cartpole, epochs=1, seed=0, device=None)
        assert isinstance(ident, DeLaN) and ident.config["label"] == name
        model = ident.fit(cart_sets[0])
        assert model.module.mode == mode and model.name == name
    assert IDENTIFIERS["ffnn"].cls == "FeedForward" and IDENTIFIERS["ffnn"].load() is FeedForward
    ff = make_identifier("ffnn", cartpole, epochs=1, seed=0, device=None).fit(cart_sets[0])
    assert ff.name == "ffnn"


def test_mass_matrix_dot_is_the_time_derivative_of_mass_matrix(reacher):
    """The analytic dH/dt the diagnostics use equals central differences of H along qd (float64)."""
    import numpy as np

    from sysid.data import Dataset, Trajectory
    from sysid.identifiers import make_identifier

    rng = np.random.default_rng(3)
    q, qd, qdd = random_states(reacher, 40, rng, 1.0)
    tau = reacher.inverse_dynamics(q, qd, qdd)
    ds = Dataset.from_trajectories([Trajectory("a", np.arange(40) * 0.04, q, qd, qdd, tau, tau)], reacher)
    model = make_identifier("delan", reacher, epochs=2, dtype="float64").fit(ds)
    eps = 1e-6
    fd = (model.mass_matrix(q + eps * qd) - model.mass_matrix(q - eps * qd)) / (2 * eps)
    np.testing.assert_allclose(model.mass_matrix_dot(q, qd), fd, atol=1e-7)


def test_misspelt_option_is_an_error(reacher):
    import pytest

    from sysid.errors import ModelError
    from sysid.identifiers import make_identifier

    with pytest.raises(ModelError, match="epoch"):
        make_identifier("delan", reacher, epoch=5)
    assert "epochs" not in make_identifier("lr", reacher, epochs=5).config  # shared option, dropped for lr


def test_quantities_of_no_sample(reacher):
    """Every quantity of zero states is an empty array of the right shape (no special case fails)."""
    model = DeLaNModel(reacher, {"potential": True})
    z = np.zeros((0, 2))
    assert model.mass_matrix(z).shape == (0, 2, 2)
    assert model.mass_matrix_dot(z, z).shape == (0, 2, 2)
    assert model.coriolis(z, z).shape == model.gravity(z).shape == (0, 2)
    assert model.energy(z, z).shape == (0,)
    assert model.predict(z, z, z).tau.shape == model.forward_dynamics(z, z, z).shape == (0, 2)
