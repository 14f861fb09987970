"""The built Suspension FMU (Eq. 13 with the steering gear below the
torsion bar) through fmpy, against the python-control model of the same
physics (independent integration), against closed-form statics of the
Eq. 13 model alone, plus FMI conformance."""

import math

import control
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from fmu_helpers import Session

from fmus.suspension.interface import GEAR_FIELDS, VARIABLES
from fmus.suspension.mcpherson import build_suspension
from fmus.suspension.statespace import input_names, output_names, state_space_matrices
from fmus.suspension.steering_gear import GearParameters, gear_ratio, with_steering_gear
from fmus.suspension.vehicle import SCHEMA, default_vehicle, set_value

#: FMU outputs: Eq. 13's, then the gear's (column angle, rate, rack force).
OUT = output_names() + ["column_angle", "column_rate", "F_rack"]
#: FMU inputs: Eq. 13's without F_rack, then the torque on the lower column.
INPUTS = [n for n in input_names() if n != "F_rack"] + ["column_torque"]


def _gear(params=None):
    """GearParameters from the FMU's parameter start values (+ overrides)."""
    v = {x.name: x.start for x in VARIABLES if x.causality == "parameter"}
    v.update(params or {})
    return GearParameters(**{f: v[n] for n, f in GEAR_FIELDS.items()})


def _model(vehicle=None, gear=None):
    """The continuous model of the FMU: Eq. 13 (rolling) with the gear."""
    return with_steering_gear(state_space_matrices(build_suspension(vehicle, "rolling")),
                              _gear(gear))


def _control(ss):
    return control.ss(ss.A, ss.B, ss.C, ss.D)


@pytest.fixture(scope="module")
def fmu(fmu_paths):
    return fmu_paths["Suspension"]


def test_validate_zero_problems(fmu):
    assert validate_fmu(str(fmu)) == []


def test_model_description_units_and_dependencies(fmu):
    s = Session(fmu)
    try:
        reals = [v for v in s.md.modelVariables if v.type == "Real"]
        assert reals and all(v.unit for v in reals)
        assert all(v.description for v in s.md.modelVariables)
        deps = {u.variable.name: {d.name for d in (u.dependencies or [])}
                for u in s.md.outputs}
        inputs = {v.name for v in s.md.modelVariables if v.causality == "input"}
        # Positions and velocities: no direct feedthrough, so no algebraic
        # loop with the tire; tie-rod forces (constraint forces) do depend
        # on the wheel forces.
        assert deps["x_left"] == set() and deps["toe_rate_right"] == set()
        assert deps["tie_rod_force_left"] and deps["tie_rod_force_left"] <= inputs
        assert len(s.md.initialUnknowns) == len(s.md.outputs)
        # The gear's signals: state outputs (the rack force acts through the
        # gear's states, so no feedthrough anywhere from column_torque).
        assert [v.name for v in s.md.modelVariables if v.causality == "input"] == INPUTS
        assert [u.variable.name for u in s.md.outputs] == OUT
        assert deps["column_angle"] == deps["column_rate"] == deps["F_rack"] == set()
        assert all("column_torque" not in d for d in deps.values())
        units = {n: s.var[n].unit for n in ("column_torque", "column_angle", "column_rate",
                                            "F_rack")}
        assert units == {"column_torque": "N.m", "column_angle": "rad", "column_rate": "rad/s",
                         "F_rack": "N"}
        # The gear's parameters are here, the upper column's (Steering FMU)
        # and the removed rack-coupling signals are not.
        names = set(s.var)
        assert set(GEAR_FIELDS) <= names
        assert s.var["steering.rack_behind_axle"].type == "Boolean"
        assert not {k for k in SCHEMA if k.startswith("steering.")} - set(GEAR_FIELDS) & names
        assert not {n for n in names if n.startswith("rack_coupling")
                    or n in ("F_rack_rate", "F_rack_accel", "F_rack_column")}
    finally:
        s.close()


def test_gear_defaults():
    """The rack side's default is the shipped geometry (tie-rod outer
    behind the wheel centre)."""
    veh = default_vehicle()
    table = {v.name: v for v in VARIABLES}
    hp = veh["hardpoints"]
    assert table["steering.rack_behind_axle"].start == (hp["tie_rod_outer_m"][0]
                                                        < hp["wheel_centre_m"][0])


def _run(fmu, h, n, inputs, params=None):
    s = Session(fmu).init(params)
    try:
        s.set(inputs)
        rows = [s.get(OUT)]
        for k in range(n):
            s.fmu.doStep(k * h, h)   # t = t0 + k h, never a running sum
            rows.append(s.get(OUT))
        return np.array(rows)
    finally:
        s.close()


