"""Variable declarations of the Steering FMU (no pythonfmu here).

Inputs and outputs are those of the upper column (:mod:`.steering`).  The
parameters of the vehicle data set's ``[steering]`` that belong to the
upper column are generated from the schema and the shipped data set
(:mod:`..suspension.vehicle_vars`; names are the data-set keys, so one
vehicle-file binding parameterizes every FMU); the driver's hands are not
vehicle data and are declared here.
"""

from __future__ import annotations

from ..framework.variables import Var, check_table
from ..suspension.vehicle_vars import vehicle_vars
from .steering import INPUTS, OUTPUTS

__all__ = ["PARAMETER_FIELDS", "EVALUATION_POINTS", "VARIABLES"]

#: FMU parameter name -> SteeringParameters field (the upper column; the
#: gear fields keep their defaults, unused by the upper column).
PARAMETER_FIELDS = {
    "steering.wheel_inertia_kgm2": "wheel_inertia",
    "steering.torsion_bar_Nm_per_rad": "torsion_bar",
    "steering.wheel_damping_Nms_per_rad": "wheel_damping",
    "steering.eps_assist_gain": "eps_gain",
    "steering.hand_stiffness_Nm_per_rad": "hand_stiffness",
    "steering.hand_damping_Nms_per_rad": "hand_damping",
    "steering.hand_inertia_kgm2": "hand_inertia",
}

#: Where a master that holds the column inputs (sends no input derivatives)
#: should sample them: the column then moves as ``column_angle +
#: column_rate tau`` from the step start and, with the mid-step rate,
#: reaches its end position to second order.
EVALUATION_POINTS = {"column_angle": 0.0, "column_rate": 0.5}

#: Vehicle data of the upper column -> what it is in the column equations.
VEHICLE_DESCRIPTIONS = {
    "steering.wheel_inertia_kgm2": "Steering-wheel inertia J_sw (estimate)",
    "steering.torsion_bar_Nm_per_rad": "Torsion-bar rate k_t (estimate)",
    "steering.wheel_damping_Nms_per_rad": "Steering-wheel damping c_sw to the body (estimate)",
    "steering.eps_assist_gain": "Linear EPS: assist torque on the column = gain * torsion-bar "
                                "torque (0 = off)",
}

_P = dict(causality="parameter")

VARIABLES = check_table(
    tuple(Var(n, "input", u, d[0].upper() + d[1:], evaluation_point=EVALUATION_POINTS.get(n))
          for n, u, d in INPUTS)
    + tuple(Var(n, "output", u, d[0].upper() + d[1:]) for n, u, d in OUTPUTS)
    + vehicle_vars(VEHICLE_DESCRIPTIONS, VEHICLE_DESCRIPTIONS)
    + (
        # Driver hands (not in the vehicle data set): off by default.
        Var("steering.hand_stiffness_Nm_per_rad", unit="N.m/rad", start=0.0, min=0.0, max=1e6,
            description="Driver hand/arm stiffness k_h, wheel to body (0 = hands-off)", **_P),
        Var("steering.hand_damping_Nms_per_rad", unit="N.m.s/rad", start=0.0, min=0.0, max=1e3,
            description="Driver hand/arm damping c_h, wheel to body (0 = hands-off)", **_P),
        Var("steering.hand_inertia_kgm2", unit="kg.m2", start=0.0, min=0.0, max=10.0,
            description="Driver arm inertia J_h moving with the wheel (0 = hands-off)", **_P),
    )
)
