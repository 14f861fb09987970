"""Speed benchmark of the suspension model.

Not a test: run it as ``python benchmarks/bench_suspension.py``.  Each case
is timed as the median wall time of repeated runs (after one warm-up run);
the table goes to stdout and the figures to
``benchmarks/results/suspension.json`` (written atomically).

Cases
-----
modes
    ``build_suspension`` + ``Model.assemble`` + ``modal_analysis`` (damped,
    labelled), standing condition.  Target <= 50 ms.
spmd_100
    A 100-increment SPMD load path (:func:`fmus.suspension.spmd.
    solve_incremental`): parallel wheel travel from the design state to
    +80 mm on the ``spmd`` model, including the model build and the design
    pad wrench.  Target <= 1 s.
spmd_analysis_100
    For information: ``spmd_analysis`` of the parallel-travel case with
    ``n_increments=100`` (two half sweeps of 100 increments, -80..+80 mm,
    with the K&C metrics).  No target (informational).

Options: ``--repeat N`` (default 15 for modes, 5 for SPMD), ``--profile``
(cProfile of the modes case, top functions by cumulative time).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import platform
import pstats
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from fmus.framework.files import atomic_write_text
from fmus.suspension.mcpherson import build_suspension
from fmus.suspension.modal import modal_analysis
from fmus.suspension.multibody import PointLoad

RESULTS = Path(__file__).resolve().parent / "results" / "suspension.json"


def case_modes():
    sus = build_suspension(condition="standing")
    asm = sus.model.assemble()
    return modal_analysis(sus, asm=asm)


def _spmd():
    try:
        from fmus.suspension import spmd
    except ImportError:
        return None
    return spmd


def case_spmd_path(n=100, travel=0.080):
    spmd = _spmd()
    sus = spmd.spmd_model()
    wrench, _ = spmd.design_pad_wrench(sus)
    amplitude = spmd.linear_wheel_rate(sus, "parallel_travel") * travel

    def loads(alpha):
        out = []
        for side, (F0, M0) in wrench.items():
            F = np.array(F0, float)
            F[2] += alpha * amplitude
            out.append(PointLoad(sus.sides[side].contact_patch, F, np.array(M0, float)))
        return out

    return spmd.solve_incremental(sus, loads, n)


def case_spmd_analysis(n=100):
    return _spmd().spmd_analysis(n_increments=n, cases=("parallel_travel",))


def median_ms(fn, repeat):
    fn()  # warm-up (imports, caches)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times), 1e3 * min(times), 1e3 * max(times)


def write_json_atomic(path: Path, data):
    atomic_write_text(path, json.dumps(data, indent=2) + "\n")


def profile_modes(top=20):
    pr = cProfile.Profile()
    pr.enable()
    for _ in range(20):
        case_modes()
    pr.disable()
    s = io.StringIO()
    pstats.Stats(pr, stream=s).sort_stats("cumulative").print_stats(top)
    return s.getvalue()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=None, help="runs per case")
    ap.add_argument("--profile", action="store_true", help="cProfile the modes case")
    ap.add_argument("--output", type=Path, default=RESULTS, help="JSON result file")
    args = ap.parse_args(argv)

    cases = [("modes", "build + assemble + modal_analysis", case_modes, 50.0,
              args.repeat or 15)]
    if _spmd() is not None:
        cases.append(("spmd_100", "solve_incremental, 100 increments, 0..+80 mm",
                      case_spmd_path, 1000.0, args.repeat or 5))
        cases.append(("spmd_analysis_100", "spmd_analysis parallel travel, 2 x 100 incr.",
                      case_spmd_analysis, None, args.repeat or 5))
    else:
        print("fmus/suspension/spmd.py not found: SPMD cases skipped", file=sys.stderr)

    rows = []
    for key, desc, fn, target, repeat in cases:
        med, lo, hi = median_ms(fn, repeat)
        rows.append({"case": key, "description": desc, "median_ms": med, "min_ms": lo,
                     "max_ms": hi, "repeat": repeat, "target_ms": target,
                     "met": None if target is None else bool(med <= target)})

    w = max(len(r["case"]) for r in rows)
    print(f"{'case':<{w}}  {'median ms':>10}  {'target ms':>10}  met?   (min..max ms, runs)")
    for r in rows:
        tgt = "-" if r["target_ms"] is None else f"{r['target_ms']:.0f}"
        met = {True: "yes", False: "NO", None: "n/a"}[r["met"]]
        print(f"{r['case']:<{w}}  {r['median_ms']:>10.1f}  {tgt:>10}  {met:<5}  "
              f"({r['min_ms']:.1f}..{r['max_ms']:.1f}, {r['repeat']})")

    data = {"benchmark": "suspension", "unit": "ms",
            "time": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "machine": {"python": platform.python_version(), "numpy": np.__version__,
                        "platform": platform.platform(), "cpus": os.cpu_count()},
            "cases": rows}
    write_json_atomic(args.output, data)
    print(f"wrote {args.output}")
    if args.profile:
        print(profile_modes())
    return 0 if all(r["met"] is not False for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
