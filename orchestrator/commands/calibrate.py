"""``shimmy calibrate``: fit estimated stiffnesses to the paper's Table 1.

The shipped default data set is this command's output
(``shimmy calibrate --out fmus/suspension/default_vehicle.toml --force``).
"""

from __future__ import annotations

import os

from orchestrator.commands import (
    COMMAND_HELP,
    CliError,
    add_json_option,
    add_vehicle_option,
    load_vehicle_arg,
    print_json,
)

#: Exception types of this command reported as user errors (none of its own).
ERRORS = ()


def register(subparsers):
    p = subparsers.add_parser(
        "calibrate", help=COMMAND_HELP["calibrate"],
        description="Bounded least squares on the estimated tire contact, bushing and "
                    "top-mount stiffnesses so that the six standing modes of the seed "
                    "paper's Table 1 (hop, longitudinal, camber; in and out of phase) "
                    "match its theoretical column. Public hardpoints and masses are "
                    "not touched. Writes the calibrated data set to --out.")
    add_vehicle_option(p)
    add_json_option(p)
    p.add_argument("--out", metavar="FILE.toml", required=True,
                   help="where to write the calibrated data set")
    p.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    p.set_defaults(func=run)


def run(args):
    from fmus.suspension.calibrate import calibrate
    from fmus.suspension.vehicle import to_toml
    from orchestrator.cosim.files import atomic_write_text

    if os.path.exists(args.out) and not args.force:
        raise CliError(f"--out {args.out!r} exists: use --force to overwrite it")
    vehicle = load_vehicle_arg(args)
    best, report = calibrate(vehicle)
    header = ("shimmy-cosim vehicle data set (left side; the right side is mirrored y -> -y).\n"
              "Axes ISO 8855 (x forward, y left, z up), z from the wheel-centre height.\n"
              "Values marked 'calibrated' are the output of `shimmy calibrate` "
              "(fit to the seed paper's Table 1).")
    atomic_write_text(args.out, to_toml(best, header=header))
    if args.json:
        print_json(report)
        return 0
    print(f"{'parameter':34s} {'start':>12s} {'calibrated':>12s}")
    for name, (a, b) in report["parameters"].items():
        print(f"{name:34s} {a:12.4g} {b:12.4g}")
    print(f"\n{'mode':34s} {'model Hz':>9s} {'target Hz':>9s} {'dev %':>7s}")
    for name, m in report["modes"].items():
        print(f"{name:34s} {m['model_hz']:9.3f} {m['target_hz']:9.2f} {100 * m['deviation']:+7.2f}")
    print(f"\nwrote {args.out}")
    return 0
