"""The ``time_budget`` training option: where training stops, the schedule over the budget, bad values."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch import nn

import sysid
from sysid.data import Dataset, Trajectory
from sysid.errors import ModelError, SysidError
from sysid.identifiers import training
from sysid.identifiers.registry import TRAIN_DEFAULTS, make_identifier
from sysid.identifiers.training import TrainConfig, _lr_factor, seed_everything, train


class _Clock:
    """A fake ``time`` module: ``perf_counter`` advances only when the loss says so."""

    def __init__(self):
        self.now = 100.0

    def perf_counter(self) -> float:
        return self.now


def _setup(monkeypatch, step_seconds: float):
    clock = _Clock()
    monkeypatch.setattr(training, "time", clock)
    seed_everything(0)
    net = nn.Linear(2, 1).double()
    data = {"x": torch.randn(8, 2, dtype=torch.float64), "y": torch.randn(8, 1, dtype=torch.float64)}
    lrs: list[float] = []

    def loss(module, b):
        clock.now += step_seconds
        mse = ((module(b["x"]) - b["y"]) ** 2).mean()
        return mse, {"mse": mse}

    return net, data, loss, lrs


def test_stops_after_the_epoch_that_uses_up_the_budget(monkeypatch):
    net, data, loss, _ = _setup(monkeypatch, step_seconds=1.0)     # one batch per epoch: 1 s per epoch
    res = train(net, loss, data, TrainConfig(epochs=1_000_000, batch_size=8, time_budget=5.5))
    assert res.epochs_run == 6                       # 5 s < 5.5 s after epoch 5; 6 s >= 5.5 s after epoch 6
    assert res.seconds == pytest.approx(6.0)
    exact = train(nn.Linear(2, 1).double(), loss, data, TrainConfig(epochs=100, batch_size=8, time_budget=3.0))
    assert exact.epochs_run == 3                     # exceeded exactly at the budget: stop there


def test_epochs_still_cap_a_budget(monkeypatch):
    net, data, loss, _ = _setup(monkeypatch, step_seconds=0.01)
    res = train(net, loss, data, TrainConfig(epochs=7, batch_size=8, time_budget=1000.0))
    assert res.epochs_run == 7


def test_schedule_runs_over_the_budget():
    cfg = TrainConfig(epochs=1_000_000, lr_schedule="cosine", lr_final=0.01, time_budget=10.0)
    assert _lr_factor(cfg, 0, 0.0) == pytest.approx(1.0)
    assert _lr_factor(cfg, 3, 5.0) == pytest.approx(0.01 + 0.99 * 0.5)       # half the budget: half the cosine
    assert _lr_factor(cfg, 9, 12.0) == pytest.approx(0.01)                  # past the budget: the final lr
    exp = TrainConfig(epochs=1_000_000, lr_schedule="exp", lr_final=0.01, time_budget=10.0)
    assert _lr_factor(exp, 1, 5.0) == pytest.approx(0.1)
    # the epochs end training first: their fraction drives the schedule
    few = TrainConfig(epochs=11, lr_schedule="cosine", lr_final=0.1, time_budget=1e6)
    assert _lr_factor(few, 10, 1.0) == pytest.approx(0.1)
    assert _lr_factor(few, 5, 1.0) == pytest.approx(0.55)
    assert _lr_factor(TrainConfig(epochs=1, lr_schedule="cosine", time_budget=4.0), 0, 2.0) < 1.0
    assert _lr_factor(TrainConfig(lr_schedule=None, time_budget=4.0), 0, 2.0) == 1.0


@pytest.mark.parametrize("bad", [0, 0.0, -1.0, math.nan, math.inf, "10", True])
def test_bad_budget_is_one_line(bad):
    with pytest.raises(ModelError, match="time_budget") as err:
        TrainConfig(time_budget=bad)
    assert "\n" not in str(err.value) and isinstance(err.value, SysidError)
    robot = sysid.load_robot("reacher")
    for name in ("delan", "ffnn"):                   # refused when the identifier is made, before any work
        with pytest.raises(ModelError, match="time_budget"):
            make_identifier(name, robot, time_budget=bad)


def test_default_is_no_budget():
    assert TRAIN_DEFAULTS["time_budget"] is None and TrainConfig().time_budget is None


def test_identifier_trains_for_its_budget():
    """A real fit with a budget and no epoch limit: more than one epoch, stopped near the budget."""
    robot = sysid.load_robot("reacher")
    rng = np.random.default_rng(0)
    q, qd, qdd = (rng.uniform(-1, 1, (256, 2)) for _ in range(3))
    ds = Dataset.from_trajectories(
        [Trajectory(kind="x", t=np.arange(256) * 0.01, q=q, qd=qd, qdd=qdd,
                               tau=robot.inverse_dynamics(q, qd, qdd), u=robot.inverse_dynamics(q, qd, qdd))],
        robot)
    model = make_identifier("delan", robot, epochs=1_000_000, time_budget=0.5, batch_size=64).fit(ds)
    res = model.train_result
    assert res.epochs_run > 1 and 0.5 <= res.seconds
    assert model.config["time_budget"] == 0.5


@pytest.mark.parametrize("bad", ["10", [1.0], None])
def test_run_identify_refuses_a_budget_of_another_type_in_one_line(bad):
    """The Python API's ``run_identify(time_budget=...)`` / ``epochs=...`` checks: a SysidError, not a TypeError."""
    from sysid.experiments.identify import check_identify_options

    if bad is not None:
        with pytest.raises(SysidError, match="--time-budget"):
            check_identify_options(None, None, bad)
    for epochs in ("a", "3", 2.5, math.inf, math.nan):
        with pytest.raises(SysidError, match="--epochs"):
            check_identify_options(None, epochs, None)


def test_progress_bar_counts_the_budget_not_a_million_epochs(monkeypatch):
    from rich.progress import Progress
    seen: list[dict] = []
    real_update = Progress.update

    def update(self, task, **kw):
        seen.append({**kw, "total": self.tasks[0].total})
        return real_update(self, task, **kw)

    monkeypatch.setattr(Progress, "update", update)
    net, data, loss, _ = _setup(monkeypatch, step_seconds=1.0)          # 1 s per epoch
    train(net, loss, data, TrainConfig(epochs=1_000_000, batch_size=8, time_budget=4.0, progress=True))
    assert [s["count"] for s in seen] == [f"epoch {k}, {k}/4 s" for k in (1, 2, 3, 4)]
    assert [s["completed"] for s in seen] == [250.0, 500.0, 750.0, 1000.0]   # of training.PROGRESS_STEPS
    assert seen[0]["total"] == training.PROGRESS_STEPS
    seen.clear()
    train(nn.Linear(2, 1).double(), loss, data, TrainConfig(epochs=3, batch_size=8, progress=True))
    assert [s["count"] for s in seen] == ["1/3", "2/3", "3/3"] and seen[0]["total"] == 3
