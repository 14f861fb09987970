"""The built Tire FMU through fmpy (variables by name), against closed forms
and against its own linear model simulated by python-control."""

import math

import control
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from fmu_helpers import Session

from fmus.tire.interface import DEFAULTS
from fmus.tire.tire import (
    DIRECT_DEPENDENCIES,
    EXOGENOUS,
    LINEAR_INPUTS,
    OUTPUTS,
    SIDES,
    linearize,
    unbalance_excitation,
)

OUT = [n for n, *_ in OUTPUTS]
P = DEFAULTS
KX = P["tire.longitudinal_stiffness_N_per_m"]
KY = P["tire.lateral_stiffness_N_per_m"]
KZ = P["tire.vertical_stiffness_N_per_m"]
CA = P["tire.cornering_stiffness_N_per_rad"]
CK = P["tire.longitudinal_slip_stiffness_N"]
TP = P["tire.pneumatic_trail_m"]
RE = P["tire.rolling_radius_m"]
RL = P["tire.unloaded_radius_m"] - P["tire.wheel_load_N"] / KZ
J = P["parts.wheel.inertia_kgm2[2]"] + P["parts.tire.inertia_kgm2[2]"]
RU = P["unbalance.radius_m"]
V120 = 120 / 3.6
#: FMU value of the Integer parameter ``side`` (1 = left, 2 = right).
SIDE = {name: i + 1 for i, name in enumerate(SIDES)}
#: No static unbalance on either side (the shipped defaults put 40 g on the
#: left wheel): for tests of the tire forces alone.
BALANCED = {"unbalance_mass_left": 0.0, "unbalance_mass_right": 0.0}


@pytest.fixture(scope="module")
def fmu(fmu_paths):
    return fmu_paths["Tire"]


def _run(fmu, h, n, inputs, params=None, schedule=None, names=OUT, name="tire"):
    """Rows of ``names`` at t = 0, h, ..., n h; ``schedule(t)`` returns the
    inputs to set before the step starting at t."""
    s = Session(fmu, name).init(params)
    try:
        s.set(inputs)
        if schedule:
            s.set(schedule(0.0))
        rows = [s.get(names)]
        for k in range(n):
            s.fmu.doStep(k * h, h)
            if schedule:
                s.set(schedule((k + 1) * h))
            rows.append(s.get(names))
        return np.array(rows)
    finally:
        s.close()


def col(y, name, names=OUT):
    return y[:, names.index(name)]


# ------------------------------------------------------------ conformance
def test_validate_zero_problems(fmu):
    assert validate_fmu(str(fmu)) == []


def test_model_description_dependencies_and_units(fmu):
    s = Session(fmu)
    try:
        assert all(v.unit for v in s.md.modelVariables if v.type == "Real")
        deps = {u.variable.name: sorted(d.name for d in (u.dependencies or []))
                for u in s.md.outputs}
        assert deps == {k: sorted(v) for k, v in DIRECT_DEPENDENCIES.items()}
        assert deps["Fz"] == sorted(["z_road", "zdot_road", "z_wc", "vz_wc", "speed",
                                     "acceleration"])
        assert deps["Fx"] == sorted(["x_wc", "Fx_ext", "speed", "acceleration"])
        assert deps["wheel_angle"] == [] and deps["My"] == []
        assert s.var["unbalance_mass_left"].unit == s.var["unbalance_mass_right"].unit == "g"
        assert "unbalance_mass" not in s.var
        assert (s.var["unbalance_mass_left"].start, s.var["unbalance_mass_right"].start) \
            == ("40.0", "0.0")
        side = s.var["side"]
        assert side.type == "Integer" and side.causality == "parameter"
        assert (side.start, side.min, side.max) == ("1", "1", "2")
    finally:
        s.close()


