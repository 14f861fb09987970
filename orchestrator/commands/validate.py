"""``shimmy validate FILE.ssp|FILE.ssd``: check a system against its FMUs'
model descriptions without running it."""

from __future__ import annotations

import math
import shutil
import tempfile
import zipfile

from orchestrator.commands import (
    COMMAND_HELP,
    CliError,
    add_json_option,
    load_vehicle_arg,
    print_json,
    user_path,
)
from orchestrator.cosim.ssp import SspError

ERRORS = (SspError,)

#: Most bytes an .ssp may unpack to (its FMUs included): a validation
#: unpacks it into a temporary folder, removed afterwards.
MAX_EXTRACT_BYTES = 2 * 10 ** 9


def register(subparsers):
    p = subparsers.add_parser(
        "validate", help=COMMAND_HELP["validate"],
        description="Check a system against the modelDescription of each FMU: unknown "
                    "variables (in connections, connectors and parameter bindings), "
                    "causality and type mismatches, inputs that are neither connected "
                    "nor have a start value, duplicate connections, missing FMUs. Each "
                    "problem names the element and the connector; algebraic loops "
                    "(direct feedthrough cycles, self-loops included) are listed. An .ssp "
                    "is unpacked (at most 2 GB) into a temporary folder, removed after. "
                    "Exit status: 0 valid, "
                    "1 problems found, 2 the file cannot be read. With --vehicle, also "
                    "report every vehicle parameter whose value in the system (its "
                    "binding, else the FMU's start value) differs from that data set.")
    p.add_argument("file", metavar="FILE", help="an .ssp archive or an .ssd file")
    p.add_argument("--vehicle", metavar="FILE.toml", default=None,
                   help="also check the vehicle parameters against this data set "
                        "(default: no such check)")
    add_json_option(p)
    p.set_defaults(func=run)


def _check_archive(path):
    """Refuse an .ssp that would unpack to more than
    :data:`MAX_EXTRACT_BYTES` (before unpacking anything)."""
    if not zipfile.is_zipfile(path):
        return  # an .ssd, or not an archive: read_document says which
    with zipfile.ZipFile(path) as z:
        total = sum(i.file_size for i in z.infolist())
    if total > MAX_EXTRACT_BYTES:
        raise CliError(f"{path}: unpacks to {total / 1e9:.3g} GB: allowed at most "
                       f"{MAX_EXTRACT_BYTES / 1e9:g} GB")


def algebraic_loops(system) -> list[str]:
    """Members of the algebraic loops of ``system`` (the master's plan,
    :func:`orchestrator.cosim.plan.build_plan`); empty when there are none
    or when the system cannot be planned (its problems are reported)."""
    from orchestrator.cosim.master import MasterError
    from orchestrator.cosim.model_description import (
        ModelDescriptionError,
        read_model_description,
    )
    from orchestrator.cosim.plan import build_plan

    try:
        mds = {c.name: read_model_description(c.source) for c in system.components}
        return list(build_plan(system, mds).loops)
    except (MasterError, ModelDescriptionError):
        return []


def run(args):
    from orchestrator.cosim.ssp import read_document, validate_system

    _check_archive(args.file)
    tmp = tempfile.mkdtemp(prefix="shimmy-validate-")
    try:
        try:
            doc = read_document(args.file, extract_dir=tmp)
        except SspError as exc:
            raise SspError(user_path(exc, tmp, args.file)) from None
        problems = validate_system(doc.system, doc.connectors, doc.binding_types)
        if args.vehicle:
            problems += vehicle_problems(doc.system, load_vehicle_arg(args), args.vehicle)
        loops = algebraic_loops(doc.system) if not problems else []
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    s = doc.system
    if args.json:
        print_json({"file": args.file, "valid": not problems, "problems": problems,
                    "components": [c.name for c in s.components],
                    "connections": len(s.connections), "algebraic_loops": loops,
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
        if loops:
            print(f"algebraic loop (direct feedthrough) through: {', '.join(loops)}")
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
