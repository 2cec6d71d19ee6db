"""Sensor noise: really added, derivatives re-estimated (close to clean, not equal), settings recorded."""

from __future__ import annotations

import numpy as np
import pytest

from sysid.data.cartpole import generate_cartpole
from sysid.data.excitation import generate_excitation
from sysid.data.noise import add_noise
from sysid.data.signals import estimate_derivatives
from sysid.errors import DatasetError


@pytest.fixture(scope="module")
def smooth(reacher):
    return generate_excitation(reacher, count=2, duration=6.0, rate=100.0, harmonics=3, seed=0)


def _rel_rms(a, b):
    return np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b ** 2))


def test_noise_added_and_derivatives_reestimated(smooth, reacher):
    noisy = add_noise(smooth, reacher, q_std=1e-4, tau_std=0.05, seed=1, cutoff_hz=4.0)
    assert noisy.n_trajectories == smooth.n_trajectories and noisy.kinds == smooth.kinds
    np.testing.assert_array_equal(noisy.t, smooth.t)
    dq, dtau = noisy.q - smooth.q, noisy.tau - smooth.tau
    assert np.std(dq) == pytest.approx(1e-4, rel=0.1)
    assert np.std(dtau) == pytest.approx(0.05, rel=0.1)
    np.testing.assert_allclose(noisy.tau, noisy.u @ reacher.actuation.T, atol=1e-12)
    # re-estimated, not copied: close to the clean values but not equal
    assert 0 < _rel_rms(noisy.qd, smooth.qd) < 0.01
    assert 0 < _rel_rms(noisy.qdd, smooth.qdd) < 0.05
    assert not np.allclose(noisy.qd, smooth.qd, rtol=0, atol=1e-6)


def test_settings_recorded_and_seeded(smooth, reacher):
    a = add_noise(smooth, reacher, q_std=2e-4, tau_std=0.1, seed=5, cutoff_hz=8.0)
    b = add_noise(smooth, reacher, q_std=2e-4, tau_std=0.1, seed=5, cutoff_hz=8.0)
    c = add_noise(smooth, reacher, q_std=2e-4, tau_std=0.1, seed=6, cutoff_hz=8.0)
    noise = a.meta["noise"]
    assert noise["q_std"] == [2e-4, 2e-4] and noise["tau_std"] == [0.1, 0.1]
    assert noise["seed"] == 5 and noise["cutoff_hz"] == 8.0 and noise["filter"]
    assert a.meta["generator"] == smooth.meta["generator"] and a.meta["info"] == smooth.meta["info"]
    np.testing.assert_array_equal(a.q, b.q)
    assert not np.allclose(a.q, c.q)
    assert smooth.meta.get("noise") is None


def test_zero_noise_still_estimates_derivatives(smooth, reacher):
    clean = add_noise(smooth, reacher, q_std=0.0, tau_std=0.0, cutoff_hz=10.0)
    np.testing.assert_array_equal(clean.q, smooth.q)
    assert _rel_rms(clean.qd, smooth.qd) < 1e-2


def test_passive_joint_force_stays_zero(cartpole):
    ds = generate_cartpole(cartpole, kinds=["move_pos"], count=1, duration=4.0, seed=0)
    noisy = add_noise(ds, cartpole, q_std=1e-3, tau_std=0.2, cutoff_hz=3.0)
    np.testing.assert_array_equal(noisy.tau[:, 1], 0.0)
    assert np.std(noisy.u - ds.u) == pytest.approx(0.2, rel=0.3)


def test_filter_and_bad_settings(smooth, reacher, cartpole):
    t = np.arange(500) / 100.0
    z = np.sin(2 * np.pi * 0.5 * t)[:, None]
    zf, zd, zdd = estimate_derivatives(z, 100.0, 5.0)
    w = 2 * np.pi * 0.5
    np.testing.assert_allclose(zd[10:-10, 0], w * np.cos(w * t[10:-10]), atol=2e-3)
    np.testing.assert_allclose(zdd[10:-10, 0], -w ** 2 * np.sin(w * t[10:-10]), atol=2e-2)
    with pytest.raises(DatasetError, match="Nyquist"):
        add_noise(smooth, reacher, cutoff_hz=60.0)
    with pytest.raises(DatasetError, match="q_std"):
        add_noise(smooth, reacher, q_std=-1.0)
    with pytest.raises(DatasetError, match="not for"):
        add_noise(smooth, cartpole)
    noisy = add_noise(smooth, reacher, cutoff_hz=5.0)
    with pytest.raises(DatasetError, match="already noisy"):
        add_noise(noisy, reacher)


def test_the_default_cutoff_is_read_from_the_noisy_positions(reacher):
    """Without cutoff_hz the importer's automatic cutoff is used.

    At 1 kHz a fifth of the rate (200 Hz) lets the noise's second difference bury qdd; the automatic one does not.
    """
    from sysid.data.cutoff import auto_cutoff

    fast = generate_excitation(reacher, count=1, duration=4.0, rate=1000.0, harmonics=3, seed=0)
    auto = add_noise(fast, reacher, q_std=1e-3, tau_std=0.05, seed=2)
    fifth = add_noise(fast, reacher, q_std=1e-3, tau_std=0.05, seed=2, cutoff_hz=200.0)
    fc = auto.meta["noise"]["cutoff_hz"]
    assert auto.meta["noise"]["cutoff"].startswith("automatic") and fifth.meta["noise"]["cutoff"] == "given"
    assert fc == auto_cutoff(auto.q, 1000.0)[0] and fc < 50.0
    assert _rel_rms(auto.qdd, fast.qdd) < 0.1 < 1.0 < _rel_rms(fifth.qdd, fast.qdd)
