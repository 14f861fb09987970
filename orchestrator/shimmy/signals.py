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
    from scipy.signal import welch

    out = {"band_hz": list(band), "accel_band_rms_rad_s2": None, "dominant_frequency_hz": None,
           "accel_rms_rad_s2": None, "steering_torque_rms_Nm": None, "psd": None}
    if torque is not None and len(torque):
        out["steering_torque_rms_Nm"] = float(np.sqrt(np.mean(np.square(torque))))
    if accel is None or len(t) < 4:
        return out
    dt = float(t[1] - t[0])
    nper = int(min(len(accel), round(2.0 / dt)))
    f, P = welch(accel, fs=1.0 / dt, window="hann", nperseg=nper, noverlap=nper // 2,
                 detrend="constant", scaling="density")
    df = f[1] - f[0]
    m = (f >= band[0]) & (f <= band[1])
    out["accel_band_rms_rad_s2"] = float(np.sqrt(np.sum(P[m]) * df))
    out["accel_rms_rad_s2"] = float(np.sqrt(np.mean(np.square(accel))))
    hi = f > 1.0
    if np.any(hi) and np.any(P[hi] > 0):
        out["dominant_frequency_hz"] = float(f[hi][np.argmax(P[hi])])
    out["psd"] = (f, P)
    return out
