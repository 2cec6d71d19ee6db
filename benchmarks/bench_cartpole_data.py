"""Benchmark: generate the paper's cartpole data set (4 task types x 5 trajectories, 20 Hz) by MPC.

Prints the wall time, trajectories per second and the ratio to the 60 s target.

    python benchmarks/bench_cartpole_data.py [--count 5] [--rate 20] [--seed 0] [--workers 1]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import sysid
from sysid.data.cartpole import TASK_TYPES, generate_cartpole

TARGET_S = 60.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=5, help="trajectories per task type")
    ap.add_argument("--rate", type=float, default=20.0, help="sample rate [Hz]")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=1, help="processes")
    args = ap.parse_args()

    robot = sysid.load_robot("cartpole")
    t0 = time.perf_counter()
    ds = generate_cartpole(robot, count=args.count, rate=args.rate, seed=args.seed, workers=args.workers)
    wall = time.perf_counter() - t0

    n = ds.n_trajectories
    info = ds.meta["info"]
    attempts = sum(v["attempt"] for v in info.values())
    sat = np.mean([v["saturated_fraction"] for v in info.values()])
    dur = np.array([v["task"]["duration"] for v in info.values()])
    print(f"cartpole MPC data set: {len(TASK_TYPES)} types x {args.count} trajectories at {args.rate:g} Hz "
          f"({n} trajectories, {len(ds)} samples, {dur.sum():.1f} s simulated, durations "
          f"{dur.min():.1f}-{dur.max():.1f} s), workers={args.workers}, cpus={os.cpu_count()}, "
          f"load avg {os.getloadavg()[0]:.2f}")
    print(f"redraws after a missed goal: {attempts}; mean saturated fraction: {sat:.3f}")
    print(f"wall time: {wall:.2f} s   trajectories/s: {n / wall:.3f}   "
          f"target {TARGET_S:.0f} s: ratio {wall / TARGET_S:.2f} ({'met' if wall <= TARGET_S else 'MISSED'})")


if __name__ == "__main__":
    main()
