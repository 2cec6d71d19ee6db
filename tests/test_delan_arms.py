"""DeLaN on many-joint arms: the per-joint scaling (exact Euler-Lagrange terms of ``S H~ S``) and a fit it enables."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import sysid
from sysid.data import generate_excitation
from sysid.errors import ModelError
from sysid.identifiers import load_model
from sysid.identifiers.delan import SCALE_SPREAD, SCALED_LR, DeLaN, resolve_scale, torque_spread
from sysid.identifiers.delan.model import DeLaNModule
from sysid.identifiers.delan.net import LagrangianNet


def _module(n: int, scaled: bool, potential: bool = False, seed: int = 0) -> DeLaNModule:
    torch.manual_seed(seed)
    net = LagrangianNet(n, [True] * n, hidden=(16, 16), potential=potential)
    module = DeLaNModule(net, np.eye(n), "free", scaled=scaled).double()
    if scaled:
        with torch.no_grad():
            module.log_h.copy_(torch.linspace(-2.0, 1.0, n))
            module.log_g.copy_(torch.linspace(0.5, -1.5, module.log_g.shape[0]))
    return module


def _states(n: int, N: int = 5, seed: int = 1):
    g = torch.Generator().manual_seed(seed)
    return [torch.randn(N, n, generator=g, dtype=torch.float64) for _ in range(3)]


def _by_hand(module: DeLaNModule, q, qd, qdd):
    """``H = S L~ L~^T S``, ``c = Hdot qd - 1/2 d(qd^T H qd)/dq`` by autograd, ``g = G g~``, per sample."""
    S = torch.diag(module.h_scale.detach())
    G = module.g_scale.detach()

    def H_of(x):
        L = module.net.lower(x[None], need_grad=False)["L"][0]
        return S @ L @ L.T @ S

    taus = []
    for qi, vi, ai in zip(q, qd, qdd):
        H = H_of(qi)
        dH = torch.autograd.functional.jacobian(H_of, qi)                       # (n, n, n), derivative last
        Hdot = (dH * vi).sum(-1)
        grad = torch.einsum("i,ijk,j->k", vi, dH, vi)
        if module.net.potential:
            g = G * torch.autograd.functional.jacobian(lambda x: module.net.lower(x[None])["V"][0], qi)
        else:
            g = G * module.net.lower(qi[None], need_grad=False)["g"][0]
        taus.append(H @ ai + Hdot @ vi - 0.5 * grad + g)
    return torch.stack(taus)


@pytest.mark.parametrize("potential", [False, True])
def test_scaled_terms_are_the_euler_lagrange_terms_of_S_H_S(potential):
    n = 4
    module = _module(n, scaled=True, potential=potential)
    q, qd, qdd = _states(n)
    with torch.no_grad():
        out = module.terms(q, qd, qdd, tau_in=torch.ones(len(q), n, dtype=torch.float64), power=True)
    ref = _by_hand(module, q, qd, qdd)
    assert torch.allclose(out["tau"], ref, rtol=1e-9, atol=1e-10)
    assert torch.allclose(out["power"], (qd * ref).sum(1), rtol=1e-9, atol=1e-10)
    # the forward model inverts the inverse model: qdd_fwd at tau_in = tau is qdd
    with torch.no_grad():
        back = module.terms(q, qd, tau_in=out["tau"])["qdd_fwd"]
    assert torch.allclose(back, qdd, rtol=1e-7, atol=1e-8)
    # and the scales are not a no-op (S != I changes the prediction)
    plain = module.net(q, qd, qdd)["tau"].detach()
    assert not torch.allclose(plain, out["tau"], rtol=1e-3)


def test_unit_scales_reproduce_the_fused_network():
    """At ``S = I`` the terms written out in the module equal the network's fused forward pass."""
    n = 6
    module = _module(n, scaled=True)
    with torch.no_grad():
        module.log_h.zero_()
        module.log_g.zero_()
    q, qd, qdd = _states(n, N=7)
    tau_in = torch.randn(7, n, dtype=torch.float64)
    with torch.no_grad():
        a = module.terms(q, qd, qdd, power=True)
        b = module.net(q, qd, qdd, power=True)
        fa, fb = module.terms(q, qd, tau_in=tau_in), module.net(q, qd, tau_in=tau_in)
    for k in ("tau", "power", "a"):
        assert torch.allclose(a[k], b[k], rtol=1e-10, atol=1e-12), k
    for k in ("c", "qdd_fwd"):
        assert torch.allclose(fa[k], fb[k], rtol=1e-9, atol=1e-11), k


