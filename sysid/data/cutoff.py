"""The automatic low-pass cutoff of measured positions, read from their spectrum.

Step 2 of :mod:`sysid.data.signals` (:func:`auto_cutoff`; :func:`sysid.data.signals.process_signals` calls it
unless a cutoff is given, on the positions and on the torque).

Per joint, the positions are detrended (straight line), weighted by a Kaiser window (``beta = 14``, side lobes
below -100 dB so the motion's leakage does not mask the noise floor) and their periodogram ``P(f)`` is taken
over the whole record. The noise floor ``N`` is the mean of ``P`` over the upper half of the Nyquist band
``[f_s/4, f_s/2]`` (the noise power per hertz). ``P`` is smoothed over third-octave bands (``S(f)`` = mean of
``P`` over ``[f 2^-1/6, f 2^1/6]``, at least one bin): white noise averages out, and so does a line spectrum
such as the quantization error of a periodic motion, while the motion's lines (few, at low frequency) stay
sharp. The motion is where ``S > snr * N`` (``snr = 100``, 20 dB: a periodogram bin of white noise exceeds
this with probability ``e^-100``; a component this close to the noise is not worth the noise a wider band lets
in). The motion's band edge ``f_j`` is the frequency below which all but ``energy = 1e-4`` of the motion's
velocity power ``sum (2 pi f)^2 P(f)`` lies (the RMS velocity beyond it is at most 1 % of the whole): a
precise encoder also sees small vibrations well above its noise floor, up to hundreds of hertz on a real arm,
which carry next to none of the motion. One cutoff serves all joints (the regressor couples them):
``f_c = max(margin * median_j f_j, 1.5 max_j f_j)``: the typical joint's edge with the full margin, and no
joint's band cut. One joint whose edge lies far above the others' (a light wrist that rings, an encoder whose
quantization reads as motion: the TX40's joint 6 at 90 Hz against 9 Hz for the arm) then sets the cutoff with
the smaller margin only (TX40: 135 Hz, where ``margin * max_j f_j`` gave 271 Hz and let every joint's
acceleration noise in) (``margin = 3``: the zero-phase order-4 Butterworth's gain
at ``f_c / 3`` is ``1 - 1.5e-4``, at ``f_c / 1.5`` 0.96), never above ``f_s / 5`` (sysid's former fixed
default, used as is when no joint rises above its noise floor or the motion reaches into the band the floor
was read from). Every per-joint edge is in ``info``; ``cutoff=`` overrides the rule. Given the excitation's
highest frequency (``band=``, e.g. ``H * f_0`` of a Fourier excitation), ``f_c = margin * band`` instead.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sysid.errors import DatasetError

__all__ = ["auto_cutoff"]

#: the cutoff stays at least this many times above every joint's band edge (gain 0.96 there).
_EDGE_MARGIN = 1.5
_KAISER_BETA = 14.0
_BAND_RATIO = 2.0 ** (1.0 / 6.0)     # a third-octave band, centred


def _band_mean(f: np.ndarray, P: np.ndarray, ratio: float) -> np.ndarray:
    """``P`` averaged over the band ``[f / ratio, f * ratio]`` around each frequency ``f`` (at least one bin)."""
    c = np.concatenate([[0.0], np.cumsum(P)])
    lo = np.searchsorted(f, f / ratio, side="left")
    hi = np.maximum(np.searchsorted(f, f * ratio, side="right"), lo + 1)
    return (c[hi] - c[lo]) / (hi - lo)


def _density(x: np.ndarray, rate: float, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One-sided power spectral density of ``x`` (T,) after a linear detrend and the window ``w`` (T,).

    ``P(f_k) = c |sum_i w_i x_i e^{-2 pi i k / N}|^2 / (f_s sum_i w_i^2)``, ``c = 2`` but at 0 and Nyquist;
    zero-padded to a fast FFT length ``N >= T`` (a finer grid of the same spectrum).
    """
    from scipy.fft import next_fast_len, rfft, rfftfreq

    T = len(x)
    s = np.arange(T, dtype=float) - 0.5 * (T - 1)
    x = x - x.mean() - s * (s @ x) / (s @ s)
    n = next_fast_len(T, real=True)
    P = np.abs(rfft(x * w, n=n)) ** 2 / (rate * (w @ w))
    P[1:n // 2 + (n % 2)] *= 2.0
    return rfftfreq(n, 1.0 / rate), P


def _band_edge(x: np.ndarray, rate: float, w: np.ndarray, snr: float, energy: float
               ) -> tuple[float | None, float | None, float]:
    """``(f_j, highest frequency above the floor, floor)`` of one joint's positions ``x`` (T,)."""
    f, P = _density(x, rate, w)
    floor = float(np.mean(P[f >= rate / 4]))
    if not floor > 0:                                     # an exactly constant joint: nothing to read
        return None, None, floor
    above = (_band_mean(f, P, _BAND_RATIO) > snr * floor) & (f > 0)
    if not above.any():
        return None, None, floor
    power = np.cumsum(np.where(above, P * f ** 2, 0.0))  # the velocity's, above the noise
    k = min(int(np.searchsorted(power, (1.0 - energy) * power[-1])), len(f) - 1)
    return float(f[k]), float(f[np.flatnonzero(above)[-1]]), floor


def auto_cutoff(q: np.ndarray, rate: float, *, snr: float = 100.0, margin: float = 3.0, energy: float = 1e-4,
                band: float | None = None) -> tuple[float, dict[str, Any]]:
    """The low-pass cutoff the positions call for: ``margin`` times the band edge of their motion.

    The rule (see the module docstring): per joint, among the frequencies where the
    third-octave-smoothed periodogram stands ``snr`` times above the noise floor (the mean level of
    ``[f_s/4, f_s/2]``), ``f_j`` is the one below which all but ``energy`` of their velocity power
    ``sum (2 pi f)^2 P(f)`` lies;
    ``f_c = min(max(margin * median_j f_j, 1.5 max_j f_j), f_s / 5)`` (over the joints with motion);
    ``f_s / 5`` also when no joint rises above its floor or the motion reaches ``f_s / 4``. With ``band`` (the
    excitation's known highest frequency [Hz]) the spectrum is not read: ``f_c = margin * band``.

    Args:
        q: ``(T, n)`` positions on a uniform grid.
        rate: sample rate ``f_s`` [Hz].
        snr: how far above the noise floor (power ratio) the motion must stand.
        margin: cutoff over band edge.
        energy: the fraction of the velocity power above the noise floor allowed beyond the band edge.
        band: known highest frequency of the motion [Hz], or ``None``.

    Returns:
        ``(cutoff_hz, info)`` with ``info = {"rule", "how", "band_hz", "per_joint_band_hz",
        "per_joint_top_hz", "noise_floor", "snr", "margin", "energy", "cap_hz"}`` (``per_joint_band_hz[j]``
        is ``f_j``, ``per_joint_top_hz[j]`` the highest frequency above the floor, both ``None`` for a joint
        without motion above its floor; ``noise_floor`` is in units^2/Hz).

    Raises:
        DatasetError: bad ``rate``, ``snr``, ``margin`` or ``band``, or fewer than 16 samples.
    """
    from scipy.signal.windows import kaiser

    if not (np.isfinite(rate) and rate > 0):
        raise DatasetError(f"rate must be a positive number of Hz, got {rate!r}")
    if not (snr > 1 and margin >= 1 and 0 <= energy < 1):
        raise DatasetError(f"auto_cutoff needs snr > 1, margin >= 1 and 0 <= energy < 1, got snr={snr!r}, "
                           f"margin={margin!r}, energy={energy!r}")
    cap = rate / 5.0
    base = {"rule": "spectrum", "snr": float(snr), "margin": float(margin), "energy": float(energy), "cap_hz": cap}
    if band is not None:
        if not (np.isfinite(band) and band > 0):
            raise DatasetError(f"band must be a positive number of Hz, got {band!r}")
        fc = margin * float(band)
        return fc, {**base, "rule": "known band", "how": f"{margin:g} x the given band {band:g} Hz",
                    "band_hz": float(band)}
    q = np.asarray(q, dtype=float)
    q = q[:, None] if q.ndim == 1 else q
    if q.shape[0] < 16:
        raise DatasetError(f"{q.shape[0]} samples are too few to read a spectrum from (need 16)")
    w = kaiser(q.shape[0], _KAISER_BETA, sym=False)
    edges, tops, floors = zip(*(_band_edge(np.ascontiguousarray(q[:, j]), rate, w, snr, energy)
                                for j in range(q.shape[1])))
    edges, tops, floors = list(edges), list(tops), list(floors)
    seen = [e for e in edges if e is not None]
    info = {**base, "per_joint_band_hz": edges, "per_joint_top_hz": tops, "noise_floor": floors}
    if not seen:
        return cap, {**info, "band_hz": None, "how": "no joint's motion rises above its noise floor: f_s/5"}
    edge, top_edge = float(np.median(seen)), max(seen)  # the typical joint's edge, and the highest one
    if top_edge >= rate / 4:
        return cap, {**info, "band_hz": top_edge, "how": "motion reaches the noise-floor band f_s/4: f_s/5"}
    fc, how = margin * edge, f"{margin:g} x median band edge {edge:.4g} Hz"
    if _EDGE_MARGIN * top_edge > fc:
        fc, how = _EDGE_MARGIN * top_edge, f"{_EDGE_MARGIN:g} x the highest band edge {top_edge:.4g} Hz"
    if fc > cap:
        return cap, {**info, "band_hz": edge, "how": how + ", capped at f_s/5"}
    return fc, {**info, "band_hz": edge, "how": how}
