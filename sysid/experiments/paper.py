"""The paper's experiments, as sweeps of independent fits (see ``benchmarks/reproduce.py``).

Protocol (Lutter et al.'s and the paper's): every network trained 200 epochs; each cell repeated over seeds;
the score is the test MSE of the actuator inputs, per sample the squared error summed over the inputs,
averaged over the held-out samples (for the reacher the inputs are both joint torques; for the cartpole the
cart force — the only input there is, so that every identifier, whatever it says of the passive joint, is
scored on the same quantity). Rows also carry the MSE of the generalized forces where a model has them.

* **Reacher.** ``reacher_curve``: train on one sample of ``n`` random characters, test on the remaining
  characters (the paper's Figure 5); ``reacher_on_a``: one sample of 1, 5, 10 characters other than ``a``,
  predicted vs true on ``a`` (Figures 3 and 4).
* **Cartpole.** ``cartpole_table``: leave one task type out, train on ``per_kind`` samples of each other type
  (Table 1); ``cartpole_curve``: train on ``per_kind`` samples of ``n`` random types, test on the others
  (Figure 8); ``cartpole_on`` the revolution type (Figures 6 and 7).

Tasks are plain dicts naming the data file and the trajectory ids, so that any worker process can run them
(:func:`fit_and_score`) and a sweep can resume.
"""

from __future__ import annotations

import itertools
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from sysid.data.cartpole import TASK_NUMBERS
from sysid.diagnostics.torque import mse_sum

if TYPE_CHECKING:
    from sysid.data import Dataset

__all__ = ["fit_and_score", "reacher_curve_tasks", "cartpole_table_tasks", "cartpole_curve_tasks",
           "fit_on", "PAPER_TABLE1", "TYPE_NUMBER"]

#: the paper's Table 1: held-out type -> {column: (mean, std)}; MSE of the cartpole "torques".
PAPER_TABLE1 = {
    1: {"delan-free": (0.18, 0.04), "delan-zero": (0.06, 0.04), "ffnn": (1.1, 1.3)},
    2: {"delan-free": (85.8, 58.3), "delan-zero": (93.5, 63.4), "ffnn": (55.3, 13.4)},
    3: {"delan-free": (299.0, 130.0), "delan-zero": (589.0, 458.0), "ffnn": (118.0, 6.5)},
    4: {"delan-free": (0.40, 0.18), "delan-zero": (0.23, 0.13), "ffnn": (6.2, 2.8)},
}
TYPE_NUMBER = TASK_NUMBERS  # task name -> the paper's type number


def _ids_by_kind(dataset: Dataset) -> dict[str, list[int]]:
    out: dict[str, list[int]] = {}
    for tid, kind in dataset.frame.groupby("traj", sort=False)["kind"].first().items():
        out.setdefault(str(kind), []).append(int(tid))
    return out


def _sample(ids: dict[str, list[int]], kinds: list[str], per_kind: int, rng: np.random.Generator) -> list[int]:
    from sysid.errors import DatasetError

    chosen = []
    for k in kinds:
        if len(ids[k]) < per_kind:
            raise DatasetError(f"kind {k!r} has {len(ids[k])} trajectories, fewer than the {per_kind} asked for")
        chosen += sorted(int(i) for i in rng.choice(ids[k], size=per_kind, replace=False))
    return chosen


def _curve_tasks(dataset: Dataset, data_path: str, robot: str, kinds: list[str], levels: list[int], seeds: list[int],
                 models: list[str], epochs: int, per_kind: int, experiment: str, rng_offset: int,
                 sort_train: bool) -> list[dict[str, Any]]:
    """A learning curve: ``per_kind`` samples of ``n`` random kinds to train on, the others' trajectories to test."""
    ids = _ids_by_kind(dataset)
    tasks = []
    for n, seed in itertools.product(levels, seeds):
        rng = np.random.default_rng([seed, rng_offset + n])
        train_kinds = [str(k) for k in rng.choice(kinds, size=n, replace=False)]
        train_kinds = sorted(train_kinds) if sort_train else train_kinds
        train = _sample(ids, train_kinds, per_kind, rng)
        test = [i for k in kinds if k not in train_kinds for i in ids[k]]
        for model in models:
            tasks.append({"experiment": experiment, "robot": robot, "data": data_path, "model": model,
                          "seed": seed, "epochs": epochs, "level": n, "train_kinds": train_kinds,
                          "train": train, "test": test})
    return tasks