def test_direct_feedthrough_without_step(fmu):
    s = Session(fmu).init()
    try:
        assert s.get(["Fz"])[0] == 0.0
        s.set({"z_wc": 1e-3})
        assert s.get(["Fz"])[0] == pytest.approx(-KZ * 1e-3, rel=1e-15)
        s.set({"zdot_road": 0.1})
        c = P["tire.vertical_damping_Ns_per_m"]
        assert s.get(["Fz"])[0] == pytest.approx(-KZ * 1e-3 + c * 0.1, rel=1e-15)
        s.set({"Fx_ext": 12.5})
        assert s.get(["Fx"])[0] == 12.5
    finally:
        s.close()


# -------------------------------------------------------------- unbalance
def test_unbalance_amplitude_and_frequency_at_constant_speed(fmu):
    """40 g at 0.19 m, 120 km/h: |F| = m r omega^2 and f = omega / 2 pi.
    No parameters set: the defaults are the shipped case, a left tire with
    40 g of static unbalance."""
    h, n = 1e-3, 1000
    names = ["F_unb_x", "F_unb_z", "Fx", "Fz", "wheel_angle"]
    y = _run(fmu, h, n, {"speed": V120}, None, names=names)
    w = V120 / RE
    F = 0.040 * RU * w ** 2
    amp = np.hypot(y[:, 0], y[:, 1])
    err_amp = np.abs(amp / F - 1).max()
    assert err_amp < 1e-13
    # Nothing else acts: the wheel-centre forces are the unbalance forces.
    assert np.array_equal(y[:, 2], y[:, 0]) and np.array_equal(y[:, 3], y[:, 1])
    # Frequency from the phase (theta = atan2(Fx, Fz), unwrapped) ...
    t = np.arange(n + 1) * h
    theta = np.unwrap(np.arctan2(y[:, 0], y[:, 1]))
    f_fit = np.polyfit(t, theta, 1)[0] / (2 * math.pi)
    assert f_fit == pytest.approx(w / (2 * math.pi), rel=1e-12)
    # ... and from the spectrum (peak bin of a 10 s record at 0.1 Hz).
    y10 = _run(fmu, h, 10000, {"speed": V120}, {"unbalance_mass_left": 40.0},
               names=["F_unb_x"])
    spec = np.abs(np.fft.rfft(y10[:-1, 0] * np.hanning(10000)))
    f_peak = np.fft.rfftfreq(10000, h)[spec.argmax()]
    assert abs(f_peak - w / (2 * math.pi)) <= 0.1
    np.testing.assert_allclose(y[:, 4], w * t, rtol=1e-13)


def _ramp(V0, a):
    return lambda t: {"speed": V0 + a * t, "acceleration": a}


def test_unbalance_phase_and_tangential_term_during_a_ramp(fmu):
    """Run-up 40 -> 140 km/h at 5 m/s^2 (5.6 s, the road FMU's inputs): the
    wheel angle is the closed-form integral of V / r_e, and the force is
    -m times the unbalance mass's acceleration, obtained here by finite
    differences of its closed-form position (centrifugal + tangential)."""
    V0, a, h = 40 / 3.6, 5.0, 1e-3
    n = int(round((140 - 40) / 3.6 / a / h))
    phase = 0.7
    names = ["wheel_angle", "F_unb_x", "F_unb_z"]
    y = _run(fmu, h, n, {}, {"unbalance_mass_left": 40.0, "unbalance_phase": phase},
             schedule=_ramp(V0, a), names=names)
    t = np.arange(n + 1) * h
    phi = (V0 * t + 0.5 * a * t * t) / RE
    err_phi = np.abs(y[:, 0] - phi).max()
    assert err_phi < 1e-9   # rad, after 444 rad of rolling

    def pos(tt):  # unbalance mass position in the x-z plane
        th = (V0 * tt + 0.5 * a * tt * tt) / RE + phase
        return RU * np.sin(th), RU * np.cos(th)

    d = 1e-5
    acc = [(p1 - 2 * p0 + m1) / d ** 2 for p1, p0, m1 in zip(pos(t + d), pos(t), pos(t - d))]
    fx, fz = -0.040 * acc[0], -0.040 * acc[1]
    F = np.hypot(fx, fz)
    err = max(np.abs(y[:, 1] - fx).max(), np.abs(y[:, 2] - fz).max()) / F.max()
    assert err < 1e-6
    # The tangential term is far above that tolerance: m r alpha / F ~ 1e-3.
    centrifugal_only_err = (0.040 * RU * a / RE) / F.max()
    assert centrifugal_only_err > 100 * err


