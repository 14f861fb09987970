"""Tire FMU slave: maps the FMI variables to :mod:`.tire` and nothing more.

One FMU, instantiated once per side (Integer parameter ``side``: 1 = left,
2 = right, the one thing a user must set per instance; every other default
is the shipped vehicle and main-job case, see :mod:`.interface`).  Direct
feedthrough (``FEEDTHROUGH = True``): forces are recomputed whenever an
input is set, and ``ModelStructure/Outputs`` lists exactly the inputs each
output depends on directly (:data:`.tire.DIRECT_DEPENDENCIES`).  Saved FMU
state: the variable values plus the internal state ``(q, omega, y_c, phi)``.
"""

from __future__ import annotations

from ..framework.slave import FmuInputError, TableSlave
from .interface import VARIABLES, physics_parameters
from .tire import DIRECT_DEPENDENCIES, TireError, TireModel


class Tire(TableSlave):
    """Linear rolling tire with wheel spin, relaxation lengths and unbalance."""

    VARIABLES = VARIABLES
    FEEDTHROUGH = True
    DESCRIPTION = ("Linear rolling tire of shimmy-cosim: vertical spring-damper, longitudinal "
                   "and lateral slip with relaxation lengths, wheel spin, aligning moment, "
                   "static/couple unbalance and radial force variation (one side)")
    state_arrays = ("state",)

    def setup(self, params):
        try:
            self.model = TireModel(physics_parameters(params))
        except TireError as exc:
            raise FmuInputError(str(exc)) from None
        self.state = self.model.initial_state()

    def compute_outputs(self):
        self.values.update(self.model.outputs(self.state, self.values))

    def advance(self, t, h):
        self.state = tuple(self.model.step(self.state, self.values, h))

    def output_dependencies(self):
        return {name: list(DIRECT_DEPENDENCIES[name]) for name in self.outputs}
