"""The shipped shimmy system: its instances, connections and case parameters.

Instances ``suspension``, ``tire_left``, ``tire_right``,
``road``, ``steering``::

    road ── z, zdot, speed, acceleration ──> tire_left / tire_right
    suspension ── wheel-centre motion, toe, camber ──> tire_left / tire_right
    tire_* ── wheel-centre forces and moments ──> suspension
    suspension ── lower-column angle and rate ──> steering
    steering ── torque of the torsion bar and EPS on the lower column ──> suspension

The cut between Suspension and Steering is the torsion bar: the stiff
rack-pinion-intermediate-shaft-column chain is inside the Suspension FMU.
Every FMU's defaults are the shipped vehicle and the main-job case, so the
connections and the tires' ``side`` are all a system needs.
"""

from __future__ import annotations

from orchestrator.cosim.system import Component, Connection, Experiment, System

__all__ = ["SHIMMY_INSTANCES", "TIRE_SIDE", "case_parameters", "shimmy_system"]


SHIMMY_INSTANCES = ("suspension", "tire_left", "tire_right", "road", "steering")


def _shimmy_connections():
    con = []
    for side in ("left", "right"):
        tire = f"tire_{side}"
        con += [Connection("road", f"z_{side}", tire, "z_road"),
                Connection("road", f"zdot_{side}", tire, "zdot_road"),
                Connection("road", "vehicle_speed", tire, "speed"),
                Connection("road", "vehicle_acceleration", tire, "acceleration")]
        for out, inp in (("x", "x_wc"), ("y", "y_wc"), ("z", "z_wc"), ("vz", "vz_wc"),
                         ("toe", "toe"), ("camber", "camber")):
            con.append(Connection("suspension", f"{out}_{side}", tire, inp))
        for f in ("Fx", "Fy", "Fz", "Mx", "My", "Mz"):
            con.append(Connection(tire, f, "suspension", f"{f}_{side}"))
    con += [Connection("suspension", "column_angle", "steering", "column_angle"),
            Connection("suspension", "column_rate", "steering", "column_rate"),
            Connection("steering", "column_torque", "suspension", "column_torque")]
    return con


#: The Tire FMU's Integer ``side`` parameter per side.
TIRE_SIDE = {"left": 1, "right": 2}


def case_parameters(speed_kmh=120.0, road_class="D", unbalance_g=40.0, seed=1,
                    unbalance_side="left", speed_mode="constant", v_start_kmh=None,
                    v_end_kmh=None, acceleration=None, ramp_start_time=None,
                    unbalance_phase=None):
    """Instance -> parameters of a shimmy case (the defaults are the main
    job: 120 km/h, ISO 8608 class D, 40 g static unbalance on the left
    wheel).

    ``speed_mode="ramp"`` drives the Road FMU's speed ramp instead of the
    constant ``speed_kmh``: ``v_start_kmh`` (default ``speed_kmh``) until
    ``ramp_start_time`` [s] (default 0), then ``v_end_kmh`` (default 140) at
    ``acceleration`` [m/s2] (default 1; its sign must follow
    ``v_end - v_start``), held after.  ``unbalance_phase`` [rad] (optional)
    sets the angle of the static unbalance on ``unbalance_side``."""
    v = speed_kmh / 3.6
    road = {"road_class": road_class, "seed": int(seed), "speed_mode": speed_mode,
            "speed": v}
    if speed_mode == "ramp":
        road.update({
            "v_start": (speed_kmh if v_start_kmh is None else float(v_start_kmh)) / 3.6,
            "v_end": (140.0 if v_end_kmh is None else float(v_end_kmh)) / 3.6,
            "acceleration": 1.0 if acceleration is None else float(acceleration),
            "ramp_start_time": 0.0 if ramp_start_time is None else float(ramp_start_time)})
    elif speed_mode != "constant":
        raise ValueError(f"speed_mode = {speed_mode!r}: allowed 'constant' or 'ramp'")
    if unbalance_side not in TIRE_SIDE:
        raise ValueError(f"unbalance_side = {unbalance_side!r}: allowed 'left' or 'right'")
    params = {"road": road, "suspension": {}, "steering": {}}
    for side, code in TIRE_SIDE.items():
        # Both keys on both tires: each tire applies the one of its side.
        params[f"tire_{side}"] = {"side": code, "unbalance_mass_left": 0.0,
                                  "unbalance_mass_right": 0.0}
        params[f"tire_{side}"][f"unbalance_mass_{unbalance_side}"] = float(unbalance_g)  # [g]
    if unbalance_phase is not None:
        params[f"tire_{unbalance_side}"]["unbalance_phase"] = float(unbalance_phase)
    return params


def shimmy_system(fmu_paths, vehicle=None, case=None, experiment=None):
    """The shipped shimmy system.

    Parameters
    ----------
    fmu_paths : dict
        Model name (Suspension, Tire, Road, Steering) -> FMU path.
    vehicle : dict, optional
        Vehicle data set; its values are bound as parameters of every FMU
        that declares them (by name).
    case : dict, optional
        Instance -> extra parameters (:func:`case_parameters`).  A case
        value equal to the FMU's default is not bound (so that the main job
        binds no String, which FMPy's SSP master cannot set), except a
        tire's ``side``, which is always bound.
    experiment : Experiment, optional
    """
    from fmus.framework.build import SPECS
    from orchestrator.shimmy.parameters import vehicle_parameters

    models = {"suspension": "Suspension", "tire_left": "Tire", "tire_right": "Tire",
              "road": "Road", "steering": "Steering"}
    case = case_parameters() if case is None else case
    comps = []
    for inst in SHIMMY_INSTANCES:
        variables = SPECS[models[inst]].variables()
        params = {}
        if vehicle is not None:
            params.update(vehicle_parameters(vehicle, variables))
        start = {v.name: v.start for v in variables}
        params.update({k: x for k, x in case.get(inst, {}).items()
                       if k == "side" or k not in start or x != start[k]})
        comps.append(Component(inst, str(fmu_paths[models[inst]]), params))
    return System("shimmy", comps, _shimmy_connections(), experiment or Experiment())