def test_tangential_term_from_standstill(fmu):
    """Starting from rest with a = 3 m/s^2 and the mass at the top: the only
    force is -m r alpha in x (the mass is pushed forward, the wheel back)."""
    y = _run(fmu, 1e-3, 0, {"acceleration": 3.0}, {"unbalance_mass_left": 40.0},
             names=["F_unb_x", "F_unb_z"])
    assert y[0, 0] == pytest.approx(-0.040 * RU * 3.0 / RE, rel=1e-14)
    assert y[0, 1] == 0.0


def test_couple_unbalance_and_radial_force_variation(fmu):
    """Couple unbalance: zero net force, rotating moment of magnitude
    b m r omega^2 with a steering component, mirrored left/right; RFV:
    A cos(phi) in Fz."""
    names = ["F_unb_x", "F_unb_z", "M_unb_x", "M_unb_z", "Mz", "Mx", "F_rfv", "Fz", "wheel_angle"]
    par = {"couple_unbalance_mass": 20.0, "couple_unbalance_spacing": 0.2,
           "rfv_amplitude": 50.0, **BALANCED}
    yl = _run(fmu, 1e-3, 200, {"speed": V120}, {**par, "side": SIDE["left"]}, names=names)
    yr = _run(fmu, 1e-3, 200, {"speed": V120}, {**par, "side": SIDE["right"]}, names=names)
    w = V120 / RE
    M = 0.2 * 0.020 * RU * w ** 2
    for y in (yl, yr):
        assert np.all(y[:, 0] == 0.0) and np.all(y[:, 1] == 0.0)
        np.testing.assert_allclose(np.hypot(y[:, 2], y[:, 3]), M, rtol=1e-13)
        assert np.array_equal(y[:, 4], y[:, 3]) and np.array_equal(y[:, 5], y[:, 2])
        np.testing.assert_allclose(y[:, 6], 50.0 * np.cos(y[:, 8]), rtol=0, atol=1e-12)
        assert np.array_equal(y[:, 7], y[:, 6])
    np.testing.assert_array_equal(yr[:, 2:4], -yl[:, 2:4])
    assert np.abs(yl[:, 3]).max() == pytest.approx(M, rel=2e-3)  # sampled peak


# ---------------------------------------------------------- standing tire
def test_standstill_locked_wheel_is_the_carcass(fmu):
    """V = 0 exactly, braked wheel: a static wheel-centre displacement gives
    Fx = -k_x x, Fy = -k_y y, for ever; no NaN anywhere."""
    y = _run(fmu, 1e-3, 500, {"x_wc": 2e-3, "y_wc": -1e-3}, {"spin_mode": "locked"})
    assert np.all(np.isfinite(y))
    np.testing.assert_allclose(col(y, "Fx"), -KX * 2e-3, rtol=1e-14)
    np.testing.assert_allclose(col(y, "Fy"), KY * 1e-3, rtol=1e-14)
    np.testing.assert_allclose(col(y, "Mz"), -TP * KY * 1e-3, rtol=1e-14)
    np.testing.assert_allclose(col(y, "Mx"), RL * KY * 1e-3, rtol=1e-14)


