"""Accuracy of the co-simulation master against the monolithic reference.

Not a test (it takes several minutes): run it as
``python benchmarks/accuracy_table.py``.  For the shipped system at constant
120 km/h, ISO 8608 class D, 40 g static unbalance on the left wheel (seed 1):

* error table: for each algorithm (jacobi, gauss-seidel) x extrapolation
  (none, linear, quadratic) and step (2, 1, 0.5, 0.25 ms), the relative RMS
  error ``rms(cosim - mono) / rms(mono)`` over ``--stop-time`` (default
  10 s) of ``steering.steering_torque`` and ``suspension.x_left`` against
  :func:`orchestrator.analysis.monolithic.simulate` on the same grid; unstable runs
  are marked; the convergence order is the least-squares slope of
  ``log(error)`` against ``log(step)`` over the stable steps (torque);
* largest stable step of each scheme: the longest step of
  ``--stability-steps`` whose ``--stability-time`` run (default 2 s) stays
  bounded (``max |torque|`` below 10x the monolithic one);
* evaluation point: the gauss-seidel + linear error at 1 ms for the
  Suspension/Tire held inputs evaluated at 0, 0.5 and 1 of the step;
* input derivatives: gauss-seidel + linear/quadratic at 1 ms with the
  Steering's column inputs held (``input_derivatives=False``: column_angle
  at the step start, column_rate at mid-step) instead of interpolated.

The table goes to stdout, the figures to ``benchmarks/results/accuracy.json``
(written atomically).  ``--fmu-dir DIR`` uses pre-built FMUs (default: the
FMU cache, built on first use).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from orchestrator.analysis import monolithic  # noqa: E402
from orchestrator.cosim.files import atomic_write_text  # noqa: E402
from orchestrator.cosim.master import ALGORITHMS, EXTRAPOLATIONS, Master, Result  # noqa: E402
from orchestrator.cosim.system import Experiment  # noqa: E402
from orchestrator.shimmy.system import case_parameters, shimmy_system  # noqa: E402

OUTPUTS = ["steering.steering_torque", "suspension.x_left"]
STEPS = [2e-3, 1e-3, 5e-4, 2.5e-4]


def rel_rms(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b ** 2)))


def fmu_paths(fmu_dir: str | None) -> dict:
    from orchestrator.cosim.fmu_cache import fmu_paths as paths

    return paths(fmu_dir)


def cosim(paths: dict, case: dict, T: float, h: float, alg: str, ext: str,
          evaluation_point: dict | None = None,
          input_derivatives: bool = True) -> tuple[Result, float]:
    sysm = shimmy_system(paths, None, case, Experiment(0.0, T, h))
    t0 = time.perf_counter()
    res = Master(sysm, algorithm=alg, extrapolation=ext, outputs=OUTPUTS,
                 evaluation_point=evaluation_point, input_derivatives=input_derivatives).run()
    return res, time.perf_counter() - t0


def bounded(res: Result, ref: dict) -> bool:
    if not res.complete:
        return False
    y, r = res[OUTPUTS[0]], ref[OUTPUTS[0]]
    return bool(np.all(np.isfinite(y)) and np.max(np.abs(y)) < 10 * np.max(np.abs(r)))


def order(steps: list[float], errors: list[float | None]) -> float | None:
    pts = [(math.log(h), math.log(e)) for h, e in zip(steps, errors)
           if e is not None and e < 0.5]
    if len(pts) < 2:
        return None
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def main(argv: list[str] | None = None) -> None:
    """Run the study, print the tables and write the JSON (module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--stop-time", type=float, default=10.0)
    ap.add_argument("--stability-time", type=float, default=2.0)
    ap.add_argument("--stability-steps", type=str, default="0.25,0.5,0.75,1,1.5,2,3,4,5",
                    help="candidate steps [ms], comma separated")
    ap.add_argument("--fmu-dir", default=None)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "accuracy.json"))
    args = ap.parse_args(argv)
    paths = fmu_paths(args.fmu_dir)
    case = case_parameters(120.0, "D", 40.0, 1)
    T = args.stop_time
    refs = {h: monolithic.simulate(None, case, stop_time=T, step=h, outputs=OUTPUTS)[1]
            for h in STEPS}
    table = error_table(paths, case, T, refs)
    cand = sorted(float(x) * 1e-3 for x in args.stability_steps.split(","))
    Ts = args.stability_time
    stable = largest_stable_steps(paths, case, cand, Ts)
    evals = evaluation_point_errors(paths, case, T, refs[1e-3])
    print()
    print("largest stable step [ms] (of %s, %g s runs):" % (args.stability_steps, Ts))
    for k, v in stable.items():
        print(f"  {k:<26} {v if v is not None else 'none'}")
    print("gauss-seidel + linear at 1 ms, torque error vs evaluation point of the "
          "Suspension/Tire inputs:")
    for k, v in evals.items():
        print(f"  {k:<66} {_pct(v)}")
    out = {"case": {"speed_kmh": 120, "road_class": "D", "unbalance_g": 40, "seed": 1,
                    "stop_time": T}, "table": table, "largest_stable_step_ms": stable,
           "stability_time": Ts, "evaluation_point_torque_error_1ms": evals}
    atomic_write_text(args.out, json.dumps(out, indent=2) + "\n")
    print(f"\nwritten {args.out}")


