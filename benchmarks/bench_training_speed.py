"""Training-step cost: a DeLaN step vs a feed-forward step, same width, batch 512, 1 and 2 threads.

One step = forward, loss, backward and Adam update, through the same loss functions the identifiers train
with (reacher, 2 DoF, float32). Prints ms/step and the ratio DeLaN / FFNN (target: <= 2.5).

Usage::

    python benchmarks/bench_training_speed.py [steps]
"""

from __future__ import annotations

import sys
import time

import torch

import sysid
from sysid.identifiers.delan import DELAN_DEFAULTS, _build_module, _loss_fn, _weights
from sysid.identifiers.ffnn import FFNN_DEFAULTS, FeedForwardModel, _loss
from sysid.identifiers.training import make_adam

BATCH = 512


def time_steps(module: torch.nn.Module, loss_fn, batch: dict[str, torch.Tensor], steps: int) -> float:
    """Wall time of one Adam step [ms]: the best of 7 runs of ``steps`` steps (robust to a busy machine)."""
    opt = make_adam(module, 1e-4)

    def step():
        loss, _ = loss_fn(module, batch)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    for _ in range(20):
        step()
    runs = []
    for _ in range(7):
        t0 = time.perf_counter()
        for _ in range(steps):
            step()
        runs.append((time.perf_counter() - t0) / steps * 1e3)
    return min(runs)


def main(argv: list[str]) -> None:
    steps = int(argv[1]) if len(argv) > 1 else 200
    robot = sysid.load_robot("reacher")
    g = torch.Generator().manual_seed(0)
    batch = {k: torch.randn(BATCH, 2, generator=g) for k in ("q", "qd", "qdd", "tau", "u")}
    torch.manual_seed(0)
    delan = _build_module(robot, DELAN_DEFAULTS).float()
    delan_loss = _loss_fn(*_weights(delan.mode, DELAN_DEFAULTS))
    ff = FeedForwardModel(robot, FFNN_DEFAULTS).module
    print(f"batch {BATCH}, hidden {DELAN_DEFAULTS['hidden']} (DeLaN {DELAN_DEFAULTS['activation']}, "
          f"FFNN {FFNN_DEFAULTS['activation']}), float32, best of 7 x {steps} steps")
    for threads in (1, 2):
        torch.set_num_threads(threads)
        t_de = time_steps(delan, delan_loss, batch, steps)
        t_ff = time_steps(ff, _loss, batch, steps)
        print(f"threads={threads}: DeLaN {t_de:.3f} ms/step   FFNN {t_ff:.3f} ms/step   ratio {t_de / t_ff:.2f}")


if __name__ == "__main__":
    main(sys.argv)