def test_standstill_free_wheel_rolls(fmu):
    """V = 0, free bearing: the pushed wheel rolls, Fx = -k_x x cos(w_n t)
    with w_n = sqrt(r_e r_l k_x / J) (undamped at V = 0); no NaN."""
    h, n = 1e-3, 500
    y = _run(fmu, h, n, {"x_wc": 2e-3})
    t = np.arange(n + 1) * h
    wn = math.sqrt(RE * RL * KX / J)
    assert np.all(np.isfinite(y))
    err = np.abs(col(y, "Fx") + KX * 2e-3 * np.cos(wn * t)).max() / (KX * 2e-3)
    assert err < 1e-10


@pytest.mark.parametrize("side,s", [("left", 1.0), ("right", -1.0)])
def test_camber_sign_at_standstill(fmu, side, s):
    """Camber top outward moves the contact patch inward by r_l camber: the
    carcass pushes it back outward (left +y, right -y)."""
    y = _run(fmu, 1e-3, 10, {"camber": 1e-3}, {"side": SIDE[side]})
    np.testing.assert_allclose(col(y, "Fy"), s * KY * RL * 1e-3, rtol=1e-14)


# ----------------------------------------------------------- rolling tire
@pytest.mark.parametrize("side,s", [("left", 1.0), ("right", -1.0)])
def test_toe_in_at_speed(fmu, side, s):
    """1 mrad toe-in at 120 km/h: Fy builds up as 1 - exp(-V t / sigma_y) to
    the inward C_alpha toe; Mz = -t_p Fy, Mx = r_l Fy."""
    h, n = 1e-3, 300
    # The left tire carries the default 40 g: Fy has none of it, and Mx,
    # Mz only the couple unbalance (0 g by default).
    y = _run(fmu, h, n, {"speed": V120, "toe": 1e-3}, {"side": SIDE[side]})
    t = np.arange(n + 1) * h
    ref = -s * CA * 1e-3 * (1 - np.exp(-V120 * t / (CA / KY)))
    fy = col(y, "Fy")
    assert np.abs(fy - ref).max() < 1e-9 * CA * 1e-3
    assert fy[-1] == pytest.approx(-s * CA * 1e-3, rel=1e-6)
    np.testing.assert_allclose(col(y, "Mz"), -TP * fy, rtol=1e-14)
    np.testing.assert_allclose(col(y, "Mx"), RL * fy, rtol=1e-14)


def test_longitudinal_slip_sign(fmu):
    """Spin held at V / r_e, wheel centre moving forward at vx relative to
    the vehicle (x_wc ramp): slip kappa = -vx / V, Fx -> C_kappa kappa."""
    V, vx, h, n = 20.0, 0.01, 2e-5, 25000
    y = _run(fmu, h, n, {"speed": V}, {"spin_mode": "locked", **BALANCED},
             schedule=lambda t: {"x_wc": vx * t}, names=["Fx"])
    # Zero-order hold of the ramp lags by h / 2: relative error k_x h V / (2 C_kappa).
    assert y[-1, 0] == pytest.approx(-CK * vx / V, rel=1e-3)
    assert y[-1, 0] < 0


def test_two_sides_in_one_process(fmu):
    """Left and right instances live side by side with mirrored lateral
    response and identical longitudinal/vertical response (the same static
    unbalance on both sides, 30 g: it acts in the x-z plane, unmirrored)."""
    same = {"unbalance_mass_left": 30.0, "unbalance_mass_right": 30.0}
    a, b = Session(fmu, "tire_left").init({"side": SIDE["left"], **same}), \
        Session(fmu, "tire_right").init({"side": SIDE["right"], **same})
    try:
        inp = {"speed": V120, "toe": 2e-3, "camber": 1e-3, "x_wc": 1e-3, "z_road": 1e-3}
        a.set(inp)
        b.set(inp)
        for k in range(50):
            a.fmu.doStep(k * 1e-3, 1e-3)
            b.fmu.doStep(k * 1e-3, 1e-3)
        ya, yb = np.array(a.get(OUT)), np.array(b.get(OUT))
        for name in ("Fy", "Mx", "Mz"):
            assert ya[OUT.index(name)] == -yb[OUT.index(name)] != 0.0
        for name in ("Fx", "Fz", "wheel_angle"):
            assert ya[OUT.index(name)] == yb[OUT.index(name)]
        assert ya[OUT.index("F_unb_x")] != 0.0
    finally:
        a.close()
        b.close()


