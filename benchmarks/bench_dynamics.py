"""Throughput of batched inverse dynamics against a plain per-sample loop over ``pin.rnea``.

Prints samples/s of ``Robot.inverse_dynamics`` (Pinocchio's ``rneaInParallel`` over a ModelPool) and of a
Python loop calling ``pin.rnea`` once per sample, measured in the same run, and their ratio.

    python benchmarks/bench_dynamics.py [--reacher 1000000] [--panda 100000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pinocchio as pin

import sysid


def best_of(fn, repeats: int = 3) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def bench(name: str, n: int, loop_n: int) -> float:
    robot = sysid.load_robot(name)
    rng = np.random.default_rng(0)
    lo, hi = np.maximum(robot.position_limits[0], -np.pi), np.minimum(robot.position_limits[1], np.pi)
    q = rng.uniform(lo, hi, size=(n, robot.nq))
    qd, qdd = rng.normal(size=(n, robot.nv)), rng.normal(size=(n, robot.nv))
    robot.inverse_dynamics(q[:1000], qd[:1000], qdd[:1000])  # warm the pool
    t_batch = best_of(lambda: robot.inverse_dynamics(q, qd, qdd))
    model, data = robot.model, robot.model.createData()

    def loop():
        for k in range(loop_n):
            pin.rnea(model, data, q[k], qd[k], qdd[k])

    t_loop = best_of(loop) * n / loop_n  # the loop is timed on a slice, scaled to n samples
    check = np.array([pin.rnea(model, data, q[k], qd[k], qdd[k]) for k in range(100)])
    assert np.allclose(check, robot.inverse_dynamics(q[:100], qd[:100], qdd[:100]))
    ratio = t_loop / t_batch
    print(f"{name:8s} n={n:>8d}  batched {n / t_batch:12,.0f} samples/s   pin.rnea loop {n / t_loop:12,.0f} "
          f"samples/s   speed-up x{ratio:.2f}  (threads={robot.num_threads})")
    return ratio


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reacher", type=int, default=1_000_000)
    parser.add_argument("--panda", type=int, default=100_000)
    args = parser.parse_args()
    ratios = [bench("reacher", args.reacher, min(args.reacher, 200_000)), bench("panda", args.panda, args.panda)]
    print("batched not slower than the loop:", all(r >= 1.0 for r in ratios))


if __name__ == "__main__":
    main()
