"""Steering FMU: the upper steering column of :mod:`.steering` (steering
wheel, driver hands, torsion bar, EPS law) driven by the lower-column angle
below the torsion bar, integrated exactly for a column moving linearly over
each step (first-order hold from the angle and rate inputs), or as a cubic
when the master sets the first and second derivatives of ``column_rate``
(``canInterpolateInputs``, ``fmi2SetRealInputDerivatives``).

The stiff rack-pinion-intermediate-shaft-column chain is in the Suspension
FMU; this FMU sends it the torque of the torsion bar and the EPS motor.
This slave maps FMI variables to the physics and nothing more.  It is
self-contained: it ships only this folder and the framework and never
imports the suspension package.  The parameter start values are the shipped
vehicle data set's ``[steering]`` values, hard-coded here (a test checks
them against ``fmus/suspension/default_vehicle.toml``); parameter names are
the data-set keys, so one vehicle-file binding parameterizes every FMU.
"""

from __future__ import annotations

import numpy as np

from ..framework.slave import FmuInputError, TableSlave
from ..framework.variables import Var
from .steering import (FEEDTHROUGH_STRUCTURE, INPUTS, OUTPUTS, SteeringIntegrator,
                       SteeringParameterError, SteeringParameters)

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

_P = dict(causality="parameter")

#: Where a master that holds the column inputs (sends no input derivatives)
#: should sample them: the column then moves as ``column_angle +
#: column_rate tau`` from the step start and, with the mid-step rate,
#: reaches its end position to second order.
EVALUATION_POINTS = {"column_angle": 0.0, "column_rate": 0.5}

VARIABLES = (
    tuple(Var(n, "input", u, d[0].upper() + d[1:], evaluation_point=EVALUATION_POINTS.get(n))
          for n, u, d in INPUTS)
    + tuple(Var(n, "output", u, d[0].upper() + d[1:]) for n, u, d in OUTPUTS)
    + (
        # Start values and ranges: default_vehicle.toml [steering] and the
        # vehicle SCHEMA (fmus/suspension/vehicle.py), keys as named.
        Var("steering.wheel_inertia_kgm2", unit="kg.m2", start=0.05, min=0.0, max=10.0,
            exclusive_min=True, description="Steering-wheel inertia J_sw (estimate)", **_P),
        Var("steering.torsion_bar_Nm_per_rad", unit="N.m/rad", start=100.0, min=0.0, max=1e6,
            exclusive_min=True, description="Torsion-bar rate k_t (estimate)", **_P),
        Var("steering.wheel_damping_Nms_per_rad", unit="N.m.s/rad", start=0.05, min=0.0,
            max=1e3, description="Steering-wheel damping c_sw to the body (estimate)", **_P),
        Var("steering.eps_assist_gain", unit="1", start=0.0, min=0.0, max=100.0,
            description="Linear EPS: assist torque on the column = gain * torsion-bar torque "
                        "(0 = off)", **_P),
        # Driver hands (not in the vehicle data set): off by default.
        Var("steering.hand_stiffness_Nm_per_rad", unit="N.m/rad", start=0.0, min=0.0, max=1e6,
            description="Driver hand/arm stiffness k_h, wheel to body (0 = hands-off)", **_P),
        Var("steering.hand_damping_Nms_per_rad", unit="N.m.s/rad", start=0.0, min=0.0, max=1e3,
            description="Driver hand/arm damping c_h, wheel to body (0 = hands-off)", **_P),
        Var("steering.hand_inertia_kgm2", unit="kg.m2", start=0.0, min=0.0, max=10.0,
            description="Driver arm inertia J_h moving with the wheel (0 = hands-off)", **_P),
    )
)


class Steering(TableSlave):
    """Upper steering column: steering wheel, torsion bar, linear EPS law,
    optional driver hands, driven by the lower-column angle."""

    VARIABLES = VARIABLES
    DESCRIPTION = ("Upper steering column of shimmy-cosim (steering wheel, torsion bar, "
                   "linear EPS assist, optional driver hands) driven by the lower-column angle, "
                   "exact integration of a linear column motion over each step, or a cubic one "
                   "from the input derivatives of column_rate")
    FEEDTHROUGH = True  # the torsion-bar torques depend directly on column_angle
    INTERPOLATE_INPUTS = True  # column acceleration and jerk from column_rate's derivatives
    state_arrays = ("x",)
    _step_end = None

    def setup(self, params):
        try:
            p = SteeringParameters(**{f: params[n] for n, f in PARAMETER_FIELDS.items()})
        except SteeringParameterError as exc:
            raise FmuInputError(str(exc)) from None
        self.model = SteeringIntegrator(p)
        self.x = self.model.x
        # The same arithmetic as SteeringIntegrator.outputs/advance on plain
        # floats: 2 states, 2 inputs -- numpy's per-call cost would dominate.
        ss = self.model.ss
        self._D = ss.D
        self._rows = tuple((name, *ss.C[i].tolist(), float(ss.D[i, 0]), float(ss.D[i, 1]))
                           for i, name in enumerate(self.outputs))
        self._steps = {}
        self._step_end = None  # column angle at the end of the last step [rad]

    def compute_outputs(self):
        vals = self.values
        x0, x1 = self.x.tolist()
        y, v = vals["column_angle"], vals["column_rate"]
        if self._step_end is not None:
            # Right after a step the column stands where the step's input
            # model took it, not where it was when the inputs were set: a
            # master that reads the outputs before it sets new inputs (plain
            # Jacobi, libcosim) then gets the torsion-bar torque at the step
            # end instead of one with a column angle a step old.
            y, self._step_end = self._step_end, None
        for name, c0, c1, d0, d1 in self._rows:
            vals[name] = c0 * x0 + c1 * x1 + d0 * y + d1 * v

    def advance(self, t, h):
        m = self._steps.get(h)
        if m is None:  # [Phi, Gamma_y, Gamma_v, Gamma_a, Gamma_j], exact, cached
            m = self._steps[h] = tuple(tuple(r) for r in self.model.step_matrix(h).tolist())
        vals = self.values
        x0, x1 = self.x.tolist()
        y, v = vals["column_angle"], vals["column_rate"]
        # column acceleration and jerk: the master's derivatives of
        # column_rate (0 without them: the tangent line from the step start)
        a = self.input_derivative("column_rate", 1)
        j = self.input_derivative("column_rate", 2)
        self.x = np.array([p0 * x0 + p1 * x1 + gy * y + gv * v + ga * a + gj * j
                           for p0, p1, gy, gv, ga, gj in m])
        self._step_end = y + h * (v + h * (a / 2.0 + h * j / 6.0))

    def output_dependencies(self):
        D = self._D
        deps = {o: list(FEEDTHROUGH_STRUCTURE[o]) for o in self.outputs}
        # The structure must cover every nonzero of D (no hidden feedthrough).
        for i, o in enumerate(self.outputs):
            for j in np.flatnonzero(D[i]):
                if self.inputs[j] not in deps[o]:
                    raise RuntimeError(f"{o} depends on {self.inputs[j]} but the declared "
                                       "structure omits it")
        return deps
