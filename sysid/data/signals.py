"""Measured signals to identification data: uniform time, automatic low-pass cutoff, derivatives, rest.

:func:`process_signals` runs the whole chain on one trajectory; each step is public on its own.

1. **Uniform time** (:func:`resample_uniform`). The stamps must increase strictly (a duplicated or decreasing
   stamp is a :class:`~sysid.errors.DatasetError` naming its sample), in seconds (a median step slower than 1 s
   is refused: stamps in ms or ns), without a gap of more than 10 median steps (``max_gap``: a spline across a
   pause in the logging invents the motion). A given rate may be at most :data:`MAX_UPSAMPLE` (1.05) times the
   log's own ``1 / median(diff(t))``: resampling up adds no information, only invented samples. Unless given,
   the new rate is
   ``f_s = 1 / median(diff(t))`` (to 10 significant digits), robust to the odd late sample of a jittery
   log, and the grid is
   ``t_0 + k / f_s`` up to the last stamp. Stamps already uniform to ``1e-6`` relative are kept as they are.
   Otherwise every signal is interpolated by a cubic spline through its samples (``scipy.interpolate``,
   not-a-knot ends): exact for polynomials up to degree 3 and, for a smooth signal, an error bounded by
   ``(5/384) h^4 max|x''''|`` with ``h`` the largest stamp step (linear interpolation: ``h^2 max|x''| / 8``).
   White sensor noise stays white noise of about the same variance. Resampling *down* aliases the noise: keep
   the log's own rate here and reduce it with ``decimate`` after filtering.
2. **Cutoff** (:func:`~sysid.data.cutoff.auto_cutoff`, the rule in :mod:`sysid.data.cutoff`), unless given:
   ``margin`` (3) times the joints' median band edge of the positions' motion above their noise floor, at
   least 1.5 times the highest edge, one cutoff for all joints, never above ``f_s / 5``; given the excitation's
   highest frequency ``band``, ``margin * band``.
3. **Filter and differentiate** (:func:`lowpass`, :func:`estimate_derivatives`). Each signal is padded at
   both ends by cubic extrapolation of its last ``1/f_c`` seconds (over ``3/f_c`` seconds), filtered by a
   zero-phase Butterworth filter (``scipy.signal.butter`` in second-order sections + ``sosfiltfilt``,
   order ``2 * order`` in effect) and cut back; ``qd``, ``qdd`` are second-order central differences
   (``numpy.gradient``) of the filtered positions. Recorded ``qd``/``qdd`` go through the same filter as
   ``q``, and must agree with the filtered positions' own derivatives (:func:`recorded_mismatch`; a joint whose
   recorded signal differs by more than :data:`RECORDED_TOL` is refused: zeros, degrees, another sign), unless
   ``recorded="ignore"`` estimates them from ``q`` instead. The torque goes through the same zero-phase
   Butterworth filter ("parallel filtering": no phase shift between the regressor ``Y(q, qd, qdd)`` and the
   torque), at the larger of ``f_c`` and the cutoff the same rule reads from the torque's own spectrum: the
   torque is nonlinear in ``q`` (``sin q`` in gravity, products in Coriolis terms), so its band reaches higher
   than the positions'; the regressor computed from the filtered ``q`` keeps those harmonics, so must the
   torque. (``tau_cutoff="same"`` uses
   ``f_c`` itself; on the UR5 noisy benchmark it is the less accurate choice.)
4. **Decimation** (optional): every ``d``-th sample after filtering; ``f_c`` must stay below the new Nyquist
   frequency ``f_s / (2 d)``.
5. **Rest** (:func:`rest_segments`): runs of at least ``min_duration`` seconds where every joint's speed is
   below ``speed``; kept (``rest="keep"``, default) or dropped (``rest="trim"``; a Coulomb friction term is
   undefined at zero speed). Trimming leaves gaps in ``t``; the stamps keep their values.

Positions must be in velocity coordinates (a continuous joint's angle unwrapped), so that their difference
quotient is the velocity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sysid.data.cutoff import auto_cutoff
from sysid.errors import DatasetError

__all__ = ["SignalResult", "process_signals", "resample_uniform", "auto_cutoff", "lowpass",
           "estimate_derivatives", "rest_segments", "check_time", "recorded_mismatch", "check_recorded",
           "RECORDED_TOL", "RECORDED"]

_UNIFORM_RTOL = 1e-6


@dataclass(frozen=True)
class SignalResult:
    """The output of :func:`process_signals`, on the final (uniform, filtered, decimated) grid.

    Attributes:
        t: ``(T,)`` time [s] (with gaps where rest was trimmed).
        q: ``(T, n)`` filtered positions.
        qd: ``(T, n)`` velocities (estimated, or the recorded ones filtered); ``None`` if neither.
        qdd: ``(T, n)`` accelerations, likewise.
        tau: ``(T, m)`` filtered torques/forces, or ``None`` if none were given.
        info: every choice made (see :func:`process_signals`); JSON-serializable.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray | None
    qdd: np.ndarray | None
    tau: np.ndarray | None
    info: dict[str, Any] = field(default_factory=dict)


