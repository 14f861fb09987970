"""The chassis-dynamometer run-up (seed paper section 4.1, Figures 3-5) and
the 120 km/h ISO D case (Figure 10), co-simulated through the FMUs.

Run-up
------
The shipped shimmy system (suspension, two tires, road, steering FMUs,
:func:`orchestrator.shimmy.system.shimmy_system`) on a flat road (road class
``"none"``: the dynamometer rollers), hands off, with a static unbalance on
the left wheel.  The Road FMU's speed ramp drives it:

* ``settle_s`` = 2 s at 40 km/h (the hands-off steer mode is only lightly
  damped at low speed, see ``shimmy stability``, so its start transient
  decays slowly; the analysis starts after it and at a wheel-order
  frequency it rejects);
* 40 -> 140 km/h at a constant acceleration, :data:`DEFAULT_ACCELERATION`
  = 0.75 m/s2 (2.7 km/h per s; 37.0 s of ramp).  The paper does not give
  its rate.  At 0.75 m/s2 the wheel-order frequency sweeps at
  ``a / (2 pi r_roll)`` = 0.38 Hz/s, slow against the steer resonance
  (half-power bandwidth about 4 Hz, i.e. it takes 11 s to cross it): the
  tracked amplitude is the quasi-stationary one within 1 % (checked against
  :func:`linear_order_response`);
* ``hold_s`` = 0.5 s at 140 km/h.

Unbalance: the added mass ``m`` [g] (the Tire FMU's ``unbalance_mass`` is
in grams) at angle 0 on the left wheel, plus a residual unbalance ``r``
(:data:`DEFAULT_RESIDUAL_G` = 7 g: the workshop balancing tolerance per
flange, physics.md section 4) on the same wheel, 90 deg away (a residual sits
at an arbitrary angle; 90 deg is the neutral choice between adding and
cancelling).  Two static masses on one wheel at one radius are one static
unbalance: ``m_eff = sqrt(m^2 + r^2)`` at the angle ``atan2(r, m)``, which is
what the FMU gets.  So the 0 g run shows the residual response (as the
paper's 0 g run does) instead of an identically zero record; with
``residual_g = 0`` every response is exactly proportional to ``m``.

Signal processing (the paper's 24 channels at 160 Hz, 0.0195 Hz):

* ``steering.steering_wheel_acceleration`` [rad/s2] is recorded every
  communication step (1 kHz at the default 1 ms) and resampled to 160 Hz by
  :func:`resample` (``scipy.signal.resample_poly`` with its Kaiser-window
  anti-aliasing FIR, ratio 4/25 at 1 kHz; a 15 Hz sine keeps its amplitude
  within 0.1 %);
* spectrum (:func:`spectrum`): 8192-point FFT at 160 Hz, i.e. a resolution
  of 160 / 8192 = 0.01953 Hz; uniform window over the run-up (a transient;
  Hann for the stationary ISO D case), amplitude-corrected
  (``2 |X| / sum(w)``: a stationary sine of amplitude A reads A); a record
  shorter than 8192 samples (the 40 s run has about 6300) is zero-padded,
  a longer one is averaged over 8192-sample segments (RMS average);
* speed-frequency contour (Campbell / waterfall, :func:`campbell`):
  short-time amplitude spectra (Hann, 2 s segments, 0.25 s hop), each at
  the speed of its segment centre, with the wheel order ``f = V / (2 pi
  r_roll)`` overlaid (``r_roll = tire.rolling_radius_m`` = 0.313 m: 15.5 Hz
  at 110 km/h), like the paper's Figure 4;
* first-order tracking (:func:`order_track`): sliding-window Fourier
  coefficient at the instantaneous wheel phase ``phi(t) = integral V / r_roll
  dt`` (from the recorded vehicle speed, as a tachometer would give it)::

      c(t) = 2 sum_k w_k x(t_k) exp(-i phi(t_k)) / sum_k w_k

  over a Hann window ``w`` of ``window_s`` = 1 s centred on ``t``.  For
  ``x = A cos(phi + theta)`` it returns ``A exp(i theta)``; the other orders
  and the ``2 phi`` image fall in the window's side lobes (>= 5.6 Hz away
  at 40 km/h, i.e. more than 5 bins).  ``|c|`` against the speed is the
  paper's Figure 5;
* peak per mass: the largest tracked amplitude (parabolic refinement on the
  0.5 km/h grid), its speed and its wheel-order frequency.

Linearity and softening
-----------------------
The model is linear: the wheel-order response is proportional to the
unbalance (force ``m r_u Omega^2``) and its peak speed does not depend on
``m``.  The paper sees the peak move to lower speed as ``m`` grows and
blames nonlinear (softening) stiffness.  ``softening = COEFF`` [1/mm] makes
the lower-arm rear (G) bush fore-aft stiffness amplitude dependent, by
equivalent linearization per run::

    k_eff = k_0 / (1 + COEFF * a),

``a`` [mm] the largest wheel-order fore-aft amplitude of the unbalanced
wheel centre (``suspension.x_left``) over the run.  :func:`equivalent_stiffness`
iterates ``k_{n+1} = k_0 / (1 + COEFF a(k_n))`` with ``a(k)`` from the
quasi-stationary linear response (:func:`linear_order_response`, transfer
evaluation, a few ms per speed); ``a`` grows as ``k`` falls, so the
sequence decreases monotonically to the fixed point.  The run is then
co-simulated with ``k_eff`` (the damping of the bush follows its
stiffness, ``C = loss_factor K / (2 pi f_ref)``).  Larger masses vibrate
more, soften the bush more, and lower the mode frequencies: the peak moves
to lower speed.

120 km/h ISO D case
-------------------
:func:`iso_d_case`: constant 120 km/h, ISO 8608 class D random road, no
steering input (the paper's numerical case), steering-wheel rotational
acceleration at 160 Hz, its spectrum (as above) and its 13-18 Hz band RMS
(:func:`orchestrator.shimmy.signals.band_metrics`, the main job's metric).
:func:`compare_spectra` runs it for two vehicle data sets (before/after an
optimization); :mod:`orchestrator.report.runup_plots` draws the study's
figures (Figures 3-5 and both spectra of Figure 10).
"""

