r"""The steering gear below the torsion bar, coupled to the Eq. 13 state
space: rack and pinion, intermediate shaft and the lower column with the
EPS rotor (plain numpy; shipped inside the Suspension FMU).

Why here.  The intermediate shaft is the stiffest link of the steering
(``k_i`` = 2000 N m/rad at the pinion, ``g^2 k_i`` = 2.6e7 N/m at the
rack).  Split across two FMUs it limits every master's step; inside the
Suspension, next to the rack, it is integrated exactly with the rest of the
Eq. 13 model, and the FMU boundary falls on the torsion bar, a spring 20
times softer (100 N m/rad) that a master can hold over a step.

Topology (rack -> torsion bar)::

    rack y  ==(rigid, c-factor)==  pinion  --k_i, c_c--  lower column J_c  <-- column_torque
                                                                               (torsion bar + EPS,
                                                                                from the Steering)

Equations (signs as in :mod:`fmus.steering.steering`; ``g`` the signed
gear ratio [rad/m], ``theta_c`` the lower-column angle [rad])::

    T_i   = k_i (g y - theta_c) + c_c (g v - theta_c')      intermediate shaft + column damping
    J_c theta_c'' = T_i + T_col                             T_col: the column_torque input
    F_rack = -g T_i - c_r v                                 force of the gear on the rack

With the Eq. 13 model ``x' = A x + B u + b_r F_rack`` (``b_r`` the rack-
force column of B, rack motion ``y = c_y x``, ``v = c_v x``) the coupled
state ``X = [x, theta_c, theta_c']`` obeys one linear system; ``F_rack`` is
a state output (no feedthrough), so the tie-rod force rows of ``D`` move
into ``C``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from .statespace import StateSpaceModel

__all__ = ["GearParameters", "GearParameterError", "GEAR_INPUTS", "GEAR_OUTPUTS",
           "gear_ratio", "with_steering_gear"]

#: Input added by the gear (name, FMI unit, description), declared once.
GEAR_INPUTS = (("column_torque", "N.m",
                "Torque on the lower column from the torsion bar and the EPS assist (the "
                "Steering's column_torque), positive left"),)

#: Outputs added by the gear (name, FMI unit, description).
GEAR_OUTPUTS = (("column_angle", "rad",
                 "Lower-column angle theta_c below the torsion bar, positive left (ISO 8855 "
                 "steering-wheel sense)"),
                ("column_rate", "rad/s", "Lower-column angular velocity, positive left"),
                ("F_rack", "N", "Force of the steering gear (pinion reaction and rack damping) "
                                "on the rack, positive towards +y (left)"))


class GearParameterError(ValueError):
    """A steering-gear parameter is not physical (name, value and range in
    the message)."""


@dataclass(frozen=True)
class GearParameters:
    """Steering gear below the torsion bar (SI units): a vehicle's
    ``[steering]`` values (e.g. the Suspension FMU's parameter start values,
    which are the shipped data set).

    Attributes
    ----------
    column_inertia : float
        Lower-column inertia J_c, EPS rotor reflected [kg m^2], > 0.
    intermediate_shaft : float
        Intermediate-shaft rate k_i, pinion to column [N m/rad], > 0.
    c_factor : float
        Rack travel per pinion revolution c [m/rev], > 0.
    column_damping : float
        Column damping c_c in parallel with k_i [N m s/rad], >= 0.
    rack_damping : float
        Rack damping to the body c_r [N s/m], >= 0.
    rack_behind_axle : bool
        True: a left turn moves the rack towards -y (the shipped geometry).
    """

    # No defaults: the values are a vehicle's (the Suspension FMU's
    # parameter start values, which are the shipped data set).
    column_inertia: float
    intermediate_shaft: float
    c_factor: float
    column_damping: float
    rack_damping: float
    rack_behind_axle: bool

    _POSITIVE = ("column_inertia", "intermediate_shaft", "c_factor")

    def __post_init__(self):
        for f in fields(self):
            if f.name == "rack_behind_axle":
                continue
            x = getattr(self, f.name)
            if not (isinstance(x, (int, float)) and math.isfinite(x)):
                raise GearParameterError(f"steering-gear parameter {f.name} = {x!r} is not a "
                                         "finite number")
            if f.name in self._POSITIVE and not x > 0.0:
                raise GearParameterError(f"steering-gear parameter {f.name} = {x!r} is out of "
                                         "range: allowed (0, inf)")
            if x < 0.0:
                raise GearParameterError(f"steering-gear parameter {f.name} = {x!r} is out of "
                                         "range: allowed [0, inf)")


def gear_ratio(p: GearParameters) -> float:
    """Signed pinion angle per rack displacement g = sigma 2 pi / c [rad/m]
    (sigma = -1 for a rack behind the axle)."""
    return (-1.0 if p.rack_behind_axle else 1.0) * 2.0 * math.pi / p.c_factor


def with_steering_gear(ss: StateSpaceModel, p: GearParameters) -> StateSpaceModel:
    """The Eq. 13 model with the steering gear on its rack.

    Parameters
    ----------
    ss : StateSpaceModel
        Eq. 13 state space with an ``F_rack`` input [N] and ``rack_y`` [m],
        ``rack_vy`` [m/s] outputs without feedthrough.
    p : GearParameters

    Returns
    -------
    StateSpaceModel
        States ``ss.states + [theta_c, d(theta_c)/dt]``; inputs ``ss.inputs``
        with ``F_rack`` replaced by :data:`GEAR_INPUTS`; outputs
        ``ss.outputs`` + :data:`GEAR_OUTPUTS`.
    """
    ir = ss.inputs.index("F_rack")
    cy = ss.C[ss.outputs.index("rack_y")]
    cv = ss.C[ss.outputs.index("rack_vy")]
    if np.any(ss.D[ss.outputs.index("rack_y")]) or np.any(ss.D[ss.outputs.index("rack_vy")]):
        raise GearParameterError("the rack motion outputs must not have feedthrough")
    g, ki, cc, jc = gear_ratio(p), p.intermediate_shaft, p.column_damping, p.column_inertia
    n = ss.A.shape[0]
    # Shaft torque and rack force as rows on X = [x, theta_c, theta_c'].
    t_i = np.concatenate([g * ki * cy + g * cc * cv, [-ki, -cc]])
    f_rack = -g * t_i - p.rack_damping * np.concatenate([cv, [0.0, 0.0]])
    br = ss.B[:, ir]
    A = np.zeros((n + 2, n + 2))
    A[:n, :n] = ss.A
    A[:n] += np.outer(br, f_rack)
    A[n, n + 1] = 1.0
    A[n + 1] = t_i / jc
    keep = [j for j in range(len(ss.inputs)) if j != ir]
    B = np.zeros((n + 2, len(keep) + 1))
    B[:n, :len(keep)] = ss.B[:, keep]
    B[n + 1, -1] = 1.0 / jc
    C = np.hstack([ss.C, np.zeros((ss.C.shape[0], 2))]) + np.outer(ss.D[:, ir], f_rack)
    C = np.vstack([C, np.eye(n + 2)[n], np.eye(n + 2)[n + 1], f_rack])
    D = np.zeros((C.shape[0], B.shape[1]))
    D[:ss.D.shape[0], :len(keep)] = ss.D[:, keep]
    return StateSpaceModel(A, B, C, D, [ss.inputs[j] for j in keep] + [n for n, _, _ in GEAR_INPUTS],
                           list(ss.outputs) + [n for n, _, _ in GEAR_OUTPUTS],
                           list(ss.states) + ["theta_c", "d(theta_c)/dt"])