def test_step_response_matches_python_control(fmu):
    """A held wheel force is a step: the FMU's exact ZOH discretization must
    equal python-control's continuous step response at the sample times
    (control integrates independently, with its own matrix exponential)."""
    h, n = 1e-3, 200
    y = _run(fmu, h, n, {"Fx_left": 1000.0})
    sys = _control(_model())
    T = np.arange(n + 1) * h
    ref = control.step_response(sys, T, input=0).outputs[:, 0, :].T * 1000.0
    for name in ("x_left", "vx_left", "toe_left", "rack_y", "x_right", "column_angle",
                 "F_rack"):
        i = OUT.index(name)
        scale = np.abs(ref[:, i]).max()
        # Both are exact for a step; 1e-8 of the peak covers expm round-off.
        np.testing.assert_allclose(y[:, i], ref[:, i], rtol=0, atol=1e-8 * scale, err_msg=name)
    # Feedthrough output: tie-rod force includes D u at t = 0 already.
    i = OUT.index("tie_rod_force_left")
    assert y[0, i] == pytest.approx(ref[0, i], rel=1e-9)


def test_column_torque_step_matches_python_control(fmu):
    """A held column_torque (the Steering's torsion bar and EPS on the lower
    column) is a step of the gear's input: the same comparison as for a
    wheel force, through the column, shaft, pinion and rack."""
    h, n = 1e-3, 200
    y = _run(fmu, h, n, {"column_torque": 0.5})
    ss = _model()
    T = np.arange(n + 1) * h
    ref = control.step_response(_control(ss), T, input=ss.inputs.index("column_torque")
                                ).outputs[:, 0, :].T * 0.5
    for name in ("column_angle", "column_rate", "F_rack", "rack_y", "rack_vy", "toe_left",
                 "tie_rod_force_right"):
        i = OUT.index(name)
        scale = np.abs(ref[:, i]).max()
        assert scale > 0, name
        # Both exact for a step: 1e-8 of the peak covers expm round-off.
        np.testing.assert_allclose(y[:, i], ref[:, i], rtol=0, atol=1e-8 * scale, err_msg=name)
    # No feedthrough: nothing moves before the first step.
    assert np.all(y[0] == 0.0)


def _statics(T, gear=None):
    """Closed-form statics of a torque ``T`` [N m] held on the lower column,
    from the Eq. 13 model alone (no gear model involved): the column is at
    rest, so the shaft carries T_i = -T and the gear pushes the rack with
    F_rack = -g T_i = g T; Eq. 13's DC gain for that rack force gives the
    rack travel y, and the shaft's twist T_i = k_i (g y - theta_c) the
    column angle theta_c = g y + T / k_i.  Returns Eq. 13's outputs (a dict)
    and theta_c [rad]."""
    p = _gear(gear)
    g = gear_ratio(p)
    sus = state_space_matrices(build_suspension(None, "rolling"))
    u = np.zeros(len(sus.inputs))
    u[sus.inputs.index("F_rack")] = g * T
    x = -np.linalg.solve(sus.A, sus.B @ u)
    y = dict(zip(sus.outputs, sus.C @ x + sus.D @ u))
    return y, g * y["rack_y"] + T / p.intermediate_shaft, g * T


@pytest.mark.parametrize("gear", [None, {"steering.rack_behind_axle": False,
                                         "steering.intermediate_shaft_Nm_per_rad": 900.0,
                                         "steering.c_factor_m_per_rev": 0.045}])
def test_held_column_torque_reaches_the_statics(fmu, gear):
    """A column torque held for 500 s in ten exact 50 s ZOH steps (no
    stability limit): the FMU ends at the static deflection -A^-1 B u of
    with_steering_gear, and at the closed-form statics of the Eq. 13 model
    alone (:func:`_statics`), with the column at rest.

    Tolerance: the slowest mode decays as exp(-0.084 t) (exp(-42) after
    500 s), so what is left is round-off of solves with A (condition number
    ~4e7: 4e7 * 2.2e-16 ~ 1e-8 relative); measured ~3e-11."""
    T = 0.02                         # [N m]: ~3 mm of rack travel (a soft rack)
    s = Session(fmu).init(gear)
    try:
        s.set({"column_torque": T})
        for k in range(10):
            s.fmu.doStep(50.0 * k, 50.0)
        got = dict(zip(OUT, s.get(OUT)))
    finally:
        s.close()
    ss = _model(gear=gear)
    u = np.zeros(len(ss.inputs))
    u[ss.inputs.index("column_torque")] = T
    x = -np.linalg.solve(ss.A, ss.B @ u)
    dc = dict(zip(ss.outputs, ss.C @ x + ss.D @ u))
    eq13, theta_c, f_rack = _statics(T, gear)
    assert abs(got["rack_y"]) > 1e-4 and abs(got["toe_left"]) > 1e-3   # not a trivial zero
    for name, want in (("column_angle", theta_c), ("F_rack", f_rack), ("rack_y", eq13["rack_y"]),
                       ("toe_left", eq13["toe_left"]), ("toe_right", eq13["toe_right"]),
                       ("tie_rod_force_left", eq13["tie_rod_force_left"])):
        assert got[name] == pytest.approx(dc[name], rel=1e-8), name
        assert got[name] == pytest.approx(want, rel=1e-8), name
    # At rest: rates vanish (relative to a rate scale of 1 rad per second).
    assert abs(got["column_rate"]) < 1e-8 * abs(theta_c)
    assert abs(got["rack_vy"]) < 1e-8 * abs(got["rack_y"])


