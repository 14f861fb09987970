"""Tire FMU slave: maps the FMI variables to :mod:`.tire` and nothing more.

One FMU, instantiated once per side (Integer parameter ``side``: 1 = left,
2 = right, the one thing a user must set per instance; every other default
is the shipped vehicle and main-job case).  Direct
feedthrough (``FEEDTHROUGH = True``): forces are recomputed whenever an
input is set, and ``ModelStructure/Outputs`` lists exactly the inputs each
output depends on directly (:data:`.tire.DIRECT_DEPENDENCIES`).  Saved FMU
state: the variable values plus the internal state ``(q, omega, y_c, phi)``.
"""

from __future__ import annotations

from ..framework.slave import FmuInputError, TableSlave
from ..framework.variables import Var
from .tire import (DIRECT_DEPENDENCIES, INPUTS, OUTPUTS, PARAMETERS, SIDES, SPIN_MODES,
                   TireError, TireModel)

_CHOICES = {"spin_mode": SPIN_MODES}


def _parameter_vars():
    out = []
    for name, unit, start, lo, hi, excl, kind, doc in PARAMETERS:
        if name == "side":
            # An Integer, not the physics' String: FMI masters such as FMPy's
            # SSP master cannot set String parameters.
            out.append(Var(name, "parameter", unit,
                           "Which wheel: 1 = left, 2 = right (sets the sign of toe, camber and "
                           "couple terms, and which unbalance_mass_* applies)",
                           start=1, kind="Integer", min=1, max=len(SIDES)))
        elif kind == "String":
            out.append(Var(name, "parameter", unit, doc, start=start, kind="String",
                           choices=_CHOICES[name]))
        else:
            out.append(Var(name, "parameter", unit, doc, start=start, min=lo, max=hi,
                           exclusive_min=excl))
    return tuple(out)


VARIABLES = (
    tuple(Var(n, "input", u, d, min=0.0) if n == "speed" else Var(n, "input", u, d)
          for n, u, d in INPUTS)
    + tuple(Var(n, "output", u, d) for n, u, d in OUTPUTS)
    + _parameter_vars()
)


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
            self.model = TireModel({**params, "side": SIDES[params["side"] - 1]})
        except TireError as exc:
            raise FmuInputError(str(exc)) from None
        self.state = self.model.initial_state()

    def compute_outputs(self):
        self.values.update(self.model.outputs(self.state, self.values))

    def advance(self, t, h):
        self.state = tuple(self.model.step(self.state, self.values, h))

    def output_dependencies(self):
        return {name: list(DIRECT_DEPENDENCIES[name]) for name in self.outputs}
