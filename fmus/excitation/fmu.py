"""Excitation FMU: a broadband force (random-phase multisine, see
:mod:`.excitation`) for the tires' ``Fx_ext`` inputs, to identify transfer
paths by co-simulation.  Outputs are the signal at the current
communication point; no inputs.  This slave maps variables only.
"""

from __future__ import annotations

from ..framework.slave import FmuInputError, TableSlave
from .excitation import PATTERNS, ExcitationError, Multisine
from .interface import VARIABLES


class Excitation(TableSlave):
    """Broadband multisine force source."""

    VARIABLES = VARIABLES
    DESCRIPTION = "Broadband force excitation (random-phase multisine) of shimmy-cosim"
    state_arrays = ("t",)

    def setup_experiment(self, start_time, stop_time, tolerance):
        self.t = float(start_time)

    def setup(self, params):
        try:
            self.sig = Multisine(params["rms"], params["f_min"], params["f_max"],
                                 params["period"], params["seed"])
        except ExcitationError as exc:
            raise FmuInputError(str(exc)) from None
        self.w = PATTERNS[params["pattern"]]
        if not hasattr(self, "t"):
            self.t = 0.0

    def compute_outputs(self):
        f = float(self.sig(self.t))
        self.values["F_left"] = self.w[0] * f
        self.values["F_right"] = self.w[1] * f

    def advance(self, t, h):
        self.t = t + h  # from the master's t_n + h, never a running sum
