"""``shimmy runup``: the chassis-dynamometer run-up (seed paper section 4.1,
Figures 3-5) -- 40 -> 140 km/h at constant acceleration on the rollers with
unbalance masses on the left wheel, co-simulated, one task per mass."""

from __future__ import annotations

import argparse
import math
import os
import sys

from orchestrator.commands import (
    COMMAND_HELP,
    MAX_SPEED_KMH,
    CliError,
    add_json_option,
    add_vehicle_option,
    check_out_dir,
    check_steps,
    fmu_paths_arg,
    fmu_range,
    load_vehicle_arg,
    number,
    positive_int,
    print_json,
)
from orchestrator.shimmy.signals import DEFAULT_STEP
from orchestrator.studies.runup import (
    DEFAULT_ACCELERATION,
    DEFAULT_HOLD_S,
    DEFAULT_MASSES_G,
    DEFAULT_RESIDUAL_G,
    FS_OUT,
    NFFT,
    RECORDED,
    RunupError,
    effective_unbalance,
)

ERRORS = (RunupError,)
DEFAULT_OUT = os.path.join("out", "runup")


def _masses(text):
    try:
        vals = [float(x) for x in text.replace(" ", "").split(",") if x != ""]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of "
                                         "numbers") from None
    if not vals or any(not math.isfinite(v) or v < 0 for v in vals):
        raise argparse.ArgumentTypeError(f"{text!r}: allowed one or more finite masses "
                                         ">= 0 g, e.g. 0,20,40,60,80")
    return vals


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "runup", help=COMMAND_HELP["runup"],
        description="The seed paper's chassis-dynamometer experiment: flat road (rollers), "
                    "speed ramp 40 -> 140 km/h at constant acceleration after 2 s at 40 km/h, "
                    "static unbalance masses on the left wheel (plus a residual unbalance, "
                    "--residual-g), co-simulated through the FMUs, one task per mass "
                    "(dask). Steering-wheel rotational acceleration resampled to 160 Hz; "
                    f"spectrum with a {NFFT}-point FFT ({FS_OUT / NFFT:.4f} Hz), "
                    "speed-frequency contour with the wheel order (Figure 4), first-order "
                    "tracking per mass (Figure 5) and a table of peak speed, frequency and "
                    "amplitude. Exit status: 0 complete, 1 a run failed (the finished cases "
                    "written, into --out.incomplete-<time>-<pid> beside the previous "
                    "complete set), 2 a bad option.")
    add_vehicle_option(p)
    p.add_argument("--masses", type=_masses, default=list(DEFAULT_MASSES_G),
                   help="added unbalance masses [g], comma-separated (default 0,20,40,60,80); "
                        "each with the residual within the Tire FMU's unbalance range")
    p.add_argument("--acceleration", type=number("acceleration", 0.0, True, 20.0),
                   default=DEFAULT_ACCELERATION,
                   help=f"ramp acceleration [m/s2] (default {DEFAULT_ACCELERATION:g}: "
                        "40 -> 140 km/h in 37 s)")
    p.add_argument("--residual-g", type=number("residual", 0.0), default=DEFAULT_RESIDUAL_G,
                   help="residual static unbalance [g] on the same wheel, 90 deg from the "
                        f"added mass (default {DEFAULT_RESIDUAL_G:g}: workshop tolerance; 0: "
                        "the 0 g run is identically zero)")
    p.add_argument("--v-start", type=number("speed", 0.0, True, MAX_SPEED_KMH, "km/h"),
                   default=40.0, help=f"ramp start speed [km/h], <= {MAX_SPEED_KMH:g} "
                                      "(default 40)")
    p.add_argument("--v-end", type=number("speed", 0.0, True, MAX_SPEED_KMH, "km/h"),
                   default=140.0, help=f"ramp end speed [km/h], <= {MAX_SPEED_KMH:g} "
                                       "(default 140)")
    p.add_argument("--settle", type=number("time", 0.0, high=3600.0, unit="s"), default=2.0,
                   help="time at the start speed before the ramp [s], <= 3600 (default 2); "
                        "a run-up is at most 1e8 steps and 4 GB of records")
    p.add_argument("--step", type=number("step", 0.0, True, 0.01), default=DEFAULT_STEP,
                   help=f"communication step [s] (default {DEFAULT_STEP:g})")
    p.add_argument("--softening", type=number("softening", 0.0), default=None,
                   metavar="COEFF",
                   help="opt-in amplitude-dependent G-bush fore-aft stiffness k_eff = k0 / "
                        "(1 + COEFF a), a the wheel-centre fore-aft wheel-order amplitude "
                        "[mm] (equivalent linearization per run); COEFF in 1/mm")
    p.add_argument("--out", metavar="DIR", default=DEFAULT_OUT,
                   help=f"output folder (default {DEFAULT_OUT})")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="dask scheduler address of an existing cluster (default: a local "
                        "cluster, one worker per core)")
    p.add_argument("--serial", action="store_true", help="run the masses in this process")
    p.add_argument("--workers", metavar="N", type=positive_int, default=None,
                   help="worker processes of the local cluster (default: one per core)")
    p.add_argument("--fmu-dir", metavar="DIR", default=None,
                   help="use the pre-built FMUs in DIR instead of the cache")
    p.add_argument("--progress", action="store_true", help="progress bar on stderr")
    p.add_argument("--verbose", action="store_true",
                   help="show dask's own log messages (default: quiet)")
    p.add_argument("--no-plots", action="store_true", help="write no PNGs")
    add_json_option(p)
    p.set_defaults(func=run)


