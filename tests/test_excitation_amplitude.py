"""Fourier excitation within a working range: ``amplitude`` (fraction of each half-range) about a ``center``."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import sysid
from sysid.data import Dataset
from sysid.data.excitation import generate_excitation, generate_excitation_trajectory, joint_ranges, working_range
from sysid.errors import DatasetError

MARGIN = 0.05  # the generator's kept-free fraction of each limit


@pytest.fixture(scope="module")
def ur5():
    return sysid.load_robot("ur5")


@pytest.fixture(scope="module")
def panda():
    return sysid.load_robot("panda")


# Values written by the generator before the working range existed (ur5, count=2, duration=2, rate=50, seed=3):
# the default motion must not change.
_UR5_Q7 = [0.326919757640679, -0.2070296789506218, -0.38862784612673945, -0.16122196777865633,
           0.39219935296235875, 0.7225741087413917]
_UR5_TAU13 = [-12.672570467831703, 34.98370032749872, 20.275733726112822, 3.6367109356694547,
              -3.974084264422534, 0.17582827644066684]


def test_default_unchanged(ur5):
    ds = generate_excitation(ur5, count=2, duration=2.0, rate=50.0, seed=3)
    np.testing.assert_allclose(ds.q[7], _UR5_Q7, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(ds.tau[13], _UR5_TAU13, rtol=1e-12, atol=1e-12)
    for opts in ({"amplitude": None, "center": None}, {"amplitude": 1.0}, {"amplitude": 1, "center": "mid"}):
        other = generate_excitation(ur5, count=2, duration=2.0, rate=50.0, seed=3, **opts)
        for k in ("q", "qd", "qdd", "tau", "u"):
            assert np.array_equal(getattr(other, k), getattr(ds, k)), (opts, k)
    assert "amplitude" not in next(ds.trajectories()).info
    assert "amplitude" not in ds.meta and "center" not in ds.meta


@pytest.mark.parametrize("name", ["ur5", "panda"])
@pytest.mark.parametrize("amplitude", [0.25, 0.5])
def test_within_working_range_and_labels_exact(name, amplitude, ur5, panda):
    robot = ur5 if name == "ur5" else panda
    mid, half, vel, eff = joint_ranges(robot)
    ds = generate_excitation(robot, count=2, duration=5.0, rate=50.0, seed=0, amplitude=amplitude)
    full = generate_excitation(robot, count=2, duration=5.0, rate=50.0, seed=0)
    assert ds.meta["amplitude"] == amplitude and ds.meta["center"] == pytest.approx(mid.tolist())
    lo, hi = robot.position_limits
    for tr in ds.trajectories():
        dev = np.max(np.abs(tr.q - mid), axis=0)
        assert np.all(dev <= amplitude * half)
        assert np.all(dev >= 0.2 * amplitude * half)  # the motion uses its working range
        assert np.all(tr.q >= lo - 1e-12) and np.all(tr.q <= hi + 1e-12)
        assert np.all(np.abs(tr.qd) <= vel) and np.all(np.abs(tr.tau) <= eff)
        np.testing.assert_allclose(tr.tau, robot.inverse_dynamics(tr.q, tr.qd, tr.qdd), atol=1e-9)
        np.testing.assert_allclose(tr.u @ robot.actuation.T, tr.tau, atol=1e-9)
        assert tr.info["amplitude"] == amplitude and tr.info["center"] == pytest.approx(mid.tolist())
        assert np.isfinite(tr.info["condition_number"])
    # never wider than the full motion (which may be held by the velocity limits on short trajectories)
    assert np.all(np.ptp(ds.q, axis=0) <= np.ptp(full.q, axis=0) + 1e-12)
    assert np.any(np.ptp(ds.q, axis=0) < 0.9 * np.ptp(full.q, axis=0))


def test_center_posture(panda):
    mid, half, _, _ = joint_ranges(panda)
    center = mid + 0.5 * half * np.array([1, -1, 0.5, 0.2, -0.3, 0.1, 0.0])
    tr = generate_excitation_trajectory(panda, seed=2, duration=5.0, rate=50.0, amplitude=0.3, center=center).trajectory
    c, e = working_range(panda, 0.3, center)
    np.testing.assert_array_equal(c, center)
    np.testing.assert_allclose(e, np.minimum(0.3 * half, half - np.abs(center - mid)))
    np.testing.assert_allclose(tr.q.mean(axis=0), center, atol=1e-9)  # oscillates about the centre over a period
    assert np.all(np.max(np.abs(tr.q - center), axis=0) <= (1 - MARGIN) * e + 1e-12)
    np.testing.assert_allclose(tr.tau, panda.inverse_dynamics(tr.q, tr.qd, tr.qdd), atol=1e-9)
    # a centre near a limit: the excursion is what the limit leaves, not alpha * h
    near = mid.copy()
    near[3] = mid[3] + 0.9 * half[3]
    tr2 = generate_excitation_trajectory(panda, seed=2, duration=5.0, rate=50.0, amplitude=0.5, center=near).trajectory
    lo, hi = panda.position_limits
    assert tr2.q[:, 3].max() <= hi[3] and np.max(np.abs(tr2.q[:, 3] - near[3])) <= 0.1 * half[3] + 1e-12


def test_center_without_amplitude_uses_the_room_left(ur5):
    mid, half, _, _ = joint_ranges(ur5)
    center = mid + 0.5 * half
    tr = generate_excitation_trajectory(ur5, seed=0, duration=5.0, rate=50.0, center=center).trajectory
    lo, hi = ur5.position_limits
    assert np.all(np.max(np.abs(tr.q - center), axis=0) <= (1 - MARGIN) * 0.5 * half + 1e-12)
    assert np.all(tr.q >= lo) and np.all(tr.q <= hi)


def test_optimized_stays_in_range(reacher):
    mid, half, _, _ = joint_ranges(reacher)
    res = generate_excitation_trajectory(reacher, seed=0, duration=4.0, rate=50.0, optimize=True, max_evals=30,
                                         amplitude=0.3)
    assert res.evaluations > 0
    assert np.all(np.max(np.abs(res.trajectory.q - mid), axis=0) <= 0.3 * half)


@pytest.mark.parametrize("amplitude", [0.0, -0.1, 1.5, float("nan"), float("inf"), "big", True])
def test_bad_amplitude(ur5, amplitude):
    with pytest.raises(DatasetError, match="amplitude") as e:
        generate_excitation(ur5, count=1, duration=1.0, rate=20.0, amplitude=amplitude)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("center", [[0.0] * 5, [[0.0] * 6], [0.0, 0.0, 0.0, 0.0, 0.0, float("nan")],
                                    [0.0, 0.0, 4.0, 0.0, 0.0, 0.0], [0.0, 0.0, np.pi, 0.0, 0.0, 0.0],
                                    "neutral", ["a"] * 6])
def test_bad_center(ur5, center):
    with pytest.raises(DatasetError, match="center") as e:
        generate_excitation(ur5, count=1, duration=1.0, rate=20.0, amplitude=0.5, center=center)
    assert "\n" not in str(e.value)


def test_bad_center_fails_before_work(ur5):
    with pytest.raises(DatasetError, match="not strictly inside"):
        generate_excitation(ur5, count=50, duration=100.0, rate=1000.0, center=[0, 0, -3.2, 0, 0, 0])


def _cli(*args: str, cwd) -> subprocess.CompletedProcess:
    env = {"PATH": "/usr/bin:/bin", "HOME": str(Path.home()), "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "sysid.cli", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=600, env=env)


def _one_line_error(r: subprocess.CompletedProcess, word: str) -> None:
    assert r.returncode == 1, r.stdout + r.stderr
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:") and word in lines[0], r.stderr
    assert "Traceback" not in r.stderr + r.stdout


def test_cli_generate_amplitude(tmp_path, ur5):
    out = tmp_path / "wr.parquet"
    r = _cli("generate", "ur5", "--out", str(out), "--count", "1", "--rate", "20", "--amplitude", "0.3", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    ds = Dataset.load(out)
    mid, half, _, _ = joint_ranges(ur5)
    assert np.all(np.max(np.abs(ds.q - mid), axis=0) <= 0.3 * half)
    _refused(tmp_path, "amplitude", ("0", "1.5", "nan"), "0.5")


def _refused(tmp_path, option: str, bad: tuple[str, ...], good: str) -> None:
    """``--option``: each ``bad`` value on the UR5, a ``good`` one on the cartpole: one line, nothing written.

    The cartpole gets MPC data, not Fourier excitation, so the option does not apply to it.
    """
    for value in bad:
        r = _cli("generate", "ur5", "--out", str(tmp_path / "bad.parquet"), "--count", "1", f"--{option}", value,
                 cwd=tmp_path)
        _one_line_error(r, option)
        assert not (tmp_path / "bad.parquet").exists()
    r = _cli("generate", "cartpole", "--out", str(tmp_path / "cp.parquet"), "--count", "1", f"--{option}", good,
             cwd=tmp_path)
    _one_line_error(r, option)
    assert not (tmp_path / "cp.parquet").exists()


def test_cli_generate_duration(tmp_path, ur5):
    """``--duration``: the period of each Fourier trajectory; faster motion in the same range at a shorter one."""
    files = {}
    for period in ("5", "20"):
        files[period] = tmp_path / f"d{period}.parquet"
        r = _cli("generate", "ur5", "--out", str(files[period]), "--count", "2", "--rate", "10", "--amplitude", "0.25",
                 "--duration", period, cwd=tmp_path)
        assert r.returncode == 0, r.stderr
    short, long_ = Dataset.load(files["5"]), Dataset.load(files["20"])
    assert len(short) == 2 * 50 and len(long_) == 2 * 200
    # the same working range, a quarter of the period: about four times the speed (below the velocity limits)
    assert np.sqrt(np.mean(short.qd ** 2)) > 3.0 * np.sqrt(np.mean(long_.qd ** 2))
    _refused(tmp_path, "duration", ("0", "-1", "nan"), "5")
