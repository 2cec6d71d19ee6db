"""Excitation trajectories for any fully actuated robot: finite Fourier series (Swevers et al., 1997).

Each velocity coordinate ``j`` follows a ``2 pi / omega_f``-periodic finite Fourier series of ``H`` harmonics::

    q_j(t)   = q0_j + sum_{k=1..H} a_jk / (omega_f k) sin(omega_f k t) - b_jk / (omega_f k) cos(omega_f k t)
    qd_j(t)  =        sum_k  a_jk cos(omega_f k t) + b_jk sin(omega_f k t)
    qdd_j(t) =        sum_k -a_jk omega_f k sin(omega_f k t) + b_jk omega_f k cos(omega_f k t)

with ``omega_f = 2 pi / duration`` (one period per trajectory), so ``q``, ``qd``, ``qdd`` are analytic
and consistent. The coefficients are drawn with a seed (``a_jk, b_jk ~ N(0, 1) / k``) and scaled per joint
so that the position stays inside the joint's range and the velocity below its limit; then all are shrunk
together until ``|inverse_dynamics(q, qd, qdd)|`` is below the effort limits (a limit of 0 means unknown
and is skipped). Optionally the coefficients are optimized (derivative-free, a bounded number of
evaluations) for the condition number of the stacked regressor ``W = [Y(q_1, qd_1, qdd_1); ...]``
restricted to its identifiable (base) columns, found by QR with column pivoting
(:func:`sysid.robot.regression.build_base`, the rank tolerance of all of sysid).

By default the motion uses each joint's full range about its middle. A *working range* keeps it near a
posture instead, as real identification experiments do: with ``amplitude = alpha`` in ``(0, 1]`` and a
centre ``c`` (``q0 = c``; default the middle ``m_j`` of each range, or a given posture), joint ``j`` stays in::

    |q_j(t) - c_j| <= (1 - margin) e_j,    e_j = min(alpha h_j, h_j - |c_j - m_j|)

on the grid where the limits are checked (the margin covers the samples between), where ``h_j`` is the
half-range (:func:`joint_ranges`), so the motion is inside ``c +- alpha h`` and inside the limits.
``alpha = 1`` at the middle is the default full-range motion.

Labels are exact: ``tau = inverse_dynamics(q, qd, qdd)`` and ``u`` solves ``B u = tau``. Continuous
joints (``nq != nv``) are handled by mapping the angle coordinates with :meth:`sysid.Robot.integrate`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from sysid.data._memory import check_fits
from sysid.data.dataset import Dataset, Trajectory
from sysid.errors import DatasetError, ModelError
from sysid.robot.regression import build_base, condition_number, stacked_regressor

if TYPE_CHECKING:
    from sysid.robot.robot import Robot

__all__ = [
    "FourierCoefficients",
    "ExcitationResult",
    "fourier_series",
    "joint_ranges",
    "working_range",
    "draw_coefficients",
    "scale_to_limits",
    "regressor_condition",
    "optimize_coefficients",
    "generate_excitation_trajectory",
    "generate_excitation",
]

_MARGIN = 0.05   # fraction of each limit kept free


@dataclass
class FourierCoefficients:
    """Coefficients of a finite Fourier series trajectory.

    Attributes:
        q0: ``(nv,)`` offsets [rad or m] (in velocity coordinates).
        a, b: ``(nv, H)`` coefficients [rad/s or m/s].
        omega_f: fundamental angular frequency [rad/s].
    """

    q0: np.ndarray
    a: np.ndarray
    b: np.ndarray
    omega_f: float

    @property
    def harmonics(self) -> int:
        """The number of harmonics per joint (columns of ``a`` and ``b``)."""
        return int(self.a.shape[1])

    def scaled(self, s: np.ndarray | float) -> FourierCoefficients:
        """The same series with the coefficients of joint ``j`` multiplied by ``s[j]``."""
        s = np.broadcast_to(np.asarray(s, dtype=float), self.q0.shape)[:, None]
        return FourierCoefficients(self.q0.copy(), self.a * s, self.b * s, self.omega_f)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields (lists of floats)."""
        return {"q0": self.q0.tolist(), "a": self.a.tolist(), "b": self.b.tolist(), "omega_f": self.omega_f}


