"""Torque error: how well a model predicts the recorded actuator inputs ``u`` and generalized forces ``tau``.

For a quantity ``y`` (``u``, ``(N, nu)``, or ``tau``, ``(N, nv)``) with prediction ``ŷ`` over ``N`` samples:

* per joint ``j``: ``MSE_j = mean_k (ŷ_kj − y_kj)²`` and ``nMSE_j = MSE_j / Var_k(y_kj)`` (NaN when the truth
  is constant, e.g. the passive pole's zero torque);
* overall (``joint = "all"``): ``mse = mean_j MSE_j``, ``nmse = mean_j nMSE_j`` over the joints where it is
  defined, and ``mse_sum = mean_k Σ_j (ŷ_kj − y_kj)²`` — the sum over joints per sample, averaged over
  samples (the DeLaN paper's metric). For a single joint ``mse_sum = mse``.

The truth is the dataset's recorded ``u`` and ``tau`` (``tau = B u``). ``tau`` rows exist only where the model
predicts generalized forces (``Prediction.tau`` not None); otherwise they have status ``"not available"``.
Units: ``mse`` in (N m)² or N², ``nmse`` dimensionless.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from sysid.diagnostics._common import NOT_AVAILABLE, OK, check_inputs, failure, joint_names_u, varies
from sysid.errors import NotAvailable

if TYPE_CHECKING:
    from sysid.data import Dataset
    from sysid.identifiers import Model
    from sysid.robot import Robot

__all__ = ["torque_error", "mse_sum", "TORQUE_COLUMNS"]

TORQUE_COLUMNS = ["model", "split", "quantity", "joint", "mse", "nmse", "mse_sum", "n", "status"]


def mse_sum(pred: np.ndarray | None, truth: np.ndarray) -> float:
    """``mean_k sum_j (pred_kj - truth_kj)^2``: the squared error summed over joints, averaged over samples.

    The squared error is summed over the joints (or inputs) of each sample and averaged over the ``N`` samples
    (the DeLaN paper's metric); NaN when ``pred`` is None.

    Args:
        pred: ``(N, n)`` prediction (may be None).
        truth: ``(N, n)`` reference values.
    """
    if pred is None:
        return float("nan")
    return float(np.mean(np.sum((pred - truth) ** 2, axis=-1)))


def _rows(name: str, split: str, quantity: str, joints: list[str], pred: np.ndarray | None, truth: np.ndarray,
          status: str) -> list[dict[str, Any]]:
    n = truth.shape[0]
    if pred is None or pred.shape != truth.shape or not np.all(np.isfinite(pred)):
        if pred is not None and status == OK:
            status = ("failed: prediction has shape " + str(pred.shape) if pred.shape != truth.shape
                      else "failed: prediction has NaN or infinite values")
        nan = float("nan")
        return [{"model": name, "split": split, "quantity": quantity, "joint": j, "mse": nan, "nmse": nan,
                 "mse_sum": nan, "n": n, "status": status} for j in joints + ["all"]]
    err2 = (pred - truth) ** 2
    mse = err2.mean(axis=0)
    var = truth.var(axis=0)
    ok_var = varies(truth)
    nmse = np.full_like(mse, np.nan)
    nmse[ok_var] = mse[ok_var] / var[ok_var]
    rows = [{"model": name, "split": split, "quantity": quantity, "joint": j, "mse": float(mse[i]),
             "nmse": float(nmse[i]), "mse_sum": float(mse[i]), "n": n, "status": OK} for i, j in enumerate(joints)]
    rows.append({"model": name, "split": split, "quantity": quantity, "joint": "all", "mse": float(mse.mean()),
                 "nmse": float(nmse[ok_var].mean()) if ok_var.any() else float("nan"),
                 "mse_sum": mse_sum(pred, truth), "n": n, "status": OK})
    return rows


def torque_error(model: Model, dataset: Dataset, robot: Robot, split: str = "test") -> pd.DataFrame:
    """MSE and normalized MSE of the predicted ``u`` and ``tau``, per joint and overall.

    Args:
        model: a fitted :class:`sysid.identifiers.Model`.
        dataset: the :class:`sysid.data.Dataset` to evaluate on.
        robot: the exact :class:`sysid.Robot` (gives the joint names).
        split: label stored in the ``split`` column (``"train"``, ``"test"``).

    Returns:
        Columns :data:`TORQUE_COLUMNS`; one row per (quantity, joint) plus ``joint = "all"``.
    """
    check_inputs([model], robot, dataset)
    u_hat = tau_hat = None
    try:
        p = model.predict(dataset.q, dataset.qd, dataset.qdd)
        u_hat = np.asarray(p.u, dtype=float)
        tau_hat = None if p.tau is None else np.asarray(p.tau, dtype=float)
        status = OK
    except NotAvailable:
        status = NOT_AVAILABLE
    except Exception as exc:  # a broken model is reported, not propagated
        status = failure(exc)
    rows = _rows(model.name, split, "u", joint_names_u(robot), u_hat, dataset.u, status)
    tau_status = status if status != OK else (OK if tau_hat is not None else NOT_AVAILABLE)
    rows += _rows(model.name, split, "tau", list(robot.joint_names), tau_hat, dataset.tau, tau_status)
    return pd.DataFrame(rows, columns=TORQUE_COLUMNS)
