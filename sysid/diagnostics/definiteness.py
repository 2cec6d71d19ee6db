"""Positive definiteness of the learned inertia matrix ``Ĥ(q)``.

A physical inertia matrix is symmetric positive definite everywhere. For each evaluated position we take the
eigenvalues ``λ`` of the symmetric part ``(Ĥ + Ĥᵀ)/2`` (whose definiteness is that of the quadratic form
``q̇ᵀ Ĥ q̇``), and report the smallest one ``λ_min`` [kg m², kg m or kg], the condition number
``κ = λ_max / λ_min`` (``inf`` when ``λ_min ≤ 0``) and the number of *violations* ``λ_min ≤ 0``.

Two sets of positions (``where`` column):

* ``"data"``: the dataset's positions;
* ``"limits"``: positions drawn uniformly across the joint limits. Limits that are infinite or beyond
  ``±1e6`` (URDF continuous joints, unset limits) are capped to the data's range of that coordinate, or to
  ``±π`` if the data does not move it. For robots with ``nq ≠ nv`` (continuous joints stored as cos/sin) the
  positions are ``neutral ⊕ v`` with ``v`` uniform in ``[−π, π]`` per velocity coordinate.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from sysid.diagnostics._common import call, check_inputs, subsample

if TYPE_CHECKING:
    from sysid.data import Dataset
    from sysid.identifiers import Model
    from sysid.robot import Robot

__all__ = ["mass_matrix_eigenvalues", "definiteness", "summarize_definiteness", "sample_positions"]


def sample_positions(robot: Robot, n: int, seed: int = 0, data_q: np.ndarray | None = None) -> np.ndarray:
    """``n`` positions ``(n, nq)`` drawn uniformly across the (capped) joint limits; see the module docstring."""
    rng = np.random.default_rng(seed)
    if robot.nq != robot.nv:
        v = rng.uniform(-np.pi, np.pi, size=(n, robot.nv))
        return robot.integrate(np.broadcast_to(robot.neutral(), (n, robot.nq)), v)
    if data_q is not None and len(data_q):
        dlo, dhi = data_q.min(axis=0), data_q.max(axis=0)
    else:
        dlo, dhi = np.full(robot.nq, -np.pi), np.full(robot.nq, np.pi)
    dlo = np.where(dhi > dlo, dlo, -np.pi)
    dhi = np.where(dhi > dlo, dhi, np.pi)
    lo, hi = robot.bounded_position_limits((dlo, dhi))
    hi = np.maximum(hi, lo)
    return rng.uniform(lo, hi, size=(n, robot.nq))


def mass_matrix_eigenvalues(model: Model, dataset: Dataset, robot: Robot, n_limits: int = 1000,
                            max_samples: int | None = 5000, seed: int = 0) -> pd.DataFrame:
    """Per-position extreme eigenvalues of ``Ĥ``, on the data and across the joint limits.

    Args:
        model: the fitted model.
        dataset: its positions are the ``"data"`` set (a random subset of at most ``max_samples``).
        robot: the exact robot (limits, configuration space).
        n_limits: number of positions drawn across the limits.
        max_samples: cap on the data positions (None: all).
        seed: seed of the subset and of the draw.

    Returns:
        Long table ``model, where, sample, lambda_min, lambda_max, cond, status`` — one row per position; a model
        without ``mass_matrix`` gets one row per set with status ``"not available"`` and NaN values.
    """
    check_inputs([model], robot, dataset)
    q_data = dataset.q
    sets = {"data": q_data[subsample(len(dataset), max_samples, seed)],
            "limits": sample_positions(robot, n_limits, seed, q_data)}
    frames = []
    for where, q in sets.items():
        H, status = call(model.mass_matrix, q)
        if H is not None and (H.shape != (len(q), robot.nv, robot.nv) or not np.all(np.isfinite(H))):
            H, status = None, "failed: wrong shape or non-finite values"
        if H is None:
            frames.append(pd.DataFrame([{"model": model.name, "where": where, "sample": -1, "lambda_min": np.nan,
                                         "lambda_max": np.nan, "cond": np.nan, "status": status}]))
            continue
        lam = np.linalg.eigvalsh(0.5 * (H + np.swapaxes(H, 1, 2)))
        lmin, lmax = lam[:, 0], lam[:, -1]
        cond = np.full(len(q), np.inf)
        pos = lmin > 0
        cond[pos] = lmax[pos] / lmin[pos]
        frames.append(pd.DataFrame({"model": model.name, "where": where, "sample": np.arange(len(q)),
                                    "lambda_min": lmin, "lambda_max": lmax, "cond": cond, "status": status}))
    return pd.concat(frames, ignore_index=True)


def definiteness(model: Model, dataset: Dataset, robot: Robot, n_limits: int = 1000, max_samples: int | None = 5000,
                 seed: int = 0) -> pd.DataFrame:
    """Smallest eigenvalue, condition number and violations of ``Ĥ`` on the data and across the limits.

    Same arguments as :func:`mass_matrix_eigenvalues`; returns :func:`summarize_definiteness` of it.
    """
    return summarize_definiteness(mass_matrix_eigenvalues(model, dataset, robot, n_limits, max_samples, seed))


def summarize_definiteness(eigenvalues: pd.DataFrame) -> pd.DataFrame:
    """Summarize :func:`mass_matrix_eigenvalues` per model and set.

    Returns:
        ``model, where, n, lambda_min, lambda_min_median, cond_max, cond_median, violations, status``: the
        smallest ``λ_min`` over the positions, its median, the largest and median ``κ``, and the count of
        ``λ_min ≤ 0``. NaN (and ``violations`` NaN) where not available.
    """
    rows = []
    for (name, where), g in eigenvalues.groupby(["model", "where"], sort=False):
        status = g["status"].iloc[0]
        if status != "ok":
            rows.append({"model": name, "where": where, "n": 0, "lambda_min": np.nan, "lambda_min_median": np.nan,
                         "cond_max": np.nan, "cond_median": np.nan, "violations": np.nan, "status": status})
            continue
        rows.append({"model": name, "where": where, "n": len(g), "lambda_min": float(g["lambda_min"].min()),
                     "lambda_min_median": float(g["lambda_min"].median()), "cond_max": float(g["cond"].max()),
                     "cond_median": float(g["cond"].median()), "violations": int((g["lambda_min"] <= 0).sum()),
                     "status": status})
    return pd.DataFrame(rows, columns=["model", "where", "n", "lambda_min", "lambda_min_median", "cond_max",
                                       "cond_median", "violations", "status"])
