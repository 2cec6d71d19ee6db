"""sysid.experiments.sweep: parallel, resumable sweeps (dask LocalCluster, local pool, serial)."""

from __future__ import annotations

import json
import math
import os
import warnings

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from sysid.experiments.sweep import (
    SweepError,
    SweepWarning,
    _demo_task,
    read_results,
    results_paths,
    run_sweep,
    summarize,
    task_key,
)

VALUE_COLS = ["key", "status", "x", "seed", "value", "neg", "error"]


def _tasks(n: int, **extra) -> list[dict]:
    return [{"x": i, "seed": i % 2, **extra} for i in range(n)]


def _calls(marker_dir, key: str) -> int:
    return len(list(marker_dir.glob(f"{key}.*.call")))


def _values(df: pd.DataFrame) -> pd.DataFrame:
    cols = [c for c in VALUE_COLS if c in df.columns]
    return df[cols].sort_values("key").reset_index(drop=True)


@pytest.fixture(scope="module")
def dask_run(tmp_path_factory):
    """A tiny sweep (5 tasks, one failing) on a two-worker LocalCluster."""
    path = tmp_path_factory.mktemp("dask") / "sweep"
    tasks = [*_tasks(4), {"key": "bad", "x": 9, "fail": True}]
    df = run_sweep(tasks, _demo_task, path, executor="dask", n_workers=2, threads_per_worker=1)
    return tasks, path, df


def test_task_key_is_a_stable_content_hash():
    a, b = {"model": "delan", "seed": 1}, {"seed": 1, "model": "delan"}
    assert task_key(a) == task_key(b) and len(task_key(a)) == 12
    assert task_key({"model": "delan", "seed": 2}) != task_key(a)
    assert task_key({"key": "mine", "seed": 1}) == "mine"
    with pytest.raises(SweepError):
        task_key({"x": object()})
    with pytest.raises(SweepError, match="same key"):
        run_sweep([{"x": 1}, {"x": 1}], _demo_task, "unused_dir", executor="serial")  # raises first


def test_dask_local_cluster_sweep(dask_run):
    tasks, path, df = dask_run
    assert list(df["key"]) == [task_key(t) for t in tasks]   # task order
    ok = df[df["status"] == "ok"]
    assert len(ok) == 4
    assert list(ok["value"]) == [t["x"] ** 2 + t["seed"] for t in tasks[:4]]
    assert ok["error"].isna().all()
    assert ok["pid"].nunique() <= 2 and os.getpid() not in set(ok["pid"])   # ran in worker processes
    # the error row: recorded, one line, did not stop the sweep
    bad = df.set_index("key").loc["bad"]
    assert bad["status"] == "error" and bad["error"] == "ValueError: demo task bad asked to fail"
    assert math.isnan(bad["value"])
    # the files: one JSON line per task, and a tidy CSV with a header
    log, csv = results_paths(path)
    lines = log.read_text().splitlines()
    assert len(lines) == 5 and all(json.loads(line)["key"] for line in lines)
    tidy = pd.read_csv(csv)
    assert set(tidy["key"]) == set(df["key"]) and {"status", "value", "error", "elapsed_s"} <= set(tidy)
    pd.testing.assert_frame_equal(_values(read_results(path)), _values(df))


def test_dask_on_an_existing_cluster(tmp_path):
    from distributed import Client, LocalCluster

    tasks = _tasks(3)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=50) as cluster, Client(cluster, set_as_default=False) as client:
        by_client = run_sweep(tasks, _demo_task, tmp_path / "c", executor="dask", scheduler=client)
        assert client.status == "running"   # a client we were given stays open
        by_address = run_sweep(tasks, _demo_task, tmp_path / "a", executor="dask",
                               scheduler=cluster.scheduler_address)
        by_cluster = run_sweep(tasks, _demo_task, tmp_path / "k", executor="dask", scheduler=cluster)
        worker_pids = set(client.run(os.getpid).values())
    for df in (by_client, by_address, by_cluster):
        assert list(df["value"]) == [0, 2, 4] and set(df["pid"]) == worker_pids


def test_executors_agree(dask_run, tmp_path):
    tasks, _, df_dask = dask_run
    df_local = run_sweep(tasks, _demo_task, tmp_path / "local.jsonl", executor="local", n_workers=2)
    df_serial = run_sweep(tasks, _demo_task, tmp_path / "serial.csv", executor="serial")
    assert os.getpid() not in set(df_local["pid"]) and set(df_serial["pid"]) == {os.getpid()}
    for df in (df_local, df_serial):
        pd.testing.assert_frame_equal(_values(df), _values(df_dask))


def test_local_workers_limit_torch_threads(tmp_path):
    tasks = [{"x": 1, "torch_threads": True}, {"x": 2, "torch_threads": True}]
    df = run_sweep(tasks, _demo_task, tmp_path, executor="local", n_workers=1, threads_per_worker=1)
    assert list(df["status"]) == ["ok", "ok"] and list(df["torch_threads"]) == [1, 1]
    assert df["pid"].nunique() == 1 and os.getpid() not in set(df["pid"])


