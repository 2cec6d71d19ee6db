"""The one training loop of the torch identifiers (DeLaN, feed-forward).

Mini-batch Adam over a dict of equally long tensors, with an optional learning-rate schedule, weight decay,
a validation set with early stopping, atomic checkpoints and a rich progress bar. Deterministic for a given
seed: the caller seeds the initialization (:func:`seed_everything`), and the shuffling uses its own
:class:`torch.Generator`. The defaults are :data:`sysid.identifiers.registry.TRAIN_DEFAULTS`, the ones every
torch identifier trains with.
"""

from __future__ import annotations

import copy
import io
import math
import numbers
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import nn

from sysid._io import atomic_path
from sysid.errors import ModelError
from sysid.identifiers.registry import TRAIN_DEFAULTS

__all__ = ["TrainConfig", "TrainResult", "train", "seed_everything", "resolve_device", "save_atomic", "make_adam",
           "LossFn"]

#: ``loss_fn(module, batch) -> (total loss, {name: float-able part})``.
LossFn = Callable[[nn.Module, Mapping[str, torch.Tensor]], tuple[torch.Tensor, Mapping[str, torch.Tensor]]]


@dataclass
class TrainConfig:
    """Options of :func:`train`; the defaults are :data:`sysid.identifiers.registry.TRAIN_DEFAULTS`.

    Attributes:
        epochs: passes over the training data.
        batch_size: samples per Adam step (the last, smaller batch of an epoch is kept).
        lr: initial learning rate.
        lr_schedule: ``None`` (constant), ``"cosine"`` (to ``lr * lr_final`` at the last epoch) or ``"exp"``
            (geometric decay to ``lr * lr_final``); updated once per epoch.
        lr_final: final learning rate as a fraction of ``lr``.
        lr_warmup: fraction ``w`` in ``[0, 1)`` of the schedule's progress ``t`` (below) spent in a linear
            warm-up: the factor is ``t / w`` while ``t < w``, updated before every Adam step (``t`` counts the
            batches done: ``(epoch + (b + 1) / B) / (epochs - 1)`` for batch ``b`` of ``B``, or with a
            ``time_budget`` the larger of that and ``elapsed / time_budget``), then the schedule runs over the
            rest, with its progress ``s = (t - w) / (1 - w)`` (per epoch, as without warm-up). ``0``
            (default): no warm-up, the schedule as before. Ignored (factor 1) when the schedule has no
            progress to run over (one epoch without a budget).
        weight_decay: Adam's L2 term; equals a ridge ``lambda * theta^T theta`` with ``lambda = wd / 2``.
        seed: seed of the shuffling generator.
        patience: with validation data, stop after this many epochs without improvement (``None``: never)
            and restore the best weights.
        checkpoint: file written atomically every ``checkpoint_every`` epochs and at the end (``None``: off).
        checkpoint_every: epochs between checkpoints.
        progress: show a rich progress bar with the losses (a string: with that label instead of "training").
        device: ``"cpu"``, ``"cuda"``, ``"cuda:1"`` ...
        threads: CPU threads torch uses while training (restored afterwards); ``None`` leaves torch's
            setting. Default 1: the nets are small, and a shared machine's cores are better left to other work
            (``benchmarks/results/delan_defaults.md``).
        time_budget: wall-clock seconds of training (``None``: no budget). Training stops after the epoch in
            which the budget is used up, or after ``epochs`` epochs, whichever comes first (pass a large
            ``epochs`` to let the budget decide). The schedule's progress is then the larger of the two
            fractions, ``t = max(epoch / (epochs - 1), elapsed / time_budget)``, read at the start of each
            epoch: the cosine or exponential decay runs over the budget when the budget ends training, and
            over the epochs when they do. The clock starts when the loop starts (after the data are on the
            device) and includes validation.
    """

    epochs: int = TRAIN_DEFAULTS["epochs"]
    batch_size: int = TRAIN_DEFAULTS["batch_size"]
    lr: float = TRAIN_DEFAULTS["lr"]
    lr_schedule: str | None = TRAIN_DEFAULTS["lr_schedule"]
    lr_final: float = TRAIN_DEFAULTS["lr_final"]
    lr_warmup: float = TRAIN_DEFAULTS["lr_warmup"]
    weight_decay: float = TRAIN_DEFAULTS["weight_decay"]
    seed: int = TRAIN_DEFAULTS["seed"]
    patience: int | None = TRAIN_DEFAULTS["patience"]
    checkpoint: str | None = TRAIN_DEFAULTS["checkpoint"]
    checkpoint_every: int = TRAIN_DEFAULTS["checkpoint_every"]
    progress: bool | str = False
    device: str = TRAIN_DEFAULTS["device"]
    threads: int | None = TRAIN_DEFAULTS["threads"]
    time_budget: float | None = TRAIN_DEFAULTS["time_budget"]

    def __post_init__(self) -> None:
        for name in ("epochs", "batch_size", "checkpoint_every"):
            value = getattr(self, name)
            if not _is_int(value) or value < 1:
                raise ModelError(f"{name} must be an integer >= 1, got {value!r}")
        for name in ("seed", "patience", "threads"):
            value = getattr(self, name)
            if value is not None and not _is_int(value):
                raise ModelError(f"{name} must be an integer, got {value!r}")
        if self.seed is not None and not 0 <= self.seed < 2**64:   # numpy's and torch's generators both take it
            raise ModelError(f"seed must be an integer from 0 to 2**64 - 1, got {self.seed!r}")
        for name in ("lr", "lr_final", "weight_decay"):
            value = getattr(self, name)
            if not isinstance(value, numbers.Real) or isinstance(value, bool) or not math.isfinite(value) or (
                    value <= 0 if name == "lr" else value < 0):
                raise ModelError(f"{name} must be a finite number {'> 0' if name == 'lr' else '>= 0'}, "
                                 f"got {value!r}")
        warmup = self.lr_warmup
        if not isinstance(warmup, numbers.Real) or isinstance(warmup, bool) or not 0 <= warmup < 1:
            raise ModelError(f"lr_warmup must be a fraction of the schedule in [0, 1), got {warmup!r}")
        budget = self.time_budget
        if budget is not None and (not isinstance(budget, numbers.Real) or isinstance(budget, bool)
                                   or not math.isfinite(budget) or budget <= 0):
            raise ModelError(f"time_budget must be a finite number of seconds > 0 (or None), got {budget!r}")
        if self.lr_schedule not in (None, "cosine", "exp"):
            raise ModelError(f"unknown lr_schedule {self.lr_schedule!r}; choose None, 'cosine' or 'exp'")

    @classmethod
    def from_options(cls, options: Mapping[str, Any], progress: bool | str = False) -> TrainConfig:
        """The training options among an identifier's ``options`` (those named in ``TRAIN_DEFAULTS``)."""
        return cls(**{k: options[k] for k in TRAIN_DEFAULTS if k in options}, progress=progress)


