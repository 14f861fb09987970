"""``shimmy report``: one self-contained HTML document with every analysis of a
vehicle (K&C, modes, transfer paths, stability, run-up, Taguchi) to hand
to colleagues."""

from __future__ import annotations

import argparse
import os
import sys
import textwrap
import time
import traceback
from collections.abc import Callable, Collection

from orchestrator.commands import (
    COMMAND_HELP,
    CliError,
    add_json_option,
    add_vehicle_option,
    load_vehicle_arg,
    print_json,
)

DEFAULT_OUT = os.path.join("out", "report")
FILENAME = "report.html"

#: key, title, required, builder name in orchestrator.report.sections,
#: distributed (takes scheduler/progress).
SECTIONS = (
    ("vehicle", "Vehicle", True, "vehicle_section", False),
    ("kc", "K&C (SPMD rig)", True, "kc_section", False),
    ("modes", "Modes", True, "modes_section", False),
    ("transfer", "Transfer paths", True, "transfer_section", False),
    ("stability", "Stability map", True, "stability_section", True),
    ("runup", "Run-up", False, "runup_section", True),
    ("taguchi", "Taguchi L27", False, "taguchi_section", True),
)
KEYS = tuple(s[0] for s in SECTIONS)


def _errors():
    from orchestrator.cosim.distributed import DistributedError
    return (DistributedError,)


ERRORS = _errors()


def register(subparsers: argparse._SubParsersAction) -> None:
    from orchestrator.cosim.distributed import add_scheduler_options

    p = subparsers.add_parser(
        "report", help=COMMAND_HELP["report"],
        description=textwrap.fill(
                    "Run every analysis of the vehicle and gather the tables and plots in "
                    "one self-contained HTML file (inline CSS, PNGs embedded, no external "
                    "resource) to hand to colleagues: vehicle summary, K&C (SPMD), modes, "
                    "transfer paths, stability map, run-up and Taguchi L27. Required "
                    "sections: vehicle, K&C, modes, transfer paths, stability; run-up and "
                    "Taguchi are optional (their studies co-simulate through the FMUs). "
                    "A section that cannot run shows a 'not available: reason' note "
                    "instead; the report is always written. Exit status 0, or 1 if a "
                    "required section failed (with --strict: if any section failed or is "
                    "not available).", 79),
        epilog="examples:\n"
               "  shimmy report                         full report in out/report/report.html\n"
               "  shimmy report --quick --serial        coarse settings, no cluster (a first "
               "look)\n"
               "  shimmy report --scheduler tcp://10.0.0.5:8786 --vehicle my_car.toml",
        formatter_class=lambda prog: argparse.RawDescriptionHelpFormatter(
            prog, max_help_position=30))
    add_vehicle_option(p)
    p.add_argument("--out", metavar="DIR", default=DEFAULT_OUT,
                   help=f"folder of {FILENAME} (default: {DEFAULT_OUT})")
    p.add_argument("--quick", action="store_true",
                   help="coarse settings: fewer SPMD increments, frequencies, speeds and "
                        "mode figures; run-up with 0 and 40 g and a fast sweep; Taguchi "
                        "without confirmation co-simulation (for tests and a first look, "
                        "not for conclusions)")
    p.add_argument("--skip", metavar="SECTION", action="append", choices=KEYS, default=[],
                   help=f"leave a section out (repeatable): {', '.join(KEYS)}")
    p.add_argument("--strict", action="store_true",
                   help="every section is required: exit 1 if any failed or is not "
                        "available")
    add_json_option(p)
    add_scheduler_options(p, what="study tasks (stability speeds, run-up cases, "
                                  "Taguchi runs)")
    p.set_defaults(func=run)


class _Scheduler:
    """The study tasks' scheduler: serial, an address, or a local cluster
    started at first use and closed at the end."""

    def __init__(self, args):
        from orchestrator.cosim.distributed import scheduler_from_args

        self.value = scheduler_from_args(args)
        self.workers = getattr(args, "workers", None)
        self.client = None

    def describe(self):
        if self.value == "serial":
            return "serial (in-process)"
        if self.value:
            return f"dask cluster at {self.value}"
        n = self.workers or os.cpu_count() or 1
        return f"local dask cluster, {n} worker process(es)"

    def get(self):
        if self.value is not None:
            return self.value
        if self.client is None:
            from orchestrator.cosim.distributed import local_client

            self.client = local_client(self.workers)
        return self.client

    def close(self):
        if self.client is not None:
            from orchestrator.cosim.distributed import close_local

            close_local(self.client)
            self.client = None


def _say(msg):
    print(f"shimmy report: {msg}", file=sys.stderr, flush=True)


