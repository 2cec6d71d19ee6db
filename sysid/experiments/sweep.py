"""A resumable, parallel runner of independent fits (a *sweep*).

A sweep is a list of *tasks*. A task is a JSON-serializable ``dict`` of arbitrary fields (model, split,
seed, epochs, ...) with a unique string ``"key"``; when a task has no ``"key"``, :func:`task_key` derives
one from its content (a short hash of its sorted JSON). A *task function* ``fn(task) -> dict`` fits one
task and returns a result row (metrics, ...). ``fn`` must be a top-level, importable function so that it
pickles to worker processes by reference; on a remote Dask cluster the workers must be able to import its
module (install ``sysid`` and your own module in the workers' environment).

:func:`run_sweep` runs the tasks on one of three executors:

``"local"``
    The machine's cores, without Dask: a :class:`concurrent.futures.ProcessPoolExecutor` with the
    ``"spawn"`` start method (safe with torch's thread pools), rows collected with ``as_completed``.
``"dask"``
    :mod:`dask.distributed`: a new ``LocalCluster(processes=True)`` by default, or the cluster given as
    ``scheduler``, which may be a scheduler address (``"tcp://host:8786"``), an existing
    :class:`distributed.Client`, or a cluster object such as a ``dask_jobqueue.SLURMCluster``.
    For an HPC batch system::

        from dask_jobqueue import SLURMCluster
        cluster = SLURMCluster(cores=1, memory="4GB", walltime="02:00:00")
        cluster.scale(jobs=20)
        run_sweep(tasks, fit_one, "runs/sweep1", executor="dask", scheduler=cluster)

``"serial"``
    An in-process loop, for debugging (breakpoints and tracebacks work; torch's thread count is left
    alone).

Results on disk
    Each finished task is appended at once, as one JSON line, to the durable log ``results.jsonl`` (the
    line is written in one call, flushed and ``fsync``-ed, so an interruption loses at most the line being
    written). JSON lines tolerate rows whose columns differ (e.g. an error row has no metrics). When the
    sweep ends — normally or not — a tidy ``results.csv`` (header, one row per key, the latest record) is
    rewritten atomically beside the log from the whole log. ``results_path`` names either the log
    (``*.jsonl``), the CSV (``*.csv``; the log is the ``.jsonl`` beside it) or a directory (which holds
    ``results.jsonl`` and ``results.csv``).

Resuming
    Tasks whose key already has an ``status == "ok"`` row in the log are skipped, so rerunning an
    interrupted sweep with the same task list only runs what is missing. Failed tasks (``"error"`` rows)
    are run again. An unterminated, unparsable last line (a write cut by an interruption) is dropped with
    a warning (:class:`SweepWarning`); other unparsable lines are skipped with a warning. Fits running
    when a sweep is interrupted are lost and rerun on resume. Only one sweep should write a given log at a
    time (nothing locks it).

Worker failures
    An exception in ``fn`` becomes an ``"error"`` row on the worker. If a worker process dies (segfault,
    out of memory), ``"local"`` records ``BrokenProcessPool`` error rows for the tasks still unfinished in
    the pool, and Dask reschedules the task on another worker and, after repeated deaths, records a
    ``KilledWorker`` error row; either way the rows are rerun on resume.

Threads
    Each ``"local"`` or ``"dask"`` worker limits torch to ``threads_per_worker`` intra-op threads
    (``torch.set_num_threads``, or ``OMP_NUM_THREADS`` before the task first imports torch), so that
    ``n_workers`` fits do not oversubscribe the cores.

The log and the CSV (reading, repairing, summarizing) are :mod:`sysid.experiments.sweep_results`'s.

Rows
    A row is the task's fields, overridden by the fields ``fn`` returned, plus the runner's fields
    :data:`RUNNER_FIELDS` (which take precedence): ``key``, ``status`` (``"ok"`` or ``"error"``),
    ``error`` (the one-line ``"ExceptionType: message"``, or ``None``), ``elapsed_s`` (wall time of the last
    attempt), ``attempts``, ``finished_at`` (UTC, ISO 8601), ``host`` and ``pid`` of the process that ran it.

Example::

    from sysid.experiments.sweep import run_sweep, summarize
    tasks = [{"model": m, "seed": s} for m in ("delan", "ffnn") for s in range(10)]
    df = run_sweep(tasks, fit_one, "runs/sweep1", executor="local", progress=True)
    summarize(df, by="model", metric="test_mse")
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import multiprocessing
import os
import pickle
import socket
import sys
import time
import uuid
from collections.abc import Callable, Iterable, Mapping
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import pandas as pd

from sysid._io import json_default
from sysid.experiments.sweep_results import (
    RUNNER_FIELDS,
    SweepError,
    SweepWarning,
    _frame,
    _latest,
    _Log,
    _read_log,
    _write_csv,
    read_results,
    results_paths,
    summarize,
)

__all__ = ["run_sweep", "summarize", "task_key", "read_results", "results_paths", "SweepError",
           "SweepWarning", "RUNNER_FIELDS", "EXECUTORS"]

EXECUTORS = ("local", "dask", "serial")
"""The executors :func:`run_sweep` accepts."""


_KEY_LENGTH = 12




# --------------------------------------------------------------------------------------------- tasks

def task_key(task: Mapping[str, Any]) -> str:
    """The key of a task: its ``"key"`` field, or a short hash of its content.

    The hash is the first 12 hex digits of the SHA-1 of the task's JSON with sorted keys and no
    whitespace, so it does not depend on field order; note that ``1`` and ``1.0`` hash differently.

    Args:
        task: A JSON-serializable mapping.

    Returns:
        The task's key.

    Raises:
        SweepError: If the task is not a mapping, is not JSON-serializable, or its ``"key"`` is not a
            non-empty string.
    """
    if not isinstance(task, Mapping):
        raise SweepError(f"a task must be a dict, got {type(task).__name__}")
    if "key" in task:
        key = task["key"]
        if not isinstance(key, str) or not key:
            raise SweepError(f"a task's 'key' must be a non-empty string, got {key!r}")
        return key
    try:
        text = json.dumps(dict(task), sort_keys=True, separators=(",", ":"), allow_nan=True)
    except (TypeError, ValueError) as exc:
        raise SweepError(f"task {dict(task)!r} is not JSON-serializable: {exc}") from None
    return hashlib.sha1(text.encode("utf-8")).hexdigest()[:_KEY_LENGTH]


def _normalize_tasks(tasks: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Copies of the tasks, each with its ``"key"``; checks JSON-serializability and unique keys."""
    out: list[dict[str, Any]] = []
    seen: dict[str, int] = {}
    for i, task in enumerate(tasks):
        key = task_key(task)
        t = {"key": key, **{k: v for k, v in task.items() if k != "key"}}
        try:
            json.dumps(t)
        except (TypeError, ValueError) as exc:
            raise SweepError(f"task {i} ({key}) is not JSON-serializable: {exc}") from None
        if key in seen:
            raise SweepError(f"tasks {seen[key]} and {i} have the same key {key!r}")
        seen[key] = i
        out.append(t)
    return out