from __future__ import annotations

import math
import time as _time
from fractions import Fraction

import numpy as np

from orchestrator.shimmy.signals import ACCEL, BAND_HZ, DEFAULT_STEP, TORQUE

__all__ = ["DEFAULT_MASSES_G", "DEFAULT_ACCELERATION", "DEFAULT_RESIDUAL_G", "FS_OUT",
           "NFFT", "SOFTENING_KEY", "wheel_order_hz", "resample", "spectrum", "order_track",
           "track_vs_speed", "peak", "campbell", "effective_unbalance", "runup_case",
           "runup_args", "linear_order_response", "equivalent_stiffness", "softened_vehicle",
           "runup_study", "iso_d_case", "compare_spectra", "RunupError"]

DEFAULT_MASSES_G = (0.0, 20.0, 40.0, 60.0, 80.0)
V_START_KMH, V_END_KMH = 40.0, 140.0
#: Ramp acceleration [m/s2] (40 -> 140 km/h in 37.0 s).  Not given by the paper.
DEFAULT_ACCELERATION = 0.75
#: Residual static unbalance [g] on the unbalanced wheel, 90 deg from the added
#: mass (workshop tolerance, physics.md section 4).
DEFAULT_RESIDUAL_G = 7.0
DEFAULT_SETTLE_S = 2.0
DEFAULT_HOLD_S = 0.5
FS_OUT = 160.0          # [Hz] the paper's sampling frequency
NFFT = 8192             # 160 / 8192 = 0.01953 Hz
TRACK_WINDOW_S = 1.0
SPEED_GRID_KMH = 0.5
#: The softening element: data-set key and component (G bush fore-aft).
SOFTENING_KEY = ("bushings.lower_arm_rear.translational_N_per_m", 0)

SPEED = "road.vehicle_speed"
X_WHEEL = "suspension.x_left"
RECORDED = (ACCEL, SPEED, X_WHEEL, TORQUE)


class RunupError(ValueError):
    """A run-up request that cannot be run (bad masses, acceleration, ...)."""


# ------------------------------------------------------------ signal tools
def wheel_order_hz(speed_mps, r_roll=0.313):
    """Wheel-order (first-order) frequency ``V / (2 pi r_roll)`` [Hz]."""
    return np.asarray(speed_mps, dtype=float) / (2.0 * math.pi * r_roll)


def resample(t, x, fs_out=FS_OUT):
    """Resample the uniform record ``x(t)`` to ``fs_out`` [Hz] with an
    anti-aliasing polyphase FIR (``scipy.signal.resample_poly``, Kaiser
    window, beta 5).  Returns ``(t_out, x_out)``, ``t_out = t[0] + n /
    fs_out``.  Several signals: ``x`` of shape (n,) or (n, k)."""
    from scipy.signal import resample_poly

    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if t.size < 2:
        raise RunupError("resample: needs at least 2 samples")
    fs_in = 1.0 / float(np.median(np.diff(t)))
    ratio = Fraction(fs_out / fs_in).limit_denominator(10000)
    up, down = ratio.numerator, ratio.denominator
    y = resample_poly(x, up, down, axis=0)
    # resample_poly keeps ceil(n up / down) samples; drop those past the record
    n = int(math.floor((t[-1] - t[0]) * fs_out + 1e-9)) + 1
    y = y[:n]
    return t[0] + np.arange(len(y)) / fs_out, y


