"""Road physics (fmus/road/road.py) against independent truth: the ISO 8608
class line (Welch PSD), the isotropic coherence model (scipy coherence),
closed-form and numerically integrated speed profiles, finite differences.

Statistics of the PSD and coherence checks
------------------------------------------
The profile is a sum of harmonics with *deterministic* amplitudes
``sqrt(2 Gd dn)`` and random phases, so the periodogram of a long profile
has no chi-square scatter of its own: what scatters is the Welch estimate
of one segment (neighbouring lines inside the Hann window's main lobe
interfere with random phases).  Averaging K = 47 half-overlapping segments
(40 km at dx = 0.1 m, 2^14 points per segment, df = 0.61e-3 cycle/m) and the
bins of a third-octave band (5 bins in the lowest band 0.0126 cycle/m,
hundreds in the highest) leaves a spread of a few tenths of a dB: over 20
seeds x classes A and H the worst band deviation measured 0.42 dB (mean of
the per-run worst 0.29 dB), well inside the +-1.5 dB of the issue.  The
right track of the coherent mode mixes two spectra per line
(``|g e^{i p1} + sqrt(1-g^2) e^{i p2}|^2`` has mean 1 but scatters), which
is why it is checked too.

The magnitude-squared coherence estimated from K independent segments is
biased upwards, E[C_hat] ~ C + (1 - C)^2 / K (1/K for independent tracks),
with a standard deviation of about sqrt(2 C / K) (1 - C) per bin, at most
0.08 for K = 47 (at C = 1/3).  The band average over >= 5 partly
correlated bins brings it under 0.05; the tolerance is 0.06 absolute on
the band mean against ``g^2 + (1 - g^2)^2 / K``.  Measured worst over the
same 40 runs: 0.040.
"""

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.signal import coherence, welch

from fmus.road.road import (
    GD_N0,
    N_MAX,
    N_MIN,
    RoadError,
    RoadProfile,
    SpeedProfile,
    class_psd,
    coherence_model,
)