def _is_int(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


@dataclass
class TrainResult:
    """What :func:`train` did: per-epoch mean training losses, validation losses, best epoch, wall time."""

    history: list[dict[str, float]] = field(default_factory=list)
    val_history: list[float] = field(default_factory=list)
    best_epoch: int = -1
    epochs_run: int = 0
    seconds: float = 0.0


def seed_everything(seed: int) -> None:
    """Seed torch's global generator (weight initialization)."""
    torch.manual_seed(int(seed))


def resolve_device(device: str | None) -> torch.device:
    """``torch.device`` for ``device``; :class:`ModelError` if CUDA is asked for but missing."""
    dev = torch.device(device or "cpu")
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ModelError(f"device {device!r} asked for but CUDA is not available")
    return dev


def save_atomic(obj: Any, path: str | Path) -> Path:
    """``torch.save(obj, path)`` via a temporary file and :func:`os.replace` (never a half-written file).

    The object is serialized in memory and written with a plain file write, so a full disk or a lost folder
    raises the :class:`OSError` that names it (``torch.save`` onto a path reports a failed write as a
    ``RuntimeError``).
    """
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    with atomic_path(path) as tmp:
        Path(tmp).write_bytes(buffer.getbuffer())
    return Path(path)


def make_adam(module: nn.Module, lr: float, weight_decay: float = 0.0) -> torch.optim.Adam:
    """Adam, with the fused kernel where this torch build has it for the parameters' device."""
    try:
        return torch.optim.Adam(module.parameters(), lr=lr, weight_decay=weight_decay, fused=True)
    except (RuntimeError, TypeError):
        return torch.optim.Adam(module.parameters(), lr=lr, weight_decay=weight_decay)


PROGRESS_STEPS = 1000  #: the progress bar's resolution with a time budget


def _schedule_progress(cfg: TrainConfig, epoch: float, elapsed: float) -> float:
    """The schedule's progress in ``[0, 1]`` at ``epoch``, ``elapsed`` seconds into training.

    ``t = epoch / (epochs - 1)``, or with a ``time_budget`` the larger of that and ``elapsed / time_budget``.
    ``epoch`` may be fractional: ``epoch + (b + 1) / B`` after batch ``b`` of ``B`` (the warm-up's per-step ramp).
    """
    t = epoch / (cfg.epochs - 1) if cfg.epochs > 1 else 0.0
    if cfg.time_budget is not None:
        t = max(t, elapsed / cfg.time_budget)
    return min(t, 1.0)


def _progress_text(cfg: TrainConfig, epochs_done: int, elapsed: float) -> str:
    """The progress bar's count: ``k/epochs``, or ``epoch k, s/budget s`` with a time budget."""
    if cfg.time_budget is None:
        return f"{epochs_done}/{cfg.epochs}"
    return f"epoch {epochs_done}, {min(elapsed, cfg.time_budget):.0f}/{cfg.time_budget:.0f} s"


def _lr_factor(cfg: TrainConfig, epoch: int, elapsed: float = 0.0) -> float:
    """The learning rate's factor at the start of ``epoch``, ``elapsed`` seconds into training.

    The schedule's progress is :func:`_schedule_progress`: ``t = epoch / (epochs - 1)``, or with a
    ``time_budget`` the larger of that and ``elapsed / time_budget`` (capped at 1). With a warm-up
    ``w = lr_warmup`` the factor is :func:`_warmup_factor` while ``t < w``, and the schedule's at
    ``s = (t - w) / (1 - w)`` after it.
    """
    if cfg.time_budget is None and cfg.epochs <= 1:
        return 1.0
    t = _schedule_progress(cfg, epoch, elapsed)
    if cfg.lr_warmup > 0:
        if t < cfg.lr_warmup:
            return _warmup_factor(cfg, t)
        t = (t - cfg.lr_warmup) / (1.0 - cfg.lr_warmup)
    if cfg.lr_schedule is None:
        return 1.0
    if cfg.lr_schedule == "cosine":
        return cfg.lr_final + (1.0 - cfg.lr_final) * 0.5 * (1.0 + math.cos(math.pi * t))
    return cfg.lr_final ** t


def _warmup_factor(cfg: TrainConfig, t: float) -> float:
    """The warm-up's linear ramp ``min(t / w, 1)`` at the schedule's progress ``t`` (``w = lr_warmup > 0``)."""
    return min(t / cfg.lr_warmup, 1.0)


def train(module: nn.Module, loss_fn: LossFn, data: Mapping[str, torch.Tensor], cfg: TrainConfig,
          val_data: Mapping[str, torch.Tensor] | None = None) -> TrainResult:
    """Train ``module`` in place by mini-batch Adam on ``loss_fn``, for ``cfg.epochs`` or ``cfg.time_budget``.

    Args:
        module: the network, already on ``cfg.device``.
        loss_fn: ``(module, batch) -> (loss, parts)``; ``batch`` holds rows of every tensor in ``data``.
        data: tensors with the same first dimension ``N`` (on ``cfg.device``).
        cfg: the options.
        val_data: optional validation tensors; their loss (no grad) is tracked each epoch.

    Returns:
        The :class:`TrainResult`. With validation data the best weights are restored at the end.

    Raises:
        ModelError: empty data, tensors of different lengths, or a non-finite loss.
    """
    previous_threads = torch.get_num_threads()
    if cfg.threads is not None:
        torch.set_num_threads(int(cfg.threads))
    try:
        return _train(module, loss_fn, data, cfg, val_data)
    finally:
        torch.set_num_threads(previous_threads)


def _train(module: nn.Module, loss_fn: LossFn, data: Mapping[str, torch.Tensor], cfg: TrainConfig,
           val_data: Mapping[str, torch.Tensor] | None) -> TrainResult:
    lengths = {k: v.shape[0] for k, v in data.items()}
    N = next(iter(lengths.values()), 0)
    if N == 0 or any(n != N for n in lengths.values()):
        raise ModelError(f"training data must be non-empty and of one length, got {lengths}")
    device = next(module.parameters()).device
    # row-major, so that a batch's rows are gathered from contiguous memory (a column-major (N, n) tensor, as
    # torch.tensor makes of a column-major array, made every step's gather about 7-10x slower)
    data = {k: v.contiguous() for k, v in data.items()}
    gen = torch.Generator(device="cpu").manual_seed(int(cfg.seed))
    opt = make_adam(module, cfg.lr, cfg.weight_decay)
    result = TrainResult()
    best_val, best_state, stale = math.inf, None, 0
    start = time.perf_counter()

    bar = None
    if cfg.progress:
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
        # with a time budget the bar runs to whichever of the budget and the epochs ends training first
        label = cfg.progress if isinstance(cfg.progress, str) else "training"
        bar = Progress(TextColumn(label, markup=False), BarColumn(), TextColumn("{task.fields[count]}"),
                       TimeElapsedColumn(), TimeRemainingColumn(), TextColumn("{task.fields[losses]}"))
        task = bar.add_task("train", total=PROGRESS_STEPS if cfg.time_budget else cfg.epochs, losses="",
                            count=_progress_text(cfg, 0, 0.0))
        bar.start()
    try:
        n_steps = -(-N // cfg.batch_size)        # batches per epoch
        has_progress = cfg.time_budget is not None or cfg.epochs > 1
        for epoch in range(cfg.epochs):
            factor = _lr_factor(cfg, epoch, time.perf_counter() - start)
            for group in opt.param_groups:
                group["lr"] = cfg.lr * factor
            # in the warm-up the ramp is read before every step, at the progress the step completes
            warming = has_progress and cfg.lr_warmup > 0 and factor < 1.0 and (
                _schedule_progress(cfg, epoch, time.perf_counter() - start) < cfg.lr_warmup)
            module.train()
            perm = torch.randperm(N, generator=gen).to(device)
            sums: dict[str, float] = {}
            steps = 0
            for i in range(0, N, cfg.batch_size):
                if warming:
                    t = _schedule_progress(cfg, epoch + (steps + 1) / n_steps, time.perf_counter() - start)
                    for group in opt.param_groups:
                        group["lr"] = cfg.lr * _warmup_factor(cfg, t)
                idx = perm[i:i + cfg.batch_size]
                batch = {k: v.index_select(0, idx) for k, v in data.items()}   # 2-3x faster than v[idx]
                loss, parts = loss_fn(module, batch)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                steps += 1
                sums["loss"] = sums.get("loss", 0.0) + loss.detach()
                for k, v in parts.items():
                    sums[k] = sums.get(k, 0.0) + v.detach()
            record = {k: float(v) / steps for k, v in sums.items()}
            if not math.isfinite(record["loss"]):
                raise ModelError(f"training diverged at epoch {epoch} (loss {record['loss']}); lower the lr")
            result.history.append(record)
            result.epochs_run = epoch + 1
            text = " ".join(f"{k}={v:.3g}" for k, v in record.items())
            if val_data is not None:
                module.eval()
                with torch.no_grad():
                    val = float(loss_fn(module, val_data)[0])
                result.val_history.append(val)
                text += f" val={val:.3g}"
                if val < best_val:
                    best_val, best_state, stale, result.best_epoch = val, copy.deepcopy(module.state_dict()), 0, epoch
                else:
                    stale += 1
            if bar is not None:
                elapsed = time.perf_counter() - start
                done = (PROGRESS_STEPS * _schedule_progress(cfg, epoch + 1, elapsed) if cfg.time_budget
                        else epoch + 1)
                bar.update(task, completed=done, losses=text, count=_progress_text(cfg, epoch + 1, elapsed))
            if cfg.checkpoint and (epoch + 1) % cfg.checkpoint_every == 0:
                save_atomic({"epoch": epoch + 1, "model": module.state_dict(), "optimizer": opt.state_dict()},
                            cfg.checkpoint)
            if cfg.patience is not None and val_data is not None and stale > cfg.patience:
                break
            if cfg.time_budget is not None and time.perf_counter() - start >= cfg.time_budget:
                break
    finally:
        if bar is not None:
            bar.stop()
    if best_state is not None:
        module.load_state_dict(best_state)
    if result.best_epoch < 0:
        result.best_epoch = result.epochs_run - 1
    if cfg.checkpoint:
        save_atomic({"epoch": result.epochs_run, "model": module.state_dict(), "optimizer": opt.state_dict()},
                    cfg.checkpoint)
    module.eval()
    result.seconds = time.perf_counter() - start
    return result
