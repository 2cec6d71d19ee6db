"""The ``lr_warmup`` training option: a linear ramp over a fraction of the schedule, then the schedule."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn

from sysid.errors import ModelError
from sysid.identifiers import training
from sysid.identifiers.registry import TRAIN_DEFAULTS
from sysid.identifiers.training import TrainConfig, _lr_factor, seed_everything, train


class _Clock:
    """A fake ``time`` module: ``perf_counter`` advances only when the loss says so."""

    def __init__(self):
        self.now = 100.0

    def perf_counter(self) -> float:
        return self.now


def _cosine(cfg: TrainConfig, s: float) -> float:
    return cfg.lr_final + (1.0 - cfg.lr_final) * 0.5 * (1.0 + math.cos(math.pi * s))


def _run(monkeypatch, cfg: TrainConfig, n: int = 40, step_seconds: float = 0.0):
    """Train a linear model on ``n`` samples; the learning rate of every Adam step, per epoch, and the result."""
    clock = _Clock()
    monkeypatch.setattr(training, "time", clock)
    opts: list[torch.optim.Optimizer] = []
    make = training.make_adam

    def make_adam(module, lr, weight_decay=0.0):
        opts.append(make(module, lr, weight_decay))
        return opts[-1]

    monkeypatch.setattr(training, "make_adam", make_adam)
    seed_everything(0)
    g = torch.Generator().manual_seed(0)
    data = {"x": torch.randn(n, 2, generator=g, dtype=torch.float64)}
    data["y"] = data["x"].sum(dim=1, keepdim=True)
    lrs: list[float] = []

    def loss(module, b):                 # the step's lr is set before its loss is evaluated
        lrs.append(opts[0].param_groups[0]["lr"])
        clock.now += step_seconds
        mse = ((module(b["x"]) - b["y"]) ** 2).mean()
        return mse, {"mse": mse}

    result = train(nn.Linear(2, 1).double(), loss, data, cfg)
    return lrs, result


def test_factor_ramps_linearly_then_the_cosine_runs_over_the_rest():
    cfg = TrainConfig(epochs=21, lr_warmup=0.25, lr_schedule="cosine", lr_final=0.1)
    # t = epoch / 20: the ramp t / 0.25 over epochs 0..4, 1 at the warm-up's end (t = 0.25, epoch 5)
    assert [_lr_factor(cfg, e) for e in range(5)] == pytest.approx([0.0, 0.2, 0.4, 0.6, 0.8])
    assert _lr_factor(cfg, 5) == pytest.approx(1.0)
    for e in range(5, 21):                       # the cosine over the remaining 75 %: s = (t - 0.25) / 0.75
        assert _lr_factor(cfg, e) == pytest.approx(_cosine(cfg, (e / 20 - 0.25) / 0.75))
    assert _lr_factor(cfg, 20) == pytest.approx(0.1)
    exp = TrainConfig(epochs=11, lr_warmup=0.5, lr_schedule="exp", lr_final=0.01)
    assert _lr_factor(exp, 5) == pytest.approx(1.0)
    assert _lr_factor(exp, 10) == pytest.approx(0.01)
    assert _lr_factor(exp, 8) == pytest.approx(0.01 ** 0.6)
    const = TrainConfig(epochs=11, lr_warmup=0.2, lr_schedule=None)
    assert [_lr_factor(const, e) for e in (1, 2, 7, 10)] == pytest.approx([0.5, 1.0, 1.0, 1.0])


def test_the_ramp_is_updated_before_every_step(monkeypatch):
    """40 samples in batches of 10: 4 steps an epoch; 11 epochs, warm-up 0.2 = the first 2 epochs' 8 steps."""
    cfg = TrainConfig(epochs=11, batch_size=10, lr=0.01, lr_warmup=0.2, lr_schedule="cosine", lr_final=0.1)
    lrs, result = _run(monkeypatch, cfg)
    assert result.epochs_run == 11 and len(lrs) == 44
    # step k (0-based) completes the progress t = (k + 1) / 4 / 10, the ramp t / 0.2 = (k + 1) / 8
    assert lrs[:8] == pytest.approx([0.01 * (k + 1) / 8 for k in range(8)])
    assert lrs[0] > 0
    for epoch in range(2, 11):                   # then once per epoch, the cosine over the rest
        factor = _cosine(cfg, (epoch / 10 - 0.2) / 0.8)
        assert lrs[4 * epoch:4 * epoch + 4] == pytest.approx([0.01 * factor] * 4)
    assert lrs[8] == pytest.approx(0.01)        # the warm-up ends at the full lr
    assert lrs[-1] == pytest.approx(0.001)


