"""Interrupts and clean-up of the master: SIGINT / SIGTERM sent (os.kill)
to a child process in the middle of Master.run end the run as an
interruption -- no FMU error, the rows so far kept, the previous signal
handlers back -- and the master's temporary extraction folder is removed
after every kind of failure (setup, initialization, step, interrupt)."""

import json
import os
import signal
import subprocess
import sys
import tempfile
import textwrap

import numpy as np
import pytest

from orchestrator.cosim import master as M
from orchestrator.cosim.master import Interruption, Master
from orchestrator.cosim.system import Experiment
from orchestrator.shimmy.system import case_parameters, shimmy_system

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CASE = case_parameters(120.0, "D", 40.0, 1)

# A 60 s run (far longer than the test waits) that says "stepping" on stderr
# once it has recorded t = 50 ms, i.e. once it is inside the step loop.
CHILD = textwrap.dedent("""
    import json, os, signal, sys, tempfile
    fmu_dir, tmp = sys.argv[1], sys.argv[2]
    tempfile.tempdir = tmp
    from orchestrator.cosim.fmu_cache import fmu_paths
    from orchestrator.cosim.master import Master
    from orchestrator.cosim.system import Experiment
    from orchestrator.shimmy.system import case_parameters, shimmy_system
    system = shimmy_system(fmu_paths(fmu_dir), None, case_parameters(120.0, "D", 40.0, 1),
                           Experiment(0.0, 60.0, 1e-3))
    m = Master(system, outputs=["steering.steering_torque"])
    record = m._record
    def announce(t):
        record(t)
        if abs(t - 0.05) < 1e-9:
            sys.stderr.write("stepping\\n")
            sys.stderr.flush()
    m._record = announce
    res = m.run()
    print(json.dumps({"complete": res.complete, "text": str(res.failure),
                      "failure": res.summary()["failure"], "rows": len(res.time),
                      "last": float(res.time[-1]),
                      "sigterm_restored": signal.getsignal(signal.SIGTERM) == signal.SIG_DFL,
                      "sigint_restored":
                          signal.getsignal(signal.SIGINT) is signal.default_int_handler,
                      "leftovers": os.listdir(tmp)}))
""")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_during_run_ends_it_as_interrupted(fmu_dir, tmp_path, sig):
    env = dict(os.environ, PYTHONPATH=ROOT, MPLBACKEND="Agg")
    p = subprocess.Popen([sys.executable, "-c", CHILD, str(fmu_dir), str(tmp_path)],
                         env=env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    try:
        for line in p.stderr:
            if line.strip() == "stepping":
                break
        else:
            pytest.fail(f"the child never reached the step loop: rc {p.wait()}")
        os.kill(p.pid, sig)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 0, err
    r = json.loads(out)
    assert r["complete"] is False
    f = r["failure"]
    assert f["kind"] == "interrupted" and f["signal"] == int(sig)
    # no FMU error: no component, function or log
    assert f["component"] == "" and f["function"] == "" and f["log"] == []
    assert r["text"] == f"interrupted at t = {f['time']:.9g} s"
    # stopped between two steps, after what it had recorded (rows kept)
    assert 0.05 <= r["last"] <= f["time"] < 60.0
    assert r["rows"] == round(r["last"] / 1e-3) + 1
    assert r["sigterm_restored"] and r["sigint_restored"]
    assert r["leftovers"] == []  # the extraction folder went with the FMUs


def test_previous_handler_restored_in_process(fmu_paths):
    """A handler of the caller's is back after run(), and a signal that
    arrives during the run does not reach it (the run takes it)."""
    seen = []
    prev = signal.signal(signal.SIGTERM, lambda s, f: seen.append(s))
    try:
        system = shimmy_system(fmu_paths, None, CASE, Experiment(0.0, 0.05, 1e-3))
        m = Master(system, outputs=["steering.steering_torque"])
        record = m._record

        def record_and_signal(t):
            record(t)
            if abs(t - 0.02) < 1e-9:
                os.kill(os.getpid(), signal.SIGTERM)
        m._record = record_and_signal
        res = m.run()
        assert isinstance(res.failure, Interruption) and res.failure.signal == signal.SIGTERM
        assert res.failure.time == pytest.approx(0.02)
        assert seen == []
        os.kill(os.getpid(), signal.SIGTERM)
        assert seen == [signal.SIGTERM]
    finally:
        signal.signal(signal.SIGTERM, prev)


# ------------------------------------------------- the extraction folder
@pytest.fixture
def master_tmp(tmp_path, monkeypatch):
    """Every temporary folder (the master's included) under one empty dir."""
    d = tmp_path / "tmp"
    d.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(d))
    return d


