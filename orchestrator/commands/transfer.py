"""``shimmy transfer``: frequency response from the wheel longitudinal
force to the steering torque and along the transmission path (knuckle
fore-aft, lower-arm yaw, tie-rod forces, rack force), with the steering
torque split into left and right tie-rod contributions."""

from __future__ import annotations

import math
import os

from orchestrator.commands import (
    COMMAND_HELP,
    MAX_SPEED_KMH,
    CliError,
    add_json_option,
    add_vehicle_option,
    load_vehicle_arg,
    positive_int,
    print_json,
)
from orchestrator.shimmy.signals import ACCEL, BAND_HZ, TORQUE

DEFAULT_OUT = os.path.join("out", "transfer")

#: Most frequencies of one response (each a complex solve of the assembled
#: system): 1e5 points is a 0.5 mHz grid over 50 Hz and a few hundred MB.
MAX_POINTS = 100_000

#: Highest frequency [Hz]: the linear model's modes end in the kHz range.
MAX_FREQUENCY_HZ = 1e4


def _errors():
    from orchestrator.analysis.contributions import ContributionError
    from orchestrator.analysis.transfer import TransferError
    return (TransferError, ContributionError)


ERRORS = _errors()


def register(subparsers):
    p = subparsers.add_parser(
        "transfer", help=COMMAND_HELP["transfer"],
        description="Frequency response of the assembled linear system (rolling "
                    "suspension, linearized tires, steering column; python-control) from "
                    "an external longitudinal force at the wheel centre to the steering "
                    "(torsion-bar) torque, for the inputs left, right, in_phase (equal "
                    "forces) and anti_phase (left +F, right -F); also the path variables "
                    "(knuckle fore-aft motion, lower-arm yaw, tie-rod forces, rack force) "
                    "and the split of the steering torque into left and right tie-rod "
                    "contributions. Prints the peak (frequency, magnitude, phase) of each "
                    "path and writes a Bode PNG.")
    add_vehicle_option(p)
    p.add_argument("--speed-kmh", metavar="V", type=float, default=120.0,
                   help=f"vehicle speed [km/h], > 0 and <= {MAX_SPEED_KMH:g} (default 120)")
    p.add_argument("--fmin", metavar="HZ", type=float, default=1.0,
                   help="lowest frequency [Hz], >= 0 (default 1)")
    p.add_argument("--fmax", metavar="HZ", type=float, default=50.0,
                   help=f"highest frequency [Hz], > fmin and <= {MAX_FREQUENCY_HZ:g} "
                        "(default 50)")
    p.add_argument("--points", metavar="N", type=positive_int, default=2000,
                   help=f"number of frequencies, linearly spaced, <= {MAX_POINTS} "
                        "(default 2000)")
    p.add_argument("--band", metavar="HZ", type=float, nargs=2, default=list(BAND_HZ),
                   help="band [Hz] of the modal contributions (default "
                        f"{BAND_HZ[0]:g} {BAND_HZ[1]:g}: the shimmy band)")
    add_json_option(p)
    p.add_argument("--out", metavar="DIR", default=DEFAULT_OUT,
                   help=f"folder for the PNGs (default: {DEFAULT_OUT})")
    p.add_argument("--no-plots", action="store_true", help="do not write PNGs")
    p.set_defaults(func=run)


def check_args(args):
    v = args.speed_kmh
    if not (math.isfinite(v) and 0 < v <= MAX_SPEED_KMH):
        raise CliError(f"--speed-kmh {v!r}: allowed a finite speed > 0 and <= "
                       f"{MAX_SPEED_KMH:g} km/h")
    if args.points > MAX_POINTS:
        raise CliError(f"--points {args.points}: allowed 1 .. {MAX_POINTS}")
    if not (math.isfinite(args.fmin) and args.fmin >= 0):
        raise CliError(f"--fmin {args.fmin!r}: allowed a finite frequency >= 0 Hz")
    if not (math.isfinite(args.fmax) and args.fmin < args.fmax <= MAX_FREQUENCY_HZ):
        raise CliError(f"--fmax {args.fmax!r}: allowed a finite frequency > --fmin "
                       f"({args.fmin!r} Hz) and <= {MAX_FREQUENCY_HZ:g} Hz")
    lo, hi = args.band
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi <= MAX_FREQUENCY_HZ):
        raise CliError(f"--band {lo!r} {hi!r}: allowed 0 <= low < high <= "
                       f"{MAX_FREQUENCY_HZ:g} Hz")


def run(args):
    import numpy as np

    from orchestrator.analysis import transfer
    from orchestrator.analysis.contributions import modal_contributions
    from orchestrator.report.contributions import (
        contribution_table,
        contributions_png,
        format_contributions,
    )

    check_args(args)
    vehicle = load_vehicle_arg(args)
    f = np.linspace(args.fmin, args.fmax, args.points)
    res = transfer.transfer_paths(vehicle, args.speed_kmh, f)
    contrib = [modal_contributions(vehicle, args.speed_kmh, output=o, band_hz=tuple(args.band))
               for o in (TORQUE, ACCEL)]
    pngs = []
    if not args.no_plots:
        name = vehicle["vehicle"]["name"]
        pngs.append(transfer.bode_png(res, os.path.join(args.out, "transfer_bode.png"),
                                      vehicle_name=name))
        pngs.append(transfer.paths_png(res, os.path.join(args.out, "transfer_paths.png"),
                                       vehicle_name=name))
        pngs.append(contributions_png(contrib, os.path.join(args.out, "contributions.png"),
                                      title="modal contributions, left wheel Fx"))
    if args.json:
        print_json({"vehicle": args.vehicle or "default", "speed_kmh": args.speed_kmh,
                    "frequency_range_hz": [args.fmin, args.fmax], "points": args.points,
                    "split_residual": res["split_residual"], "paths": res["peaks"],
                    "modal_contributions": [contribution_table(c) for c in contrib],
                    "png": pngs})
        return 0
    print(f"{vehicle['vehicle']['name']} ({args.vehicle or 'shipped default'}), "
          f"{args.speed_kmh:g} km/h, {args.fmin:g}-{args.fmax:g} Hz ({args.points} points)")
    print("input force: external Fx at the wheel centre (left, right, in_phase = both, "
          "anti_phase = left +F / right -F)")
    print()
    print(f"{'input':<10}  {'output':<40}  {'peak [Hz]':>9}  {'|H|':>10}  {'phase':>7}  unit")
    for r in res["peaks"]:
        edge = "  (band edge)" if r["at_band_edge"] else ""
        print(f"{r['input']:<10}  {r['output']:<40}  {r['peak_frequency_hz']:>9.2f}  "
              f"{r['peak_magnitude']:>10.4g}  {r['peak_phase_deg']:>7.1f}  {r['unit']}{edge}")
    print()
    print(f"tie-rod split: |T_left + T_right - T| <= {res['split_residual']:.1e} of the "
          "largest part")
    for c in contrib:
        print()
        print("\n".join(format_contributions(c)))
    for p in pngs:
        print(f"wrote {p}")
    return 0
