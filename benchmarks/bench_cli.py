"""Command-line speed and memory: what a user waits for and what a long run
holds (not a test).

Measures, as medians of ``--repeat`` whole-process runs on a warm FMU cache
(the FMUs are built once before timing):

* ``shimmy --help`` wall time (target <= 0.3 s);
* ``shimmy run --stop-time 1`` wall time, plots included (target <= 2.0 s),
  with the run's own breakdown from ``summary.json`` (``timing_s``);
* the peak RSS of ``shimmy run --stop-time 10`` and ``--stop-time 120``
  (``resource.getrusage(RUSAGE_CHILDREN)`` of each child; memory must not
  grow with the run length).

``python benchmarks/bench_cli.py [--repeat N] [--skip-long]`` prints a table
and writes ``benchmarks/results/cli.json`` atomically.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fmus.framework.files import atomic_write_text  # noqa: E402

SHIMMY = [sys.executable, "-m", "orchestrator.cli"]


def _timed(args, env):
    t0 = time.perf_counter()
    p = subprocess.run(SHIMMY + args, capture_output=True, text=True, env=env, cwd=ROOT)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"shimmy {' '.join(args)} failed: {p.stderr.strip()[-300:]}")
    return wall, p


def _peak_rss_mb(args, env):
    """Peak RSS [MB] of one child running shimmy ``args``."""
    code = ("import resource, subprocess, sys\n"
            f"subprocess.run({SHIMMY + args!r}, check=True, capture_output=True)\n"
            "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024)\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       cwd=ROOT)
    if p.returncode != 0:
        raise SystemExit(f"shimmy {' '.join(args)} failed: {p.stderr.strip()[-300:]}")
    return float(p.stdout.strip())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--skip-long", action="store_true", help="no 120 s run")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "cli.json"))
    args = ap.parse_args()
    env = dict(os.environ, MPLBACKEND="Agg")
    with tempfile.TemporaryDirectory() as tmp:
        _timed(["build-fmus", "--out", f"{tmp}/fmus"], env)  # warm caches, pyc files
        helps = [_timed(["--help"], env)[0] for _ in range(args.repeat)]
        runs, breakdown = [], []
        for _ in range(args.repeat):
            wall, p = _timed(["run", "--stop-time", "1", "--fmu-dir", f"{tmp}/fmus",
                              "--out", f"{tmp}/run", "--json"], env)
            runs.append(wall)
            breakdown.append(json.loads(p.stdout)["timing_s"])
        rss = {}
        for stop in (("10",) if args.skip_long else ("10", "120")):
            rss[stop] = _peak_rss_mb(["run", "--stop-time", stop, "--fmu-dir", f"{tmp}/fmus",
                                      "--out", f"{tmp}/long{stop}"], env)
    med = {k: statistics.median(b[k] for b in breakdown if k in b)
           for k in ("setup_s", "stepping_s", "plotting_s", "writing_s")}
    rows = [("shimmy --help [s]", statistics.median(helps), "<= 0.3"),
            ("shimmy run --stop-time 1 [s]", statistics.median(runs), "<= 2.0")]
    rows += [(f"  of which {k[:-2]} [s]", v, "") for k, v in med.items()]
    rows += [(f"peak RSS, run --stop-time {k} [MB]", v, "flat") for k, v in rss.items()]
    print(f"{'figure':<40} {'median':>10}  target")
    for name, value, target in rows:
        print(f"{name:<40} {value:>10.3f}  {target}")
    atomic_write_text(args.out, json.dumps({"repeat": args.repeat, "help_s": helps,
                                            "run_1s_s": runs, "breakdown_median_s": med,
                                            "peak_rss_mb": rss}, indent=2) + "\n")
    print(f"written {args.out}")


if __name__ == "__main__":
    main()
