"""Reproduce the paper's experiments end to end: data, sweeps, figures, a Markdown results page.

``benchmarks/reproduce.py`` is the command line over :func:`reproduce`. The protocol is in
:mod:`sysid.experiments.paper`; this module plans it at two sizes (:data:`FULL`, :data:`QUICK`), prepares the
data sets (cached in ``OUT/data``), runs every fit through :func:`sysid.experiments.sweep.run_sweep` (results
appended to ``OUT/results.jsonl`` as each fit finishes, so an interrupted run resumes; ``OUT/results.csv`` is
every run as a table), and writes ``OUT/summary_*.csv``, ``OUT/fig*.png`` and ``OUT/results.md``.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from sysid.experiments.paper import (
    PAPER_TABLE1,
    TYPE_NUMBER,
    cartpole_curve_tasks,
    cartpole_table_tasks,
    fit_and_score,
    fit_on,
    reacher_curve_tasks,
)

if TYPE_CHECKING:
    from sysid.data import Dataset

__all__ = ["Plan", "FULL", "QUICK", "reproduce"]

TABLE_MODELS = ["delan-free", "delan-zero", "ffnn", "ffnn-angles", "delan-projected", "delan-principled", "lr",
                "lr-consistent"]


@dataclass(frozen=True)
class Plan:
    """How big a reproduction is."""

    seeds: int = 10
    epochs: int = 200
    reacher_levels: tuple[int, ...] = (1, 2, 3, 5, 7, 10, 14, 17)
    reacher_pipeline: bool = True           # also on sysid's own pen-tip → joint pipeline
    cartpole_pool: int = 10                 # trajectories per type generated
    per_kind: int = 5                       # training samples per type
    table_models: tuple[str, ...] = tuple(TABLE_MODELS)
    curve_models: tuple[str, ...] = ("delan-free", "ffnn", "ffnn-angles", "delan-principled")
    cartpole_levels: tuple[int, ...] = (1, 2, 3)
    hz200_seeds: int = 2
    hz200_held_out: tuple[str, ...] = ("swingup", "revolution")
    hz200_models: tuple[str, ...] = ("delan-free", "ffnn", "ffnn-angles", "delan-principled")
    noise_seeds: int = 5
    noise_models: tuple[str, ...] = ("delan-free", "ffnn", "ffnn-angles", "delan-principled", "lr", "lr-consistent")
    #: the noisy cartpole's noise and its fixed cutoff (a fifth of its 20 Hz, the setting its results were made with)
    noise: dict[str, float] = field(default_factory=lambda: {"q_std": 1e-3, "tau_std": 0.2, "cutoff_hz": 4.0})


FULL = Plan()
QUICK = Plan(seeds=2, reacher_levels=(1, 5), reacher_pipeline=False, cartpole_pool=3, per_kind=2,
             cartpole_levels=(1, 3), curve_models=("delan-free", "ffnn"), hz200_seeds=0, noise_seeds=1,
             noise_models=("ffnn", "lr"))


def _prepare_data(out: Path, reference: Path, plan: Plan, progress: bool) -> dict[str, Path]:
    """Build (or reuse) the data sets; return their paths."""
    import sysid
    from sysid.data import (
        Dataset,
        add_noise,
        characters_to_dataset,
        generate_cartpole,
        read_delan_characters,
        read_uci_npz,
    )

    data = out / "data"
    data.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    reacher, cartpole = sysid.load_robot("reacher"), sysid.load_robot("cartpole")

    def make(name: str, build, count: int | None = None) -> None:
        """Build ``name`` unless a cached file holds data of the same plan (``count`` per kind)."""
        path = data / f"{name}.parquet"
        if path.is_file() and count is not None and Dataset.load(path).meta.get("count") != count:
            path.unlink()  # made for another plan: rebuild (the tasks' data hash then changes too)
        if not path.is_file():
            t0 = time.perf_counter()
            build().save(path)
            if progress:
                print(f"data: {name} built in {time.perf_counter() - t0:.1f} s")
        paths[name] = path

    make("reacher_reference", lambda: read_delan_characters(reference / "delan_characters.npz", reacher))
    if plan.reacher_pipeline:
        make("reacher_pipeline", lambda: characters_to_dataset(
            read_uci_npz(reference / "uci_characters_labelled_half.npz"), reacher, per_character=3, seed=0))
    make("cartpole_20hz", lambda: generate_cartpole(cartpole, count=plan.cartpole_pool, seed=0, rate=20.0),
         plan.cartpole_pool)
    if plan.hz200_seeds:
        make("cartpole_200hz", lambda: generate_cartpole(cartpole, count=plan.per_kind + 1, seed=0, rate=200.0),
             plan.per_kind + 1)
    if plan.noise_seeds:
        make("cartpole_20hz_noisy", lambda: add_noise(Dataset.load(paths["cartpole_20hz"], cartpole), cartpole,
                                                       seed=0, **plan.noise), plan.cartpole_pool)
    return paths


def _file_hash(path: str | Path) -> str:
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def _tasks(paths: dict[str, Path], plan: Plan) -> list[dict[str, Any]]:
    from sysid.data import Dataset

    seeds = list(range(plan.seeds))
    load = lambda name: Dataset.load(paths[name])  # noqa: E731
    tasks = reacher_curve_tasks(load("reacher_reference"), str(paths["reacher_reference"]),
                                list(plan.reacher_levels), seeds, ["delan", "ffnn"], plan.epochs,
                                experiment="reacher_curve_reference")
    if "reacher_pipeline" in paths:
        tasks += reacher_curve_tasks(load("reacher_pipeline"), str(paths["reacher_pipeline"]),
                                     list(plan.reacher_levels), seeds, ["delan", "ffnn"], plan.epochs,
                                     experiment="reacher_curve_pipeline")
    cp = load("cartpole_20hz")
    tasks += cartpole_table_tasks(cp, str(paths["cartpole_20hz"]), seeds, list(plan.table_models), plan.epochs,
                                  plan.per_kind)
    tasks += cartpole_curve_tasks(cp, str(paths["cartpole_20hz"]), list(plan.cartpole_levels), seeds,
                                  list(plan.curve_models), plan.epochs, plan.per_kind)
    if "cartpole_200hz" in paths:
        tasks += cartpole_table_tasks(load("cartpole_200hz"), str(paths["cartpole_200hz"]),
                                      list(range(plan.hz200_seeds)), list(plan.hz200_models), plan.epochs,
                                      plan.per_kind, held_out=list(plan.hz200_held_out),
                                      experiment="cartpole_table_200hz")
    if "cartpole_20hz_noisy" in paths:
        tasks += cartpole_table_tasks(load("cartpole_20hz_noisy"), str(paths["cartpole_20hz_noisy"]),
                                      list(range(plan.noise_seeds)), list(plan.noise_models), plan.epochs,
                                      plan.per_kind, experiment="cartpole_table_noisy",
                                      test_data=str(paths["cartpole_20hz"]))
    hashes = {str(p): _file_hash(p) for p in paths.values()}
    for task in tasks:  # the data's content is part of a task's identity: new data, new fits on resume
        task["data_sha"] = hashes[task["data"]]
        if task.get("test_data"):
            task["test_data_sha"] = hashes[task["test_data"]]
    return tasks


# ---------------------------------------------------------------------------------------------- figures
def _save_png(fig: Any, path: Path) -> Path:
    from sysid._io import atomic_write_bytes
    from sysid.report import figure_to_png

    atomic_write_bytes(path, figure_to_png(fig, dpi=110))
    return path


def _plot_traces(out: Path, name: str, fits: list[tuple[str, Any]], test: Dataset, kind: str, title: str) -> Path:
    """The report's torque figure of labelled fits on the first test trajectory, saved as ``out/name.png``."""
    from sysid.report import torque_figure
    from sysid.robot import load_robot

    models = []
    for label, model in fits:
        model.name = label
        models.append(model)
    fig = torque_figure(models, test, load_robot(test.meta["robot"]))
    fig.suptitle(f"{title} (test: {kind})", fontsize=10)
    return _save_png(fig, out / f"{name}.png")