def check_args(args: argparse.Namespace, paths: dict | None = None) -> None:
    """Every setting of the study, before its first task: the ramp's steps
    and records, and (with ``paths``, model -> FMU) each mass with the
    residual against the Tire FMU's own unbalance range."""
    if args.v_end <= args.v_start:
        raise CliError(f"--v-end {args.v_end:g} must exceed --v-start {args.v_start:g}")
    if args.serial and args.scheduler:
        raise CliError("--serial and --scheduler exclude each other")
    check_out_dir(args.out)
    ramp_s = (args.v_end - args.v_start) / 3.6 / args.acceleration
    check_steps(args.settle + ramp_s + DEFAULT_HOLD_S, args.step, len(RECORDED) + 1,
                what=f"the run-up ({args.settle:g} s settling + {ramp_s:.4g} s ramp at "
                     f"--acceleration {args.acceleration:g})")
    if paths is None:
        return
    lo, hi = fmu_range(paths["Tire"], "unbalance_mass_left")
    for m in args.masses:
        m_eff, _ = effective_unbalance(m, args.residual_g)
        if not lo <= m_eff <= hi:
            with_residual = (f" (with --residual-g {args.residual_g:g}: {m_eff:.6g} g)"
                             if args.residual_g else "")
            raise CliError(f"--masses {m:g}{with_residual} is out of range: allowed "
                           f"{lo:g} .. {hi:g} g including the residual "
                           f"({os.path.basename(str(paths['Tire']))} unbalance_mass_left)")


def _table(cases):
    return [{"unbalance_g": c["unbalance_g"], "effective_unbalance_g": c["effective_unbalance_g"],
             "peak_speed_kmh": c["peak_speed_kmh"], "peak_frequency_hz": c["peak_frequency_hz"],
             "peak_amplitude": c["peak_amplitude"], "spectrum_peak_hz": c["spectrum_peak_hz"],
             "band_rms_rad_s2": c["band_rms_rad_s2"], "k_scale": c["k_scale"],
             "complete": c["complete"], "failure": c["failure"], "wall_s": c["wall_s"]}
            for c in cases]


def run(args: argparse.Namespace) -> int:
    """``shimmy runup``: check every setting, take the lock on ``--out``,
    run the study and publish its files as one result set
    (:class:`~orchestrator.cosim.resultset.ResultSet`: a study with a
    failed case goes beside the previous complete set, never over it).
    Returns the exit status."""
    from orchestrator.cosim.distributed import set_verbose
    from orchestrator.cosim.resultset import ResultSet, ResultSetError

    check_args(args)
    vehicle = load_vehicle_arg(args)
    try:
        with ResultSet(args.out) as rs:
            paths = fmu_paths_arg(args)
            check_args(args, paths)
            set_verbose(args.verbose)
            return _study_and_publish(args, vehicle, paths, rs)
    except ResultSetError as exc:
        raise CliError(str(exc)) from None


def _study_and_publish(args, vehicle, paths, rs) -> int:
    """Run the study, write its files into ``rs.dir``, publish them
    (complete when every case finished) and report; the exit status."""
    from orchestrator.studies.runup import runup_study

    scheduler = "serial" if args.serial else args.scheduler
    res = runup_study(paths, vehicle, args.masses, args.acceleration, args.step,
                      args.residual_g, args.softening, scheduler=scheduler,
                      progress=args.progress, workers=args.workers,
                      v_start_kmh=args.v_start, v_end_kmh=args.v_end, settle_s=args.settle)
    complete = all(c["complete"] for c in res["cases"])
    summary = _write_files(args, vehicle, res, rs, complete)
    where = rs.publish(complete)
    if args.json:
        print_json(summary)
    else:
        _print_summary(summary)
    if not complete:
        rows = summary["cases"]
        print("shimmy: run-up incomplete (finished cases written): " + "; ".join(
            f"{r['unbalance_g']:g} g failed: {' '.join(str(r['failure']).split())}"
            for r in rows if not r["complete"]) + f" (partial results in {where})",
            file=sys.stderr)
        return 1
    return 0


