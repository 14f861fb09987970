"""The built Steering FMU through fmpy against independent truth (the
closed-form 2-DOF frequency response and statics), FMI conformance, state
handling, several instances, bad input; plus plain-physics tests of
``fmus/steering/steering.py``."""

import ast
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Error
from fmpy.validation import validate_fmu

from fmu_helpers import Session
from fmus.steering.fmu import PARAMETER_FIELDS, VARIABLES, Steering
from fmus.steering.steering import (OUTPUTS, SteeringIntegrator, SteeringParameterError,
                                    SteeringParameters, foh_error_bound, frequency_response,
                                    gear_ratio, state_space)

OUT = [n for n, _, _ in OUTPUTS]
STEERING_DIR = Path(__file__).resolve().parent.parent / "fmus" / "steering"

#: EPS on, driver hands on, rack ahead of the axle, more column damping (so
#: the velocity input matters): every term of the model is exercised.
VARIANT = {"steering.eps_assist_gain": 2.0, "steering.hand_stiffness_Nm_per_rad": 20.0,
           "steering.hand_damping_Nms_per_rad": 0.5, "steering.hand_inertia_kgm2": 0.02,
           "steering.column_damping_Nms_per_rad": 0.5, "steering.rack_behind_axle": False}


def _params(fmu_values=None):
    """SteeringParameters from FMU parameter values (defaults elsewhere)."""
    v = {x.name: x.start for x in VARIABLES if x.causality == "parameter"}
    v.update(fmu_values or {})
    return SteeringParameters(**{f: v[n] for n, f in PARAMETER_FIELDS.items()})


def _rack_jacobian(p):
    """Closed-form dF_rack/d rack_y [N/m] and dF_rack/d rack_vy [N s/m]."""
    g = gear_ratio(p)
    return (-g * g * p.intermediate_shaft,
            -g * g * p.column_damping - p.rack_damping)


def _drive_column(s, steps=30):
    """Move the rack as a 60 rad/s sinusoid for ``steps`` 1 ms steps (a
    non-trivial column state); returns the rack_y [m], rack_vy [m/s] set
    last."""
    for k in range(steps):
        t = k * 1e-3
        y, v = 1e-3 * math.sin(60 * t), 6e-2 * math.cos(60 * t)
        s.set({"rack_y": y, "rack_vy": v})
        s.fmu.doStep(t, 1e-3)
    return y, v


@pytest.fixture(scope="module")
def fmu(fmu_paths):
    return fmu_paths["Steering"]


# ------------------------------------------------------------ (a) FRF
def _characteristic_roots(p):
    """Roots of Delta(s) = Z_c Z_w - (1+G) k_t^2 (closed-form 2-DOF)."""
    a = 1.0 + p.eps_gain
    zc = [p.column_inertia, p.column_damping, p.intermediate_shaft + a * p.torsion_bar]
    zw = [p.wheel_inertia + p.hand_inertia, p.wheel_damping + p.hand_damping,
          p.torsion_bar + p.hand_stiffness]
    delta = np.polymul(zc, zw)
    delta[-1] -= a * p.torsion_bar ** 2
    return np.roots(delta)


def _fit_steady_state(t, y, w, roots):
    """Complex amplitude at ``w`` of ``y(t)``, fitted together with the
    free response (the modes from the characteristic roots).  For a linear
    FMU integrated exactly the samples are exactly this sum, so the fit is
    exact to round-off and no settling time is needed."""
    cols = [np.cos(w * t), np.sin(w * t)]
    for r in roots:
        if r.imag > 0:
            cols += [np.exp(r.real * t) * np.cos(r.imag * t),
                     np.exp(r.real * t) * np.sin(r.imag * t)]
        elif r.imag == 0:
            cols.append(np.exp(r.real * t))
    M = np.column_stack(cols)
    coef, *_ = np.linalg.lstsq(M, y, rcond=None)
    resid = y - M @ coef
    return coef[0] - 1j * coef[1], np.sqrt(np.mean(resid ** 2))


def _run_sine(fmu, f_hz, h, T, Y, params=None):
    """Drive rack_y = Y sin(w t), rack_vy = Y w cos(w t) (set at each
    communication point), outputs read at the same point after the set."""
    s = Session(fmu).init(params)
    try:
        vr_in = [s.vr["rack_y"], s.vr["rack_vy"]]
        vr_out = [s.vr[n] for n in OUT]
        w = 2 * math.pi * f_hz
        n = int(round(T / h))
        t = np.arange(n) * h
        rows = np.empty((n, len(OUT)))
        for k in range(n):
            s.fmu.setReal(vr_in, [Y * math.sin(w * t[k]), Y * w * math.cos(w * t[k])])
            rows[k] = s.fmu.getReal(vr_out)
            s.fmu.doStep(t[k], h)
        return t, rows
    finally:
        s.close()


