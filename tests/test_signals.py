"""The numpy Welch estimate of orchestrator.shimmy.signals against
scipy.signal.welch (the independent implementation it replaces on the
command line's hot path), and the band metric on a closed-form signal."""

import math

import numpy as np
import pytest
from scipy.signal import welch

from orchestrator.shimmy.signals import band_metrics, welch_psd


@pytest.mark.parametrize("n, nperseg, noverlap", [(10001, 2000, 1000), (4097, 513, 256),
                                                  (100, 100, 50), (5000, 1001, 0),
                                                  (777, 64, 63)])
def test_welch_equals_scipy(n, nperseg, noverlap):
    """Same window, detrend, scaling and one-sided doubling: equal to
    round-off (1e-12 of the peak; measured below 2e-15)."""
    rng = np.random.default_rng(n)
    x = rng.standard_normal(n) + 3.0  # an offset, which detrend removes
    f, P = welch_psd(x, 1000.0, nperseg, noverlap)
    f2, P2 = welch(x, fs=1000.0, window="hann", nperseg=nperseg, noverlap=noverlap,
                   detrend="constant", scaling="density")
    assert np.array_equal(f, f2)
    assert np.max(np.abs(P - P2)) <= 1e-12 * np.max(P2)


def test_band_rms_of_a_sine():
    """A 15 Hz sine of amplitude a on whole periods: band RMS a / sqrt(2)
    (Parseval; the Hann window's leakage stays inside the 13-18 Hz band:
    its main lobe is +-1 Hz at the 0.5 Hz resolution, sidelobes < 1e-3 in
    power), dominant frequency 15 Hz."""
    h, a = 1e-3, 7.0
    t = np.arange(0, 10.0, h)
    m = band_metrics(t, a * np.sin(2 * math.pi * 15.0 * t), torque=np.full(t.size, 2.0))
    assert m["accel_band_rms_rad_s2"] == pytest.approx(a / math.sqrt(2), rel=1e-3)
    assert m["dominant_frequency_hz"] == pytest.approx(15.0)
    assert m["steering_torque_rms_Nm"] == pytest.approx(2.0)


def test_bad_segments_are_refused():
    with pytest.raises(ValueError, match="nperseg"):
        welch_psd(np.zeros(10), 1.0, 20)
    with pytest.raises(ValueError, match="noverlap"):
        welch_psd(np.zeros(10), 1.0, 4, 4)