# ---------------------------------------------------------------------------------------------- time
def check_time(t: np.ndarray) -> np.ndarray:
    """``t`` as a float ``(T,)`` array, or a :class:`DatasetError` if it is not finite and strictly increasing."""
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or len(t) < 2:
        raise DatasetError(f"time stamps must be a 1-D array of at least 2 samples, got shape {t.shape}")
    bad = np.flatnonzero(~np.isfinite(t))
    if len(bad):
        raise DatasetError(f"time stamp {bad[0] + 1} (counted from 1) is {t[bad[0]]} (not finite)")
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0)
    if len(bad):
        i = int(bad[0]) + 1
        what = "duplicates" if steps[i - 1] == 0 else "goes back from"
        raise DatasetError(f"time stamps must increase: sample {i + 1} (t = {t[i]:.9g} s) {what} "
                           f"sample {i} (t = {t[i - 1]:.9g} s) (samples counted from 1; {len(bad)} such step(s) "
                           "in all)")
    return t


def _as_2d(x: np.ndarray, T: int, name: str) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] != T:
        raise DatasetError(f"{name} has shape {x.shape}, expected ({T}, n) to match {T} time stamps")
    bad = np.argwhere(~np.isfinite(x))
    if len(bad):
        raise DatasetError(f"{name} is {x[tuple(bad[0])]} at sample {bad[0][0]}, column {bad[0][1]} (not finite)")
    return x


#: the longest stamp step interpolated across by default, in median steps (``max_gap``)
MAX_GAP_STEPS = 10
#: the slowest sample rate taken for seconds [Hz]; a slower one is most likely stamps in ms, us or ns
MIN_RATE = 1.0
#: a given resampling rate may exceed the log's own (1 / median stamp step) by this factor at most: above it,
#: resampling invents samples (and memory: a 9 s log asked for 1e7 Hz is 9e7 samples per signal)
MAX_UPSAMPLE = 1.05


