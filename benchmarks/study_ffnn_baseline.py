"""One-factor-at-a-time study of the feed-forward baseline (``benchmarks/results/ffnn_baseline.md``).

Each row trains :class:`sysid.identifiers.FeedForward` with the options given over a base configuration and
prints the held-out score, mean over seeds, and the mean wall time of one fit. Problems (``--problem``):

* ``reacher``: the reference split of ``delan_characters.npz`` (train on 17 characters, test on ``e``, ``q``,
  ``v``); score: test torque MSE, the per-sample squared error summed over the joints, averaged over samples
  [N^2 m^2] (as ``benchmarks/bench_reacher_accuracy.py``).
* ``cartpole``: the paper's Table 1 protocol (``sysid.experiments.paper.cartpole_table_tasks``: 10 MPC
  trajectories per task type at 20 Hz, ``generate_cartpole(seed=0)``; per held-out type, 5 random
  trajectories of each other type to train on); score: test MSE of ``u`` per held-out type.
* ``ur5``, ``panda``: ``generate_excitation(robot, count=4, duration=20, rate=100, seed=0)`` (5-harmonic
  Fourier excitations within the limits, exact RNEA torques), train on the first 3, test on the 4th; score:
  held-out torque RMSE over the torque's std, per joint, averaged over the joints.

Usage::

    python benchmarks/study_ffnn_baseline.py [--problem reacher] [--base JSON] [--seeds 0,1,2]
        VARIANT_JSON [VARIANT_JSON ...]

``--base`` is a JSON object of options every row starts from (default: the identifier's defaults);
each ``VARIANT_JSON`` is a JSON object of options over it (``{}``: the base itself); the study-only key
``"_norm"`` (``"both"``, ``"inputs"``, ``"outputs"``, ``"none"``) says which of the net's input and output
are standardized. Rows go to stdout as markdown. The reference data is read from ``$SYSID_REFERENCE_DATA``
or ``../shared/data`` beside the repository; generated data is cached in ``--cache`` (default a folder in the
system's temporary directory).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

import sysid
from sysid.data import Dataset
from sysid.identifiers import FeedForward

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_reacher_accuracy import data_path, load_split, test_mse  # noqa: E402

_PREPARE = FeedForward.prepare

#: ``(label, train, test)`` cells of a problem for a seed.
Cells = Callable[[int], list[tuple[str, Dataset, Dataset]]]


def _prepare(norm: str):
    """``FeedForward.prepare`` standardizing only the inputs, only the outputs, both or neither."""

    def prepare(self, model, train_set, data):
        _PREPARE(self, model, train_set, data)
        m = model.module
        if norm in ("outputs", "none"):
            m.x_mean.zero_()
            m.x_std.fill_(1.0)
        if norm in ("inputs", "none"):
            m.u_mean.zero_()
            m.u_std.fill_(1.0)

    return prepare


def rel_rmse(model, test: Dataset) -> float:
    """Held-out torque RMSE over the torque's std, per joint, averaged over the joints."""
    err = model.predict(test.q, test.qd, test.qdd).u - test.u
    return float(np.mean(np.sqrt((err ** 2).mean(0)) / test.u.std(0)))


def problem(name: str, cache: Path) -> tuple[object, Cells, Callable]:
    """``(robot, cells, score)`` of a problem (module docstring)."""
    robot = sysid.load_robot(name)
    if name == "reacher":
        path = data_path(None)
        if not path.is_file():
            sys.exit(f"reference data not found: {path} (set SYSID_REFERENCE_DATA)")
        train, test = load_split(path, robot)
        return robot, lambda seed: [("e,q,v", train, test)], test_mse
    cache.mkdir(parents=True, exist_ok=True)
    if name == "cartpole":
        from sysid.data import generate_cartpole
        from sysid.experiments.paper import cartpole_table_tasks

        path = cache / "cartpole_20hz_pool10.parquet"
        if not path.is_file():
            generate_cartpole(robot, count=10, seed=0, rate=20.0).save(path)
        data = Dataset.load(path, robot)

        def cells(seed: int) -> list[tuple[str, Dataset, Dataset]]:
            tasks = cartpole_table_tasks(data, str(path), [seed], ["ffnn"], 200, 5)
            return [(t["held_out"], data.select(trajectories=t["train"]), data.select(trajectories=t["test"]))
                    for t in tasks]

        return robot, cells, lambda model, test: float(((model.predict(test.q, test.qd, test.qdd).u - test.u)
                                                         ** 2).sum(1).mean())
    from sysid.data import generate_excitation

    path = cache / f"{name}_fourier_4x20s_100hz.parquet"
    if not path.is_file():
        generate_excitation(robot, count=4, duration=20.0, rate=100.0, seed=0).save(path)
    data = Dataset.load(path, robot)
    ids = data.trajectory_ids
    train, test = data.select(trajectories=ids[:3]), data.select(trajectories=ids[3:])
    return robot, lambda seed: [("held-out", train, test)], rel_rmse


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problem", choices=["reacher", "cartpole", "ur5", "panda"], default="reacher")
    parser.add_argument("--base", default="{}", help="JSON options every row starts from")
    parser.add_argument("--seeds", default="0", help="comma-separated seeds")
    parser.add_argument("--cache", default=str(Path(tempfile.gettempdir()) / "sysid_ffnn_study"))
    parser.add_argument("variants", nargs="+", help="JSON options over the base, one row each")
    args = parser.parse_args(argv)
    robot, cells, score = problem(args.problem, Path(args.cache))
    base = json.loads(args.base)
    seeds = [int(s) for s in args.seeds.split(",")]
    labels = [c[0] for c in cells(seeds[0])]
    print(f"problem {args.problem}; base {json.dumps(base)}; seeds {seeds}", flush=True)
    print(f"| variant | {' | '.join(labels)} | per seed | train loss (last epoch) | wall [s] per fit |")
    print("|---|" + "---|" * len(labels) + "---|---|---|", flush=True)
    for text in args.variants:
        opts = {**base, **json.loads(text)}
        FeedForward.prepare = _prepare(opts.pop("_norm", "both"))
        scores: dict[str, list[float]] = {label: [] for label in labels}
        walls, losses = [], []
        for seed in seeds:
            for label, train, test in cells(seed):
                t0 = time.perf_counter()
                model = FeedForward(robot, **{**opts, "seed": seed}).fit(train)
                walls.append(time.perf_counter() - t0)
                scores[label].append(score(model, test))
                losses.append(model.train_result.history[-1]["loss"])
        means = " | ".join(f"{np.mean(v):.3g}" for v in scores.values())
        per_seed = "; ".join(" ".join(f"{x:.2g}" for x in v) for v in scores.values())
        print(f"| `{text}` | {means} | {per_seed} | {np.mean(losses):.2e} | {np.mean(walls):.1f} |", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
