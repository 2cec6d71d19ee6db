"""Physics-consistency diagnostics of identified models, against the robot's exact (Pinocchio) dynamics.

Pure numerics: every function takes ``(model, dataset, robot, ...)`` — a fitted
:class:`sysid.identifiers.Model`, a :class:`sysid.data.Dataset` and the exact :class:`sysid.Robot` — and
returns a tidy :class:`pandas.DataFrame` with a ``model`` column (``model.name``) and a ``status`` column.
What a model can be asked is its declared ``model.provides`` (``model.has(...)``); a diagnostic that does not
apply to a model gives rows with status ``"not available"`` and NaN values; it never fakes a number. A model
or dataset of another robot is refused by :func:`run_all` with one line. Nothing here plots or writes, and
importing this package does not import torch.

Modules: :mod:`~sysid.diagnostics.torque` (prediction error), :mod:`~sysid.diagnostics.split`
(``H q̈ / c / g`` and ``Ĥ`` errors), :mod:`~sysid.diagnostics.definiteness` (eigenvalues of ``Ĥ``),
:mod:`~sysid.diagnostics.energy` (power balance, free-rollout drift), :mod:`~sysid.diagnostics.structure`
(skew-symmetry of ``Ḣ − 2C``), :mod:`~sysid.diagnostics.rollout` (input-driven rollouts).
:func:`run_all` runs them all; :func:`summary_table` ranks the models. On measured data, where the URDF is a
prior and not a truth, :func:`run_measured` (:mod:`~sysid.diagnostics.measured`) runs what needs no true model
and :func:`measured_summary_table` ranks the models beside the URDF's nominal baseline.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from sysid.diagnostics._common import NOT_AVAILABLE, OK, check_inputs, check_simulated, reference_model
from sysid.diagnostics.definiteness import (
    definiteness,
    mass_matrix_eigenvalues,
    sample_positions,
    summarize_definiteness,
)
from sysid.diagnostics.energy import free_energy_drift, power_balance, power_residual_series, summarize_power
from sysid.diagnostics.measured import NOMINAL_LABEL, NOT_CHECKABLE, measured_summary_table, run_measured
from sysid.diagnostics.rollout import (
    DEFAULT_THRESHOLD,
    rollout_error,
    rollouts,
    summarize_rollouts,
    with_reference_time,
)
from sysid.diagnostics.split import SPLIT_TERMS, force_split_error, mass_matrix_error, split_terms
from sysid.diagnostics.structure import skew_symmetry
from sysid.diagnostics.torque import torque_error

if TYPE_CHECKING:
    from sysid.data import Dataset
    from sysid.identifiers import Model
    from sysid.robot import Robot

__all__ = ["torque_error", "force_split_error", "mass_matrix_error", "split_terms", "SPLIT_TERMS",
           "mass_matrix_eigenvalues", "definiteness", "summarize_definiteness", "sample_positions",
           "power_residual_series", "power_balance", "summarize_power", "free_energy_drift", "skew_symmetry",
           "rollout_error", "summarize_rollouts", "rollouts", "with_reference_time", "DEFAULT_THRESHOLD", "run_all",
           "summary_table",
           "TABLES", "NOT_AVAILABLE", "OK", "REFERENCE_LABEL",
           "run_measured", "measured_summary_table", "NOMINAL_LABEL", "NOT_CHECKABLE"]

#: label of the exact robot's rows (rollouts and structure) added by :func:`run_all` with ``reference=True``.
REFERENCE_LABEL = "reference (exact)"

#: the tables :func:`run_all` returns, and what they hold.
TABLES = {
    "torque": "MSE / nMSE of u and tau per joint and overall (torque_error)",
    "split": "error of H qdd, c, g per joint (force_split_error)",
    "mass_matrix": "relative Frobenius error of H (mass_matrix_error)",
    "eigenvalues": "lambda_min, lambda_max, cond of H per position (mass_matrix_eigenvalues)",
    "definiteness": "lambda_min, condition number, violations per model and set (summarize_definiteness)",
    "power_series": "power-balance residual per sample (power_residual_series)",
    "power": "RMS power-balance residual, normalized (summarize_power)",
    "energy_drift": "energy drift of free (u = 0) rollouts (free_energy_drift)",
    "structure": "skew-symmetry of Hdot - 2C and the energy identity (skew_symmetry)",
    "rollout": "position error over time of input-driven rollouts (rollout_error)",
    "rollout_summary": "time to threshold, final and max error per trajectory (summarize_rollouts), beside the "
                       "exact reference's own time (reference_time_to_threshold)",
}


def run_all(models: Sequence[Model], dataset: Dataset, robot: Robot, *, train: Dataset | None = None,
            threshold: float = DEFAULT_THRESHOLD, reference: bool = True, n_limits: int = 1000,
            max_samples: int | None = 5000, substeps: int = 10, max_trajectories: int | None = 5,
            rollout_horizon: float | None = 3.0, power_samples: int | None = 5000,
            drift_states: int = 3, drift_duration: float = 1.0, drift_dt: float = 1e-3,
            seed: int = 0, timings: dict[str, float] | None = None) -> dict[str, pd.DataFrame]:
    """Run every diagnostic on every model.

    Statistics that do not need every sample are computed on a subset (each table's ``n``, ``horizon`` or
    trajectory count says how many; the report prints "computed on N of M samples"): the split, eigenvalue
    and structure diagnostics on a random ``max_samples``, the power balance on the first samples of every
    trajectory (``power_samples`` in all, consecutive for the time derivative), the rollouts on the first
    ``max_trajectories`` trajectories over their first ``rollout_horizon`` seconds. The torque error always
    uses every sample. ``None`` for any of them: no subset.

    Args:
        models: fitted models (their names should be distinct).
        dataset: the evaluation (test) dataset.
        robot: the exact robot.
        train: optionally the training dataset: adds ``split = "train"`` rows to the torque table.
        threshold: rollout error threshold [rad or m].
        reference: add the exact robot, labelled :data:`REFERENCE_LABEL`, to the rollout and structure tables.
        n_limits: positions drawn across the joint limits for the eigenvalues.
        max_samples: cap on the samples used by the split, eigenvalue and structure diagnostics.
        substeps: RK4 steps per sample interval in the rollouts.
        max_trajectories: roll out only the first this many test trajectories (None: all).
        rollout_horizon: roll out each over its first this many seconds (None: all of it).
        power_samples: cap on the samples of the power balance (None: all).
        drift_states: number of starting states of the free (``u = 0``) rollouts.
        drift_duration: length of each free rollout [s].
        drift_dt: RK4 step of the free rollouts [s].
        seed: seed of every random subset and draw.
        timings: if given, filled with the wall time [s] of each diagnostic summed over the models
            (``torque, split, mass_matrix, eigenvalues, power, energy_drift, structure, rollout``).

    Returns:
        ``{name: DataFrame}`` for the names in :data:`TABLES`, each the concatenation over the models.

    Raises:
        ModelError: a model fitted for another robot (joint count, actuated joints or URDF).
        DatasetError: ``dataset`` or ``train`` made for another robot, or measured ``dataset``: these diagnostics
            compare with ``robot`` as the exact model, which measured data do not have (:func:`run_measured` scores
            against the measured torques, with the URDF as a baseline).
    """
    models = list(models)
    check_simulated(dataset, "run_all")
    check_inputs(models, robot, dataset, train)
    ref = [reference_model(robot, REFERENCE_LABEL)] if reference else []
    out: dict[str, list[pd.DataFrame]] = {k: [] for k in TABLES}
    clock = timings if timings is not None else {}

    def add(table: str, key: str, fn: Any, *args: Any, **kwargs: Any) -> None:
        t0 = time.perf_counter()
        out[table].append(fn(*args, **kwargs))
        clock[key] = clock.get(key, 0.0) + time.perf_counter() - t0

    for m in models:
        if train is not None:
            add("torque", "torque", torque_error, m, train, robot, split="train")
        add("torque", "torque", torque_error, m, dataset, robot, split="test")
        add("split", "split", force_split_error, m, dataset, robot, max_samples, seed)
        add("mass_matrix", "mass_matrix", mass_matrix_error, m, dataset, robot, max_samples, seed)
        add("eigenvalues", "eigenvalues", mass_matrix_eigenvalues, m, dataset, robot, n_limits, max_samples, seed)
        add("power_series", "power", power_residual_series, m, dataset, robot, power_samples)
        add("energy_drift", "energy_drift", free_energy_drift, m, dataset, robot, drift_states, drift_duration,
            drift_dt, seed)
    for m in models + ref:
        add("structure", "structure", skew_symmetry, m, dataset, robot, max_samples, seed)
        add("rollout", "rollout", rollout_error, m, dataset, robot, substeps, max_trajectories=max_trajectories,
            max_horizon=rollout_horizon)
    tables = {k: pd.concat(v, ignore_index=True) for k, v in out.items() if v}
    tables["definiteness"] = summarize_definiteness(tables["eigenvalues"])
    tables["power"] = summarize_power(tables["power_series"])
    tables["rollout_summary"] = with_reference_time(summarize_rollouts(tables["rollout"], threshold),
                                                    REFERENCE_LABEL)
    return {k: tables[k] for k in TABLES if k in tables}


def _value(frame: pd.DataFrame | None, model: str, column: str, how: str = "first",
           statuses: tuple[str, ...] = (OK,), **where: Any) -> Any:
    """One number for ``model`` from ``frame`` (rows filtered by ``where``), or ``"n/a"``."""
    if frame is None or frame.empty:
        return "n/a"
    g = frame[frame["model"] == model]
    for k, v in where.items():
        g = g[g[k] == v]
    g = g[g["status"].isin(statuses)]
    vals = pd.to_numeric(g[column], errors="coerce").to_numpy(dtype=float)
    vals = vals[~np.isnan(vals)]
    if len(vals) == 0:
        return "n/a"
    return float({"first": vals[0], "min": vals.min(), "max": vals.max(), "sum": vals.sum(),
                  "median": np.median(vals)}[how])


def summary_table(tables: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """One row per model, ranked by the overall test MSE of the actuator inputs ``u``.

    Columns: ``rank, model, u_mse, u_nmse, tau_mse, H_frob_rel, lambda_min, pd_violations, power_residual,
    energy_drift, skew_residual, energy_identity, rollout_time_to_threshold, reference_rollout_time,
    rollout_final_error`` — the overall
    test ``u`` MSE and nMSE and ``tau`` MSE; the mean relative Frobenius error of ``Ĥ``; the smallest ``λ_min``
    and the total count of ``λ_min ≤ 0`` over the data and the limits; the normalized power residual; the median
    free-rollout drift; the skew and energy-identity residuals; the median rollout time to threshold [s]
    (``inf``: never exceeded), the exact reference's own median time on the same trajectories (an
    open-loop-unstable arm leaves the threshold early even under its exact dynamics) and the final error.
    ``"n/a"`` where the diagnostic is not available for the model.
    Models absent from the torque table (the exact reference rows) are left out.
    """
    torque = tables.get("torque")
    if torque is None or torque.empty:
        return pd.DataFrame(columns=["rank", "model"])
    split = "test" if (torque["split"] == "test").any() else torque["split"].iloc[0]
    names = list(dict.fromkeys(torque["model"]))
    rows = []
    for name in names:
        t = dict(split=split, joint="all")
        eig = tables.get("definiteness")
        rows.append({
            "model": name,
            "u_mse": _value(torque, name, "mse", quantity="u", **t),
            "u_nmse": _value(torque, name, "nmse", quantity="u", **t),
            "tau_mse": _value(torque, name, "mse", quantity="tau", **t),
            "H_frob_rel": _value(tables.get("mass_matrix"), name, "frob_rel_mean"),
            "lambda_min": _value(eig, name, "lambda_min", "min"),
            "pd_violations": _value(eig, name, "violations", "sum"),
            "power_residual": _value(tables.get("power"), name, "normalized"),
            "energy_drift": _value(tables.get("energy_drift"), name, "drift_rel", "median"),
            "skew_residual": _value(tables.get("structure"), name, "residual", check="skew"),
            "energy_identity": _value(tables.get("structure"), name, "residual", check="energy-identity"),
            "rollout_time_to_threshold": _value(tables.get("rollout_summary"), name, "time_to_threshold", "median",
                                                        statuses=(OK, "diverged")),
            "reference_rollout_time": _value(tables.get("rollout_summary"), REFERENCE_LABEL, "time_to_threshold",
                                             "median", statuses=(OK, "diverged")),
            "rollout_final_error": _value(tables.get("rollout_summary"), name, "final_error", "median"),
        })
    frame = pd.DataFrame(rows)
    key = pd.to_numeric(frame["u_mse"], errors="coerce")
    frame = frame.iloc[np.argsort(key.fillna(np.inf).to_numpy(), kind="stable")].reset_index(drop=True)
    frame.insert(0, "rank", np.arange(1, len(frame) + 1))
    if "pd_violations" in frame:
        frame["pd_violations"] = [int(v) if isinstance(v, float) else v for v in frame["pd_violations"]]
    return frame