def error_table(paths: dict, case: dict, T: float, refs: dict) -> list[dict]:
    """Per algorithm x extrapolation: relative RMS errors [-] of torque and
    x_left and wall time [s] at each of :data:`STEPS`, with the convergence
    orders; prints each row as it is done."""
    table = []
    for alg in ALGORITHMS:
        for ext in EXTRAPOLATIONS:
            row = {"algorithm": alg, "extrapolation": ext, "steps_ms": [h * 1e3 for h in STEPS],
                   "torque_error": [], "x_left_error": [], "wall_s": []}
            for h in STEPS:
                res, wall = cosim(paths, case, T, h, alg, ext)
                ok = bounded(res, refs[h])
                row["torque_error"].append(rel_rms(res[OUTPUTS[0]], refs[h][OUTPUTS[0]])
                                           if ok else None)
                row["x_left_error"].append(rel_rms(res[OUTPUTS[1]], refs[h][OUTPUTS[1]])
                                           if ok else None)
                row["wall_s"].append(wall)
            row["order_torque"] = order(STEPS, row["torque_error"])
            row["order_x_left"] = order(STEPS, row["x_left_error"])
            table.append(row)
            print(_fmt_row(row), flush=True)
    return table


def largest_stable_steps(paths: dict, case: dict, cand: list[float],
                         Ts: float) -> dict[str, float | None]:
    """``"algorithm/extrapolation"`` -> the longest of the increasing steps
    ``cand`` [s] before the first unbounded ``Ts``-second run, in [ms]
    (None if even the shortest is unbounded)."""
    sref = {}
    stable = {}
    for alg in ALGORITHMS:
        for ext in EXTRAPOLATIONS:
            best = None
            for h in cand:
                if h not in sref:
                    sref[h] = monolithic.simulate(None, case, stop_time=Ts, step=h,
                                                  outputs=OUTPUTS)[1]
                try:
                    res, _ = cosim(paths, case, Ts, h, alg, ext)
                except Exception:  # noqa: BLE001 - e.g. a step that does not divide T
                    continue
                if bounded(res, sref[h]):
                    best = h
                else:
                    break
            stable[f"{alg}/{ext}"] = None if best is None else best * 1e3
    return stable


def evaluation_point_errors(paths: dict, case: dict, T: float,
                            ref: dict) -> dict[str, float | None]:
    """Torque error [-] of gauss-seidel at 1 ms (monolithic ``ref`` on that
    grid) for the held inputs' evaluation point 0, 0.5, 1 (linear), and for
    the Steering's inputs held (linear, quadratic); None if unbounded."""
    evals = {}
    for theta in (0.0, 0.5, 1.0):
        ep = {"suspension": theta, "tire_left": theta, "tire_right": theta}
        res, _ = cosim(paths, case, T, 1e-3, "gauss-seidel", "linear", ep)
        ok = bounded(res, ref)
        evals[str(theta)] = rel_rms(res[OUTPUTS[0]], ref[OUTPUTS[0]]) if ok else None
    for ext in ("linear", "quadratic"):
        res, _ = cosim(paths, case, T, 1e-3, "gauss-seidel", ext, input_derivatives=False)
        evals[f"gauss-seidel {ext}, steering inputs held (no input derivatives)"] = \
            rel_rms(res[OUTPUTS[0]], ref[OUTPUTS[0]]) if bounded(res, ref) else None
    return evals


def _pct(e):
    return "unstable" if e is None else f"{100 * e:.3g} %"


def _fmt_row(row):
    errs = "  ".join(f"{_pct(a):>9}/{_pct(b):>9}" for a, b in
                     zip(row["torque_error"], row["x_left_error"]))
    o = row["order_torque"]
    return (f"{row['algorithm']:<13}{row['extrapolation']:<10} {errs}  order "
            f"{'-' if o is None else f'{o:.2f}'}")


if __name__ == "__main__":
    print("relative RMS error torque/x_left at steps " + ", ".join(
        f"{h * 1e3:g} ms" for h in STEPS))
    main()
