"""The cartpole's model predictive controller: the CasADi model, the NLP, its solver cache, one solve.

The controller's model is a CasADi expression of the cartpole's Euler-Lagrange equations built from the
robot's own inertial parameters (:func:`cartpole_parameters`, :func:`build_cartpole_dynamics`)::

    H(q) qdd + b(q, qd) = B u,    H = d^2 T / d qd^2,    b = (d/dq dT/dqd) qd - dT/dq + dV/dq

with ``T`` the kinetic and ``V`` the gravitational potential energy of cart and pole. Each MPC step solves a
multiple-shooting NLP (RK4 over the controller's model, :func:`build_mpc_solver`) compiled once per
horizon and step sizes (:func:`solver_for` keeps them) and reused through its parameter vector,
warm-started from the previous solution (:func:`solve_mpc`). Ctrl-C during a solve raises
``KeyboardInterrupt`` (CasADi alone would report a failed solve and go on).

The tasks, the closed loop and the data set are :mod:`sysid.data.cartpole`'s.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import casadi as ca
import numpy as np

from sysid.errors import DatasetError

if TYPE_CHECKING:
    from sysid.robot import Robot

__all__ = ["CartpoleParameters", "MpcSolver", "MpcCost", "WarmStart", "cartpole_parameters",
           "build_cartpole_dynamics", "build_mpc_solver", "solver_for", "solve_mpc"]


# ---------------------------------------------------------------------------------------------- the controller's model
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


def cartpole_parameters(robot: Robot) -> CartpoleParameters:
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


def solver_for(params: CartpoleParameters, N: int, h0: float, h: float, method: str = "ipopt") -> MpcSolver:
    """Compiled solvers, cached per (model parameters, horizon, step sizes, method)."""
    key = (params, int(N), round(h0, 12), round(h, 12), method)
    if key not in _SOLVERS:
        _SOLVERS[key] = build_mpc_solver(build_cartpole_dynamics(params), N, h0, h, method=method)
    return _SOLVERS[key]


# ---------------------------------------------------------------------------------------------- one step
@dataclass
class WarmStart:
    """A previous solution to start the next solve from: primal ``w`` and multipliers ``lam_x``, ``lam_g``."""

    w: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray


class MpcCost(Protocol):
    """What :func:`solve_mpc` reads of a task (e.g. :class:`sysid.data.cartpole.TaskDraw`)."""

    s_ref: Sequence[float]
    Q: Sequence[float]
    Q_N: Sequence[float]
    R: float
    alpha: float


class _SigintWatch:
    """Hold a Ctrl-C (SIGINT) that arrives while CasADi runs until the solve has returned.

    CasADi turns the ``KeyboardInterrupt`` its signal check would raise into a failed solve (Ipopt's status
    ``NonIpopt_Exception_Thrown``, a printed ``KeyboardInterruptException`` warning) and returns, and the run
    would go on. While this context is active (main thread only), SIGINT only sets a flag; :meth:`check`, after
    the solve (a few milliseconds later), hands it to the previous handler, by default raising
    ``KeyboardInterrupt``.
    """

    def __enter__(self) -> _SigintWatch:
        self.hit, self._previous = False, None
        if threading.current_thread() is threading.main_thread():
            previous = signal.getsignal(signal.SIGINT)
            if callable(previous):
                def handler(signum: int, frame: Any) -> None:
                    self.hit = True

                self._previous = previous
                signal.signal(signal.SIGINT, handler)
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)

    def check(self) -> None:
        if self.hit and self._previous is not None:
            self._previous(signal.SIGINT, None)


def solve_mpc(mpc: MpcSolver, s: np.ndarray, task: MpcCost, lbw: np.ndarray, ubw: np.ndarray,
              warm: WarmStart | None) -> tuple[float, WarmStart | None, bool]:
    """Solve one MPC step from state ``s`` and return the first input.

    Args:
        mpc: the compiled problem (:func:`build_mpc_solver`).
        s: current state ``(4,)``.
        task: weights and reference.
        lbw: lower bounds on the decision vector ``(n_w,)``.
        ubw: upper bounds on the decision vector ``(n_w,)``.
        warm: the previous step's solution (shifted by one interval when all intervals are equal) or ``None``.

    Returns:
        ``(u_0 [N], warm start for the next step, solver success flag)``.

    Raises:
        KeyboardInterrupt: Ctrl-C during the solve (which CasADi would otherwise swallow).
    """
    p = np.concatenate([s, task.s_ref, task.Q, task.Q_N, [task.R, task.alpha]])
    if warm is None:
        w0 = np.zeros(mpc.n_w)
        w0[mpc.i_s] = s
        args = {"x0": w0}
    else:
        args = {"x0": warm.w, "lam_x0": warm.lam_x, "lam_g0": warm.lam_g}
    with _SigintWatch() as watch:   # the solve and the conversions of its results (CasADi's DM.__array__, where
        sol = mpc.solver(p=p, lbx=lbw, ubx=ubw, lbg=0.0, ubg=0.0, **args)     # a Ctrl-C becomes a SystemError)
        ok = bool(mpc.solver.stats()["success"])
        w = np.asarray(sol["x"]).ravel()
        lam_x, lam_g = np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel()
    watch.check()
    if not np.all(np.isfinite(w)):
        return 0.0, None, False
    u0 = float(w[mpc.i_u[0]])
    if mpc.h0 == mpc.h:  # shift by one interval
        w = np.concatenate([w[5:], w[-5:]])
        lam_x = np.concatenate([lam_x[5:], lam_x[-5:]])
        lam_g = np.concatenate([lam_g[:4], lam_g[8:], lam_g[-4:]])
    return u0, WarmStart(w, lam_x, lam_g), ok
