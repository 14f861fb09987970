"""Variable declarations of the Tire FMU (no pythonfmu here).

Inputs, outputs and their direct dependencies are those of :mod:`.tire`.
The vehicle-data parameters (tire, wheel spin inertia, unbalance radius)
are generated from the data set's schema and its shipped values
(:mod:`..suspension.vehicle_vars`), named by their data-set keys, so one
vehicle-file binding parameterizes every FMU.  The case parameters (side,
spin mode, unbalance masses and phases, radial force variation) are not
vehicle data and are declared here; their defaults are the shipped main
job (40 g static unbalance on the left wheel, the right one balanced).
"""

from __future__ import annotations

import math

from ..framework.variables import Var, check_table
from ..suspension.vehicle_vars import vehicle_vars
from .tire import INPUTS, OUTPUTS, SIDES, SPIN_MODES

__all__ = ["VARIABLES", "PARAMETERS", "DEFAULTS", "physics_parameters"]

INF = math.inf

#: Vehicle data the tire reads -> what it is in the tire equations.
VEHICLE_DESCRIPTIONS = {
    "tire.vertical_stiffness_N_per_m": "Vertical tire stiffness k_z",
    "tire.vertical_damping_Ns_per_m": "Vertical tire damping c_z",
    "tire.longitudinal_stiffness_N_per_m":
        "Longitudinal carcass stiffness k_x (the standing tire's fore-aft stiffness)",
    "tire.lateral_stiffness_N_per_m":
        "Lateral carcass stiffness k_y (the standing tire's lateral stiffness)",
    "tire.longitudinal_slip_stiffness_N":
        "Longitudinal slip stiffness C_kappa = dFx/dkappa; relaxation length sigma_x = "
        "C_kappa / k_x",
    "tire.cornering_stiffness_N_per_rad":
        "Cornering stiffness C_alpha; relaxation length sigma_y = C_alpha / k_y",
    "tire.pneumatic_trail_m": "Pneumatic trail t_p: aligning moment Mz = -t_p Fy",
    "tire.unloaded_radius_m":
        "Unloaded radius r_0 (loaded radius r_l = r_0 - F_z0 / k_z: moment arm of Fx, Fy)",
    "tire.rolling_radius_m":
        "Effective rolling radius r_e: nominal wheel speed Omega_n = V / r_e",
    "tire.wheel_load_N": "Static wheel load F_z0 (loaded radius, Fz_total)",
    "parts.wheel.inertia_kgm2[2]": "Rim spin inertia (about y); J = rim + tire",
    "parts.tire.inertia_kgm2[2]": "Tire spin inertia (about y); J = rim + tire",
    "unbalance.radius_m": "Radius r_u of the unbalance masses (balance-weight radius)",
}

_P = dict(causality="parameter")

PARAMETERS = (
    # An Integer, not the physics' String: FMI masters such as FMPy's SSP
    # master cannot set String parameters.
    Var("side", unit="1", start=1, kind="Integer", min=1, max=len(SIDES),
        description="Which wheel: 1 = left, 2 = right (sets the sign of toe, camber and "
                    "couple terms, and which unbalance_mass_* applies)", **_P),
    Var("spin_mode", unit="1", start="free", kind="String", choices=SPIN_MODES,
        description="'free': wheel spin degree of freedom on a free bearing (rolling); "
                    "'locked': spin held at V / r_e (braked wheel at standstill, or a stiff "
                    "drive)", **_P),
) + vehicle_vars(VEHICLE_DESCRIPTIONS, VEHICLE_DESCRIPTIONS) + (
    # A tire takes the static unbalance of its own side, so that one binding
    # serves both instances and the defaults are the shipped case.
    Var("unbalance_mass_left", unit="g", start=40.0, min=0.0, max=10000.0,
        description="Static unbalance mass m_u [g] when this tire is on the left (side = 1)",
        **_P),
    Var("unbalance_mass_right", unit="g", start=0.0, min=0.0, max=10000.0,
        description="Static unbalance mass m_u [g] when this tire is on the right (side = 2)",
        **_P),
    Var("unbalance_phase", unit="rad", start=0.0, min=-INF, max=INF,
        description="Angle of the static unbalance at wheel angle 0, from the top, positive in "
                    "the rolling direction (towards the front)", **_P),
    Var("couple_unbalance_mass", unit="g", start=0.0, min=0.0, max=10000.0,
        description="Couple (dynamic) unbalance: mass in each rim plane, 180 deg apart [g]",
        **_P),
    Var("couple_unbalance_spacing", unit="m", start=0.2, min=0.0, max=2.0,
        description="Axial distance b of the two rim planes (estimate: 8 in rim)", **_P),
    Var("couple_unbalance_phase", unit="rad", start=0.0, min=-INF, max=INF,
        description="Angle of the outboard couple mass at wheel angle 0 (same convention as "
                    "unbalance_phase)", **_P),
    Var("rfv_amplitude", unit="N", start=0.0, min=0.0, max=1e5,
        description="First-order radial force variation amplitude A (vertical force at the "
                    "patch)", **_P),
    Var("rfv_phase", unit="rad", start=0.0, min=-INF, max=INF,
        description="Phase of the radial force variation: F_rfv = A cos(wheel_angle + "
                    "rfv_phase)", **_P),
)

VARIABLES = check_table(
    tuple(Var(n, "input", u, d, min=0.0) if n == "speed" else Var(n, "input", u, d)
          for n, u, d in INPUTS)
    + tuple(Var(n, "output", u, d) for n, u, d in OUTPUTS)
    + PARAMETERS
)


def physics_parameters(values: dict) -> dict:
    """FMU parameter values -> :class:`.tire.TireModel` parameters (the
    Integer ``side`` 1, 2 as the physics' ``"left"``, ``"right"``)."""
    return {**values, "side": SIDES[int(values["side"]) - 1]}


#: Every parameter of :class:`.tire.TireModel` at its FMU start value
#: (``side`` = ``"left"``).
DEFAULTS = physics_parameters({v.name: v.start for v in PARAMETERS})
