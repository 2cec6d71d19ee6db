"""The paper's DeLaN settings through sysid's Table 1 protocol, one factor at a time (issue 13, item 4).

The paper found its DeLaN worse than a feed-forward net on the held-out cartpole swing-up and revolution
(Table 1); sysid's DeLaN wins on every type (``benchmarks/results/results.md``). This study runs both
configurations through the same protocol and switches one factor at a time between them, in both directions:
``paper+F`` is the paper's configuration with factor ``F`` set to sysid's value, ``sysid+F`` sysid's with ``F``
set to the paper's.

Protocol: :func:`sysid.experiments.paper.cartpole_table_tasks` on the data :mod:`sysid.experiments.reproduce`
builds (``generate_cartpole(robot, count=10, seed=0, rate=20.0)``): per held-out type and seed, 5 random
trajectories of each other type to train on, all trajectories of the held-out type to test on; score the
test MSE of the cart force ``u`` (:func:`sysid.diagnostics.torque.mse_sum`). The fits go through
:func:`sysid.experiments.sweep.run_sweep` (one JSON line per fit in ``--out``; a rerun reuses them).

The paper's settings are those of its code (the EECS 545 project repository the paper links: its cartpole
DeLaN and feed-forward scripts) where the paper's text gives none; see :data:`PAPER_DELAN`,
:data:`PAPER_FFNN` and ``benchmarks/results/paper_settings.md`` for what sysid cannot express.

Usage::

    python benchmarks/study_paper_settings.py [--seeds 10] [--epochs 200] [--out /tmp/paper_settings/runs.jsonl]
        [--pool PATH] [--held-out revolution] [--modes free] [--configs a,b,...] [--workers 1]
        [--executor local|serial|dask] [--coverage] [--quick]

Without ``--configs``: the base configurations (both FFNNs, ``free:paper``, ``free:sysid``) on every held-out
type, and every one-factor switch (and :data:`PAIRS`) on ``--held-out``. ``--coverage`` also prints how much of
each held-out type's pole angle lies outside the training range.
``--quick``: 1 seed, 5 epochs, a pool of 1 trajectory per type (1 training sample per type), held-out
swing-up, the two base configurations, one factor each way and both feed-forward nets.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before torch is imported (by sysid)

import numpy as np  # noqa: E402

#: the StepLR(step 40, gamma 0.5) of the paper's code as sysid's geometric ``exp`` schedule over 200 epochs:
#: ``lr_final ** (epoch / 199) = 0.5 ** (epoch / 40)``.
STEP_LR_FINAL = 0.5 ** (199 / 40)

#: the paper's DeLaN (its text: ReLU, 2 x 64, softplus diagonal plus 1e-9, 200 epochs; its code: raw q as
#: the only input, MSE of tau unnormalized, Adam lr 5e-3, weight decay 1e-3, StepLR(40, 0.5), one trajectory
#: (here ~130 samples) per step). ``raw_inputs``: no standardization of q (not a DeLaN option; see
#: :func:`make_model`).
PAPER_DELAN: dict[str, Any] = {
    "activation": "relu", "diag_offset": 1e-9, "angle_features": False, "normalize": False, "raw_inputs": True,
    "lr": 5e-3, "lr_schedule": "exp", "lr_final": STEP_LR_FINAL, "weight_decay": 1e-3, "batch_size": 128,
    "hidden": [64, 64],
}
#: sysid's DeLaN defaults (``DELAN_DEFAULTS`` / ``TRAIN_DEFAULTS`` at the time of the study), pinned.
SYSID_DELAN: dict[str, Any] = {
    "activation": "tanh", "diag_offset": 1e-3, "angle_features": True, "normalize": True, "raw_inputs": False,
    "lr": 3e-3, "lr_schedule": "cosine", "lr_final": 0.01, "weight_decay": 0.0, "batch_size": 512,
    "hidden": [64, 64],
}
#: the factors switched one at a time: name -> the options it covers.
FACTORS: dict[str, tuple[str, ...]] = {
    "activation": ("activation",),
    "diag_offset": ("diag_offset",),
    "angles": ("angle_features",),
    "normalize": ("normalize",),
    "input_scaling": ("raw_inputs",),
    "lr_schedule": ("lr", "lr_schedule", "lr_final"),
    "weight_decay": ("weight_decay",),
    "batch_size": ("batch_size",),
}
#: the paper's feed-forward net (its code: 6 raw inputs, 2 x 64 ReLU, Adam lr 5e-3, weight decay 1e-4,
#: StepLR(40, 0.5), one trajectory per step); sysid's FFNN always standardizes inputs and outputs.
PAPER_FFNN: dict[str, Any] = {
    "hidden": [64, 64], "activation": "relu", "angle_features": False,
    "lr": 5e-3, "lr_schedule": "exp", "lr_final": STEP_LR_FINAL, "weight_decay": 1e-4, "batch_size": 128,
}
#: sysid's FFNN as ``benchmarks/results/results.md`` ran it (pinned: the defaults may change).
SYSID_FFNN: dict[str, Any] = {
    "hidden": [64, 64], "activation": "relu", "angle_features": False,
    "lr": 3e-3, "lr_schedule": "cosine", "lr_final": 0.01, "weight_decay": 0.0, "batch_size": 512,
}
#: pairs of factors also switched together (the two that matter most, measured)
PAIRS: list[tuple[str, str]] = [("activation", "angles")]
HELD_OUT = ["move_pos", "swingup", "revolution", "move_neg"]
BASE = ["ffnn-paper", "ffnn-sysid", "free:paper", "free:sysid", "zero:paper", "zero:sysid"]
MODES = {"free": "delan-free", "zero": "delan-zero"}


def configurations() -> dict[str, tuple[str, dict[str, Any]]]:
    """Every configuration: name -> (registry identifier, options).

    ``<mode>:paper``, ``<mode>:sysid``, ``<mode>:paper+<factor>`` (the factor at sysid's value) and
    ``<mode>:sysid+<factor>`` (at the paper's), the same with both factors of each of :data:`PAIRS`
    (``<mode>:sysid+activation+angles``), for the modes ``free`` and ``zero``; ``ffnn-paper``, ``ffnn-sysid``.
    """
    out: dict[str, tuple[str, dict[str, Any]]] = {"ffnn-paper": ("ffnn", dict(PAPER_FFNN)),
                                                  "ffnn-sysid": ("ffnn", dict(SYSID_FFNN))}
    for mode, model in MODES.items():
        out[f"{mode}:paper"] = (model, dict(PAPER_DELAN))
        out[f"{mode}:sysid"] = (model, dict(SYSID_DELAN))
        for factor, keys in FACTORS.items():
            out[f"{mode}:paper+{factor}"] = (model, {**PAPER_DELAN, **{k: SYSID_DELAN[k] for k in keys}})
            out[f"{mode}:sysid+{factor}"] = (model, {**SYSID_DELAN, **{k: PAPER_DELAN[k] for k in keys}})
        for pair in PAIRS:
            keys = [k for f in pair for k in FACTORS[f]]
            tail = "+".join(pair)
            out[f"{mode}:paper+{tail}"] = (model, {**PAPER_DELAN, **{k: SYSID_DELAN[k] for k in keys}})
            out[f"{mode}:sysid+{tail}"] = (model, {**SYSID_DELAN, **{k: PAPER_DELAN[k] for k in keys}})
    return out


CONFIGS = configurations()


def make_model(name: str, robot: Any, epochs: int, seed: int) -> Any:
    """The identifier of configuration ``name`` (see :func:`configurations`), ``epochs`` and ``seed`` pinned.

    ``raw_inputs=True`` feeds ``q`` to the DeLaN unstandardized, as the paper's code does: sysid's DeLaN always
    standardizes non-angle coordinates by the training data (no option), so the study resets that
    standardization (``q_mean = 0``, ``q_std = 1``) after the identifier's own ``prepare``.
    """
    from sysid.identifiers.registry import make_identifier

    model_name, opts = CONFIGS[name]
    opts = dict(opts)
    raw = bool(opts.pop("raw_inputs", False))
    ident = make_identifier(model_name, robot, epochs=epochs, seed=seed, threads=1, **opts)
    if raw:
        prepare = ident.prepare

        def raw_prepare(model, train_set, data):
            prepare(model, train_set, data)
            model.module.net.q_mean.zero_()
            model.module.net.q_std.fill_(1.0)
        ident.prepare = raw_prepare
    return ident


def run_task(task: dict[str, Any]) -> dict[str, Any]:
    """Fit one task (a configuration on one split) and score it: a :func:`run_sweep` task function."""
    import torch

    torch.set_num_threads(1)
    from sysid.data import Dataset
    from sysid.diagnostics.torque import mse_sum
    from sysid.robot import load_robot

    robot = load_robot("cartpole")
    data = Dataset.load(task["data"], robot)
    train = data.select(trajectories=task["train"])
    test = data.select(trajectories=task["test"])
    t0 = time.perf_counter()
    model = make_model(task["config"], robot, task["epochs"], task["seed"]).fit(train)
    fit_s = time.perf_counter() - t0
    pred = model.predict(test.q, test.qd, test.qdd)
    # the test samples whose raw pole angle lies outside the training range (extrapolation for raw inputs)
    theta, seen = test.q[:, 1], train.q[:, 1]
    out = (theta < seen.min()) | (theta > seen.max())
    parts = {f"mse_u_{k}": mse_sum(pred.u[m], test.u[m]) if m.any() else float("nan")
             for k, m in (("theta_seen", ~out), ("theta_unseen", out))}
    return {"mse_u": mse_sum(pred.u, test.u), "mse_tau": mse_sum(pred.tau, test.tau), **parts,
            "frac_theta_unseen": float(out.mean()),
            "train_mse_u": mse_sum(model.predict(train.q, train.qd, train.qdd).u, train.u), "fit_s": fit_s,
            "train": None, "test": None}


def pool(path: Path, count: int) -> Any:
    """The cartpole data of the reproduction (``count`` trajectories per type, 20 Hz, seed 0), cached at ``path``."""
    from sysid.data import Dataset, generate_cartpole
    from sysid.robot import load_robot

    robot = load_robot("cartpole")
    if path.is_file() and Dataset.load(path).meta.get("count") != count:
        path.unlink()
    if not path.is_file():
        print(f"generating the cartpole data ({count} per type) at {path} ...", file=sys.stderr, flush=True)
        path.parent.mkdir(parents=True, exist_ok=True)
        generate_cartpole(robot, count=count, seed=0, rate=20.0).save(path)
    return Dataset.load(path, robot)


def build_tasks(data: Any, data_path: Path, plan: list[tuple[str, list[str]]], seeds: list[int], epochs: int,
                per_kind: int) -> list[dict[str, Any]]:
    """The tasks: for each ``(config, held-out types)`` of ``plan``, the Table 1 splits of those types."""
    import hashlib

    from sysid.experiments.paper import cartpole_table_tasks

    sha = hashlib.sha256(data_path.read_bytes()).hexdigest()[:12]
    held = sorted({h for _, hs in plan for h in hs}, key=HELD_OUT.index)
    splits = cartpole_table_tasks(data, str(data_path), seeds, ["x"], epochs, per_kind=per_kind, held_out=held)
    tasks = []
    for config, hs in plan:
        for s in splits:
            if s["held_out"] in hs:
                tasks.append({"config": config, "held_out": s["held_out"], "seed": s["seed"], "epochs": epochs,
                              "per_kind": per_kind, "data": str(data_path), "train": s["train"],
                              "test": s["test"],
                              "key": f"{config}|{s['held_out']}|{s['seed']}|{epochs}|{per_kind}|{sha}"})
    return sorted(tasks, key=lambda t: (t["seed"], HELD_OUT.index(t["held_out"])))


def summary(rows: list[dict[str, Any]], configs: list[str], held_out: list[str],
            ffnn: tuple[str, ...] = ("ffnn-paper", "ffnn-sysid")) -> Any:
    """``DataFrame``: per configuration and held-out type the mean, std (ddof 1), median and count of ``mse_u``.

    ``wins <f>``: on how many seeds the configuration's error is below the feed-forward net ``f``'s on the same
    split (the splits depend on the seed and the held-out type only, so the pairs share training data).
    """
    import pandas as pd

    df = pd.DataFrame([r for r in rows if r.get("status") == "ok"])
    cols = ["config", "held_out", "mean", "std", "median", "n", *[f"wins {f}" for f in ffnn]]
    recs = []
    for c in configs:
        for h in held_out:
            sel = df[(df["config"] == c) & (df["held_out"] == h)] if len(df) else df
            if not len(sel):
                continue
            x = sel["mse_u"].to_numpy(float)
            rec = {"config": c, "held_out": h, "mean": float(np.mean(x)),
                   "std": float(np.std(x, ddof=1)) if len(x) > 1 else 0.0, "median": float(np.median(x)),
                   "n": int(len(x))}
            mine = dict(zip(sel["seed"], x))
            for f in ffnn:
                ref = df[(df["config"] == f) & (df["held_out"] == h)]
                theirs = dict(zip(ref["seed"], ref["mse_u"]))
                both = sorted(set(mine) & set(theirs))
                rec[f"wins {f}"] = f"{sum(mine[k] < theirs[k] for k in both)}/{len(both)}" if both else ""
            recs.append(rec)
    return pd.DataFrame(recs, columns=cols)


def _get(s: Any, c: str, h: str) -> Any:
    r = s[(s["config"] == c) & (s["held_out"] == h)]
    return r.iloc[0] if len(r) else None


def _cell(s: Any, c: str, h: str) -> str:
    r = _get(s, c, h)
    return "" if r is None else f"{r['mean']:.3g} ± {r['std']:.2g}"


def _ratio(s: Any, a: str, b: str, h: str) -> str:
    ra, rb = _get(s, a, h), _get(s, b, h)
    return "" if ra is None or rb is None else f"{ra['mean'] / rb['mean']:.3g}"


def table(s: Any, configs: list[str], held_out: list[str], ffnn: str = "ffnn-paper") -> str:
    """Markdown: per configuration and held-out type ``mean ± std``, then the ratio of the means to ``ffnn``'s.

    The paper's Table 1 follows, with its own ratios to its FF-NN.
    """
    from sysid.data import TASK_NUMBERS
    from sysid.experiments.paper import PAPER_TABLE1

    head = "| configuration | " + " | ".join(f"{TASK_NUMBERS[h]} {h}" for h in held_out)
    head += " | " + " | ".join(f"{TASK_NUMBERS[h]} ÷ {ffnn}" for h in held_out) + " |"
    lines = [head, "|---|" + "---|" * (2 * len(held_out))]
    for c in configs:
        lines.append(f"| {c} | " + " | ".join(_cell(s, c, h) for h in held_out) + " | "
                     + " | ".join(_ratio(s, c, ffnn, h) for h in held_out) + " |")
    for col, label in (("delan-free", "paper Table 1: DeLaN"), ("delan-zero", "paper Table 1: DeLaN (τ2 := 0)"),
                       ("ffnn", "paper Table 1: FF-NN")):
        cells = [f"{PAPER_TABLE1[TASK_NUMBERS[h]][col][0]:.3g} ± {PAPER_TABLE1[TASK_NUMBERS[h]][col][1]:.2g}"
                 for h in held_out]
        ratios = [f"{PAPER_TABLE1[TASK_NUMBERS[h]][col][0] / PAPER_TABLE1[TASK_NUMBERS[h]]['ffnn'][0]:.3g}"
                  for h in held_out]
        lines.append(f"| {label} | " + " | ".join(cells) + " | " + " | ".join(ratios) + " |")
    return "\n".join(lines)


def factor_table(s: Any, configs: list[str], held_out: str) -> str:
    """Markdown: the one-factor configurations on one held-out type.

    Per row ``mean ± std``, median, the ratio of its mean to its base configuration's (``paper`` or ``sysid``)
    and to each feed-forward net's, and the paired wins against each feed-forward net.
    """
    lines = ["| configuration | mean ± std | median | ÷ its base | ÷ ffnn-paper | ÷ ffnn-sysid | "
             "wins vs ffnn-paper | wins vs ffnn-sysid |", "|---|---|---|---|---|---|---|---|"]
    for c in configs:
        r = _get(s, c, held_out)
        if r is None:
            continue
        base = c.split("+")[0]
        lines.append(f"| {c} | {r['mean']:.3g} ± {r['std']:.2g} | {r['median']:.3g} | "
                     f"{_ratio(s, c, base, held_out) if base != c else '1'} | {_ratio(s, c, 'ffnn-paper', held_out)} | "
                     f"{_ratio(s, c, 'ffnn-sysid', held_out)} | {r['wins ffnn-paper']} | {r['wins ffnn-sysid']} |")
    return "\n".join(lines)


def coverage(data: Any, seeds: list[int], per_kind: int, held_out: list[str]) -> str:
    """Markdown: how much of each held-out type lies outside the training data's range of the raw pole angle.

    Per held-out type, over the Table 1 splits of ``seeds``: the range of ``theta`` [rad] (``0`` upright) in the
    training and test trajectories, and the fraction of test samples with ``theta`` outside the training range
    (what a net fed raw angles must extrapolate to; ``(cos, sin)`` features map every angle into the range
    seen); the same for ``|theta_d|`` beyond the training maximum.
    """
    from sysid.data import TASK_NUMBERS
    from sysid.experiments.paper import cartpole_table_tasks

    lines = ["| held-out type | training theta range [rad] | test theta range [rad] | test samples with theta "
             "outside the training range | test samples with abs(theta_d) beyond the training max |",
             "|---|---|---|---|---|"]
    for h in held_out:
        splits = cartpole_table_tasks(data, "", seeds, ["x"], 1, per_kind=per_kind, held_out=[h])
        lo, hi, out, fast = [], [], [], []
        test = data.select(trajectories=splits[0]["test"])
        th = test.q[:, 1]
        for sp in splits:
            train = data.select(trajectories=sp["train"])
            a, b = train.q[:, 1].min(), train.q[:, 1].max()
            lo.append(a)
            hi.append(b)
            out.append(np.mean((th < a) | (th > b)))
            fast.append(np.mean(np.abs(test.qd[:, 1]) > np.abs(train.qd[:, 1]).max()))
        lines.append(f"| {TASK_NUMBERS[h]} {h} | [{min(lo):.2f}, {max(hi):.2f}] | [{th.min():.2f}, {th.max():.2f}] | "
                     f"{np.mean(out):.3f} (per split {min(out):.3f}-{max(out):.3f}) | {np.mean(fast):.3f} |")
    return "\n".join(lines)


def plan_for(args: argparse.Namespace) -> list[tuple[str, list[str]]]:
    """``(config, held-out types)`` to run: the base configurations on every type, the factors on ``--held-out``."""
    held = args.held_out.split(",")
    if args.configs:
        return [(c, held) for c in args.configs.split(",")]
    modes = args.modes.split(",")
    plan = [(c, list(HELD_OUT)) for c in BASE if c.split(":")[0] in modes or c.startswith("ffnn")]
    for mode in modes:
        for side in ("paper", "sysid"):
            plan += [(f"{mode}:{side}+{f}", held) for f in [*FACTORS, *("+".join(p) for p in PAIRS)]]
    return plan


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--epochs", type=int, default=200)
    ap.add_argument("--out", type=Path, default=Path("/tmp/paper_settings/runs.jsonl"),
                    help="the sweep's log (one JSON line per fit; reused on a rerun)")
    ap.add_argument("--pool", type=Path, default=None, help="cartpole data file (generated if missing)")
    ap.add_argument("--held-out", default="revolution", help="held-out types of the one-factor runs")
    ap.add_argument("--modes", default="free", help="DeLaN modes: free, zero or free,zero")
    ap.add_argument("--configs", default=None, help="run only these configurations (on --held-out)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--executor", default="local", choices=["local", "serial", "dask"])
    ap.add_argument("--quick", action="store_true", help="1 seed, 5 epochs, tiny data: a smoke test")
    ap.add_argument("--coverage", action="store_true", help="also print the held-out types' angle coverage")
    args = ap.parse_args(argv)
    from sysid.errors import SysidError
    from sysid.experiments.sweep import run_sweep

    count, per_kind = 10, 5
    if args.quick:
        args.seeds, args.epochs, count, per_kind = 1, 5, 1, 1
        args.held_out = "swingup"
        args.configs = args.configs or ("ffnn-paper,ffnn-sysid,free:paper,free:sysid,free:paper+angles,"
                                        "free:sysid+angles")
    pool_path = args.pool or args.out.parent / f"cartpole_20hz_{count}.parquet"
    try:
        data = pool(pool_path, count)
        plan = plan_for(args)
        if args.coverage:
            print(coverage(data, list(range(args.seeds)), per_kind, HELD_OUT))
            print()
        unknown = [c for c, _ in plan if c not in CONFIGS]
        if unknown:
            raise SystemExit(f"error: unknown configuration(s) {unknown}; known: {', '.join(CONFIGS)}")
        tasks = build_tasks(data, pool_path, plan, list(range(args.seeds)), args.epochs, per_kind)
        t0 = time.perf_counter()
        df = run_sweep(tasks, run_task, args.out, executor=args.executor, n_workers=args.workers,
                       threads_per_worker=1, progress=not args.quick)
    except SysidError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    rows = df.to_dict("records")
    bad = [r for r in rows if r.get("status") != "ok"]
    configs = list(dict.fromkeys(c for c, _ in plan))
    held = [h for h in HELD_OUT if any(h in hs for _, hs in plan)]
    s = summary(rows, configs, held)
    fit_s = sum(float(r.get("fit_s") or 0.0) for r in rows if r.get("status") == "ok")
    print(f"test u-MSE [N^2], mean ± std over {args.seeds} seed(s), {args.epochs} epochs, {per_kind} sample(s) per "
          f"training type; {len(rows)} fits ({len(bad)} failed), {fit_s:.0f} s of fitting, this call "
          f"{time.perf_counter() - t0:.0f} s")
    base = [c for c in configs if "+" not in c]
    factors = [c for c in configs if "+" in c]
    if base:
        print()
        print(table(s, base, [h for h in held if len(s[(s["held_out"] == h) & s["config"].isin(base)])]))
    for h in held if factors else []:
        rows_h = [c for c in configs if _get(s, c, h) is not None]
        order = [c for side in ("paper", "sysid") for c in rows_h if c.split(":")[-1].split("+")[0] == side]
        print()
        print(f"one factor at a time, held-out {h} (configuration+F: F switched to the other side's value)")
        print(factor_table(s, [c for c in rows_h if c.startswith("ffnn")] + order, h))
    for r in bad[:5]:
        print(f"failed: {r['key']}: {r.get('error')}", file=sys.stderr)
    return 0 if not bad else 2


if __name__ == "__main__":
    sys.exit(main())
