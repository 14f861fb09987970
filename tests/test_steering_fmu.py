"""The built Steering FMU (the upper column: steering wheel, hands,
torsion bar, EPS law, driven by the lower-column angle) through fmpy
against independent truth (the closed-form 1-DOF frequency response and
statics), FMI conformance, the step-end outputs, state handling, several
instances, bad input; plus plain-physics tests of
``fmus/steering/steering.py`` (the upper column and the whole-column
reference)."""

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
from fmu_helpers import Session, shipped_steering

from fmus.steering.fmu import Steering
from fmus.steering.interface import PARAMETER_FIELDS, VARIABLES
from fmus.steering.steering import (
    FEEDTHROUGH_STRUCTURE,
    OUTPUTS,
    SteeringIntegrator,
    SteeringParameterError,
    foh_error_bound,
    frequency_response,
    gear_ratio,
    state_space,
    upper_state_space,
)

OUT = [n for n, _, _ in OUTPUTS]
STEERING_DIR = Path(__file__).resolve().parent.parent / "fmus" / "steering"

#: EPS on, driver hands on (stiffness, damping, arm inertia), more wheel
#: damping: every term of the upper column is exercised.
VARIANT = {"steering.eps_assist_gain": 2.0, "steering.hand_stiffness_Nm_per_rad": 20.0,
           "steering.hand_damping_Nms_per_rad": 0.5, "steering.hand_inertia_kgm2": 0.02,
           "steering.wheel_damping_Nms_per_rad": 0.3}


def _params(fmu_values=None):
    """SteeringParameters from FMU parameter values (defaults elsewhere)."""
    v = {x.name: x.start for x in VARIABLES if x.causality == "parameter"}
    v.update(fmu_values or {})
    return shipped_steering(**{f: v[n] for n, f in PARAMETER_FIELDS.items()})


def _wheel(p, s):
    """Closed-form theta_sw / theta_c of the upper column at Laplace ``s``:
    k_t / ((J_sw + J_h) s^2 + (c_sw + c_h) s + k_t + k_h)."""
    return p.torsion_bar / ((p.wheel_inertia + p.hand_inertia) * s * s
                            + (p.wheel_damping + p.hand_damping) * s
                            + p.torsion_bar + p.hand_stiffness)


def _closed_form(p, f_hz):
    """Closed-form response of every output per unit column angle (the
    torsion bar twists by theta_sw - theta_c = (H_w - 1) theta_c)."""
    s = 2j * math.pi * np.asarray(f_hz, dtype=float)
    hw = _wheel(p, s)
    kt, a = p.torsion_bar, 1.0 + p.eps_gain
    return {"steering_torque": kt * (hw - 1.0), "column_torque": a * kt * (hw - 1.0),
            "steering_wheel_angle": hw, "steering_wheel_rate": s * hw,
            "steering_wheel_acceleration": s * s * hw}


def _drive_column(s, steps=30):
    """Move the column as a 60 rad/s sinusoid for ``steps`` 1 ms steps (a
    non-trivial wheel state); returns the column_angle [rad], column_rate
    [rad/s] set last."""
    for k in range(steps):
        t = k * 1e-3
        y, v = 0.1 * math.sin(60 * t), 6.0 * math.cos(60 * t)
        s.set({"column_angle": y, "column_rate": v})
        s.fmu.doStep(t, 1e-3)
    return y, v


@pytest.fixture(scope="module")
def fmu(fmu_paths):
    return fmu_paths["Steering"]