def test_no_warmup_is_the_schedule_as_before(monkeypatch):
    """``lr_warmup=0`` (the default): one lr per epoch, the plain cosine, and the same weights."""
    assert TRAIN_DEFAULTS["lr_warmup"] == 0.0 and TrainConfig().lr_warmup == 0.0
    cfg = TrainConfig(epochs=11, batch_size=10, lr=0.01, lr_schedule="cosine", lr_final=0.1)
    lrs, _ = _run(monkeypatch, cfg)
    for epoch in range(11):
        assert lrs[4 * epoch:4 * epoch + 4] == [0.01 * _lr_factor(cfg, epoch)] * 4
        assert lrs[4 * epoch] == pytest.approx(0.01 * _cosine(cfg, epoch / 10))


def test_warmup_changes_training_and_stays_deterministic(monkeypatch):
    cfg = TrainConfig(epochs=6, batch_size=10, lr=0.05, lr_warmup=0.3)
    nets = []
    for c in (cfg, cfg, TrainConfig(epochs=6, batch_size=10, lr=0.05)):
        seed_everything(0)
        net = nn.Linear(2, 1).double()
        x = torch.randn(40, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
        train(net, lambda m, b: (((m(b["x"]) - b["x"].sum(1, keepdim=True)) ** 2).mean(), {}), {"x": x}, c)
        nets.append(torch.cat([p.detach().flatten() for p in net.parameters()]))
    assert torch.equal(nets[0], nets[1])
    assert not torch.equal(nets[0], nets[2])


def test_warmup_runs_over_the_time_budget(monkeypatch):
    """Budget 20 s, 1 s a step, 4 steps an epoch: the ramp over the first 10 s, the cosine over the last 10."""
    cfg = TrainConfig(epochs=1_000_000, batch_size=10, lr=0.01, lr_warmup=0.5, lr_final=0.1, time_budget=20.0)
    lrs, result = _run(monkeypatch, cfg, step_seconds=1.0)
    assert result.epochs_run == 5 and len(lrs) == 20          # stops after the epoch that reaches 20 s
    # step k starts k seconds in: t = k / 20 (the epochs' share of t is ~1e-6), the ramp t / 0.5 = k / 10
    assert lrs[:10] == pytest.approx([0.01 * k / 10 for k in range(10)], abs=1e-7)
    assert 0 < lrs[0] < 1e-6 and lrs[1] > lrs[0]
    assert lrs[10:12] == pytest.approx([0.01, 0.01])          # ramp done within epoch 2 (8 s .. 12 s)
    for epoch in (3, 4):                      # epoch e starts 4 e seconds in: s = (4 e / 20 - 0.5) / 0.5
        factor = _cosine(cfg, (4 * epoch / 20 - 0.5) / 0.5)
        assert lrs[4 * epoch:4 * epoch + 4] == pytest.approx([0.01 * factor] * 4)


def test_one_epoch_without_a_budget_has_no_ramp(monkeypatch):
    lrs, _ = _run(monkeypatch, TrainConfig(epochs=1, batch_size=10, lr=0.01, lr_warmup=0.5))
    assert lrs == [0.01] * 4


@pytest.mark.parametrize("bad", [float("nan"), -0.1, 1.0, 1.5, float("inf"), "0.1", True, None])
def test_bad_warmup_is_one_line(bad, reacher):
    from sysid.identifiers import DeLaN, FeedForward

    message = f"lr_warmup must be a fraction of the schedule in [0, 1), got {bad!r}"
    for make in (lambda: TrainConfig(lr_warmup=bad), lambda: DeLaN(reacher, lr_warmup=bad),
                 lambda: FeedForward(reacher, lr_warmup=bad)):
        with pytest.raises(ModelError) as info:
            make()
        assert str(info.value) == message and "\n" not in str(info.value)


def test_a_scaled_delan_warms_up_unless_told_otherwise(reacher):
    """DeLaN's scaled default (``SCALED_WARMUP``, beside ``SCALED_LR``); the unscaled reacher keeps none."""
    import sysid
    from sysid.data import generate_excitation
    from sysid.identifiers import DeLaN
    from sysid.identifiers.delan import SCALED_WARMUP

    ur5 = sysid.load_robot("ur5")
    data = generate_excitation(ur5, count=1, duration=2.0, rate=40.0, seed=0)
    assert 0 < SCALED_WARMUP < 1
    assert DeLaN(ur5, epochs=2, seed=0).fit(data).config["lr_warmup"] == SCALED_WARMUP
    assert DeLaN(ur5, epochs=2, seed=0, lr_warmup=0.0).fit(data).config["lr_warmup"] == 0.0
    assert DeLaN(ur5, epochs=2, seed=0, lr=3e-3).fit(data).config["lr_warmup"] == SCALED_WARMUP
    small = generate_excitation(reacher, count=1, duration=2.0, rate=40.0, seed=0)
    model = DeLaN(reacher, epochs=2, seed=0).fit(small)
    assert model.config["scale"] is False and model.config["lr_warmup"] == 0.0