def resample_uniform(t: np.ndarray, *signals: np.ndarray | None, rate: float | None = None,
                     method: str = "cubic", max_gap: float | None = None,
                     ) -> tuple[np.ndarray, list[np.ndarray | None], dict[str, Any]]:
    """Put signals sampled at increasing, possibly jittery stamps onto a uniform time grid.

    Args:
        t: ``(T,)`` strictly increasing time stamps [s].
        *signals: ``(T,)`` or ``(T, n)`` arrays sampled at ``t``; ``None`` passes through as ``None``.
        rate: new sample rate [Hz]; ``None``: ``1 / median(diff(t))`` to 10 significant digits. At most
            :data:`MAX_UPSAMPLE` times that rate (resampling up invents samples between the measured ones).
        method: ``"cubic"`` (cubic spline, not-a-knot) or ``"linear"``.
        max_gap: the longest stamp step [s] to interpolate across; ``None``: :data:`MAX_GAP_STEPS` median steps;
            ``math.inf``: any. A longer gap (dropped samples, a pause in the logging) is refused: a spline
            across it invents the motion.

    Returns:
        ``(t_u, resampled, info)``: ``t_u = t_0 + k / rate`` for ``k = 0 .. floor((t_{T-1} - t_0) rate)``,
        the signals at ``t_u`` (each ``(T_u, n)``; unchanged if ``t`` was already uniform at ``rate``), and
        ``info = {"method", "rate", "rate_from", "samples_in", "samples", "step_median", "step_min",
        "step_max", "gaps"}`` (steps in seconds; ``gaps``: how many steps exceed 1.5 median steps, the
        dropped samples interpolated across; ``method`` is ``"none"`` when nothing was interpolated).

    Raises:
        DatasetError: bad stamps (not increasing, duplicated, non-finite), a median step slower than
            :data:`MIN_RATE` (stamps not in seconds), a gap longer than ``max_gap``, a bad rate or method, a
            ``rate`` above :data:`MAX_UPSAMPLE` times the log's own,
            signals whose length differs from ``t``'s.
    """
    from scipy.interpolate import interp1d, make_interp_spline

    t = check_time(t)
    if method not in ("cubic", "linear"):
        raise DatasetError(f"unknown resampling method {method!r}; use 'cubic' or 'linear'")
    T = len(t)
    sigs = [None if s is None else _as_2d(s, T, f"signal {i}") for i, s in enumerate(signals)]
    steps = np.diff(t)
    median = float(np.median(steps))
    if rate is None:
        rate_from, rate = "median step", float(f"{1.0 / median:.10g}")   # 1 / 0.01000...02 is 100 Hz
    else:
        if isinstance(rate, bool) or not (np.isfinite(rate) and rate > 0):
            raise DatasetError(f"rate must be a positive number of Hz, got {rate!r}")
        rate_from, rate = "given", float(rate)
    if median > 1.0 / MIN_RATE:
        raise DatasetError(f"the time stamps' median step is {median:.6g} s ({1.0 / median:.3g} Hz): sysid reads t "
                           "in seconds; are these stamps in ms, us or ns? Convert them to seconds")
    # the log's own rate: its median step's, or its mean's where that is faster (a 600 Hz stream on a 1 ms clock
    # steps 1, 2, 2 ms: median 500 Hz; a timer loop's late steps and catch-up: mean 100 Hz, median 91)
    span = float(t[-1] - t[0])
    own = max(1.0 / median, (T - 1) / span if span > 0 else 0.0)
    if rate_from == "given" and rate > MAX_UPSAMPLE * own:
        raise DatasetError(f"rate {rate:g} Hz is above the log's own rate, {own:.6g} Hz ({T} stamps over "
                           f"{span:.6g} s, median step {median:.6g} s): resampling up invents the samples in "
                           f"between and adds no information; give at most {MAX_UPSAMPLE * own:.6g} Hz "
                           f"({MAX_UPSAMPLE:g} x its own), or no rate to keep "
                           "the log's own (--rate, SignalOptions.rate)")
    limit = MAX_GAP_STEPS * median if max_gap is None else float(max_gap)
    if not (limit > 0):
        raise DatasetError(f"max_gap must be a positive number of seconds (or inf), got {max_gap!r}")
    long = np.flatnonzero(steps > limit)
    if len(long):
        k = int(long[0])
        how = (f"more than {MAX_GAP_STEPS} median steps of {median:.6g} s" if max_gap is None
               else f"more than max_gap = {limit:.6g} s")
        raise DatasetError(f"a gap of {steps[k]:.6g} s in the time stamps, between t = {t[k]:.9g} s and "
                           f"t = {t[k + 1]:.9g} s ({len(long)} such gap(s)), is {how}: interpolating across it "
                           f"would invent the motion. Cut the log there (a file per part, each a trajectory), or "
                           f"allow it with --max-gap SECONDS (SignalOptions.max_gap)")
    info: dict[str, Any] = {"rate": rate, "rate_from": rate_from, "samples_in": T, "step_median": median,
                            "step_min": float(steps.min()), "step_max": float(steps.max()),
                            "gaps": int(np.count_nonzero(steps > 1.5 * median))}
    if np.allclose(steps, 1.0 / rate, rtol=_UNIFORM_RTOL, atol=0.0):
        return t, sigs, {**info, "method": "none", "samples": T}
    n = math.floor((t[-1] - t[0]) * rate * (1 + 1e-12)) + 1
    if n < 2:
        raise DatasetError(f"a {t[-1] - t[0]:.6g} s record at {rate:g} Hz has fewer than 2 samples")
    t_u = t[0] + np.arange(n) / rate
    t_u[-1] = min(t_u[-1], t[-1])
    out: list[np.ndarray | None] = []
    for s in sigs:
        if s is None:
            out.append(None)
        elif method == "cubic" and T >= 4:
            out.append(make_interp_spline(t, s, k=3, axis=0)(t_u))
        else:
            out.append(interp1d(t, s, axis=0, assume_sorted=True)(t_u))
    return t_u, out, {**info, "method": method if T >= 4 else "linear", "samples": n}