# ------------------------------------------------------------ (a) FRF
def _characteristic_roots(p):
    """Roots of Z_w(s) = (J_sw + J_h) s^2 + (c_sw + c_h) s + k_t + k_h."""
    return np.roots([p.wheel_inertia + p.hand_inertia, p.wheel_damping + p.hand_damping,
                     p.torsion_bar + p.hand_stiffness])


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
    """Drive column_angle = Y sin(w t), column_rate = Y w cos(w t) (set at
    each communication point), outputs read at the same point after the
    set."""
    s = Session(fmu).init(params)
    try:
        vr_in = [s.vr["column_angle"], s.vr["column_rate"]]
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
    """Steady-state amplitude and phase of the torsion-bar and column
    torques, the steering-wheel angle and acceleration vs the closed-form
    1-DOF frequency response theta_sw / theta_c = k_t / ((J_sw + J_h) s^2
    + (c_sw + c_h) s + k_t + k_h) (:func:`_closed_form`).

    Error budget: the FMU integrates exactly for the column moving along
    the tangent y0 + v0 tau over each step, so the only error is the
    input's: at most (w h)^2 / 2 of Y in displacement
    (:func:`foh_error_bound`; the rate enters only through that tangent,
    the wheel is driven by the angle through k_t).  That bounds the
    relative error of theta_sw; the torques see theta_sw - theta_c with
    theta_c exact at the sample (set before the read), so their relative
    bound is scaled by |H_w| / |H_w - 1|.  x1.2 for the input error's
    sampling-band content (near 1/h = 10 kHz, attenuated by the wheel's
    roll-off).  It bounds the complex relative error, hence both the
    amplitude ratio and the phase [rad].  Measured: 0.28 to 0.56 of the
    bound."""
    h, T, Y = 1e-4, 0.5, 1e-3
    p = _params(params)
    t, rows = _run_sine(fmu, f_hz, h, T, Y, params)
    w = 2 * math.pi * f_hz
    H = _closed_form(p, f_hz)
    hw = H["steering_wheel_angle"]
    ey, _ = foh_error_bound(f_hz, h)
    roots = _characteristic_roots(p)
    for name in ("steering_torque", "column_torque", "steering_wheel_angle",
                 "steering_wheel_acceleration"):
        torque = name.endswith("_torque")
        bound = 1.2 * ey * (abs(hw) / abs(hw - 1.0) if torque else 1.0)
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
    """The torsion bar transmits the column angle directly (the torques and
    the wheel acceleration); the wheel's angle and rate are states only.
    Only the upper column's parameters are here: the gear's belong to the
    Suspension FMU."""
    from fmus.suspension.interface import GEAR_FIELDS

    s = Session(fmu)
    try:
        deps = {u.variable.name: {d.name for d in (u.dependencies or [])} for u in s.md.outputs}
        assert deps == {"steering_torque": {"column_angle"}, "column_torque": {"column_angle"},
                        "steering_wheel_angle": set(), "steering_wheel_rate": set(),
                        "steering_wheel_acceleration": {"column_angle"}}
        assert [v.name for v in s.md.modelVariables if v.causality == "input"] \
            == ["column_angle", "column_rate"]
        assert all(v.unit for v in s.md.modelVariables if v.type == "Real")
        assert (s.var["column_angle"].unit, s.var["column_rate"].unit,
                s.var["column_torque"].unit) == ("rad", "rad/s", "N.m")
        assert s.var["steering.torsion_bar_Nm_per_rad"].unit == "N.m/rad"
        params = {v.name for v in s.md.modelVariables if v.causality == "parameter"}
        assert params == set(PARAMETER_FIELDS)
        assert not params & set(GEAR_FIELDS)
        assert not {"rack_y", "rack_vy", "F_rack", "F_rack_rate", "F_rack_accel",
                    "F_rack_column"} & set(s.var)
        assert s.md.coSimulation.canGetAndSetFMUstate
        assert s.md.coSimulation.canSerializeFMUstate
    finally:
        s.close()