# ---------------------------------------------------------------------------------------- worker side

_THREAD_ENV = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


def _limit_threads(n: int) -> None:
    """Limits torch's intra-op threads to ``n`` in this (worker) process.

    If torch is already imported, calls ``torch.set_num_threads(n)``. Otherwise it sets
    ``OMP_NUM_THREADS`` (and the MKL / OpenBLAS equivalents) to ``n``, which torch reads when the task
    function imports it, so a worker whose tasks never use torch does not pay for importing it; after each
    task :func:`_run_task` calls this again, which then calls ``torch.set_num_threads`` if the task
    imported torch.
    """
    torch = sys.modules.get("torch")
    if torch is not None and hasattr(torch, "set_num_threads"):
        if torch.get_num_threads() != n:
            torch.set_num_threads(n)
    else:
        for var in _THREAD_ENV:
            os.environ[var] = str(n)


def _one_line(exc: BaseException) -> str:
    """``"ExceptionType: first line of the message"``."""
    msg = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {msg[0]}" if msg else type(exc).__name__


def _runner_fields(key: str, status: str, error: str | None, elapsed: float, attempts: int) -> dict[str, Any]:
    """The :data:`RUNNER_FIELDS` of a row made in this process."""
    return {"key": key, "status": status, "error": error, "elapsed_s": elapsed, "attempts": attempts,
            "finished_at": datetime.now(timezone.utc).isoformat(timespec="milliseconds"),
            "host": socket.gethostname(), "pid": os.getpid()}


