"""Cartpole trajectories by closed-loop model predictive control (CasADi + Ipopt).

The paper's four task types (section 4.2.1), numbered as in the paper (:data:`TASK_TYPES`):

    1. ``"move_pos"``   balance upright while moving the cart from 0 to a target ``x`` in [1, 2] m;
    2. ``"swingup"``    swing up from hanging down (``theta = pi``) and balance upright;
    3. ``"revolution"`` from upright, one full revolution of the pole (``theta: 0 -> +-2 pi``), then balance;
    4. ``"move_neg"``   balance upright while moving the cart to a target ``x`` in [-2, -1] m.

Coordinates follow ``robots/cartpole.urdf``: ``q = [x, theta]``, ``theta = 0`` upright, ``pi`` hanging;
the state is ``s = [x, theta, xd, thetad]`` and the input ``u = F`` [N] (the horizontal cart force).

The controller (the CasADi model of the cartpole, the multiple-shooting NLP and its solver cache) is
:mod:`sysid.data.cartpole_mpc`. The plant is the robot itself: between control samples the state is
integrated with RK4 substeps of :meth:`sysid.Robot.forward_dynamics` under a zero-order-held ``u``
(:func:`run_cartpole_mpc`).

Sample rate 20 Hz by default, configurable (200 Hz works): up to 50 Hz the MPC is re-solved at every
sample; above, by default, every ``round(rate / 50)`` samples with ``u`` held in between (``control_rate``).

Labels are exact: at every sample ``k`` the stored ``qdd_k = forward_dynamics(q_k, qd_k, B u_k)``,
``tau_k = B u_k`` (the pole's generalized force is exactly 0) and ``|u_k| <= u_max <= effort limit``.

Variety within a type comes from targets, cost weights, horizon, force limit and duration drawn with a
seed (:func:`draw_task`); low force limits make the force saturate (the "flat regions" of the paper's
figures). Every trajectory is checked against its goal (:func:`check_goal`); a failed draw is redrawn and
the attempt recorded in :attr:`Trajectory.info`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from sysid.data.cartpole_mpc import CartpoleParameters, cartpole_parameters, solve_mpc, solver_for
from sysid.data.dataset import Dataset, Trajectory
from sysid.errors import DatasetError

if TYPE_CHECKING:
    from sysid.robot import Robot

__all__ = [
    "TASK_TYPES",
    "TASK_NUMBERS",
    "TaskDraw",
    "GoalTolerance",
    "draw_task",
    "run_cartpole_mpc",
    "check_goal",
    "generate_cartpole_trajectory",
    "generate_cartpole",
]

#: the paper's task type numbers and the kind names sysid gives them.
TASK_TYPES: dict[int, str] = {1: "move_pos", 2: "swingup", 3: "revolution", 4: "move_neg"}
#: kind name -> task type number.
TASK_NUMBERS: dict[str, int] = {v: k for k, v in TASK_TYPES.items()}

_PLANT_DT = 0.01      # largest RK4 substep of the plant [s]
_PRED_DT = 0.05       # default step of the MPC's prediction grid after its first interval [s]
_MAX_CONTROL_RATE = 50.0  # default highest MPC update rate [Hz] (see _hold_samples)
_RAIL_MARGIN = 0.5    # the MPC keeps the cart this far inside the rail limits [m]


# ---------------------------------------------------------------------------------------------- tasks
@dataclass
class GoalTolerance:
    """When a trajectory has reached its goal (all checked at its last sample).

    Attributes:
        x: ``|x - x_target|`` [m].
        theta: ``|wrap(theta)|``, the distance to upright modulo ``2 pi`` [rad].
        velocity: ``|xd|`` [m/s] and ``|thetad|`` [rad/s].
        revolution: for ``"revolution"``, ``| |theta_end - theta_0| - 2 pi |`` [rad].
    """

    x: float = 0.1
    theta: float = 0.05
    velocity: float = 0.3
    revolution: float = 0.1


@dataclass
class TaskDraw:
    """One draw of a task's settings (the variety within a task type).

    Attributes:
        kind: task name (a value of :data:`TASK_TYPES`).
        s0: initial state ``[x, theta, xd, thetad]``.
        s_ref: the MPC's reference state (``theta_ref`` 0 or ``+-2 pi``).
        Q, Q_N: stage and terminal weights on ``(x, theta, xd, thetad)``.
        R: input weight [1/N^2].
        alpha: angle penalty blend (1 quadratic, 0 periodic), see :func:`sysid.data.cartpole_mpc.build_mpc_solver`.
        u_max: force limit [N] (at most the robot's effort limit).
        horizon: MPC intervals ``N``.
        duration: trajectory length [s].
        x_target: goal cart position [m].
        seed: the seed entropy the draw came from.
    """

    kind: str
    s0: list[float]
    s_ref: list[float]
    Q: list[float]
    Q_N: list[float]
    R: float
    alpha: float
    u_max: float
    horizon: int
    duration: float
    x_target: float
    seed: list[int] = field(default_factory=list)


def _check_kind(kind: str | int) -> str:
    if isinstance(kind, (int, np.integer)) and not isinstance(kind, bool):
        if int(kind) not in TASK_TYPES:
            raise DatasetError(f"unknown cartpole task type {kind}; types: {TASK_TYPES}")
        return TASK_TYPES[int(kind)]
    if kind not in TASK_NUMBERS:
        raise DatasetError(f"unknown cartpole task {kind!r}; kinds: {', '.join(TASK_NUMBERS)} (or numbers 1-4)")
    return str(kind)


def draw_task(kind: str | int, rng: np.random.Generator, u_limit: float = 20.0, rate: float = 20.0,
              duration: float | None = None) -> TaskDraw:
    """Draw one task's target, weights, force limit, horizon and duration.

    Args:
        kind: task name or type number 1..4 (:data:`TASK_TYPES`).
        rng: random generator.
        u_limit: the robot's force limit [N]; ``u_max`` is drawn at or below it.
        rate: control (MPC update) rate [Hz]; the horizon is drawn in seconds and converted to intervals of
            ``max(1 / rate, 0.05)`` s, the MPC's prediction step.
        duration: trajectory length [s]; ``None`` draws it in [5, 8] s.
    """
    kind = _check_kind(kind)
    dt_pred = max(1.0 / rate, _PRED_DT)
    dur = float(rng.uniform(5.0, 8.0)) if duration is None else float(duration)
    if kind in ("move_pos", "move_neg"):
        target = float(rng.uniform(1.0, 2.0)) * (1.0 if kind == "move_pos" else -1.0)
        s0, s_ref = [0.0, 0.0, 0.0, 0.0], [target, 0.0, 0.0, 0.0]
        Q = [rng.uniform(2.0, 10.0), rng.uniform(5.0, 40.0), rng.uniform(0.2, 1.0), rng.uniform(0.1, 1.0)]
        R = float(10 ** rng.uniform(-3.0, -1.5))
        u_max = float(rng.uniform(0.3, 1.0) * u_limit)
        t_h = float(rng.choice([1.0, 1.5, 2.0]))
        alpha = float(rng.uniform(0.0, 1.0))
    elif kind == "swingup":
        target = 0.0
        th_ref = float(rng.choice([0.0, 2 * math.pi]))  # swing through theta < pi or theta > pi
        s0, s_ref = [0.0, math.pi, 0.0, 0.0], [target, th_ref, 0.0, 0.0]
        Q = [rng.uniform(1.0, 5.0), rng.uniform(10.0, 30.0), rng.uniform(0.1, 0.5), rng.uniform(0.05, 0.3)]
        R = float(10 ** rng.uniform(-3.0, -2.0))
        u_max = float(rng.uniform(0.5, 1.0) * u_limit)
        t_h = float(rng.choice([1.5, 2.0]))
        alpha = 1.0
    else:  # revolution
        target = 0.0
        sign = float(rng.choice([-1.0, 1.0]))
        s0, s_ref = [0.0, 0.0, 0.0, 0.0], [target, sign * 2 * math.pi, 0.0, 0.0]
        Q = [rng.uniform(1.0, 5.0), rng.uniform(10.0, 30.0), rng.uniform(0.1, 0.5), rng.uniform(0.05, 0.3)]
        R = float(10 ** rng.uniform(-3.0, -2.0))
        u_max = float(rng.uniform(0.5, 1.0) * u_limit)
        t_h = float(rng.choice([1.5, 2.0]))
        alpha = 1.0
    Q = [float(v) for v in Q]
    horizon = max(2, int(round(t_h / dt_pred)))
    return TaskDraw(kind=kind, s0=s0, s_ref=s_ref, Q=Q, Q_N=[10.0 * v for v in Q], R=R, alpha=alpha,
                    u_max=u_max, horizon=horizon, duration=dur, x_target=target)


# ---------------------------------------------------------------------------------------------- closed loop
def _rk4_plant(robot: Robot, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, dt: float,
               substeps: int) -> tuple[np.ndarray, np.ndarray]:
    h = dt / substeps
    for _ in range(substeps):
        q, qd = robot.rk4_step(q, qd, lambda qq, vv: robot.forward_dynamics(qq, vv, tau), h)
    return q, qd


def run_cartpole_mpc(robot: Robot, task: TaskDraw, rate: float = 20.0,
                     params: CartpoleParameters | None = None, method: str = "ipopt",
                     control_rate: float | None = None) -> Trajectory:
    """Simulate one closed-loop MPC trajectory of ``task`` on the robot.

    Samples ``t_k = k / rate``, ``k = 0 .. K - 1`` with ``K = round(duration * rate) + 1``. Every ``m``-th
    sample (``m = rate / control_rate``, see :func:`_hold_samples`; ``m = 1`` up to 50 Hz) the MPC is solved
    from the plant's state and its first input, clipped to ``[-u_max, u_max]``, is held (zero-order hold)
    while the plant is integrated with RK4 substeps (<= 10 ms) of ``robot.forward_dynamics(q, qd, B u)``.
    The stored ``qdd_k`` is ``forward_dynamics(q_k, qd_k, B u_k)`` at the sampled state.

    Args:
        robot: the cartpole :class:`sysid.Robot` (the plant).
        task: the draw (:func:`draw_task`).
        rate: sample rate [Hz].
        params: the controller's model parameters (default: read from ``robot``).
        method: NLP method, ``"ipopt"`` or ``"sqp"`` (:func:`sysid.data.cartpole_mpc.build_mpc_solver`).
        control_rate: MPC update rate [Hz], ``rate`` divided by an integer; ``None``: see above.

    Returns:
        A :class:`Trajectory` with ``q, qd, qdd (K, 2)``, ``tau = u B^T (K, 2)``, ``u (K, 1)`` and ``info``
        holding the draw, solver statistics and the saturated fraction of samples.
    """
    params = cartpole_parameters(robot) if params is None else params
    dt = 1.0 / rate
    hold = _hold_samples(rate, control_rate)
    mpc = solver_for(params, task.horizon, hold * dt, max(hold * dt, _PRED_DT), method)
    B = np.asarray(robot.actuation, dtype=float)
    rail = min(-robot.position_limits[0][0], robot.position_limits[1][0])
    x_lim = max(rail - _RAIL_MARGIN, 0.5 * rail) if np.isfinite(rail) else np.inf
    vel = np.array([v if np.isfinite(v) and v > 0 else np.inf for v in robot.velocity_limits])  # 0: unknown
    lo = np.array([-x_lim, -np.inf, -vel[0], -vel[1]])
    lbw, ubw = np.full(mpc.n_w, -np.inf), np.full(mpc.n_w, np.inf)
    lbw[mpc.i_s], ubw[mpc.i_s] = lo, -lo
    lbw[mpc.i_u], ubw[mpc.i_u] = -task.u_max, task.u_max
    K = int(round(task.duration * rate)) + 1
    substeps = max(1, int(math.ceil(dt / _PLANT_DT - 1e-9)))
    q, qd = np.array(task.s0[:2], dtype=float), np.array(task.s0[2:], dtype=float)
    Q, QD, QDD, U = (np.empty((K, 2)), np.empty((K, 2)), np.empty((K, 2)), np.empty((K, 1)))
    warm, fails, t0 = None, 0, time.perf_counter()
    for k in range(K):
        if k % hold == 0:
            u, warm, ok = solve_mpc(mpc, np.concatenate([q, qd]), task, lbw, ubw, warm)
            fails += not ok
            u = float(np.clip(u, -task.u_max, task.u_max))
            tau = B[:, 0] * u
        Q[k], QD[k], U[k] = q, qd, u
        QDD[k] = robot.forward_dynamics(q, qd, tau)
        if k + 1 < K:
            q, qd = _rk4_plant(robot, q, qd, tau, dt, substeps)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))) or abs(q[0]) > 1e3:
            raise DatasetError(f"cartpole simulation diverged in task {task.kind!r} at t={k * dt:.2f} s")
    sat = np.abs(U[:, 0]) >= task.u_max * (1 - 1e-6)
    info = {"task": asdict(task), "type": TASK_NUMBERS[task.kind], "rate": float(rate),
            "control_rate": float(rate / hold),
            "solver_failures": int(fails), "saturated_fraction": float(sat.mean()),
            "mpc_seconds": float(time.perf_counter() - t0)}
    return Trajectory(kind=task.kind, t=np.arange(K) * dt, q=Q, qd=QD, qdd=QDD, tau=U @ B.T, u=U, info=info)


def _hold_samples(rate: float, control_rate: float | None) -> int:
    """Samples per control update: ``rate / control_rate`` (an integer >= 1).

    ``None``: every sample up to 50 Hz, above that ``round(rate / 50)`` samples (re-planning every 5 ms
    against a 50 ms prediction grid let the balance oscillate in tests; 50 Hz control did not).
    """
    if control_rate is None:
        return max(1, int(round(rate / _MAX_CONTROL_RATE)))
    if not (np.isfinite(control_rate) and 0 < control_rate <= rate):
        raise DatasetError(f"control_rate must lie in (0, rate={rate:g}] Hz, got {control_rate!r}")
    m = rate / control_rate
    if abs(m - round(m)) > 1e-9 * m:
        raise DatasetError(f"rate {rate:g} Hz must be an integer multiple of control_rate {control_rate:g} Hz")
    return int(round(m))


def check_goal(traj: Trajectory, task: TaskDraw, tol: GoalTolerance | None = None) -> tuple[bool, dict[str, float]]:
    """Whether a trajectory reached its task's goal at its last sample.

    Checks ``|x_end - x_target| <= tol.x``, ``|wrap(theta_end)| <= tol.theta`` (upright modulo ``2 pi``),
    ``|xd_end|, |thd_end| <= tol.velocity`` and, for ``"revolution"``,
    ``| |theta_end - theta_0| - 2 pi | <= tol.revolution``.

    Returns:
        ``(reached, errors)`` with the errors by name.
    """
    tol = GoalTolerance() if tol is None else tol
    x, th = traj.q[-1]
    err = {"x": abs(float(x) - task.x_target),
           "theta": abs(float(math.remainder(th, 2 * math.pi))),
           "velocity": float(np.max(np.abs(traj.qd[-1])))}
    ok = err["x"] <= tol.x and err["theta"] <= tol.theta and err["velocity"] <= tol.velocity
    if task.kind == "revolution":
        err["revolution"] = abs(abs(float(th - traj.q[0, 1])) - 2 * math.pi)
        ok = ok and err["revolution"] <= tol.revolution
    return bool(ok), err


def generate_cartpole_trajectory(robot: Robot, kind: str | int, seed: int | Sequence[int] = 0, rate: float = 20.0,
                                 duration: float | None = None, max_attempts: int = 6,
                                 tol: GoalTolerance | None = None, control_rate: float | None = None) -> Trajectory:
    """One cartpole trajectory of a task type that reaches its goal.

    Draws the task with ``numpy.random.default_rng([*seed, attempt])``; if the closed loop misses the goal
    (:func:`check_goal`), redraws, up to ``max_attempts`` times. ``info`` records the draw, the attempt and
    the goal errors.

    Args:
        robot: the cartpole :class:`sysid.Robot`.
        kind: task name or number 1..4 (:data:`TASK_TYPES`).
        seed: an int or a sequence of ints (seed entropy).
        rate: sample rate [Hz] (> 0).
        duration: length [s] (>= 1); ``None`` draws it in [5, 8] s.
        max_attempts: draws tried before giving up.
        tol: goal tolerances.
        control_rate: MPC update rate [Hz] (see :func:`run_cartpole_mpc`).

    Raises:
        DatasetError: bad arguments, or no draw reached the goal.
    """
    kind = _check_kind(kind)
    _check_args(rate, duration)
    if int(max_attempts) < 1:
        raise DatasetError(f"max_attempts must be >= 1, got {max_attempts}")
    params = cartpole_parameters(robot)
    hold = _hold_samples(rate, control_rate)
    u_limit = float(robot.effort_limits[0]) if robot.effort_limits[0] > 0 else 20.0
    entropy = [int(seed)] if np.isscalar(seed) else [int(s) for s in seed]
    errors: dict[str, float] = {}
    for attempt in range(int(max_attempts)):
        ent = entropy + [TASK_NUMBERS[kind], attempt]
        task = draw_task(kind, np.random.default_rng(ent), u_limit=u_limit, rate=rate / hold, duration=duration)
        task.seed = ent
        traj = run_cartpole_mpc(robot, task, rate=rate, params=params, control_rate=control_rate)
        ok, errors = check_goal(traj, task, tol)
        if ok:
            traj.info.update({"attempt": attempt, "goal_errors": errors})
            return traj
    raise DatasetError(f"cartpole task {kind!r} (seed {entropy}) missed its goal in {max_attempts} draws; "
                       f"last errors {({k: round(v, 3) for k, v in errors.items()})}")


def _check_args(rate: float, duration: float | None) -> None:
    if not (isinstance(rate, (int, float, np.floating)) and np.isfinite(rate) and rate > 0):
        raise DatasetError(f"rate must be a positive number of Hz, got {rate!r}")
    if rate < 5:
        raise DatasetError(f"rate {rate} Hz is too slow for cartpole MPC (need >= 5 Hz)")
    if duration is not None and not (np.isfinite(duration) and duration >= 1.0):
        raise DatasetError(f"duration must be >= 1 s, got {duration!r}")


def generate_cartpole(robot: Robot, kinds: Sequence[str | int] | str | None = None, count: int = 5,
                      rate: float = 20.0, seed: int = 0, duration: float | None = None, progress: bool = False,
                      callback: Callable[[int, int], None] | None = None, workers: int = 1,
                      control_rate: float | None = None) -> Dataset:
    """The paper's cartpole data set: ``count`` MPC trajectories of each task type.

    Args:
        robot: the cartpole :class:`sysid.Robot`.
        kinds: task names or numbers (default: all four, :data:`TASK_TYPES`).
        count: trajectories per kind (>= 1).
        rate: sample rate [Hz] (20 by default; 200 works, slower).
        seed: base seed; trajectory ``i`` of type ``n`` uses seed entropy ``(seed, i, n, attempt)``.
        duration: length of every trajectory [s]; ``None`` draws each in [5, 8] s. Below about 4 s the
            tasks often cannot settle at their goal, and generation fails after its redraws.
        progress: show a rich progress bar.
        callback: called as ``callback(done, total)`` after each trajectory.
        workers: processes to spread the trajectories over (1: in this process). The result does not
            depend on it: each trajectory has its own seed.
        control_rate: MPC update rate [Hz] (default: every sample up to 50 Hz, see :func:`run_cartpole_mpc`).

    Returns:
        A :class:`Dataset` (``meta``: generator, rate, seed, count, kinds, task type mapping).

    Raises:
        DatasetError: bad arguments, a robot that is not a cartpole, or a task that missed its goal.
    """
    if kinds is None:
        kinds = list(TASK_TYPES.values())
    elif isinstance(kinds, (str, int)):
        kinds = [kinds]
    names = [_check_kind(k) for k in kinds]
    if not names:
        raise DatasetError("no cartpole kinds given")
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise DatasetError(f"count must be a positive integer, got {count!r}")
    _check_args(rate, duration)
    _hold_samples(rate, control_rate)
    cartpole_parameters(robot)
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise DatasetError(f"workers must be a positive integer, got {workers!r}")
    jobs = [(name, i) for name in names for i in range(int(count))]
    results: dict[int, Trajectory] = {}

    def work(advance: Callable[[], None]) -> None:
        if workers == 1:
            for j, (name, i) in enumerate(jobs):
                results[j] = generate_cartpole_trajectory(robot, name, seed=[int(seed), i], rate=rate,
                                                          duration=duration, control_rate=control_rate)
                advance()
            return
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(max_workers=int(workers)) as pool:
            futures = {pool.submit(generate_cartpole_trajectory, robot, name, [int(seed), i], rate, duration,
                                   control_rate=control_rate): j
                       for j, (name, i) in enumerate(jobs)}
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                advance()

    def advance_cb(advance: Callable[[], None]) -> Callable[[], None]:
        def step() -> None:
            advance()
            if callback is not None:
                callback(len(results), len(jobs))
        return step

    if progress:
        from sysid._progress import task_bar

        with task_bar("cartpole MPC", len(jobs)) as bar:
            work(advance_cb(bar.advance))
    else:
        work(advance_cb(lambda: None))
    trajs = [results[j] for j in range(len(jobs))]
    return Dataset.from_trajectories(trajs, robot, generator="cartpole_mpc", rate=float(rate), seed=int(seed),
                                     count=int(count), kinds=names, duration=duration,
                                     control_rate=None if control_rate is None else float(control_rate),
                                     task_types={str(k): v for k, v in TASK_TYPES.items()}, noise=None)
