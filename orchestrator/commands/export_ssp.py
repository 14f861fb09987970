"""``shimmy export-ssp OUT.ssp``: the shipped shimmy system as a
self-contained SSP 1.0 archive (FMUs under ``resources/``) that libcosim's
``CosimExecution.from_ssp_file`` runs unchanged."""

from __future__ import annotations

import argparse
import math
import os

from orchestrator.commands import (
    COMMAND_HELP,
    CliError,
    add_json_option,
    add_vehicle_option,
    fmu_paths_arg,
    load_vehicle_arg,
    print_json,
)
from orchestrator.cosim.ssp import SspError
from orchestrator.shimmy.signals import DEFAULT_STEP

ERRORS = (SspError,)

MODELS = ("Suspension", "Tire", "Road", "Steering")


def _float_type(name, minimum, exclusive=False):
    def parse(text):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        ok = math.isfinite(value) and (value > minimum if exclusive else value >= minimum)
        if not ok:
            rel = ">" if exclusive else ">="
            raise argparse.ArgumentTypeError(
                f"{text} is out of range: allowed a finite {name} {rel} {minimum:g}")
        return value
    parse.__name__ = "number"
    return parse


def _road_class(text):
    from fmus.road.road import ROAD_CLASSES

    if text not in ROAD_CLASSES:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not an ISO 8608 class: allowed {', '.join(ROAD_CLASSES)}")
    return text


def add_case_options(p):
    """The case options shared with ``shimmy run`` (defaults: the main job)."""
    p.add_argument("--speed-kmh", type=_float_type("speed", 0.0), default=120.0, metavar="V",
                   help="constant vehicle speed [km/h], >= 0 (default 120)")
    p.add_argument("--road-class", type=_road_class, default="D", metavar="C",
                   help="ISO 8608 road class A-H or 'none' (flat) (default D)")
    p.add_argument("--unbalance-g", type=_float_type("unbalance", 0.0), default=40.0,
                   metavar="G", help="static unbalance on the left wheel [g], >= 0 "
                                     "(default 40)")
    p.add_argument("--stop-time", type=_float_type("stop time", 0.0, exclusive=True),
                   default=10.0, metavar="T", help="stop time [s], > 0 (default 10)")
    p.add_argument("--step", type=_float_type("step", 0.0, exclusive=True), default=DEFAULT_STEP,
                   metavar="H", help=f"communication step [s], > 0 (default {DEFAULT_STEP:g})")


def register(subparsers):
    p = subparsers.add_parser(
        "export-ssp", help=COMMAND_HELP["export-ssp"],
        description="Write the shipped system (instances suspension, tire_left, "
                    "tire_right, road, steering; every connection; parameter bindings "
                    "from the vehicle data set and the case) as an SSP 1.0 archive with "
                    "the FMUs under resources/. libcosim runs it unchanged "
                    "(CosimExecution.from_ssp_file); `shimmy validate` checks it. FMUs "
                    "are built on first use and cached, keyed by their source.")
    p.add_argument("out", metavar="OUT.ssp", help="file to write")
    add_case_options(p)
    p.add_argument("--fmu-dir", metavar="DIR", default=None,
                   help="take Suspension.fmu, Tire.fmu, Road.fmu and Steering.fmu from DIR "
                        "instead of the build cache")
    p.add_argument("--force", action="store_true", help="overwrite OUT.ssp if it exists")
    add_vehicle_option(p)
    add_json_option(p)
    p.set_defaults(func=run)


def run(args):
    from orchestrator.cosim.ssp import validate_system, write_ssp
    from orchestrator.cosim.system import Experiment
    from orchestrator.shimmy.system import case_parameters, shimmy_system

    out = args.out
    if not out.lower().endswith(".ssp"):
        raise CliError(f"{out!r}: the file name must end in .ssp (libcosim recognises an "
                       f"SSP archive by its extension)")
    if os.path.isdir(out):
        raise CliError(f"{out!r} is a directory")
    if os.path.exists(out) and not args.force:
        raise CliError(f"{out!r} exists: use --force to overwrite it")
    parent = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(parent):
        raise CliError(f"{out!r}: directory {parent!r} does not exist")
    vehicle = load_vehicle_arg(args)
    case = case_parameters(speed_kmh=args.speed_kmh, road_class=args.road_class,
                           unbalance_g=args.unbalance_g)
    system = shimmy_system({m: str(p) for m, p in fmu_paths_arg(args, quiet=args.json).items()}, vehicle, case,
                           Experiment(0.0, args.stop_time, args.step))
    problems = validate_system(system)
    if problems:  # never hand out a system that does not validate
        raise CliError(f"the system does not validate ({len(problems)} problems), first: "
                       f"{problems[0]}")
    write_ssp(system, out)
    info = {"file": out, "components": [c.name for c in system.components],
            "connections": len(system.connections),
            "parameters": sum(len(c.parameters) for c in system.components),
            "experiment": {"start": system.experiment.start, "stop": system.experiment.stop,
                           "step": system.experiment.step}}
    if args.json:
        print_json(info)
    else:
        print(f"wrote {out}: {len(system.components)} components, {info['connections']} "
              f"connections, {info['parameters']} parameter bindings, "
              f"{args.stop_time:g} s at {args.step:g} s; check it with `shimmy validate "
              f"{out}`")
    return 0
