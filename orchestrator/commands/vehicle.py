"""``shimmy vehicle dump|check``: start from and validate a vehicle data set."""

from __future__ import annotations

import os

from orchestrator.commands import (
    COMMAND_HELP,
    CliError,
    add_json_option,
    add_vehicle_option,
    print_json,
)

#: Exception types of this command reported as user errors (none of its own).
ERRORS = ()


def register(subparsers):
    p = subparsers.add_parser(
        "vehicle", help=COMMAND_HELP["vehicle"],
        description="Write the default vehicle data set to start from, or validate one. "
                    "Every value carries its unit and source in a comment; the right "
                    "side is mirrored from the left (y -> -y).")
    p.set_defaults(func=None, _parser=p)
    sub = p.add_subparsers(title="actions", dest="action", metavar="ACTION")

    d = sub.add_parser(
        "dump", help="write the default data set to FILE.toml",
        description="Write the shipped default data set (verbatim, with its unit and "
                    "source comments) to FILE.toml so you can edit it. With --vehicle, "
                    "copy that file instead after validating it.")
    d.add_argument("file", metavar="FILE.toml", help="file to write")
    d.add_argument("--force", action="store_true", help="overwrite FILE.toml if it exists")
    add_vehicle_option(d)
    d.set_defaults(func=run_dump)

    c = sub.add_parser(
        "check", help="validate FILE.toml and print a summary",
        description="Validate a vehicle data set (keys, types, ranges, coincident "
                    "points) and build the 48-coordinate McPherson model from it in "
                    "the standing and rolling conditions; print masses and the "
                    "coordinate count.")
    c.add_argument("file", metavar="FILE.toml", nargs="?", default=None,
                   help="file to check (default: --vehicle, else the shipped data set)")
    add_vehicle_option(c)
    add_json_option(c)
    c.set_defaults(func=run_check)


def run_dump(args):
    from fmus.suspension.vehicle import default_vehicle_path, load_vehicle
    from orchestrator.cosim.files import atomic_write_text

    if os.path.isdir(args.file):
        raise CliError(f"{args.file!r} is a directory: give a file name such as my_car.toml")
    if os.path.exists(args.file) and not args.force:
        raise CliError(f"{args.file!r} exists: use --force to overwrite it")
    parent = os.path.dirname(os.path.abspath(args.file))
    if not os.path.isdir(parent):
        raise CliError(f"{args.file!r}: directory {parent!r} does not exist")
    src = args.vehicle or default_vehicle_path()
    load_vehicle(src)  # never hand out a file that does not load
    with open(src, encoding="utf-8") as fh:
        text = fh.read()
    atomic_write_text(args.file, text)
    print(f"wrote {args.file} (from {'the shipped default' if args.vehicle is None else src}); "
          f"edit it and use it with --vehicle {args.file}")


def summary(vehicle, path):
    """Dictionary summary of a validated data set and its model."""
    import numpy as np

    from fmus.suspension.mcpherson import build_suspension, design_residual, total_mass

    sus = build_suspension(vehicle, "standing")
    mdl = sus.model
    asm = mdl.assemble()
    m = asm.Phi_q.shape[0]
    rank = int(np.linalg.matrix_rank(asm.Phi_q))
    build_suspension(vehicle, "rolling")  # must build too
    bodies = [{"name": b.name, "mass_kg": float(b.mass),
               "principal_inertia_kgm2": np.linalg.eigvalsh(b.inertia).tolist()}
              for b in mdl.bodies]
    return {
        "file": path,
        "name": vehicle["vehicle"]["name"],
        "bodies": bodies,
        "moving_mass_kg": float(sum(b.mass for b in mdl.bodies)),
        "knuckle_assembly_mass_kg": float(total_mass(vehicle)),
        "coordinates": mdl.n,
        "constraints": m,
        "independent": mdl.n - rank,
        "joints": [j.name for j in mdl.joints],
        "elements": [e.name for e in mdl.elements],
        "conditions_checked": ["standing", "rolling"],
        "design_static_residual": design_residual(sus),
    }


def run_check(args):
    from fmus.suspension.vehicle import default_vehicle_path, load_vehicle

    path = args.file or args.vehicle or default_vehicle_path()
    s = summary(load_vehicle(path), path)
    if args.json:
        print_json({"ok": True, **s})
        return
    print(f"{path}: OK")
    print(f"  {s['name']}")
    print(f"  {'body':<18}{'mass [kg]':>10}   principal inertia [kg m^2]")
    for b in s["bodies"]:
        J = ", ".join(f"{x:.4g}" for x in b["principal_inertia_kgm2"])
        print(f"  {b['name']:<18}{b['mass_kg']:>10.3f}   {J}")
    print(f"  moving mass {s['moving_mass_kg']:.2f} kg "
          f"(knuckle assembly per side {s['knuckle_assembly_mass_kg']:.2f} kg)")
    print(f"  {s['coordinates']} coordinates, {s['constraints']} constraints, "
          f"{s['independent']} independent")
    print(f"  {len(s['joints'])} joints, {len(s['elements'])} elastic elements; "
          "builds in the standing and rolling conditions")
    r = s["design_static_residual"]
    unit = "N" if r["coordinate"] in ("x", "y", "z") else "N m"
    print(f"  static residual at the design position (standing): {r['value']:.1f} {unit} "
          f"on {r['body']} {r['coordinate']} (the design position is not an equilibrium)")
