"""Reproduce the paper's figures and Table 1 (and sysid's additions) from scratch.

    python benchmarks/reproduce.py [--quick] [--out benchmarks/results] [--reference ../shared/data]
                                   [--workers N] [--dask [ADDRESS]]

Results are appended as each fit finishes (OUT/results.jsonl): an interrupted run resumes where it stopped.
Prints the wall time; the full plan's target is 20 minutes on a 2-core machine, --quick's 3 minutes.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def main(argv: list[str] | None = None) -> int:
    from sysid.errors import SysidError
    from sysid.experiments.reproduce import reproduce

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer seeds and levels (about 2 minutes)")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default benchmarks/results[/quick])")
    parser.add_argument("--reference", type=Path,
                        default=Path(os.environ.get("SYSID_REFERENCE_DATA", ROOT.parent / "shared" / "data")))
    parser.add_argument("--workers", type=int, default=None, help="parallel fits (default: all cores)")
    parser.add_argument("--dask", nargs="?", const="local", default=None,
                        help="run the fits on Dask: a LocalCluster, or the scheduler at ADDRESS")
    args = parser.parse_args(argv)
    out = args.out or ROOT / "benchmarks" / "results" / ("quick" if args.quick else "")
    executor = "dask" if args.dask else "local"
    scheduler = None if args.dask in (None, "local") else args.dask
    t0 = time.perf_counter()
    try:
        page = reproduce(out, args.reference, quick=args.quick, workers=args.workers, executor=executor,
                         scheduler=scheduler)
    except SysidError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    elapsed = time.perf_counter() - t0
    target = 180 if args.quick else 1200
    print(f"wrote {page}")
    print(f"wall time {elapsed:.1f} s; target {target} s: ratio {elapsed / target:.2f} "
          f"({'met' if elapsed <= target else 'missed'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
