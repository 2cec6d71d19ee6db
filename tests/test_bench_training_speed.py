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


@pytest.mark.parametrize("extra", [["--loop", "1"], ["2", "1", "--kernels", "--breakdown"]])
def test_the_benchmark_runs_end_to_end(extra):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, str(BENCH), "--robots", "reacher", *extra], capture_output=True,
                          text=True, env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert ("ratio loop / bare" if "--loop" in extra else "kernels +") in proc.stdout
    if "--breakdown" in extra:
        assert "matrix products alone" in proc.stdout and "what the batch of 512 adds" in proc.stdout


def test_breakdown_counts_the_ffnn_products_multiply_adds(bench):
    """The FFNN's recorded products are its layers' forward and backward products, counted by hand."""
    b = bench.breakdown("reacher", 1, 1)
    robot = bench.sysid.load_robot("reacher")
    linears = [m for m in bench.FeedForward(robot).build_model().module.modules()
               if isinstance(m, bench.torch.nn.Linear)]
    fwd = sum(m.in_features * m.out_features for m in linears)
    # forward and weight gradients of every layer; input gradients of all but the first (the data need none)
    first = linears[0].in_features * linears[0].out_features
    assert b["ffnn"]["products"]["macs"] == bench.BATCH * (3 * fwd - first)
    for name in ("delan", "ffnn"):
        r = b[name]
        # times only: how they compare is the benchmark's figure, not a test's (a shared machine makes any order)
        assert r["products"]["count"] > 0
        for value in (r["products"]["ms"], r["step"], r["small"], r["forward"], r["backward"], r["update"]):
            assert math.isfinite(value)
        assert r["products"]["ms"] > 0 and r["step"] > 0 and r["small"] > 0
    assert b["delan"]["products"]["macs"] > b["ffnn"]["products"]["macs"]
