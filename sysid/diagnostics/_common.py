"""Helpers shared by the diagnostics: configuration-space arithmetic, safe model calls, sampling.

Private to :mod:`sysid.diagnostics`. Nothing here plots or touches files.
"""

from __future__ import annotations

import reprlib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from sysid.errors import DatasetError, ModelError, NotAvailable
from sysid.identifiers.base import Model
from sysid.identifiers.exact import ExactModel

if TYPE_CHECKING:
    from sysid.data import Dataset
    from sysid.robot import Robot

__all__ = ["varies", "OK", "NOT_AVAILABLE", "call", "unavailable", "failure", "subsample", "joint_names_u",
           "trajectory_slices", "trajectory_heads", "reference_model", "check_inputs", "check_simulated",
           "simulate"]

OK = "ok"
NOT_AVAILABLE = "not available"


def call(fn: Callable[..., np.ndarray] | None, *args: Any) -> tuple[np.ndarray | None, str]:
    """Call a model quantity; ``(value, status)``.

    ``status`` is ``"ok"``, ``"not available"`` (``fn`` is None), ``"not available: <why>"`` (the model raised
    :class:`NotAvailable`, whose first line says why) or ``"failed: <error>"`` (any other exception: the value is
    then ``None``, never a made-up number). :func:`unavailable` tells the two first apart from the others.
    """
    if fn is None:
        return None, NOT_AVAILABLE
    try:
        out = fn(*args)
    except NotAvailable as exc:
        why = str(exc).splitlines()[0] if str(exc) else ""
        return None, f"{NOT_AVAILABLE}: {why}" if why else NOT_AVAILABLE
    except Exception as exc:  # a model that breaks is reported, not propagated
        return None, failure(exc)
    if out is None:
        return None, NOT_AVAILABLE
    return np.asarray(out, dtype=float), OK


def unavailable(status: str) -> bool:
    """Whether a status says "not available" (with its reason or without)."""
    return status == NOT_AVAILABLE or status.startswith(f"{NOT_AVAILABLE}:")


def failure(exc: BaseException) -> str:
    """The status string of a model call that raised ``exc``: ``"failed: Type: first line"``."""
    text = str(exc).splitlines()[0] if str(exc) else ""
    return f"failed: {type(exc).__name__}: {text}"


def varies(truth: np.ndarray) -> np.ndarray:
    """``(n,)`` which columns of ``truth`` ``(N, n)`` vary: ``std > 1e-6 max(1, max |truth|)``.

    The one test of every normalized error (nMSE = MSE / var, rel RMSE = RMSE / std): a column that does not vary
    (a passive joint's zero force, a joint at rest) gets NaN instead of a ratio of rounding errors.
    """
    truth = np.asarray(truth, dtype=float)
    return truth.std(axis=0) > 1e-6 * max(1.0, float(np.abs(truth).max(initial=0.0)))


def subsample(n: int, max_samples: int | None, seed: int) -> np.ndarray:
    """Sorted indices of at most ``max_samples`` of ``n`` samples (all of them if ``max_samples`` is None)."""
    if max_samples is None or n <= max_samples:
        return np.arange(n)
    return np.sort(np.random.default_rng(seed).choice(n, size=max_samples, replace=False))


def joint_names_u(robot: Robot) -> list[str]:
    """Names of the actuator inputs (the actuated joints, in ``u`` order)."""
    return list(robot.actuated_joints)


def trajectory_slices(dataset: Dataset) -> list[tuple[int, np.ndarray]]:
    """``[(traj id, sample indices)]`` in order of appearance."""
    traj = dataset.traj
    return [(int(tid), np.flatnonzero(traj == tid)) for tid in dataset.trajectory_ids]


def trajectory_heads(dataset: Dataset, max_samples: int | None) -> np.ndarray:
    """Sorted indices of at most about ``max_samples`` samples that keep consecutive samples together.

    The first ``ceil(max_samples / n_trajectories)`` samples of every trajectory (all samples if ``max_samples`` is
    None or not smaller than the dataset), for statistics that need time derivatives along the data.
    """
    n = len(dataset)
    if max_samples is None or n <= max_samples:
        return np.arange(n)
    slices = trajectory_slices(dataset)
    per = max(3, int(np.ceil(max_samples / max(len(slices), 1))))
    return np.sort(np.concatenate([idx[:per] for _, idx in slices]))


def reference_model(robot: Robot, label: str = "reference (exact)") -> ExactModel:
    """The robot's exact dynamics as a model named ``label`` (rows of the reference in the tables)."""
    return ExactModel(robot, {"label": label})


