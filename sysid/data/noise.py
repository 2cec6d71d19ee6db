"""Corrupt a clean dataset like a real sensor: noisy positions and forces, estimated velocities.

Per trajectory of ``T`` samples at rate ``f_s`` (from the time stamps):

1. ``q~ = q + e_q``, ``e_q ~ N(0, q_std^2)`` (for continuous joints the noise is added in the tangent space
   with :meth:`sysid.Robot.integrate`);
2. ``u~ = u + e_u``, ``e_u ~ N(0, tau_std^2)`` and ``tau~ = tau + B (u~ - u)``, so that ``tau~ = B u~`` still
   holds and a passive joint's generalized force stays exactly 0;
3. ``qd^``, ``qdd^`` are re-estimated from ``q~`` alone: the positions (unwrapped to velocity coordinates)
   are padded at both ends by cubic extrapolation, low-pass filtered with a zero-phase Butterworth filter
   (:func:`sysid.data.signals.lowpass`: ``scipy.signal.butter`` in second-order sections + ``sosfiltfilt``,
   cutoff ``cutoff_hz``, by default the importer's automatic one read from the noisy positions' spectrum,
   :func:`sysid.data.cutoff.auto_cutoff`) and differentiated twice by second-order central differences
   (``numpy.gradient``). A fixed fraction of the rate would not do: at 1 kHz a fifth of the rate keeps 200 Hz of
   noise, whose second difference buries an excitation of a few Hz.

The stored ``q`` is the noisy measurement ``q~``; the clean ``qd``/``qdd`` are never read.
``meta["noise"]`` records the settings.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from sysid.data.cutoff import auto_cutoff
from sysid.data.dataset import Dataset, Trajectory
from sysid.data.signals import estimate_derivatives
from sysid.errors import DatasetError

if TYPE_CHECKING:
    from sysid.robot import Robot

__all__ = ["add_noise", "estimate_derivatives"]


def _std(value: Any, n: int, what: str) -> np.ndarray:
    s = np.broadcast_to(np.asarray(value, dtype=float), (n,)) if np.ndim(value) <= 1 else None
    if s is None or s.shape != (n,) or not np.all(np.isfinite(s)) or np.any(s < 0):
        raise DatasetError(f"{what} must be a non-negative number or {n} of them, got {value!r}")
    return np.array(s)


def add_noise(dataset: Dataset, robot: Robot, q_std: float | np.ndarray = 1e-3, tau_std: float | np.ndarray = 0.05,
              seed: int = 0, cutoff_hz: float | None = None, order: int = 4) -> Dataset:
    """A noisy copy of ``dataset``: Gaussian noise on ``q`` and ``u`` (hence ``tau``), ``qd``/``qdd`` re-estimated.

    Args:
        dataset: a clean :class:`Dataset` of ``robot``.
        robot: the :class:`sysid.Robot` it was made for.
        q_std: position noise standard deviation, scalar or ``(nv,)`` [rad or m].
        tau_std: actuator noise standard deviation, scalar or ``(nu,)`` [N m or N].
        seed: seed of the noise.
        cutoff_hz: low-pass cutoff [Hz]; ``None``: each trajectory's automatic cutoff
            (:func:`~sysid.data.cutoff.auto_cutoff` of its noisy positions at its rate, ``meta["rate"]`` when it
            matches the time stamps, else ``1 / median(diff(t))``), as the importer chooses it for a measured log.
        order: Butterworth order.

    Returns:
        A new :class:`Dataset` with the same time stamps, kinds and ``info``, and ``meta["noise"]`` =
        ``{"q_std", "tau_std", "seed", "cutoff_hz", "cutoff", "filter", "order", "derivatives"}``.

    Raises:
        DatasetError: the dataset is for another robot, bad noise settings, or unfilterable trajectories.
    """
    dataset.check_robot(robot)
    if dataset.meta.get("noise"):
        raise DatasetError("dataset is already noisy (meta['noise'] is set); add noise to the clean data")
    qs = _std(q_std, robot.nv, "q_std")
    ts = _std(tau_std, robot.nu, "tau_std")
    if cutoff_hz is not None and not (np.isfinite(cutoff_hz) and cutoff_hz > 0):
        raise DatasetError(f"cutoff_hz must be a positive number of Hz, got {cutoff_hz!r}")
    rng = np.random.default_rng(seed)
    B = np.asarray(robot.actuation, dtype=float)
    trajs: list[Trajectory] = []
    cutoffs: list[float] = []
    for tr in dataset.trajectories():
        dts = np.diff(tr.t)
        if len(dts) == 0 or np.any(dts <= 0):
            raise DatasetError(f"trajectory of kind {tr.kind!r} has non-increasing or too few time stamps")
        rate = 1.0 / float(np.median(dts))
        meta_rate = dataset.meta.get("rate")
        if isinstance(meta_rate, (int, float)) and meta_rate > 0 and abs(meta_rate - rate) <= 1e-6 * rate:
            rate = float(meta_rate)
        if not np.allclose(dts, 1.0 / rate, rtol=1e-6, atol=1e-9):
            raise DatasetError(f"trajectory of kind {tr.kind!r} is not uniformly sampled; cannot filter it")
        eq = rng.standard_normal((len(tr), robot.nv)) * qs
        eu = rng.standard_normal((len(tr), robot.nu)) * ts
        q_noisy = robot.integrate(tr.q, eq)  # tangent-space noise
        if robot.nq == robot.nv:
            z = q_noisy
        else:  # unwrap to velocity coordinates by accumulated differences
            steps = robot.difference(q_noisy[:-1], q_noisy[1:])
            z = np.cumsum(np.concatenate([np.zeros((1, robot.nv)), steps]), axis=0)
        fc = auto_cutoff(z, rate)[0] if cutoff_hz is None else float(cutoff_hz)
        cutoffs.append(fc)
        _, qd_hat, qdd_hat = estimate_derivatives(z, rate, fc, order)
        u_noisy = tr.u + eu
        tau_noisy = tr.tau + eu @ B.T
        trajs.append(Trajectory(kind=tr.kind, t=tr.t, q=q_noisy, qd=qd_hat, qdd=qdd_hat, tau=tau_noisy,
                                u=u_noisy, info=tr.info))
    noise = {"q_std": qs.tolist(), "tau_std": ts.tolist(), "seed": int(seed),
             "cutoff_hz": float(cutoffs[0]) if len(set(cutoffs)) == 1 else cutoffs,
             "cutoff": "given" if cutoff_hz is not None else "automatic (sysid.data.cutoff.auto_cutoff)",
             "filter": "butterworth sosfiltfilt (zero phase), cubic-extrapolation padding", "order": int(order),
             "derivatives": "central-difference"}
    keep = {k: v for k, v in dataset.meta.items()
            if k not in ("format", "robot", "urdf_hash", "joint_names", "nq", "nv", "nu", "info", "noise")}
    return Dataset.from_trajectories(trajs, robot, **keep, noise=noise)
