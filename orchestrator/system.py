"""In-memory description of a co-simulation system (the content of an SSP
``SystemStructure.ssd``) and the shipped shimmy system.

A :class:`System` has components (an FMU file, an instance name, parameter
values), connections (output -> input) and a default experiment.  The SSP
module reads and writes it; the master runs it.

The shimmy system: instances ``suspension``, ``tire_left``, ``tire_right``,
``road``, ``steering``::

    road ── z, zdot, speed, acceleration ──> tire_left / tire_right
    suspension ── wheel-centre motion, toe, camber ──> tire_left / tire_right
    tire_* ── wheel-centre forces and moments ──> suspension
    suspension ── rack displacement and velocity ──> steering
    steering ── rack force, its column part and held-rack rates ──> suspension
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["Component", "Connection", "Experiment", "System", "shimmy_system", "rack_coupling",
           "SHIMMY_INSTANCES", "case_parameters"]


@dataclass
class Component:
    """One FMU instance.

    Attributes
    ----------
    name : str
        Instance name (unique in the system).
    source : str
        Path of the FMU file (absolute, or relative to the SSP/SSD).
    parameters : dict
        Parameter name -> value (float, int, bool or str) bound at
        initialization.
    step_ratio : int
        Multirate: this FMU steps once every ``step_ratio`` base steps.
    """

    name: str
    source: str
    parameters: dict = field(default_factory=dict)
    step_ratio: int = 1


@dataclass(frozen=True)
class Connection:
    """``start.start_var`` (an output) drives ``end.end_var`` (an input)."""

    start: str
    start_var: str
    end: str
    end_var: str

    def __str__(self):
        return f"{self.start}.{self.start_var} -> {self.end}.{self.end_var}"


@dataclass
class Experiment:
    """Default experiment [s]."""

    start: float = 0.0
    stop: float = 10.0
    step: float = 1e-3


@dataclass
class System:
    """Components, connections and default experiment of a co-simulation."""

    name: str
    components: list
    connections: list
    experiment: Experiment = field(default_factory=Experiment)

    def component(self, name):
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(name)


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
    con += [Connection("suspension", "rack_y", "steering", "rack_y"),
            Connection("suspension", "rack_vy", "steering", "rack_vy"),
            Connection("steering", "F_rack", "suspension", "F_rack"),
            Connection("steering", "F_rack_rate", "suspension", "F_rack_rate"),
            Connection("steering", "F_rack_accel", "suspension", "F_rack_accel"),
            Connection("steering", "F_rack_column", "suspension", "F_rack_column")]
    return con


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
    params = {
        "road": road,
        "tire_left": {"side": "left", "unbalance_mass": 0.0},
        "tire_right": {"side": "right", "unbalance_mass": 0.0},
        "suspension": {}, "steering": {},
    }
    params[f"tire_{unbalance_side}"]["unbalance_mass"] = float(unbalance_g)  # [g]
    if unbalance_phase is not None:
        params[f"tire_{unbalance_side}"]["unbalance_phase"] = float(unbalance_phase)
    return params


def rack_coupling(vehicle=None, steering=None):
    """The steering's rack-force Jacobian ``(dF_rack/d rack_y [N/m],
    dF_rack/d rack_vy [N s/m])`` (its D matrix), bound to the Suspension
    FMU's ``rack_coupling_*`` parameters: together with the connected
    ``F_rack_rate`` the suspension then integrates the stiff shaft within
    the step (see ``fmus/suspension/fmu.py``)."""
    from fmus.steering import steering as steering_physics
    from fmus.steering.fmu import PARAMETER_FIELDS

    from .parameters import component_parameters

    p = component_parameters("Steering", vehicle, steering or {})
    ss = steering_physics.state_space(steering_physics.SteeringParameters(
        **{f: p[n] for n, f in PARAMETER_FIELDS.items()}))
    i = list(ss.outputs).index("F_rack")
    return (float(ss.D[i, list(ss.inputs).index("rack_y")]),
            float(ss.D[i, list(ss.inputs).index("rack_vy")]))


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
        Instance -> extra parameters (:func:`case_parameters`).
    experiment : Experiment, optional
    """
    from .parameters import vehicle_parameters

    models = {"suspension": "Suspension", "tire_left": "Tire", "tire_right": "Tire",
              "road": "Road", "steering": "Steering"}
    case = case_parameters() if case is None else case
    comps = []
    for inst in SHIMMY_INSTANCES:
        params = {}
        if vehicle is not None:
            from fmus.framework.build import SPECS
            params.update(vehicle_parameters(vehicle, SPECS[models[inst]].slave_class().VARIABLES))
        if inst == "suspension":
            k, c = rack_coupling(vehicle, case.get("steering", {}))
            params.update({"rack_coupling_stiffness": k, "rack_coupling_damping": c,
                           "rack_coupling_column_force": True})
        params.update(case.get(inst, {}))
        comps.append(Component(inst, str(fmu_paths[models[inst]]), params))
    return System("shimmy", comps, _shimmy_connections(), experiment or Experiment())
