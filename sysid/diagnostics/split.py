"""The force split: the model's inertial, Coriolis/centrifugal and gravity terms against the exact ones.

The model's ``Ĥ q̈``, ``ĉ`` and ``ĝ`` against the exact ``H q̈``, ``c`` and ``g`` of the robot, and the error of
``Ĥ`` itself.

Per term ``x ∈ {H q̈, c, g}`` and joint ``j`` over the samples ``k``:
``MSE_j = mean_k (x̂_kj − x_kj)²`` [(N m)² or N²] and ``nMSE_j = MSE_j / mean_k x_kj²`` (NaN when the exact term is
identically zero on that joint). The inertia error is the relative Frobenius error
``e_k = ‖Ĥ(q_k) − H(q_k)‖_F / ‖H(q_k)‖_F``, reported as its mean and maximum over the samples.
A term the model does not have gives rows with status ``"not available"`` and NaN values.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from sysid.diagnostics._common import OK, call, check_inputs, check_simulated, subsample

if TYPE_CHECKING:
    from sysid.data import Dataset
    from sysid.identifiers import Model
    from sysid.robot import Robot

__all__ = ["force_split_error", "mass_matrix_error", "split_terms", "SPLIT_TERMS"]

#: term name -> what it is.
SPLIT_TERMS = {"inertial": "H(q) qdd", "coriolis": "c(q, qd) = C(q, qd) qd", "gravity": "g(q)"}


def split_terms(model: Model | Robot, q: np.ndarray, qd: np.ndarray,
                qdd: np.ndarray) -> dict[str, tuple[np.ndarray | None, str]]:
    """The model's three terms at the given states: ``{term: (array (N, nv) or None, status)}``.

    Args:
        model: a :class:`sysid.identifiers.Model` (or anything with ``mass_matrix``, ``coriolis``, ``gravity``).
        q: ``(N, nq)`` positions.
        qd: ``(N, nv)`` velocities.
        qdd: ``(N, nv)`` accelerations.
    """
    H, sH = call(model.mass_matrix, q)
    inertial = None if H is None else np.einsum("nij,nj->ni", H, qdd)
    return {"inertial": (inertial, sH), "coriolis": call(model.coriolis, q, qd), "gravity": call(model.gravity, q)}


def force_split_error(model: Model, dataset: Dataset, robot: Robot, max_samples: int | None = 5000,
                      seed: int = 0) -> pd.DataFrame:
    """Per-joint error of ``Ĥ q̈``, ``ĉ`` and ``ĝ`` against the exact terms.

    Args:
        model: the fitted model.
        dataset: states ``q, qd, qdd`` to evaluate at.
        robot: the exact robot.
        max_samples: evaluate on a random subset of at most this many samples (None: all).
        seed: seed of that subset.

    Returns:
        Columns ``model, term, joint, mse, nmse, n, status``; ``joint = "all"`` rows average over joints.
    """
    check_simulated(dataset, 'force_split_error')
    check_inputs([model], robot, dataset)
    idx = subsample(len(dataset), max_samples, seed)
    q, qd, qdd = dataset.q[idx], dataset.qd[idx], dataset.qdd[idx]
    exact = split_terms(robot, q, qd, qdd)
    mine = split_terms(model, q, qd, qdd)
    rows = []
    joints = list(robot.joint_names)
    for term in SPLIT_TERMS:
        truth = exact[term][0]
        pred, status = mine[term]
        if pred is not None and (pred.shape != truth.shape or not np.all(np.isfinite(pred))):
            pred, status = None, "failed: wrong shape or non-finite values"
        if pred is None:
            for j in joints + ["all"]:
                rows.append({"model": model.name, "term": term, "joint": j, "mse": np.nan, "nmse": np.nan,
                             "n": len(idx), "status": status})
            continue
        mse = ((pred - truth) ** 2).mean(axis=0)
        ms = (truth ** 2).mean(axis=0)
        scale = max(1.0, float(ms.max()))
        nmse = np.where(ms > 1e-20 * scale, mse / np.where(ms > 0, ms, 1.0), np.nan)
        for i, j in enumerate(joints):
            rows.append({"model": model.name, "term": term, "joint": j, "mse": float(mse[i]),
                         "nmse": float(nmse[i]), "n": len(idx), "status": OK})
        finite = np.isfinite(nmse)
        rows.append({"model": model.name, "term": term, "joint": "all", "mse": float(mse.mean()),
                     "nmse": float(nmse[finite].mean()) if finite.any() else np.nan, "n": len(idx), "status": OK})
    return pd.DataFrame(rows, columns=["model", "term", "joint", "mse", "nmse", "n", "status"])


def mass_matrix_error(model: Model, dataset: Dataset, robot: Robot, max_samples: int | None = 5000,
                      seed: int = 0) -> pd.DataFrame:
    """Relative Frobenius error of the inertia matrix, ``‖Ĥ − H‖_F / ‖H‖_F``, over the data's positions.

    Returns:
        One row: ``model, frob_rel_mean, frob_rel_max, n, status``.
    """
    check_simulated(dataset, 'mass_matrix_error')
    check_inputs([model], robot, dataset)
    idx = subsample(len(dataset), max_samples, seed)
    q = dataset.q[idx]
    Hhat, status = call(model.mass_matrix, q)
    row = {"model": model.name, "frob_rel_mean": np.nan, "frob_rel_max": np.nan, "n": len(idx), "status": status}
    if Hhat is not None:
        H = robot.mass_matrix(q)
        if Hhat.shape != H.shape or not np.all(np.isfinite(Hhat)):
            row["status"] = "failed: wrong shape or non-finite values"
        else:
            e = np.linalg.norm(Hhat - H, axis=(1, 2)) / np.linalg.norm(H, axis=(1, 2))
            row.update(frob_rel_mean=float(e.mean()), frob_rel_max=float(e.max()))
    return pd.DataFrame([row])