def test_outputs_after_a_step_use_the_column_angle_at_the_step_end(fmu):
    """After a doStep and until new inputs are set, the torsion-bar torque
    is k_t (theta_sw - (y0 + v0 h)), the column where the step's tangent
    took it (a Jacobi master reading before it sets gets the torque at the
    step end, not one with a column angle a step old); the column torque is
    (1 + G) times it, the wheel acceleration uses the same angle.  A read
    repeated before any set gives the same values; setting new inputs then
    uses the new angle."""
    p = _params(VARIANT)
    kt, a, jw = p.torsion_bar, 1.0 + p.eps_gain, p.wheel_inertia + p.hand_inertia
    h = 1e-3
    s = Session(fmu).init(VARIANT)
    try:
        _drive_column(s)
        y0, v0 = 0.05, -2.0
        s.set({"column_angle": y0, "column_rate": v0})
        s.fmu.doStep(0.03, h)
        tq, tc, ang, rate, acc = s.get(OUT)
        y_end = y0 + v0 * h
        # Products and sums of O(1e2) numbers: round-off only.
        assert tq == pytest.approx(kt * (ang - y_end), rel=1e-12)
        assert tc == pytest.approx(a * kt * (ang - y_end), rel=1e-12)
        assert acc == pytest.approx((-kt * (ang - y_end) - p.hand_stiffness * ang
                                     - (p.wheel_damping + p.hand_damping) * rate) / jw,
                                    rel=1e-12)
        # ... and not the stale input: the difference is k_t v0 h = 0.2 N m.
        assert abs(tq - kt * (ang - y0)) == pytest.approx(kt * abs(v0) * h, rel=1e-9)
        assert s.get(OUT) == [tq, tc, ang, rate, acc]      # a second read: the same
        y1 = 0.04
        s.set({"column_angle": y1})
        tq1, tc1, ang1, _, _ = s.get(OUT)
        assert ang1 == ang
        assert tq1 == pytest.approx(kt * (ang - y1), rel=1e-12)
        assert tc1 == pytest.approx(a * kt * (ang - y1), rel=1e-12)
    finally:
        s.close()


def test_step_end_angle_follows_the_input_derivatives(fmu):
    """With column acceleration a and jerk j (the derivatives of
    column_rate), the column at the step end is y0 + v0 h + a h^2 / 2 +
    j h^3 / 6, and the torque after the step uses it."""
    p = _params()
    h, y0, v0, acc, jerk = 2e-3, 0.02, 0.5, -40.0, 6000.0
    s = Session(fmu).init()
    try:
        s.set({"column_angle": y0, "column_rate": v0})
        vr = s.vr["column_rate"]
        s.fmu.setRealInputDerivatives([vr, vr], [1, 2], [acc, jerk])
        s.fmu.doStep(0.0, h)
        tq, _, ang, _, _ = s.get(OUT)
        y_end = y0 + v0 * h + acc * h * h / 2 + jerk * h ** 3 / 6
        assert tq == pytest.approx(p.torsion_bar * (ang - y_end), rel=1e-12)
        # the cubic's share is visible: |k_t (a h^2/2 + j h^3/6)| = 7.2e-3 N m,
        # 1e9 times the round-off of the assertion above
        assert abs(tq - p.torsion_bar * (ang - y0 - v0 * h)) > 5e-3
    finally:
        s.close()


# ------------------------------------------------------------ input derivatives
def _cubic(t):
    """Column motion y = c0 + c1 t + c2 t^2/2 + c3 t^3/6 [rad] and its
    derivatives (rate, acceleration, jerk) at ``t`` [s]."""
    c0, c1, c2, c3 = 0.02, 0.3, -40.0, 6000.0
    return (c0 + c1 * t + c2 * t * t / 2 + c3 * t ** 3 / 6, c1 + c2 * t + c3 * t * t / 2,
            c2 + c3 * t, c3)


def _run_cubic(fmu, h, T, derivatives=True):
    s = Session(fmu).init(VARIANT)
    try:
        vr_v = s.vr["column_rate"]
        n = int(round(T / h))
        for k in range(n):
            t = k * h
            y, v, a, j = _cubic(t)
            s.set({"column_angle": y, "column_rate": v})
            if derivatives:
                s.fmu.setRealInputDerivatives([vr_v, vr_v], [1, 2], [a, j])
            s.fmu.doStep(t, h)
        return np.array(s.get(OUT))
    finally:
        s.close()


