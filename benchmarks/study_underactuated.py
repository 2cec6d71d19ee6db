"""Underactuated DeLaN study on the cartpole (issue 6, "Goal"): leave-one-type-out, Table 1 protocol.

For each held-out type: ``per_kind`` (5) random samples of each other type to train on (the trajectory ids
of :func:`sysid.experiments.paper.cartpole_table_tasks`), test on all trajectories of the held-out type;
score = test MSE of the cart force ``u`` (per-sample squared error summed over inputs, averaged). Every
variant is a registry name plus identifier options, so DeLaN settings can be compared on the same splits.

The table in ``benchmarks/results/underactuated_study.md`` is the output of the default call (5 seeds, 200
epochs, all four held-out types); the ``pr-*`` ablations are ``--variants pr-...`` (``pr-x`` = the DeLaN
defaults before this study, principled mode, plus ``x``).

Usage::

    python benchmarks/study_underactuated.py [--quick] [--seeds 5] [--epochs 200] [--variants a,b,...]
        [--pool /tmp/study/pool] [--out /tmp/study/runs.jsonl] [--coverage]

``--quick``: 2 seeds, 100 epochs, held-out swingup and revolution, ffnn vs the default principled DeLaN.
The data pool (``generate_cartpole(robot, count=10, seed=0, rate=20.0)``) is generated on first use.
Runs go through :func:`sysid.experiments.sweep.run_sweep`: each finished fit is appended to the log ``--out``
and reused on the next call (same key = same variant/split/seed/epochs).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before torch is imported (by sysid)

from sysid.data import TASK_NUMBERS  # noqa: E402

HELD_OUT = ["swingup", "revolution", "move_pos", "move_neg"]

#: variant name -> (registry model, options)
VARIANTS: dict[str, tuple[str, dict]] = {
    "ffnn": ("ffnn", {}),
    "ffnn-angles": ("ffnn", {"angle_features": True}),
    "lr": ("lr", {}),
    "delan-free": ("delan-free", {}),
    "delan-zero": ("delan-zero", {}),
    "delan-projected": ("delan-projected", {}),
    "delan-principled": ("delan-principled", {}),
    # the defaults before this study (lr 3e-3, no passive-row loss, no potential)
    "delan-free-old": ("delan-free", {"lr": 3e-3, "potential": False}),
    "delan-zero-old": ("delan-zero", {"lr": 3e-3, "potential": False}),
    "delan-projected-old": ("delan-projected", {"lr": 3e-3, "potential": False}),
    "delan-principled-old": ("delan-principled", {"lr": 3e-3, "potential": False, "w_passive": 0.0}),
    # --- principled variants
    "pr-inv-only": ("delan-principled", {"w_inverse": 1.0, "w_forward": 0.0, "w_energy": 0.0}),
    "pr-inv+fwd": ("delan-principled", {"w_inverse": 1.0, "w_forward": 1.0, "w_energy": 0.0}),
    "pr-inv+en": ("delan-principled", {"w_inverse": 1.0, "w_forward": 0.0, "w_energy": 1.0}),
    "pr-fwd-only": ("delan-principled", {"w_inverse": 0.0, "w_forward": 1.0, "w_energy": 0.0}),
    "pr-fwd10": ("delan-principled", {"w_inverse": 1.0, "w_forward": 10.0, "w_energy": 1.0}),
    "pr-potential": ("delan-principled", {"potential": True}),
    "pr-offset0": ("delan-principled", {"diag_offset": 1e-6}),
    "pr-offset1e-2": ("delan-principled", {"diag_offset": 1e-2}),
    "pr-noangle": ("delan-principled", {"angle_features": False}),
    "pr-nonorm": ("delan-principled", {"normalize": False}),
    "pr-lr1e-2": ("delan-principled", {"lr": 1e-2}),
    "pr-lr1e-3": ("delan-principled", {"lr": 1e-3}),
    "pr-wide": ("delan-principled", {"hidden": [128, 128]}),
    "pr-softplus": ("delan-principled", {"activation": "softplus"}),
    "pr-ep1000": ("delan-principled", {"epochs": 1000}),
    "pr-f64": ("delan-principled", {"dtype": "float64"}),
    "pr-bs128": ("delan-principled", {"batch_size": 128}),
    "pr-wd": ("delan-principled", {"weight_decay": 1e-4}),
    # the passive rows' equation N^T (H qdd + c + g) = 0 as a loss (w_passive; 0 = the original principled)
    "pr-nopassive": ("delan-principled", {"w_passive": 0.0}),
    "pr-passive": ("delan-principled", {"w_passive": 1.0}),
    "pr-passive10": ("delan-principled", {"w_passive": 10.0}),
    "pr-passive-inv": ("delan-principled", {"w_passive": 1.0, "w_forward": 0.0, "w_energy": 0.0}),
    "pr-passive-pot": ("delan-principled", {"w_passive": 1.0, "potential": True}),
    "pr-fwd0.1": ("delan-principled", {"w_forward": 0.1}),
    "pr-p10-pot": ("delan-principled", {"w_passive": 10.0, "potential": True}),
    "pr-p10-fwd0.1": ("delan-principled", {"w_passive": 10.0, "w_forward": 0.1}),
    "pr-p10-pot-fwd0.1": ("delan-principled", {"w_passive": 10.0, "potential": True, "w_forward": 0.1}),
    "pr-p10-pot-lr1e-2": ("delan-principled", {"w_passive": 10.0, "potential": True, "lr": 1e-2}),
    "pr-p10-pot-inv": ("delan-principled", {"w_passive": 10.0, "potential": True, "w_forward": 0.0,
                                            "w_energy": 0.0}),
    "delan-free-pot": ("delan-free", {"potential": True}),
    "pr-p10-lr1e-2": ("delan-principled", {"w_passive": 10.0, "lr": 1e-2}),
    "pr-pot-lr1e-2": ("delan-principled", {"potential": True, "lr": 1e-2}),
    "pr-p10-pot-lr1e-2-fwd0.1": ("delan-principled", {"w_passive": 10.0, "potential": True, "lr": 1e-2,
                                                      "w_forward": 0.1}),
}

#: the DeLaN defaults before this study; the ``pr-*`` variants change these (``pr-x`` = old principled + x)
OLD = {"lr": 3e-3, "potential": False, "w_passive": 0.0}
VARIANTS.update({k: (m, {**OLD, **o}) for k, (m, o) in VARIANTS.items() if k.startswith("pr-")})


def pool(path: str):
    from sysid.data import Dataset
    from sysid.robot import load_robot

    robot = load_robot("cartpole")
    p = Path(path)
    if not p.exists():
        from sysid.data.cartpole import generate_cartpole
        print(f"generating the cartpole pool at {p} ...", file=sys.stderr, flush=True)
        generate_cartpole(robot, count=10, seed=0, rate=20.0, workers=2).save(p)
    return Dataset.load(p, robot), robot


def run_one(task: dict) -> dict:
    import torch
    torch.set_num_threads(1)
    from sysid.diagnostics.torque import mse_sum
    from sysid.identifiers.registry import make_identifier

    data, robot = pool(task["pool"])
    train = data.select(trajectories=task["train"])
    test = data.select(trajectories=task["test"])
    model_name, opts = VARIANTS[task["variant"]]
    opts = {"epochs": task["epochs"], **opts}
    t0 = time.perf_counter()
    model = make_identifier(model_name, robot, seed=task["seed"], **opts).fit(train)
    fit_s = time.perf_counter() - t0
    pred = model.predict(test.q, test.qd, test.qdd)
    row = {**{k: task[k] for k in ("key", "variant", "held_out", "seed", "epochs")},
           "mse_u": mse_sum(pred.u, test.u), "train_mse_u": mse_sum(model.predict(train.q, train.qd, train.qdd).u,
                                                              train.u), "fit_s": fit_s}
    if model.has("mass_matrix"):
        row["min_eig_H_test"] = float(np.linalg.eigvalsh(model.mass_matrix(test.q)).min())
        # "everywhere": a grid over the rail and a full turn of the pole
        xs, ths = np.meshgrid(np.linspace(-3, 3, 61), np.linspace(-np.pi, 3 * np.pi, 121))
        row["min_eig_H_grid"] = float(np.linalg.eigvalsh(
            model.mass_matrix(np.stack([xs.ravel(), ths.ravel()], 1))).min())
        if model.has("forward_dynamics"):
            qdd = model.forward_dynamics(test.q, test.qd, test.u)
            row["mse_qdd_fwd"] = mse_sum(qdd, test.qdd)
    return row


def tasks_for(data, pool_path: str, variants: list[str], held_out: list[str], seeds: list[int], epochs: int,
              per_kind: int = 5) -> list[dict]:
    from sysid.experiments.paper import cartpole_table_tasks

    base = cartpole_table_tasks(data, pool_path, seeds, ["x"], epochs, per_kind=per_kind, held_out=held_out)
    out = []
    for t in base:
        for v in variants:
            out.append({"variant": v, "held_out": t["held_out"], "seed": t["seed"], "epochs": epochs,
                        "train": t["train"], "test": t["test"], "pool": pool_path,
                        "key": f"{v}|{t['held_out']}|{t['seed']}|{epochs}|{per_kind}"})
    return sorted(out, key=lambda t: (t["seed"], t["held_out"]))   # every variant on both types first


def run(tasks: list[dict], out: Path, workers: int = 2) -> list[dict]:
    """Run the tasks not yet in the log ``out`` on :func:`sysid.experiments.sweep.run_sweep`; the ok rows."""
    from sysid.experiments.sweep import run_sweep

    df = run_sweep(tasks, run_one, out, executor="local", n_workers=workers, progress=True)
    return [r for r in df.to_dict("records") if r.get("status") == "ok"]


def table(rows: list[dict], variants: list[str], held_out: list[str]) -> str:
    lines = ["| model | " + " | ".join(f"{h} ({TYPE[h]})" for h in held_out) + " | min eig H (grid) |",
             "|---|" + "---|" * (len(held_out) + 1)]
    for v in variants:
        cells = []
        for h in held_out:
            x = np.array([r["mse_u"] for r in rows if r["variant"] == v and r["held_out"] == h])
            cells.append(f"{x.mean():.3g} ± {x.std(ddof=1) if len(x) > 1 else 0:.2g} (n={len(x)})" if len(x) else "")
        e = [r["min_eig_H_grid"] for r in rows if r["variant"] == v and pd.notna(r.get("min_eig_H_grid"))]
        cells.append(f"{min(e):.2g}" if e else "–")
        lines.append(f"| {v} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


TYPE = TASK_NUMBERS


def coverage(data) -> str:
    """Range of the wrapped pole angle, |theta_d| and |u| per type (theta = 0 upright)."""
    lines = ["| type | samples | theta range [rad] | frac. |wrap(theta)| > pi/2 (hanging half) | max |theta_d| | "
             "max |x_d| | max |u| |", "|---|---|---|---|---|---|---|"]
    for kind in HELD_OUT:
        d = data.select(kinds=[kind])
        th = d.q[:, 1]
        w = np.remainder(th + np.pi, 2 * np.pi) - np.pi
        lines.append(f"| {kind} ({TYPE[kind]}) | {len(d)} | [{th.min():.2f}, {th.max():.2f}] | "
                     f"{np.mean(np.abs(w) > np.pi / 2):.2f} | {np.abs(d.qd[:, 1]).max():.1f} | "
                     f"{np.abs(d.qd[:, 0]).max():.1f} | {np.abs(d.u).max():.1f} |")
    return "\n".join(lines)


def main(argv: list[str]) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--epochs", type=int, default=200)
    ap.add_argument("--variants", default="ffnn,ffnn-angles,lr,delan-free-old,delan-zero-old,delan-projected-old,"
                    "delan-principled-old,delan-principled,pr-p10-pot-lr1e-2")
    ap.add_argument("--held-out", default=",".join(HELD_OUT))
    ap.add_argument("--pool", default="/tmp/study/pool")
    ap.add_argument("--out", default="/tmp/study/all.jsonl")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--coverage", action="store_true")
    a = ap.parse_args(argv)
    if a.quick:
        a.seeds, a.epochs, a.variants, a.held_out = 2, 100, "ffnn,delan-principled", "swingup,revolution"
    data, _ = pool(a.pool)
    if a.coverage:
        print(coverage(data))
        print()
    variants, held = a.variants.split(","), a.held_out.split(",")
    rows = run(tasks_for(data, a.pool, variants, held, list(range(a.seeds)), a.epochs), Path(a.out), a.workers)
    print(f"test u-MSE, mean ± std over {a.seeds} seeds, {a.epochs} epochs, 5 samples per training type")
    print(table(rows, variants, held))


if __name__ == "__main__":
    main(sys.argv[1:])