def test_resume_skips_finished_and_reruns_failed(tmp_path):
    markers = tmp_path / "markers"
    tasks = _tasks(6, marker_dir=str(markers))
    tasks[4]["fail"] = True
    keys = [task_key(t) for t in tasks]
    path = tmp_path / "run"
    first = run_sweep(tasks[:3], _demo_task, path, executor="serial")
    assert len(first) == 3 and (first["status"] == "ok").all()
    full = run_sweep(tasks, _demo_task, path, executor="local", n_workers=2)
    assert list(full["key"]) == keys and list(full["status"]) == ["ok"] * 4 + ["error", "ok"]
    assert [_calls(markers, k) for k in keys] == [1] * 6   # the first half was not recomputed
    same = ["key", "x", "value", "pid", "elapsed_s", "finished_at"]   # the old rows, not recomputed
    pd.testing.assert_frame_equal(full.loc[:2, same], first[same], check_dtype=False)
    # a third run only retries the failed task
    again = run_sweep(tasks, _demo_task, path, executor="serial")
    assert [_calls(markers, k) for k in keys] == [1, 1, 1, 1, 2, 1]
    assert len(again) == 6 and again.loc[4, "attempts"] == 1
    log, _ = results_paths(path)
    assert len(log.read_text().splitlines()) == 7   # 6 rows + the rerun of the failed task


def test_retries(tmp_path):
    markers = tmp_path / "m"
    task = {"key": "flaky", "x": 2, "fail_first": 2, "marker_dir": str(markers)}
    df = run_sweep([task], _demo_task, tmp_path / "a", executor="serial", retries=1)
    assert df.loc[0, "status"] == "error" and df.loc[0, "attempts"] == 2
    assert df.loc[0, "error"] == "RuntimeError: demo task flaky fails on call 2"
    df = run_sweep([task], _demo_task, tmp_path / "a", executor="serial", retries=1)   # 3rd call succeeds
    assert df.loc[0, "status"] == "ok" and df.loc[0, "attempts"] == 1 and df.loc[0, "value"] == 4


def test_corrupt_last_line_is_ignored_with_a_warning(tmp_path):
    tasks = _tasks(3)
    path = tmp_path / "r.jsonl"
    run_sweep(tasks[:2], _demo_task, path, executor="serial")
    with open(path, "ab") as f:   # an interrupted write of the third row
        f.write(b'{"key": "' + task_key(tasks[2]).encode() + b'", "status": "o')
    with pytest.warns(SweepWarning, match="partially written last line"):
        df = run_sweep(tasks, _demo_task, path, executor="serial")
    assert list(df["status"]) == ["ok"] * 3 and list(df["value"]) == [0, 2, 4]
    lines = path.read_text().splitlines()
    assert len(lines) == 3 and all(json.loads(line) for line in lines)   # the partial line is gone
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(read_results(path)) == 3


def test_bad_arguments(tmp_path):
    with pytest.raises(SweepError, match="executor"):
        run_sweep([], _demo_task, tmp_path, executor="threads")
    with pytest.raises(SweepError, match="scheduler"):
        run_sweep([], _demo_task, tmp_path, executor="local", scheduler="tcp://localhost:8786")
    with pytest.raises(SweepError, match="n_workers"):
        run_sweep([], _demo_task, tmp_path, n_workers=0)
    with pytest.raises(SweepError, match="pickled"):
        run_sweep([{"x": 1}], lambda t: {}, tmp_path / "l", executor="local")
    assert run_sweep([], _demo_task, tmp_path / "empty", executor="dask").empty


def test_summarize_matches_a_hand_computation():
    df = pd.DataFrame({"model": ["a"] * 4 + ["b"] * 3 + ["c", "a"],
                       "status": ["ok"] * 8 + ["error"],
                       "mse": [1.0, 2.0, 4.0, 7.0, 3.0, 3.5, 2.5, 5.0, 100.0]})
    s = summarize(df, by="model", metric="mse").set_index("model")
    x = np.array([1.0, 2.0, 4.0, 7.0])
    half = stats.t.ppf(0.975, 3) * x.std(ddof=1) / np.sqrt(4)
    assert s.loc["a", "count"] == 4   # the error row does not count
    assert s.loc["a", "mean"] == pytest.approx(3.5)
    assert s.loc["a", "std"] == pytest.approx(x.std(ddof=1))
    assert s.loc["a", "ci95"] == pytest.approx(half)
    assert s.loc["a", "ci95"] == pytest.approx(3.182446305 * 2.6457513 / 2, rel=1e-6)
    assert (s.loc["a", "ci_low"], s.loc["a", "ci_high"]) == pytest.approx((3.5 - half, 3.5 + half))
    assert s.loc["b", "ci95"] == pytest.approx(stats.t.ppf(0.975, 2) * 0.5 / np.sqrt(3))
    assert s.loc["c", "count"] == 1 and math.isnan(s.loc["c", "ci95"])
    two = summarize(df, by=["model", "status"], metric="mse")
    assert list(two.columns[:2]) == ["model", "status"]
    with pytest.raises(SweepError):
        summarize(df, by="nope", metric="mse")
