"""Time of the whole report (diagnostics + figures + HTML) for a 7-DoF arm.

The arm is the Panda: 20 000 test samples, four models (exact, lr, lr-consistent, ffnn with 2 epochs; fitting
excluded).

The test data are ``--trajectories`` Fourier excitations of 10 s at 100 Hz (20 x 1000 samples), the training
data 4 more. The diagnostics run with :func:`sysid.diagnostics.run_all`'s defaults (the split, eigenvalues and
structure on 5000 random samples, the power balance on 5000 samples taken as the first samples of every
trajectory, the rollouts on the first 5 trajectories over their first 3 s; the torque error on every sample),
then :func:`sysid.report.build_report` draws the figures and writes the HTML. Prints the total, the split by
diagnostic and the ratio ``total / 60 s`` (the target: <= 1 passes). ``--legacy`` also times the diagnostics
with the settings before the report was sped up (every trajectory rolled out over its whole length, the power
balance on every sample) in the same run, and prints the speed-up over it (slow: minutes).

Thread settings: the numerical libraries' thread pools are printed (set ``OMP_NUM_THREADS`` etc. before the
run); Pinocchio's batched calls use ``Robot.num_threads`` (the CPU count) for batches of 64 or more.

    python benchmarks/bench_report.py [--trajectories 20] [--legacy] [--out /tmp/bench_report]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

TARGET_S = 60.0


def make_case(n_traj: int, seed: int = 0):
    """``(robot, train, test, models)``: the Panda, excitation data, the four fitted models."""
    import sysid
    from sysid.data.excitation import generate_excitation
    from sysid.identifiers.registry import make_identifier

    robot = sysid.load_robot("panda")
    train = generate_excitation(robot, count=4, duration=10.0, rate=100.0, seed=seed + 1)
    test = generate_excitation(robot, count=n_traj, duration=10.0, rate=100.0, seed=seed + 2)
    models = [make_identifier(name, robot, **opts).fit(train)
              for name, opts in [("exact", {}), ("lr", {}), ("lr-consistent", {}), ("ffnn", {"epochs": 2})]]
    return robot, train, test, models


def time_report(robot, train, test, models, out: Path, **options) -> dict[str, float]:
    """Seconds of each diagnostic, of the figures + HTML, and the total."""
    from sysid.diagnostics import run_all, summary_table
    from sysid.report import build_report

    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    tables = run_all(models, test, robot, train=train, timings=timings, **options)
    tables = {"summary": summary_table(tables), **tables}
    t1 = time.perf_counter()
    build_report(out, models, test, robot, tables, {"robot": robot.name}, train=train)
    t2 = time.perf_counter()
    return {**timings, "diagnostics": t1 - t0, "figures + HTML": t2 - t1, "total": t2 - t0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trajectories", type=int, default=20, help="test trajectories of 1000 samples")
    parser.add_argument("--legacy", action="store_true", help="also time the settings before the speed-up")
    parser.add_argument("--out", type=Path, default=None, help="report folder (default: a temporary one)")
    args = parser.parse_args()
    import torch

    threads = {k: os.environ.get(k, "unset") for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    t0 = time.perf_counter()
    robot, train, test, models = make_case(args.trajectories)
    print(f"robot {robot.name} (nv = {robot.nv}), test {len(test)} samples in {len(test.trajectory_ids)} "
          f"trajectories, models {[m.name for m in models]}; data + fits {time.perf_counter() - t0:.1f} s (excluded)")
    print(f"threads: {threads}, torch {torch.get_num_threads()}, Pinocchio pool {robot.num_threads}, "
          f"CPUs {os.cpu_count()}")
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        t = time_report(robot, train, test, models, out)
        print(f"\n{'part':<16} {'seconds':>8}")
        for k, v in t.items():
            print(f"{k:<16} {v:8.2f}")
        print(f"\nratio total / target {TARGET_S:.0f} s = {t['total'] / TARGET_S:.2f} (<= 1: target met)")
        if args.legacy:
            legacy = time_report(robot, train, test, models, out, max_trajectories=None, rollout_horizon=None,
                                 power_samples=None)
            print(f"legacy settings (all trajectories over their whole length, power on every sample): "
                  f"total {legacy['total']:.1f} s (rollout {legacy['rollout']:.1f} s, power {legacy['power']:.1f} s); "
                  f"speed-up {legacy['total'] / t['total']:.1f}x")


if __name__ == "__main__":
    main()