def check_inputs(models: Sequence[Model], robot: Robot, *datasets: Dataset | None) -> None:
    """Raise unless every model was fitted for ``robot`` and every dataset (``None``: skipped) was made for it.

    Raises:
        ModelError: no fitted model (a saved model's folder: load it with :func:`sysid.identifiers.load_model`), or
            a model of another robot (joint count, actuated joints or URDF).
        DatasetError: no :class:`sysid.data.Dataset` (a file path, an array), a dataset of another robot, or one
            whose frame was edited to hold NaN or infinite values (a score over the rest would look valid).
    """
    from sysid.data.dataset import check_dataset

    for ds in datasets:
        if ds is not None:
            check_dataset(ds, robot, "a diagnostics run").check_finite(what="the diagnostics")
    for m in models:
        if not isinstance(m, Model):
            hint = "; load a saved model's folder with sysid.load_model(path)" if isinstance(m, (str, Path)) else ""
            raise ModelError(f"a diagnostics run takes fitted sysid models, got {type(m).__name__} "
                             f"{reprlib.repr(m)}{hint}")
        m.check_robot(robot)


def check_simulated(dataset: Dataset, what: str) -> None:
    """Raise unless ``dataset`` was simulated: ``what`` compares with the robot as the exact model.

    Raises:
        DatasetError: measured data, pointing to :func:`~sysid.diagnostics.run_measured`.
    """
    if getattr(dataset, "measured", False):
        raise DatasetError(f"these data are measured: there is no exact model for {what} to compare with (the URDF "
                           "is a baseline, not the truth); use diagnostics.run_measured(models, test, robot) and "
                           "diagnostics.measured_summary_table(tables)")


def simulate(forward: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray], robot: Any, q0: np.ndarray,
             qd0: np.ndarray, inputs: np.ndarray, intervals: np.ndarray, substeps: int = 10,
             max_state: float = 1e6) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """Integrate ``q̈ = forward(q, q̇, u)`` for a batch of ``B`` initial states with classical RK4.

    The input is held constant (zero-order hold) over each interval: ``u = inputs[k]`` on
    ``[t_k, t_k + intervals[k])``, each interval taken in ``substeps`` RK4 steps of ``h = intervals[k] / substeps``
    (:meth:`sysid.Robot.rk4_step`: positions advance with ``⊕``, so continuous joints stay on their circle). A
    member whose state becomes non-finite or exceeds ``max_state`` in absolute value (a runaway) is stopped: its
    later records are NaN and its status is ``"diverged"``; the other members go on.

    Args:
        forward: batched forward dynamics ``(B, nq), (B, nv), (B, nu) -> (B, nv)``.
        robot: gives the configuration space.
        q0: ``(B, nq)`` initial positions.
        qd0: ``(B, nv)`` initial velocities.
        inputs: ``(K, B, nu)`` inputs per interval.
        intervals: ``(K,)`` interval lengths [s].
        substeps: RK4 steps per interval.
        max_state: runaway bound on ``|q|`` and ``|q̇|``.

    Returns:
        ``(q, qd, alive, status)``: ``q (K+1, B, nq)``, ``qd (K+1, B, nv)`` at the interval boundaries (NaN after
        a member stopped), ``alive (K+1, B)`` bool, and per member ``"ok"``, ``"diverged"`` or
        ``"failed: ..."`` (the model raised; all members then stop). :class:`NotAvailable` propagates.
    """
    q0 = np.array(q0, dtype=float)
    qd0 = np.array(qd0, dtype=float)
    K, B = len(intervals), q0.shape[0]
    qs = np.full((K + 1, B, robot.nq), np.nan)
    vs = np.full((K + 1, B, robot.nv), np.nan)
    alive = np.zeros((K + 1, B), dtype=bool)
    status = [OK] * B
    qs[0], vs[0], alive[0] = q0, qd0, True
    q, v = q0.copy(), qd0.copy()
    live = np.ones(B, dtype=bool)

    def bad_rows(a: np.ndarray) -> np.ndarray:
        return ~np.all(np.isfinite(a), axis=-1) | np.any(np.abs(a) > max_state, axis=-1)

    def f(qq: np.ndarray, vv: np.ndarray, uu: np.ndarray) -> np.ndarray:
        bad = bad_rows(qq) | bad_rows(vv) | ~live
        qq = np.where(bad[:, None], q0, qq)
        vv = np.where(bad[:, None], qd0, vv)
        a = np.asarray(forward(qq, vv, uu), dtype=float).reshape(B, robot.nv)
        a[bad] = np.nan
        return a

    with np.errstate(all="ignore"):
        for k in range(K):
            h = float(intervals[k]) / substeps
            u = inputs[k]
            try:
                for _ in range(substeps):
                    q, v = robot.rk4_step(q, v, lambda qq, vv, u=u: f(qq, vv, u), h)
                    dead = live & (bad_rows(q) | bad_rows(v))
                    for b in np.flatnonzero(dead):
                        status[b] = "diverged"
                    live &= ~dead
                    q = np.where(live[:, None], q, q0)
                    v = np.where(live[:, None], v, qd0)
            except NotAvailable:
                raise
            except Exception as exc:  # the model broke: stop everyone still running
                for b in np.flatnonzero(live):
                    status[b] = failure(exc)
                live[:] = False
            qs[k + 1][live], vs[k + 1][live], alive[k + 1] = q[live], v[live], live
            if not live.any():
                break
    return qs, vs, alive, status
