"""Steering FMU: the upper steering column of :mod:`.steering` (steering
wheel, driver hands, torsion bar, EPS law) driven by the lower-column angle
below the torsion bar, integrated exactly for a column moving linearly over
each step (first-order hold from the angle and rate inputs), or as a cubic
when the master sets the first and second derivatives of ``column_rate``
(``canInterpolateInputs``, ``fmi2SetRealInputDerivatives``).

The stiff rack-pinion-intermediate-shaft-column chain is in the Suspension
FMU; this FMU sends it the torque of the torsion bar and the EPS motor.
This slave maps FMI variables to the physics and nothing more.  It ships
this folder, the framework and, of the suspension package, only the
vehicle data set with its loader (never the suspension physics).  The
variables are declared in
:mod:`.interface`: the vehicle-data parameters come from the data set's
schema and its shipped values (the FMU ships the vehicle loader and data
for that), named by their data-set keys.
"""

from __future__ import annotations

import numpy as np

from ..framework.slave import FmuInputError, LtiStep, TableSlave
from .interface import PARAMETER_FIELDS, VARIABLES
from .steering import FEEDTHROUGH_STRUCTURE, SteeringIntegrator, SteeringParameterError, \
    SteeringParameters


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
    LTI_STATE = "x"  # linear time-invariant: the native loader steps it in C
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

    def lti_step(self, h: float) -> LtiStep:
        """:meth:`advance` and :meth:`compute_outputs` for step ``h`` [s] as
        matrices (the native loader does those steps in C, in the same
        order of operations: the same bits).  Right after a step the
        outputs use the column angle at the step end (``end_input``)."""
        m = self.model.step_matrix(h)  # [Phi, Gamma_y, Gamma_v, Gamma_a, Gamma_j]
        ss = self.model.ss
        return LtiStep(phi=m[:, :2], gamma=m[:, 2:4], gamma_d=m[:, 4:6], c=ss.C, d=ss.D,
                       inputs=("column_angle", "column_rate"), outputs=tuple(self.outputs),
                       derivatives=(("column_rate", 1), ("column_rate", 2)),
                       end_input=("column_angle", "column_rate"), sequential=True)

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
