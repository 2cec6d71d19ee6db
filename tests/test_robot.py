"""Exact dynamics of sysid.Robot: structure of H, C, g and consistency of the batched calls."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import random_states

import sysid
from sysid.errors import ShapeError

ROBOTS = ["reacher", "cartpole", "ur5", "xarm7"]  # panda: its mimic finger joint is refused


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request) -> sysid.Robot:
    return sysid.load_robot(request.param)


def test_mass_matrix_symmetric_positive_definite(robot, rng):
    q, _, _ = random_states(robot, 50, rng)
    H = robot.mass_matrix(q)
    assert H.shape == (50, robot.nv, robot.nv)
    np.testing.assert_array_equal(H, np.swapaxes(H, -1, -2))
    assert np.linalg.eigvalsh(H).min() > 0


def test_hdot_minus_2c_is_skew(robot, rng):
    q, qd, _ = random_states(robot, 20, rng)
    eps = 1e-6
    Hdot = (robot.mass_matrix(q + eps * qd) - robot.mass_matrix(q - eps * qd)) / (2 * eps)
    N = Hdot - 2 * robot.coriolis_matrix(q, qd)
    scale = np.abs(Hdot).max() + np.abs(robot.coriolis_matrix(q, qd)).max()
    assert np.abs(N + np.swapaxes(N, -1, -2)).max() < 1e-6 * scale


def test_inverse_dynamics_is_sum_of_terms(robot, rng):
    q, qd, qdd = random_states(robot, 100, rng)  # 100 > the parallel threshold
    tau = robot.inverse_dynamics(q, qd, qdd)
    terms = np.einsum("nij,nj->ni", robot.mass_matrix(q), qdd) + robot.coriolis(q, qd) + robot.gravity(q)
    np.testing.assert_allclose(tau, terms, atol=1e-9 * (1 + np.abs(tau).max()))
    np.testing.assert_allclose(robot.coriolis(q, qd), np.einsum("nij,nj->ni", robot.coriolis_matrix(q, qd), qd),
                               atol=1e-9 * (1 + np.abs(tau).max()))


def test_forward_dynamics_inverts_inverse_dynamics(robot, rng):
    for n in (5, 200):  # per-sample loop and Pinocchio's parallel path
        q, qd, qdd = random_states(robot, n, rng)
        tau = robot.inverse_dynamics(q, qd, qdd)
        np.testing.assert_allclose(robot.forward_dynamics(q, qd, tau), qdd, atol=1e-7)


def test_regressor_times_parameters_is_inverse_dynamics(robot, rng):
    q, qd, qdd = random_states(robot, 30, rng)
    Y = robot.regressor(q, qd, qdd)
    assert Y.shape == (30, robot.nv, 10 * robot.nbodies)
    np.testing.assert_allclose(Y @ robot.parameters, robot.inverse_dynamics(q, qd, qdd), atol=1e-9)


def test_energy_balance_along_integrated_trajectory(robot, rng):
    """d(T + V)/dt = qd^T tau along a trajectory integrated with forward_dynamics (RK4)."""
    q, qd, _ = random_states(robot, 1, rng)
    q, qd = q[0], 0.5 * qd[0]
    dt, steps = 1e-3, 200

    def tau_of(t):
        return 2.0 * np.sin(3 * t + np.arange(robot.nv))

    def f(t, x):
        return np.concatenate([x[robot.nv:], robot.forward_dynamics(x[:robot.nv], x[robot.nv:], tau_of(t))])

    x = np.concatenate([q, qd])
    energy, power, t = [], [], 0.0
    for _ in range(steps + 1):
        energy.append(robot.kinetic_energy(x[:robot.nv], x[robot.nv:]) + robot.potential_energy(x[:robot.nv]))
        power.append(x[robot.nv:] @ tau_of(t))
        k1 = f(t, x)
        k2 = f(t + dt / 2, x + dt / 2 * k1)
        k3 = f(t + dt / 2, x + dt / 2 * k2)
        k4 = f(t + dt, x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += dt
    energy, power = np.array(energy), np.array(power)
    work = np.concatenate([[0.0], np.cumsum((power[1:] + power[:-1]) / 2 * dt)])  # trapezoid
    scale = 1 + np.abs(energy - energy[0]).max() + np.abs(work).max()
    assert np.abs((energy - energy[0]) - work).max() < 1e-4 * scale


def test_batching_keeps_leading_dimensions(reacher, rng):
    q = rng.normal(size=(3, 4, 2))
    assert reacher.mass_matrix(q).shape == (3, 4, 2, 2)
    assert reacher.inverse_dynamics(q, q, q).shape == (3, 4, 2)
    assert reacher.gravity(q[0, 0]).shape == (2,)
    assert reacher.kinetic_energy(q, q).shape == (3, 4)
    np.testing.assert_allclose(reacher.gravity(q).reshape(-1, 2), reacher.gravity(q.reshape(-1, 2)))


@pytest.mark.parametrize("bad", [np.zeros(3), np.zeros((4, 3)), np.array([np.nan, 0.0])])
def test_bad_shapes_and_nan_are_refused(reacher, bad):
    with pytest.raises(ShapeError):
        reacher.mass_matrix(bad)


def test_mismatched_batch_dimensions_are_refused(reacher):
    with pytest.raises(ShapeError, match="leading"):
        reacher.inverse_dynamics(np.zeros((3, 2)), np.zeros((4, 2)), np.zeros((3, 2)))


def test_energy_regressor_gives_kinetic_plus_potential_energy(robot, rng):
    q, qd, _ = random_states(robot, 12, rng)
    e = robot.energy_regressor(q.reshape(3, 4, -1), qd.reshape(3, 4, -1))
    assert e.shape == (3, 4, 10 * robot.nbodies)
    np.testing.assert_allclose(e.reshape(12, -1) @ robot.parameters,
                               robot.kinetic_energy(q, qd) + robot.potential_energy(q), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", ["reacher", "double_pendulum_continuous"])
def test_integrate_and_difference_are_pinocchios_batched(name, rng):
    import pinocchio as pin

    robot = sysid.load_robot(name)
    q = np.stack([pin.randomConfiguration(robot.model, -np.ones(robot.nq), np.ones(robot.nq))
                  for _ in range(12)]).reshape(3, 4, robot.nq)
    v = rng.normal(size=(3, 4, robot.nv))
    q1 = robot.integrate(q, v)
    assert q1.shape == (3, 4, robot.nq)
    flat_q, flat_v, flat_q1 = q.reshape(12, -1), v.reshape(12, -1), q1.reshape(12, -1)
    for k in range(12):
        np.testing.assert_array_equal(flat_q1[k], pin.integrate(robot.model, flat_q[k], flat_v[k]))
    d = robot.difference(q, q1)
    for k in range(12):
        np.testing.assert_array_equal(d.reshape(12, -1)[k], pin.difference(robot.model, flat_q[k], flat_q1[k]))
    np.testing.assert_allclose(d, v if robot.nq == robot.nv else np.angle(np.exp(1j * v)), atol=1e-12)
    # broadcasting: one configuration moved by many displacements, and back
    np.testing.assert_allclose(robot.integrate(q[0, 0], v), robot.integrate(np.broadcast_to(q[0, 0], q.shape), v))
    assert robot.difference(q[0, 0], q1).shape == (3, 4, robot.nv)
    with np.errstate(invalid="ignore"):  # a diverged state propagates instead of raising
        assert np.isnan(robot.integrate(q[0, 0], np.full(robot.nv, np.nan))).any()
    with pytest.raises(ShapeError):
        robot.integrate(q, v[..., :1])
    with pytest.raises(ShapeError, match="leading"):
        robot.difference(q[:2], q1)


@pytest.mark.parametrize("name", ["cartpole", "double_pendulum_continuous"])
def test_rk4_step_is_exact_for_constant_acceleration_on_the_manifold(name, rng):
    robot = sysid.load_robot(name)
    q = robot.integrate(robot.neutral(), rng.normal(size=(5, robot.nv)))
    qd, a, h = rng.normal(size=(5, robot.nv)), rng.normal(size=(5, robot.nv)), 0.05
    q1, qd1 = robot.rk4_step(q, qd, lambda q_, qd_: a, h)  # RK4 integrates a quadratic motion exactly
    np.testing.assert_allclose(robot.difference(q, q1), h * qd + 0.5 * h**2 * a, atol=1e-14)
    np.testing.assert_allclose(qd1, qd + h * a, atol=1e-14)
    if robot.nq != robot.nv:  # continuous joints stay on their circle
        np.testing.assert_allclose(np.linalg.norm(q1.reshape(5, -1, 2), axis=-1), 1.0, atol=1e-14)
    # a real step: the energy of a free motion is kept to O(h^5) per step
    q2, qd2 = q, 0.3 * qd
    e0 = robot.kinetic_energy(q2, qd2) + robot.potential_energy(q2)
    for _ in range(20):
        q2, qd2 = robot.rk4_step(q2, qd2, lambda x, y: robot.forward_dynamics(x, y, np.zeros_like(y)), 1e-3)
    np.testing.assert_allclose(robot.kinetic_energy(q2, qd2) + robot.potential_energy(q2), e0, rtol=1e-9, atol=1e-9)


def test_public_checks_name_the_problem(reacher):
    np.testing.assert_array_equal(reacher.check_positions([[0.1, 0.2]]), [[0.1, 0.2]])
    with pytest.raises(ShapeError, match=r"q must have shape \(\.\.\., 2\)"):
        reacher.check_positions(np.zeros(3))
    with pytest.raises(ShapeError, match="qd contains NaN"):
        reacher.check_velocities(np.array([0.0, np.nan]))


def test_reacher_reproduces_reference_data(reacher, reference_data):
    data = np.load(reference_data / "delan_characters.npz", allow_pickle=False)
    for c in data["labels"]:
        q, qd, qdd = data[f"{c}/qp"], data[f"{c}/qv"], data[f"{c}/qa"]
        assert np.abs(reacher.inverse_dynamics(q, qd, qdd) - data[f"{c}/tau"]).max() <= 1e-8
        assert np.abs(reacher.mass_matrix(q) - data[f"{c}/mass_matrix"]).max() <= 1e-8
        assert np.abs(reacher.coriolis(q, qd) - data[f"{c}/c"]).max() <= 1e-8
        assert np.abs(reacher.gravity(q) - data[f"{c}/g"]).max() <= 1e-8


def test_cartpole_matches_textbook_equations(cartpole, rng):
    M, m, lc, L, g0 = 1.0, 0.2, 0.5, 1.0, 9.81
    inertia = m * L**2 / 12
    q = rng.uniform(-4, 4, size=(40, 2))
    qd = rng.normal(size=(40, 2))
    F = rng.normal(size=40) * 10
    th, thd = q[:, 1], qd[:, 1]
    H = np.empty((40, 2, 2))
    coupling = m * lc * np.cos(th)
    H[:, 0, 0], H[:, 0, 1], H[:, 1, 0], H[:, 1, 1] = M + m, coupling, coupling, inertia + m * lc**2
    rhs = np.stack([F + m * lc * np.sin(th) * thd**2, m * g0 * lc * np.sin(th)], axis=-1)
    qdd_textbook = np.linalg.solve(H, rhs[..., None])[..., 0]
    np.testing.assert_allclose(cartpole.mass_matrix(q), H, atol=1e-12)
    np.testing.assert_allclose(cartpole.forward_dynamics(q, qd, F[:, None] @ cartpole.actuation.T), qdd_textbook,
                               atol=1e-10)
    # theta = 0 is upright: an unstable equilibrium, falling away from it (g pushes theta further)
    assert cartpole.gravity(np.array([0.0, 0.1]))[1] < 0
    np.testing.assert_allclose(cartpole.frame_position(np.array([0.3, 0.0]), "tip"), [0.3, 0.0, 1.0], atol=1e-12)


def test_robot_pickles_after_parallel_calls(cartpole, rng):
    import pickle

    q, qd, qdd = random_states(cartpole, 200, rng)  # builds the thread pool, which cannot be pickled
    tau = cartpole.inverse_dynamics(q, qd, qdd)
    clone = pickle.loads(pickle.dumps(cartpole))
    np.testing.assert_array_equal(clone.inverse_dynamics(q, qd, qdd), tau)


def test_bounded_position_limits_replace_only_the_unbounded():
    robot = sysid.load_robot("cartpole")                       # cart +-3 m, pole +-10 rad: both kept
    lo, hi = robot.position_limits
    blo, bhi = robot.bounded_position_limits((-7.0, 7.0))
    for i in range(robot.nq):
        bounded = np.isfinite(lo[i]) and abs(lo[i]) < 1e6
        assert blo[i] == (lo[i] if bounded else -7.0)
        bounded = np.isfinite(hi[i]) and abs(hi[i]) < 1e6
        assert bhi[i] == (hi[i] if bounded else 7.0)
    tight_lo, _ = robot.bounded_position_limits((np.zeros(robot.nq), np.ones(robot.nq)), big=1.0)
    assert np.all(tight_lo == 0.0)                                # |limit| >= big: every one replaced


def test_actuator_inputs_solve_B_u_equals_tau(cartpole, rng):
    """``u = B^+ tau``: exact for forces the actuators can produce, the passive rows dropped."""
    u = rng.normal(size=(4, 3, cartpole.nu))
    tau = u @ cartpole.actuation.T
    np.testing.assert_allclose(cartpole.actuator_inputs(tau), u, atol=1e-14)
    assert cartpole.actuator_inputs(tau[0, 0]).shape == (cartpole.nu,)


def test_batched_dynamics_keep_torchs_thread_count():
    """Pinocchio's parallel RNEA/ABA set the process's OpenMP threads; torch's own setting must survive them."""
    import torch

    robot = sysid.load_robot("ur5")
    q = np.zeros((256, robot.nq))
    previous = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        robot.forward_dynamics(q, q, q)
        robot.inverse_dynamics(q, q, q)
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(previous)
