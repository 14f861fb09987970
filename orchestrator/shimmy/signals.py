"""Signal names, the default step and the steering-wheel vibration metrics
of the shimmy system.

The metric the paper optimizes is the RMS of the steering-wheel rotational
acceleration in the 13-18 Hz shimmy band [rad/s^2]; the driver feels it at
highway speed when a wheel is out of balance.
"""

from __future__ import annotations

#: Shimmy band of the steering-wheel acceleration metric [Hz].
BAND_HZ = (13.0, 18.0)
#: Steering-wheel rotational acceleration [rad/s^2] (instance.variable).
ACCEL = "steering.steering_wheel_acceleration"
#: Steering torque the driver feels [N m] (instance.variable).
TORQUE = "steering.steering_torque"
#: Default communication step of the shipped system [s].
DEFAULT_STEP = 1e-3


def welch_psd(x, fs: float, nperseg: int, noverlap: int | None = None):
    """One-sided Welch power spectral density, numpy only.

    The same estimate as ``scipy.signal.welch(x, fs, window="hann",
    nperseg, noverlap, detrend="constant", scaling="density")`` (tested
    against it) without importing ``scipy.signal``, whose import costs
    seconds on a cold start of the command line.  Segments of ``nperseg``
    samples start every ``nperseg - noverlap`` samples (no padding), each
    has its mean removed and is weighted by the periodic Hann window
    ``w_n = 0.5 - 0.5 cos(2 pi n / nperseg)``::

        P(f_k) = c_k mean_s |sum_n w_n x_s,n e^(-2 pi i k n / nperseg)|^2 / (fs sum_n w_n^2)

    with ``c_k = 2`` except at 0 Hz and (``nperseg`` even) the Nyquist
    frequency, where ``c_k = 1``.

    Parameters
    ----------
    x : array_like
        Signal, uniformly sampled.
    fs : float
        Sampling frequency [Hz].
    nperseg : int
        Segment length [samples], ``2 <= nperseg <= len(x)``.
    noverlap : int, optional
        Overlap [samples] (default ``nperseg // 2``).

    Returns
    -------
    f : ndarray
        Frequencies [Hz], ``k fs / nperseg``.
    P : ndarray
        PSD [unit^2/Hz].
    """
    import numpy as np

    x = np.asarray(x, dtype=float)
    nperseg = int(nperseg)
    noverlap = nperseg // 2 if noverlap is None else int(noverlap)
    if not 2 <= nperseg <= x.size or not 0 <= noverlap < nperseg:
        raise ValueError(f"welch_psd: nperseg = {nperseg}, noverlap = {noverlap} for "
                         f"{x.size} samples: allowed 2 <= nperseg <= samples, "
                         "0 <= noverlap < nperseg")
    step = nperseg - noverlap
    starts = np.arange(0, x.size - nperseg + 1, step)
    seg = x[starts[:, None] + np.arange(nperseg)[None, :]]
    seg = seg - seg.mean(axis=1, keepdims=True)
    w = 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(nperseg) / nperseg)
    spec = np.fft.rfft(seg * w, axis=1)
    P = np.mean(spec.real ** 2 + spec.imag ** 2, axis=0) / (fs * np.sum(w * w))
    if nperseg % 2:
        P[1:] *= 2.0
    else:
        P[1:-1] *= 2.0
    return np.fft.rfftfreq(nperseg, 1.0 / fs), P


def band_metrics(t, accel, torque=None, band=BAND_HZ):
    """Steering-wheel vibration metrics.

    Method: Welch power spectral density of the steering-wheel rotational
    acceleration (Hann window, segments of ``min(N, 2 s)`` i.e. 0.5 Hz
    resolution, 50 % overlap, mean removed, one-sided); the band RMS is the
    square root of the PSD integrated (rectangle rule) over
    ``band[0] <= f <= band[1]``; the dominant frequency is the PSD peak
    above 1 Hz.  The torque RMS is over the whole record, mean included.
    """
    import numpy as np

    out = {"band_hz": list(band), "accel_band_rms_rad_s2": None, "dominant_frequency_hz": None,
           "accel_rms_rad_s2": None, "steering_torque_rms_Nm": None, "psd": None}
    if torque is not None and len(torque):
        out["steering_torque_rms_Nm"] = float(np.sqrt(np.mean(np.square(torque))))
    if accel is None or len(t) < 4:
        return out
    dt = float(t[1] - t[0])
    nper = int(min(len(accel), round(2.0 / dt)))
    f, P = welch_psd(accel, 1.0 / dt, nper, nper // 2)
    df = f[1] - f[0]
    m = (f >= band[0]) & (f <= band[1])
    out["accel_band_rms_rad_s2"] = float(np.sqrt(np.sum(P[m]) * df))
    out["accel_rms_rad_s2"] = float(np.sqrt(np.mean(np.square(accel))))
    hi = f > 1.0
    if np.any(hi) and np.any(P[hi] > 0):
        out["dominant_frequency_hz"] = float(f[hi][np.argmax(P[hi])])
    out["psd"] = (f, P)
    return out