@dataclass
class ExcitationResult:
    """One excitation trajectory and how well it conditions the regressor.

    Attributes:
        trajectory: the :class:`Trajectory` (kind ``"fourier"``).
        coefficients: the final (scaled, possibly optimized) coefficients.
        condition_number: 2-norm condition number of the stacked regressor's base columns.
        initial_condition_number: the same before optimization (equal when not optimized).
        columns: indices of the base columns used.
        evaluations: objective evaluations spent by the optimizer (0 when not optimized).
    """

    trajectory: Trajectory
    coefficients: FourierCoefficients
    condition_number: float
    initial_condition_number: float
    columns: np.ndarray
    evaluations: int


def fourier_series(c: FourierCoefficients, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Evaluate the series (module docstring) at times ``t``.

    Args:
        c: coefficients, ``H`` harmonics for ``nv`` coordinates.
        t: ``(T,)`` times [s].

    Returns:
        ``(z, zd, zdd)``, each ``(T, nv)``: positions, velocities and accelerations in velocity coordinates.
    """
    t = np.asarray(t, dtype=float)
    wk = c.omega_f * np.arange(1, c.harmonics + 1)              # (H,)
    sin, cos = np.sin(np.outer(t, wk)), np.cos(np.outer(t, wk))  # (T, H)
    z = c.q0 + sin @ (c.a / wk).T - cos @ (c.b / wk).T
    zd = cos @ c.a.T + sin @ c.b.T
    zdd = -sin @ (c.a * wk).T + cos @ (c.b * wk).T
    return z, zd, zdd


def _to_q(robot: Robot, z: np.ndarray) -> np.ndarray:
    """Velocity-coordinate positions ``(T, nv)`` -> configurations ``(T, nq)``: ``neutral ⊕ z``."""
    if robot.nq == robot.nv:
        return z
    return robot.integrate(robot.neutral(), z)


def joint_ranges(robot: Robot, max_amplitude: float = math.pi) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per velocity coordinate: centre and allowed amplitude of the position, velocity and effort limits.

    Unbounded or continuous joints get a range of ``+-max_amplitude`` about 0; a range wider than
    ``2 max_amplitude`` is narrowed about its centre. Velocity and effort limits of 0 (or infinite) are
    unknown and returned as ``inf``.

    Returns:
        ``(centre (nv,), amplitude (nv,), velocity (nv,), effort (nv,))``.
    """
    model = robot.model
    lo_all, hi_all = robot.bounded_position_limits((np.nan, np.nan))
    centre, amp = np.zeros(robot.nv), np.full(robot.nv, float(max_amplitude))
    for i in range(1, model.njoints):
        jm = model.joints[i]
        if jm.nq != jm.nv:  # continuous joint: unbounded angle
            continue
        lo, hi = float(lo_all[jm.idx_q]), float(hi_all[jm.idx_q])
        if np.isfinite(lo) and np.isfinite(hi) and hi > lo:
            centre[jm.idx_v] = 0.5 * (lo + hi)
            amp[jm.idx_v] = min(0.5 * (hi - lo), float(max_amplitude))
    vel = np.asarray(robot.velocity_limits, dtype=float).copy()
    vel[~(np.isfinite(vel) & (vel > 0))] = np.inf
    eff = np.asarray(robot.effort_limits, dtype=float).copy()
    eff[~(np.isfinite(eff) & (eff > 0))] = np.inf
    return centre, amp, vel, eff


def _number(value: Any) -> float | None:
    if isinstance(value, bool):
        return None
    try:
        return float(value)
    except (TypeError, ValueError):
        return None


def working_range(robot: Robot, amplitude: float | None = None,
                  center: str | np.ndarray | list[float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Centre ``c`` and allowed excursion ``e`` of each velocity coordinate (module docstring).

    Args:
        robot: a :class:`sysid.Robot`.
        amplitude: ``alpha``, the fraction of each joint's half-range ``h_j`` the motion may use, in ``(0, 1]``;
            None is 1 (the full range).
        center: ``"mid"`` or None (the middle of each range, 0 for unbounded and continuous joints) or a
            posture ``(nv,)`` in velocity coordinates (the joint positions when ``nq == nv``; the angle about the
            neutral configuration for a continuous joint), strictly inside the position limits.

    Returns:
        ``(c (nv,), e (nv,))``: ``e_j = min(alpha h_j, h_j - |c_j - m_j|)`` [rad or m].

    Raises:
        DatasetError: ``amplitude`` not a number in ``(0, 1]``; ``center`` not ``"mid"``, of the wrong length,
            not finite, or not strictly inside the limits.
    """
    mid, half, _, _ = joint_ranges(robot)
    if amplitude is None:
        alpha = 1.0
    else:
        alpha = _number(amplitude)
        if alpha is None or not (np.isfinite(alpha) and 0.0 < alpha <= 1.0):
            raise DatasetError(f"amplitude must be a fraction of each joint's half-range in (0, 1], got {amplitude!r}")
    if center is None or (isinstance(center, str) and center == "mid"):
        return mid, alpha * half
    if isinstance(center, str):
        raise DatasetError(f"center must be 'mid' or {robot.nv} joint positions, got {center!r}")
    try:
        c = np.asarray(center, dtype=float)
    except (TypeError, ValueError):
        raise DatasetError(f"center must be 'mid' or {robot.nv} joint positions, got {center!r}") from None
    if c.shape != (robot.nv,):
        raise DatasetError(f"center has {c.size} value(s) in shape {c.shape}; robot {robot.name!r} has "
                           f"{robot.nv} joint coordinates")
    if not np.all(np.isfinite(c)):
        raise DatasetError(f"center must be finite, got {c.tolist()}")
    room = half - np.abs(c - mid)
    bad = np.flatnonzero(~(room > 0))
    if bad.size:
        j = int(bad[0])
        raise DatasetError(f"center of coordinate {j} ({c[j]:g}) is not strictly inside its range "
                           f"[{mid[j] - half[j]:g}, {mid[j] + half[j]:g}]")
    return c, np.minimum(alpha * half, room)


def draw_coefficients(robot: Robot, rng: np.random.Generator, duration: float, harmonics: int,
                      center: np.ndarray | None = None) -> FourierCoefficients:
    """Random coefficients ``a_jk, b_jk ~ N(0, 1) / k`` (unscaled).

    ``q0`` is ``center`` ``(nv,)``, by default the centres of the joint ranges.
    """
    centre = joint_ranges(robot)[0] if center is None else np.array(center, dtype=float)
    k = np.arange(1, harmonics + 1)
    a = rng.standard_normal((robot.nv, harmonics)) / k
    b = rng.standard_normal((robot.nv, harmonics)) / k
    return FourierCoefficients(centre, a, b, 2 * math.pi / duration)


def _kinematic_scale(robot: Robot, c: FourierCoefficients, t: np.ndarray, margin: float,
                     excursion: np.ndarray | None = None) -> np.ndarray:
    """Per-joint factors that bring the largest position excursion and velocity onto their limits.

    ``excursion`` ``(nv,)``: the allowed ``max_t |z_j - q0_j|`` before the margin (default: what the joint
    range leaves about ``q0``).
    """
    centre, amp, vel, _ = joint_ranges(robot)
    room = amp - np.abs(c.q0 - centre) if excursion is None else np.asarray(excursion, dtype=float)
    z, zd, _ = fourier_series(c, t)
    dz = np.max(np.abs(z - c.q0), axis=0)
    v = np.max(np.abs(zd), axis=0)
    with np.errstate(divide="ignore"):
        s = np.minimum(np.where(dz > 0, (1 - margin) * room / dz, np.inf),
                       np.where(v > 0, (1 - margin) * vel / v, np.inf))
    s[~np.isfinite(s)] = 1.0
    return s


def scale_to_limits(robot: Robot, c: FourierCoefficients, t: np.ndarray, margin: float = _MARGIN,
                    shrink: float = 0.85, max_shrinks: int = 40,
                    excursion: np.ndarray | None = None) -> tuple[FourierCoefficients, float]:
    """Scale the coefficients so that positions, velocities and efforts respect the robot's limits.

    Each joint is first scaled so that ``max_t |q_j - q0_j|`` and ``max_t |qd_j|`` reach ``(1 - margin)`` of
    their limits; then all coefficients are multiplied by ``shrink`` until
    ``max_t |inverse_dynamics(q, qd, qdd)_j| <= (1 - margin) effort_j`` for every joint with a known limit.

    Args:
        robot: a :class:`sysid.Robot`.
        c: coefficients.
        t: ``(T,)`` times at which the limits are checked [s].
        margin: fraction of each limit kept free.
        shrink: factor of each effort-limit reduction step.
        max_shrinks: number of reduction steps before giving up.
        excursion: ``(nv,)`` allowed position excursion about ``q0`` (:func:`working_range`'s ``e``); default
            what the joint range leaves about ``q0``.

    Returns:
        ``(scaled coefficients, global shrink factor applied for the efforts)``.

    Raises:
        DatasetError: the efforts stay above the limits (e.g. gravity alone exceeds them).
    """
    c = c.scaled(_kinematic_scale(robot, c, t, margin, excursion))
    _, _, _, eff = joint_ranges(robot)
    known = np.isfinite(eff)
    factor = 1.0
    for _ in range(max_shrinks + 1):
        if not known.any():
            return c, factor
        z, zd, zdd = fourier_series(c, t)
        tau = robot.inverse_dynamics(_to_q(robot, z), zd, zdd)
        if np.all(np.max(np.abs(tau[:, known]), axis=0) <= (1 - margin) * eff[known]):
            return c, factor
        c = c.scaled(shrink)
        factor *= shrink
    raise DatasetError(f"robot {robot.name!r}: cannot keep the excitation within the effort limits "
                       f"(gravity near q0 may exceed them)")


def regressor_condition(robot: Robot, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                        columns: np.ndarray | None = None) -> tuple[float, np.ndarray]:
    """Condition number of the stacked regressor over a trajectory, on its base columns.

    Args:
        robot: a :class:`sysid.Robot`.
        q: ``(T, nq)`` positions.
        qd: ``(T, nv)`` velocities.
        qdd: ``(T, nv)`` accelerations.
        columns: base columns to use; ``None`` finds them (sorted) with
            :func:`sysid.robot.regression.build_base`.

    Returns:
        ``(cond_2(W[:, columns]), columns)``; ``inf`` if ``W[:, columns]`` is rank deficient.

    Raises:
        DatasetError: the motion excites no parameter at all (a zero regressor).
    """
    W = stacked_regressor(robot, q, qd, qdd)
    if columns is None:
        try:
            columns = np.sort(build_base(W).base)
        except ModelError:
            raise DatasetError(f"robot {robot.name!r}: the excitation excites no inertial parameter") from None
    return condition_number(W[:, columns]), np.asarray(columns)


def optimize_coefficients(robot: Robot, c: FourierCoefficients, t_check: np.ndarray, t_fit: np.ndarray,
                          columns: np.ndarray, max_evals: int = 200, margin: float = _MARGIN,
                          status: Callable[[str], None] | None = None,
                          excursion: np.ndarray | None = None) -> tuple[FourierCoefficients, int]:
    """Minimize ``log10 cond`` of the stacked regressor over the coefficients (Powell, ``max_evals``).

    Every candidate is first rescaled to the position and velocity limits (:func:`scale_to_limits` without
    the effort step, which the caller applies afterwards), so only the shape of the motion is optimized.

    Args:
        robot: a :class:`sysid.Robot`.
        c: starting coefficients.
        t_check: times where the limits are checked [s].
        t_fit: times where the regressor is stacked [s] (a subsample of the trajectory).
        columns: base columns of the regressor.
        max_evals: objective evaluations allowed.
        margin: fraction of each limit kept free.
        status: called with a short progress message (``"optimizing: evaluation k/max_evals"``) before each
            evaluation.
        excursion: ``(nv,)`` allowed position excursion about ``q0`` (see :func:`scale_to_limits`).

    Returns:
        ``(best coefficients (kinematically scaled), evaluations used)``.
    """
    from scipy.optimize import minimize

    shape = c.a.shape
    n_evals = 0

    def unpack(x: np.ndarray) -> FourierCoefficients:
        cc = FourierCoefficients(c.q0, x[: c.a.size].reshape(shape), x[c.a.size:].reshape(shape), c.omega_f)
        return cc.scaled(_kinematic_scale(robot, cc, t_check, margin, excursion))

    def objective(x: np.ndarray) -> float:
        nonlocal n_evals
        n_evals += 1
        if status is not None:
            status(f"optimizing: evaluation {n_evals}/{int(max_evals)}")
        z, zd, zdd = fourier_series(unpack(x), t_fit)
        cond, _ = regressor_condition(robot, _to_q(robot, z), zd, zdd, columns)
        return math.log10(cond) if np.isfinite(cond) else 1e3

    x0 = np.concatenate([c.a.ravel(), c.b.ravel()])
    f0 = objective(x0)
    res = minimize(objective, x0, method="Powell", options={"maxfev": int(max_evals), "xtol": 1e-3, "ftol": 1e-4})
    best = res.x if res.fun < f0 else x0
    return unpack(best), n_evals


#: bytes per value while a sample is made (float64, and the copies generation, the table, a regressor's slice and
#: its SVD hold)
_BYTES_PER_VALUE = 8 * 3


def _check_args(robot: Robot, count: int, duration: float, rate: float, harmonics: int) -> None:
    if robot.nu < robot.nv or np.linalg.matrix_rank(np.asarray(robot.actuation)) < robot.nv:
        raise DatasetError(f"robot {robot.name!r} is underactuated (nu={robot.nu} < nv={robot.nv}); "
                           "Fourier excitation needs every joint actuated")
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise DatasetError(f"count must be a positive integer, got {count!r}")
    if not (np.isfinite(duration) and duration > 0):
        raise DatasetError(f"duration must be a positive number of seconds, got {duration!r}")
    if not (np.isfinite(rate) and rate > 0):
        raise DatasetError(f"rate must be a positive number of Hz, got {rate!r}")
    if isinstance(harmonics, bool) or not isinstance(harmonics, (int, np.integer)) or harmonics < 1:
        raise DatasetError(f"harmonics must be a positive integer, got {harmonics!r}")
    per_trajectory = int(round(duration * rate))
    if per_trajectory < 2:
        raise DatasetError(f"duration {duration} s at {rate} Hz gives fewer than 2 samples")
    samples = float(count) * per_trajectory
    # the samples (q, qd, qdd, tau, u, t) of all trajectories, and one trajectory's regressor (T, n, 10 bodies)
    # for its condition number at a time
    check_fits(_BYTES_PER_VALUE * (samples * (5 * robot.nv + 1) + per_trajectory * robot.nv * 10 * robot.nbodies),
               f"{count} {'trajectory' if count == 1 else 'trajectories'} of {duration:g} s at {rate:g} Hz "
               f"({samples:.3g} samples)",
               "lower the count, the duration or the rate")


def generate_excitation_trajectory(robot: Robot, seed: int | list[int] = 0, duration: float = 10.0,
                                   rate: float = 100.0, harmonics: int = 5, optimize: bool = False,
                                   max_evals: int = 200, fit_samples: int = 100,
                                   status: Callable[[str], None] | None = None, amplitude: float | None = None,
                                   center: str | np.ndarray | list[float] | None = None) -> ExcitationResult:
    """One Fourier excitation trajectory within the robot's limits.

    Args:
        robot: a fully actuated :class:`sysid.Robot`.
        seed: seed (or seed entropy sequence) of the coefficient draw.
        duration: length and period [s].
        rate: sample rate [Hz]; samples at ``t_k = k / rate``, ``k < round(duration * rate)``.
        harmonics: ``H``.
        optimize: optimize the coefficients for the regressor's condition number.
        max_evals: objective evaluations of the optimizer.
        fit_samples: samples of the stacked regressor used while optimizing.
        status: called with a short message as each phase starts (scaling, base columns, each optimizer
            evaluation, final condition number): on a robot with many joints the stacked regressor's QR
            and SVD take most of the time.
        amplitude: the working range's fraction ``alpha`` of each joint's half-range, in ``(0, 1]``
            (:func:`working_range`); None: the full range (the default motion, unchanged).
        center: the working range's centre: ``"mid"``/None (the middle of each range) or ``(nv,)`` positions
            strictly inside the limits.

    Returns:
        :class:`ExcitationResult`; the trajectory's ``info`` holds the coefficients and condition numbers
        (and ``amplitude``/``center`` when a working range was asked for).

    Raises:
        DatasetError: bad arguments (including ``amplitude``, ``center``), an underactuated robot, or
            unreachable effort limits.
    """
    _check_args(robot, 1, duration, rate, harmonics)
    working = amplitude is not None or center is not None
    centre, excursion = working_range(robot, amplitude, center) if working else (None, None)
    rng = np.random.default_rng(seed)
    T = int(round(duration * rate))
    t = np.arange(T) / rate
    t_check = t if T >= 50 * harmonics else np.linspace(0.0, duration, 50 * harmonics, endpoint=False)
    n_fit = max(int(fit_samples), 2 * 10 * robot.nbodies // max(robot.nv, 1))
    t_fit = np.linspace(0.0, duration, n_fit, endpoint=False)

    say = status or (lambda message: None)
    nw = f"{T * robot.nv} x {10 * robot.nbodies}"
    say("scaling to the limits")
    c = draw_coefficients(robot, rng, duration, int(harmonics), centre)
    c, _ = scale_to_limits(robot, c, t_check, excursion=excursion)
    z, zd, zdd = fourier_series(c, t)
    say(f"base columns of the {nw} regressor")
    cond0, columns = regressor_condition(robot, _to_q(robot, z), zd, zdd)
    evals = 0
    if optimize:
        c_opt, evals = optimize_coefficients(robot, c, t_check, t_fit, columns, max_evals=max_evals, status=status,
                                             excursion=excursion)
        c_opt, _ = scale_to_limits(robot, c_opt, t_check, excursion=excursion)
        z2, zd2, zdd2 = fourier_series(c_opt, t)
        say(f"condition number of the optimized {nw} regressor")
        cond2, _ = regressor_condition(robot, _to_q(robot, z2), zd2, zdd2, columns)
        if cond2 < cond0:
            c, z, zd, zdd = c_opt, z2, zd2, zdd2
    q = _to_q(robot, z)
    say(f"final base columns and condition number ({nw})")
    cond, columns = regressor_condition(robot, q, zd, zdd)
    tau = robot.inverse_dynamics(q, zd, zdd)
    u = robot.actuator_inputs(tau)
    info = {"coefficients": c.to_dict(), "harmonics": int(harmonics), "duration": float(duration),
            "condition_number": cond, "initial_condition_number": cond0, "base_columns": columns.tolist(),
            "optimized": bool(optimize), "evaluations": int(evals),
            "seed": [int(s) for s in np.atleast_1d(seed)]}
    if working:
        info["amplitude"] = None if amplitude is None else float(amplitude)
        info["center"] = centre.tolist()
    traj = Trajectory(kind="fourier", t=t, q=q, qd=zd, qdd=zdd, tau=tau, u=u, info=info)
    return ExcitationResult(traj, c, cond, cond0, columns, int(evals))


def generate_excitation(robot: Robot, count: int = 5, duration: float = 10.0, rate: float = 100.0,
                        harmonics: int = 5, seed: int = 0, optimize: bool = False, progress: bool = False,
                        max_evals: int = 200, callback: Callable[[int, int], None] | None = None,
                        amplitude: float | None = None,
                        center: str | np.ndarray | list[float] | None = None) -> Dataset:
    """``count`` Fourier excitation trajectories (kind ``"fourier"``) of a fully actuated robot.

    Trajectory ``i`` uses seed entropy ``(seed, i)``. ``meta["condition_numbers"]`` lists each trajectory's
    regressor condition number (also in its ``info``).

    Args:
        robot: a fully actuated :class:`sysid.Robot`.
        count: number of trajectories.
        duration: length (= period) of each [s].
        rate: sample rate [Hz].
        harmonics: Fourier harmonics ``H``.
        seed: base seed.
        optimize: optimize each trajectory for the regressor's condition number.
        progress: show a rich progress bar, with the phase of the current trajectory (see
            :func:`generate_excitation_trajectory`'s ``status``).
        max_evals: objective evaluations per optimized trajectory.
        callback: called as ``callback(done, total)`` after each trajectory.
        amplitude: keep each trajectory within ``center +- amplitude * half-range`` (:func:`working_range`);
            None: the full range (unchanged default).
        center: the working range's centre, ``"mid"``/None or ``(nv,)`` positions.

    Raises:
        DatasetError: bad arguments (including ``amplitude``, ``center``), an underactuated robot, or
            unreachable effort limits.
    """
    _check_args(robot, count, duration, rate, harmonics)
    working: dict[str, Any] = {}
    if amplitude is not None or center is not None:  # bad values fail before any work
        centre = working_range(robot, amplitude, center)[0]
        working = {"amplitude": None if amplitude is None else float(amplitude), "center": centre.tolist()}
    results: list[ExcitationResult] = []

    def run(advance: Callable[[], None], say: Callable[[int, str], None] | None) -> None:
        for i in range(int(count)):
            status = None if say is None else (lambda message, i=i: say(i, message))
            results.append(generate_excitation_trajectory(robot, [int(seed), i], duration, rate, harmonics,
                                                          optimize, max_evals, status=status,
                                                          amplitude=amplitude, center=center))
            advance()
            if callback is not None:
                callback(i + 1, int(count))

    if progress:
        from sysid._progress import task_bar

        with task_bar("Fourier excitation", int(count)) as bar:
            run(bar.advance, lambda i, message: bar.describe(f"Fourier excitation {i + 1}/{count}: {message}"))
    else:
        run(lambda: None, None)
    return Dataset.from_trajectories([r.trajectory for r in results], robot, generator="fourier_excitation",
                                     rate=float(rate), seed=int(seed), count=int(count), duration=float(duration),
                                     harmonics=int(harmonics), optimized=bool(optimize),
                                     condition_numbers=[r.condition_number for r in results], noise=None,
                                     **working)
