"""The feed-forward baseline: trains, predicts u (and tau when fully actuated), says what it lacks, I/O."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import random_states
from torch import nn

from sysid.data.dataset import Dataset, Trajectory
from sysid.errors import ModelError, ShapeError
from sysid.identifiers.base import NotAvailable, load_model
from sysid.identifiers.ffnn import FFNN_DEFAULTS, FeedForward, FeedForwardModel

#: the feed-forward net's defaults before the study of ``benchmarks/results/ffnn_baseline.md``.
OLD_DEFAULTS = {"activation": "relu", "batch_size": 512}


def _data(robot, n, rng, underactuated=False):
    """Two trajectories of random states; exact ``tau`` (reacher) or ``qdd`` from random ``u`` (cartpole)."""
    q, qd = random_states(robot, n, rng, 3.0, accelerations=False)
    if underactuated:
        u = rng.normal(scale=2.0, size=(n, robot.nu))
        tau = u @ robot.actuation.T
        qdd = robot.forward_dynamics(q, qd, tau)
    else:
        qdd = rng.normal(size=(n, robot.nv))
        tau = u = robot.inverse_dynamics(q, qd, qdd)
    parts = np.array_split(np.arange(n), 2)
    return Dataset.from_trajectories([Trajectory("x", np.arange(len(i)) * 0.01, q[i], qd[i], qdd[i], tau[i], u[i])
                                      for i in parts], robot)


def reacher_data(robot, n, rng):
    return _data(robot, n, rng)


def cartpole_data(robot, n, rng):
    return _data(robot, n, rng, underactuated=True)


def test_learns_reacher_inverse_dynamics(reacher):
    rng = np.random.default_rng(0)
    train, test = reacher_data(reacher, 1000, rng), reacher_data(reacher, 300, rng)
    model = FeedForward(reacher, epochs=60, batch_size=100).fit(train)
    hist = model.train_result.history
    assert hist[-1]["loss"] < 0.1 * hist[0]["loss"]
    p = model.predict(test.q, test.qd, test.qdd)
    assert p.u.shape == (300, 2) and np.array_equal(p.tau, p.u @ reacher.actuation.T)
    err = ((p.u - test.u) ** 2).sum(1).mean()
    assert err < 0.2 * ((test.u - test.u.mean(0)) ** 2).sum(1).mean()
    assert model.has("tau") and not model.has("mass_matrix")
    for call in (lambda: model.mass_matrix(test.q), lambda: model.gravity(test.q),
                 lambda: model.coriolis(test.q, test.qd), lambda: model.energy(test.q, test.qd),
                 lambda: model.forward_dynamics(test.q, test.qd, test.u)):
        with pytest.raises(NotAvailable):
            call()


def test_underactuated_gives_only_u(cartpole):
    rng = np.random.default_rng(1)
    data = cartpole_data(cartpole, 300, rng)
    model = FeedForward(cartpole, epochs=5, batch_size=64, angle_features=True).fit(data)
    p = model.predict(data.q, data.qd, data.qdd)
    assert p.u.shape == (300, 1) and p.tau is None
    assert not model.has("tau")


def test_same_seed_same_weights_and_save_load(tmp_path, reacher):
    data = reacher_data(reacher, 300, np.random.default_rng(2))
    a = FeedForward(reacher, epochs=3, batch_size=64, seed=5).fit(data)
    b = FeedForward(reacher, epochs=3, batch_size=64, seed=5).fit(data)
    sa, sb = a.module.state_dict(), b.module.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    a.save(tmp_path / "ff")
    back = load_model(tmp_path / "ff")
    assert isinstance(back, FeedForwardModel)
    pa, pb = a.predict(data.q, data.qd, data.qdd), back.predict(data.q, data.qd, data.qdd)
    assert np.array_equal(pa.u, pb.u) and np.array_equal(pa.tau, pb.tau)
    for k in ("x_mean", "x_std", "u_mean", "u_std"):
        assert torch.equal(sa[k], back.module.state_dict()[k])


def test_bad_input(reacher):
    model = FeedForwardModel(reacher, dict(FFNN_DEFAULTS))
    q = np.zeros((4, 2))
    with pytest.raises(ShapeError):
        model.predict(q, q[:3], q)
    with pytest.raises(ShapeError):
        model.predict(q, q, np.full((4, 2), np.inf))
    with pytest.raises(ModelError):
        FeedForward(reacher, layers=3)
    with pytest.raises(ModelError):
        FeedForwardModel(reacher, {**FFNN_DEFAULTS, "activation": "gelu2"})
    with pytest.raises(ModelError):
        load_model(reacher.urdf_path.parent / "nowhere")


def _rel_err(model, test) -> float:
    """Test ``u`` MSE over the test ``u``'s variance (both summed over the joints)."""
    p = model.predict(test.q, test.qd, test.qdd)
    return float(((p.u - test.u) ** 2).sum(1).mean() / ((test.u - test.u.mean(0)) ** 2).sum(1).mean())


def test_defaults_fit_a_small_reacher_set_the_old_ones_do_not(reacher):
    """60 epochs on 600 random states: the defaults beat ReLU in batches of 512 (the old defaults).

    SiLU in batches of 64 leaves below 0.15 of the test variance and under half of what the old defaults
    leave (measured 0.10 and 0.26).
    """
    rng = np.random.default_rng(0)
    train, test = reacher_data(reacher, 600, rng), reacher_data(reacher, 500, rng)
    new = _rel_err(FeedForward(reacher, epochs=60).fit(train), test)
    old = _rel_err(FeedForward(reacher, epochs=60, **OLD_DEFAULTS).fit(train), test)
    assert new < 0.15 and new < 0.5 * old


def test_defaults_reach_the_reference_ffnn_on_the_character_split(reacher, reference_data):
    """The reference split at the defaults (200 epochs, seed 0): below the reference JAX net's 6.2e-4.

    6.2e-4 is the mean over the reference net's 10 seeds (the defaults' seed 0 gives 1.7e-4); the old
    defaults stay above 2e-3 (they plateau at 3.5e-3 to 1.2e-2).
    """
    from sysid.data import read_delan_characters, reference_split

    train, test = reference_split(read_delan_characters(reference_data / "delan_characters.npz", reacher))

    def mse(model) -> float:
        return float(((model.predict(test.q, test.qd, test.qdd).u - test.u) ** 2).sum(1).mean())

    assert mse(FeedForward(reacher).fit(train)) < 6.2e-4
    assert mse(FeedForward(reacher, **OLD_DEFAULTS).fit(train)) > 2e-3


def test_a_model_saved_with_other_options_keeps_them(tmp_path, reacher):
    """A model fitted with the old defaults (ReLU, batch 512) loads as ReLU, whatever the defaults are now."""
    data = reacher_data(reacher, 200, np.random.default_rng(3))
    model = FeedForward(reacher, epochs=2, **OLD_DEFAULTS).fit(data)
    back = load_model(model.save(tmp_path / "old"))
    assert back.config["activation"] == "relu" and back.config["batch_size"] == 512
    assert any(isinstance(m, nn.ReLU) for m in back.module.modules())
    assert not any(isinstance(m, nn.Tanh) for m in back.module.modules())
    assert np.array_equal(model.predict(data.q, data.qd, data.qdd).u, back.predict(data.q, data.qd, data.qdd).u)