def test_scale_option():
    assert torque_spread(np.array([[1.0, 0.0, 5.0], [-1.0, 0.0, -5.0]])) == pytest.approx(5.0)  # constant joint out
    assert resolve_scale("auto", np.column_stack([np.arange(4.0), 100 * np.arange(4.0)])) is True
    assert resolve_scale("auto", np.column_stack([np.arange(4.0), (SCALE_SPREAD / 2) * np.arange(4.0)])) is False
    assert resolve_scale("auto", None) is False and resolve_scale(True, None) is True
    with pytest.raises(ModelError, match="scale"):
        DeLaN(sysid.load_robot("reacher"), scale="yes")


@pytest.fixture(scope="module")
def ur5_small():
    robot = sysid.load_robot("ur5")
    return robot, generate_excitation(robot, count=1, duration=10.0, rate=40.0, seed=0)


def _train_rel(robot, data, **options):
    model = DeLaN(robot, epochs=150, batch_size=100, lr=1e-2, seed=0, **options).fit(data)
    tau = model.predict(data.q, data.qd, data.qdd).tau
    rel = np.sqrt(np.mean((tau - data.tau) ** 2, axis=0)) / data.tau.std(axis=0)
    return model, rel


def test_scaled_delan_fits_a_6_joint_arm(ur5_small):
    """The defaults (scaling on: the UR5's torque std spans 1000x) fit what the unscaled network does not.

    400 samples of one excitation, 150 epochs: joints 2-6 below 0.3 of their torque's std with the scales, while
    without them the gravity-loaded shoulder and elbow stay above 0.5 (measured 0.12-0.16 against 0.69 and 0.64).
    The base joint (no gravity, a strongly configuration-dependent inertia) is not asserted (0.43 against 0.80).
    """
    robot, data = ur5_small
    model, rel = _train_rel(robot, data)
    assert model.config["scale"] is True and model.module.scaled
    _, rel_old = _train_rel(robot, data, scale=False)
    assert rel[1:].max() < 0.3, rel
    assert rel_old[1:3].min() > 0.5, rel_old
    assert np.linalg.eigvalsh(model.mass_matrix(data.q))[:, 0].min() > 0


def test_scaled_model_saves_and_loads(ur5_small, tmp_path):
    robot, data = ur5_small
    model = DeLaN(robot, epochs=2, seed=0).fit(data)
    path = model.save(tmp_path / "m")
    loaded = load_model(path)
    a = model.predict(data.q[:20], data.qd[:20], data.qdd[:20]).tau
    b = loaded.predict(data.q[:20], data.qd[:20], data.qdd[:20]).tau
    assert loaded.config["scale"] is True and np.array_equal(a, b)
    assert model.config["lr"] == SCALED_LR                          # a scaled net's lr unless one is given
    assert DeLaN(robot, epochs=1, lr=3e-3).fit(data).config["lr"] == 3e-3


def test_auto_scale_is_decided_on_the_training_trajectories():
    """``scale="auto"`` reads the torques the network trains on, not the validation trajectories held out of them.

    Two reacher trajectories, one of them with its second joint's torque 300x larger: whichever of them
    ``validation=0.5`` holds out, the decision is that of the training trajectory alone (the initial scales
    come from the same one).
    """
    from sysid.data import Dataset, Trajectory
    from sysid.identifiers.torch_base import split_validation

    robot = sysid.load_robot("reacher")
    rng = np.random.default_rng(0)
    trajs = []
    for k, gain in enumerate((1.0, 300.0)):
        q, qd, qdd = (rng.uniform(-1, 1, (64, 2)) for _ in range(3))
        tau = robot.inverse_dynamics(q, qd, qdd) * np.array([1.0, gain])
        trajs.append(Trajectory(kind=f"x{k}", t=np.arange(64) * 0.01, q=q, qd=qd, qdd=qdd, tau=tau, u=tau))
    ds = Dataset.from_trajectories(trajs, robot)
    for seed in (0, 1, 2, 3):
        train_set = split_validation(ds, 0.5, seed)[0]
        want = resolve_scale("auto", train_set.tau)
        model = DeLaN(robot, epochs=1, validation=0.5, seed=seed).fit(ds)
        assert model.config["scale"] is want and model.module.scaled is want, seed
    assert resolve_scale("auto", ds.tau) is True            # the whole data would turn it on