def _run_task(fn: Callable[[dict[str, Any]], Mapping[str, Any]], task: dict[str, Any],
              threads: int | None, retries: int) -> dict[str, Any]:
    """Runs ``fn(task)`` with up to ``retries`` retries and returns the row; never raises an Exception.

    Args:
        fn: The task function.
        task: The task, with its ``"key"``.
        threads: torch threads to set in this process first, or ``None`` to leave them alone.
        retries: How many times to rerun ``fn`` after it raised.

    Returns:
        The JSON-safe row (task fields, result fields, runner fields).
    """
    if threads is not None:
        _limit_threads(threads)
    try:
        return _attempt(fn, task, retries)
    finally:
        if threads is not None:
            _limit_threads(threads)


def _attempt(fn: Callable[[dict[str, Any]], Mapping[str, Any]], task: dict[str, Any],
             retries: int) -> dict[str, Any]:
    """The retry loop of :func:`_run_task`."""
    attempts = 0
    while True:
        attempts += 1
        t0 = time.perf_counter()
        try:
            result = fn(dict(task))
            if not isinstance(result, Mapping):
                raise TypeError(f"the task function returned {type(result).__name__}, not a dict")
            row = {**task, **result}
            row.update(_runner_fields(task["key"], "ok", None, time.perf_counter() - t0, attempts))
            return json.loads(json.dumps(row, default=json_default))
        except Exception as exc:   # noqa: BLE001 - any failure of a fit becomes an error row
            elapsed = time.perf_counter() - t0
            if attempts > retries:
                return {**task, **_runner_fields(task["key"], "error", _one_line(exc), elapsed, attempts)}


def _error_row(task: dict[str, Any], exc: BaseException, attempts: int = 1) -> dict[str, Any]:
    """The row of a task whose worker failed (died, could not unpickle, ...), made in the parent."""
    row = {**task, **_runner_fields(task["key"], "error", _one_line(exc), math.nan, attempts)}
    row.update(host=None, pid=None)   # unknown: the worker is gone
    return row


def _demo_task(task: dict[str, Any]) -> dict[str, Any]:
    """A trivial task function for tests and examples (importable by worker processes).

    Fields it reads (all optional): ``x`` (number, default 0), ``seed`` (int, default 0), ``sleep``
    (seconds to sleep), ``fail`` (raise ``ValueError`` if true), ``fail_first`` (raise on the first that
    many calls for this key, counted with marker files), ``marker_dir`` (write one file
    ``<key>.<pid>.<ns>.call`` there per call, so a test can count calls), ``torch_threads`` (import torch
    and report ``torch.get_num_threads()`` as ``"torch_threads"``).

    Args:
        task: The task, with its ``"key"``.

    Returns:
        ``{"value": x**2 + seed, "neg": -x}`` (and ``"torch_threads"`` if asked).

    Raises:
        ValueError: If ``fail`` is true, or on the first ``fail_first`` calls.
    """
    calls = 0
    if task.get("marker_dir"):
        d = Path(task["marker_dir"])
        d.mkdir(parents=True, exist_ok=True)
        calls = len(list(d.glob(f"{task['key']}.*.call")))
        (d / f"{task['key']}.{os.getpid()}.{time.time_ns()}.call").write_text("")
    if task.get("sleep"):
        time.sleep(float(task["sleep"]))
    if task.get("fail"):
        raise ValueError(f"demo task {task['key']} asked to fail\nsecond line")
    if calls < int(task.get("fail_first", 0)):
        raise RuntimeError(f"demo task {task['key']} fails on call {calls + 1}")
    x = task.get("x", 0)
    out = {"value": x ** 2 + task.get("seed", 0), "neg": -x}
    if task.get("torch_threads"):
        import torch

        out["torch_threads"] = torch.get_num_threads()
    return out


