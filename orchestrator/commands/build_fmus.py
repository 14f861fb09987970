"""``shimmy build-fmus``: build the FMUs (Suspension, Tire, Road, Steering,
Excitation) with pythonfmu, completed modelDescription and native loader."""

from __future__ import annotations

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
        "build-fmus", help=COMMAND_HELP["build-fmus"],
        description="Build the FMI 2.0 co-simulation FMUs into --out (with --vehicle, its "
                    "values become the parameters' start values). Each FMU ships its "
                    "own copy of the physics under a package name unique to it and to its "
                    "content, a GUID that is a hash of that content, a completed "
                    "modelDescription (units, dependencies, initial unknowns) and a "
                    "native loader so that hosts without Python in the process can load "
                    "it (Linux x86_64 only: no Windows binary). Needs a C compiler (cc) "
                    "on this machine.")
    p.add_argument("--out", metavar="DIR", default="out/fmus", help="output folder (default out/fmus)")
    p.add_argument("--only", metavar="MODEL", nargs="+", default=None,
                   help="build only these (Suspension, Tire, Road, Steering, Excitation)")
    p.add_argument("--no-native-loader", action="store_true",
                   help="keep pythonfmu's plain binary (works only inside Python hosts)")
    add_vehicle_option(p)
    add_json_option(p)
    p.set_defaults(func=run)


def run(args):
    from fmus.framework.build import SPECS, BuildError, build_fmu
    from orchestrator.shimmy.parameters import vehicle_parameters

    models = args.only or list(SPECS)
    for m in models:
        if m not in SPECS:
            raise CliError(f"--only {m!r}: allowed {', '.join(SPECS)}")
    # The vehicle's values become the parameters' start values.
    vehicle = load_vehicle_arg(args) if args.vehicle else None
    built = []
    for m in models:
        starts = (vehicle_parameters(vehicle, SPECS[m].slave_class().VARIABLES)
                  if vehicle is not None else None)
        try:
            built.append(str(build_fmu(m, args.out, native_loader=not args.no_native_loader,
                                       start_values=starts)))
        except BuildError as exc:
            raise CliError(f"{exc} (built so far: {', '.join(built) or 'none'})") from None
        if not args.json:
            print(f"built {built[-1]}")
    if args.json:
        print_json({"fmus": built})
    return 0
