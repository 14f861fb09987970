"""The built Suspension FMU through fmpy, against the python-control model
of the same physics (independent integration), plus FMI conformance."""

import math

import control
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from fmu_helpers import Session
from fmus.suspension.mcpherson import build_suspension
from fmus.suspension.statespace import output_names, to_statespace
from fmus.suspension.vehicle import default_vehicle, set_value

OUT = output_names()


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
    finally:
        s.close()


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
    sys = to_statespace(build_suspension(condition="rolling"))
    T = np.arange(n + 1) * h
    ref = control.step_response(sys, T, input=0).outputs[:, 0, :].T * 1000.0
    for name in ("x_left", "vx_left", "toe_left", "rack_y", "x_right"):
        i = OUT.index(name)
        scale = np.abs(ref[:, i]).max()
        # Both are exact for a step; 1e-8 of the peak covers expm round-off.
        np.testing.assert_allclose(y[:, i], ref[:, i], rtol=0, atol=1e-8 * scale, err_msg=name)
    # Feedthrough output: tie-rod force includes D u at t = 0 already.
    i = OUT.index("tie_rod_force_left")
    assert y[0, i] == pytest.approx(ref[0, i], rel=1e-9)


def test_result_independent_of_step_split(fmu):
    """Exact integration: 2 x 0.5 ms equals 1 x 1 ms at common points."""
    a = _run(fmu, 1e-3, 50, {"Fz_left": 500.0, "Fx_right": -300.0})
    b = _run(fmu, 5e-4, 100, {"Fz_left": 500.0, "Fx_right": -300.0})
    np.testing.assert_allclose(a, b[::2], rtol=1e-9, atol=1e-12)


def test_parameters_rebuild_the_model(fmu):
    """A bushing rate set through FMI changes the response exactly as the
    python model built with the same data set predicts."""
    key = "bushings.lower_arm_rear.translational_N_per_m"
    v = default_vehicle()
    new = list(v["bushings"]["lower_arm_rear"]["translational_N_per_m"])
    new[0] *= 1.5
    y = _run(fmu, 1e-3, 100, {"Fx_left": 1000.0}, params={f"{key}[1]": new[0]})
    sys = to_statespace(build_suspension(set_value(v, key, new), "rolling"))
    ref = control.step_response(sys, np.arange(101) * 1e-3, input=0).outputs[:, 0, :].T * 1e3
    i = OUT.index("x_left")
    np.testing.assert_allclose(y[:, i], ref[:, i], atol=1e-8 * np.abs(ref[:, i]).max())
    y0 = _run(fmu, 1e-3, 100, {"Fx_left": 1000.0})
    assert np.abs(y0[:, i] - y[:, i]).max() > 1e-3 * np.abs(y0[:, i]).max()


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
    # the column force without the steering's Jacobian would drop the shaft
    ("rack_coupling_column_force", True, ["rack_coupling_column_force",
                                          "rack_coupling_stiffness", "both are 0"]),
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


def test_rack_coupling_column_force_is_the_held_rack_force_form(fmu):
    """rack_coupling_column_force: the column's force F_rack_column plus the
    Jacobian on the suspension's own rack equals the held-force form fed
    with F_rack = F_rack_column + k y0 + c v0 at every step start (the
    consistent rack force); a zero column force (negative control) moves
    the rack differently."""
    from orchestrator.system import rack_coupling

    k, c = rack_coupling()
    params = {"rack_coupling_stiffness": k, "rack_coupling_damping": c}

    def run(column, scale=1.0):
        s = Session(fmu).init({**params, "rack_coupling_column_force": column})
        try:
            rows = []
            for n in range(60):
                t = n * 1e-3
                fc = scale * 200.0 * math.sin(40.0 * t)                  # [N]
                inputs = {"Fx_left": 800.0 * math.sin(90.0 * t),
                          "F_rack_rate": scale * 8000.0 * math.cos(40.0 * t),
                          "F_rack_accel": -scale * 320000.0 * math.sin(40.0 * t)}
                if column:
                    inputs["F_rack_column"] = fc
                else:
                    y0, v0 = s.get(["rack_y", "rack_vy"])
                    inputs["F_rack"] = fc + k * y0 + c * v0
                s.set(inputs)
                s.fmu.doStep(t, 1e-3)
                rows.append(s.get(["rack_y", "rack_vy", "x_left"]))
            return np.array(rows)
        finally:
            s.close()

    held, column = run(False), run(True)
    assert np.abs(column[:, 0]).max() > 0
    # same arithmetic up to the order of two sums: rounding of k y0 (~1e4 N)
    for i, name in enumerate(["rack_y", "rack_vy", "x_left"]):
        np.testing.assert_allclose(column[:, i], held[:, i], rtol=0,
                                   atol=1e-9 * np.abs(held[:, i]).max(), err_msg=name)
    assert np.abs(run(True, scale=0.0) - column)[:, 0].max() > 1e-3 * np.abs(column[:, 0]).max()