def reacher_curve_tasks(dataset: Dataset, data_path: str, levels: list[int], seeds: list[int], models: list[str],
                        epochs: int, experiment: str = "reacher_curve") -> list[dict[str, Any]]:
    """Figure 5: one sample of ``n`` random characters to train, all trajectories of the others to test."""
    return _curve_tasks(dataset, data_path, "reacher", sorted(_ids_by_kind(dataset)), levels, seeds, models, epochs,
                        per_kind=1, experiment=experiment, rng_offset=0, sort_train=True)


def cartpole_table_tasks(dataset: Dataset, data_path: str, seeds: list[int], models: list[str], epochs: int,
                         per_kind: int = 5, held_out: list[str] | None = None, experiment: str = "cartpole_table",
                         test_data: str | None = None) -> list[dict[str, Any]]:
    """Table 1: for each held-out type, ``per_kind`` random samples of every other type to train on.

    ``test_data`` (optional) names another file with the same trajectory ids to test on (e.g. the clean
    version of noisy training data).
    """
    ids = _ids_by_kind(dataset)
    kinds = list(ids)
    tasks = []
    for out, seed in itertools.product(held_out or kinds, seeds):
        rng = np.random.default_rng([seed, TYPE_NUMBER.get(out, 0)])
        train_kinds = [k for k in kinds if k != out]
        train = _sample(ids, train_kinds, per_kind, rng)
        for model in models:
            tasks.append({"experiment": experiment, "robot": "cartpole", "data": data_path, "model": model,
                          "seed": seed, "epochs": epochs, "held_out": out, "train_kinds": train_kinds,
                          "train": train, "test": ids[out], "test_data": test_data})
    return tasks


def cartpole_curve_tasks(dataset: Dataset, data_path: str, levels: list[int], seeds: list[int], models: list[str],
                         epochs: int, per_kind: int = 5, experiment: str = "cartpole_curve") -> list[dict[str, Any]]:
    """Figure 8: ``per_kind`` samples of ``n`` random types to train on, the other types to test."""
    return _curve_tasks(dataset, data_path, "cartpole", list(_ids_by_kind(dataset)), levels, seeds, models, epochs,
                        per_kind=per_kind, experiment=experiment, rng_offset=100, sort_train=False)


def fit_on(task: dict[str, Any]) -> tuple[Any, Any, Any]:
    """Fit the task's model; return ``(model, train, test)`` datasets and model."""
    from sysid.data import Dataset
    from sysid.identifiers.registry import make_identifier
    from sysid.robot import load_robot

    robot = load_robot(task["robot"])
    data = Dataset.load(task["data"], robot)
    train = data.select(trajectories=task["train"])
    test_source = Dataset.load(task["test_data"], robot) if task.get("test_data") else data
    test = test_source.select(trajectories=task["test"])
    model = make_identifier(task["model"], robot, epochs=task.get("epochs"), seed=task["seed"]).fit(train)
    return model, train, test


def fit_and_score(task: dict[str, Any]) -> dict[str, Any]:
    """Fit one task and score it on its test trajectories (a sweep task function).

    Returns:
        ``mse_u`` (actuator inputs), ``mse_tau`` (generalized forces, NaN without), ``train_mse_u``,
        ``fit_s`` (wall time of the fit [s]), ``min_eig_H`` (smallest eigenvalue of the learned inertia
        matrix over the test states; NaN for models without one), sample counts.
    """
    t0 = time.perf_counter()
    model, train, test = fit_on(task)
    fit_s = time.perf_counter() - t0
    pred = model.predict(test.q, test.qd, test.qdd)
    train_pred = model.predict(train.q, train.qd, train.qdd)
    min_eig = float("nan")
    if model.has("mass_matrix"):
        min_eig = float(np.linalg.eigvalsh(model.mass_matrix(test.q)).min())
    return {"mse_u": mse_sum(pred.u, test.u), "mse_tau": mse_sum(pred.tau, test.tau),
            "train_mse_u": mse_sum(train_pred.u, train.u), "fit_s": fit_s, "min_eig_H": min_eig,
            "n_train": len(train), "n_test": len(test),
            "train": None, "test": None}  # the id lists stay in the task, not in every CSV row
