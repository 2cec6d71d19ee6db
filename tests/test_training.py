"""The shared torch training loop: determinism, schedules, early stopping, checkpoints, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch import nn

from sysid.errors import ModelError
from sysid.identifiers.training import TrainConfig, _lr_factor, save_atomic, seed_everything, train


def _problem(n: int = 256, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(n, 3, generator=g, dtype=torch.float64)
    y = x @ torch.tensor([[1.0], [-2.0], [0.5]], dtype=torch.float64) + 0.3
    return {"x": x, "y": y}


def _loss(module, b):
    mse = ((module(b["x"]) - b["y"]) ** 2).mean()
    return mse, {"mse": mse}


def _net(seed: int = 0) -> nn.Module:
    seed_everything(seed)
    return nn.Sequential(nn.Linear(3, 8), nn.Tanh(), nn.Linear(8, 1)).double()


def test_trains_and_is_deterministic():
    data = _problem()
    cfg = TrainConfig(epochs=30, batch_size=32, lr=1e-2, lr_schedule=None, seed=3)
    a, b = _net(), _net()
    ra = train(a, _loss, data, cfg)
    train(b, _loss, data, cfg)
    assert ra.history[-1]["loss"] < 0.1 * ra.history[0]["loss"]
    assert set(ra.history[0]) == {"loss", "mse"}
    for pa, pb in zip(a.state_dict().values(), b.state_dict().values()):
        assert torch.equal(pa, pb)
    c = _net()
    train(c, _loss, data, TrainConfig(epochs=30, batch_size=32, lr=1e-2, lr_schedule=None, seed=4))
    assert not all(torch.equal(p, q) for p, q in zip(a.state_dict().values(), c.state_dict().values()))


def test_column_major_data_trains_the_same():
    data = _problem()
    fortran = {k: v.t().contiguous().t() for k, v in data.items()}   # same values, column-major strides
    assert not fortran["x"].is_contiguous()
    cfg = TrainConfig(epochs=5, batch_size=32, lr=1e-2, lr_schedule=None, seed=3)
    a, b = _net(), _net()
    train(a, _loss, data, cfg)
    train(b, _loss, fortran, cfg)
    for pa, pb in zip(a.state_dict().values(), b.state_dict().values()):
        assert torch.equal(pa, pb)


def test_lr_schedules():
    cos = TrainConfig(epochs=11, lr_schedule="cosine", lr_final=0.1)
    assert _lr_factor(cos, 0) == pytest.approx(1.0)
    assert _lr_factor(cos, 10) == pytest.approx(0.1)
    assert _lr_factor(cos, 5) == pytest.approx(0.55)
    exp = TrainConfig(epochs=11, lr_schedule="exp", lr_final=0.01)
    assert _lr_factor(exp, 5) == pytest.approx(0.1)
    assert _lr_factor(TrainConfig(epochs=11, lr_schedule=None), 7) == 1.0


def test_validation_early_stopping_restores_best():
    data, val = _problem(), _problem(64, seed=1)
    net = _net()
    res = train(net, _loss, data, TrainConfig(epochs=400, batch_size=64, lr=0.05, lr_schedule=None, patience=3), val)
    assert res.epochs_run < 400                                        # it stopped early
    assert res.best_epoch == int(np.argmin(res.val_history)) and res.best_epoch <= res.epochs_run - 4  # patience 3
    assert len(res.val_history) == res.epochs_run
    with torch.no_grad():
        final = float(_loss(net, val)[0])
    assert final == pytest.approx(min(res.val_history), rel=1e-12)


def test_checkpoint_is_atomic_and_loadable(tmp_path):
    ck = tmp_path / "sub" / "ck.pt"
    net = _net()
    train(net, _loss, _problem(), TrainConfig(epochs=4, batch_size=64, checkpoint=str(ck), checkpoint_every=2))
    state = torch.load(ck, weights_only=True)
    assert state["epoch"] == 4
    for k, v in net.state_dict().items():
        assert torch.equal(state["model"][k], v)
    assert [p.name for p in ck.parent.iterdir()] == ["ck.pt"]  # no temporary file left
    save_atomic({"a": torch.ones(2)}, ck)
    assert torch.equal(torch.load(ck, weights_only=True)["a"], torch.ones(2))


def test_progress_bar_runs():
    res = train(_net(), _loss, _problem(), TrainConfig(epochs=2, progress=True))
    assert res.epochs_run == 2 and math.isfinite(res.history[-1]["loss"])


def test_defaults_are_the_identifiers_defaults():
    """One table of training defaults: TrainConfig's, and every torch identifier's (numbers unchanged).

    The feed-forward net departs from it only where it declares so (``FFNN_TRAIN_DEFAULTS``: its batch size).
    """
    from sysid.identifiers.delan import DELAN_DEFAULTS
    from sysid.identifiers.ffnn import FFNN_DEFAULTS, FFNN_TRAIN_DEFAULTS
    from sysid.identifiers.registry import SHARED_OPTIONS, TRAIN_DEFAULTS

    cfg = TrainConfig()
    assert {k: getattr(cfg, k) for k in TRAIN_DEFAULTS} == dict(TRAIN_DEFAULTS)
    assert (cfg.epochs, cfg.batch_size, cfg.lr, cfg.lr_schedule, cfg.lr_final) == (200, 512, 3e-3, "cosine", 0.01)
    assert set(FFNN_TRAIN_DEFAULTS) <= set(TRAIN_DEFAULTS)
    for defaults, own in ((DELAN_DEFAULTS, {}), (FFNN_DEFAULTS, FFNN_TRAIN_DEFAULTS)):
        assert {k: defaults[k] for k in TRAIN_DEFAULTS} == {**TRAIN_DEFAULTS, **own}
        assert (defaults["dtype"], defaults["validation"], defaults["threads"]) == ("float32", 0.0, 1)
    assert {"epochs", "seed", "device", "threads", "batch_size", "lr", "dtype", "progress"} <= SHARED_OPTIONS


@pytest.mark.parametrize("option, value, message", [
    ("epochs", 0, "epochs must be an integer >= 1, got 0"),
    ("epochs", -1, "epochs must be an integer >= 1, got -1"),
    ("epochs", 2.5, "epochs must be an integer >= 1, got 2.5"),
    ("batch_size", 0, "batch_size must be an integer >= 1"),
    ("lr", 0.0, "lr must be a finite number > 0"),
    ("lr", float("nan"), "lr must be a finite number > 0"),
    ("weight_decay", -1.0, "weight_decay must be a finite number >= 0"),
    ("seed", "x", "seed must be an integer"),
    ("dtype", "float16", "unknown dtype 'float16'"),
    ("validation", 1.5, "validation must be a fraction"),
])
def test_bad_options_are_refused_when_the_identifier_is_made(reacher, option, value, message):
    """``epochs`` 0 or negative (and other bad training options): one line, before any data is touched."""
    from sysid.identifiers import DeLaN, FeedForward, make_identifier

    for make in (lambda: DeLaN(reacher, **{option: value}), lambda: FeedForward(reacher, **{option: value}),
                 lambda: make_identifier("ffnn", reacher, **{option: value})):
        with pytest.raises(ModelError, match=message.replace("(", r"\(")) as info:
            make()
        assert "\n" not in str(info.value)
    if option in TrainConfig.__dataclass_fields__:
        with pytest.raises(ModelError, match=message):
            TrainConfig(**{option: value})


def test_bad_input():
    with pytest.raises(ModelError):
        TrainConfig(batch_size=0)
    with pytest.raises(ModelError):
        TrainConfig(lr_schedule="step")
    bad = {"x": torch.zeros(4, 3, dtype=torch.float64), "y": torch.zeros(5, 1, dtype=torch.float64)}
    with pytest.raises(ModelError):
        train(_net(), _loss, bad, TrainConfig(epochs=1))
    nan = _problem()
    nan["y"][0] = float("nan")
    with pytest.raises(ModelError, match="diverged"):
        train(_net(), _loss, nan, TrainConfig(epochs=1))