def test_folder_removed_when_setup_fails(fmu_paths, master_tmp, monkeypatch):
    import fmpy

    system = shimmy_system(fmu_paths, None, CASE, Experiment(0.0, 0.01, 1e-3))
    real, calls = fmpy.extract, []

    def extract_then_fail(*a, **kw):
        calls.append(real(*a, **kw))  # the first FMU lands in the folder
        if len(calls) == 2:
            raise OSError("disk full")
        return calls[-1]
    monkeypatch.setattr(fmpy, "extract", extract_then_fail)
    with pytest.raises(OSError, match="disk full"):
        Master(system)
    assert os.path.isdir(calls[0]) is False
    assert list(master_tmp.iterdir()) == []


def test_folder_removed_when_allocation_is_interrupted(fmu_paths, master_tmp, monkeypatch):
    system = shimmy_system(fmu_paths, None, CASE, Experiment(0.0, 0.01, 1e-3))

    def interrupted(self):
        raise KeyboardInterrupt
    monkeypatch.setattr(Master, "_allocate", interrupted)
    with pytest.raises(KeyboardInterrupt):
        Master(system)
    assert list(master_tmp.iterdir()) == []


def _failing_runs(fmu_paths):
    """(label, master) of runs that fail at instantiation, initialization,
    in a step, and by an interrupt."""
    bad = case_parameters(120.0, "D", 40.0, 1)
    bad["tire_right"]["tire.unloaded_radius_m"] = 0.005  # exitInitializationMode fails
    exp = Experiment(0.0, 0.05, 1e-3)
    runs = []
    m = Master(shimmy_system(fmu_paths, None, CASE, exp))

    def no_instance(u):
        raise M._Fail(u, "fmi2Instantiate", "error", 0.0, "refused")
    m._instantiate = no_instance
    runs.append(("instantiate", m, "fmi2Instantiate"))
    runs.append(("initialize", Master(shimmy_system(fmu_paths, None, bad, exp)),
                 "fmi2ExitInitializationMode"))
    m = Master(shimmy_system(fmu_paths, None, CASE, exp))
    record = m._record

    def poison(t, m=m):
        record(t)
        if abs(t - 0.02) < 1e-9:
            u = m.by_name["suspension"]
            u.g0[u.out_names.index("x_left")] = float("nan")
    m._record = poison
    runs.append(("step", m, "fmi2SetReal"))
    m = Master(shimmy_system(fmu_paths, None, CASE, exp))
    record2 = m._record

    def interrupt(t, m=m):
        record2(t)
        m._stop[0] = int(signal.SIGINT)
    m._record = interrupt
    runs.append(("interrupt", m, ""))
    return runs


def test_folder_removed_after_every_failure(fmu_paths, master_tmp):
    for label, m, function in _failing_runs(fmu_paths):
        folder = m._unzip_root
        assert os.path.isdir(folder)
        res = m.run()
        assert not res.complete, label
        assert res.failure.function == function, (label, str(res.failure))
        assert not os.path.exists(folder), label
    assert list(master_tmp.iterdir()) == []


def test_keyboard_interrupt_without_handler_is_an_interruption(fmu_paths, monkeypatch):
    """Outside the main thread no handler can be installed: a
    KeyboardInterrupt raised in the loop still ends as an interruption."""
    system = shimmy_system(fmu_paths, None, CASE, Experiment(0.0, 0.05, 1e-3))
    m = Master(system, outputs=["steering.steering_torque"])
    monkeypatch.setattr(m, "_install_handlers", lambda: {})
    record = m._record

    def ctrl_c(t):
        record(t)
        if abs(t - 0.03) < 1e-9:
            raise KeyboardInterrupt
    m._record = ctrl_c
    res = m.run()
    assert isinstance(res.failure, Interruption)
    assert res.failure.time == pytest.approx(0.03)
    assert str(res.failure) == "interrupted at t = 0.03 s"
    np.testing.assert_array_equal(res.time, 0.0 + np.arange(31) * 1e-3)  # the integer grid


def test_exit_status_of_a_result():
    from orchestrator.cosim.result import Divergence, Failure, Result

    def res(complete, failure):
        return Result(np.zeros(1), [], np.zeros((1, 0)), complete, failure, {})
    assert res(True, None).exit_status == 0
    assert res(False, Failure("a", 0.0, "fmi2DoStep", "error", "")).exit_status == 1
    assert res(False, Divergence("", 0.1, "", "diverged", "")).exit_status == 1
    for sig, code in ((signal.SIGINT, 130), (signal.SIGTERM, 143)):
        assert res(False, Interruption("", 0.1, "", "interrupted", "",
                                       signal=int(sig))).exit_status == code
