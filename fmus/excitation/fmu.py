"""Excitation FMU: a broadband force (random-phase multisine, see
:mod:`.excitation`) for the tires' ``Fx_ext`` inputs, to identify transfer
paths by co-simulation.  Outputs are the signal at the current
communication point; no inputs.  This slave maps variables only.
"""

from __future__ import annotations

from ..framework.slave import FmuInputError, TableSlave
from ..framework.variables import Var
from .excitation import PATTERNS, ExcitationError, Multisine

VARIABLES = (
    Var("F_left", "output", "N", "Force for the left tire's Fx_ext"),
    Var("F_right", "output", "N", "Force for the right tire's Fx_ext"),
    Var("pattern", "parameter", "1", "left, right, in_phase or anti_phase", start="anti_phase",
        kind="String", choices=tuple(PATTERNS)),
    Var("rms", "parameter", "N", "RMS of the signal", start=100.0, min=0.0),
    Var("f_min", "parameter", "Hz", "Lowest line", start=1.0, min=0.0, exclusive_min=True),
    Var("f_max", "parameter", "Hz", "Highest line", start=60.0, min=0.0, exclusive_min=True),
    Var("period", "parameter", "s", "Period of the multisine (line spacing 1/period)",
        start=4.096, min=0.0, exclusive_min=True),
    Var("seed", "parameter", "1", "Phase seed", start=1, kind="Integer", min=0),
)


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