def test_one_binding_serves_both_sides(fmu):
    """Two instances with the default parameters, only ``side`` differs
    (the shipped main job): the left tire applies unbalance_mass_left (40 g:
    |F| = m r omega^2), the right one unbalance_mass_right (0 g: no force),
    and the difference of their Fx, Fz is exactly that unbalance force."""
    names = ["F_unb_x", "F_unb_z", "Fx", "Fz"]
    inp = {"speed": V120, "x_wc": 1e-3, "z_road": 1e-3}
    yl = _run(fmu, 1e-3, 100, inp, {"side": SIDE["left"]}, names=names, name="tire_left")
    yr = _run(fmu, 1e-3, 100, inp, {"side": SIDE["right"]}, names=names, name="tire_right")
    F = 0.040 * RU * (V120 / RE) ** 2
    # |F| from sin^2 + cos^2 of one angle: round-off only.
    np.testing.assert_allclose(np.hypot(yl[:, 0], yl[:, 1]), F, rtol=1e-13)
    assert np.all(yr[:, :2] == 0.0)
    # Fx = k_x (q - x_wc) + F_unb_x: the same carcass term on both sides
    # (x is not mirrored), so the difference is the unbalance up to the
    # rounding of a sum of ~1e2 N terms.
    np.testing.assert_allclose(yl[:, 2] - yr[:, 2], yl[:, 0], rtol=0, atol=1e-12 * F)
    np.testing.assert_allclose(yl[:, 3] - yr[:, 3], yl[:, 1], rtol=0, atol=1e-12 * F)
    # Swapped masses: the right tire now carries them.
    yr2 = _run(fmu, 1e-3, 100, inp, {"side": SIDE["right"], "unbalance_mass_left": 0.0,
                                     "unbalance_mass_right": 40.0}, names=names)
    assert np.array_equal(yr2[:, :2], yl[:, :2])


# ------------------------------------------------ vs the linear model
@pytest.mark.parametrize("side,spin,speed", [("left", "free", V120), ("right", "free", V120),
                                             ("left", "free", 0.0), ("right", "locked", 15.0)])
def test_fmu_stepping_equals_linearized_model(fmu, side, spin, speed):
    """Held inputs (a step): the FMU's closed-form discretization must equal
    python-control's response of linearize() (its own matrix exponential).
    Default unbalance (40 g on the left, none on the right): the FMU's
    unbalance forces are fed to the linear model as its exogenous inputs
    (:func:`unbalance_excitation`, closed form at the sample times); they
    pass through ``D`` only, so sampling them is exact."""
    h, n = 1e-3, 400
    u = {"z_road": 2e-3, "zdot_road": 0.05, "x_wc": 1e-3, "y_wc": -5e-4, "z_wc": 3e-4,
         "vz_wc": -0.02, "toe": 1.5e-3, "camber": -1e-3, "Fx_ext": 40.0}
    y = _run(fmu, h, n, {**u, "speed": speed}, {"side": SIDE[side], "spin_mode": spin})
    params = {**DEFAULTS, "side": side, "spin_mode": spin}
    lin = linearize(params, speed)
    sys = control.ss(lin.A, lin.B, lin.C, lin.D)
    T = np.arange(n + 1) * h
    exo = unbalance_excitation(params, T, speed)
    U = np.array([exo[name] if name in EXOGENOUS else [u.get(name, 0.0)] * (n + 1)
                  for name in LINEAR_INPUTS])
    assert (np.abs(U[LINEAR_INPUTS.index("F_unb_x")]).max() > 0) == (side == "left" and speed > 0)
    ref = control.forced_response(sys, T, U).outputs
    worst = 0.0
    for i, name in enumerate(lin.outputs):
        scale = max(np.abs(ref[i]).max(), 1e-300)
        e = np.abs(col(y, name) - ref[i]).max() / scale
        worst = max(worst, e)
        assert e < 1e-9, (name, e)
    assert worst < 1e-9


