"""Cartpole MPC data: goals reached, exact labels, force limits, saturation, distinct task regions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sysid.data.cartpole import (
    TASK_NUMBERS,
    TASK_TYPES,
    TaskDraw,
    check_goal,
    draw_task,
    generate_cartpole,
    generate_cartpole_trajectory,
    run_cartpole_mpc,
)
from sysid.data.cartpole_mpc import build_cartpole_dynamics, cartpole_parameters
from sysid.errors import DatasetError

SEEDS = (0, 1)
DURATION = 4.0


@pytest.fixture(scope="module")
def data(cartpole):
    """2 seeds x 4 types at 20 Hz, 4 s each (the goal check is part of generation)."""
    return {seed: generate_cartpole(cartpole, count=1, seed=seed, duration=DURATION) for seed in SEEDS}


def _trajs(data):
    for ds in data.values():
        yield from ds.trajectories()


def _model_qdd(f, q, qd, u):
    return np.array([np.asarray(f(np.concatenate([a, b]), c)).ravel()[2:] for a, b, c in zip(q, qd, u)])


def test_task_type_mapping():
    assert TASK_TYPES == {1: "move_pos", 2: "swingup", 3: "revolution", 4: "move_neg"}
    assert all(TASK_TYPES[n] == k for k, n in TASK_NUMBERS.items())


def test_controller_model_matches_forward_dynamics(cartpole, rng):
    f = build_cartpole_dynamics(cartpole_parameters(cartpole))
    q = rng.uniform([-3, -10], [3, 10], size=(200, 2))
    qd = rng.normal(size=(200, 2)) * [3.0, 8.0]
    u = rng.uniform(-20, 20, size=(200, 1))
    ref = cartpole.forward_dynamics(q, qd, u @ cartpole.actuation.T)
    np.testing.assert_allclose(_model_qdd(f, q, qd, u), ref, rtol=0, atol=1e-9)


def test_controller_model_reads_the_robots_parameters(cartpole, rng):
    p = np.array(cartpole.parameters)
    p[:10] *= 2.0   # heavier cart
    p[10:] *= 1.5   # heavier pole, same centre of mass
    heavy = cartpole.with_parameters(p)
    params = cartpole_parameters(heavy)
    assert params.M == pytest.approx(2.0) and params.m == pytest.approx(0.3) and params.l_c == pytest.approx(0.5)
    f = build_cartpole_dynamics(params)
    q, qd, u = rng.normal(size=(20, 2)), rng.normal(size=(20, 2)), rng.normal(size=(20, 1)) * 5
    np.testing.assert_allclose(_model_qdd(f, q, qd, u), heavy.forward_dynamics(q, qd, u @ heavy.actuation.T),
                               atol=1e-9)
    assert not np.allclose(_model_qdd(f, q, qd, u), cartpole.forward_dynamics(q, qd, u @ cartpole.actuation.T))


def test_every_type_reaches_its_goal(data):
    seen = {}
    for tr in _trajs(data):
        task = TaskDraw(**tr.info["task"])
        ok, err = check_goal(tr, task)
        assert ok, (tr.kind, err)
        assert tr.info["type"] == TASK_NUMBERS[tr.kind]
        assert "attempt" in tr.info and tr.info["task"]["seed"]
        seen[tr.kind] = seen.get(tr.kind, 0) + 1
    assert seen == {k: len(SEEDS) for k in TASK_TYPES.values()}


def test_labels_are_exact(data, cartpole):
    B = cartpole.actuation
    for tr in _trajs(data):
        np.testing.assert_array_equal(tr.tau[:, 1], 0.0)  # the pole is passive
        np.testing.assert_allclose(tr.tau, tr.u @ B.T, rtol=0, atol=1e-12)
        np.testing.assert_allclose(tr.qdd, cartpole.forward_dynamics(tr.q, tr.qd, tr.tau), rtol=0, atol=1e-9)
        np.testing.assert_allclose(np.diff(tr.t), 1 / 20.0)


def test_force_within_limit_and_saturation_present(data, cartpole):
    saturated = []
    for tr in _trajs(data):
        u_max = tr.info["task"]["u_max"]
        assert u_max <= cartpole.effort_limits[0] + 1e-12
        assert np.all(np.abs(tr.u) <= u_max + 1e-12)
        flat = np.abs(tr.u[:, 0]) >= u_max * (1 - 1e-6)
        assert tr.info["saturated_fraction"] == pytest.approx(flat.mean())
        saturated.append(flat.mean())
    assert max(saturated) > 0.1          # flat regions exist ...
    assert min(saturated) < max(saturated)  # ... in part of the data


def test_types_visit_different_regions(data):
    theta = {k: [] for k in TASK_TYPES.values()}
    for tr in _trajs(data):
        theta[tr.kind].append(tr.q[:, 1])
        target = tr.info["task"]["x_target"]
        if tr.kind in ("move_pos", "move_neg"):
            assert 1.0 <= abs(target) <= 2.0 and np.sign(target) == (1 if tr.kind == "move_pos" else -1)
            assert abs(tr.q[-1, 0] - target) < 0.1
    for kind in ("move_pos", "move_neg"):
        assert all(np.max(np.abs(th)) < 1.0 for th in theta[kind])  # stays near upright
    for th in theta["swingup"]:
        assert abs(math.remainder(th[0], 2 * math.pi)) == pytest.approx(math.pi)  # starts hanging
        assert abs(math.remainder(th[-1], 2 * math.pi)) < 0.05
    for th in theta["revolution"]:
        assert th[0] == 0.0 and abs(abs(th[-1]) - 2 * math.pi) < 0.1
        assert np.ptp(th) > 2 * math.pi - 0.1  # passed through hanging on the way round


def test_variety_within_a_type(data):
    draws = [tr.info["task"] for tr in _trajs(data) if tr.kind == "move_pos"]
    assert draws[0]["x_target"] != draws[1]["x_target"] and draws[0]["Q"] != draws[1]["Q"]


def test_200_hz_reaches_goal_with_exact_labels(cartpole):
    tr = generate_cartpole_trajectory(cartpole, "move_pos", seed=0, rate=200.0, duration=4.0)
    task = TaskDraw(**tr.info["task"])
    assert check_goal(tr, task)[0]
    assert len(tr) == 801 and tr.info["control_rate"] == 50.0
    np.testing.assert_allclose(np.diff(tr.t), 1 / 200.0)
    np.testing.assert_array_equal(tr.tau[:, 1], 0.0)
    np.testing.assert_allclose(tr.qdd, cartpole.forward_dynamics(tr.q, tr.qd, tr.tau), atol=1e-9)
    assert np.all(np.abs(tr.u) <= task.u_max + 1e-12)
    held = tr.u[: 800, 0].reshape(-1, 4)  # zero-order hold over the 4 samples of a 50 Hz control period
    np.testing.assert_array_equal(held, held[:, :1].repeat(4, axis=1))


def test_every_sample_control_at_200_hz_labels(cartpole):
    task = draw_task("move_pos", np.random.default_rng(3), rate=200.0, duration=1.0)
    tr = run_cartpole_mpc(cartpole, task, rate=200.0, control_rate=200.0)
    assert tr.info["control_rate"] == 200.0 and len(tr) == 201
    np.testing.assert_allclose(tr.qdd, cartpole.forward_dynamics(tr.q, tr.qd, tr.tau), atol=1e-9)
    assert np.all(np.abs(tr.u) <= task.u_max + 1e-12)


def test_bad_arguments(cartpole, reacher):
    with pytest.raises(DatasetError, match="unknown cartpole task"):
        generate_cartpole(cartpole, kinds=["jump"])
    with pytest.raises(DatasetError, match="unknown cartpole task type"):
        generate_cartpole_trajectory(cartpole, 7)
    with pytest.raises(DatasetError, match="count"):
        generate_cartpole(cartpole, count=0)
    with pytest.raises(DatasetError, match="rate"):
        generate_cartpole(cartpole, rate=-1.0)
    with pytest.raises(DatasetError, match="duration"):
        generate_cartpole(cartpole, duration=0.1)
    with pytest.raises(DatasetError, match="not a cartpole"):
        generate_cartpole(reacher)
    with pytest.raises(DatasetError, match="integer multiple"):
        generate_cartpole(cartpole, rate=20.0, control_rate=15.0)
    with pytest.raises(DatasetError, match="workers"):
        generate_cartpole(cartpole, workers=0)


def test_ctrl_c_in_a_casadi_solve_raises_keyboard_interrupt(cartpole):
    """Issue 14, case 4: a SIGINT that reaches CasADi mid-solve stops the generation instead of being swallowed."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signals are delivered to the main thread only")
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer = threading.Timer(1.0, lambda: signal.raise_signal(signal.SIGINT))
    try:
        timer.start()
        with pytest.raises(KeyboardInterrupt):
            generate_cartpole(cartpole, kinds=["swingup"], count=20, seed=0)
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
