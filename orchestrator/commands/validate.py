"""``shimmy validate FILE.ssp|FILE.ssd``: check a system against its FMUs'
model descriptions without running it."""

from __future__ import annotations

import math

from orchestrator.commands import add_json_option, load_vehicle_arg, print_json
from orchestrator.cosim.ssp import SspError

ERRORS = (SspError,)


def register(subparsers):
    p = subparsers.add_parser(
        "validate", help="check an .ssp/.ssd system without running it",
        description="Check a system against the modelDescription of each FMU: unknown "
                    "variables (in connections, connectors and parameter bindings), "
                    "causality and type mismatches, inputs that are neither connected "
                    "nor have a start value, duplicate connections, missing FMUs. Each "
                    "problem names the element and the connector. Exit status: 0 valid, "
                    "1 problems found, 2 the file cannot be read. With --vehicle, also "
                    "report every vehicle parameter whose value in the system (its "
                    "binding, else the FMU's start value) differs from that data set.")
    p.add_argument("file", metavar="FILE", help="an .ssp archive or an .ssd file")
    p.add_argument("--vehicle", metavar="FILE.toml", default=None,
                   help="also check the vehicle parameters against this data set "
                        "(default: no such check)")
    add_json_option(p)
    p.set_defaults(func=run)


def run(args):
    from orchestrator.cosim.ssp import read_document, validate_system

    doc = read_document(args.file)
    problems = validate_system(doc.system, doc.connectors, doc.binding_types)
    if args.vehicle:
        problems += vehicle_problems(doc.system, load_vehicle_arg(args), args.vehicle)
    s = doc.system
    if args.json:
        print_json({"file": args.file, "valid": not problems, "problems": problems,
                    "components": [c.name for c in s.components],
                    "connections": len(s.connections),
                    "experiment": {"start": s.experiment.start, "stop": s.experiment.stop,
                                   "step": s.experiment.step}})
    elif problems:
        for p in problems:
            print(p)
        print(f"{args.file}: {len(problems)} problem{'s' if len(problems) != 1 else ''}")
    else:
        print(f"{args.file}: valid ({len(s.components)} components, {len(s.connections)} "
              f"connections, {sum(len(c.parameters) for c in s.components)} parameter "
              f"bindings; {s.experiment.start:g}-{s.experiment.stop:g} s at "
              f"{s.experiment.step:g} s)")
    return 1 if problems else 0


def vehicle_problems(system, vehicle, label):
    """Vehicle parameters of ``system`` whose value (binding, else the FMU's
    start value) differs from the data set ``vehicle``."""
    from orchestrator.cosim.ssp import SspError, model_variables
    from orchestrator.shimmy.parameters import vehicle_parameters

    problems = []
    for c in system.components:
        try:
            table = model_variables(c.source)
        except SspError:
            continue  # reported by validate_system
        for name, want in vehicle_parameters(vehicle, table.values()).items():
            bound = name in c.parameters
            have = c.parameters[name] if bound else table[name].start
            try:
                same = math.isclose(float(have), want, rel_tol=1e-12, abs_tol=0.0)
            except (TypeError, ValueError):
                same = False
            if not same:
                what = "bound to" if bound else "not bound; the FMU's start value is"
                problems.append(f"parameter binding {c.name}.{name}: {what} {have!r}, the "
                                f"vehicle data set {label} says {want!r}")
    return problems
