"""Monolithic reference: the same component physics as the FMUs, assembled
into one LTI system with python-control ``interconnect``.

Components (all linear, at a constant speed V):

* suspension: Eq. 13 state space, rolling condition
  (:func:`fmus.suspension.statespace.state_space_matrices`), with the
  steering gear below the torsion bar on its rack
  (:func:`fmus.suspension.steering_gear.with_steering_gear`);
* tire_left, tire_right: :func:`fmus.tire.tire.linearize` at V;
* steering: the upper column,
  :func:`fmus.steering.steering.upper_state_space`.

Connections are those of :func:`orchestrator.system.shimmy_system`
(wheel-centre motion to the tires, tire forces to the suspension,
lower-column angle and rate to the steering, the torque of the torsion bar
and the EPS back).  Named exogenous inputs:
``road.z_left``, ``road.zdot_left`` (and right), per tire ``Fx_ext`` and the
unbalance signals ``F_unb_x``, ``F_unb_z``, ``M_unb_x``, ``M_unb_z``,
``F_rfv``.  Outputs are named ``instance.variable`` like the co-simulation
CSV columns (python-control labels use ``instance:variable``, see
:func:`label`, because it does not allow dots).

:func:`simulate` integrates with python-control's ``forced_response``,
which is exact for inputs linear between its time points (first-order
hold).  The exogenous signals are evaluated on a grid ``substeps`` times
finer than the output grid, so their interpolation error is
``(omega h / substeps)^2 / 12`` relative (2e-5 at 17 Hz, 1 ms, 4 substeps),
far below the co-simulation errors it is used to measure.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from fmus.steering import steering as steering_physics
from fmus.steering.interface import PARAMETER_FIELDS
from fmus.suspension.interface import GEAR_FIELDS
from fmus.suspension.mcpherson import build_suspension
from fmus.suspension.statespace import state_space_matrices
from fmus.suspension.steering_gear import GearParameters, with_steering_gear
from fmus.tire import tire as tire_physics
from orchestrator.shimmy.parameters import component_parameters
from orchestrator.shimmy.system import case_parameters

__all__ = ["MonolithicError", "linear_system", "exogenous_signals", "simulate", "SIDES",
           "label", "unlabel"]

SIDES = ("left", "right")
TIRE_EXOGENOUS = ("Fx_ext",) + tuple(tire_physics.EXOGENOUS)


class MonolithicError(ValueError):
    """The case cannot be represented by the monolithic LTI model."""


def _ss(control, A, B, C, D, inputs, outputs, name):
    return control.ss(A, B, C, D, inputs=list(inputs), outputs=list(outputs), name=name)


def _speed(case):
    road = case.get("road", {})
    if road.get("speed_mode", "constant") != "constant":
        raise MonolithicError("the monolithic model is linear at one speed: road.speed_mode "
                              f"= {road.get('speed_mode')!r}, allowed 'constant'")
    return float(road.get("speed", 120 / 3.6))


def linear_system(vehicle=None, case=None, speed=None, outputs=None):
    """The interconnected LTI system of the shimmy case.

    Parameters
    ----------
    vehicle : dict, optional
        Vehicle data set (default: shipped).
    case : dict, optional
        Instance -> parameters, as for the co-simulation
        (:func:`orchestrator.system.case_parameters`).
    speed : float, optional
        Vehicle speed [m/s]; default: the case's road speed.
    outputs : list of str, optional
        Output signals ``instance.variable`` (default: all suspension,
        tire and steering outputs).

    Returns
    -------
    control.StateSpace
    """
    import control

    case = case_parameters() if case is None else case
    V = _speed(case) if speed is None else float(speed)
    if not (math.isfinite(V) and V >= 0):
        raise MonolithicError(f"speed = {V!r} m/s: allowed >= 0")
    gp = component_parameters("Suspension", vehicle, case.get("suspension", {}))
    sus_ss = with_steering_gear(state_space_matrices(build_suspension(vehicle, "rolling")),
                                GearParameters(**{f: gp[n] for n, f in GEAR_FIELDS.items()}))
    systems = [_ss(control, sus_ss.A, sus_ss.B, sus_ss.C, sus_ss.D, sus_ss.inputs,
                   sus_ss.outputs, "suspension")]
    for side in SIDES:
        p = component_parameters("Tire", vehicle, case.get(f"tire_{side}", {}))
        p["side"] = side
        lt = tire_physics.linearize(p, V)
        systems.append(_ss(control, lt.A, lt.B, lt.C, lt.D, lt.inputs, lt.outputs,
                           f"tire_{side}"))
    sp = component_parameters("Steering", vehicle, case.get("steering", {}))
    st = steering_physics.upper_state_space(
        steering_physics.SteeringParameters(**{f: sp[n] for n, f in PARAMETER_FIELDS.items()}))
    systems.append(_ss(control, st.A, st.B, st.C, st.D, st.inputs, st.outputs, "steering"))

    conn = []
    for side in SIDES:
        t = f"tire_{side}"
        for o, i in (("x", "x_wc"), ("y", "y_wc"), ("z", "z_wc"), ("vz", "vz_wc"),
                     ("toe", "toe"), ("camber", "camber")):
            conn.append([f"{t}.{i}", f"suspension.{o}_{side}"])
        for f in ("Fx", "Fy", "Fz", "Mx", "My", "Mz"):
            conn.append([f"suspension.{f}_{side}", f"{t}.{f}"])
    conn += [["steering.column_angle", "suspension.column_angle"],
             ["steering.column_rate", "suspension.column_rate"],
             ["suspension.column_torque", "steering.column_torque"]]
    inputs = []
    for side in SIDES:
        t = f"tire_{side}"
        inputs += [f"{t}.z_road", f"{t}.zdot_road"] + [f"{t}.{x}" for x in TIRE_EXOGENOUS]
    if outputs is None:
        outputs = ([f"suspension.{o}" for o in sus_ss.outputs]
                   + [f"tire_{s}.{o}" for s in SIDES for o in tire_physics.LINEAR_OUTPUTS]
                   + [f"steering.{o}" for o in st.outputs])
    with warnings.catch_warnings():
        # Unused tire signals (e.g. steering-wheel angle not fed back) are expected.
        warnings.simplefilter("ignore", UserWarning)
        sys = control.interconnect(systems, connections=conn, inplist=inputs,
                                   outlist=list(outputs), name="shimmy")
    # Present the road inputs under the road's own names.
    names = []
    for n in inputs:
        inst, var = n.split(".", 1)
        side = inst.split("_")[-1]
        names.append({"z_road": f"road.z_{side}", "zdot_road": f"road.zdot_{side}"}.get(var, n))
    # python-control forbids "." in signal names: "instance:variable".
    return control.ss(sys.A, sys.B, sys.C, sys.D, inputs=[label(n) for n in names],
                      outputs=[label(n) for n in outputs], name="shimmy")


def label(name):
    """python-control signal label of ``instance.variable``."""
    return name.replace(".", ":", 1)


def unlabel(sig):
    """``instance.variable`` of a python-control signal label."""
    return sig.replace(":", ".", 1)


def exogenous_signals(t, vehicle=None, case=None):
    """Exogenous inputs of :func:`linear_system` at times ``t`` [s]: road
    heights and rates (from the same road module and parameters as the Road
    FMU) and the tires' unbalance signals."""
    from fmus.road.road import RoadProfile

    case = case_parameters() if case is None else case
    V = _speed(case)
    t = np.asarray(t, dtype=float)
    rp = component_parameters("Road", vehicle, case.get("road", {}))
    road = RoadProfile(rp["road_class"], rp["seed"], rp["profile_length"],
                       rp["profile_spacing"], rp["coherence"], rp["track_width"])
    t0 = t[0]
    z, dz = road.evaluate(rp["start_distance"] + V * (t - t0))
    sig = {"road.z_left": z[:, 0], "road.z_right": z[:, 1],
           "road.zdot_left": dz[:, 0] * V, "road.zdot_right": dz[:, 1] * V}
    for side in SIDES:
        p = component_parameters("Tire", vehicle, case.get(f"tire_{side}", {}))
        p["side"] = side
        ex = tire_physics.unbalance_excitation(p, t - t0, V)
        for name in tire_physics.EXOGENOUS:
            sig[f"tire_{side}.{name}"] = ex[name]
        sig[f"tire_{side}.Fx_ext"] = np.zeros_like(t)
    return sig