def _plot_curve(out: Path, name: str, summary: pd.DataFrame, xlabel: str, title: str) -> Path:
    from sysid.report import learning_curve_figure

    return _save_png(learning_curve_figure(summary, xlabel, title), out / f"{name}.png")


def _trace_figures(out: Path, paths: dict[str, Path], plan: Plan) -> list[Path]:
    """Figures 3, 4 (reacher, test on 'a') and 6, 7 (cartpole, test on revolution), seed 0."""
    from sysid.data import Dataset

    figs = []
    ref = Dataset.load(paths["reacher_reference"])
    others = [k for k in sorted(ref.kinds) if k != "a"]
    rng = np.random.default_rng(0)
    order = [str(k) for k in rng.permutation(others)]
    a_ids = ref.select(kinds=["a"]).trajectory_ids
    base = {"robot": "reacher", "data": str(paths["reacher_reference"]), "seed": 0, "epochs": plan.epochs,
            "test": a_ids}

    def train_ids(kinds):
        return ref.select(kinds=kinds).trajectory_ids

    fits = []
    for n in (1, 5, 10):
        model, _, test = fit_on({**base, "model": "delan", "train": train_ids(order[:n])})
        fits.append((f"DeLaN, {n} character(s)", model))
    figs.append(_plot_traces(out, "fig3_reacher_delan_on_a", fits, test, "a",
                             "Figure 3: DeLaN trained on one sample of 1, 5, 10 random characters"))
    ffnn, _, _ = fit_on({**base, "model": "ffnn", "train": train_ids(order[:1])})
    figs.append(_plot_traces(out, "fig4_reacher_delan_vs_ffnn_on_a", [fits[0], ("FF-NN, 1 character", ffnn)], test,
                             "a", f"Figure 4: DeLaN vs FF-NN after one sample of '{order[0]}'"))
    cp = Dataset.load(paths["cartpole_20hz"])
    [task] = cartpole_table_tasks(cp, str(paths["cartpole_20hz"]), [0], ["delan-free"], plan.epochs, plan.per_kind,
                                  held_out=["revolution"])
    fits = []
    for name in ("delan-free", "ffnn", "delan-principled"):
        model, _, test = fit_on({**task, "model": name})
        fits.append((name, model))
    figs.append(_plot_traces(out, "fig6_cartpole_delan_on_revolution", fits[:1], test, "revolution",
                             f"Figure 6: DeLaN (free) after {plan.per_kind} samples of each other type"))
    figs.append(_plot_traces(out, "fig7_cartpole_delan_vs_ffnn_on_revolution", fits, test, "revolution",
                             "Figure 7: DeLaN (free), FF-NN and the principled DeLaN"))
    return figs


