"""``shimmy stability``: eigenvalues of the assembled linear system against
speed, frequency and damping ratio of each labelled mode, and a flag on any
negative damping (self-excited shimmy)."""

from __future__ import annotations

import math
import os

from orchestrator.commands import (
    COMMAND_HELP,
    MAX_SPEED_KMH,
    CliError,
    add_json_option,
    add_vehicle_option,
    check_out_dir,
    load_vehicle_arg,
    print_json,
)

DEFAULT_OUT = os.path.join("out", "stability")


def _errors():
    from orchestrator.analysis.stability import StabilityError
    from orchestrator.cosim.distributed import DistributedError, TaskError
    return (StabilityError, DistributedError, TaskError)


ERRORS = _errors()


def register(subparsers):
    p = subparsers.add_parser(
        "stability", help=COMMAND_HELP["stability"],
        description="Eigenvalues of the assembled linear system (rolling suspension, "
                    "linearized tires, steering column) at each speed: natural frequency "
                    "[Hz] and damping ratio [-] of each mode, tracked over speed by MAC and "
                    "labelled (steer, wheel_hop, wheel_longitudinal, wheel_camber, "
                    "tire_relaxation, wheel_spin, steering_column, ...). A negative "
                    "damping ratio is a self-excited mode (shimmy): flagged with its "
                    "speed range and the onset speed. Writes a PNG of frequency and "
                    "damping against speed.")
    add_vehicle_option(p)
    p.add_argument("--speeds", metavar="V", nargs="+", default=None,
                   help="speeds [km/h], > 0 and <= %g: values and/or ranges START:STOP:STEP "
                        "(inclusive), e.g. --speeds 10:200:5 (the default) or "
                        "--speeds 20 60 120" % MAX_SPEED_KMH)
    p.add_argument("--fmax", metavar="HZ", type=float, default=60.0,
                   help="modes above this natural frequency are left out of the text "
                        "table and the PNG (default 60 Hz; --json lists all)")
    add_json_option(p)
    p.add_argument("--out", metavar="DIR", default=DEFAULT_OUT,
                   help=f"folder for the PNG (default: {DEFAULT_OUT})")
    p.add_argument("--no-plots", action="store_true", help="do not write the PNG")
    from orchestrator.cosim.distributed import add_scheduler_options
    add_scheduler_options(p, "speeds")
    p.set_defaults(func=run)


def parse_speeds(items):
    """``["10:200:5", "250"]`` -> sorted list of speeds [km/h]."""
    from orchestrator.analysis.stability import DEFAULT_SPEEDS_KMH

    if not items:
        return list(DEFAULT_SPEEDS_KMH)
    out = []
    for item in items:
        parts = str(item).split(":")
        try:
            nums = [float(x) for x in parts]
        except ValueError:
            raise CliError(f"--speeds {item!r}: allowed numbers > 0 km/h or "
                           "START:STOP:STEP") from None
        for x in nums:
            if not (math.isfinite(x) and x > 0):
                raise CliError(f"--speeds {item!r}: allowed finite speeds > 0 km/h")
        if any(x > MAX_SPEED_KMH for x in nums[:2]):  # speeds, not the STEP
            raise CliError(f"--speeds {item!r}: allowed speeds > 0 and <= "
                           f"{MAX_SPEED_KMH:g} km/h")
        if len(nums) == 1:
            out.append(nums[0])
        elif len(nums) == 3 and nums[1] >= nums[0]:
            a, b, h = nums
            n = int(math.floor((b - a) / h + 1e-9))
            if n > 2000:
                raise CliError(f"--speeds {item!r}: at most 2001 speeds per range")
            out += [a + i * h for i in range(n + 1)]
        else:
            raise CliError(f"--speeds {item!r}: a range is START:STOP:STEP with "
                           "STOP >= START and STEP > 0")
    return sorted(set(out))


def run(args):
    from orchestrator.analysis import stability

    speeds = parse_speeds(args.speeds)
    if not (args.fmax == args.fmax and args.fmax > 0):
        raise CliError(f"--fmax {args.fmax!r}: allowed a frequency > 0 Hz")
    from orchestrator.cosim.distributed import scheduler_from_args, scheduler_session

    check_out_dir(args.out)
    scheduler_from_args(args)  # its option errors before any work
    vehicle = load_vehicle_arg(args)
    # One eigenanalysis task per speed: a local dask cluster by default
    # (--serial for in-process, --workers N), the same result either way.
    with scheduler_session(args) as scheduler:
        res = stability.stability_map(vehicle, speeds, scheduler=scheduler,
                                      progress=args.progress)
    pngs = []
    if not args.no_plots:
        pngs.append(stability.stability_png(res, os.path.join(args.out, "stability.png"),
                                            fmax_hz=min(args.fmax, 1e4),
                                            vehicle_name=vehicle["vehicle"]["name"]))
    if args.json:
        print_json({"vehicle": args.vehicle or "default", "speeds_kmh": res["speeds_kmh"],
                    "modes": stability.mode_table(res), "unstable": res["unstable"],
                    "stable_above_kmh": res["stable_above_kmh"], "png": pngs})
        return 0
    v = res["speeds_kmh"]
    print(f"{vehicle['vehicle']['name']} ({args.vehicle or 'shipped default'}), "
          f"{len(v)} speeds {v[0]:g}-{v[-1]:g} km/h, {len(res['tracks'])} modes")
    print()
    print(f"{'mode':<8} {'label':<20} {'phase':<13} {'freq [Hz]':>15}  {'damping [-]':>15}")
    import numpy as np

    for t in res["tracks"]:
        f, z = t["frequency_hz"], t["damping_ratio"]
        if np.nanmin(f) > args.fmax:
            continue
        flag = "  UNSTABLE" if t["unstable"] else ""
        print(f"{t['id']:<8} {t['label']:<20} {t['phase']:<13} "
              f"{np.nanmin(f):>6.2f} - {np.nanmax(f):<6.2f}  "
              f"{np.nanmin(z):>6.3f} - {np.nanmax(z):<6.3f}{flag}")
    print()
    if not res["unstable"]:
        print("no negative damping on this speed grid: stable at every speed")
    for u in res["unstable"]:
        lo, hi = u["speed_range_kmh"]
        onset = (f"; damping crosses zero at {u['onset_kmh']:.1f} km/h"
                 if u["onset_kmh"] is not None else "; still unstable at the highest speed")
        print(f"SELF-EXCITED: {u['mode']} {u['label']} ({u['phase']}) at "
              f"{u['frequency_hz'][0]:.2f}-{u['frequency_hz'][1]:.2f} Hz, negative damping "
              f"(min {u['min_damping_ratio']:.3f}) from {lo:g} to {hi:g} km/h{onset}")
    for p in pngs:
        print(f"wrote {p}")
    return 0
