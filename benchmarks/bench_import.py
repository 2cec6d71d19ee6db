"""Benchmark: import one hour of a 7-joint 1 kHz log (3.6 M rows of CSV) into a sysid dataset.

Writes the log (``t``, ``q_<joint>``, ``tau_<joint>`` of the Panda with its fingers locked: smooth motion plus
noise, 15 columns) into a temporary folder, then, each in a fresh process so that peak memory is its own:

* ``sysid.data.import_logs`` with its defaults (automatic cutoff, derivatives, torque filter) and
  ``Dataset.save`` — what ``sysid import`` does;
* ``pandas.read_csv`` of the same file, the baseline;
* ``pyarrow.csv.read_csv`` of it, for the choice of CSV parser.

Prints seconds and peak resident memory (``resource.getrusage``) of each, and their ratio. Targets: 60 s and
4 GiB for the import on 2 cores. Arrow sizes its thread pool by ``OMP_NUM_THREADS`` when set; ``--threads``
(default 2) sets it in the import's process (``pyarrow.set_cpu_count``), pandas' C parser is single-threaded.

    python benchmarks/bench_import.py [--minutes 60] [--rate 1000] [--threads 2] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TARGET_S = 60.0
TARGET_GIB = 4.0
LOCK = {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}


def _peak_gib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # ru_maxrss is in KiB on Linux


def write_log(path: Path, minutes: float, rate: float) -> int:
    """A ``minutes`` long log at ``rate``, written in chunks with pyarrow's CSV writer; returns the row count."""
    import pyarrow as pa
    import pyarrow.csv as pcsv

    import sysid

    robot = sysid.load_robot("panda", lock=LOCK)
    n = int(round(minutes * 60 * rate))
    rng = np.random.default_rng(0)
    w = 2 * np.pi * 0.05 * np.arange(1, 6)                      # 5 harmonics of 0.05 Hz
    coef = rng.normal(0, 0.3, (2, 5, robot.nv)) / w[None, :, None]
    names = robot.joint_names
    chunk = 500_000
    schema = pa.schema([("t", pa.float64())] + [(f"{p}_{j}", pa.float64()) for p in ("q", "tau") for j in names])
    with pcsv.CSVWriter(path, schema) as writer:
        for start in range(0, n, chunk):
            k = np.arange(start, min(n, start + chunk))
            t = k / rate
            arg = w[None, :] * t[:, None]
            q = np.sin(arg) @ coef[0] + np.cos(arg) @ coef[1] + rng.normal(0, 1e-4, (len(k), robot.nv))
            tau = 10 * q + rng.normal(0, 1e-2, q.shape)
            cols = [pa.array(np.round(t, 6))] + [pa.array(q[:, j]) for j in range(robot.nv)] + \
                   [pa.array(tau[:, j]) for j in range(robot.nv)]
            writer.write_table(pa.Table.from_arrays(cols, schema=schema))
    return n


def child_import(path: Path, out: Path, threads: int) -> dict:
    import pyarrow as pa

    import sysid
    from sysid.data import import_logs

    pa.set_cpu_count(threads)
    robot = sysid.load_robot("panda", lock=LOCK)
    t0 = time.perf_counter()
    ds = import_logs(robot, [path])
    t1 = time.perf_counter()
    ds.save(out, overwrite=True)
    t2 = time.perf_counter()
    sig = ds.meta["info"]["0"]["signals"]
    return {"seconds": t2 - t0, "import_s": t1 - t0, "threads": pa.cpu_count(), "save_s": t2 - t1, "rows": len(ds),
            "peak_gib": _peak_gib(), "cutoff_hz": sig["cutoff_hz"], "tau_cutoff_hz": sig.get("tau_cutoff_hz")}


def child_pandas(path: Path) -> dict:
    import pandas as pd

    t0 = time.perf_counter()
    frame = pd.read_csv(path)
    return {"seconds": time.perf_counter() - t0, "rows": len(frame), "peak_gib": _peak_gib()}


def child_arrow(path: Path, threads: int) -> dict:
    import pyarrow as pa
    import pyarrow.csv as pcsv

    pa.set_cpu_count(threads)
    t0 = time.perf_counter()
    table = pcsv.read_csv(path)
    return {"seconds": time.perf_counter() - t0, "rows": table.num_rows, "peak_gib": _peak_gib()}


def _run_child(*args: str) -> dict:
    r = subprocess.run([sys.executable, __file__, "--child", *args], capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"child {args[0]} failed:\n{r.stderr}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0, help="log duration [min]")
    ap.add_argument("--rate", type=float, default=1000.0, help="sample rate [Hz]")
    ap.add_argument("--threads", type=int, default=2, help="Arrow's CPU threads in the import")
    ap.add_argument("--keep", type=Path, default=None, help="write the log here instead of a temporary folder")
    ap.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        what, *paths = args.child
        if what == "import":
            result = child_import(Path(paths[0]), Path(paths[1]), int(paths[2]))
        elif what == "arrow":
            result = child_arrow(Path(paths[0]), int(paths[1]))
        else:
            result = child_pandas(Path(paths[0]))
        print(json.dumps(result))
        return

    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        log = folder / "log.csv"
        t0 = time.perf_counter()
        rows = write_log(log, args.minutes, args.rate)
        print(f"wrote {rows:,} rows x 15 columns ({log.stat().st_size / 2**20:.0f} MiB) in "
              f"{time.perf_counter() - t0:.1f} s")
        base = _run_child("pandas", str(log))
        arrow = _run_child("arrow", str(log), str(args.threads))
        imp = _run_child("import", str(log), str(folder / "data.parquet"), str(args.threads))
    print(f"pandas.read_csv:        {base['seconds']:7.2f} s   peak {base['peak_gib']:.2f} GiB")
    print(f"pyarrow.csv.read_csv:   {arrow['seconds']:7.2f} s   peak {arrow['peak_gib']:.2f} GiB   "
          f"({args.threads} threads)")
    print(f"sysid import_logs+save: {imp['seconds']:7.2f} s   peak {imp['peak_gib']:.2f} GiB   "
          f"(Arrow threads {imp['threads']}, import {imp['import_s']:.2f} s, save {imp['save_s']:.2f} s; "
          f"cutoff {imp['cutoff_hz']:.3g} Hz, "
          f"torque cutoff {imp['tau_cutoff_hz']:.3g} Hz)")
    print(f"ratio to pandas.read_csv: {imp['seconds'] / base['seconds']:.2f} x time, "
          f"{imp['peak_gib'] / base['peak_gib']:.2f} x memory")
    ok = imp["seconds"] <= TARGET_S and imp["peak_gib"] <= TARGET_GIB
    print(f"target <= {TARGET_S:g} s and <= {TARGET_GIB:g} GiB: {'met' if ok else 'NOT met'} "
          f"({imp['seconds'] / TARGET_S:.2f} of the time, {imp['peak_gib'] / TARGET_GIB:.2f} of the memory)")


if __name__ == "__main__":
    main()
