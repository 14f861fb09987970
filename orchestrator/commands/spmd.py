"""``shimmy spmd``: quasi-static K&C (SPMD rig) analysis of the McPherson
model, the paper's piecewise-linear incremental solution (Eq. 5-7) or the
exact Newton-Raphson equilibrium (Eq. 1-3)."""

from __future__ import annotations

import os

from orchestrator.commands import (
    COMMAND_HELP,
    CliError,
    add_json_option,
    add_vehicle_option,
    load_vehicle_arg,
    number,
    positive_int,
    print_json,
)

DEFAULT_OUT = os.path.join("out", "spmd")

#: Largest load amplitudes accepted (option -> (limit, unit)): the rig model
#: is linear elasto-kinematics solved in small increments (Eq. 5-7); beyond
#: about 2.5 wheel loads of force the bushings leave their linear range and
#: the small-rotation updates no longer hold.
LIMITS = {"travel_mm": (150.0, "mm"), "fx": (20000.0, "N"), "fy": (20000.0, "N"),
          "mz": (2000.0, "N m")}

#: Largest toe or camber change [deg] of a result still inside the
#: small-rotation validity of the incremental solution; a larger one is
#: refused, not printed.
MAX_ANGLE_DEG = 10.0


def _errors():
    from fmus.suspension.spmd import SpmdError
    return (SpmdError,)


#: Raised by the analysis for a case that cannot be solved: a user error.
ERRORS = _errors()


def register(subparsers):
    from fmus.suspension.spmd import LOAD_CASES

    p = subparsers.add_parser(
        "spmd", help=COMMAND_HELP["spmd"],
        description="Quasi-static K&C analysis on the SPMD rig model (vehicle body fixed, "
                    "rack locked): parallel and opposite wheel travel by a vertical pad "
                    "force (about +-80 mm), longitudinal and lateral force and aligning "
                    "torque at the contact patches (wheel held by the tire's vertical "
                    "stiffness). Prints a table, --json gives the curves, and writes one "
                    "PNG per load case.")
    add_vehicle_option(p)
    add_json_option(p)
    p.add_argument("--out", metavar="DIR", default=DEFAULT_OUT,
                   help=f"folder for the PNG plots (default: {DEFAULT_OUT})")
    p.add_argument("--no-plots", action="store_true", help="do not write PNG plots")
    p.add_argument("--increments", metavar="N", type=positive_int, default=50,
                   help="load increments per half sweep (default 50); with --method "
                        "exact: continuation steps")
    p.add_argument("--method", choices=("incremental", "exact"), default="incremental",
                   help="incremental: the paper's piecewise-linear solution, Eq. 5-7 "
                        "(default); exact: Newton-Raphson on Eq. 1-3 with finite "
                        "rotations (slower, the reference)")
    p.add_argument("--case", action="append", choices=tuple(LOAD_CASES), default=None,
                   help="load case to run (repeatable; default: all)")
    p.add_argument("--travel-mm", metavar="MM", type=_amplitude("travel_mm"), default=80.0,
                   help="nominal wheel travel of the travel cases at the linear wheel "
                        "rate [mm], > 0 and <= 150 (default 80)")
    p.add_argument("--fx", metavar="N", type=_amplitude("fx"), default=2000.0,
                   help="longitudinal force amplitude [N], > 0 and <= 20000 (default 2000)")
    p.add_argument("--fy", metavar="N", type=_amplitude("fy"), default=2000.0,
                   help="lateral force amplitude [N], > 0 and <= 20000 (default 2000)")
    p.add_argument("--mz", metavar="NM", type=_amplitude("mz"), default=100.0,
                   help="aligning torque amplitude [N m], > 0 and <= 2000 (default 100); "
                        f"a result with a toe or camber change beyond {MAX_ANGLE_DEG:g} deg "
                        "is refused (outside the small-increment validity)")
    p.set_defaults(func=run)


def _amplitude(name):
    limit, unit = LIMITS[name]
    return number(name, 0.0, True, limit, unit)


def check_validity(result: dict) -> None:
    """Refuse a result outside the small-increment validity: a toe or camber
    change beyond :data:`MAX_ANGLE_DEG` on either side (:class:`CliError`
    naming the load case)."""
    import math

    for case, entry in result["cases"].items():
        for side in ("left", "right"):
            for key in ("toe_deg", "camber_deg"):
                values = entry[side][key]
                worst = max((abs(v) for v in values), default=0.0)
                if not math.isfinite(worst) or worst > MAX_ANGLE_DEG:
                    raise CliError(f"spmd {case}: {side} {key[:-4]} reaches {worst:.3g} deg, "
                                   f"beyond the {MAX_ANGLE_DEG:g} deg validity of the "
                                   "small-increment solution: reduce the load amplitude")


def run(args):
    """Run the analysis; returns the exit status (0)."""
    from fmus.suspension import spmd
    from orchestrator.report.spmd import format_table, write_plots

    vehicle = load_vehicle_arg(args)
    cases = tuple(dict.fromkeys(args.case)) if args.case else tuple(spmd.LOAD_CASES)
    result = spmd.spmd_analysis(vehicle, n_increments=args.increments,
                                travel=args.travel_mm / 1e3, fx=args.fx, fy=args.fy,
                                mz=args.mz, cases=cases, method=args.method)
    check_validity(result)
    pngs = [] if args.no_plots else write_plots(result, args.out)
    if args.json:
        print_json({**result, "png": pngs})
        return 0
    print(format_table(result))
    if pngs:
        print()
        print(f"plots: {', '.join(pngs)}")
    return 0