# ---------------------------------------------------------------------------------------- executors

def _default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:   # not Linux
        return os.cpu_count() or 1


def _iter_serial(fn, pending, retries):
    for task in pending:
        yield _run_task(fn, task, None, retries)


def _iter_local(fn, pending, n_workers, threads, retries):
    from concurrent.futures import ProcessPoolExecutor, as_completed

    try:
        pickle.dumps(fn)
    except Exception as exc:   # noqa: BLE001
        raise SweepError(f"the task function cannot be pickled for 'local' workers ({_one_line(exc)}); "
                         "use a top-level function of an importable module") from None
    pool = ProcessPoolExecutor(max_workers=min(n_workers, len(pending)),
                               mp_context=multiprocessing.get_context("spawn"))
    finished = False
    try:
        futures = {pool.submit(_run_task, fn, task, threads, retries): task for task in pending}
        for fut in as_completed(futures):
            task = futures.pop(fut)
            try:
                yield fut.result()
            except Exception as exc:   # noqa: BLE001 - a worker died (BrokenProcessPool) or unpickling failed
                yield _error_row(task, exc)
        finished = True
    finally:
        pool.shutdown(wait=finished, cancel_futures=True)


def _iter_dask(fn, pending, scheduler, n_workers, threads, retries):
    from distributed import Client, LocalCluster, as_completed

    cluster = client = None
    own_client = True
    try:
        if scheduler is None:
            cluster = LocalCluster(n_workers=min(n_workers, len(pending)), threads_per_worker=threads,
                                   processes=True, dashboard_address=None, silence_logs=logging.ERROR)
            client = Client(cluster, set_as_default=False)
        elif isinstance(scheduler, Client):
            client, own_client = scheduler, False
        elif isinstance(scheduler, (str, os.PathLike)) or hasattr(scheduler, "scheduler_address"):
            client = Client(scheduler, set_as_default=False)   # address, or a (jobqueue) cluster object
        else:
            raise SweepError(f"scheduler must be None, an address, a distributed.Client or a cluster, "
                             f"got {type(scheduler).__name__}")
        token = uuid.uuid4().hex[:8]   # unique per sweep, so reruns on a shared client don't clash
        futures = {client.submit(_run_task, fn, task, threads, retries, pure=False,
                                 key=f"sysid-sweep-{token}-{task['key']}"): task for task in pending}
        try:
            for fut in as_completed(list(futures), loop=client.loop):
                task = futures.pop(fut)
                try:
                    yield fut.result()
                except Exception as exc:   # noqa: BLE001 - KilledWorker, deserialization errors, ...
                    yield _error_row(task, exc)
                fut.release()
        finally:
            if futures:
                client.cancel(list(futures))
    finally:
        if client is not None and own_client:
            client.close()
        if cluster is not None:
            cluster.close()


# --------------------------------------------------------------------------------------------- public

