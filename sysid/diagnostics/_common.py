"""Helpers shared by the diagnostics: configuration-space arithmetic, safe model calls, sampling.

Private to :mod:`sysid.diagnostics`. Nothing here plots or touches files.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from sysid.identifiers.base import NotAvailable

__all__ = ["OK", "NOT_AVAILABLE", "integrate", "difference", "call", "failure", "subsample", "mass_matrix_dot",
           "joint_names_u", "trajectory_slices", "reference_model", "coriolis_matrix_fn", "simulate"]

OK = "ok"
NOT_AVAILABLE = "not available"

#: finite-difference displacement along qd (in configuration units, rad or m) for dH/dt.
FD_STEP = 1e-5


def integrate(robot: Any, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``q ⊕ v``: :meth:`sysid.Robot.integrate` (configurations ``(..., nq)`` moved by ``(..., nv)``)."""
    return robot.integrate(q, v)


def difference(robot: Any, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """``q1 ⊖ q0``: :meth:`sysid.Robot.difference` (tangent vectors ``(..., nv)`` from ``q0`` to ``q1``)."""
    return robot.difference(q0, q1)


def call(fn: Callable[..., np.ndarray] | None, *args: Any) -> tuple[np.ndarray | None, str]:
    """Call a model quantity; ``(value, status)``.

    ``status`` is ``"ok"``, ``"not available"`` (the model raised :class:`NotAvailable`, or ``fn`` is None) or
    ``"failed: <error>"`` (any other exception: the value is then ``None``, never a made-up number).
    """
    if fn is None:
        return None, NOT_AVAILABLE
    try:
        out = fn(*args)
    except NotAvailable:
        return None, NOT_AVAILABLE
    except Exception as exc:  # a model that breaks is reported, not propagated
        return None, failure(exc)
    if out is None:
        return None, NOT_AVAILABLE
    return np.asarray(out, dtype=float), OK


def failure(exc: BaseException) -> str:
    """The status string of a model call that raised ``exc``: ``"failed: Type: first line"``."""
    text = str(exc).splitlines()[0] if str(exc) else ""
    return f"failed: {type(exc).__name__}: {text}"


def subsample(n: int, max_samples: int | None, seed: int) -> np.ndarray:
    """Sorted indices of at most ``max_samples`` of ``n`` samples (all of them if ``max_samples`` is None)."""
    if max_samples is None or n <= max_samples:
        return np.arange(n)
    return np.sort(np.random.default_rng(seed).choice(n, size=max_samples, replace=False))


def mass_matrix_dot(model: Any, robot: Any, q: np.ndarray, qd: np.ndarray, step: float = FD_STEP) -> np.ndarray:
    """``dH/dt = dH/dq · qd``: the model's own ``mass_matrix_dot`` where it has one (analytic), else central
    finite differences of ``model.mass_matrix`` along ``qd``.

    With ``d = qd / |qd|`` and ``δ = step``: ``Ḣ ≈ |qd| (H(q ⊕ δ d) − H(q ⊖ δ d)) / (2 δ)``, truncation error
    ``O(δ²)`` independent of the speed. Samples with ``qd = 0`` give ``Ḣ = 0``. (For a float32 model the
    rounding error ``eps / δ`` would dominate, hence the analytic route.)

    Args:
        model: has ``mass_matrix(q (N, nq)) -> (N, nv, nv)`` and optionally ``mass_matrix_dot(q, qd)``.
        robot: gives the configuration space (for ``⊕``).
        q: ``(N, nq)``.
        qd: ``(N, nv)``.
        step: ``δ`` [rad or m].

    Returns:
        ``(N, nv, nv)``.
    """
    analytic = getattr(model, "mass_matrix_dot", None)
    if analytic is not None:
        return np.asarray(analytic(q, qd), dtype=float)
    speed = np.linalg.norm(qd, axis=-1)
    d = np.divide(qd, speed[:, None], out=np.zeros_like(qd), where=speed[:, None] > 0)
    Hp = np.asarray(model.mass_matrix(integrate(robot, q, step * d)), dtype=float)
    Hm = np.asarray(model.mass_matrix(integrate(robot, q, -step * d)), dtype=float)
    return (Hp - Hm) * (speed / (2.0 * step))[:, None, None]


def joint_names_u(robot: Any) -> list[str]:
    """Names of the actuator inputs (the actuated joints, in ``u`` order)."""
    return list(robot.actuated_joints)


def trajectory_slices(dataset: Any) -> list[tuple[int, np.ndarray]]:
    """``[(traj id, sample indices)]`` in order of appearance."""
    traj = dataset.traj
    return [(int(tid), np.flatnonzero(traj == tid)) for tid in dataset.trajectory_ids]


def reference_model(robot: Any, label: str = "reference (exact)") -> Any:
    """The robot's exact dynamics as a model named ``label`` (rows of the reference in the tables)."""
    from sysid.identifiers.exact import ExactModel

    return ExactModel(robot, {"label": label})


def coriolis_matrix_fn(model: Any) -> Callable[[np.ndarray, np.ndarray], np.ndarray] | None:
    """The model's ``C(q, qd)`` if it exposes one: ``model.coriolis_matrix``, or for an exact (Pinocchio) model
    its robot's ``coriolis_matrix``; else None."""
    fn = getattr(model, "coriolis_matrix", None)
    if callable(fn):
        return fn
    from sysid.identifiers.exact import ExactModel

    if isinstance(model, ExactModel):
        return model.robot.coriolis_matrix
    return None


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
                    q, v = robot.rk4_step(q, v, lambda qq, vv: f(qq, vv, u), h)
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