# ---------------------------------------------------------------------------------------------- filtering
def _check_cutoff(rate: float, cutoff_hz: float) -> None:
    nyq = 0.5 * rate
    if not (0 < cutoff_hz < nyq):
        raise DatasetError(f"cutoff {cutoff_hz:g} Hz must lie in (0, {nyq:g}) Hz, the Nyquist range at {rate:g} Hz "
                           f"(sample rate too low for the cutoff)")


def lowpass(z: np.ndarray, rate: float, cutoff_hz: float, order: int = 4) -> np.ndarray:
    """Zero-phase Butterworth low-pass, ends padded by cubic extrapolation (module docstring, step 3).

    Args:
        z: ``(T, ...)`` signal sampled at ``rate``.
        rate: sample rate ``f_s`` [Hz].
        cutoff_hz: cutoff, ``0 < cutoff_hz < f_s / 2`` [Hz].
        order: Butterworth order (the zero-phase filter has twice this order).

    Returns:
        The filtered signal, same shape as ``z``.

    Raises:
        DatasetError: cutoff at or above the Nyquist frequency, or fewer than 4 samples.
    """
    from scipy.signal import butter, sosfiltfilt

    z = np.asarray(z, dtype=float)
    _check_cutoff(rate, cutoff_hz)
    if z.shape[0] < 4:
        raise DatasetError(f"a trajectory of {z.shape[0]} samples is too short to filter and differentiate")
    sos = butter(int(order), cutoff_hz / (0.5 * rate), output="sos")
    # Pad each end by cubic extrapolation of its last 1/cutoff seconds (over 3/cutoff seconds): unlike odd
    # (point-reflected) padding this keeps the curvature at the ends, so qdd is not biased there.
    T = z.shape[0]
    n_pad = math.ceil(3 * rate / cutoff_hz)
    k = int(min(T, max(8, math.ceil(rate / cutoff_hz))))
    deg = min(3, k - 1)
    z2 = z.reshape(T, -1)
    s = np.arange(k, dtype=float)
    P = np.polynomial.polynomial
    left, right = P.polyfit(s, z2[:k], deg), P.polyfit(s, z2[T - k:], deg)
    ext = np.arange(1, n_pad + 1, dtype=float)
    pad_l = P.polyval(-ext[::-1], left).T.reshape(n_pad, -1)       # samples -n_pad .. -1
    pad_r = P.polyval(k - 1 + ext, right).T.reshape(n_pad, -1)      # samples T .. T + n_pad - 1
    zp = np.concatenate([pad_l, z2, pad_r], axis=0)
    return sosfiltfilt(sos, zp, axis=0, padlen=0)[n_pad:n_pad + T].reshape(z.shape)