CASES = [("default", None, 5.0), ("default", None, 15.0), ("default", None, 30.0),
         ("variant", VARIANT, 5.0), ("variant", VARIANT, 30.0)]


@pytest.mark.parametrize("label,params,f_hz", CASES, ids=[f"{c[0]}-{c[2]:g}Hz" for c in CASES])
def test_sine_response_matches_analytic_frf(fmu, label, params, f_hz):
    """Steady-state amplitude and phase of the torsion-bar torque and the
    steering-wheel acceleration vs the closed-form frequency response.

    Error budget: the FMU integrates exactly for the rack moving along the
    tangent y0 + v0 tau over each step, so the only error is the input's:
    at most (w h)^2 / 2 of Y in displacement and (w h) of w Y in velocity
    (:func:`foh_error_bound`).  The wheel is driven through
    (k_i + c_c s) g, so the displacement and velocity shares of the drive
    are k_i / |k_i + c_c j w| and c_c w / |k_i + c_c j w|; the bound is
    the sum of the products, x1.2 for the input error's sampling-band
    content (near 1/h >= 10 kHz, attenuated > 100x by the 2-DOF roll-off).
    It bounds the complex relative error, hence both the amplitude ratio
    and the phase [rad].  Measured: 0.3 to 0.4 of the bound (1.0e-4 at
    30 Hz with the defaults, almost all of it in amplitude)."""
    h, T, Y = 1e-4, 0.5, 1e-4
    p = _params(params)
    t, rows = _run_sine(fmu, f_hz, h, T, Y, params)
    w = 2 * math.pi * f_hz
    H = frequency_response(p, f_hz)
    ey, ev = foh_error_bound(f_hz, h)
    drive = abs(p.intermediate_shaft + 1j * w * p.column_damping)
    bound = 1.2 * (ey * p.intermediate_shaft / drive + ev * p.column_damping * w / drive)
    roots = _characteristic_roots(p)
    for name in ("steering_torque", "steering_wheel_acceleration", "steering_wheel_angle"):
        amp, rms_resid = _fit_steady_state(t, rows[:, OUT.index(name)], w, roots)
        measured = amp / (-1j * Y)          # input Y sin(w t) = Re(-j Y e^{jwt})
        rel = abs(measured / H[name] - 1.0)
        amp_err = abs(abs(measured) / abs(H[name]) - 1.0)
        phase_err = abs(np.angle(measured / H[name]))
        assert rel <= bound, (f"{label} {f_hz} Hz {name}: |H_fmu/H - 1| = {rel:.3e} > "
                              f"{bound:.3e} (amplitude {amp_err:.2e}, phase {phase_err:.2e} rad)")
        # The sample sequence is exactly sinusoid + free modes: the model is
        # linear, complete and integrated exactly.
        assert rms_resid <= 1e-7 * abs(amp), f"{name}: fit residual {rms_resid:.3e}"


# ------------------------------------------------------------ (b) validate
def test_validate_zero_problems(fmu):
    assert validate_fmu(str(fmu)) == []


def test_model_description_dependencies_and_units(fmu):
    s = Session(fmu)
    try:
        deps = {u.variable.name: {d.name for d in (u.dependencies or [])} for u in s.md.outputs}
        assert deps == {"F_rack": {"rack_y", "rack_vy"}, "steering_torque": set(),
                        "steering_wheel_angle": set(), "steering_wheel_rate": set(),
                        "steering_wheel_acceleration": set(),
                        "F_rack_rate": {"rack_y", "rack_vy"},
                        "F_rack_accel": {"rack_y", "rack_vy"}, "F_rack_column": set()}
        assert all(v.unit for v in s.md.modelVariables if v.type == "Real")
        assert s.var["steering.c_factor_m_per_rev"].unit == "m/rev"
        assert s.md.coSimulation.canGetAndSetFMUstate
        assert s.md.coSimulation.canSerializeFMUstate
    finally:
        s.close()


def test_held_rack_force_derivatives(fmu):
    """F_rack_rate and F_rack_accel are the time derivatives of F_rack with
    the rack held: checked by finite differences of the FMU's own output
    over tiny steps (independent of how they are computed)."""
    s = Session(fmu).init()
    try:
        _drive_column(s)
        s.set({"rack_vy": 0.0})  # rack held at its current position from here
        f0, rate, acc = s.get(["F_rack", "F_rack_rate", "F_rack_accel"])
        d = 1e-5
        s.fmu.doStep(0.03, d)
        f1 = s.get(["F_rack"])[0]
        s.fmu.doStep(0.03 + d, d)
        f2 = s.get(["F_rack"])[0]
        # Differences over 1e-5 s: O(d) and O(d^2) terms far below the tolerances.
        assert (f1 - f0) / d == pytest.approx(rate + acc * d / 2, rel=1e-3)
        assert (f2 - 2 * f1 + f0) / d ** 2 == pytest.approx(acc, rel=2e-2)
    finally:
        s.close()


def test_column_force_is_the_rack_force_without_its_rack_terms(fmu):
    """F_rack = F_rack_column + k rack_y + c rack_vy with the closed-form
    Jacobian k = -g^2 k_i, c = -g^2 c_c - c_r; F_rack_column moves with the
    column state only (a set of the rack inputs leaves it alone)."""
    ky, kv = _rack_jacobian(_params())
    s = Session(fmu).init()
    try:
        y, v = _drive_column(s)
        f, fc = s.get(["F_rack", "F_rack_column"])
        assert abs(fc) > 1.0  # the column carries force: not a trivial identity
        assert f == pytest.approx(fc + ky * y + kv * v, rel=1e-9)
        s.set({"rack_y": 2e-3, "rack_vy": -0.1})
        assert s.get(["F_rack_column"])[0] == fc
    finally:
        s.close()


# ------------------------------------------------------------ input derivatives
def _cubic(t):
    """Rack motion y = c0 + c1 t + c2 t^2/2 + c3 t^3/6 [m] and its
    derivatives (velocity, acceleration, jerk) at ``t`` [s]."""
    c0, c1, c2, c3 = 2e-4, 3e-3, -0.4, 60.0
    return (c0 + c1 * t + c2 * t * t / 2 + c3 * t ** 3 / 6, c1 + c2 * t + c3 * t * t / 2,
            c2 + c3 * t, c3)


def _run_cubic(fmu, h, T, derivatives=True):
    s = Session(fmu).init(VARIANT)
    try:
        vr_v = s.vr["rack_vy"]
        n = int(round(T / h))
        for k in range(n):
            t = k * h
            y, v, a, j = _cubic(t)
            s.set({"rack_y": y, "rack_vy": v})
            if derivatives:
                s.fmu.setRealInputDerivatives([vr_v, vr_v], [1, 2], [a, j])
            s.fmu.doStep(t, h)
        return np.array(s.get(OUT[1:]))
    finally:
        s.close()


def test_declares_can_interpolate_inputs(fmu):
    import fmpy
    assert fmpy.read_model_description(str(fmu)).coSimulation.canInterpolateInputs is True


def test_input_derivatives_integrate_cubic_rack_exactly(fmu):
    """A rack moving as a cubic, with its acceleration and jerk passed as
    the first and second derivatives of rack_vy: the FMU's state after 40 ms
    equals an independent tight-tolerance ODE solution (scipy's DOP853 on
    the state space with the same cubic), at 1 ms and at 0.25 ms steps --
    exact for this input, so independent of the step -- while the tangent
    line (no derivatives) is visibly off."""
    from scipy.integrate import solve_ivp

    T = 0.04
    ss = state_space(_params(VARIANT))

    def rhs(t, x):
        y, v, _, _ = _cubic(t)
        return ss.A @ x + ss.B @ np.array([y, v])

    sol = solve_ivp(rhs, (0.0, T), np.zeros(4), method="DOP853", rtol=1e-12, atol=1e-16)
    x = sol.y[:, -1]
    y, v, _, _ = _cubic(T)
    truth = (ss.C @ x + ss.D @ np.array([y, v]))[1:]    # state-only outputs
    scale = np.abs(truth)
    for h in (1e-3, 2.5e-4):
        got = _run_cubic(fmu, h, T)
        # DOP853 at rtol 1e-12 and expm round-off: 1e-8 of each output is far
        # above both and far below the tangent line's error (next assert).
        np.testing.assert_allclose(got, truth, rtol=1e-8, atol=1e-12 * scale.max())
    tangent = _run_cubic(fmu, 1e-3, T, derivatives=False)
    assert np.max(np.abs(tangent - truth) / scale) > 1e-4


def test_input_derivatives_apply_to_one_step(fmu):
    """Derivatives set before a doStep are used by that step only: a second
    step without new ones is the plain tangent step (same as setting them to
    zero explicitly)."""
    h = 1e-3
    runs = []
    for explicit_zero in (False, True):
        s = Session(fmu).init()
        try:
            vr_v = s.vr["rack_vy"]
            s.set({"rack_y": 1e-3, "rack_vy": 0.02})
            s.fmu.setRealInputDerivatives([vr_v, vr_v], [1, 2], [5.0, 300.0])
            s.fmu.doStep(0.0, h)
            if explicit_zero:
                s.fmu.setRealInputDerivatives([vr_v, vr_v], [1, 2], [0.0, 0.0])
            s.fmu.doStep(h, h)
            runs.append(s.get(OUT))
        finally:
            s.close()
    assert runs[0] == runs[1]
    # and the first step did use them
    s = Session(fmu).init()
    try:
        s.set({"rack_y": 1e-3, "rack_vy": 0.02})
        s.fmu.doStep(0.0, h)
        s.fmu.doStep(h, h)
        assert s.get(OUT) != runs[0]
    finally:
        s.close()


def _one_step(fmu, before_step=None):
    """Outputs after one 1 ms step from rack_y = 1 mm, rack_vy = 0.02 m/s;
    ``before_step(session)`` runs after the inputs are set."""
    s = Session(fmu).init()
    try:
        s.set({"rack_y": 1e-3, "rack_vy": 0.02})
        if before_step:
            before_step(s)
        s.fmu.doStep(0.0, 1e-3)
        return s.get(OUT)
    finally:
        s.close()


def _derivatives(s, a=5.0, j=300.0):
    vr = s.vr["rack_vy"]
    s.fmu.setRealInputDerivatives([vr, vr], [1, 2], [a, j])


def test_input_derivative_of_order_zero_is_an_error_and_keeps_nothing(fmu):
    """Order 0 is fmi2Error and the whole call is refused: the valid order-1
    entry of the same call is not used by the next step either."""
    def bad(s):
        vr = s.vr["rack_vy"]
        with pytest.raises(FMICallException) as exc:
            s.fmu.setRealInputDerivatives([vr, vr], [1, 0], [5.0, 1.0])
        assert exc.value.status == fmi2Error

    assert _one_step(fmu, bad) == _one_step(fmu)            # still usable, nothing kept
    assert _one_step(fmu, lambda s: s.fmu.setRealInputDerivatives(
        [s.vr["rack_vy"]], [1], [5.0])) != _one_step(fmu)   # the entry alone acts


def test_full_derivative_table_keeps_nothing_of_the_refused_call(fmu):
    """64 entries fit; a call that would need a 65th is refused whole: its
    rack_vy derivative (the only entry the Steering reads) is not used."""
    def fill_then_overflow(s):
        vy, y = s.vr["rack_vy"], s.vr["rack_y"]
        s.fmu.setRealInputDerivatives([y] * 63, list(range(1, 64)), [1.0] * 63)  # ignored
        with pytest.raises(FMICallException) as exc:
            s.fmu.setRealInputDerivatives([vy, vy], [1, 2], [5.0, 300.0])
        assert exc.value.status == fmi2Error

    def fill_then_fit(s):
        vy, y = s.vr["rack_vy"], s.vr["rack_y"]
        s.fmu.setRealInputDerivatives([y] * 63, list(range(1, 64)), [1.0] * 63)
        s.fmu.setRealInputDerivatives([vy], [1], [5.0])       # the 64th fits and acts

    assert _one_step(fmu, fill_then_overflow) == _one_step(fmu)
    assert _one_step(fmu, fill_then_fit) != _one_step(fmu)


def test_reset_and_state_restore_forget_pending_derivatives(fmu):
    """Derivatives set and not yet used by a step are forgotten by fmi2Reset
    and fmi2SetFMUstate (they are not part of the FMU state): after a
    restore the retried step is the plain one unless the master sends them
    again, and then it equals the original step."""
    plain, with_ders = _one_step(fmu), _one_step(fmu, _derivatives)
    assert plain != with_ders
    s = Session(fmu).init()
    try:
        _derivatives(s)
        s.fmu.reset()
        s.init()
        s.set({"rack_y": 1e-3, "rack_vy": 0.02})
        s.fmu.doStep(0.0, 1e-3)
        assert s.get(OUT) == plain
    finally:
        s.close()
    s = Session(fmu).init()
    try:
        s.set({"rack_y": 1e-3, "rack_vy": 0.02})
        state = s.fmu.getFMUstate()
        _derivatives(s)
        s.fmu.setFMUstate(state)
        s.fmu.doStep(0.0, 1e-3)
        assert s.get(OUT) == plain                  # restored: pending ones dropped
        s.fmu.setFMUstate(state)
        _derivatives(s)
        s.fmu.doStep(0.0, 1e-3)
        assert s.get(OUT) == with_ders              # sent again: the original step
        s.fmu.freeFMUstate(state)
    finally:
        s.close()


def test_cubic_step_split_invariance():
    """For a rack moving as a cubic, one step equals any split (the
    polynomial re-expanded at the split point)."""
    h, h1 = 2e-3, 0.7e-3
    one = SteeringIntegrator(_params(VARIANT))
    y, v, a, j = _cubic(0.0)
    one.advance(y, v, h, a, j)
    split = SteeringIntegrator(_params(VARIANT))
    split.advance(y, v, h1, a, j)
    split.advance(*_cubic(h1)[:2], h - h1, *_cubic(h1)[2:])
    np.testing.assert_allclose(split.x, one.x, rtol=1e-10, atol=1e-14 * np.abs(one.x).max())


# ------------------------------------------------------------ (c) feedthrough
def test_direct_feedthrough_without_step(fmu):
    ky, kv = _rack_jacobian(_params())
    s = Session(fmu).init()
    try:
        assert s.get(["F_rack"])[0] == 0.0
        s.set({"rack_y": 1e-3})                                 # no doStep
        assert s.get(["F_rack"])[0] == pytest.approx(ky * 1e-3, rel=1e-12)
        s.set({"rack_vy": 0.02})
        assert s.get(["F_rack"])[0] == pytest.approx(ky * 1e-3 + kv * 0.02, rel=1e-12)
        # State-only outputs do not move on a set.
        assert s.get(["steering_torque", "steering_wheel_angle"]) == [0.0, 0.0]
        for k in range(20):
            s.fmu.doStep(k * 1e-3, 1e-3)
        f0, tq0 = s.get(["F_rack", "steering_torque"])
        s.set({"rack_y": 1e-3 + 5e-4, "rack_vy": 0.02 - 0.01})
        f1, tq1 = s.get(["F_rack", "steering_torque"])
        assert f1 - f0 == pytest.approx(ky * 5e-4 + kv * -0.01, rel=1e-9)
        assert tq1 == tq0
    finally:
        s.close()


def test_exact_integration_static_in_one_step(fmu):
    """Rack held at -1 mm, one 60 s step (exact integration, no stability
    limit): hands-off, the wheel ends at the pinion angle, torque and rack
    force vanish.  Rack behind the axle: rack to the right = steer left
    (positive steering-wheel angle)."""
    s = Session(fmu).init()
    try:
        s.set({"rack_y": -1e-3, "rack_vy": 0.0})
        s.fmu.doStep(0.0, 60.0)
        F, tq, ang, rate, acc = s.get(OUT)
        c, k_i = s.get(["steering.c_factor_m_per_rev", "steering.intermediate_shaft_Nm_per_rad"])
        theta_p = 2 * math.pi * 1e-3 / c
        f_scale = k_i * theta_p / 1e-3 * theta_p    # k_i g^2 |y|: rack force if locked
        assert ang == pytest.approx(theta_p, rel=1e-9) and ang > 0
        assert abs(tq) < 1e-9 and abs(F) < 1e-10 * f_scale
        assert abs(rate) < 1e-9 and abs(acc) < 1e-6
    finally:
        s.close()


# ------------------------------------------------------------ (d) state
def _drive(s, k0, n, h=1e-3):
    out = []
    for k in range(k0, k0 + n):
        t = k * h
        s.set({"rack_y": 1e-4 * math.sin(70 * t), "rack_vy": 7e-3 * math.cos(70 * t)})
        out.append(s.get(OUT))
        s.fmu.doStep(t, h)
    return np.array(out)


def test_fmu_state_and_serialization_round_trip_bit_for_bit(fmu):
    a = Session(fmu, "a").init(VARIANT)
    b = Session(fmu, "b").init()          # default parameters: the state must rebuild them
    try:
        _drive(a, 0, 30)
        state = a.fmu.getFMUstate()
        blob = a.fmu.serializeFMUstate(state)
        ref = _drive(a, 30, 40)
        a.fmu.setFMUstate(state)
        again = _drive(a, 30, 40)
        assert np.array_equal(ref, again)
        a.fmu.freeFMUstate(state)
        st_b = b.fmu.deSerializeFMUstate(blob)
        b.fmu.setFMUstate(st_b)
        b.fmu.freeFMUstate(st_b)
        other = _drive(b, 30, 40)
        assert np.array_equal(ref, other)
        assert np.abs(ref).max() > 0
    finally:
        a.close()
        b.close()


# ------------------------------------------------------------ (e) instances
def test_two_instances_run_independently(fmu):
    solo = Session(fmu, "solo").init()
    try:
        ref = _drive(solo, 0, 50)
    finally:
        solo.close()
    a = Session(fmu, "a").init()
    b = Session(fmu, "b").init(VARIANT)
    try:
        ra, rb = [], []
        for k in range(50):            # interleaved, different inputs and parameters
            ra.append(_drive(a, k, 1)[0])
            b.set({"rack_y": -3e-4, "rack_vy": 0.0})
            rb.append(b.get(OUT))
            b.fmu.doStep(k * 1e-3, 1e-3)
        assert np.array_equal(np.array(ra), ref)
        assert not np.allclose(np.array(rb)[-1], ref[-1])
    finally:
        a.close()
        b.close()


# ------------------------------------------------------------ (f) bad input
def test_nan_input_raises_and_logs(fmu):
    s = Session(fmu).init()
    try:
        with pytest.raises(FMICallException):
            s.set({"rack_y": float("nan")})
        assert any("rack_y" in m and "nan" in m and "allowed" in m for m in s.messages), \
            s.messages
    finally:
        s.close()


@pytest.mark.parametrize("name,value", [("steering.column_inertia_kgm2", 0.0),
                                        ("steering.wheel_inertia_kgm2", -0.01),
                                        ("steering.torsion_bar_Nm_per_rad", -5.0)])
def test_non_physical_parameter_raises_and_logs(fmu, name, value):
    s = Session(fmu)
    try:
        s.fmu.setupExperiment(startTime=0.0)
        s.fmu.enterInitializationMode()
        with pytest.raises(FMICallException):
            s.set({name: value})
        msg = [m for m in s.messages if name in m]
        assert msg and repr(value) in msg[0] and "allowed (0, " in msg[0], s.messages
    finally:
        s.close()
    # The process lives on and the FMU still works.
    ok = Session(fmu).init()
    try:
        ok.set({"rack_y": 1e-3})
        ok.fmu.doStep(0.0, 1e-3)
        assert all(math.isfinite(x) for x in ok.get(OUT))
    finally:
        ok.close()


def test_bad_input_status_is_fmi2error(fmu):
    """The slave reports the error to the native loader, which returns
    fmi2Error (pythonfmu alone would return fmi2Fatal)."""
    s = Session(fmu).init()
    try:
        with pytest.raises(FMICallException) as exc:
            s.set({"rack_y": float("nan")})
        assert exc.value.status == fmi2Error
    finally:
        s.close()


def test_repeated_errors_then_terminate_do_not_crash_host(fmu):
    """Several errors in one instance, then terminate / free, then a new
    instance: run in a child process so that a crash is a test failure, not
    the end of the test run (pythonfmu 0.7 released the slave object on
    every error; a second error followed by fmi2Terminate used to segfault)."""
    code = f"""
import math, sys
sys.path.insert(0, {str(Path(__file__).resolve().parent)!r})
from fmpy.fmi1 import FMICallException
from fmu_helpers import Session
s = Session({str(fmu)!r}).init()
for bad in ({{"rack_y": float("nan")}}, {{"rack_vy": float("inf")}}, {{"rack_y": float("nan")}}):
    try:
        s.set(bad)
    except FMICallException:
        pass
try:
    s.fmu.doStep(0.0, -1.0)
except FMICallException:
    pass
s.set({{"rack_y": 1e-3}})
s.fmu.doStep(0.0, 1e-3)
assert all(math.isfinite(x) for x in s.get(["F_rack", "steering_torque"]))
s.close()
t = Session({str(fmu)!r}).init()
t.fmu.doStep(0.0, 1e-3)
t.close()
print("survived")
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "survived" in r.stdout, (r.returncode, r.stdout, r.stderr[-2000:])


# ------------------------------------------------------------ (g) physics
def test_physics_static_hands_off():
    """Rack held: the wheel ends at the pinion angle, torsion-bar torque and
    rack force are zero (hands-off: nothing holds the wheel)."""
    p = SteeringParameters()
    m = SteeringIntegrator(p)
    y0 = 2e-3
    for _ in range(3):
        m.advance(y0, 0.0, 20.0)
    F, tq, ang, rate, acc = m.outputs(y0, 0.0)
    theta_p = gear_ratio(p) * y0
    assert theta_p == pytest.approx(-2 * math.pi * y0 / p.c_factor)   # rack behind the axle
    assert ang == pytest.approx(theta_p, rel=1e-10)
    f_scale = p.intermediate_shaft * gear_ratio(p) ** 2 * y0     # rack force if locked
    assert abs(tq) < 1e-10 * p.torsion_bar * abs(theta_p)
    assert abs(F) < 1e-10 * f_scale and abs(rate) < 1e-12


def test_physics_static_hands_on_with_eps():
    """Hands on (k_h) and EPS gain G, rack held: closed-form statics.  The
    driver's torque T_t = -k_h theta_sw holds the wheel, and the rack force
    is g (1 + G) T_t: the assist multiplies the driver's effort."""
    p = SteeringParameters(eps_gain=1.5, hand_stiffness=30.0, hand_damping=0.2)
    g, a, kt, ki, kh = gear_ratio(p), 2.5, p.torsion_bar, p.intermediate_shaft, 30.0
    y0 = 1e-3
    # k_i (g y - th_c) + a k_t (th_w - th_c) = 0;  k_t (th_w - th_c) + k_h th_w = 0
    K = np.array([[ki + a * kt, -a * kt], [-kt, kt + kh]])
    th_c, th_w = np.linalg.solve(K, [ki * g * y0, 0.0])
    m = SteeringIntegrator(p)
    m.advance(y0, 0.0, 100.0)
    F, tq, ang, _, _ = m.outputs(y0, 0.0)
    assert ang == pytest.approx(th_w, rel=1e-9)
    assert tq == pytest.approx(kt * (th_w - th_c), rel=1e-9)
    assert tq == pytest.approx(-kh * th_w, rel=1e-9)
    assert F == pytest.approx(g * a * tq, rel=1e-9)


@pytest.mark.parametrize("params", [{}, {"eps_gain": 3.0, "hand_stiffness": 10.0,
                                         "hand_damping": 0.3, "hand_inertia": 0.01,
                                         "rack_behind_axle": False}])
def test_state_space_matches_closed_form_frf(params):
    p = SteeringParameters(**params)
    ss = state_space(p)
    f = np.array([0.5, 3.0, 8.6, 20.0, 60.0, 104.0, 300.0])
    H = frequency_response(p, f)
    for i, name in enumerate(ss.outputs):
        for fk, hk in zip(f, H[name]):
            s = 2j * math.pi * fk
            u = np.array([1.0, s])                  # v = s y
            x = np.linalg.solve(s * np.eye(4) - ss.A, ss.B @ u)
            assert ss.C[i] @ x + ss.D[i] @ u == pytest.approx(hk, rel=1e-9, abs=1e-12), \
                (name, fk)
    # Stable for the EPS gain (similar to a symmetric positive-definite system).
    assert np.linalg.eigvals(ss.A).real.max() < 0


def test_state_space_feedthrough_structure():
    ss = state_space()
    assert ss.inputs == ("rack_y", "rack_vy")
    assert np.array_equal(ss.D[1:] != 0, np.zeros((4, 2), bool))
    assert np.all(ss.D[0] != 0)
    inst = Steering(instance_name="t")
    inst._do_setup({n: inst.values[n] for n in inst.parameters})
    assert inst.output_dependencies()["F_rack"] == ["rack_y", "rack_vy"]


def test_exact_foh_step_split_invariance():
    """For a rack moving linearly, one step of h equals any split."""
    y0, v0, h = 1e-3, 0.05, 2e-3
    one = SteeringIntegrator()
    one.advance(y0, v0, h)
    split = SteeringIntegrator()
    split.advance(y0, v0, 0.7e-3)
    split.advance(y0 + v0 * 0.7e-3, v0, 1.3e-3)
    np.testing.assert_allclose(split.x, one.x, rtol=1e-11, atol=1e-15 * np.abs(one.x).max())


def test_rack_force_independent_of_rack_side_sign():
    f = [2.0, 15.0, 40.0]
    a = frequency_response(SteeringParameters(rack_behind_axle=True), f)
    b = frequency_response(SteeringParameters(rack_behind_axle=False), f)
    np.testing.assert_allclose(a["F_rack"], b["F_rack"], rtol=1e-14)
    np.testing.assert_allclose(a["steering_torque"], -b["steering_torque"], rtol=1e-14)


@pytest.mark.parametrize("bad", [{"wheel_inertia": 0.0}, {"c_factor": -0.05},
                                 {"rack_damping": -1.0}, {"torsion_bar": float("nan")}])
def test_physics_rejects_non_physical_parameters(bad):
    with pytest.raises(SteeringParameterError, match=next(iter(bad))):
        SteeringParameters(**bad)


# ------------------------------------------------------------ packaging, data
def test_defaults_equal_shipped_vehicle_file():
    from fmus.suspension.vehicle import SCHEMA, default_vehicle, get
    veh = default_vehicle()
    table = {v.name: v for v in VARIABLES}
    for key, f in SCHEMA.items():
        if key.startswith("steering."):
            v = table[key]
            assert v.start == get(veh, key), key
            assert (v.min, v.max, v.exclusive_min) == (f.lo, f.hi, f.positive), key
    hp = veh["hardpoints"]
    assert table["steering.rack_behind_axle"].start == (hp["tie_rod_outer_m"][0]
                                                        < hp["wheel_centre_m"][0])


def test_shipped_code_is_self_contained():
    """Physics: numpy/scipy only; the slave: the framework and this folder,
    never the suspension package or python-control."""
    allowed = {"steering.py": ({"__future__", "math", "dataclasses", "numpy", "scipy"}, set()),
               "fmu.py": ({"__future__", "numpy"}, {(2, "framework.slave"),
                                                     (2, "framework.variables"),
                                                     (1, "steering")})}
    for fname, (absolute, relative) in allowed.items():
        for node in ast.walk(ast.parse((STEERING_DIR / fname).read_text())):
            if isinstance(node, ast.Import):
                assert {a.name.split(".")[0] for a in node.names} <= absolute, (fname, node)
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                assert node.module.split(".")[0] in absolute, (fname, node.module)
            elif isinstance(node, ast.ImportFrom):
                assert (node.level, node.module) in relative, (fname, node.level, node.module)


def test_readme_table_up_to_date():
    from fmus.framework.docs import render
    text = (STEERING_DIR / "README.md").read_text()
    assert render(text, VARIABLES) == text


def test_without_native_loader_no_interpolation_is_declared(fmu, tmp_path):
    """A plain pythonfmu binary has no fmi2SetRealInputDerivatives of ours:
    the FMU then does not declare canInterpolateInputs (a master holds its
    inputs), refuses derivatives with fmi2Error and steps as the tangent
    line, like the loader build without derivatives."""
    import fmpy

    from fmus.framework.build import build_fmu
    path = build_fmu("Steering", tmp_path, native_loader=False)
    assert not fmpy.read_model_description(str(path)).coSimulation.canInterpolateInputs

    def refused(s):
        with pytest.raises(FMICallException) as exc:
            _derivatives(s)
        assert exc.value.status == fmi2Error     # pythonfmu's own: not supported

    assert _one_step(path, refused) == pytest.approx(_one_step(fmu), rel=1e-12)
    assert _one_step(fmu, _derivatives) != _one_step(fmu)   # the loader build uses them


NULL_CALLS = """
import ctypes, sys
sys.path.insert(0, {tests!r})
from fmu_helpers import Session
s = Session({fmu!r}).init()          # the loader is up and Python runs
lib = s.fmu.dll
for name, args in (("fmi2Reset", (None,)), ("fmi2Terminate", (None,)),
                   ("fmi2SetFMUstate", (None, None)), ("fmi2GetReal", (None, None, 0, None)),
                   ("fmi2DoStep", (None, ctypes.c_double(0.0), ctypes.c_double(1e-3), 1)),
                   ("fmi2SetRealInputDerivatives", (None, None, 0, None, None))):
    f = getattr(lib, name)
    f.restype = ctypes.c_int
    print(name, f(*args), flush=True)
s.close()
"""


def test_null_component_is_an_error_not_a_crash(fmu):
    """A host that passes a NULL component gets fmi2Error from the loader
    instead of a crash inside pythonfmu (run in a child process: a crash
    must fail this test, not the test session)."""
    import subprocess
    import sys
    from pathlib import Path

    code = NULL_CALLS.format(tests=str(Path(__file__).parent), fmu=str(fmu))
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 0, f"crashed ({p.returncode}): {p.stderr[-2000:]}"
    results = dict(line.split() for line in p.stdout.splitlines())
    assert len(results) == 6 and set(results.values()) == {str(fmi2Error)}, results