# ---------------------------------------------------------------------------------------------- tables
def _fmt(mean: float, std: float) -> str:
    if not np.isfinite(mean):
        return "n/a"
    return f"{mean:.3g} ± {std:.2g}" if np.isfinite(std) else f"{mean:.3g}"


def _table1(df: pd.DataFrame, experiment: str) -> pd.DataFrame:
    from sysid.experiments.sweep import summarize

    d = df[df["experiment"] == experiment]
    if d.empty:
        return pd.DataFrame()
    s = summarize(d, ["held_out", "model"], "mse_u")
    rows = []
    for held_out, g in s.groupby("held_out", sort=False):
        number = TYPE_NUMBER.get(held_out, 0)
        row: dict[str, Any] = {"test type": f"{number} {held_out}"}
        for _, r in g.iterrows():
            row[r["model"]] = _fmt(r["mean"], r["std"])
        for col, (mu, sd) in PAPER_TABLE1.get(number, {}).items():
            row[f"paper {col}"] = f"{mu:g} ± {sd:g}"
        rows.append((number, row))
    return pd.DataFrame([r for _, r in sorted(rows, key=lambda x: x[0])])


def _markdown(frame: pd.DataFrame) -> str:
    if frame.empty:
        return "(not run)\n"
    cols = list(frame.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, r in frame.iterrows():
        lines.append("| " + " | ".join("" if pd.isna(r[c]) else str(r[c]) for c in cols) + " |")
    return "\n".join(lines) + "\n"


def _curve_table(df: pd.DataFrame, experiment: str) -> pd.DataFrame:
    from sysid.experiments.sweep import summarize

    d = df[df["experiment"] == experiment]
    if d.empty:
        return pd.DataFrame()
    out = summarize(d, ["model", "level"], "mse_u")
    out["level"] = out["level"].astype(int)
    return out


def _curve_markdown(summary: pd.DataFrame) -> str:
    if summary.empty:
        return "(not run)\n"
    wide = summary.assign(cell=[f"{m:.3g} [{lo:.3g}, {hi:.3g}]" if np.isfinite(lo) else f"{m:.3g}"
                                for m, lo, hi in zip(summary["mean"], summary["ci_low"], summary["ci_high"])])
    wide = wide.pivot(index="level", columns="model", values="cell").reset_index()
    return _markdown(wide)


def _pd_line(df: pd.DataFrame) -> str:
    d = df[df["min_eig_H"].notna()] if "min_eig_H" in df else df.iloc[:0]
    if d.empty:
        return "no model with an inertia matrix was scored"
    worst = d.groupby("model")["min_eig_H"].min()
    return ", ".join(f"{m}: {v:.3g}" for m, v in worst.items())


def reproduce(out: str | Path, reference: str | Path, quick: bool = False, workers: int | None = None,
              executor: str = "local", scheduler: Any = None, progress: bool = True) -> Path:
    """Run the reproduction into ``out``; return the path of ``results.md``.

    Args:
        out: output folder (data cache, results log, CSV summaries, figures, results page).
        reference: the folder of the reference data (``delan_characters.npz``, ``uci_characters_labelled_half.npz``).
        quick: the small plan (:data:`QUICK`) instead of :data:`FULL`.
        workers: parallel fits (default: the machine's cores).
        executor: ``"local"`` or ``"dask"`` (a cluster), see :func:`sysid.experiments.sweep.run_sweep`.
        scheduler: for dask, a scheduler address, a client or a cluster (see :func:`sysid.experiments.sweep.run_sweep`).
        progress: print progress lines.
    """
    from sysid.errors import DatasetError
    from sysid.experiments.sweep import run_sweep, summarize

    out, reference = Path(out), Path(reference)
    if not (reference / "delan_characters.npz").is_file():
        raise DatasetError(f"reference data not found in {reference} (delan_characters.npz)")
    plan = QUICK if quick else FULL
    t0 = time.perf_counter()
    paths = _prepare_data(out, reference, plan, progress)
    t_data = time.perf_counter() - t0
    tasks = _tasks(paths, plan)
    df = run_sweep(tasks, fit_and_score, out / "results.jsonl", executor=executor, scheduler=scheduler,
                   n_workers=workers, progress=progress)
    t_sweep = time.perf_counter() - t0 - t_data
    errors = df[df["status"] != "ok"]
    figs = _trace_figures(out, paths, plan)
    curves = {}
    for exp, label in (("reacher_curve_reference", "reference joint-space data"),
                       ("reacher_curve_pipeline", "sysid's pipeline from pen-tip data")):
        curves[exp] = _curve_table(df, exp)
        if not curves[exp].empty:
            curves[exp].to_csv(out / f"summary_{exp}.csv", index=False)
            figs.append(_plot_curve(out, f"fig5_{exp}", curves[exp], "unique training characters (one sample each)",
                                    f"Figure 5: reacher, {label}"))
    curves["cartpole_curve"] = _curve_table(df, "cartpole_curve")
    if not curves["cartpole_curve"].empty:
        curves["cartpole_curve"].to_csv(out / "summary_cartpole_curve.csv", index=False)
        figs.append(_plot_curve(out, "fig8_cartpole_curve", curves["cartpole_curve"],
                                f"unique training types ({plan.per_kind} samples each)", "Figure 8: cartpole"))
    tables = {exp: _table1(df, exp) for exp in ("cartpole_table", "cartpole_table_200hz", "cartpole_table_noisy")}
    for exp in tables:
        d = df[df["experiment"] == exp]
        if not d.empty:
            summarize(d, ["held_out", "model"], "mse_u").to_csv(out / f"summary_{exp}.csv", index=False)
    elapsed = time.perf_counter() - t0
    lines = [
        f"# Reproduction of the paper's experiments ({'quick' if quick else 'full'} plan)\n",
        f"Generated by `python benchmarks/reproduce.py{' --quick' if quick else ''}` in {elapsed:.0f} s "
        f"(data {t_data:.0f} s, {len(df)} fits {t_sweep:.0f} s) on {workers or 'all'} worker(s). "
        "Every network is trained "
        f"{plan.epochs} epochs; {plan.seeds} seeds per cell. Score: test MSE of the actuator inputs u "
        "(per sample the squared error summed over the inputs; for the cartpole the cart force [N^2]). "
        f"Failed fits: {len(errors)}.\n",
        "Plan: " + json.dumps({k: v for k, v in plan.__dict__.items()}) + "\n",
        "## Table 1: cartpole, leave one task type out (mean ± std of the test MSE)\n",
        f"Training: {plan.per_kind} samples of each other type. Columns `paper …` are the paper's Table 1.\n",
        _markdown(tables["cartpole_table"]),
        "\n## Cartpole at 200 Hz\n", _markdown(tables["cartpole_table_200hz"]),
        f"\n## Cartpole with sensor noise ({plan.noise}; trained on noisy data, scored on the clean truth)\n",
        _markdown(tables["cartpole_table_noisy"]),
        "\n## Figure 8: cartpole, test MSE vs number of training types (mean [95% CI])\n",
        _curve_markdown(curves["cartpole_curve"]),
        "\n## Figure 5: reacher, test MSE vs number of training characters (mean [95% CI])\n",
        "Reference joint-space data:\n\n", _curve_markdown(curves["reacher_curve_reference"]),
        "\nsysid's pipeline from the raw pen-tip data:\n\n",
        _curve_markdown(curves.get("reacher_curve_pipeline", pd.DataFrame())),
        "\n## Positive definiteness of the learned H\n",
        "Smallest eigenvalue of Ĥ over the test states, worst over all fits: " + _pd_line(df) + "\n",
        "\n## Figures\n",
        *[f"![{p.stem}]({p.name})\n" for p in figs],
    ]
    page = out / "results.md"
    page.write_text("\n".join(lines))
    return page