def test_declares_can_interpolate_inputs(fmu):
    import fmpy
    assert fmpy.read_model_description(str(fmu)).coSimulation.canInterpolateInputs is True


def test_input_derivatives_integrate_cubic_column_exactly(fmu):
    """A column moving as a cubic, with its acceleration and jerk passed as
    the first and second derivatives of column_rate: the FMU's outputs
    after 40 ms equal an independent tight-tolerance ODE solution (scipy's
    DOP853 on the upper column with the same cubic), at 1 ms and at 0.25 ms
    steps -- exact for this input, so independent of the step; the
    torques too, read before any new input (the step-end column angle is
    the cubic's) -- while the tangent line (no derivatives) is visibly
    off."""
    from scipy.integrate import solve_ivp

    T = 0.04
    ss = upper_state_space(_params(VARIANT))

    def rhs(t, x):
        y, v, _, _ = _cubic(t)
        return ss.A @ x + ss.B @ np.array([y, v])

    sol = solve_ivp(rhs, (0.0, T), np.zeros(2), method="DOP853", rtol=1e-12, atol=1e-16)
    x = sol.y[:, -1]
    y, v, _, _ = _cubic(T)
    truth = ss.C @ x + ss.D @ np.array([y, v])
    scale = np.abs(truth)
    assert scale.min() > 0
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
            vr_v = s.vr["column_rate"]
            s.set({"column_angle": 0.1, "column_rate": 2.0})
            s.fmu.setRealInputDerivatives([vr_v, vr_v], [1, 2], [500.0, 3e4])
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
        s.set({"column_angle": 0.1, "column_rate": 2.0})
        s.fmu.doStep(0.0, h)
        s.fmu.doStep(h, h)
        assert s.get(OUT) != runs[0]
    finally:
        s.close()


def _one_step(fmu, before_step=None):
    """Outputs after one 1 ms step from column_angle = 0.1 rad, column_rate
    = 2 rad/s; ``before_step(session)`` runs after the inputs are set."""
    s = Session(fmu).init()
    try:
        s.set({"column_angle": 0.1, "column_rate": 2.0})
        if before_step:
            before_step(s)
        s.fmu.doStep(0.0, 1e-3)
        return s.get(OUT)
    finally:
        s.close()


def _derivatives(s, a=500.0, j=3e4):
    vr = s.vr["column_rate"]
    s.fmu.setRealInputDerivatives([vr, vr], [1, 2], [a, j])


def test_input_derivative_of_order_zero_is_an_error_and_keeps_nothing(fmu):
    """Order 0 is fmi2Error and the whole call is refused: the valid order-1
    entry of the same call is not used by the next step either."""
    def bad(s):
        vr = s.vr["column_rate"]
        with pytest.raises(FMICallException) as exc:
            s.fmu.setRealInputDerivatives([vr, vr], [1, 0], [500.0, 1.0])
        assert exc.value.status == fmi2Error

    assert _one_step(fmu, bad) == _one_step(fmu)            # still usable, nothing kept
    assert _one_step(fmu, lambda s: s.fmu.setRealInputDerivatives(
        [s.vr["column_rate"]], [1], [500.0])) != _one_step(fmu)   # the entry alone acts


