"""Measured signals: uniform resampling, the automatic cutoff, parallel filtering, decimation, rest."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sysid.data import SignalOptions
from sysid.data.signals import (
    auto_cutoff,
    estimate_derivatives,
    lowpass,
    process_signals,
    resample_uniform,
    rest_segments,
)
from sysid.errors import DatasetError


def jittery_stamps(n: int = 3000, seed: int = 0) -> np.ndarray:
    """A "1 kHz" log: steps of 0.7-8.8 ms, most near 1 ms."""
    rng = np.random.default_rng(seed)
    steps = np.where(rng.random(n - 1) < 0.95, rng.uniform(0.7e-3, 1.3e-3, n - 1), rng.uniform(1.3e-3, 8.8e-3, n - 1))
    return np.concatenate([[0.0], np.cumsum(steps)])


def multisine(t: np.ndarray, freqs=(0.5, 1.5), amps=(1.0, 0.3)) -> np.ndarray:
    return sum(a * np.sin(2 * np.pi * f * t + f) for f, a in zip(freqs, amps))


# ---------------------------------------------------------------------------------------------- time
def test_resampling_exact_for_polynomials_on_jittery_stamps():
    t = jittery_stamps()
    lin, cub = 2.0 + 3.0 * t, 1.0 - t + 0.5 * t ** 2 - 0.2 * t ** 3
    t_u, (a, b, none), info = resample_uniform(t, lin, np.stack([cub, lin], axis=1), None)
    assert none is None and info["method"] == "cubic" and info["rate_from"] == "median step"
    assert info["rate"] == pytest.approx(1.0 / np.median(np.diff(t))) and 900 < info["rate"] < 1100
    np.testing.assert_allclose(np.diff(t_u), 1.0 / info["rate"], rtol=1e-9)
    assert t_u[0] == t[0] and t[-1] - 1.0 / info["rate"] < t_u[-1] <= t[-1]
    np.testing.assert_allclose(a[:, 0], 2.0 + 3.0 * t_u, atol=1e-12)
    np.testing.assert_allclose(b[:, 0], 1.0 - t_u + 0.5 * t_u ** 2 - 0.2 * t_u ** 3, atol=1e-12)
    _, (lin_l,), info_l = resample_uniform(t, lin, method="linear")
    np.testing.assert_allclose(lin_l[:, 0], 2.0 + 3.0 * t_u, atol=1e-12)
    assert info_l["method"] == "linear"


def test_resampling_accurate_for_smooth_signals_and_bounded_as_documented():
    t = jittery_stamps()
    w = 2 * np.pi * 2.0
    t_u, (c,), _ = resample_uniform(t, np.sin(w * t))
    _, (lin,), _ = resample_uniform(t, np.sin(w * t), method="linear")
    h = np.diff(t).max()
    err_c, err_l = np.abs(c[:, 0] - np.sin(w * t_u)).max(), np.abs(lin[:, 0] - np.sin(w * t_u)).max()
    assert err_c <= 5 / 384 * h ** 4 * w ** 4        # the documented bound
    assert err_l <= h ** 2 * w ** 2 / 8
    assert err_c < err_l / 100


def test_uniform_stamps_kept_and_given_rate_used():
    t = np.arange(500) / 200.0
    x = np.cos(t)
    t_u, (y,), info = resample_uniform(t, x)
    assert info["method"] == "none" and t_u is t
    np.testing.assert_array_equal(y[:, 0], x)
    t2, (y2,), info2 = resample_uniform(t, x, rate=100.0)
    assert info2["rate_from"] == "given" and len(t2) == 250
    np.testing.assert_allclose(y2[:, 0], np.cos(t2), atol=1e-9)


def test_a_rate_above_the_logs_own_is_refused_before_resampling():
    """Resampling up invents samples (a 9 s log asked for 1e7 Hz took all the memory): refused, one line.

    Up to 1.05 x the median step's rate is taken (a jittery log's nominal rate); down stays allowed.
    """
    from sysid.data.signals import MAX_UPSAMPLE

    t = np.arange(1000) / 200.0
    x = np.sin(t)
    for rate in (400.0, 1e7):
        with pytest.raises(DatasetError, match=r"rate .* Hz is above the log's own rate, 200 Hz .*give at most "
                                               r"210 Hz \(1.05 x its own\)") as exc:
            resample_uniform(t, x, rate=rate)
        assert "\n" not in str(exc.value)
    with pytest.raises(DatasetError, match="above the log's own rate"):
        process_signals(t, np.c_[x, x], rate=1e7)
    assert MAX_UPSAMPLE == 1.05
    assert resample_uniform(t, x, rate=209.0)[2]["rate"] == 209.0
    assert len(resample_uniform(t, x, rate=100.0)[0]) == 500


@pytest.mark.parametrize(("stamps", "match"), [
    ([0.0, 0.1, 0.2, 0.2, 0.3], r"sample 4 \(t = 0.2 s\) duplicates sample 3 .*counted from 1; 1 such step"),
    ([0.0, 0.1, 0.2, 0.15, 0.3], "sample 4 .* goes back from sample 3"),
    ([0.0, 0.1, np.nan, 0.3, 0.4], r"time stamp 3 \(counted from 1\) is nan"),
])
def test_bad_stamps_are_one_line_errors(stamps, match):
    with pytest.raises(DatasetError, match=match) as exc:
        resample_uniform(np.array(stamps), np.zeros(5))
    assert "\n" not in str(exc.value)
    with pytest.raises(DatasetError, match=match):
        process_signals(np.array(stamps), np.zeros((5, 2)))


def test_bad_signals_are_errors():
    t = np.arange(10) / 10.0
    with pytest.raises(DatasetError, match="shape"):
        resample_uniform(t, np.zeros((9, 2)))
    q = np.zeros((10, 2))
    q[4, 1] = np.inf
    with pytest.raises(DatasetError, match="sample 4, column 1"):
        resample_uniform(t, q)
    with pytest.raises(DatasetError, match="method"):
        resample_uniform(t, np.zeros(10), method="spline")


# ---------------------------------------------------------------------------------------------- cutoff
def test_auto_cutoff_lands_between_the_motion_and_the_noise():
    rate = 200.0
    t = np.arange(int(30 * rate)) / rate
    rng = np.random.default_rng(3)
    q = np.stack([multisine(t), multisine(t, freqs=(0.2, 4.0), amps=(1.0, 0.05)), np.zeros_like(t)], axis=1)
    q += rng.normal(0.0, 1e-3, q.shape)
    q[:, 2] = 0.0                                                   # a joint that never moves, noise-free
    fc, info = auto_cutoff(q, rate)
    edges = info["per_joint_band_hz"]
    assert 1.5 <= edges[0] < 2.5 and 4.0 <= edges[1] < 5.0 and edges[2] is None
    median = (edges[0] + edges[1]) / 2                              # the median of the two moving joints
    assert fc == pytest.approx(max(3.0 * median, 1.5 * edges[1])) and info["band_hz"] == pytest.approx(median)
    assert 4.0 * 2 < fc < rate / 5                                # passes the motion, far below the noise
    # the floor is the noise's: white noise of variance s^2 has a one-sided density 2 s^2 / f_s
    assert info["noise_floor"][0] == pytest.approx(2 * 1e-3 ** 2 / rate, rel=0.2)
    # deterministic, and one joint's cutoff does not depend on the others
    assert auto_cutoff(q, rate) == (fc, info)
    assert auto_cutoff(q[:, :1], rate)[1]["per_joint_band_hz"] == [edges[0]]


def test_auto_cutoff_more_noise_lower_edge_and_fallbacks():
    rate = 100.0
    t = np.arange(2000) / rate
    rng = np.random.default_rng(0)
    clean = multisine(t, freqs=(0.25, 1.0, 3.0), amps=(1.0, 1e-2, 1e-4))[:, None]
    precise = clean + rng.normal(0, 1e-6, clean.shape)
    low_noise = auto_cutoff(precise, rate)[1]
    high_noise = auto_cutoff(clean + rng.normal(0, 1e-3, clean.shape), rate)[1]
    assert low_noise["per_joint_top_hz"][0] >= 3.0 > high_noise["per_joint_top_hz"][0]  # buried in noise: not motion
    # the 3 Hz "vibration" stands above a precise sensor's floor but holds ~1e-6 of the velocity power
    assert 1.0 <= low_noise["band_hz"] < 3.0 and 1.0 <= high_noise["band_hz"] < 3.0
    assert auto_cutoff(precise, rate, energy=0.0)[1]["band_hz"] == low_noise["per_joint_top_hz"][0]
    assert auto_cutoff(precise, rate, energy=1e-7)[1]["band_hz"] >= 3.0
    # encoder quantization of a periodic motion: a line spectrum, not white, yet not taken for motion
    quantized = np.round(clean / 1e-3) * 1e-3
    assert 1.0 <= auto_cutoff(quantized, rate)[1]["band_hz"] < 3.0  # the 3 Hz one is below the steps
    fc, info = auto_cutoff(rng.normal(0, 1.0, clean.shape), rate)  # noise only: no motion above the floor
    assert fc == rate / 5 and info["band_hz"] is None
    fc, info = auto_cutoff(clean, rate, band=0.25)
    assert fc == pytest.approx(0.75) and info["rule"] == "known band"
    with pytest.raises(DatasetError, match="too few"):
        auto_cutoff(clean[:10], rate)


# ---------------------------------------------------------------------------------------------- filtering
def test_derivatives_accurate_at_a_low_normalized_cutoff():
    # 5 kHz and a 1 Hz cutoff: Wn = 4e-4, where a transfer-function Butterworth is numerically useless
    rate = 5000.0
    t = np.arange(int(8 * rate)) / rate
    w = 2 * np.pi * 0.2
    z = np.sin(w * t)[:, None] + np.random.default_rng(0).normal(0, 1e-4, (len(t), 1))
    zf, zd, zdd = estimate_derivatives(z, rate, 1.0)
    inner = slice(int(rate), -int(rate))                           # 1 / cutoff from either end
    np.testing.assert_allclose(zf[inner, 0], np.sin(w * t[inner]), atol=2e-4)
    np.testing.assert_allclose(zd[inner, 0], w * np.cos(w * t[inner]), atol=2e-3)
    np.testing.assert_allclose(zdd[inner, 0], -w ** 2 * np.sin(w * t[inner]), atol=1e-2)
    np.testing.assert_allclose(zf[:, 0], np.sin(w * t), atol=2e-3)  # the padded ends stay close


def test_torque_gets_the_same_filter_as_the_positions():
    rate = 100.0
    t = np.arange(1500) / rate
    rng = np.random.default_rng(1)
    q = np.stack([multisine(t), multisine(t, freqs=(0.3,), amps=(0.5,))], axis=1) + rng.normal(0, 1e-3, (1500, 2))
    tau = q @ np.array([[2.0, 0.5], [-1.0, 3.0]])                   # linear in q: the filter commutes with it
    res = process_signals(t, q, tau, tau_cutoff="same")
    np.testing.assert_allclose(res.tau, res.q @ np.array([[2.0, 0.5], [-1.0, 3.0]]), atol=1e-10)
    np.testing.assert_allclose(res.q, lowpass(q, rate, res.info["cutoff_hz"]), atol=0)
    assert res.info["tau_cutoff_hz"] == res.info["cutoff_hz"] and res.info["tau_cutoff"]["rule"] == "same"
    # default: never below the positions' cutoff, and the zero-phase filter shifts nothing
    auto = process_signals(t, q, tau)
    assert auto.info["tau_cutoff_hz"] >= auto.info["cutoff_hz"]
    lag = np.argmax(np.correlate(auto.tau[:, 0] - auto.tau[:, 0].mean(), tau[:, 0] - tau[:, 0].mean(), "full"))
    assert lag == len(t) - 1
    given = process_signals(t, q, tau, cutoff=5.0, tau_cutoff=7.0)
    np.testing.assert_allclose(given.tau, lowpass(tau, rate, 7.0), atol=0)
    assert given.info["cutoff"]["rule"] == "given"


def test_recorded_derivatives_are_filtered_not_replaced():
    rate = 100.0
    t = np.arange(1000) / rate
    q = multisine(t)[:, None]
    qd = 1.1 * np.gradient(q, 1 / rate, axis=0)                    # 10 % off: an estimate would not be
    res = process_signals(t, q, qd=qd, cutoff=5.0)
    assert res.info["derivatives"]["estimated"] == ["qdd"] and res.tau is None
    np.testing.assert_allclose(res.qd, lowpass(qd, rate, 5.0), atol=0)
    assert 0.05 < res.info["derivatives"]["mismatch"]["qd"][0] < 0.15
    bare = process_signals(t, q, cutoff=5.0, derivatives=False)
    assert bare.qd is None and bare.qdd is None and bare.info["rest"]["detected"] is False


def test_recorded_derivatives_that_disagree_with_the_positions_are_refused():
    """Recorded velocities of zeros, in degrees or of the opposite sign are refused, naming the joint.

    A lag of a few ms, or noise, passes; ``recorded="ignore"`` estimates both from the positions instead.
    """
    rate = 200.0
    t = np.arange(2000) / rate
    q = np.column_stack([multisine(t), 0.5 * multisine(t + 1.0), np.full_like(t, 0.3)])   # joint 2 does not move
    exact = process_signals(t, q, cutoff=8.0).qd
    for bad, why in [(np.zeros_like(exact), "zeros"), (np.degrees(exact), "another unit"),
                     (-exact, "opposite sign")]:
        qd = exact.copy()
        qd[:, 1] = bad[:, 1]
        with pytest.raises(DatasetError, match=rf"velocities of joint 'b' disagree.*{why}.*--recorded ignore"):
            process_signals(t, q, qd=qd, cutoff=8.0, names=["a", "b", "c"])
        ignored = process_signals(t, q, qd=qd, cutoff=8.0, recorded="ignore")
        np.testing.assert_array_equal(ignored.qd, exact)
        assert ignored.info["derivatives"]["ignored"] == ["qd"]
        assert ignored.info["derivatives"]["estimated"] == ["qd", "qdd"]
    rng = np.random.default_rng(0)
    lagged = np.vstack([exact[:1]] * 2 + [exact[:-2]]) + rng.normal(0, 1e-2, exact.shape)   # 10 ms late, noisy
    ok = process_signals(t, q, qd=lagged, cutoff=8.0).info["derivatives"]["mismatch"]["qd"]
    assert ok[0] < 0.2 and ok[1] < 0.2 and ok[2] is None    # the still joint is not compared
    with pytest.raises(DatasetError, match=r"accelerations of joint index 0 disagree.*: zeros\?"):
        process_signals(t, q, qdd=np.zeros_like(q), cutoff=8.0)
    # a still joint's recorded velocity is its sensor's noise: not compared
    noisy = exact.copy()
    noisy[:, 2] = rng.normal(0, 0.05, len(t))
    assert process_signals(t, q, qd=noisy, cutoff=8.0).info["derivatives"]["mismatch"]["qd"][2] is None
    # exact recorded accelerations of a small motion with noisy positions, a cutoff far above the motion: the
    # comparison stays below the motion's own band, where the positions' second derivative is accurate
    fast = np.arange(10_000) / 1000.0
    w = 2 * np.pi * 0.5
    q_noisy = 0.05 * np.sin(w * fast)[:, None] + rng.normal(0, 1e-3, (len(fast), 1))
    qdd_exact = -0.05 * w**2 * np.sin(w * fast)[:, None]
    e = process_signals(fast, q_noisy, qdd=qdd_exact, cutoff=20.0).info["derivatives"]["mismatch"]["qdd"]
    assert e[0] < 0.2
    # a wheel at constant speed logged with the opposite sign is named as such (not "zeros")
    wheel = np.column_stack([2.0 * t])
    with pytest.raises(DatasetError, match="the opposite sign"):
        process_signals(t, wheel, qd=np.full_like(wheel, -2.0), cutoff=8.0)
    with pytest.raises(DatasetError, match="recorded must be 'check' or 'ignore'"):
        process_signals(t, q, recorded="trust")
    with pytest.raises(DatasetError, match="recorded must be"):
        SignalOptions(recorded="no")


def test_decimation_after_filtering():
    rate = 200.0
    t = np.arange(4000) / rate
    q = multisine(t)[:, None] + np.random.default_rng(2).normal(0, 1e-3, (4000, 1))
    full = process_signals(t, q, 3 * q, cutoff=4.0, tau_cutoff="same")
    dec = process_signals(t, q, 3 * q, cutoff=4.0, tau_cutoff="same", decimate=4)
    assert dec.info["rate"] == 50.0 and dec.info["decimate"] == 4 and len(dec.t) == 1000
    for name in ("t", "q", "qd", "qdd", "tau"):
        np.testing.assert_array_equal(getattr(dec, name), getattr(full, name)[::4])
    with pytest.raises(DatasetError, match=r"Nyquist frequency of 5 Hz.*use decimate <= 12"):
        process_signals(t, q, cutoff=8.0, decimate=20)


def test_rate_too_low_for_the_cutoff_and_bad_options():
    t = np.arange(300) / 100.0
    q = np.sin(t)[:, None]
    with pytest.raises(DatasetError, match="Nyquist range at 100 Hz"):
        process_signals(t, q, cutoff=60.0)
    with pytest.raises(DatasetError, match="Nyquist"):
        process_signals(t, q, q, cutoff=5.0, tau_cutoff=50.0)
    with pytest.raises(DatasetError, match="rest"):
        process_signals(t, q, rest="drop")
    with pytest.raises(DatasetError, match="decimate"):
        process_signals(t, q, decimate=0)
    with pytest.raises(DatasetError, match="tau_cutoff"):
        process_signals(t, q, q, tau_cutoff="own")


# ---------------------------------------------------------------------------------------------- rest
def test_rest_segments_found_and_trimmed():
    rate = 100.0
    t = np.arange(1200) / rate
    # still for 2 s, a 6 s smooth move (C2 ends: 10 s^3 - 15 s^4 + 6 s^5), still 2 s, move back, no rest at end
    s = np.clip((t - 2.0) / 6.0, 0, 1)
    bump = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
    back = np.clip((t - 10.0) / 2.0, 0, 1)
    q = np.stack([bump - 0.5 * (10 * back ** 3 - 15 * back ** 4 + 6 * back ** 5), 0.3 * bump], axis=1)
    segs = rest_segments(np.gradient(q, 1 / rate, axis=0), rate, speed=1e-2, min_duration=0.5)
    assert len(segs) == 2
    (a0, b0), (a1, b1) = segs
    assert a0 == 0 and 1.9 < t[b0 - 1] < 2.3 and 7.7 < t[a1] < 8.2 and 9.8 < t[b1 - 1] < 10.2
    kept = process_signals(t, q, cutoff=5.0, rest_duration=0.5)
    trimmed = process_signals(t, q, cutoff=5.0, rest="trim", rest_duration=0.5)
    assert kept.info["rest"]["segments_s"] == trimmed.info["rest"]["segments_s"]
    assert len(kept.info["rest"]["segments_s"]) == 2 and len(kept.t) == 1200
    assert len(trimmed.t) == 1200 - trimmed.info["rest"]["samples"] == trimmed.info["samples"]
    assert np.all(np.abs(trimmed.qd).max(axis=1) >= 0.0) and trimmed.t[0] > 1.9
    moving = np.abs(trimmed.qd).max(axis=1) >= 1e-2
    assert moving.mean() > 0.95                                   # what is left moves (but for short turns)
    # a velocity reversal is an instant, not a rest
    assert rest_segments(np.sin(2 * np.pi * t)[:, None], rate, min_duration=0.2) == []
    with pytest.raises(DatasetError, match="whole trajectory is at rest"):
        process_signals(t, np.zeros((1200, 2)), cutoff=5.0, rest="trim")


def test_process_signals_deterministic_and_info_complete():
    t = jittery_stamps(2000, seed=4)
    q = np.stack([multisine(t), multisine(t, freqs=(0.7,), amps=(0.4,))], axis=1)
    q = q + np.random.default_rng(5).normal(0, 1e-3, q.shape)
    a, b = process_signals(t, q, 2 * q), process_signals(t, q, 2 * q)
    for name in ("t", "q", "qd", "qdd", "tau"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.info == b.info
    info = json.loads(json.dumps(a.info))
    assert info["resample"]["method"] == "cubic" and info["resample"]["step_max"] > 5e-3
    assert info["cutoff"]["rule"] == "spectrum" and 1.5 < info["cutoff_hz"] < info["rate"] / 5
    assert info["order"] == 4 and info["rest"]["mode"] == "keep" and info["derivatives"]["estimated"] == ["qd", "qdd"]
    np.testing.assert_allclose(np.diff(a.t), 1 / info["rate"], rtol=1e-9)
    with pytest.raises(AttributeError):
        a.q = None  # frozen


def test_auto_cutoff_is_not_set_by_one_ringing_joint_but_passes_every_band():
    """Five joints move below 2 Hz, a sixth (a light wrist) carries a small 20 Hz ringing.

    The cutoff follows the typical joint (3 x the median band edge) but stays at least 1.5 x the highest edge.
    """
    rate = 500.0
    t = np.arange(int(20 * rate)) / rate
    rng = np.random.default_rng(5)
    slow = [multisine(t, freqs=(0.3, 1.5), amps=(1.0, 0.1)) for _ in range(5)]
    ringing = multisine(t, freqs=(0.3, 1.5, 20.0), amps=(1.0, 0.1, 0.02))
    q = np.stack(slow + [ringing], axis=1) + rng.normal(0.0, 1e-5, (len(t), 6))
    fc, info = auto_cutoff(q, rate)
    edges = info["per_joint_band_hz"]
    assert max(edges[:5]) < 3.0 and edges[5] >= 20.0           # the wrist's band edge reaches its ringing
    assert fc == pytest.approx(max(3.0 * np.median(edges), 1.5 * edges[5]))
    assert fc < 3.0 * edges[5]                                   # the former rule (3 x the highest edge) is wider
    assert "highest band edge" in info["how"]


def test_a_long_gap_or_stamps_not_in_seconds_are_refused():
    """A pause in the logging is not interpolated across (a spline would invent the motion) unless allowed."""
    import math

    t = np.arange(1000) * 2e-3
    t = np.concatenate([t[:400], t[550:]])                           # 0.3 s missing, 150 median steps
    x = np.sin(t)
    with pytest.raises(DatasetError, match=r"a gap of 0.302 s in the time stamps, between t = 0.798 s and "
                                           r"t = 1.1 s \(1 such gap\(s\)\), is more than 10 median steps"):
        resample_uniform(t, x)
    with pytest.raises(DatasetError, match="more than max_gap = 0.1 s"):
        resample_uniform(t, x, max_gap=0.1)
    t_u, (y,), info = resample_uniform(t, x, max_gap=math.inf)
    assert info["gaps"] == 1 and len(t_u) == 1000
    short = np.delete(np.arange(1000) * 2e-3, [100, 300, 301])     # dropped samples: 2 gaps, filled
    t_u, (y,), info = resample_uniform(short, np.sin(short))
    assert info["gaps"] == 2 and np.abs(y[:, 0] - np.sin(t_u)).max() < 1e-8
    ns = (1_700_000_000 + np.arange(100) * 2e-3) * 1e9                 # nanoseconds since the epoch
    with pytest.raises(DatasetError, match=r"median step is [0-9.e+]+ s \([0-9.e-]+ Hz\).*in ms, us or ns"):
        resample_uniform(ns, np.zeros(100))


def test_the_logs_own_rate_is_its_mean_where_the_median_step_understates_it():
    """A 600 Hz stream on a 1 ms clock (steps 1, 2, 2 ms: median 500 Hz) may be resampled at its 600 Hz."""
    t = np.concatenate([[0.0], np.cumsum(np.tile([0.001, 0.002, 0.002], 400))])
    x = np.sin(t)
    assert resample_uniform(t, x, rate=600.0)[2]["rate"] == 600.0
    with pytest.raises(DatasetError, match=r"above the log's own rate, 600 Hz \(1201 stamps over 2 s"):
        resample_uniform(t, x, rate=700.0)
