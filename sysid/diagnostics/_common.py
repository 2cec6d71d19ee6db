"""Helpers shared by the diagnostics: configuration-space arithmetic, safe model calls, sampling.

Private to :mod:`sysid.diagnostics`. Nothing here plots or touches files.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin

from sysid.identifiers.base import NotAvailable

__all__ = ["OK", "NOT_AVAILABLE", "integrate", "difference", "call", "failure", "status_of", "subsample", "mass_matrix_dot",
           "joint_names_u", "trajectory_slices", "ReferenceModel", "coriolis_matrix_fn"]

OK = "ok"
NOT_AVAILABLE = "not available"

#: finite-difference displacement along qd (in configuration units, rad or m) for dH/dt.
FD_STEP = 1e-5


def integrate(robot: Any, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``q ⊕ v``: move configurations ``(N, nq)`` by tangent vectors ``(N, nv)`` (plain sum when nq == nv)."""
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    if robot.nq == robot.nv:
        return q + v
    out = np.empty(np.broadcast_shapes(q.shape[:-1], v.shape[:-1]) + (robot.nq,))
    qb = np.broadcast_to(q, out.shape).reshape(-1, robot.nq)
    vb = np.broadcast_to(v, out.shape[:-1] + (robot.nv,)).reshape(-1, robot.nv)
    flat = out.reshape(-1, robot.nq)
    for k in range(flat.shape[0]):
        flat[k] = pin.integrate(robot.model, qb[k], vb[k])
    return out


def difference(robot: Any, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """``q1 ⊖ q0``: tangent vectors ``(N, nv)`` from ``q0`` to ``q1`` (plain difference when nq == nv)."""
    q0 = np.asarray(q0, dtype=float)
    q1 = np.asarray(q1, dtype=float)
    if robot.nq == robot.nv:
        return q1 - q0
    shape = np.broadcast_shapes(q0.shape[:-1], q1.shape[:-1])
    a = np.broadcast_to(q0, shape + (robot.nq,)).reshape(-1, robot.nq)
    b = np.broadcast_to(q1, shape + (robot.nq,)).reshape(-1, robot.nq)
    out = np.array([pin.difference(robot.model, a[k], b[k]) for k in range(a.shape[0])]).reshape(shape + (robot.nv,))
    return out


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


def status_of(model: Any, *quantities: str) -> str:
    """``"ok"`` if ``model.has(q)`` for every quantity, else ``"not available"``."""
    return OK if all(model.has(q) for q in quantities) else NOT_AVAILABLE


def subsample(n: int, max_samples: int | None, seed: int) -> np.ndarray:
    """Sorted indices of at most ``max_samples`` of ``n`` samples (all of them if ``max_samples`` is None)."""
    if max_samples is None or n <= max_samples:
        return np.arange(n)
    return np.sort(np.random.default_rng(seed).choice(n, size=max_samples, replace=False))


def mass_matrix_dot(mass_matrix: Callable[[np.ndarray], np.ndarray], robot: Any, q: np.ndarray,
                    qd: np.ndarray, step: float = FD_STEP) -> np.ndarray:
    """``dH/dt = dH/dq · qd`` by central finite differences along ``qd``.

    With ``d = qd / |qd|`` and ``δ = step``: ``Ḣ ≈ |qd| (H(q ⊕ δ d) − H(q ⊖ δ d)) / (2 δ)``, truncation error
    ``O(δ²)`` independent of the speed. Samples with ``qd = 0`` give ``Ḣ = 0``.

    Args:
        mass_matrix: ``q (N, nq) -> (N, nv, nv)``.
        robot: gives the configuration space (for ``⊕``).
        q: ``(N, nq)``.
        qd: ``(N, nv)``.
        step: ``δ`` [rad or m].

    Returns:
        ``(N, nv, nv)``.
    """
    speed = np.linalg.norm(qd, axis=-1)
    d = np.divide(qd, speed[:, None], out=np.zeros_like(qd), where=speed[:, None] > 0)
    Hp = np.asarray(mass_matrix(integrate(robot, q, step * d)), dtype=float)
    Hm = np.asarray(mass_matrix(integrate(robot, q, -step * d)), dtype=float)
    return (Hp - Hm) * (speed / (2.0 * step))[:, None, None]


def joint_names_u(robot: Any) -> list[str]:
    """Names of the actuator inputs (the actuated joints, in ``u`` order)."""
    return list(robot.actuated_joints)


def trajectory_slices(dataset: Any) -> list[tuple[int, np.ndarray]]:
    """``[(traj id, sample indices)]`` in order of appearance."""
    traj = dataset.traj
    return [(int(tid), np.flatnonzero(traj == tid)) for tid in dataset.trajectory_ids]


def ReferenceModel(robot: Any, label: str = "reference (exact)") -> Any:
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