def build_report(vehicle: dict, source: str, png_dir: str, quick: bool = False,
                 skip: Collection[str] = (), scheduler: _Scheduler | None = None,
                 progress: bool = True, log: Callable[[str], None] = _say) -> tuple:
    """Run the sections; returns ``(sections, records)`` where records are
    dicts ``key, title, required, status, reason, seconds``."""
    from orchestrator.report import sections as rs
    from orchestrator.report.html import Raw, unavailable

    sections, records = [], []
    n = len(SECTIONS)
    for k, (key, title, required, builder, distributed) in enumerate(SECTIONS, start=1):
        t0 = time.perf_counter()
        reason = ""
        if key in skip:
            sec = unavailable(title, "left out with --skip")
            reason = "left out with --skip"
        else:
            log(f"[{k}/{n}] {title} ...")
            func = getattr(rs, builder)
            try:
                if key == "vehicle":
                    sec = func(vehicle, source)
                elif distributed:
                    kw = {"scheduler": scheduler.get() if scheduler else "serial",
                          "progress": progress}
                    if key in ("runup", "taguchi"):
                        kw["log"] = log
                    sec = func(vehicle, png_dir, quick=quick, **kw)
                else:
                    sec = func(vehicle, png_dir, quick=quick)
                sec.title = title
            except Exception as exc:  # noqa: BLE001 - the report goes on without it
                reason = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
                sec = unavailable(title, f"the analysis failed: {reason}", failed=True)
                tb = traceback.format_exc()
                import html

                sec.blocks.append(Raw("<details><summary>traceback</summary><pre>"
                                      f"{html.escape(tb)}</pre></details>"))
                log(f"{title} failed: {reason}")
        dt = time.perf_counter() - t0
        if sec.status == "ok":
            log(f"[{k}/{n}] {title} done in {dt:.1f} s")
        elif key not in skip:
            log(f"[{k}/{n}] {title}: {'FAILED' if sec.status == 'failed' else 'not available'}"
                f" ({reason})")
        sections.append(sec)
        records.append({"key": key, "title": title, "required": required,
                        "status": sec.status, "reason": reason, "seconds": dt})
    return sections, records


def run(args: argparse.Namespace) -> int:
    """``shimmy report``: run the sections, write report.html and print
    the section table; exit status 1 when a required section failed (with
    ``--strict``: any section not ok)."""
    from orchestrator.cosim.resultset import ResultSet, ResultSetError

    vehicle = load_vehicle_arg(args)
    sched = _Scheduler(args)  # bad --scheduler/--workers: a user error, before any work
    try:
        # The lock on --out before any work; the report is always published
        # as the complete set: a failed section is a note in the document.
        with ResultSet(args.out, marker=FILENAME) as rs:
            path, records = _write_report(args, vehicle, sched, rs)
            rs.publish(True)
    except ResultSetError as exc:
        raise CliError(str(exc)) from None
    finally:
        sched.close()

    failed_required = [r for r in records if r["required"] and r["status"] == "failed"]
    if args.strict:
        failed_required = [r for r in records if r["status"] != "ok"]
    status = 1 if failed_required else 0
    if args.json:
        print_json({"report": path, "quick": args.quick, "scheduler": sched.describe(),
                    "sections": records, "status": status})
    else:
        for r in records:
            mark = {"ok": "ok", "unavailable": "not available", "failed": "FAILED"}[r["status"]]
            extra = f": {r['reason']}" if r["reason"] else ""
            print(f"{r['title']:<16} {mark}{extra}")
        print(f"wrote {path}")
    if failed_required:
        _say("required section(s) failed: " + ", ".join(r["title"] for r in failed_required))
    return status


def _write_report(args: argparse.Namespace, vehicle: dict, sched: _Scheduler, rs) -> tuple:
    """Run the sections and write report.html into ``rs.dir``:
    ``(its published path, the section records)``."""
    import tempfile

    from orchestrator.report.html import write_html

    source = args.vehicle or "shipped default"
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="shimmy-report-") as png_dir:
        sections, records = build_report(
            vehicle, source, png_dir, quick=args.quick, skip=set(args.skip),
            scheduler=sched, progress=getattr(args, "progress", True))
        doc = _document(vehicle, source, args.quick, sched, sections, records,
                        time.perf_counter() - t0)
        path = write_html(os.path.join(rs.dir, FILENAME), doc)
    return rs.final_path(path), records


def _document(vehicle: dict, source: str, quick: bool, sched: _Scheduler, sections: list,
              records: list, total: float) -> str:
    """The HTML document: the summary table of the sections (``records``),
    then the sections; ``total`` the compute time [s]."""
    from orchestrator.report.html import Note, Section, Table, html_document

    try:
        from importlib.metadata import version
        ver = version("shimmy-cosim")
    except Exception:  # noqa: BLE001
        ver = "unknown"
    meta = [("vehicle", vehicle["vehicle"]["name"]), ("data set", source),
            ("settings", "QUICK (coarse, for a first look)" if quick else "full"),
            ("study tasks", sched.describe()),
            ("shimmy-cosim", ver), ("compute time", f"{total:.1f} s")]
    intro = []
    if quick:
        intro.append(Note("Generated with --quick: coarse settings (fewer "
                          "increments, frequencies and speeds; a fast run-up sweep; "
                          "no Taguchi confirmation). Not for engineering "
                          "conclusions.", "warning"))
    summary = Table(["section", "status", "required", "time [s]", "note"],
                    [[r["title"], {"ok": "ok", "unavailable": "not available",
                                   "failed": "FAILED"}[r["status"]],
                      "yes" if r["required"] else "no", r["seconds"], r["reason"]]
                     for r in records],
                    formats=[None, None, None, ".1f", None],
                    flags=[r["status"] == "failed" for r in records])
    return html_document(
        f"Steering shimmy report: {vehicle['vehicle']['name']}",
        [Section("Summary", intro + [summary])] + sections,
        subtitle="McPherson front suspension, FMI 2.0 co-simulation kit shimmy-cosim",
        meta=meta)
