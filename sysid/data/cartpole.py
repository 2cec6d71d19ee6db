"""Cartpole trajectories by closed-loop model predictive control (CasADi + Ipopt).

The paper's four task types (section 4.2.1), numbered as in the paper (:data:`TASK_TYPES`):

    1. ``"move_pos"``   balance upright while moving the cart from 0 to a target ``x`` in [1, 2] m;
    2. ``"swingup"``    swing up from hanging down (``theta = pi``) and balance upright;
    3. ``"revolution"`` from upright, one full revolution of the pole (``theta: 0 -> +-2 pi``), then balance;
    4. ``"move_neg"``   balance upright while moving the cart to a target ``x`` in [-2, -1] m.

Coordinates follow ``robots/cartpole.urdf``: ``q = [x, theta]``, ``theta = 0`` upright, ``pi`` hanging;
the state is ``s = [x, theta, xd, thetad]`` and the input ``u = F`` [N] (the horizontal cart force).

The controller's model is a CasADi expression of the cartpole's Euler-Lagrange equations built from the
robot's own inertial parameters (:func:`cartpole_parameters`, :func:`build_cartpole_dynamics`)::

    H(q) qdd + b(q, qd) = B u,    H = d^2 T / d qd^2,    b = (d/dq dT/dqd) qd - dT/dq + dV/dq

with ``T`` the kinetic and ``V`` the gravitational potential energy of cart and pole. Each MPC step solves a
multiple-shooting NLP (RK4 over the controller's model, :func:`build_mpc_solver`) compiled once per
horizon and step sizes and reused through its parameter vector, warm-started from the previous solution.
The plant is the robot itself: between control samples the state is integrated with RK4 substeps of
:meth:`sysid.Robot.forward_dynamics` under a zero-order-held ``u`` (:func:`run_cartpole_mpc`).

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
from typing import Any

import casadi as ca
import numpy as np

from sysid.data.dataset import Dataset, Trajectory
from sysid.errors import DatasetError

__all__ = [
    "TASK_TYPES",
    "TASK_NUMBERS",
    "CartpoleParameters",
    "TaskDraw",
    "GoalTolerance",
    "MpcSolver",
    "cartpole_parameters",
    "build_cartpole_dynamics",
    "build_mpc_solver",
    "draw_task",
    "solve_mpc",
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


# ---------------------------------------------------------------------------------------------- model
@dataclass(frozen=True)
class CartpoleParameters:
    """Inertial parameters of a cart with a pole hinged about the cart's ``y`` axis.

    Attributes:
        M: cart mass [kg].
        m: pole mass [kg].
        c: pole centre of mass in the pole's joint frame, ``(cx, cy, cz)`` [m] (``cz`` is ``l_c``).
        I: pole inertia about its centre of mass around the hinge axis ``y`` [kg m^2].
        g: gravitational acceleration, ``(3,)`` [m/s^2] (``(0, 0, -9.81)``).
        hinge: position of the hinge in the cart frame, ``(3,)`` [m].
    """

    M: float
    m: float
    c: tuple[float, float, float]
    I: float
    g: tuple[float, float, float]
    hinge: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def l_c(self) -> float:
        """Distance hinge -> pole centre of mass along the pole [m]."""
        return float(self.c[2])


def cartpole_parameters(robot: Any) -> CartpoleParameters:
    """Read the cartpole's inertial parameters from ``robot.model.inertias``.

    Args:
        robot: a :class:`sysid.Robot` with a prismatic-x joint (the cart) and a revolute-y joint (the pole),
            one actuator on the cart.

    Raises:
        DatasetError: the robot is not such a cartpole.
    """
    model = robot.model
    kinds = [model.joints[i].shortname() for i in range(1, model.njoints)]
    if kinds != ["JointModelPX", "JointModelRY"] or robot.nu != 1 or robot.actuation[0, 0] != 1.0:
        raise DatasetError(f"robot {robot.name!r} is not a cartpole (joints {kinds}, nu={robot.nu}); "
                           "cartpole MPC needs a prismatic-x cart joint driven by u and a passive revolute-y pole")
    for i in (1, 2):
        if not np.allclose(model.jointPlacements[i].rotation, np.eye(3)):
            raise DatasetError(f"robot {robot.name!r}: rotated joint placements are not supported by cartpole MPC")
    cart, pole = model.inertias[1], model.inertias[2]
    return CartpoleParameters(
        M=float(cart.mass), m=float(pole.mass), c=tuple(float(v) for v in pole.lever),
        I=float(pole.inertia[1, 1]), g=tuple(float(v) for v in model.gravity.linear),
        hinge=tuple(float(v) for v in model.jointPlacements[2].translation))


def build_cartpole_dynamics(params: CartpoleParameters) -> ca.Function:
    """The controller's model: a CasADi function ``f(s, u) -> sd`` of the cartpole's equations of motion.

    With the pole's centre of mass at ``p = (x + cx cos(th) + cz sin(th), cy, cz cos(th) - cx sin(th))``
    (hinge offset added), ``T = M xd^2 / 2 + m |pd|^2 / 2 + I thd^2 / 2`` and ``V = -m g . p - M g . (x, 0, 0)``,
    the accelerations are ``qdd = H^-1 (B u - b)``. For the bundled cartpole this is the textbook pair
    ``(M + m) xdd + m l_c cos(th) thdd - m l_c sin(th) thd^2 = F`` and
    ``m l_c cos(th) xdd + (I + m l_c^2) thdd - m g l_c sin(th) = 0``.

    Args:
        params: inertial parameters, see :func:`cartpole_parameters`.

    Returns:
        ``f(s (4,), u (1,)) -> (4,)``: ``[xd, thd, xdd, thdd]`` [m/s, rad/s, m/s^2, rad/s^2], SX-based.
    """
    s = ca.SX.sym("s", 4)
    u = ca.SX.sym("u", 1)
    q, qd = s[:2], s[2:]
    x, th = q[0], q[1]
    cx, cy, cz = params.c
    hx, hy, hz = params.hinge
    p = ca.vertcat(x + hx + cx * ca.cos(th) + cz * ca.sin(th), hy + cy, hz + cz * ca.cos(th) - cx * ca.sin(th))
    pd = ca.jtimes(p, q, qd)
    g = ca.DM(params.g)
    T = 0.5 * params.M * qd[0] ** 2 + 0.5 * params.m * ca.dot(pd, pd) + 0.5 * params.I * qd[1] ** 2
    V = -params.m * ca.dot(g, p) - params.M * g[0] * x
    dT_dqd = ca.gradient(T, qd)
    H = ca.jacobian(dT_dqd, qd)
    b = ca.jacobian(dT_dqd, q) @ qd - ca.gradient(T, q) + ca.gradient(V, q)
    rhs = ca.vertcat(u, 0) - b
    det = H[0, 0] * H[1, 1] - H[0, 1] * H[1, 0]
    qdd = ca.vertcat(H[1, 1] * rhs[0] - H[0, 1] * rhs[1], H[0, 0] * rhs[1] - H[1, 0] * rhs[0]) / det
    return ca.Function("cartpole_dynamics", [s, u], [ca.vertcat(qd, ca.simplify(qdd))], ["s", "u"], ["sd"])


# ---------------------------------------------------------------------------------------------- MPC
@dataclass
class MpcSolver:
    """A compiled multiple-shooting MPC problem (see :func:`build_mpc_solver`).

    Attributes:
        solver: the CasADi ``nlpsol`` (Ipopt) with parameters ``p`` (layout in :func:`build_mpc_solver`).
        N: number of control intervals.
        h0, h: length of the first interval and of the others [s].
        n_w: number of decision variables (``5 N + 4``, ordered ``s_0, u_0, s_1, u_1, ..., s_N``).
        i_s, i_u: indices of the states ``(N + 1, 4)`` and inputs ``(N,)`` in the decision vector.
        n_g: number of equality constraints (``4 (N + 1)``).
    """

    solver: ca.Function
    N: int
    h0: float
    h: float
    n_w: int
    i_s: np.ndarray
    i_u: np.ndarray
    n_g: int


def build_mpc_solver(dynamics: ca.Function, N: int, h0: float, h: float, rk4_steps: int = 1,
                     max_iter: int = 60, options: dict[str, Any] | None = None, method: str = "ipopt") -> MpcSolver:
    """Build (pure: no solve) the MPC's NLP for horizon ``N`` and its Ipopt solver.

    Decision variables ``w = (s_0, u_0, ..., s_{N-1}, u_{N-1}, s_N)``; parameters
    ``p = (s_init (4), s_ref (4), Q (4), Q_N (4), R, alpha)``. The problem::

        min  sum_{k<N} [ l(s_k) + R u_k^2 ] + l_N(s_N)
        s.t. s_0 = s_init,   s_{k+1} = RK4(f, s_k, u_k, h_k)   (h_0 = h0, h_k = h otherwise),
             bounds on s and u given at solve time,

    with ``l(s) = Q_x (x - x_r)^2 + Q_th phi(th - th_r) + Q_xd (xd - xd_r)^2 + Q_thd (thd - thd_r)^2`` and the
    angle penalty ``phi(e) = alpha e^2 + (1 - alpha) 2 (1 - cos e)`` (``alpha = 1``: quadratic, counts
    revolutions; ``alpha = 0``: periodic).

    Args:
        dynamics: ``f(s, u) -> sd`` from :func:`build_cartpole_dynamics`.
        N: control intervals (>= 1).
        h0: first interval [s] (the sample period of the closed loop).
        h: other intervals [s].
        rk4_steps: RK4 steps per interval.
        max_iter: Ipopt iteration limit per solve.
        options: extra ``nlpsol`` options (override the defaults).
        method: ``"ipopt"`` (interior point) or ``"sqp"`` (CasADi's SQP with the ``qrqp`` QP solver).
    """
    s = ca.SX.sym("s", 4)
    u = ca.SX.sym("u", 1)
    dt = ca.SX.sym("dt")
    sn, hh = s, dt / rk4_steps
    for _ in range(rk4_steps):
        k1 = dynamics(sn, u)
        k2 = dynamics(sn + hh / 2 * k1, u)
        k3 = dynamics(sn + hh / 2 * k2, u)
        k4 = dynamics(sn + hh * k3, u)
        sn = sn + hh / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    step = ca.Function("rk4", [s, u, dt], [sn])

    p = ca.SX.sym("p", 18)
    s_init, s_ref, Q, QN, R, alpha = p[0:4], p[4:8], p[8:12], p[12:16], p[16], p[17]

    def stage(sk: ca.SX, W: ca.SX) -> ca.SX:
        e = sk - s_ref
        phi = alpha * e[1] ** 2 + (1 - alpha) * 2 * (1 - ca.cos(e[1]))
        return W[0] * e[0] ** 2 + W[1] * phi + W[2] * e[2] ** 2 + W[3] * e[3] ** 2

    S = [ca.SX.sym(f"s{k}", 4) for k in range(N + 1)]
    U = [ca.SX.sym(f"u{k}", 1) for k in range(N)]
    w, g, J = [], [S[0] - s_init], 0
    for k in range(N):
        w += [S[k], U[k]]
        J += stage(S[k], Q) + R * U[k] ** 2
        g.append(S[k + 1] - step(S[k], U[k], h0 if k == 0 else h))
    w.append(S[N])
    J += stage(S[N], QN)
    nlp = {"x": ca.vertcat(*w), "p": p, "f": J, "g": ca.vertcat(*g)}
    if method == "ipopt":
        opts: dict[str, Any] = {
            "print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.max_iter": int(max_iter),
            "ipopt.tol": 1e-6, "ipopt.acceptable_tol": 1e-4, "ipopt.acceptable_iter": 3,
            "ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-3,
            "ipopt.warm_start_bound_push": 1e-6, "ipopt.warm_start_mult_bound_push": 1e-6}
    elif method == "sqp":
        opts = {"print_time": False, "qpsol": "qrqp", "max_iter": int(max_iter), "error_on_fail": False,
                "qpsol_options": {"print_iter": False, "print_header": False, "error_on_fail": False},
                "print_iteration": False, "print_header": False, "print_status": False,
                "convexify_strategy": "regularize"}
    else:
        raise DatasetError(f"unknown MPC method {method!r}; use 'ipopt' or 'sqp'")
    opts.update(options or {})
    solver = ca.nlpsol("cartpole_mpc", "ipopt" if method == "ipopt" else "sqpmethod", nlp, opts)
    idx = np.arange(5 * N + 4)
    i_s = np.array([idx[5 * k: 5 * k + 4] for k in range(N + 1)])
    i_u = np.array([5 * k + 4 for k in range(N)])
    return MpcSolver(solver=solver, N=N, h0=float(h0), h=float(h), n_w=5 * N + 4, i_s=i_s, i_u=i_u, n_g=4 * (N + 1))


_SOLVERS: dict[tuple, MpcSolver] = {}


def _solver_for(params: CartpoleParameters, N: int, h0: float, h: float, method: str = "ipopt") -> MpcSolver:
    """Compiled solvers, cached per (model parameters, horizon, step sizes, method)."""
    key = (params, int(N), round(h0, 12), round(h, 12), method)
    if key not in _SOLVERS:
        _SOLVERS[key] = build_mpc_solver(build_cartpole_dynamics(params), N, h0, h, method=method)
    return _SOLVERS[key]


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
        alpha: angle penalty blend (1 quadratic, 0 periodic), see :func:`build_mpc_solver`.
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
@dataclass
class _Warm:
    w: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray


def solve_mpc(mpc: MpcSolver, s: np.ndarray, task: TaskDraw, lbw: np.ndarray, ubw: np.ndarray,
              warm: _Warm | None) -> tuple[float, _Warm, bool]:
    """Solve one MPC step from state ``s`` and return the first input.

    Args:
        mpc: the compiled problem (:func:`build_mpc_solver`).
        s: current state ``(4,)``.
        task: weights and reference.
        lbw, ubw: bounds on the decision vector ``(n_w,)``.
        warm: the previous step's solution (shifted by one interval when all intervals are equal) or ``None``.

    Returns:
        ``(u_0 [N], warm start for the next step, solver success flag)``.
    """
    p = np.concatenate([s, task.s_ref, task.Q, task.Q_N, [task.R, task.alpha]])
    if warm is None:
        w0 = np.zeros(mpc.n_w)
        w0[mpc.i_s] = s
        args = {"x0": w0}
    else:
        args = {"x0": warm.w, "lam_x0": warm.lam_x, "lam_g0": warm.lam_g}
    sol = mpc.solver(p=p, lbx=lbw, ubx=ubw, lbg=0.0, ubg=0.0, **args)
    ok = bool(mpc.solver.stats()["success"])
    w = np.asarray(sol["x"]).ravel()
    lam_x, lam_g = np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel()
    if not np.all(np.isfinite(w)):
        return 0.0, None, False  # type: ignore[return-value]
    u0 = float(w[mpc.i_u[0]])
    if mpc.h0 == mpc.h:  # shift by one interval
        w = np.concatenate([w[5:], w[-5:]])
        lam_x = np.concatenate([lam_x[5:], lam_x[-5:]])
        lam_g = np.concatenate([lam_g[:4], lam_g[8:], lam_g[-4:]])
    return u0, _Warm(w, lam_x, lam_g), ok


def _rk4_plant(robot: Any, q: np.ndarray, qd: np.ndarray, tau: np.ndarray, dt: float,
               substeps: int) -> tuple[np.ndarray, np.ndarray]:
    h = dt / substeps
    for _ in range(substeps):
        a1 = robot.forward_dynamics(q, qd, tau)
        q2, v2 = q + h / 2 * qd, qd + h / 2 * a1
        a2 = robot.forward_dynamics(q2, v2, tau)
        q3, v3 = q + h / 2 * v2, qd + h / 2 * a2
        a3 = robot.forward_dynamics(q3, v3, tau)
        q4, v4 = q + h * v3, qd + h * a3
        a4 = robot.forward_dynamics(q4, v4, tau)
        q = q + h / 6 * (qd + 2 * v2 + 2 * v3 + v4)
        qd = qd + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
    return q, qd


def run_cartpole_mpc(robot: Any, task: TaskDraw, rate: float = 20.0,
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
        method: NLP method, ``"ipopt"`` or ``"sqp"`` (:func:`build_mpc_solver`).
        control_rate: MPC update rate [Hz], ``rate`` divided by an integer; ``None``: see above.

    Returns:
        A :class:`Trajectory` with ``q, qd, qdd (K, 2)``, ``tau = u B^T (K, 2)``, ``u (K, 1)`` and ``info``
        holding the draw, solver statistics and the saturated fraction of samples.
    """
    params = cartpole_parameters(robot) if params is None else params
    dt = 1.0 / rate
    hold = _hold_samples(rate, control_rate)
    mpc = _solver_for(params, task.horizon, hold * dt, max(hold * dt, _PRED_DT), method)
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


def generate_cartpole_trajectory(robot: Any, kind: str | int, seed: int | Sequence[int] = 0, rate: float = 20.0,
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


def generate_cartpole(robot: Any, kinds: Sequence[str | int] | str | None = None, count: int = 5,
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
        from rich.progress import Progress

        with Progress(transient=True) as bar:
            task_id = bar.add_task("cartpole MPC", total=len(jobs))
            work(advance_cb(lambda: bar.advance(task_id)))
    else:
        work(advance_cb(lambda: None))
    trajs = [results[j] for j in range(len(jobs))]
    return Dataset.from_trajectories(trajs, robot, generator="cartpole_mpc", rate=float(rate), seed=int(seed),
                                     count=int(count), kinds=names, duration=duration,
                                     control_rate=None if control_rate is None else float(control_rate),
                                     task_types={str(k): v for k, v in TASK_TYPES.items()}, noise=None)
