"""``shimmy modes``: natural frequencies, damping ratios, labels and mode
shape plots of the McPherson model (seed paper Eq. 9-15, Table 1)."""

from __future__ import annotations

import os

from orchestrator.analysis.modes import ModesError, check_passive, compute
from orchestrator.commands import (
    COMMAND_HELP,
    add_json_option,
    add_vehicle_option,
    load_vehicle_arg,
    nonnegative_int,
    print_json,
)

CONDITIONS = ("standing", "rolling")
DEFAULT_OUT = os.path.join("out", "modes")

#: A modal result impossible on the passive suspension (negative damping,
#: non-finite frequency) is a user error: the data set is ill-conditioned.
ERRORS = (ModesError,)


def register(subparsers):
    p = subparsers.add_parser(
        "modes", help=COMMAND_HELP["modes"],
        description="Modal analysis of the 48-coordinate McPherson model by coordinate "
                    "partitioning (Eq. 9-15): natural frequency [Hz], damping ratio "
                    "[-] of the damped mode, label (wheel_hop, wheel_longitudinal, "
                    "wheel_camber, steer, subframe_*, ...) and phase (in_phase, "
                    "out_of_phase, left, right, none). Writes one PNG stick figure per "
                    "mode (undeformed grey, deformed coloured) like the paper's "
                    "Figures 8 and 9. A mode with negative damping or a non-finite "
                    "frequency (impossible on this passive system: an ill-conditioned data "
                    "set) is refused with exit status 2.")
    add_vehicle_option(p)
    p.add_argument("--condition", choices=CONDITIONS, default="standing",
                   help="standing: body fixed, tires on the ground through contact "
                        "springs, as in the paper's modal test (default); rolling: no "
                        "tire contact springs (the tire FMU supplies those forces)")
    add_json_option(p)
    p.add_argument("--out", metavar="DIR", default=DEFAULT_OUT,
                   help=f"folder for the mode-shape PNGs (default: {DEFAULT_OUT})")
    p.add_argument("--count", metavar="N", type=nonnegative_int, default=12,
                   help="write PNGs of the first N modes (default 12; 0: no plots)")
    p.add_argument("--no-plots", dest="count", action="store_const", const=0,
                   help="write no PNGs (same as --count 0)")
    p.set_defaults(func=run)


def run(args):
    vehicle = load_vehicle_arg(args)
    sus, res = compute(vehicle, args.condition)
    check_passive(res.modes,
                  f"--vehicle {args.vehicle}" if args.vehicle else "the shipped data set")
    pngs = {}
    count = min(args.count, len(res.modes))
    if count:
        from orchestrator.report.plots import mode_shape_png

        for i, m in enumerate(res.modes[:count], start=1):
            path = os.path.join(args.out, f"mode_{i:02d}.png")
            pngs[i] = mode_shape_png(sus, m, path, number=i, condition=args.condition,
                                     vehicle_name=vehicle["vehicle"]["name"])
    if args.json:
        modes = []
        for i, m in enumerate(res.modes, start=1):
            d = {"mode": i, **m.as_dict(), "png": pngs.get(i)}
            modes.append(d)
        print_json({"vehicle": args.vehicle or "default", "condition": args.condition,
                    "coordinates": sus.model.n, "independent": res.D.shape[1],
                    "modes": modes})
        return
    src = args.vehicle or "shipped default"
    print(f"{vehicle['vehicle']['name']} ({src})")
    print(f"condition: {args.condition}; {sus.model.n} coordinates, "
          f"{res.D.shape[1]} independent -> {len(res.modes)} modes")
    print()
    print(f"{'mode':>4}  {'freq [Hz]':>9}  {'damping':>7}  {'label':<20}  phase")
    for i, m in enumerate(res.modes, start=1):
        print(f"{i:>4}  {m.frequency_hz:>9.2f}  {m.damping_ratio:>7.3f}  {m.label:<20}  {m.phase}")
    if count:
        print()
        print(f"mode shapes of modes 1-{count}: {os.path.join(args.out, 'mode_NN.png')}")
