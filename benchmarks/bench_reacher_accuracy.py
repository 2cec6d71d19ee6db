"""Accuracy and time-to-accuracy of DeLaN, the feed-forward net and linear regression on the character split.

Train on 17 characters of ``delan_characters.npz``, test on ``e``, ``q``, ``v``; the test torque MSE is the
per-sample squared error summed over the joints, averaged over samples [N^2 m^2]. The feed-forward net is also
run with its former defaults (ReLU, batch 512) as the baseline of its ratio, and held against the reference
implementation's JAX feed-forward net (6.2e-4, mean of its 10 shipped seeds;
``benchmarks/results/ffnn_baseline.md``).

Usage::

    python benchmarks/bench_reacher_accuracy.py [path/to/delan_characters.npz or its folder]

The data path is the argument, else ``$SYSID_REFERENCE_DATA``, else ``../shared/data`` beside the repository.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import sysid
from sysid.data import Dataset, read_delan_characters, reference_split
from sysid.identifiers import DeLaN, FeedForward, LinearRegression

#: test torque MSE of the reference implementation's JAX feed-forward net on this split (mean of its 10 seeds).
REFERENCE_FFNN = 6.2e-4


def data_path(arg: str | None) -> Path:
    p = Path(arg or os.environ.get("SYSID_REFERENCE_DATA")
             or Path(__file__).resolve().parents[1].parent / "shared" / "data")
    return p / "delan_characters.npz" if p.is_dir() else p


def load_split(path: Path, robot) -> tuple[Dataset, Dataset]:
    """``(train, test)`` of the reference split: 17 characters, and ``e``, ``q``, ``v``."""
    return reference_split(read_delan_characters(path, robot))


def test_mse(model, test: Dataset) -> float:
    pred = model.predict(test.q, test.qd, test.qdd)
    return float(((pred.u - test.u) ** 2).sum(axis=1).mean())


def run(name: str, identifier, train: Dataset, test: Dataset) -> float:
    t0, c0 = time.perf_counter(), time.process_time()
    model = identifier.fit(train)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    mse = test_mse(model, test)
    ep = model.config.get("epochs", 0)
    per_epoch = f"  ({1e3 * wall / ep:.1f} ms/epoch)" if ep else ""
    print(f"{name:<30s} epochs={ep:5d}  test MSE={mse:.3e}  wall={wall:6.2f} s  cpu={cpu:6.2f} s{per_epoch}",
          flush=True)
    return mse


def main(argv: list[str]) -> None:
    path = data_path(argv[1] if len(argv) > 1 else None)
    if not path.is_file():
        sys.exit(f"reference data not found: {path} (pass a path or set SYSID_REFERENCE_DATA)")
    robot = sysid.load_robot("reacher")
    train, test = load_split(path, robot)
    print(f"train {len(train)} samples ({len(train.kinds)} characters), test {len(test)} samples {test.kinds}; "
          f"training threads: 1 (identifier default); wall includes data conversion, not the test prediction")
    ff = run("FFNN (defaults, 200 ep)", FeedForward(robot), train, test)
    ff_old = run("FFNN (old: ReLU, batch 512)", FeedForward(robot, activation="relu", batch_size=512), train, test)
    print(f"FFNN defaults vs the old ones: {ff_old / ff:.1f}x lower test MSE; <= {REFERENCE_FFNN:.1e} (the "
          f"reference JAX feed-forward net, mean of its 10 seeds): {ff <= REFERENCE_FFNN}")
    de = run("DeLaN (defaults, 200 ep)", DeLaN(robot), train, test)
    print(f"DeLaN beats FFNN at 200 epochs: {de < ff}")
    long_epochs = int(os.environ.get("SYSID_LONG_EPOCHS", "600"))
    mse = run(f"DeLaN (defaults, {long_epochs} ep)", DeLaN(robot, epochs=long_epochs), train, test)
    print(f"DeLaN long run <= 1.6e-3: {mse <= 1.6e-3}")
    run(f"FFNN (defaults, {long_epochs} ep)", FeedForward(robot, epochs=long_epochs), train, test)
    run("linear regression (OLS)", LinearRegression(robot), train, test)
    run("linear regression (consistent)", LinearRegression(robot, method="consistent"), train, test)


if __name__ == "__main__":
    main(sys.argv)