def test_rack_side_flips_the_rack_not_the_column(fmu):
    """rack_behind_axle flips the sign of the gear ratio g: a held column
    torque then moves the rack (and the rack force) the other way, while
    the column angle theta_c = g y + T / k_i is the same (g y is even in
    the sign, y = g T x DC gain) -- checked on the FMU outputs alone."""
    def statics(behind):
        s = Session(fmu).init({"steering.rack_behind_axle": behind})
        try:
            s.set({"column_torque": 0.02})
            for k in range(10):
                s.fmu.doStep(50.0 * k, 50.0)
            return dict(zip(OUT, s.get(OUT)))
        finally:
            s.close()

    a, b = statics(True), statics(False)
    # Two runs of the same arithmetic up to the signs: round-off of the
    # solves as above.
    for name in ("rack_y", "F_rack", "toe_left", "tie_rod_force_left"):
        assert a[name] == pytest.approx(-b[name], rel=1e-8), name
    assert a["column_angle"] == pytest.approx(b["column_angle"], rel=1e-8)
    # Rack behind the axle: a left (positive) column torque moves the rack
    # towards -y.
    assert a["column_angle"] > 0 and a["rack_y"] < 0 and b["rack_y"] > 0


def test_result_independent_of_step_split(fmu):
    """Exact integration: 2 x 0.5 ms equals 1 x 1 ms at common points."""
    u = {"Fz_left": 500.0, "Fx_right": -300.0, "column_torque": 0.3}
    a = _run(fmu, 1e-3, 50, u)
    b = _run(fmu, 5e-4, 100, u)
    np.testing.assert_allclose(a, b[::2], rtol=1e-9, atol=1e-12)


def test_parameters_rebuild_the_model(fmu):
    """A bushing rate set through FMI changes the response exactly as the
    python model built with the same data set predicts."""
    key = "bushings.lower_arm_rear.translational_N_per_m"
    v = default_vehicle()
    new = list(v["bushings"]["lower_arm_rear"]["translational_N_per_m"])
    new[0] *= 1.5
    y = _run(fmu, 1e-3, 100, {"Fx_left": 1000.0}, params={f"{key}[1]": new[0]})
    sys = _control(_model(set_value(v, key, new)))
    ref = control.step_response(sys, np.arange(101) * 1e-3, input=0).outputs[:, 0, :].T * 1e3
    i = OUT.index("x_left")
    np.testing.assert_allclose(y[:, i], ref[:, i], atol=1e-8 * np.abs(ref[:, i]).max())
    y0 = _run(fmu, 1e-3, 100, {"Fx_left": 1000.0})
    assert np.abs(y0[:, i] - y[:, i]).max() > 1e-3 * np.abs(y0[:, i]).max()


def test_gear_parameters_rebuild_the_model(fmu):
    """Gear parameters set through FMI (all six) change the column-torque
    response exactly as with_steering_gear with the same GearParameters
    predicts; the defaults respond differently (negative control)."""
    gear = {"steering.column_inertia_kgm2": 0.02, "steering.intermediate_shaft_Nm_per_rad": 1500.0,
            "steering.c_factor_m_per_rev": 0.05, "steering.column_damping_Nms_per_rad": 0.3,
            "steering.rack_damping_Ns_per_m": 5000.0, "steering.rack_behind_axle": False}
    y = _run(fmu, 1e-3, 100, {"column_torque": 0.5}, params=gear)
    ss = _model(gear=gear)
    ref = control.step_response(_control(ss), np.arange(101) * 1e-3,
                                input=ss.inputs.index("column_torque")).outputs[:, 0, :].T * 0.5
    for name in ("column_angle", "rack_y", "F_rack"):
        i = OUT.index(name)
        # exact for a step: expm round-off only
        np.testing.assert_allclose(y[:, i], ref[:, i], atol=1e-8 * np.abs(ref[:, i]).max(),
                                   err_msg=name)
    y0 = _run(fmu, 1e-3, 100, {"column_torque": 0.5})
    i = OUT.index("column_angle")
    assert np.abs(y0[:, i] - y[:, i]).max() > 1e-2 * np.abs(y0[:, i]).max()