def _write_files(args, vehicle, res, rs, complete: bool) -> dict:
    """The plots, tracking.json, report.html and summary.json of the study
    written into ``rs.dir``; returns the summary, whose paths name the
    published folder."""
    import json

    from orchestrator.cosim.files import atomic_write_text, jsonable
    from orchestrator.report.contributions import contribution_table, contributions_png
    from orchestrator.report.html import Section, html_document, write_html
    from orchestrator.report.runup_plots import runup_pngs
    from orchestrator.report.sections import runup_blocks

    out = str(rs.dir)
    # plots and the HTML report of the cases that have a record; the
    # table and summary.json list every case, a failed one marked
    drawn = dict(res, cases=[c for c in res["cases"] if c.get("analysed", True)])
    pngs = {} if args.no_plots or not drawn["cases"] else runup_pngs(
        drawn, out, os.path.basename(args.vehicle) if args.vehicle else "shipped vehicle")
    summary = _summary(args, res, pngs)
    files = {}  # written under rs.dir: named by their published path at the end
    contrib = _peak_contributions(vehicle, summary["cases"])
    if contrib is not None:
        summary["modal_contributions"] = contribution_table(contrib)
        if not args.no_plots:
            files["contributions_png"] = contributions_png(
                [contrib], os.path.join(out, "contributions.png"),
                title="modal contributions at the run-up peak, left unbalance")
    files["tracking_json"] = atomic_write_text(
        os.path.join(out, "tracking.json"), json.dumps(jsonable(_tracking(res))) + "\n")
    # The study's own self-contained report (tables, embedded plots).
    files["report_html"] = write_html(
        os.path.join(out, "report.html"),
        html_document("shimmy-cosim run-up", [Section("Run-up", runup_blocks(drawn, pngs))],
                      subtitle=summary["vehicle"]))
    files["summary"] = os.path.join(out, "summary.json")
    summary["files"].update(files)
    summary["files"] = {k: rs.final_path(v, complete) for k, v in summary["files"].items()}
    atomic_write_text(files["summary"],
                      json.dumps(jsonable(summary), indent=2, allow_nan=False) + "\n")
    return summary


def _summary(args, res: dict, pngs: dict) -> dict:
    """summary.json without the files written after the plots: the table,
    settings, linearity and the paper check."""
    rows = _table(res["cases"])
    paper = {"finding": "peak in 13-18 Hz between 100 and 120 km/h",
             "reproduced": all(r["peak_speed_kmh"] is not None
                               and 100.0 <= r["peak_speed_kmh"] <= 120.0
                               and 13.0 <= r["peak_frequency_hz"] <= 18.0
                               for r in rows if r["peak_amplitude"])}
    return {"cases": rows, "settings": res["settings"], "linearity": res["linearity"],
            "paper": paper, "files": dict(pngs),
            "vehicle": args.vehicle or "shipped default"}


def _tracking(res: dict) -> dict:
    """tracking.json: the first-order tracking of every case."""
    return {"cases": [{"unbalance_g": c["unbalance_g"],
                       "speeds_kmh": c["tracking"]["speeds_kmh"],
                       "amplitude_rad_s2": c["tracking"]["amplitude"],
                       "x_amplitude_mm": c["tracking"].get("x_amplitude_mm")}
                      for c in res["cases"]]}


def _peak_contributions(vehicle, rows):
    """Modal contributions to the wheel-order steering-wheel acceleration
    at the peak speed of the first analysed case (the linear model: every
    mass peaks at the same speed), or None if no case has a peak."""
    from orchestrator.analysis.contributions import unbalance_contributions

    peaks = [r["peak_speed_kmh"] for r in rows if r["peak_speed_kmh"] is not None]
    return unbalance_contributions(vehicle, speed_kmh=peaks[0]) if peaks else None


def _print_summary(summary: dict) -> None:
    """The terminal summary: settings, one row per mass, the paper check, files."""
    s = summary["settings"]
    rows, paper = summary["cases"], summary["paper"]
    print(f"shimmy runup: {s['speeds_kmh'][0]:g} -> {s['speeds_kmh'][1]:g} km/h at "
          f"{s['acceleration_mps2']:g} m/s2, flat road, residual {s['residual_g']:g} g, "
          f"step {1e3 * s['step_s']:g} ms, {s['engine']}, {s['wall_s']:.1f} s wall")
    print(f"{'mass [g]':>9} {'peak [km/h]':>12} {'freq [Hz]':>10} {'amp [rad/s2]':>13} "
          f"{'13-18 Hz RMS':>13} {'k_scale':>8}")
    for r in rows:
        def fmt(x, f):
            return format(x, f) if x is not None else "-"
        print(f"{r['unbalance_g']:>9g} {fmt(r['peak_speed_kmh'], '12.1f')} "
              f"{fmt(r['peak_frequency_hz'], '10.2f')} {fmt(r['peak_amplitude'], '13.4g')} "
              f"{fmt(r['band_rms_rad_s2'], '13.4g')} {r['k_scale']:8.3f}")
    print(f"paper ({paper['finding']}): "
          f"{'reproduced' if paper['reproduced'] else 'NOT reproduced'}")
    c = summary.get("modal_contributions")
    if c:
        top = ", ".join(f"{m['label']} {m['phase']} {m['frequency_hz']:.1f} Hz "
                        f"{100 * m['share']:.1f} %" for m in c["modes"][:3])
        print(f"modal contributions at {c['speed_kmh']:.1f} km/h (wheel order "
              f"{c['frequency_hz']:.2f} Hz): {top}")
    for k, v in summary["files"].items():
        print(f"{k}: {v}")
