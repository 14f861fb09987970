"""Streamed recording (Master(keep=...)): the memory of a run does not grow
with its length, the CSV is byte for byte the one of the in-memory
recording, and a run that fails or is interrupted keeps its streamed rows.

The truth for the files is the in-memory path (every column held, the CSV
formatted by write_csv at the end), which these tests do not change; the
truth for the memory is the size of what the in-memory path would hold."""

import csv
import json
import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from orchestrator.cosim import master as M
from orchestrator.cosim.master import Interruption, Master, MasterError
from orchestrator.cosim.system import Experiment
from orchestrator.shimmy.system import case_parameters, shimmy_system

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CASE = case_parameters(120.0, "D", 40.0, 1)
ACCEL, TORQUE = "steering.steering_wheel_acceleration", "steering.steering_torque"
XL = "suspension.x_left"

# A run of the shipped system with every Real output recorded, streamed,
# keeping what the shimmy summary needs, written; prints its peak RSS [kB].
CHILD = textwrap.dedent("""
    import json, resource, sys, tempfile
    fmu_dir, stop, out = sys.argv[1], float(sys.argv[2]), sys.argv[3]
    from orchestrator.cosim.fmu_cache import fmu_paths
    from orchestrator.cosim.master import Master
    from orchestrator.cosim.system import Experiment
    from orchestrator.shimmy.system import case_parameters, shimmy_system
    system = shimmy_system(fmu_paths(fmu_dir), None, case_parameters(120.0, "D", 40.0, 1),
                           Experiment(0.0, stop, 1e-3))
    res = Master(system, keep=[%r, %r], spool_dir=out).run()
    res.write(out)
    print(json.dumps({"complete": res.complete, "rows": len(res.time),
                      "columns": len(res.columns),
                      "maxrss_kb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}))
""" % (ACCEL, TORQUE))


def _peak(fmu_dir, tmp_path, stop):
    out = tmp_path / f"run{stop:g}"
    env = dict(os.environ, PYTHONPATH=ROOT, MPLBACKEND="Agg")
    p = subprocess.run([sys.executable, "-c", CHILD, str(fmu_dir), str(stop), str(out)],
                       capture_output=True, text=True, env=env, cwd=ROOT, timeout=900)
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout.splitlines()[-1])
    assert r["complete"] and r["rows"] == round(stop / 1e-3) + 1
    with open(out / "results.csv") as fh:
        assert sum(1 for _ in fh) == r["rows"] + 1  # every row is in the file
    return r


def test_peak_memory_does_not_grow_with_the_stop_time(fmu_dir, tmp_path):
    """5 s and 60 s of the shipped system (every Real output, 67 columns,
    1 ms).  The in-memory recording holds 55 000 more rows for 60 s: 30 MB
    in the array, as much in the result's copy and the CSV text at the
    write (this child without ``keep``: 104 MB at 5 s, 372 MB at 60 s).
    Streamed, only the time and the two kept columns grow, 24 B a row =
    1.3 MB; the bound 50 MB leaves room for allocator noise and is far
    below the in-memory growth."""
    short = _peak(fmu_dir, tmp_path, 5.0)
    long = _peak(fmu_dir, tmp_path, 60.0)
    grow_mb = (long["maxrss_kb"] - short["maxrss_kb"]) / 1024
    print(f"peak RSS 5 s {short['maxrss_kb'] / 1024:.1f} MB, 60 s "
          f"{long['maxrss_kb'] / 1024:.1f} MB ({short['columns']} columns)")
    assert grow_mb < 50


def _system(fmu_paths, stop, start=0.0):
    return shimmy_system(fmu_paths, None, CASE, Experiment(start, stop, 1e-3))


@pytest.fixture
def small_blocks(monkeypatch):
    """Blocks of 8 rows, so that a short run flushes many full blocks and
    ends on a partial one (101 rows = 12 x 8 + 5)."""
    monkeypatch.setattr(M, "RECORD_BLOCK", 8)


def test_streamed_csv_equals_the_in_memory_one(fmu_paths, tmp_path, small_blocks):
    system = _system(fmu_paths, 0.1)
    full = Master(system).run()
    res = Master(system, keep=[TORQUE, ACCEL, TORQUE]).run()
    assert full.complete and res.complete
    assert res.kept == [TORQUE, ACCEL] and res.columns == full.columns
    assert res.data.shape == (101, 2)
    np.testing.assert_array_equal(res.time, full.time)
    np.testing.assert_array_equal(res[ACCEL], full[ACCEL])
    # a column that is only in the file: %.17g round-trips exactly
    np.testing.assert_array_equal(res[XL], full[XL])
    values = res.values
    assert list(values) == full.columns
    for c in full.columns:
        np.testing.assert_array_equal(values[c], full[c])
    a = full.write(tmp_path / "memory")
    b = res.write(tmp_path / "streamed")
    assert open(a["csv"], "rb").read() == open(b["csv"], "rb").read()
    sa = json.loads(open(a["summary"]).read())
    sb = json.loads(open(b["summary"]).read())
    for s in (sa, sb):
        s.pop("wall_time_s"), s.pop("real_time_factor"), s.pop("csv")
    assert sa == sb
    with pytest.raises(ValueError, match="not a recorded output"):
        res["suspension.nope"]