def test_full_derivative_table_keeps_nothing_of_the_refused_call(fmu):
    """64 entries fit; a call that would need a 65th is refused whole: its
    column_rate derivative (the only entry the Steering reads) is not
    used."""
    def fill_then_overflow(s):
        vy, y = s.vr["column_rate"], s.vr["column_angle"]
        s.fmu.setRealInputDerivatives([y] * 63, list(range(1, 64)), [1.0] * 63)  # ignored
        with pytest.raises(FMICallException) as exc:
            s.fmu.setRealInputDerivatives([vy, vy], [1, 2], [500.0, 3e4])
        assert exc.value.status == fmi2Error

    def fill_then_fit(s):
        vy, y = s.vr["column_rate"], s.vr["column_angle"]
        s.fmu.setRealInputDerivatives([y] * 63, list(range(1, 64)), [1.0] * 63)
        s.fmu.setRealInputDerivatives([vy], [1], [500.0])       # the 64th fits and acts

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
        s.set({"column_angle": 0.1, "column_rate": 2.0})
        s.fmu.doStep(0.0, 1e-3)
        assert s.get(OUT) == plain
    finally:
        s.close()
    s = Session(fmu).init()
    try:
        s.set({"column_angle": 0.1, "column_rate": 2.0})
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
    """For a column moving as a cubic, one step equals any split (the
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
    """A set of column_angle moves the torques and the wheel acceleration at
    once (closed form: -k_t theta_c, -(1 + G) k_t theta_c, k_t theta_c /
    (J_sw + J_h) with the wheel at rest), the wheel's angle and rate do not;
    column_rate has no direct effect at all."""
    p = _params(VARIANT)
    kt, a, jw = p.torsion_bar, 1.0 + p.eps_gain, p.wheel_inertia + p.hand_inertia
    s = Session(fmu).init(VARIANT)
    try:
        assert s.get(OUT) == [0.0] * 5
        s.set({"column_angle": 0.01})                          # no doStep
        tq, tc, ang, rate, acc = s.get(OUT)
        # one product each: round-off only
        assert tq == pytest.approx(-kt * 0.01, rel=1e-14)
        assert tc == pytest.approx(-a * kt * 0.01, rel=1e-14)
        assert acc == pytest.approx(kt * 0.01 / jw, rel=1e-14)
        assert (ang, rate) == (0.0, 0.0)
        s.set({"column_rate": 3.0})
        assert s.get(OUT) == [tq, tc, ang, rate, acc]
        for k in range(20):
            s.fmu.doStep(k * 1e-3, 1e-3)
        s.set({"column_angle": 0.01, "column_rate": 3.0})  # the inputs as they were
        tq0, tc0, ang0, rate0, _ = s.get(OUT)
        s.set({"column_angle": 0.015})
        tq1, tc1, ang1, rate1, _ = s.get(OUT)
        assert tq1 - tq0 == pytest.approx(-kt * 0.005, rel=1e-9)
        assert tc1 - tc0 == pytest.approx(-a * kt * 0.005, rel=1e-9)
        assert (ang1, rate1) == (ang0, rate0)
    finally:
        s.close()


@pytest.mark.parametrize("params", [None, VARIANT], ids=["hands-off", "hands-on-eps"])
def test_exact_integration_static_in_one_step(fmu, params):
    """Column held at 0.1 rad, one 60 s step (exact integration, no
    stability limit; the slowest decay, c/(2 J) = 0.5 1/s, leaves e^-30):
    closed-form statics theta_sw = k_t theta_c / (k_t + k_h), torque
    k_t (theta_sw - theta_c) = -k_h theta_sw, column torque (1 + G) times
    it.  Hands-off the wheel ends at the column angle with no torque."""
    p = _params(params)
    kt, kh, a = p.torsion_bar, p.hand_stiffness, 1.0 + p.eps_gain
    th_c = 0.1
    s = Session(fmu).init(params)
    try:
        s.set({"column_angle": th_c, "column_rate": 0.0})
        s.fmu.doStep(0.0, 60.0)
        tq, tc, ang, rate, acc = s.get(OUT)
    finally:
        s.close()
    th_w = kt * th_c / (kt + kh)
    t_ref = kt * th_c                                  # torque if the wheel were held
    # e^-30 of the initial deflection plus expm round-off
    assert ang == pytest.approx(th_w, rel=1e-9)
    assert abs(tq - kt * (th_w - th_c)) < 1e-9 * t_ref
    assert abs(tq + kh * th_w) < 1e-9 * t_ref
    assert abs(tc - a * kt * (th_w - th_c)) < 1e-9 * a * t_ref
    assert abs(rate) < 1e-9 and abs(acc) < 1e-6
    if kh == 0.0:
        assert ang == pytest.approx(th_c, rel=1e-9) and abs(tq) < 1e-9 * t_ref
    else:
        assert tq < -0.1 * t_ref                       # the hands hold the wheel back


# ------------------------------------------------------------ (d) state
def _drive(s, k0, n, h=1e-3):
    out = []
    for k in range(k0, k0 + n):
        t = k * h
        s.set({"column_angle": 0.01 * math.sin(70 * t), "column_rate": 0.7 * math.cos(70 * t)})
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
            b.set({"column_angle": -0.03, "column_rate": 0.0})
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
            s.set({"column_angle": float("nan")})
        assert any("column_angle" in m and "nan" in m and "allowed" in m for m in s.messages), \
            s.messages
    finally:
        s.close()


@pytest.mark.parametrize("name,value", [("steering.wheel_inertia_kgm2", 0.0),
                                        ("steering.wheel_inertia_kgm2", -0.01),
                                        ("steering.torsion_bar_Nm_per_rad", 0.0),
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
        ok.set({"column_angle": 0.1})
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
            s.set({"column_angle": float("nan")})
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
for bad in ({{"column_angle": float("nan")}}, {{"column_rate": float("inf")}},
            {{"column_angle": float("nan")}}):
    try:
        s.set(bad)
    except FMICallException:
        pass
try:
    s.fmu.doStep(0.0, -1.0)
except FMICallException:
    pass
s.set({{"column_angle": 0.1}})
s.fmu.doStep(0.0, 1e-3)
assert all(math.isfinite(x) for x in s.get(["column_torque", "steering_torque"]))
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
    """Column held: the wheel ends at the column angle, the torsion-bar and
    column torques are zero (hands-off: nothing holds the wheel)."""
    m = SteeringIntegrator(shipped_steering())
    y0 = 0.2
    for _ in range(3):
        m.advance(y0, 0.0, 20.0)
    tq, tc, ang, rate, acc = m.outputs(y0, 0.0)
    # e^-30 of the start deflection: below 1e-10 relative
    assert ang == pytest.approx(y0, rel=1e-10)
    assert abs(tq) < 1e-10 * 100.0 * y0 and abs(tc) < 1e-10 * 100.0 * y0
    assert abs(rate) < 1e-12


def test_physics_static_hands_on_with_eps():
    """Hands on (k_h) and EPS gain G, column held: theta_sw = k_t theta_c /
    (k_t + k_h); the driver's torque T_t = -k_h theta_sw holds the wheel
    and the column gets (1 + G) T_t: the assist multiplies the driver's
    effort."""
    p = shipped_steering(eps_gain=1.5, hand_stiffness=30.0, hand_damping=0.2)
    kt, kh, th_c = p.torsion_bar, 30.0, 0.1
    th_w = kt * th_c / (kt + kh)
    m = SteeringIntegrator(p)
    m.advance(th_c, 0.0, 100.0)
    tq, tc, ang, _, _ = m.outputs(th_c, 0.0)
    assert ang == pytest.approx(th_w, rel=1e-9)
    assert tq == pytest.approx(kt * (th_w - th_c), rel=1e-9)
    assert tq == pytest.approx(-kh * th_w, rel=1e-9)
    assert tc == pytest.approx(2.5 * tq, rel=1e-9)


def test_whole_column_static_hands_on_with_eps():
    """The whole-column reference (rack-driven), rack held: its DC gain
    equals the closed-form 2x2 statics; the rack force is g (1 + G) T_t."""
    p = shipped_steering(eps_gain=1.5, hand_stiffness=30.0, hand_damping=0.2)
    g, a, kt, ki, kh = gear_ratio(p), 2.5, p.torsion_bar, p.intermediate_shaft, 30.0
    y0 = 1e-3
    # k_i (g y - th_c) + a k_t (th_w - th_c) = 0;  k_t (th_w - th_c) + k_h th_w = 0
    K = np.array([[ki + a * kt, -a * kt], [-kt, kt + kh]])
    th_c, th_w = np.linalg.solve(K, [ki * g * y0, 0.0])
    ss = state_space(p)
    u = np.array([y0, 0.0])
    F, tq, ang, rate, _ = ss.D @ u - ss.C @ np.linalg.solve(ss.A, ss.B @ u)
    # two small well-conditioned solves: 1e-9 is round-off
    assert ang == pytest.approx(th_w, rel=1e-9)
    assert tq == pytest.approx(kt * (th_w - th_c), rel=1e-9)
    assert tq == pytest.approx(-kh * th_w, rel=1e-9)
    assert F == pytest.approx(g * a * tq, rel=1e-9)
    assert rate == 0.0 or abs(rate) < 1e-15


@pytest.mark.parametrize("params", [{}, {"eps_gain": 3.0, "hand_stiffness": 10.0,
                                         "hand_damping": 0.3, "hand_inertia": 0.01,
                                         "rack_behind_axle": False}])
def test_state_space_matches_closed_form_frf(params):
    """The whole column (the reference) vs its closed-form 2-DOF FRF."""
    p = shipped_steering(**params)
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


@pytest.mark.parametrize("params", [{}, {"eps_gain": 3.0, "hand_stiffness": 10.0,
                                         "hand_damping": 0.3, "hand_inertia": 0.01,
                                         "wheel_damping": 0.2}])
def test_upper_state_space_matches_closed_form_frf(params):
    """The upper column vs the closed-form 1-DOF response (a 2x2 solve
    against a ratio of polynomials: 1e-10 relative is round-off, also at
    the 7 Hz wheel resonance)."""
    p = shipped_steering(**params)
    ss = upper_state_space(p)
    assert ss.outputs == tuple(OUT) and ss.inputs == ("column_angle", "column_rate")
    f = np.array([0.5, 3.0, 7.1, 8.6, 20.0, 60.0, 300.0])
    H = _closed_form(p, f)
    for i, name in enumerate(ss.outputs):
        for fk, hk in zip(f, H[name]):
            s = 2j * math.pi * fk
            u = np.array([1.0, s])                  # column_rate = s column_angle
            x = np.linalg.solve(s * np.eye(2) - ss.A, ss.B @ u)
            assert ss.C[i] @ x + ss.D[i] @ u == pytest.approx(hk, rel=1e-10), (name, fk)
    assert np.linalg.eigvals(ss.A).real.max() < 0


def test_state_space_feedthrough_structure():
    """Whole column: only F_rack sees the rack directly.  Upper column: the
    nonzeros of D are exactly FEEDTHROUGH_STRUCTURE (the column angle
    through the torsion bar; the rate never), which the FMU declares."""
    ss = state_space(shipped_steering())
    assert ss.inputs == ("rack_y", "rack_vy")
    assert np.array_equal(ss.D[1:] != 0, np.zeros((4, 2), bool))
    assert np.all(ss.D[0] != 0)
    up = upper_state_space(shipped_steering(eps_gain=1.0, hand_stiffness=5.0))
    for i, name in enumerate(up.outputs):
        assert [up.inputs[j] for j in np.flatnonzero(up.D[i])] == FEEDTHROUGH_STRUCTURE[name]
    inst = Steering(instance_name="t")
    inst._do_setup({n: inst.values[n] for n in inst.parameters})
    assert inst.output_dependencies() == FEEDTHROUGH_STRUCTURE


def test_exact_foh_step_split_invariance():
    """For a column moving linearly, one step of h equals any split."""
    y0, v0, h = 0.1, 5.0, 2e-3
    one = SteeringIntegrator(shipped_steering())
    one.advance(y0, v0, h)
    split = SteeringIntegrator(shipped_steering())
    split.advance(y0, v0, 0.7e-3)
    split.advance(y0 + v0 * 0.7e-3, v0, 1.3e-3)
    np.testing.assert_allclose(split.x, one.x, rtol=1e-11, atol=1e-15 * np.abs(one.x).max())


def test_rack_force_independent_of_rack_side_sign():
    f = [2.0, 15.0, 40.0]
    a = frequency_response(shipped_steering(rack_behind_axle=True), f)
    b = frequency_response(shipped_steering(rack_behind_axle=False), f)
    np.testing.assert_allclose(a["F_rack"], b["F_rack"], rtol=1e-14)
    np.testing.assert_allclose(a["steering_torque"], -b["steering_torque"], rtol=1e-14)


@pytest.mark.parametrize("bad", [{"wheel_inertia": 0.0}, {"c_factor": -0.05},
                                 {"rack_damping": -1.0}, {"torsion_bar": float("nan")}])
def test_physics_rejects_non_physical_parameters(bad):
    with pytest.raises(SteeringParameterError, match=next(iter(bad))):
        shipped_steering(**bad)




# ------------------------------------------------------------ packaging, data
def test_steering_keys_split_between_the_two_fmus():
    """The data set's [steering] keys are split without overlap between this
    FMU (upper column) and the Suspension (the gear below the torsion bar);
    the physics' own defaults (shipped_steering()) are the FMU's start
    values."""
    from fmus.suspension.interface import GEAR_FIELDS
    from fmus.suspension.vehicle import SCHEMA
    table = {v.name: v for v in VARIABLES}
    keys = {k for k in SCHEMA if k.startswith("steering.")}
    assert keys <= set(PARAMETER_FIELDS) | set(GEAR_FIELDS)
    assert not set(PARAMETER_FIELDS) & set(GEAR_FIELDS)
    assert keys & set(PARAMETER_FIELDS) <= set(table)
    assert "steering.rack_behind_axle" not in table


def test_shipped_code_is_self_contained():
    """Physics: numpy/scipy only; the slave and its declarations: the
    framework, this folder and the vehicle data set's declarations
    (suspension.vehicle_vars, which reads the data set only), never the
    suspension physics or python-control."""
    allowed = {"steering.py": ({"__future__", "math", "dataclasses", "numpy", "scipy"}, set()),
               "fmu.py": ({"__future__", "numpy"}, {(2, "framework.slave"), (1, "interface"),
                                                     (1, "steering")}),
               "interface.py": ({"__future__"}, {(2, "framework.variables"),
                                                 (2, "suspension.vehicle_vars"),
                                                 (1, "steering")})}
    for fname, (absolute, relative) in allowed.items():
        for node in ast.walk(ast.parse((STEERING_DIR / fname).read_text())):
            if isinstance(node, ast.Import):
                assert {a.name.split(".")[0] for a in node.names} <= absolute, (fname, node)
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                assert node.module.split(".")[0] in absolute, (fname, node.module)
            elif isinstance(node, ast.ImportFrom):
                assert (node.level, node.module) in relative, (fname, node.level, node.module)
    # vehicle_vars reads the data set with the standard library only (the
    # framework's atomic write, for dump_vehicle, is standard library too).
    sus = STEERING_DIR.parent / "suspension"
    for fname in ("vehicle_vars.py", "vehicle.py"):
        for node in ast.walk(ast.parse((sus / fname).read_text())):
            if isinstance(node, ast.ImportFrom) and node.level:
                assert node.module in ("framework.variables", "framework.files", "vehicle"), \
                    (fname, node.module)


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