def test_result_independent_of_step_split(fmu):
    inp = {"speed": V120, "toe": 1e-3, "x_wc": 1e-3, "camber": 5e-4}
    par = {"unbalance_mass_left": 30.0}
    a = _run(fmu, 1e-3, 100, inp, par)
    b = _run(fmu, 5e-4, 200, inp, par)
    np.testing.assert_allclose(a, b[::2], rtol=1e-10, atol=1e-12)


# ------------------------------------------------------------------ state
def test_state_roundtrip_bit_for_bit(fmu):
    s = Session(fmu).init({"unbalance_mass_left": 40.0})
    try:
        ramp = _ramp(20.0, 2.0)

        def run(k0, k1):
            rows = []
            for k in range(k0, k1):
                s.set({**ramp(k * 1e-3), "toe": 1e-3 * math.sin(k * 1e-2), "x_wc": 1e-4})
                s.fmu.doStep(k * 1e-3, 1e-3)
                rows.append(s.get(OUT))
            return rows

        run(0, 30)
        state = s.fmu.getFMUstate()
        blob = s.fmu.serializeFMUstate(state)
        ref = run(30, 60)
        s.fmu.setFMUstate(state)
        assert np.array_equal(ref, run(30, 60))
        s.fmu.freeFMUstate(state)
        state2 = s.fmu.deSerializeFMUstate(blob)
        s.fmu.setFMUstate(state2)
        assert np.array_equal(ref, run(30, 60))
    finally:
        s.close()


# -------------------------------------------------------------- bad input
@pytest.mark.parametrize("name,value,words", [
    ("z_road", math.nan, ["z_road", "nan"]),
    ("x_wc", math.inf, ["x_wc", "inf"]),
    ("speed", -1.0, ["speed", "-1", "allowed"]),
])
def test_bad_input_is_an_error_naming_the_variable(fmu, name, value, words):
    s = Session(fmu).init()
    try:
        with pytest.raises(FMICallException):
            s.set({name: value})
        log = "\n".join(s.messages)
        for w in words:
            assert w in log, log
    finally:
        s.close()


@pytest.mark.parametrize("name,value,words", [
    ("tire.vertical_stiffness_N_per_m", -5.0, ["tire.vertical_stiffness_N_per_m", "-5",
                                               "allowed"]),
    ("tire.longitudinal_stiffness_N_per_m", 0.0, ["tire.longitudinal_stiffness_N_per_m",
                                                  "allowed"]),
    ("unbalance_mass_left", -10.0, ["unbalance_mass_left", "-10", "allowed"]),
    ("unbalance_mass_right", -10.0, ["unbalance_mass_right", "-10", "allowed"]),
    ("side", 3, ["side", "3", "allowed [1, 2]"]),
    ("side", 0, ["side", "0", "allowed [1, 2]"]),
    ("tire.wheel_load_N", 2e5, ["loaded radius", "tire.wheel_load_N", "allowed"]),
])
def test_bad_parameter_is_an_error_naming_the_variable(fmu, name, value, words):
    s = Session(fmu)
    try:
        s.fmu.setupExperiment(startTime=0.0)
        s.fmu.enterInitializationMode()
        with pytest.raises(FMICallException):
            s.set({name: value})
            s.fmu.exitInitializationMode()
        log = "\n".join(s.messages)
        for w in words:
            assert w in log, log
    finally:
        s.close()
    # The process survives and a new instance works.
    y = _run(fmu, 1e-3, 3, {"z_wc": 1e-3}, names=["Fz"])
    assert y[-1, 0] == pytest.approx(-KZ * 1e-3)