def test_output_interval_streamed(fmu_paths, small_blocks):
    """Rows every 5 ms (a multiple of the 1 ms step), from 0.3 s."""
    system = _system(fmu_paths, 0.6, start=0.3)
    full = Master(system, outputs=[TORQUE, XL], output_interval=5e-3).run()
    res = Master(system, outputs=[TORQUE, XL], output_interval=5e-3, keep=[TORQUE]).run()
    np.testing.assert_array_equal(res.time, 0.3 + np.arange(61) * 5e-3)
    np.testing.assert_array_equal(res[XL], full[XL])
    with pytest.raises(MasterError, match="output_interval"):
        Master(system, outputs=[TORQUE], output_interval=2.5e-3 / 2, keep=[TORQUE])
    with pytest.raises(MasterError, match="keep: suspension.x_left: not a recorded"):
        Master(system, outputs=[TORQUE], keep=[XL])


def test_failure_mid_run_keeps_the_streamed_rows(fmu_paths, tmp_path, small_blocks):
    """The NaN of test_master's failure test at t = 20 ms: 21 rows, two
    blocks in the file before the failure and 5 rows of the last one."""
    m = Master(_system(fmu_paths, 0.1), outputs=[TORQUE, XL], keep=[TORQUE])
    orig = m._record

    def record(t):
        orig(t)
        if abs(t - 0.02) < 1e-9:
            u = m.by_name["suspension"]
            u.g0[u.out_names.index("x_left")] = float("nan")
    m._record = record
    res = m.run()
    assert not res.complete and res.failure.component == "tire_left"
    assert res.failure.time == pytest.approx(0.02)
    assert len(res.time) == 21 and res.data.shape == (21, 1)
    paths = res.write(tmp_path)
    rows = list(csv.reader(open(paths["csv"])))
    assert len(rows) == 22 and float(rows[-1][0]) == pytest.approx(0.02)
    np.testing.assert_array_equal([float(r[1]) for r in rows[1:]], res[TORQUE])
    s = json.loads(open(paths["summary"]).read())
    assert s["complete"] is False and s["rows"] == 21 and s["end_time"] == pytest.approx(0.02)


def test_interrupted_run_keeps_the_streamed_rows(fmu_paths, tmp_path, small_blocks):
    """A SIGINT flag raised at the record of t = 50 ms (what the handler
    does): the loop stops before the next step; 51 rows, the last one the
    time the interruption names."""
    m = Master(_system(fmu_paths, 0.1), outputs=[TORQUE], keep=[])
    orig = m._record

    def record(t):
        orig(t)
        if abs(t - 0.05) < 1e-9:
            m._stop[0] = int(signal.SIGINT)
    m._record = record
    res = m.run()
    assert isinstance(res.failure, Interruption) and res.exit_status == 130
    assert str(res.failure) == "interrupted at t = 0.05 s"
    assert len(res.time) == 51 and res.data.shape == (51, 0)
    rows = list(csv.reader(open(res.write(tmp_path)["csv"])))
    assert len(rows) == 52 and float(rows[-1][0]) == res.time[-1] == pytest.approx(0.05)


def test_spool_folder_is_linked_and_removed(fmu_paths, tmp_path):
    """The streamed file is made in spool_dir, published as a hard link
    (same file system) and removed with discard(); the published CSV
    stays."""
    spool = tmp_path / "spool"
    res = Master(_system(fmu_paths, 0.01), outputs=[TORQUE], keep=[TORQUE],
                 spool_dir=spool).run()
    (folder,) = list(spool.iterdir())
    assert res.csv_file == str(folder / "results.csv")
    csv_path = res.write(tmp_path / "out")["csv"]
    assert os.stat(csv_path).st_ino == os.stat(res.csv_file).st_ino
    assert oct(os.stat(csv_path).st_mode & 0o777) == oct(0o644 & ~_umask())
    res.discard()
    assert list(spool.iterdir()) == []
    assert len(open(csv_path).read().splitlines()) == 12


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask
