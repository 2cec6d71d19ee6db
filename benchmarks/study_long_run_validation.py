"""Does ``validation > 0`` keep the best weights of a long cosine run whose test error jumps?

Trains DeLaN (or the feed-forward net) on the reacher's reference split (17 characters; ``validation`` of
them held out as whole trajectories) and records, after every epoch, the validation loss the training loop
computes and the test torque MSE on ``e``, ``q``, ``v`` (per-sample squared error summed over the joints,
averaged over samples, as ``benchmarks/bench_reacher_accuracy.py``). Prints the largest jumps of the test
error, the epoch whose weights the loop restored (the best validation loss), the test MSE of the restored
model, of the last epoch's weights and the lowest seen, and writes the per-epoch curves as CSV.

Usage::

    python benchmarks/study_long_run_validation.py [--model delan] [--epochs 3000] [--validation 0.12]
        [--seed 0] [--csv curve.csv] [--option JSON]

The data path is ``$SYSID_REFERENCE_DATA`` or ``../shared/data`` beside the repository.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import torch

import sysid
from sysid.identifiers import DeLaN, FeedForward

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_reacher_accuracy import data_path, load_split, test_mse  # noqa: E402


def recording(cls):
    """A subclass of identifier ``cls`` that records the test MSE once per epoch.

    Its loss, when evaluated without gradients (the training loop's validation pass, once per epoch), also
    appends the validation loss and the test MSE of the weights at that moment to ``self.curve``.
    """

    class Recording(cls):
        def __init__(self, robot, test, **config):
            super().__init__(robot, **config)
            self.test, self.curve, self._model = test, [], None

        def prepare(self, model, train_set, data):
            super().prepare(model, train_set, data)
            self._model = model

        def loss(self, model):
            inner = super().loss(model)

            def loss(module, batch):
                out = inner(module, batch)
                if not torch.is_grad_enabled():
                    self.curve.append({"val": float(out[0]), "test_mse": test_mse(self._model, self.test)})
                return out

            return loss

    Recording.__name__ = f"Recording{cls.__name__}"
    return Recording


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", choices=["delan", "ffnn"], default="delan")
    parser.add_argument("--epochs", type=int, default=3000)
    parser.add_argument("--validation", type=float, default=0.12)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--csv", default=None, help="write the per-epoch curve here")
    parser.add_argument("--option", default="{}", help="JSON of further identifier options")
    args = parser.parse_args(argv)
    path = data_path(None)
    if not path.is_file():
        sys.exit(f"reference data not found: {path} (set SYSID_REFERENCE_DATA)")
    robot = sysid.load_robot("reacher")
    train, test = load_split(path, robot)
    cls = recording(DeLaN if args.model == "delan" else FeedForward)
    ident = cls(robot, test, epochs=args.epochs, validation=args.validation, seed=args.seed,
                **json.loads(args.option))
    t0 = time.perf_counter()
    model = ident.fit(train)
    wall = time.perf_counter() - t0
    res = model.train_result
    curve = pd.DataFrame(ident.curve)
    curve.insert(0, "epoch", np.arange(len(curve)))
    curve["train_loss"] = [h["loss"] for h in res.history]
    if args.csv:
        curve.to_csv(args.csv, index=False)
    restored = test_mse(model, test)
    best = res.best_epoch
    t = curve["test_mse"].to_numpy()
    running_min = np.minimum.accumulate(t)
    jump = t[1:] / running_min[:-1]                      # test MSE over the best seen before it
    print(f"{args.model}, {args.epochs} epochs, validation {args.validation} (seed {args.seed}), "
          f"{len(train)} samples before the validation split, wall {wall:.0f} s "
          f"({1e3 * wall / args.epochs:.1f} ms/epoch)")
    print("largest test-MSE jumps (test MSE / lowest test MSE before it):")
    for i in np.argsort(jump)[::-1][:5]:
        e = i + 1
        print(f"  epoch {e:5d}: test {t[e]:.2e} (lowest before {running_min[e - 1]:.2e}, x{jump[i]:.0f}); "
              f"val {curve['val'][e]:.2e}")
    print(f"restored weights: epoch {best} (lowest validation loss {curve['val'][best]:.3e}); "
          f"test MSE of the restored model {restored:.3e} (recorded at that epoch {t[best]:.3e})")
    print(f"last epoch's weights: test MSE {t[-1]:.3e}; lowest test MSE seen {t.min():.3e} "
          f"(epoch {int(t.argmin())})")


if __name__ == "__main__":
    main(sys.argv[1:])
