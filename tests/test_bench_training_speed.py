"""benchmarks/bench_training_speed.py: the step-cost benchmark runs, and its loop mode measures what it says."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import pytest
from conftest import ROOT, load_benchmark

BENCH = ROOT / "benchmarks" / "bench_training_speed.py"


@pytest.fixture(scope="module")
def bench():
    return load_benchmark("bench_training_speed")


def test_loop_overhead_times_the_loop_and_the_bare_step(bench):
    r = bench.loop_overhead("reacher", 1, repeats=1)
    assert r["n"] == 2 and r["samples"] == 240 * 125 and r["scaled"] is False
    assert math.isfinite(r["loop"]) and math.isfinite(r["bare"]) and r["loop"] > 0 and r["bare"] > 0


@pytest.mark.parametrize("extra", [["--loop", "1"], ["2", "1", "--kernels"]])
def test_the_benchmark_runs_end_to_end(extra):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, str(BENCH), "--robots", "reacher", *extra], capture_output=True,
                          text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert ("ratio loop / bare" if "--loop" in extra else "kernels +") in proc.stdout