LONG = 40000.0  # m
DX = 0.1        # m, Nyquist 5 cycle/m > N_MAX
NPERSEG = 2 ** 14
K_SEGMENTS = 2 * (int(LONG / DX) // NPERSEG) - 1  # 50 % overlap


def third_octave_bands():
    """Base-10 third-octave bands (centre, lower, upper) inside the ISO band."""
    out = []
    for i in range(-25, 10):
        fc = 10.0 ** (i / 10.0)
        lo, hi = fc * 10 ** -0.05, fc * 10 ** 0.05
        if lo >= N_MIN and hi <= N_MAX:
            out.append((fc, lo, hi))
    return out


BANDS = third_octave_bands()


@pytest.fixture(scope="module")
def long_roads():
    """Long coherent profiles of two classes (built once, ~0.1 s each)."""
    return {c: RoadProfile(c, seed, LONG, DX, "coherent", 1.5)
            for c, seed in (("A", 11), ("H", 12), ("D", 13))}


def band_deviation_db(z, road_class, dx):
    f, P = welch(z, fs=1.0 / dx, nperseg=NPERSEG, axis=0)
    G = class_psd(road_class, f)
    dev = []
    for fc, lo, hi in BANDS:
        m = (f >= lo) & (f < hi)
        dev.append(10.0 * np.log10(P[m].mean(axis=0) / G[m].mean()))
    return np.array(dev)


def test_class_values_pinned():
    """Geometric-mean Gd(n0) of physics.md, in m^3 (1e-6 m^3 units)."""
    table = dict(A=16, B=64, C=256, D=1024, E=4096, F=16384, G=65536, H=262144)
    for c, v in table.items():
        assert GD_N0[c] == pytest.approx(v * 1e-6, rel=1e-15)
        assert class_psd(c, 0.1) == pytest.approx(v * 1e-6, rel=1e-15)
    # w = 2: one decade in n is two decades in Gd; zero outside the band.
    assert class_psd("C", 1.0) == pytest.approx(256e-6 / 100, rel=1e-12)
    assert class_psd("C", [N_MIN / 2, 2 * N_MAX]).tolist() == [0.0, 0.0]
    assert class_psd("none", 0.1) == 0.0
    with pytest.raises(RoadError, match="road_class = 'Z'"):
        class_psd("Z", 0.1)


def test_band_covered():
    assert len(BANDS) == 24
    assert BANDS[0][1] < 1.03 * N_MIN and BANDS[-1][2] > 0.99 * N_MAX


@pytest.mark.parametrize("road_class", ["A", "H", "D"])
def test_welch_psd_follows_class_line(long_roads, road_class):
    """Third-octave band averages of the Welch PSD within +-1.5 dB of the
    class line over the whole ISO band, both tracks."""
    road = long_roads[road_class]
    dev = band_deviation_db(road.z, road_class, road.dx)
    assert np.all(np.abs(dev) <= 1.5), dev
    # What was measured (for the report); the estimate is far tighter.
    assert np.abs(dev).max() < 0.75, dev


def test_variance_is_integral_of_psd(long_roads):
    """Parseval: var(z) = sum of A_k^2 / 2 = integral of Gd over the band
    (rectangle rule on the lines k / L, error O(dn / n_min))."""
    road = long_roads["D"]
    exact = GD_N0["D"] * 0.1 ** 2 * (1.0 / N_MIN - 1.0 / N_MAX)
    var = road.z.var(axis=0)
    assert var[0] == pytest.approx(np.sum(class_psd("D", road.lines)) / road.length, rel=1e-9)
    assert var == pytest.approx([exact, exact], rel=0.05)


def coherence_bands(road):
    f, C = coherence(road.z[:, 0], road.z[:, 1], fs=1.0 / road.dx, nperseg=NPERSEG)
    est, model = [], []
    for fc, lo, hi in BANDS:
        m = (f >= lo) & (f < hi)
        g2 = coherence_model(f[m], road.track_width) ** 2
        est.append(C[m].mean())
        model.append(np.mean(g2 + (1.0 - g2) ** 2 / K_SEGMENTS))
    return np.array(est), np.array(model)


@pytest.mark.parametrize("track_width", [1.5, 0.8])
def test_coherence_follows_isotropic_model(long_roads, track_width):
    road = long_roads["A"] if track_width == 1.5 else RoadProfile("A", 5, LONG, DX,
                                                                  "coherent", track_width)
    est, model = coherence_bands(road)
    assert np.all(np.abs(est - model) <= 0.06), np.c_[est, model]
    # The model spans the whole range: ~1 at the long waves, ~0 at the short.
    assert est[0] > 0.9 and est[-1] < 0.06


def test_independent_tracks_have_low_coherence():
    road = RoadProfile("A", 11, LONG, DX, "independent", 1.5)
    est, _ = coherence_bands(road)
    # Expected 1 / K = 0.021 (estimator bias of uncorrelated signals).
    assert np.all(est < 0.06), est
    assert est.mean() < 1.6 / K_SEGMENTS
    # The left track does not depend on the coherence mode.
    coh = RoadProfile("A", 11, 2000.0, DX, "coherent", 1.5)
    ind = RoadProfile("A", 11, 2000.0, DX, "independent", 1.5)
    np.testing.assert_array_equal(coh.z[:, 0], ind.z[:, 0])
    assert not np.allclose(coh.z[:, 1], ind.z[:, 1])


def test_coherence_model_limits():
    assert coherence_model(0.0, 1.5) == 1.0
    assert coherence_model(1e-6, 1.5) == pytest.approx(1.0, abs=1e-8)
    # x K1(x) at x = 1: 0.6019 (Abramowitz & Stegun table 9.8: e^x K1 = 1.6362).
    assert coherence_model(1.0 / (2 * math.pi), 1.0) == pytest.approx(1.636153 / math.e, 1e-6)


# ------------------------------------------------------------ evaluation
@pytest.fixture(scope="module")
def road():
    return RoadProfile("D", 3, 1000.0, 0.05, "coherent", 1.5)


def test_rate_is_derivative_of_height(road):
    """The slope is the exact derivative of the interpolated height: equal
    to a central difference of it (O(delta^2) error), anywhere in a cell,
    including across nodes and the wrap point."""
    x = np.r_[np.random.default_rng(0).uniform(-50.0, 2500.0, 2000),
              np.arange(10) * road.dx, road.length - 1e-3, road.length]
    # delta small: a difference straddling a node sees the jump of z''
    # (Hermite is C1), an O(delta) error; elsewhere it is O(delta^2).
    delta = 1e-6
    z, dz = road.evaluate(x)
    zp, _ = road.evaluate(x + delta)
    zm, _ = road.evaluate(x - delta)
    fd = (zp - zm) / (2 * delta)
    assert np.abs(fd - dz).max() <= 1e-6 * np.abs(road.dz).max()
    # Heights and slopes are continuous at the nodes (Hermite, C1).
    xn = np.arange(1, 200) * road.dx
    zl, dl = road.evaluate(xn - 1e-9)
    zr, dr = road.evaluate(xn + 1e-9)
    assert np.abs(zl - zr).max() < 3e-9 * np.abs(road.dz).max()  # = slope * 2e-9
    assert np.abs(dl - dr).max() < 1e-6 * np.abs(road.dz).max()


def test_scalar_evaluation_equals_vector(road):
    x = np.random.default_rng(1).uniform(-100.0, 3000.0, 500)
    z, dz = road.evaluate(x)
    s = np.array([road.evaluate_scalar(float(xi)) for xi in x])
    np.testing.assert_allclose(s[:, :2], z, rtol=0, atol=1e-15)
    np.testing.assert_allclose(s[:, 2:], dz, rtol=0, atol=1e-15)


def test_interpolant_matches_harmonic_sum(road):
    """The grid interpolant vs the harmonic sum it samples, evaluated
    directly (the slow per-step method the grid replaces)."""
    k, n, h_l, h_r = road._spectra()
    x = np.random.default_rng(2).uniform(0.0, road.length, 200)
    e = np.exp(2j * np.pi * np.outer(x, n))
    z, dz = road.evaluate(x)
    np.testing.assert_allclose(z[:, 0], np.real(e @ h_l), atol=1e-3 * road.z[:, 0].std())
    np.testing.assert_allclose(z[:, 1], np.real(e @ h_r), atol=1e-3 * road.z[:, 1].std())
    np.testing.assert_allclose(dz[:, 0], np.real(e @ (2j * np.pi * n * h_l)),
                               atol=2e-2 * road.dz[:, 0].std())
    # On the nodes height and slope are exact.
    xn = np.arange(0, 400, 7) * road.dx
    zn, dzn = road.evaluate(xn)
    en = np.exp(2j * np.pi * np.outer(xn, n))
    np.testing.assert_allclose(zn[:, 0], np.real(en @ h_l), atol=1e-12)
    np.testing.assert_allclose(dzn[:, 0], np.real(en @ (2j * np.pi * n * h_l)), atol=1e-10)


def test_periodic_and_spacing_independent(road):
    x = np.linspace(0.0, 50.0, 101)
    z0, d0 = road.evaluate(x)
    z1, d1 = road.evaluate(x + road.length)
    np.testing.assert_allclose(z1, z0, atol=1e-12)
    np.testing.assert_allclose(d1, d0, atol=1e-9)
    coarse = RoadProfile("D", 3, 1000.0, 0.1, "coherent", 1.5)
    np.testing.assert_allclose(coarse.z, road.z[::2], atol=1e-14)


def test_flat_road():
    r = RoadProfile("none", 0, 200.0, 0.1)
    assert np.all(r.z == 0.0) and np.all(r.dz == 0.0)


@pytest.mark.parametrize("kwargs, match", [
    (dict(road_class="Z"), "road_class = 'Z'"),
    (dict(coherence="partial"), "coherence = 'partial'"),
    (dict(length=50.0), "profile_length = 50.0"),
    (dict(spacing=0.5), "profile_spacing = 0.5"),
    (dict(track_width=0.0), "track_width = 0.0"),
])
def test_bad_road_parameters(kwargs, match):
    with pytest.raises(RoadError, match=match):
        RoadProfile(**kwargs)


# --------------------------------------------------------- speed profile
def test_ramp_distance_closed_form_and_integral():
    v0, v1, a, tr, t0 = 40 / 3.6, 140 / 3.6, 1.25, 2.0, 0.5
    sp = SpeedProfile("ramp", 0.0, v0, v1, a, tr, t0)
    T = (v1 - v0) / a
    assert sp.ramp_end_time == pytest.approx(tr + T)
    assert sp.ramp_distance == pytest.approx((v1 ** 2 - v0 ** 2) / (2 * a), rel=1e-14)
    # Distance = integral of v from the start time (scipy.quad, breakpoints).
    for t in (0.5, 1.0, 2.0, 5.0, tr + T, tr + T + 7.3, 60.0):
        ref, _ = quad(sp.speed, t0, t, points=[tr, tr + T], limit=200, epsabs=1e-12)
        assert sp.distance(t) == pytest.approx(ref, rel=1e-12, abs=1e-12)
    assert sp.distance(tr + T) - sp.distance(tr) == pytest.approx(sp.ramp_distance, rel=1e-13)
    assert sp.speed(1.0) == v0 and sp.speed(tr + T + 1.0) == v1
    assert sp.speed(tr + 4.0) == pytest.approx(v0 + 4.0 * a)
    assert sp.acceleration(1.0) == 0.0 and sp.acceleration(tr + 1.0) == a
    assert sp.acceleration(tr + T + 1e-9) == 0.0
    # Deceleration ramps are allowed (negative acceleration).
    dec = SpeedProfile("ramp", 0.0, v1, v0, -2.0)
    t_dec = (v1 - v0) / 2.0
    assert dec.distance(100.0) == pytest.approx((v1 ** 2 - v0 ** 2) / 4.0 + v0 * (100.0 - t_dec),
                                                rel=1e-14)


def test_distance_does_not_depend_on_step_splitting():
    """Absolute times, no running sum: n*h and the sum of many steps agree."""
    sp = SpeedProfile("ramp", 0.0, 10.0, 30.0, 0.7)
    h = 1e-3
    t_sum = 0.0
    for _ in range(20000):
        t_sum += h
    assert sp.distance(20000 * h) == pytest.approx(sp.distance(t_sum), abs=1e-9)
    ref, _ = quad(sp.speed, 0.0, 20.0, points=[20 / 0.7])
    assert sp.distance(20.0) == pytest.approx(ref, rel=1e-13)


def test_constant_speed():
    sp = SpeedProfile("constant", 100 / 3.6, start_time=3.0)
    assert sp.distance(3.0) == 0.0
    assert sp.distance(13.0) == pytest.approx(1000 / 3.6, rel=1e-15)
    assert sp.acceleration(5.0) == 0.0 and sp.speed(-1.0) == 100 / 3.6


@pytest.mark.parametrize("kwargs, match", [
    (dict(mode="ramp", v_start=10.0, v_end=30.0, acceleration=0.0), "acceleration = 0.0"),
    (dict(mode="ramp", v_start=10.0, v_end=30.0, acceleration=-1.0), "acceleration = -1.0"),
    (dict(mode="ramp", v_start=30.0, v_end=10.0, acceleration=1.0), "allowed acceleration < 0"),
    (dict(mode="constant", speed=-1.0), "speed = -1.0"),
    (dict(mode="ramp", v_start=-1.0, v_end=3.0, acceleration=1.0), "v_start = -1.0"),
    (dict(mode="cruise"), "speed_mode = 'cruise'"),
])
def test_bad_speed_profiles(kwargs, match):
    with pytest.raises(RoadError, match=match):
        SpeedProfile(**kwargs)


def test_equal_ramp_speeds_is_constant():
    sp = SpeedProfile("ramp", 0.0, 20.0, 20.0, 0.0)
    assert sp.distance(10.0) == 200.0 and sp.acceleration(1.0) == 0.0
