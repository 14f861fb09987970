"""Steering FMU: the linear steering-column model of :mod:`.steering` driven
by the rack, integrated exactly for a rack moving linearly over each step
(first-order hold from the rack displacement and velocity inputs), or as a
cubic when the master sets the first and second derivatives of ``rack_vy``
(``canInterpolateInputs``, ``fmi2SetRealInputDerivatives``).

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
from .steering import (COUPLING_OUTPUTS, FEEDTHROUGH_STRUCTURE, INPUTS, OUTPUTS,
                       SteeringIntegrator, SteeringParameterError, SteeringParameters,
                       coupling_rows)

#: FMU parameter name -> SteeringParameters field.
PARAMETER_FIELDS = {
    "steering.wheel_inertia_kgm2": "wheel_inertia",
    "steering.column_inertia_kgm2": "column_inertia",
    "steering.torsion_bar_Nm_per_rad": "torsion_bar",
    "steering.intermediate_shaft_Nm_per_rad": "intermediate_shaft",
    "steering.c_factor_m_per_rev": "c_factor",
    "steering.wheel_damping_Nms_per_rad": "wheel_damping",
    "steering.column_damping_Nms_per_rad": "column_damping",
    "steering.rack_damping_Ns_per_m": "rack_damping",
    "steering.eps_assist_gain": "eps_gain",
    "steering.hand_stiffness_Nm_per_rad": "hand_stiffness",
    "steering.hand_damping_Nms_per_rad": "hand_damping",
    "steering.hand_inertia_kgm2": "hand_inertia",
    "steering.rack_behind_axle": "rack_behind_axle",
}

_P = dict(causality="parameter")

#: Where a master that holds the rack inputs (sends no input derivatives)
#: should sample them: the rack then moves as ``rack_y + rack_vy tau`` from
#: the step start and, with the mid-step velocity, reaches its end position
#: to second order.
EVALUATION_POINTS = {"rack_y": 0.0, "rack_vy": 0.5}

VARIABLES = (
    tuple(Var(n, "input", u, d[0].upper() + d[1:], evaluation_point=EVALUATION_POINTS.get(n))
          for n, u, d in INPUTS)
    + tuple(Var(n, "output", u, d[0].upper() + d[1:]) for n, u, d in OUTPUTS)
    + tuple(Var(n, "output", u, d[0].upper() + d[1:]) for n, u, d in COUPLING_OUTPUTS)
    + (
        # Start values and ranges: default_vehicle.toml [steering] and the
        # vehicle SCHEMA (fmus/suspension/vehicle.py), keys as named.
        Var("steering.wheel_inertia_kgm2", unit="kg.m2", start=0.05, min=0.0, max=10.0,
            exclusive_min=True, description="Steering-wheel inertia J_sw (estimate)", **_P),
        Var("steering.column_inertia_kgm2", unit="kg.m2", start=0.01, min=0.0, max=10.0,
            exclusive_min=True, description="Column inertia J_c, EPS motor reflected (estimate)",
            **_P),
        Var("steering.torsion_bar_Nm_per_rad", unit="N.m/rad", start=100.0, min=0.0, max=1e6,
            exclusive_min=True, description="Torsion-bar rate k_t (estimate)", **_P),
        Var("steering.intermediate_shaft_Nm_per_rad", unit="N.m/rad", start=2000.0, min=0.0,
            max=1e7, exclusive_min=True,
            description="Intermediate-shaft rate k_i, pinion to column (estimate)", **_P),
        Var("steering.c_factor_m_per_rev", unit="m/rev", start=0.055, min=0.0, max=1.0,
            exclusive_min=True,
            description="c-factor: rack travel per pinion revolution (estimate)", **_P),
        Var("steering.wheel_damping_Nms_per_rad", unit="N.m.s/rad", start=0.05, min=0.0,
            max=1e3, description="Steering-wheel damping c_sw to the body (estimate)", **_P),
        Var("steering.column_damping_Nms_per_rad", unit="N.m.s/rad", start=0.05, min=0.0,
            max=1e3, description="Column damping c_c, parallel to the intermediate shaft "
                                 "(estimate)", **_P),
        Var("steering.rack_damping_Ns_per_m", unit="N.s/m", start=9000.0, min=0.0, max=1e6,
            description="Rack damping c_r to the body (estimate)", **_P),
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
        # Geometry: tie-rod outer (x = -0.2 m) behind the wheel centre (x = 0)
        # in default_vehicle.toml [hardpoints].
        Var("steering.rack_behind_axle", unit="1", start=True, kind="Boolean",
            description="Rack behind the front axle: a left turn (positive steering-wheel "
                        "angle) moves the rack towards -y; false: towards +y", **_P),
    )
)


class Steering(TableSlave):
    """Rack-driven steering column: c-factor, intermediate shaft, column,
    torsion bar, steering wheel, linear EPS, optional driver hands."""

    VARIABLES = VARIABLES
    DESCRIPTION = ("Linear steering column of shimmy-cosim (rack and pinion, intermediate "
                   "shaft, column, torsion bar, steering wheel, linear EPS assist, optional "
                   "driver hands), exact integration of a linear rack motion over each step, "
                   "or a cubic one from the input derivatives of rack_vy")
    FEEDTHROUGH = True  # F_rack depends directly on rack_y and rack_vy
    INTERPOLATE_INPUTS = True  # rack acceleration and jerk from rack_vy's derivatives
    state_arrays = ("x",)

    def setup(self, params):
        try:
            p = SteeringParameters(**{f: params[n] for n, f in PARAMETER_FIELDS.items()})
        except SteeringParameterError as exc:
            raise FmuInputError(str(exc)) from None
        self.model = SteeringIntegrator(p)
        self.x = self.model.x
        # The same arithmetic as SteeringIntegrator.outputs/advance on plain
        # floats: 4 states, 2 inputs -- numpy's per-call cost would dominate.
        ss = self.model.ss
        Cc, Dc = coupling_rows(ss)
        C, D = np.vstack([ss.C, Cc]), np.vstack([ss.D, Dc])
        self._D = D
        self._rows = tuple((name, *C[i].tolist(), float(D[i, 0]), float(D[i, 1]))
                           for i, name in enumerate(self.outputs))
        self._steps = {}

    def compute_outputs(self):
        vals = self.values
        x0, x1, x2, x3 = self.x.tolist()
        y, v = vals["rack_y"], vals["rack_vy"]
        for name, c0, c1, c2, c3, d0, d1 in self._rows:
            vals[name] = c0 * x0 + c1 * x1 + c2 * x2 + c3 * x3 + d0 * y + d1 * v

    def advance(self, t, h):
        m = self._steps.get(h)
        if m is None:  # [Phi, Gamma_y, Gamma_v, Gamma_a, Gamma_j], exact, cached
            m = self._steps[h] = tuple(tuple(r) for r in self.model.step_matrix(h).tolist())
        vals = self.values
        x0, x1, x2, x3 = self.x.tolist()
        y, v = vals["rack_y"], vals["rack_vy"]
        # rack acceleration and jerk: the master's derivatives of rack_vy
        # (0 without them: the tangent line from the step start)
        a = self.input_derivative("rack_vy", 1)
        j = self.input_derivative("rack_vy", 2)
        self.x = np.array([a0 * x0 + a1 * x1 + a2 * x2 + a3 * x3 + gy * y + gv * v
                           + ga * a + gj * j
                           for a0, a1, a2, a3, gy, gv, ga, gj in m])

    def output_dependencies(self):
        D = self._D
        structure = dict(FEEDTHROUGH_STRUCTURE)
        structure.update({n: ["rack_y", "rack_vy"] for n, _, _ in COUPLING_OUTPUTS})
        structure["F_rack_column"] = []  # the state's part only
        deps = {o: list(structure[o]) for o in self.outputs}
        # The structure must cover every nonzero of D (no hidden feedthrough).
        for i, o in enumerate(self.outputs):
            for j in np.flatnonzero(D[i]):
                if self.inputs[j] not in deps[o]:
                    raise RuntimeError(f"{o} depends on {self.inputs[j]} but the declared "
                                       "structure omits it")
        return deps
