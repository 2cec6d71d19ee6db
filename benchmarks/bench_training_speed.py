"""Training-step cost: a DeLaN step vs a feed-forward step, same width, batch 512, 1 and 2 threads.

One step = forward, loss, backward and Adam update (``zero_grad``, ``backward``, ``step``), through the same
loss functions and optimizer the identifiers train with (reacher, 2 DoF, float32, fused Adam where
available). Both nets have the same hidden widths. Each is warmed up, then timed in runs of ``steps`` steps,
DeLaN and FFNN runs interleaved. Prints the best ms/step of each and the ratio DeLaN / FFNN, taken as the
median over runs of the ratio of back-to-back runs: on a shared machine whose speed drifts during the
benchmark, the two best runs can come from different moments (their ratio is printed too, for reference),
while two runs measured back to back see the same machine. The target is DeLaN <= 2.5x FFNN.

Usage::

    python benchmarks/bench_training_speed.py [steps] [runs]
"""

from __future__ import annotations

import statistics
import sys
import time

import torch

import sysid
from sysid.identifiers import DeLaN, FeedForward
from sysid.identifiers.training import make_adam

BATCH = 512
TARGET = 2.5   #: DeLaN step / FFNN step


def make_step(module: torch.nn.Module, loss_fn, batch: dict[str, torch.Tensor]):
    """One training step of ``module`` (forward, loss, backward, Adam update), as a closure."""
    module.train()
    opt = make_adam(module, 1e-4)

    def step():
        loss, _ = loss_fn(module, batch)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    return step


def time_steps(steps_by_name: dict, steps: int, runs: int, warmup: int = 20):
    """Per name, the best wall time of one step [ms] over ``runs`` interleaved runs, and the per-run times.

    Each run has ``steps`` steps; run ``r`` of every name is measured back to back, so their ratio sees the same
    machine.
    """
    for step in steps_by_name.values():
        for _ in range(warmup):
            step()
    per_run: dict[str, list[float]] = {name: [] for name in steps_by_name}
    for _ in range(runs):
        for name, step in steps_by_name.items():
            t0 = time.perf_counter()
            for _ in range(steps):
                step()
            per_run[name].append((time.perf_counter() - t0) / steps * 1e3)
    return {name: min(t) for name, t in per_run.items()}, per_run


def main(argv: list[str]) -> None:
    steps = int(argv[1]) if len(argv) > 1 else 50
    runs = int(argv[2]) if len(argv) > 2 else 31
    robot = sysid.load_robot("reacher")
    g = torch.Generator().manual_seed(0)
    batch = {k: torch.randn(BATCH, 2, generator=g) for k in ("q", "qd", "qdd", "tau", "u")}
    # the identifiers' own untrained models (defaults, float32) and training losses
    identifiers = {"delan": DeLaN(robot), "ffnn": FeedForward(robot)}
    models = {name: ident.build_model() for name, ident in identifiers.items()}
    losses = {name: ident.loss(models[name]) for name, ident in identifiers.items()}
    cfg = {name: m.config for name, m in models.items()}
    if cfg["delan"]["hidden"] != cfg["ffnn"]["hidden"]:
        raise SystemExit(f"unfair comparison: DeLaN hidden {cfg['delan']['hidden']} vs FFNN {cfg['ffnn']['hidden']}")
    print(f"batch {BATCH}, hidden {cfg['delan']['hidden']} (DeLaN {cfg['delan']['activation']}, "
          f"FFNN {cfg['ffnn']['activation']}), {cfg['delan']['dtype']}, DeLaN mode {models['delan'].module.mode!r}, "
          f"{runs} interleaved runs x {steps} steps")
    previous = torch.get_num_threads()
    try:
        for threads in (1, 2):
            torch.set_num_threads(threads)
            t, per_run = time_steps({name: make_step(m.module, losses[name], batch) for name, m in models.items()},
                                    steps, runs)
            ratio = t["delan"] / t["ffnn"]
            paired = statistics.median(d / f for d, f in zip(per_run["delan"], per_run["ffnn"]))
            verdict = "met" if paired <= TARGET else "NOT met"
            print(f"threads={threads}: DeLaN {t['delan']:.3f} ms/step   FFNN {t['ffnn']:.3f} ms/step (best runs; "
                  f"their ratio {ratio:.2f})   ratio {paired:.2f} (median of back-to-back runs; "
                  f"target <= {TARGET}: {verdict})")
    finally:
        torch.set_num_threads(previous)


if __name__ == "__main__":
    main(sys.argv)
