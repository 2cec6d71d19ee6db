"""Benchmark: DeLaN with a wrong CAD model as its prior (``prior="urdf"``) against DeLaN without one, on the UR5.

The "CAD" robot is the UR5 with each body's ten inertial parameters scaled by ``exp(spread * N(0, 1))`` (seed
``--cad-seed``: masses, first and second moments off by the same factor, so every body stays physically
consistent); the data are the true UR5's (sysid's excitation generator, the working-range protocol of
``bench_delan_arms.py``: 30 trajectories of 20 s at 25 Hz within a quarter of each joint's half-range, a held-out
trajectory of another seed). Each DeLaN trains for the same wall-clock budget with ``invariant=True``; the prior
ones learn a correction to the CAD robot's rigid-body model, one run per ``--prior-weights`` value (``auto``: chosen
on held-out trajectories, six trainings of the budget each).

Prints the CAD model's own held-out error, each run's held-out and training max rel RMSE (RMSE / std per joint,
the worst joint), epochs reached, and the ratio of each prior run's held-out max to the no-prior baseline measured
in the same run. Torch on one thread (``OMP_NUM_THREADS=1`` before torch is imported; identifiers' default
``threads=1``); budgeted runs depend on the machine's load, which is printed.

    python benchmarks/bench_delan_prior.py [--budget 60] [--spread 0.3] [--cad-seed 0] [--prior-weights 0,0.1,1,auto]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_delan_arms import make_data, rel_error, rel_rmse  # noqa: E402


def wrong_cad(robot, spread: float, seed: int):
    """``(cad_robot, scales)``: ``robot`` with body ``i``'s inertial parameters times ``scales[i]``."""
    scales = np.exp(spread * np.random.default_rng(seed).standard_normal(robot.nbodies))
    return robot.with_parameters(robot.parameters * np.repeat(scales, 10)), scales


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=float, default=60.0, help="training seconds per run")
    ap.add_argument("--spread", type=float, default=0.3, help="log-normal spread of the CAD's per-body scale")
    ap.add_argument("--cad-seed", type=int, default=0)
    ap.add_argument("--seed", type=int, default=0, help="training seed")
    ap.add_argument("--prior-weights", default="0,0.1,1,auto", help="comma-separated prior_weight values or auto")
    args = ap.parse_args()

    import torch

    import sysid
    from sysid.identifiers import DeLaN

    torch.set_num_threads(1)
    true = sysid.load_robot("ur5")
    cad, scales = wrong_cad(true, args.spread, args.cad_seed)
    train, test = make_data(true, 30, 20.0, 25.0, 5, amplitude=0.25)
    e_cad = rel_error(cad.inverse_dynamics(test.q, test.qd, test.qdd), test)
    print(f"UR5, CAD body scales {np.round(scales, 2).tolist()}; train {len(train)} samples, test {len(test)}; "
          f"budget {args.budget:g} s; torch threads {torch.get_num_threads()}, load {os.getloadavg()[0]:.1f}")
    print(f"CAD model alone, held-out rel RMSE per joint: {np.round(e_cad, 3).tolist()} (max {e_cad.max():.3f})")
    runs = {"no prior": (true, {})}
    for w in (x.strip() for x in args.prior_weights.split(",") if x.strip()):
        w = w if w == "auto" else float(w)
        runs[f"prior, w {w if w == 'auto' else format(w, 'g')}"] = (cad, {"prior": "urdf", "prior_weight": w})
    out = {}
    for name, (robot, opts) in runs.items():
        model = DeLaN(robot, time_budget=args.budget, epochs=10**6, seed=args.seed, invariant=True, **opts).fit(train)
        e, e_tr = rel_rmse(model, test), rel_rmse(model, train)
        if opts.get("prior_weight") == "auto":
            name = f"{name} ({model.config['prior_weight']:g})"
        out[name] = e.max()
        print(f"  {name:<14} held-out max {e.max():.3f} {np.round(e, 3).tolist()}  training max {e_tr.max():.3f}  "
              f"epochs {model.train_result.epochs_run}  load {os.getloadavg()[0]:.1f}", flush=True)
    base = out["no prior"]
    print("held-out max / no prior's: " + ", ".join(f"{k} {v / base:.2f}" for k, v in out.items() if k != "no prior"))


if __name__ == "__main__":
    main()
