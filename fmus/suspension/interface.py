"""Variable declarations of the Suspension FMU (no pythonfmu here).

Inputs and outputs are those of the Eq. 13 state space
(:mod:`.statespace`, without its ``F_rack``: the rack is driven through the
steering gear) and of the steering gear below the torsion bar
(:mod:`.steering_gear`).  Parameters are every numeric value of the vehicle
data set that belongs to the suspension or the steering gear, generated
from the schema and the shipped data set (:mod:`.vehicle_vars`); the upper
column and the unbalance belong to the Steering and Tire FMUs.
"""

from __future__ import annotations

from ..framework.variables import Var, check_table
from .statespace import INPUTS, OUTPUTS
from .steering_gear import GEAR_INPUTS, GEAR_OUTPUTS
from .vehicle import SCHEMA
from .vehicle_vars import DEFAULT_VEHICLE, vehicle_vars

__all__ = ["GEAR_FIELDS", "VARIABLES", "DEFAULT_VEHICLE"]

#: Gear parameter name -> GearParameters field (the data-set keys of the
#: steering gear below the torsion bar; the rest of [steering] belongs to
#: the Steering FMU).
GEAR_FIELDS = {
    "steering.column_inertia_kgm2": "column_inertia",
    "steering.intermediate_shaft_Nm_per_rad": "intermediate_shaft",
    "steering.c_factor_m_per_rev": "c_factor",
    "steering.column_damping_Nms_per_rad": "column_damping",
    "steering.rack_damping_Ns_per_m": "rack_damping",
    "steering.rack_behind_axle": "rack_behind_axle",
}

#: Data-set keys that are parameters of this FMU, in schema order.
VEHICLE_KEYS = tuple(
    key for key, f in SCHEMA.items()
    if f.kind != "str" and not key.startswith("unbalance.")
    and (not key.startswith("steering.") or key in GEAR_FIELDS))

_EQ13_INPUTS = tuple(x for x in INPUTS if x[0] != "F_rack")

VARIABLES = check_table(
    tuple(Var(n, "input", u, d) for n, u, d in _EQ13_INPUTS + GEAR_INPUTS)
    + tuple(Var(n, "output", u, d) for n, u, d in OUTPUTS + GEAR_OUTPUTS)
    + vehicle_vars(VEHICLE_KEYS)
    + (
        # Geometry, not a number of the data set: tie-rod outer (x = -0.2 m)
        # behind the wheel centre (x = 0) in default_vehicle.toml [hardpoints].
        Var("steering.rack_behind_axle", "parameter", "1",
            "Rack behind the front axle: a left turn (positive column angle) moves the rack "
            "towards -y; false: towards +y", start=True, kind="Boolean"),
    )
)