def test_direct_feedthrough_without_step(fmu):
    s = Session(fmu).init()
    try:
        before = s.get(["tie_rod_force_left"])[0]
        s.set({"Fx_left": 1000.0})
        after = s.get(["tie_rod_force_left"])[0]
        assert before == 0.0 and after != 0.0
    finally:
        s.close()


def test_state_roundtrip_bit_for_bit(fmu):
    s = Session(fmu).init()
    try:
        s.set({"Fx_left": 800.0})
        for k in range(20):
            s.fmu.doStep(k * 1e-3, 1e-3)
        state = s.fmu.getFMUstate()
        blob = s.fmu.serializeFMUstate(state)
        ref = []
        for k in range(20, 40):
            s.fmu.doStep(k * 1e-3, 1e-3)
            ref.append(s.get(OUT))
        s.fmu.setFMUstate(state)
        again = []
        for k in range(20, 40):
            s.fmu.doStep(k * 1e-3, 1e-3)
            again.append(s.get(OUT))
        assert np.array_equal(ref, again)
        s.fmu.freeFMUstate(state)
        state2 = s.fmu.deSerializeFMUstate(blob)
        s.fmu.setFMUstate(state2)
        third = []
        for k in range(20, 40):
            s.fmu.doStep(k * 1e-3, 1e-3)
            third.append(s.get(OUT))
        assert np.array_equal(ref, third)
    finally:
        s.close()


def test_two_instances_are_independent(fmu):
    a, b = Session(fmu, "a").init(), Session(fmu, "b").init()
    try:
        a.set({"Fx_left": 1000.0})
        for k in range(10):
            a.fmu.doStep(k * 1e-3, 1e-3)
            b.fmu.doStep(k * 1e-3, 1e-3)
        assert a.get(["x_left"])[0] != 0.0
        assert b.get(["x_left"])[0] == 0.0
    finally:
        a.close()
        b.close()


@pytest.mark.parametrize("name,value,words", [
    ("Fx_left", math.nan, ["Fx_left", "nan"]),
])
def test_bad_input_is_an_error_naming_the_variable(fmu, name, value, words):
    s = Session(fmu).init()
    try:
        with pytest.raises(FMICallException):
            s.set({name: value})
        log = "\n".join(s.messages)
        for w in words:
            assert w in log
    finally:
        s.close()


@pytest.mark.parametrize("name,value,words", [
    ("spring.rate_N_per_m", -5.0, ["spring.rate_N_per_m", "-5", "allowed"]),
    ("parts.wheel.mass_kg", 0.0, ["parts.wheel.mass_kg", "allowed"]),
    # the gear's parameters (GearParameters ranges: > 0, >= 0)
    ("steering.column_inertia_kgm2", 0.0, ["steering.column_inertia_kgm2", "allowed (0"]),
    ("steering.intermediate_shaft_Nm_per_rad", -2000.0,
     ["steering.intermediate_shaft_Nm_per_rad", "-2000", "allowed (0"]),
    ("steering.c_factor_m_per_rev", 0.0, ["steering.c_factor_m_per_rev", "allowed (0"]),
    ("steering.column_damping_Nms_per_rad", -0.1,
     ["steering.column_damping_Nms_per_rad", "-0.1", "allowed [0"]),
    ("steering.rack_damping_Ns_per_m", -1.0, ["steering.rack_damping_Ns_per_m", "-1",
                                              "allowed [0"]),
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


def test_error_is_fmi2error_and_the_instance_survives(fmu):
    """With the native loader a bad input returns fmi2Error (status 3, not
    pythonfmu's fmi2Fatal) and the instance keeps working: the next valid
    input and steps give the same result as a fresh instance."""
    s = Session(fmu).init()
    try:
        with pytest.raises(FMICallException) as exc:
            s.set({"Fx_left": math.inf})
        assert exc.value.status == 3
        s.set({"Fx_left": 1000.0})
        for k in range(10):
            s.fmu.doStep(k * 1e-3, 1e-3)
        after_error = s.get(OUT)
    finally:
        s.close()
    ref = _run(fmu, 1e-3, 10, {"Fx_left": 1000.0})[-1]
    assert np.array_equal(after_error, ref)


def test_without_native_loader_errors_are_fatal(tmp_path):
    """Documented fallback: a plain pythonfmu binary reports fmi2Fatal
    (status 4); the host process still survives."""
    from fmus.framework.build import build_fmu
    path = build_fmu("Suspension", tmp_path, native_loader=False)
    s = Session(path).init()
    try:
        with pytest.raises(FMICallException) as exc:
            s.set({"Fx_left": math.nan})
        assert exc.value.status == 4
        assert any("Fx_left" in m for m in s.messages)
    finally:
        s.close()
