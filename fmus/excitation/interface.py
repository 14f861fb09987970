"""Variable declarations of the Excitation FMU (no pythonfmu here): the two
force outputs and the multisine parameters (not vehicle data).
"""

from __future__ import annotations

from ..framework.variables import Var, check_table
from .excitation import PATTERNS

__all__ = ["VARIABLES"]

VARIABLES = check_table((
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
))