def spectrum(x, fs=FS_OUT, nfft=NFFT, window="hann"):
    """Amplitude spectrum (amplitude-corrected, ``2 |X| / sum(w)``: a
    stationary sine of amplitude A reads A at its line) with an
    ``nfft``-point FFT: resolution ``fs / nfft`` (0.01953 Hz for 8192 points
    at 160 Hz).  Shorter records are zero-padded to ``nfft``; longer ones
    are split into ``nfft``-sample segments (50 % overlap) whose powers are
    averaged.  Mean removed.  ``window``: ``"hann"`` (stationary records,
    the ISO D case) or ``"boxcar"`` (a run-up is a transient: a Hann window
    over the whole record would weight the middle speeds and bias the peak
    to lower frequencies).  Returns ``(f, amplitude)``."""
    x = np.asarray(x, dtype=float)
    x = x - x.mean()
    n = len(x)
    if n <= nfft:
        segs = [x]
    else:
        hop = nfft // 2
        segs = [x[i:i + nfft] for i in range(0, n - nfft + 1, hop)]
    power = np.zeros(nfft // 2 + 1)
    for s in segs:
        w = np.hanning(len(s)) if window == "hann" else np.ones(len(s))
        X = np.fft.rfft(s * w, nfft)
        amp = 2.0 * np.abs(X) / w.sum()
        power += amp ** 2
    f = np.fft.rfftfreq(nfft, 1.0 / fs)
    return f, np.sqrt(power / len(segs))


def _cumulative_phase(t, speed, r_roll):
    from scipy.integrate import cumulative_trapezoid

    return cumulative_trapezoid(np.asarray(speed, float) / r_roll, t, initial=0.0)


def order_track(t, x, phase, window_s=TRACK_WINDOW_S):
    """Sliding-window Fourier coefficient of ``x`` at the phase ``phase(t)``
    [rad] (uniform ``t``): ``c = 2 sum w x exp(-i phase) / sum w`` over a
    Hann window of ``window_s`` centred on each sample.  Returns the complex
    ``c`` per sample (NaN where the window does not fit in the record)."""
    t = np.asarray(t, float)
    dt = float(t[1] - t[0])
    m = max(3, int(round(window_s / dt)) | 1)  # odd length
    w = np.hanning(m + 2)[1:-1]
    w = w / w.sum()
    z = np.asarray(x, float) * np.exp(-1j * np.asarray(phase, float))
    c = 2.0 * np.convolve(z, w[::-1], mode="same")
    h = m // 2
    c[:h] = np.nan
    c[len(c) - h:] = np.nan
    return c


def track_vs_speed(t, x, speed_mps, r_roll, t_min=None, grid_kmh=SPEED_GRID_KMH,
                   window_s=TRACK_WINDOW_S, v_range_kmh=None):
    """First-order tracking: ``(speeds_kmh, amplitude)`` of the wheel-order
    component of ``x`` against the vehicle speed, on a ``grid_kmh`` grid of
    the speeds reached (while the speed increases) after ``t_min``."""
    t = np.asarray(t, float)
    v = np.asarray(speed_mps, float)
    phase = _cumulative_phase(t, v, r_roll)
    c = order_track(t, x, phase, window_s)
    ok = np.isfinite(c)
    if t_min is not None:
        ok &= t >= t_min
    vk = v * 3.6
    # strictly increasing part (the ramp)
    ok[1:] &= np.diff(vk) > 0
    ok[0] = False
    if ok.sum() < 2:
        return np.array([]), np.array([])
    vv, aa = vk[ok], np.abs(c[ok])
    lo, hi = vv.min(), vv.max()
    if v_range_kmh is not None:
        lo, hi = max(lo, v_range_kmh[0]), min(hi, v_range_kmh[1])
    grid = np.arange(math.ceil(lo / grid_kmh) * grid_kmh, hi + 1e-9, grid_kmh)
    return grid, np.interp(grid, vv, aa)


def peak(x, y):
    """``(x_peak, y_peak)`` of the largest ``y`` with a parabolic refinement
    through its neighbours (the grid point itself at an end)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.size == 0:
        return None, None
    i = int(np.nanargmax(y))
    if 0 < i < len(y) - 1:
        y0, y1, y2 = y[i - 1], y[i], y[i + 1]
        den = y0 - 2 * y1 + y2
        if den < 0:
            d = 0.5 * (y0 - y2) / den
            h = x[i + 1] - x[i]
            return float(x[i] + d * h), float(y1 - 0.25 * (y0 - y2) * d)
    return float(x[i]), float(y[i])


def campbell(t, x, speed_mps, fs=FS_OUT, segment_s=2.0, hop_s=0.25, nfft=1024):
    """Speed-frequency map: short-time amplitude spectra (Hann, amplitude
    corrected) of ``segment_s`` every ``hop_s``.  Returns ``(f, speeds_kmh,
    A)`` with ``A[i_segment, i_f]``."""
    x = np.asarray(x, float)
    n = int(round(segment_s * fs))
    hop = max(1, int(round(hop_s * fs)))
    w = np.hanning(n)
    starts = range(0, len(x) - n + 1, hop)
    rows, speeds = [], []
    for s in starts:
        seg = x[s:s + n]
        X = np.fft.rfft((seg - seg.mean()) * w, max(nfft, n))
        rows.append(2.0 * np.abs(X) / w.sum())
        speeds.append(3.6 * float(np.mean(np.asarray(speed_mps)[s:s + n])))
    f = np.fft.rfftfreq(max(nfft, n), 1.0 / fs)
    return f, np.array(speeds), np.array(rows)


# ----------------------------------------------------------------- the case
def effective_unbalance(added_g, residual_g=DEFAULT_RESIDUAL_G):
    """``(m_eff [g], phase [rad])`` of the added mass at angle 0 plus the
    residual at 90 deg on the same wheel and radius."""
    m, r = float(added_g), float(residual_g)
    return math.hypot(m, r), (math.atan2(r, m) if (m or r) else 0.0)


def _tire_params(vehicle):
    from orchestrator.shimmy.parameters import component_parameters

    p = component_parameters("Tire", vehicle)
    return float(p["tire.rolling_radius_m"]), float(p["unbalance.radius_m"])


def softened_vehicle(vehicle, scale, key=SOFTENING_KEY):
    """A copy of ``vehicle`` (None: shipped) with the softening element's
    stiffness multiplied by ``scale``."""
    from fmus.suspension.vehicle import get, load_vehicle, set_value

    veh = vehicle if vehicle is not None else load_vehicle(None)
    name, idx = key
    value = [float(x) for x in get(veh, name)]
    value[idx] *= float(scale)
    return set_value(veh, name, value)  # a validated copy


def runup_args(fmu_paths, vehicle=None, unbalance_g=40.0, residual_g=DEFAULT_RESIDUAL_G,
               acceleration=DEFAULT_ACCELERATION, step=DEFAULT_STEP, softening=None,
               v_start_kmh=V_START_KMH, v_end_kmh=V_END_KMH, settle_s=DEFAULT_SETTLE_S,
               hold_s=DEFAULT_HOLD_S, softening_speeds_kmh=None, algorithm=None,
               extrapolation=None):
    """The (picklable) argument dict of :func:`runup_case`."""
    return {"fmu_paths": {k: str(v) for k, v in dict(fmu_paths).items()},
            "vehicle": vehicle, "unbalance_g": float(unbalance_g),
            "residual_g": float(residual_g), "acceleration": float(acceleration),
            "step": float(step), "softening": None if softening is None else float(softening),
            "v_start_kmh": float(v_start_kmh), "v_end_kmh": float(v_end_kmh),
            "settle_s": float(settle_s), "hold_s": float(hold_s),
            "softening_speeds_kmh": softening_speeds_kmh, "algorithm": algorithm,
            "extrapolation": extrapolation}


def runup_case(args):
    """One run-up (one unbalance mass), co-simulated; a pure top-level
    function (the task of the distributed sweep).

    ``args``: :func:`runup_args`.  Returns a dict with ``unbalance_g``,
    ``effective_unbalance_g``, ``t160`` / ``accel160`` / ``speed160_kmh`` /
    ``x_wheel160`` (160 Hz records), ``tracking`` (``speeds_kmh``,
    ``amplitude`` [rad/s2], ``x_amplitude_mm``), ``peak_speed_kmh``,
    ``peak_frequency_hz``, ``peak_amplitude``, ``spectrum_peak_hz``,
    ``band_rms_rad_s2``, ``k_scale`` (softening), ``complete``,
    ``failure``, ``wall_s``."""
    from orchestrator.cosim.master import DEFAULT_ALGORITHM, DEFAULT_EXTRAPOLATION, Master
    from orchestrator.cosim.system import Experiment
    from orchestrator.shimmy.system import case_parameters, shimmy_system

    a = dict(args)
    accel = a["acceleration"]
    v0, v1 = a["v_start_kmh"], a["v_end_kmh"]
    if not (accel > 0 and math.isfinite(accel)):
        raise RunupError(f"acceleration = {accel!r} m/s2: allowed > 0")
    if not 0 < v0 < v1:
        raise RunupError(f"speeds {v0!r} -> {v1!r} km/h: allowed 0 < start < end")
    vehicle = a.get("vehicle")
    k_scale, soft = 1.0, None
    if a.get("softening"):
        soft = equivalent_stiffness(vehicle, a["unbalance_g"], a["softening"],
                                    residual_g=a["residual_g"],
                                    speeds_kmh=a.get("softening_speeds_kmh"))
        k_scale = soft["k_scale"]
        vehicle = softened_vehicle(vehicle, k_scale)
    r_roll, _ = _tire_params(vehicle)
    m_eff, phase = effective_unbalance(a["unbalance_g"], a["residual_g"])
    t_ramp = (v1 - v0) / 3.6 / accel
    h = a["step"]
    stop = math.ceil((a["settle_s"] + t_ramp + a["hold_s"]) / h - 1e-9) * h
    case = case_parameters(v0, "none", m_eff, speed_mode="ramp", v_start_kmh=v0,
                           v_end_kmh=v1, acceleration=accel, ramp_start_time=a["settle_s"],
                           unbalance_phase=phase)
    system = shimmy_system(a["fmu_paths"], vehicle, case, Experiment(0.0, stop, h))
    t0 = _time.perf_counter()
    res = Master(system, algorithm=a.get("algorithm") or DEFAULT_ALGORITHM,
                 extrapolation=a.get("extrapolation") or DEFAULT_EXTRAPOLATION,
                 outputs=list(RECORDED)).run()
    wall = _time.perf_counter() - t0
    out = {"unbalance_g": a["unbalance_g"], "residual_g": a["residual_g"],
           "effective_unbalance_g": m_eff, "unbalance_phase_rad": phase,
           "acceleration_mps2": accel, "step": h, "stop_time": stop,
           "settle_s": a["settle_s"], "ramp_s": t_ramp, "r_roll_m": r_roll,
           "complete": bool(res.complete), "failure": None if res.failure is None
           else str(res.failure), "wall_s": wall, "k_scale": k_scale,
           "softening": a.get("softening"), "softening_detail": soft}
    if not res.complete and len(res.time) < 2:
        # failed at its start: nothing to analyse, the failure is the result
        out.update(unanalysed())
        return out
    out.update(analyse(res.time, res[ACCEL], res[SPEED], res[X_WHEEL], r_roll,
                       t_min=a["settle_s"], v_range_kmh=(v0, v1)))
    return out


def unanalysed() -> dict:
    """The analysis keys of :func:`runup_case` for a case without a record
    (``analysed`` False): no samples, no peak."""
    return {"analysed": False, "t160": np.zeros(0), "accel160": np.zeros(0),
            "speed160_kmh": np.zeros(0), "x_wheel160": np.zeros(0),
            "tracking": {"speeds_kmh": [], "amplitude": [], "x_amplitude_mm": []},
            "peak_speed_kmh": None, "peak_amplitude": None, "peak_frequency_hz": None,
            "spectrum_peak_hz": None, "spectrum_resolution_hz": None,
            "band_rms_rad_s2": None}


def failed_case(args: dict, failure: str) -> dict:
    """The case dict of a run-up task that raised (``complete`` False,
    ``failure`` its one-line cause, :func:`unanalysed`)."""
    m_eff, phase = effective_unbalance(args["unbalance_g"], args["residual_g"])
    return {"unbalance_g": args["unbalance_g"], "residual_g": args["residual_g"],
            "effective_unbalance_g": m_eff, "unbalance_phase_rad": phase,
            "acceleration_mps2": args["acceleration"], "step": args["step"],
            "stop_time": None, "settle_s": args["settle_s"], "ramp_s": None, "r_roll_m": None,
            "complete": False, "failure": failure, "wall_s": None, "k_scale": 1.0,
            "softening": args.get("softening"), "softening_detail": None, **unanalysed()}


def analyse(t, accel, speed_mps, x_wheel=None, r_roll=0.313, t_min=None, v_range_kmh=None):
    """Resample to 160 Hz, track the wheel order, find the peak, spectrum
    peak and band RMS of one record (the co-simulation's or a measured
    one).  See :func:`runup_case` for the keys."""
    from orchestrator.shimmy.signals import band_metrics

    cols = [np.asarray(accel, float), np.asarray(speed_mps, float)]
    if x_wheel is not None:
        cols.append(np.asarray(x_wheel, float))
    t160, y = resample(t, np.column_stack(cols))
    a160, v160 = y[:, 0], y[:, 1]
    grid, amp = track_vs_speed(t160, a160, v160, r_roll, t_min=t_min, v_range_kmh=v_range_kmh)
    out = {"analysed": True, "t160": t160, "accel160": a160, "speed160_kmh": 3.6 * v160}
    trk = {"speeds_kmh": grid, "amplitude": amp}
    if x_wheel is not None:
        x160 = y[:, 2]
        out["x_wheel160"] = x160
        _, xa = track_vs_speed(t160, x160, v160, r_roll, t_min=t_min, v_range_kmh=v_range_kmh)
        trk["x_amplitude_mm"] = 1e3 * xa
    out["tracking"] = trk
    ps, pa = peak(grid, amp)
    out["peak_speed_kmh"] = ps
    out["peak_amplitude"] = pa
    out["peak_frequency_hz"] = None if ps is None else float(wheel_order_hz(ps / 3.6, r_roll))
    sel = t160 >= (t_min or t160[0])
    f, A = spectrum(a160[sel], window="boxcar")
    band = (f >= 1.0) & (f <= 40.0)
    out["spectrum_peak_hz"] = float(f[band][np.argmax(A[band])])
    out["spectrum_resolution_hz"] = float(f[1] - f[0])
    bm = band_metrics(t160[sel], a160[sel])
    out["band_rms_rad_s2"] = bm["accel_band_rms_rad_s2"]
    return out


# ----------------------------------------------------- linear prediction
def linear_order_response(vehicle=None, unbalance_g=40.0, speeds_kmh=None,
                          residual_g=0.0, outputs=(ACCEL, X_WHEEL)):
    """Quasi-stationary wheel-order amplitude of ``outputs`` against speed:
    the linear (monolithic, :func:`orchestrator.analysis.monolithic.linear_system`)
    frequency response at the wheel-order frequency, times the rotating
    force of the left-wheel static unbalance ``m_eff r_u Omega^2``::

        amplitude = m_eff r_u Omega^2 |H_z(i Omega) - i H_x(i Omega)|

    (``F_x = F sin(theta)``, ``F_z = F cos(theta)``; the ``alpha`` terms of a
    ramp are neglected: about 1e-4 relative).  Returns ``{output: ndarray}``
    and ``"speeds_kmh"``."""
    import control

    from orchestrator.analysis.monolithic import label, linear_system
    from orchestrator.analysis.transfer import frequency_response
    from orchestrator.shimmy.system import case_parameters

    speeds = np.asarray(np.arange(V_START_KMH, V_END_KMH + 1e-9, 2.5) if speeds_kmh is None
                        else speeds_kmh, float)
    r_roll, r_u = _tire_params(vehicle)
    m_eff, _ = effective_unbalance(unbalance_g, residual_g)
    res = {o: np.zeros(len(speeds)) for o in outputs}
    for i, vk in enumerate(speeds):
        v = vk / 3.6
        sys = linear_system(vehicle, case_parameters(vk, "none", 0.0), speed=v,
                            outputs=list(outputs))
        iu = [sys.input_labels.index(label(f"tire_left.{n}")) for n in ("F_unb_x", "F_unb_z")]
        s2 = control.ss(sys.A, sys.B[:, iu], sys.C, sys.D[:, iu])
        W = v / r_roll
        H = frequency_response(s2, [W / (2 * math.pi)])[:, :, 0]
        F = 1e-3 * m_eff * r_u * W * W
        amp = F * np.abs(H[:, 1] - 1j * H[:, 0])
        for j, o in enumerate(outputs):
            res[o][i] = amp[j]
    res["speeds_kmh"] = speeds
    return res


def equivalent_stiffness(vehicle, unbalance_g, coeff, residual_g=DEFAULT_RESIDUAL_G,
                         speeds_kmh=None, tol=1e-3, max_iter=12):
    """Equivalent linearization of the softening bush for one run:
    iterate ``k = k_0 / (1 + coeff * a(k))``, ``a`` [mm] the largest
    quasi-stationary wheel-order fore-aft amplitude of the unbalanced wheel
    centre over ``speeds_kmh`` (default 40-140 km/h every 2.5 km/h) with
    the bush at ``k``.  Returns ``k_scale = k / k_0``, ``amplitude_mm``,
    ``iterations``, ``history`` and the quasi-stationary peak of the
    steering-wheel acceleration with the final ``k``."""
    coeff = float(coeff)
    if not (math.isfinite(coeff) and coeff >= 0):
        raise RunupError(f"softening = {coeff!r} 1/mm: allowed >= 0")
    scale, hist = 1.0, []
    for it in range(1, max_iter + 1):
        veh = softened_vehicle(vehicle, scale)
        lin = linear_order_response(veh, unbalance_g, speeds_kmh, residual_g)
        a_mm = 1e3 * float(np.max(lin[X_WHEEL]))
        new = 1.0 / (1.0 + coeff * a_mm)
        hist.append({"k_scale": scale, "amplitude_mm": a_mm})
        if abs(new - scale) <= tol * scale:
            scale = new
            break
        scale = new
    veh = softened_vehicle(vehicle, scale)
    lin = linear_order_response(veh, unbalance_g, speeds_kmh, residual_g)
    ps, pa = peak(lin["speeds_kmh"], lin[ACCEL])
    return {"coefficient_per_mm": coeff, "k_scale": scale,
            "amplitude_mm": 1e3 * float(np.max(lin[X_WHEEL])), "iterations": it,
            "history": hist, "linear_peak_speed_kmh": ps, "linear_peak_amplitude": pa,
            "element": f"{SOFTENING_KEY[0]}[{SOFTENING_KEY[1] + 1}]"}


# -------------------------------------------------------------- the study
def _run_tasks(func, args_list, scheduler=None, progress=False, workers=None):
    """The cases in input order; a task that raised becomes
    :func:`failed_case` with its cause, the finished ones are kept."""
    from orchestrator.cosim.distributed import TaskError, run_tasks

    engine = "serial" if scheduler == "serial" else (scheduler or "local cluster")
    if not isinstance(engine, str):
        engine = "dask cluster"
    try:
        return run_tasks(func, args_list, scheduler=scheduler, progress=progress,
                         workers=workers, label="run-up cases"), engine
    except TaskError as exc:
        cases = list(exc.results)
        for f in exc.failures:
            cause = f"{f.error_type}: {' '.join((f.message or '').split())}"
            cases[f.index] = failed_case(args_list[f.index], cause)
        return cases, engine


def runup_study(fmu_paths, vehicle=None, masses_g=DEFAULT_MASSES_G,
                acceleration=DEFAULT_ACCELERATION, step=DEFAULT_STEP,
                residual_g=DEFAULT_RESIDUAL_G, softening=None, scheduler=None,
                progress=False, workers=None, **case_kw):
    """The unbalance-mass sweep: one :func:`runup_case` per mass, as
    independent tasks (:func:`orchestrator.cosim.distributed.run_tasks`).
    Returns ``{"cases": [...], "settings": {...}, "linearity": ...}``; the
    plots are drawn by :mod:`orchestrator.report.runup_plots`.  A case that
    fails does not stop the others: it is kept with ``complete`` False, its
    ``failure`` and no analysis (``analysed`` False); ``workers`` sizes the
    local cluster (``scheduler=None``)."""
    masses = [float(m) for m in masses_g]
    if not masses or any(not (math.isfinite(m) and m >= 0) for m in masses):
        raise RunupError(f"masses {masses_g!r}: allowed one or more values >= 0 g")
    args = [runup_args(fmu_paths, vehicle, m, residual_g, acceleration, step, softening,
                       **case_kw) for m in masses]
    t0 = _time.perf_counter()
    cases, engine = _run_tasks(runup_case, args, scheduler, progress, workers)
    wall = _time.perf_counter() - t0
    settings = {"speeds_kmh": [args[0]["v_start_kmh"], args[0]["v_end_kmh"]],
                "acceleration_mps2": acceleration, "settle_s": args[0]["settle_s"],
                "hold_s": args[0]["hold_s"], "step_s": step, "residual_g": residual_g,
                "road_class": "none", "unbalance_side": "left",
                "sampling_hz": FS_OUT, "nfft": NFFT, "resolution_hz": FS_OUT / NFFT,
                "tracking_window_s": TRACK_WINDOW_S, "softening_per_mm": softening,
                "engine": engine, "wall_s": wall}
    return {"cases": cases, "settings": settings, "linearity": linearity(cases)}


def linearity(cases):
    """Peak-speed spread and amplitude-per-effective-gram spread over the
    cases with an unbalance (the model is linear: both ~0 without
    softening)."""
    rows = [c for c in cases if c.get("peak_amplitude") and c["effective_unbalance_g"] > 0]
    if len(rows) < 2:
        return None
    ps = [c["peak_speed_kmh"] for c in rows]
    per_g = [c["peak_amplitude"] / c["effective_unbalance_g"] for c in rows]
    return {"peak_speed_spread_kmh": float(max(ps) - min(ps)),
            "amplitude_per_gram_spread": float((max(per_g) - min(per_g)) / np.mean(per_g))}


# ------------------------------------------------------------ ISO D case
def iso_d_case(vehicle=None, fmu_paths=None, speed_kmh=120.0, duration_s=NFFT / FS_OUT,
               settle_s=1.0, unbalance_g=0.0, seed=1, step=DEFAULT_STEP, road_class="D"):
    """The paper's numerical shimmy case (Figure 10): constant ``speed_kmh``
    on an ISO 8608 class D random road, no steering input (no unbalance by
    default), co-simulated.  The first ``settle_s`` are dropped; the next
    ``duration_s`` (default 51.2 s = 8192 samples at 160 Hz, so the
    spectrum has exactly its 0.01953 Hz resolution without padding) are
    analysed.  Returns ``f_hz``, ``amplitude`` (spectrum, rad/s2),
    ``band_rms_rad_s2`` (13-18 Hz, :func:`~orchestrator.shimmy.signals.band_metrics`),
    ``amplitude_15hz`` (spectrum averaged over 14.5-15.5 Hz),
    ``dominant_frequency_hz``, ``t160``, ``accel160``, ``complete``."""
    from orchestrator.cosim.fmu_cache import ensure_fmus
    from orchestrator.cosim.master import Master
    from orchestrator.cosim.system import Experiment
    from orchestrator.shimmy.signals import band_metrics
    from orchestrator.shimmy.system import case_parameters, shimmy_system

    paths = fmu_paths or ensure_fmus()
    h = float(step)
    stop = math.ceil((settle_s + duration_s) / h - 1e-9) * h
    case = case_parameters(speed_kmh, road_class, unbalance_g, seed)
    system = shimmy_system({k: str(v) for k, v in dict(paths).items()}, vehicle, case,
                           Experiment(0.0, stop, h))
    t0 = _time.perf_counter()
    res = Master(system, outputs=[ACCEL, TORQUE]).run()
    wall = _time.perf_counter() - t0
    t160, a160 = resample(res.time, res[ACCEL])
    sel = t160 >= settle_s - 1e-9
    t160, a160 = t160[sel], a160[sel]
    f, A = spectrum(a160)
    bm = band_metrics(t160, a160)
    near = (f >= 14.5) & (f <= 15.5)
    return {"speed_kmh": speed_kmh, "road_class": road_class, "unbalance_g": unbalance_g,
            "seed": seed, "f_hz": f, "amplitude": A,
            "resolution_hz": float(f[1] - f[0]), "band_hz": list(BAND_HZ),
            "band_rms_rad_s2": bm["accel_band_rms_rad_s2"],
            "accel_rms_rad_s2": bm["accel_rms_rad_s2"],
            "dominant_frequency_hz": bm["dominant_frequency_hz"],
            "amplitude_15hz": float(np.sqrt(np.mean(A[near] ** 2))),
            "t160": t160, "accel160": a160, "complete": bool(res.complete),
            "failure": None if res.failure is None else str(res.failure), "wall_s": wall}


def compare_spectra(vehicle_before, vehicle_after, fmu_paths=None, **kw):
    """Figure 10: :func:`iso_d_case` for two data sets (same road, seed and
    settings ``kw``).  Returns ``before``, ``after`` (the two cases without
    their time records), ``band_reduction`` and ``reduction_15hz``
    (fractions, positive = lower after); both spectra in one PNG:
    :func:`orchestrator.report.runup_plots.comparison_png`."""
    before = iso_d_case(vehicle_before, fmu_paths=fmu_paths, **kw)
    after = iso_d_case(vehicle_after, fmu_paths=fmu_paths, **kw)
    out = {"before": {k: v for k, v in before.items() if k not in ("t160", "accel160")},
           "after": {k: v for k, v in after.items() if k not in ("t160", "accel160")},
           "band_reduction": 1.0 - after["band_rms_rad_s2"] / before["band_rms_rad_s2"],
           "reduction_15hz": 1.0 - after["amplitude_15hz"] / before["amplitude_15hz"]}
    return out