def run_sweep(tasks: Iterable[Mapping[str, Any]], fn: Callable[[dict[str, Any]], Mapping[str, Any]],
              results_path: str | os.PathLike[str], *, executor: str = "local", scheduler: Any = None,
              n_workers: int | None = None, threads_per_worker: int = 1, progress: bool = False,
              retries: int = 0) -> pd.DataFrame:
    """Runs the tasks not yet done, in parallel, appending each row to the log as it finishes.

    See the module docstring for the files, rows and resuming.

    Args:
        tasks: JSON-serializable dicts, each with a unique ``"key"`` or none (then derived with
            :func:`task_key`).
        fn: ``fn(task) -> dict``, a top-level importable function; it receives a copy of the task with
            its ``"key"``.
        results_path: The log (``*.jsonl``), the CSV (``*.csv``) or a directory; see
            :func:`results_paths`. Parent directories are created.
        executor: ``"local"`` (process pool on this machine), ``"dask"`` or ``"serial"`` (in-process).
        scheduler: Only with ``"dask"``: ``None`` for a new ``LocalCluster``, a scheduler address, an
            existing :class:`distributed.Client` (left open) or a cluster object (e.g. a dask-jobqueue
            cluster).
        n_workers: Worker processes for ``"local"`` and the default ``LocalCluster`` (never more than the
            tasks to run); default: the cores available to this process. Ignored otherwise.
        threads_per_worker: Threads per worker process (also the Dask workers' thread count). Each
            worker limits torch to it (``torch.set_num_threads``, or ``OMP_NUM_THREADS`` before torch is
            first imported; see :func:`_limit_threads`); ``"serial"`` leaves this process alone.
        progress: Print one line per finished task to stderr.
        retries: Extra attempts for a task whose ``fn`` raised, on the same worker.

    Returns:
        One row per task (the latest record of its key: old and new), in task order.

    Raises:
        SweepError: On bad tasks (not dicts, not JSON, duplicate keys) or arguments.
    """
    if executor not in EXECUTORS:
        raise SweepError(f"executor must be one of {', '.join(EXECUTORS)}, got {executor!r}")
    if scheduler is not None and executor != "dask":
        raise SweepError(f"scheduler is only used with executor='dask', not {executor!r}")
    n_workers = _default_workers() if n_workers is None else n_workers
    for name, value, low in (("n_workers", n_workers, 1), ("threads_per_worker", threads_per_worker, 1),
                             ("retries", retries, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise SweepError(f"{name} must be an integer >= {low}, got {value!r}")
    tasks = _normalize_tasks(tasks)
    log, csv = results_paths(results_path)
    log.parent.mkdir(parents=True, exist_ok=True)

    done = {k for k, r in _latest(_read_log(log, repair=True)).items() if r.get("status") == "ok"}
    pending = [t for t in tasks if t["key"] not in done]
    if progress and done:
        print(f"sweep: {len(tasks) - len(pending)} of {len(tasks)} tasks already done", file=sys.stderr)

    if pending:
        if executor == "serial":
            rows = _iter_serial(fn, pending, retries)
        elif executor == "local":
            rows = _iter_local(fn, pending, n_workers, threads_per_worker, retries)
        else:
            rows = _iter_dask(fn, pending, scheduler, n_workers, threads_per_worker, retries)
        out = _Log(log)
        try:
            for i, row in enumerate(rows, 1):
                out.append(row)
                if progress:
                    tail = f" ({row['error']})" if row["status"] != "ok" else ""
                    print(f"sweep: [{i}/{len(pending)}] {row['key']} {row['status']} "
                          f"{row['elapsed_s']:.2f}s{tail}", file=sys.stderr)
        finally:
            close = getattr(rows, "close", None)
            if close is not None:
                close()   # shuts the pool / cluster down if we stopped early
            out.close()
            _write_csv(log, csv)
    elif not csv.exists() and log.exists():
        _write_csv(log, csv)

    latest = _latest(_read_log(log))
    return _frame([latest[t["key"]] for t in tasks if t["key"] in latest])
