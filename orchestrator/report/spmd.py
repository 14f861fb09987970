"""Presentation of a K&C (SPMD rig) result of
:func:`fmus.suspension.spmd.spmd_analysis`: the text table of ``shimmy
spmd``, one PNG per load case and the JSON text.  The physics module ships
inside the Suspension FMU; plotting and formatting live here.

Table rows are taken at fractions of each case's amplitude; values between
computed states are interpolated linearly in the load,
``y(x) = y_k + (y_{k+1} - y_k) (x - x_k) / (x_{k+1} - x_k)``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence

import numpy as np

from fmus.suspension.spmd import SIDES, TRAVEL_CASES, SpmdError, side_load

__all__ = ["COLUMNS", "RATE_COLUMNS", "rate_key", "format_table", "write_plots", "to_json"]

#: Curves shown for every case: (key, header, unit, decimals).
COLUMNS = (
    ("travel_mm", "travel", "mm", 1),
    ("toe_deg", "toe", "deg", 3),
    ("camber_deg", "camber", "deg", 3),
    ("caster_deg", "caster", "deg", 3),
    ("kpi_deg", "KPI", "deg", 3),
    ("scrub_mm", "scrub", "mm", 2),
    ("trail_mm", "trail", "mm", 2),
    ("track_change_mm", "track", "mm", 2),
)

#: Rate or compliance curve of a case -> (short header, short unit) of the
#: text table; shown with 3 decimals.
RATE_COLUMNS = {"wheel_rate_N_per_mm": ("rate", "N/mm"),
                "compliance_steer_deg_per_kN": ("steer", "deg/kN"),
                "compliance_steer_deg_per_100Nm": ("steer", "deg/hNm")}


def rate_key(entry: dict) -> str:
    """Key of the wheel-rate or compliance-steer curve of one case's result.

    Raises
    ------
    SpmdError
        The case has neither.
    """
    for k in entry["left"]:
        if k.startswith("wheel_rate") or k.startswith("compliance_steer"):
            return k
    raise SpmdError("result has no rate or compliance curve")


def format_table(result: dict, fractions: Sequence[float] = (-1.0, -0.5, 0.0, 0.5, 1.0)) -> str:
    """Text table of an :func:`~fmus.suspension.spmd.spmd_analysis` result.

    Rows at the given fractions of each case's amplitude (for the travel
    cases about -80, -40, 0, 40, 80 mm at the linear rate; the travel
    actually reached is printed), per side.

    Returns
    -------
    str
    """
    lines = [f"SPMD (K&C) analysis, {result['method']}, {result['increments']} "
             f"increments per half sweep, vehicle {result['vehicle']!r}",
             "sign: toe-in, camber top outward, track change outward positive; "
             "body fixed, rack locked"]
    for case, e in result["cases"].items():
        rk = rate_key(e)
        rate_hdr = RATE_COLUMNS[rk]
        lines += ["", f"{case}: {e['description']}, amplitude {e['amplitude']:.1f} "
                  f"{e['unit']}"]
        if case in result.get("linear_wheel_rate_N_per_mm", {}):
            lines[-1] += (f" (linear wheel rate {result['linear_wheel_rate_N_per_mm'][case]:.2f}"
                          " N/mm)")
        cols = [("load", e["input"], e["unit"], 1), *COLUMNS, (rk, *rate_hdr, 3)]
        lines.append("side  " + "".join(f"{c[1]:>8s}" for c in cols))
        lines.append("      " + "".join(f"{'[' + c[2] + ']':>8s}" for c in cols))
        load = np.asarray(e["load"])
        for side in SIDES:
            for fr in fractions:
                x = fr * e["amplitude"]
                vals = [np.interp(x, load, np.asarray(e[side][c[0]])) if c[0] != "load"
                        else side_load(case, side, x) for c in cols]
                # Roundoff-sized values would print as "-0.000".
                vals = [0.0 if abs(v) < 1e-9 else v for v in vals]
                lines.append(f"{side:6s}" + "".join(f"{v:8.{c[3]}f}" for c, v in zip(cols, vals)))
    return "\n".join(lines)


def _panels(case: str, entry: dict) -> list:
    """(key, title, unit) of the plot panels of one case."""
    if case in TRAVEL_CASES:
        return [c[:3] for c in COLUMNS[1:]] + [("wheel_rate_N_per_mm", "wheel rate", "N/mm")]
    tag = "kN" if entry["unit"] == "N" else "100Nm"
    unit = "deg/kN" if entry["unit"] == "N" else "deg/100 N m"
    return [c[:3] for c in COLUMNS] + [
        (f"compliance_steer_deg_per_{tag}", "compliance steer", unit),
        (f"compliance_camber_deg_per_{tag}", "compliance camber", unit)]


def write_plots(result: dict, directory: str | os.PathLike) -> list[str]:
    """One PNG per load case (``spmd_<case>.png``) with the curves of both
    sides, written atomically into ``directory`` (created if missing).

    Returns
    -------
    list of str
        Paths written.
    """
    # The object-oriented API with an explicit Agg canvas never touches
    # pyplot's global backend, so it is safe inside other programs.
    from matplotlib.figure import Figure

    from orchestrator.report.plots import save_figure

    os.makedirs(directory, exist_ok=True)
    written = []
    for case, e in result["cases"].items():
        travel = case in TRAVEL_CASES
        panels = _panels(case, e)
        ncol = (len(panels) + 1) // 2
        fig = Figure(figsize=(3.0 * ncol, 6.5))
        axes = fig.subplots(2, ncol).ravel()
        for ax, (key, title, unit) in zip(axes, panels):
            for side, style in (("left", "-"), ("right", "--")):
                x = e[side]["travel_mm"] if travel else e[side]["load"]
                ax.plot(x, e[side][key], style, label=side)
            ax.set_title(f"{title} [{unit}]", fontsize=10)
            ax.set_xlabel("wheel travel [mm]" if travel else f"{e['input']} [{e['unit']}]")
            ax.grid(True, alpha=0.3)
        axes[0].legend()
        fig.subplots_adjust(left=0.06, right=0.98, bottom=0.09, top=0.9, wspace=0.35,
                            hspace=0.4)
        fig.suptitle(f"SPMD {case.replace('_', ' ')}: {e['description']}", fontsize=11)
        path = os.path.join(directory, f"spmd_{case}.png")
        save_figure(fig, path)
        written.append(path)
    return written


def to_json(result: dict) -> str:
    """The result as JSON text (the curves of
    :func:`~fmus.suspension.spmd.spmd_analysis`)."""
    return json.dumps(result, indent=1, allow_nan=False)