def simulate(vehicle=None, case=None, stop_time=10.0, step=1e-3, start_time=0.0,
             substeps=4, outputs=None, extra_inputs=None):
    """Simulate the monolithic model on the grid ``t0 + n h``.

    Parameters
    ----------
    extra_inputs : callable, optional
        ``f(t) -> dict`` of additional exogenous signals (e.g. an external
        force chirp), added to those of :func:`exogenous_signals`.

    Returns
    -------
    t : ndarray
        Output times [s].
    y : dict
        Output name -> ndarray.
    """
    import control

    if not (math.isfinite(step) and step > 0):
        raise MonolithicError(f"step = {step!r} s: allowed > 0")
    n = int(round((stop_time - start_time) / step))
    if n < 1:
        raise MonolithicError(f"stop_time - start_time = {stop_time - start_time!r} s is "
                              "shorter than one step")
    sys = linear_system(vehicle, case, outputs=outputs)
    k = np.arange(n * substeps + 1)
    tf = start_time + k * (step / substeps)
    sig = exogenous_signals(tf, vehicle, case)
    if extra_inputs is not None:
        for name, val in extra_inputs(tf).items():
            sig[name] = sig[name] + val
    U = np.array([sig[unlabel(name)] for name in sys.input_labels])
    res = control.forced_response(sys, T=tf - start_time, U=U)
    Y = np.atleast_2d(res.outputs)[:, ::substeps]
    t = start_time + np.arange(n + 1) * step
    return t, {unlabel(name): Y[i] for i, name in enumerate(sys.output_labels)}
