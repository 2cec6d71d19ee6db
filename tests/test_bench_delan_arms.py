"""benchmarks/bench_delan_arms.py, the arms' held-out benchmark: its data protocol, and one tiny run end to end."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, load_benchmark

import sysid

BENCH = ROOT / "benchmarks" / "bench_delan_arms.py"


@pytest.fixture(scope="module")
def bench():
    return load_benchmark("bench_delan_arms")


def test_test_trajectories_have_their_own_count_and_rate(bench):
    """``test_count`` trajectories of seed 1 at ``test_rate``; the training ones of seed 0 at ``rate``."""
    ur5 = sysid.load_robot("ur5")
    train, test = bench.make_data(ur5, 3, 2.0, 10.0, 3, amplitude=0.25, test_rate=40.0, test_count=2)
    assert len(train) == 3 * 20 and len(test) == 2 * 80
    assert test.meta["rate"] == 40.0 and train.meta["rate"] == 10.0
    # another seed: the test curves are not the training curves
    assert not np.allclose(test.q[:20], train.q[:20])
    # defaults: one test trajectory at the training rate, as before the options existed
    _, test1 = bench.make_data(ur5, 1, 2.0, 10.0, 3, amplitude=0.25)
    assert len(test1) == 20 and test1.meta["rate"] == 10.0


def test_the_training_data_seed_changes_the_training_curves_only(bench):
    """``data_seed`` draws other training curves; the held-out ones stay those of seed 1, which it may not take."""
    ur5 = sysid.load_robot("ur5")
    train0, test0 = bench.make_data(ur5, 2, 1.0, 10.0, 3, amplitude=0.25)
    train2, test2 = bench.make_data(ur5, 2, 1.0, 10.0, 3, amplitude=0.25, data_seed=2)
    assert train2.meta["seed"] == 2 and not np.allclose(train2.q, train0.q)
    np.testing.assert_array_equal(test2.q, test0.q)
    with pytest.raises(ValueError, match="held-out"):
        bench.make_data(ur5, 2, 1.0, 10.0, 3, amplitude=0.25, data_seed=bench.TEST_SEED)


def test_a_tiny_run_writes_its_protocol_to_the_json_line(tmp_path):
    out = tmp_path / "runs.jsonl"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.run([sys.executable, str(BENCH), "--robot", "ur5", "--budget", "0.5", "--count", "2",
                           "--duration", "1", "--rate", "10", "--test-rate", "20", "--test-count", "2",
                           "--amplitude", "0.25", "--no-ffnn", "--json", str(out), "--tag", "tiny",
                           "--data-seed", "3"],
                          capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "test 40 samples (2 trajectories, seed 1)" in proc.stdout
    assert "at 10 Hz, 5 harmonics, seed 3)" in proc.stdout
    line = json.loads(out.read_text().splitlines()[-1])
    assert (line["count"], line["rate"], line["test_rate"], line["test_count"], line["duration"]) == (2, 10.0, 20.0,
                                                                                                      2, 1.0)
    assert line["data_seed"] == 3
    assert len(line["delan"]["test_rel"]) == 6 and np.all(np.isfinite(line["delan"]["test_rel"]))


def test_the_held_out_seed_is_refused_as_the_training_seed():
    proc = subprocess.run([sys.executable, str(BENCH), "--robot", "ur5", "--data-seed", "1"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "--data-seed 1 is the held-out trajectories' seed" in proc.stderr
