"""Fourier excitation: limits respected, regressor condition number reported, exact labels."""

from __future__ import annotations

import math

import numpy as np
import pytest

import sysid
from sysid.data.excitation import (
    FourierCoefficients,
    fourier_series,
    generate_excitation,
    generate_excitation_trajectory,
    joint_ranges,
)
from sysid.errors import DatasetError
from sysid.robot.regression import build_base, stacked_regressor


@pytest.fixture(scope="module")
def ur5():
    return sysid.load_robot("ur5")


def _check_limits(robot, tr):
    lo, hi = robot.position_limits
    assert np.all(tr.q >= lo - 1e-12) and np.all(tr.q <= hi + 1e-12)
    vel = robot.velocity_limits
    known = vel > 0
    assert np.all(np.abs(tr.qd[:, known]) <= vel[known])
    eff = robot.effort_limits
    known = eff > 0
    assert np.all(np.abs(tr.tau[:, known]) <= eff[known])


def test_series_derivatives_are_consistent(rng):
    c = FourierCoefficients(np.array([0.1, -0.2]), rng.normal(size=(2, 4)), rng.normal(size=(2, 4)), 2 * math.pi / 5)
    t = np.linspace(0, 5, 2001)
    z, zd, zdd = fourier_series(c, t)
    np.testing.assert_allclose(np.gradient(z, t, axis=0)[5:-5], zd[5:-5], atol=1e-3)
    np.testing.assert_allclose(np.gradient(zd, t, axis=0)[5:-5], zdd[5:-5], atol=1e-3)
    zm, _, _ = fourier_series(c, np.arange(2000) * 5 / 2000)
    np.testing.assert_allclose(zm.mean(axis=0), c.q0, atol=1e-9)  # oscillates about q0 over a period


@pytest.mark.parametrize("name", ["reacher", "ur5"])
def test_limits_respected_and_labels_exact(name, reacher, ur5):
    robot = reacher if name == "reacher" else ur5
    ds = generate_excitation(robot, count=2, duration=5.0, rate=50.0, seed=1)
    assert ds.kinds == ["fourier"] and ds.n_trajectories == 2
    assert len(ds.meta["condition_numbers"]) == 2
    for tr in ds.trajectories():
        assert len(tr) == 250
        _check_limits(robot, tr)
        np.testing.assert_allclose(tr.tau, robot.inverse_dynamics(tr.q, tr.qd, tr.qdd), atol=1e-9)
        np.testing.assert_allclose(tr.u @ robot.actuation.T, tr.tau, atol=1e-9)
        assert np.isfinite(tr.info["condition_number"]) and tr.info["condition_number"] >= 1.0
        # the motion uses a good part of the allowed range on at least one limit per joint
        _, amp, vel, _ = joint_ranges(robot)
        used = np.maximum(np.ptp(tr.q, axis=0) / (2 * amp), np.abs(tr.qd).max(axis=0) / vel)
        assert np.all(used > 0.3)


def test_optimization_improves_condition_number(reacher):
    plain = generate_excitation_trajectory(reacher, seed=4, duration=5.0, rate=50.0)
    opt = generate_excitation_trajectory(reacher, seed=4, duration=5.0, rate=50.0, optimize=True, max_evals=150)
    assert np.isfinite(opt.condition_number)
    assert opt.initial_condition_number == pytest.approx(plain.condition_number)
    assert opt.condition_number <= plain.condition_number
    assert 0 < opt.evaluations <= 200
    assert opt.trajectory.info["condition_number"] == opt.condition_number
    _check_limits(reacher, opt.trajectory)


def test_base_columns_drop_unidentifiable(reacher):
    res = generate_excitation_trajectory(reacher, seed=0, duration=5.0, rate=50.0)
    W = stacked_regressor(reacher, res.trajectory.q, res.trajectory.qd, res.trajectory.qdd)
    assert W.shape == (250 * reacher.nv, 10 * reacher.nbodies)
    cols = np.sort(build_base(W).base)
    assert len(cols) == np.linalg.matrix_rank(W) < W.shape[1]
    assert np.linalg.matrix_rank(W[:, cols]) == len(cols)
    np.testing.assert_array_equal(cols, res.columns)


def test_status_reports_each_phase(reacher):
    messages = []
    res = generate_excitation_trajectory(reacher, seed=1, duration=2.0, rate=50.0, optimize=True, max_evals=5,
                                         status=messages.append)
    assert messages[0] == "scaling to the limits"
    assert messages[1] == "base columns of the 200 x 20 regressor"
    evaluations = [m for m in messages if m.startswith("optimizing: evaluation ")]
    assert len(evaluations) == res.evaluations and evaluations[0] == "optimizing: evaluation 1/5"
    assert messages[-1] == "final base columns and condition number (200 x 20)"
    shown = []
    ds = generate_excitation(reacher, count=2, duration=2.0, rate=50.0, progress=True,
                             callback=lambda done, total: shown.append((done, total)))
    assert shown == [(1, 2), (2, 2)] and ds.n_trajectories == 2


def test_seeded(reacher):
    a = generate_excitation(reacher, count=1, duration=2.0, rate=50.0, seed=3)
    b = generate_excitation(reacher, count=1, duration=2.0, rate=50.0, seed=3)
    c = generate_excitation(reacher, count=1, duration=2.0, rate=50.0, seed=4)
    np.testing.assert_array_equal(a.q, b.q)
    assert not np.allclose(a.q, c.q)


def test_bad_arguments(reacher, cartpole):
    with pytest.raises(DatasetError, match="underactuated"):
        generate_excitation(cartpole)
    for kwargs, what in [({"count": 0}, "count"), ({"duration": -1.0}, "duration"), ({"rate": 0.0}, "rate"),
                         ({"harmonics": 0}, "harmonics")]:
        with pytest.raises(DatasetError, match=what):
            generate_excitation(reacher, **kwargs)


def test_a_users_own_reacher_urdf_gets_excitation_not_characters(tmp_path):
    """The character data belong to the bundled reacher's geometry: another file of that name is another arm."""
    import shutil
    from pathlib import Path

    import sysid
    from sysid.experiments.defaults import _is_reacher, default_dataset

    bundled = sysid.load_robot("reacher")
    assert _is_reacher(bundled)
    shutil.copy(Path(bundled.urdf_path), tmp_path / "reacher.urdf")
    mine = sysid.load_robot(tmp_path / "reacher.urdf")
    assert mine.name == "reacher" and not _is_reacher(mine)
    ds = default_dataset(mine, count=1, rate=20.0, duration=2.0)
    assert ds.meta["generator"] == "fourier_excitation"