def estimate_derivatives(z: np.ndarray, rate: float, cutoff_hz: float, order: int = 4
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Zero-phase low-pass filter a position signal and differentiate it twice.

    Args:
        z: ``(T, n)`` positions sampled at ``rate`` [rad or m].
        rate: sample rate ``f_s`` [Hz].
        cutoff_hz: Butterworth cutoff, ``0 < cutoff_hz < f_s / 2`` [Hz].
        order: Butterworth order (the zero-phase filter has twice this order).

    Returns:
        ``(z_filtered, zd, zdd)``, each ``(T, n)`` [units, units/s, units/s^2].

    Raises:
        DatasetError: cutoff at or above the Nyquist frequency, or too few samples to filter.
    """
    zf = lowpass(z, rate, cutoff_hz, order)
    dt = 1.0 / rate
    zd = np.gradient(zf, dt, axis=0, edge_order=2)
    zdd = np.gradient(zd, dt, axis=0, edge_order=2)
    return zf, zd, zdd


# ---------------------------------------------------------------------------------------------- rest
def rest_segments(qd: np.ndarray, rate: float, speed: float = 1e-2, min_duration: float = 0.2
                  ) -> list[tuple[int, int]]:
    """Runs of samples where the robot stands still: every ``|qd_j| < speed`` for ``min_duration`` or more.

    Args:
        qd: ``(T, n)`` velocities [rad/s or m/s] at ``rate``.
        rate: sample rate [Hz].
        speed: speed below which a joint is still [rad/s or m/s].
        min_duration: shortest rest [s]; a velocity reversal (an instant at zero speed) is not a rest.

    Returns:
        ``[(start, stop), ...]``, half-open sample ranges in increasing order.
    """
    qd = np.asarray(qd, dtype=float)
    qd = qd[:, None] if qd.ndim == 1 else qd
    still = np.all(np.abs(qd) < speed, axis=1).astype(np.int8)
    change = np.flatnonzero(np.diff(np.concatenate([[0], still, [0]])))
    starts, stops = change[0::2], change[1::2]
    need = max(1, math.ceil(min_duration * rate))
    return [(int(a), int(b)) for a, b in zip(starts, stops) if b - a >= need]


# ---------------------------------------------------------------------------------------------- all
def _tau_cutoff(tau: np.ndarray | None, rate: float, fc: float, choice: float | str | None
                ) -> tuple[float | None, dict[str, Any]]:
    """The torque's cutoff (step 3 of the module docstring) and how it was chosen."""
    if tau is None:
        return None, {"rule": "no torque"}
    if choice is None:
        own, info = auto_cutoff(tau, rate)
        if own > fc:
            return own, {**info, "rule": "torque spectrum", "how": f"the torque's own: {info['how']}"}
        how = f"the positions' (the torque's own, {own:.4g} Hz, is lower)"
        return fc, {**info, "rule": "torque spectrum", "how": how}
    if isinstance(choice, str):
        if choice != "same":
            raise DatasetError(f"tau_cutoff must be None, 'same' or a number of Hz, got {choice!r}")
        return fc, {"rule": "same", "how": "the positions' cutoff"}
    if isinstance(choice, bool) or not np.isfinite(choice):
        raise DatasetError(f"tau_cutoff must be None, 'same' or a number of Hz, got {choice!r}")
    _check_cutoff(rate, float(choice))
    return float(choice), {"rule": "given", "how": "given"}


def check_rest_decimate(rest: str, decimate: int) -> None:
    """Refuse a ``rest`` other than ``"keep"`` / ``"trim"`` and a ``decimate`` that is no positive integer.

    Raises:
        DatasetError: naming the option and its value.
    """
    if rest not in ("keep", "trim"):
        raise DatasetError(f"rest must be 'keep' or 'trim', got {rest!r}")
    if isinstance(decimate, bool) or not isinstance(decimate, (int, np.integer)) or decimate < 1:
        raise DatasetError(f"decimate must be a positive integer, got {decimate!r}")


#: a recorded velocity (acceleration) is refused when ``rms(recorded - d/dt) / max(rms(recorded), rms(d/dt))``
#: exceeds this on a moving joint (:func:`recorded_mismatch`): the measure is 1 for zeros and for degrees
#: against radians (57x), 2 for another sign, a few per cent for a velocity filtered with a few ms of lag.
RECORDED_TOL = 0.5

#: the recorded derivatives are compared below this fraction of the positions' cutoff (:func:`process_signals`)
CHECK_BAND = 0.5

#: what to do with recorded ``qd``/``qdd``: check them against the positions and use them, or ignore them
RECORDED = ("check", "ignore")


def check_recorded(recorded: str) -> None:
    """Refuse a ``recorded`` other than those of :data:`RECORDED`.

    Raises:
        DatasetError: naming the value and the choices.
    """
    if recorded not in RECORDED:
        raise DatasetError(f"recorded must be 'check' or 'ignore', got {recorded!r}")


def _rms(x: np.ndarray) -> np.ndarray:
    """Root mean square over the samples (axis 0): ``(n,)`` for ``(T, n)``, a scalar for ``(T,)``."""
    return np.sqrt(np.mean(np.square(x), axis=0))


def recorded_mismatch(recorded: np.ndarray, derivative: np.ndarray, moving: float = 1e-2) -> list[float | None]:
    """Per joint, how far a recorded derivative is from the one of the positions.

    ``e_j = rms(r_j - d_j) / max(rms(r_j), rms(d_j))`` over the samples but the first and last 2 % (the
    one-sided differences at the ends), in ``[0, 2]``: 0 when they agree, 1 for zeros or a factor far from 1,
    2 for the opposite sign.

    Args:
        recorded: ``(T, n)`` the recorded signal (filtered like the positions).
        derivative: ``(T, n)`` the same derivative computed from the filtered positions.
        moving: the rms of ``derivative`` [rad/s or rad/s^2, m/...] below which a joint counts as still and is not
            compared (``None`` there): a still joint's recorded signal is its sensor's noise.

    Returns:
        ``n`` values ``e_j``, ``None`` for a still joint.
    """
    r, d = np.asarray(recorded, dtype=float), np.asarray(derivative, dtype=float)
    edge = max(2, len(r) // 50)
    r, d = (r[edge:-edge], d[edge:-edge]) if len(r) > 4 * edge else (r, d)
    still = _rms(d) < moving
    scale = np.maximum(_rms(r), _rms(d))
    diff = _rms(r - d)
    return [None if st else float(e / sc) for e, sc, st in zip(diff, scale, still)]


def process_signals(t: np.ndarray, q: np.ndarray, tau: np.ndarray | None = None, *,
                    qd: np.ndarray | None = None, qdd: np.ndarray | None = None, rate: float | None = None,
                    cutoff: float | None = None, tau_cutoff: float | str | None = None, band: float | None = None,
                    order: int = 4, decimate: int = 1, derivatives: bool = True, rest: str = "keep",
                    rest_speed: float = 1e-2, rest_duration: float = 0.2, method: str = "cubic",
                    max_gap: float | None = None, recorded: str = "check",
                    names: list[str] | None = None) -> SignalResult:
    """One trajectory's measured signals to uniform, filtered positions, velocities, accelerations, torques.

    The chain of the module docstring: resample onto a uniform grid, choose the cutoff (or take
    ``cutoff``), filter ``q``, ``tau`` (and recorded ``qd``, ``qdd``) with the same zero-phase filter,
    estimate the missing derivatives from the filtered ``q``, decimate, find (and optionally trim) rest.

    Args:
        t: ``(T,)`` strictly increasing time stamps [s].
        q: ``(T, n)`` positions in velocity coordinates [rad or m].
        tau: ``(T, m)`` measured torques/forces, or ``None``.
        qd: ``(T, n)`` recorded velocities, or ``None`` (estimated when ``derivatives``).
        qdd: ``(T, n)`` recorded accelerations, or ``None`` (likewise).
        rate: uniform rate to resample to [Hz]; ``None``: the median stamp step's.
        cutoff: low-pass cutoff of ``q`` (and recorded ``qd``, ``qdd``) [Hz]; ``None``: :func:`auto_cutoff`.
        tau_cutoff: the torque's cutoff [Hz]; ``None``: the larger of ``cutoff`` and :func:`auto_cutoff` of
            the torque (step 3 of the module docstring); ``"same"``: ``cutoff``.
        band: the excitation's known highest frequency [Hz] for :func:`auto_cutoff`, or ``None``.
        order: Butterworth order.
        decimate: keep every ``decimate``-th sample after filtering.
        derivatives: estimate ``qd``/``qdd`` that were not given.
        rest: ``"keep"`` or ``"trim"`` the rest segments.
        rest_speed: speed threshold of :func:`rest_segments` [rad/s or m/s].
        rest_duration: minimum rest duration [s].
        method: resampling interpolation, ``"cubic"`` or ``"linear"``.
        max_gap: the longest stamp step to interpolate across [s] (see :func:`resample_uniform`).
        recorded: ``"check"`` recorded ``qd``/``qdd`` against the positions' derivatives and use them, or
            ``"ignore"`` them and estimate both from ``q``.
        names: the ``n`` joints' names, for messages (default: their indices).

    Returns:
        A :class:`SignalResult`; ``info = {"resample": {...}, "cutoff_hz", "cutoff": {...}, "tau_cutoff_hz",
        "tau_cutoff": {...}, "filter", "order", "decimate", "rate", "derivatives": {"estimated", "method",
        "ignored", "mismatch"},
        "rest": {"mode", "speed", "min_duration", "segments_s", "samples", "detected"}, "samples"}``
        (``rate`` is the final one, ``segments_s`` the rests' ``[t_start, t_end]``, ``samples`` the count left;
        ``ignored`` the recorded signals not used, ``mismatch`` ``{"qd" | "qdd": per-joint}``
        :func:`recorded_mismatch` of the recorded ones; JSON-serializable, for the dataset's metadata).

    Raises:
        DatasetError: bad stamps, shapes or non-finite samples, a cutoff at or above the Nyquist frequency of
            the (decimated) rate, a bad ``decimate``, ``rest``, ``recorded`` or ``tau_cutoff``, a recorded
            velocity or acceleration that disagrees with the positions, or nothing left after trimming.
    """
    check_rest_decimate(rest, decimate)
    check_recorded(recorded)
    ignored = [name for name, x in (("qd", qd), ("qdd", qdd)) if x is not None] if recorded == "ignore" else []
    if ignored:
        qd = qdd = None
    t_u, (q_u, tau_u, qd_u, qdd_u), rs = resample_uniform(t, q, tau, qd, qdd, rate=rate, method=method,
                                                          max_gap=max_gap)
    fs = rs["rate"]
    if cutoff is None:
        fc, cinfo = auto_cutoff(q_u, fs, band=band)
    else:
        if isinstance(cutoff, bool) or not np.isfinite(cutoff):
            raise DatasetError(f"cutoff must be a number of Hz, got {cutoff!r}")
        fc, cinfo = float(cutoff), {"rule": "given", "how": "given"}
    _check_cutoff(fs, fc)
    ftau, tinfo = _tau_cutoff(tau_u, fs, fc, tau_cutoff)
    top = max(fc, ftau or 0.0)
    if top >= 0.5 * fs / decimate:
        raise DatasetError(f"decimating {fs:g} Hz by {decimate} gives a Nyquist frequency of {0.5 * fs / decimate:g} "
                           f"Hz, not above the cutoff {top:g} Hz; use decimate <= {max(1, int(0.5 * fs / top - 1e-9))}")
    made = []
    if derivatives and (qd_u is None or qdd_u is None):
        q_f, qd_e, qdd_e = estimate_derivatives(q_u, fs, fc, order)
        made = [name for name, given in (("qd", qd_u), ("qdd", qdd_u)) if given is None]
        qd_u = qd_e if qd_u is None else lowpass(qd_u, fs, fc, order)
        qdd_u = qdd_e if qdd_u is None else lowpass(qdd_u, fs, fc, order)
    else:
        q_f = lowpass(q_u, fs, fc, order)
        qd_u = None if qd_u is None else lowpass(qd_u, fs, fc, order)
        qdd_u = None if qdd_u is None else lowpass(qdd_u, fs, fc, order)
    qd_rec, qdd_rec = (None if "qd" in made else qd_u), (None if "qdd" in made else qdd_u)   # the recorded ones
    check_fc = fc
    if (qd_rec is not None or qdd_rec is not None) and cutoff is not None:   # a cutoff above the motion's band
        try:                                                                 # lets noise into the comparison
            check_fc = min(fc, auto_cutoff(q_u, fs, band=band)[0])
        except DatasetError:
            pass
    mismatch = _check_recorded(q_f, qd_rec, qdd_rec, fs, check_fc, order, names)
    tau_f = None if tau_u is None else lowpass(tau_u, fs, ftau, order)
    arrays = {"t": t_u, "q": q_f, "qd": qd_u, "qdd": qdd_u, "tau": tau_f}
    arrays = {k: None if v is None else v[::decimate] for k, v in arrays.items()}
    fs_out = fs / decimate
    segs = rest_segments(arrays["qd"], fs_out, rest_speed, rest_duration) if arrays["qd"] is not None else []
    t_out = arrays["t"]
    rinfo = {"mode": rest, "speed": float(rest_speed), "min_duration": float(rest_duration),
             "segments_s": [[float(t_out[a]), float(t_out[b - 1])] for a, b in segs],
             "samples": int(sum(b - a for a, b in segs)), "detected": arrays["qd"] is not None}
    if rest == "trim" and segs:
        keep = np.ones(len(t_out), dtype=bool)
        for a, b in segs:
            keep[a:b] = False
        if not keep.any():
            raise DatasetError("the whole trajectory is at rest; nothing is left after trimming it")
        arrays = {k: None if v is None else v[keep] for k, v in arrays.items()}
    info = {"resample": rs, "cutoff_hz": fc, "cutoff": cinfo, "tau_cutoff_hz": ftau, "tau_cutoff": tinfo,
            "filter": "butterworth sosfiltfilt (zero phase), cubic-extrapolation padding", "order": int(order),
            "decimate": int(decimate), "rate": fs_out,
            "derivatives": {"estimated": made, "method": "central differences", "ignored": ignored,
                            "mismatch": mismatch},
            "rest": rinfo, "samples": len(arrays["t"])}
    return SignalResult(info=info, **arrays)


def _check_recorded(q: np.ndarray, qd: np.ndarray | None, qdd: np.ndarray | None, fs: float, fc: float,
                    order: int, names: list[str] | None) -> dict[str, list[float | None]]:
    """:func:`recorded_mismatch` of the recorded (filtered) ``qd``, ``qdd`` against the filtered ``q``'s.

    Both sides are compared below ``fc / 2`` (:data:`CHECK_BAND` of ``fc``: the cutoff, or the automatic one when a
    given cutoff is higher): there the positions' derivatives are accurate (the noise of a difference quotient
    grows with frequency, twice so for ``qdd``), while zeros, a unit, a sign or a scale are wrong at every
    frequency.

    Raises:
        DatasetError: a moving joint's mismatch above :data:`RECORDED_TOL`, naming the joint and the measure.
    """
    out: dict[str, list[float | None]] = {}
    if qd is None and qdd is None:
        return out
    band = lambda x: lowpass(x, fs, CHECK_BAND * fc, order)  # noqa: E731
    dq = np.gradient(q, 1.0 / fs, axis=0)
    units = {"qd": "velocities", "qdd": "accelerations"}
    for name, x in (("qd", qd), ("qdd", qdd)):
        if x is None:
            continue
        d = band(dq if name == "qd" else np.gradient(dq, 1.0 / fs, axis=0))
        x = band(x)
        e = out[name] = recorded_mismatch(x, d)
        bad = [(j, v) for j, v in enumerate(e) if v is not None and v > RECORDED_TOL]
        if bad:
            j, v = max(bad, key=lambda b: b[1])
            joint = repr(names[j]) if names is not None else f"index {j}"
            scale = float(_rms(x[:, j])) / max(float(_rms(d[:, j])), 1e-300)
            what = "the opposite sign" if v > 1.5 else "zeros" if np.all(np.abs(x[:, j]) < 1e-12) else \
                f"their rms {scale:.3g} times the derivative's: another unit or scale (degrees: 57.3; the motor " \
                "side: the ratio), a delay (a filtered velocity), or wrapped positions (unwrap a continuous joint's)"
            raise DatasetError(
                f"the recorded {units[name]} of joint {joint} disagree with the positions' rate of change (rms "
                f"difference {v:.0%} of their rms; {len(bad)} joint(s) in all): {what}? Fix the log, or ignore "
                "them and estimate them from the positions (import --recorded ignore; SignalOptions(recorded="
                "'ignore'))")
    return out
