"""Forward rollouts from held-out initial states, driven by the recorded inputs.

For each trajectory of the dataset, the model's forward dynamics ``q̈ = f̂(q, q̇, u)`` is integrated from the
trajectory's first sample ``(q_0, q̇_0)`` with the recorded inputs held constant between the data times
(zero-order hold: ``u(t) = u_k`` on ``[t_k, t_{k+1})``), by classical RK4 with ``substeps`` steps per sample
interval. The position error at each data time is ``e_k = ‖q̂(t_k) ⊖ q_k‖₂`` (Euclidean norm over the
coordinates, mixing rad and m for robots with both joint types).

The *time to threshold* is the first ``t_k − t_0`` with ``e_k > threshold`` (default 0.1 rad or m); a runaway
(non-finite state or ``|q|, |q̇| > max_state``) counts as exceeding it at the time it is detected, and a rollout
that never exceeds it within the trajectory has ``inf`` (``exceeded`` False). Models without
``forward_dynamics`` get rows with status ``"not available"``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from sysid.diagnostics._common import NOT_AVAILABLE, OK, check_inputs, simulate, trajectory_slices, unavailable
from sysid.errors import NotAvailable

if TYPE_CHECKING:
    from sysid.data import Dataset
    from sysid.identifiers import Model
    from sysid.robot import Robot

__all__ = ["rollout_error", "summarize_rollouts", "rollouts", "with_reference_time", "DEFAULT_THRESHOLD"]

DEFAULT_THRESHOLD = 0.1
SERIES_COLUMNS = ["model", "traj", "t", "error", "status"]
SUMMARY_COLUMNS = ["model", "traj", "horizon", "threshold", "time_to_threshold", "exceeded", "final_error",
                   "max_error", "status"]


def rollout_error(model: Model, dataset: Dataset, robot: Robot, substeps: int = 10, max_state: float = 1e6,
                  max_trajectories: int | None = None, max_horizon: float | None = None) -> pd.DataFrame:
    """Position error over time of input-driven rollouts, one per trajectory.

    Args:
        model: the fitted model (needs ``forward_dynamics``).
        dataset: the (held-out) trajectories; each needs at least two samples.
        robot: the exact robot (configuration space ``⊕``, ``⊖``).
        substeps: RK4 steps per sample interval.
        max_state: runaway bound on ``|q|`` and ``|q̇|``.
        max_trajectories: roll out only the first this many trajectories (None: all).
        max_horizon: roll out only each trajectory's first ``max_horizon`` seconds (None: all of it); the
            time to threshold is then ``inf`` when the error stays below it over that horizon.

    Returns:
        Long table ``model, traj, t, error, status``: ``t`` [s] from the trajectory's start, ``error`` [rad or m]
        (NaN after a runaway), ``status`` per trajectory (``ok``, ``diverged``, ``failed: ...``,
        ``not available``).
    """
    check_inputs([model], robot, dataset)
    slices = [(tid, idx) for tid, idx in trajectory_slices(dataset) if len(idx) >= 2]
    if max_trajectories is not None:
        slices = slices[:max_trajectories]
    if max_horizon is not None:
        t0 = dataset.t
        slices = [(tid, idx[t0[idx] - t0[idx[0]] <= max_horizon * (1 + 1e-12)]) for tid, idx in slices]
        slices = [(tid, idx) for tid, idx in slices if len(idx) >= 2]
    if not model.has("forward_dynamics") or not slices:
        return pd.DataFrame([{"model": model.name, "traj": -1, "t": np.nan, "error": np.nan,
                              "status": NOT_AVAILABLE}], columns=SERIES_COLUMNS)
    t_all, q_all, qd_all, u_all = dataset.t, dataset.q, dataset.qd, dataset.u
    # trajectories on the same time grid are rolled out together, as one batch: at a fixed sample rate all
    # of them (the shorter ones padded by holding their last input, their records past their end dropped)
    groups: dict[bytes, list[tuple[int, np.ndarray]]] = {}
    for tid, idx in slices:
        dts = np.diff(t_all[idx])
        key = (b"rate" + np.round(dts[0], 12).tobytes() if np.allclose(dts, dts[0], rtol=1e-9, atol=1e-12)
               else np.round(t_all[idx] - t_all[idx[0]], 12).tobytes())
        groups.setdefault(key, []).append((tid, idx))
    frames = {}
    for members in groups.values():
        longest = max(members, key=lambda m: len(m[1]))[1]
        T = len(longest)
        tt = t_all[longest] - t_all[longest[0]]
        stack = np.stack([np.concatenate([idx, np.full(T - len(idx), idx[-1])]) for _, idx in members], axis=1)
        try:
            qs, _, alive, status = simulate(model.forward_dynamics, robot, q_all[stack[0]], qd_all[stack[0]],
                                            u_all[stack[:-1]], np.diff(tt), substeps, max_state)
        except NotAvailable:
            return pd.DataFrame([{"model": model.name, "traj": -1, "t": np.nan, "error": np.nan,
                                  "status": NOT_AVAILABLE}], columns=SERIES_COLUMNS)
        for b, (tid, idx) in enumerate(members):
            n = len(idx)
            live = alive[:n, b]
            err = np.full(n, np.nan)
            if live.any():
                err[live] = np.linalg.norm(robot.difference(q_all[idx][live], qs[:n][live, b]), axis=-1)
            st = status[b] if not live.all() else OK  # what happened past this trajectory's end does not count
            frames[tid] = pd.DataFrame({"model": model.name, "traj": tid, "t": t_all[idx] - t_all[idx[0]],
                                        "error": err, "status": st})
    return pd.concat([frames[tid] for tid, _ in slices], ignore_index=True)[SERIES_COLUMNS]


def summarize_rollouts(series: pd.DataFrame, threshold: float = DEFAULT_THRESHOLD) -> pd.DataFrame:
    """Per (model, trajectory): horizon, time to threshold, final and maximum error, from :func:`rollout_error`.

    Returns:
        Columns ``model, traj, horizon, threshold, time_to_threshold, exceeded, final_error, max_error, status``
        (times in s, errors in rad or m; ``time_to_threshold = inf`` if never exceeded, NaN if not available).
    """
    rows = []
    for (name, tid), g in series.groupby(["model", "traj"], sort=False):
        status = g["status"].iloc[0]
        if unavailable(status) or g["t"].isna().all():
            rows.append({"model": name, "traj": tid, "horizon": np.nan, "threshold": threshold,
                         "time_to_threshold": np.nan, "exceeded": np.nan, "final_error": np.nan,
                         "max_error": np.nan, "status": status})
            continue
        t = g["t"].to_numpy(dtype=float)
        e = g["error"].to_numpy(dtype=float)
        over = ~np.isfinite(e) | (np.nan_to_num(e, nan=np.inf) > threshold)
        first = int(np.argmax(over)) if over.any() else -1
        finite = np.isfinite(e)
        rows.append({"model": name, "traj": tid, "horizon": float(t[-1]), "threshold": threshold,
                     "time_to_threshold": float(t[first]) if first >= 0 else np.inf, "exceeded": bool(first >= 0),
                     "final_error": float(e[-1]), "max_error": float(e[finite].max()) if finite.any() else np.nan,
                     "status": status})
    return pd.DataFrame(rows, columns=SUMMARY_COLUMNS)


def rollouts(model: Model, dataset: Dataset, robot: Robot, threshold: float = DEFAULT_THRESHOLD, substeps: int = 10,
             max_state: float = 1e6, max_trajectories: int | None = None,
             max_horizon: float | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``(series, summary)``: :func:`rollout_error` and its :func:`summarize_rollouts`."""
    series = rollout_error(model, dataset, robot, substeps, max_state, max_trajectories, max_horizon)
    return series, summarize_rollouts(series, threshold)


def with_reference_time(summary: pd.DataFrame, reference: str) -> pd.DataFrame:
    """``summary`` with a ``reference_time_to_threshold`` column.

    The column is the ``reference`` model's own time to threshold on the same trajectory (NaN where the
    reference was not rolled out).

    An open-loop-unstable arm leaves the threshold after a second or two even under its exact dynamics (the
    recorded inputs are held constant between samples); a model's time reads against that time, not against
    the trajectory's horizon.
    """
    ref = summary[summary["model"] == reference].drop_duplicates("traj").set_index("traj")["time_to_threshold"]
    out = summary.copy()
    out["reference_time_to_threshold"] = out["traj"].map(ref).astype(float)
    return out
