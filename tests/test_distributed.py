"""orchestrator.cosim.distributed.run_tasks on REAL dask workers:
a 2-worker LocalCluster of processes gives the same results as the serial
loop (a numeric function and a real eigenanalysis), a task that kills its
own worker is retried and nothing is lost, a task that always raises is
named in the error, and no worker process outlives the tests."""

import os
import time

import numpy as np
import psutil
import pytest

distributed = pytest.importorskip("distributed")

from orchestrator.cosim.distributed import (  # noqa: E402
    TaskError,
    add_scheduler_options,
    run_tasks,
    scheduler_from_args,
    summarize_args,
)


# --- task functions: module level, so the worker processes can import them
def poly(x, a=1.0):
    """Deterministic numeric task."""
    v = np.linspace(0.0, 1.0, 257) * x
    return float(np.sum(a * v ** 3 - np.sin(v)))


def eigen_task(speed_kmh):
    """A real project task: eigenanalysis of the assembled system."""
    from orchestrator.analysis.stability import eigen_analysis

    res = eigen_analysis(None, speed_kmh)
    return [(m["frequency_hz"], m["damping_ratio"], m["label"], m["phase"])
            for m in res["modes"]]


def _log_attempt(folder, i):
    with open(os.path.join(folder, f"attempt_{i}_{os.getpid()}_{time.monotonic_ns()}"), "w"):
        pass


def attempts(folder, i):
    return sum(1 for n in os.listdir(folder) if n.startswith(f"attempt_{i}_"))


def dies_once(i, folder, victim):
    """Task ``victim`` kills its own worker process the first time it runs
    (after the others have had time to finish and be gathered)."""
    _log_attempt(folder, i)
    if i == victim:
        marker = os.path.join(folder, "died")
        if not os.path.exists(marker):
            open(marker, "w").close()
            time.sleep(1.5)
            os._exit(1)
    return i * i + 0.5


def always_dies(i):
    if i == 1:
        os._exit(3)
    return i


def always_fails(i):
    if i == 2:
        raise ValueError(f"resonance solver diverged for case {i}")
    return i


# --- fixtures
@pytest.fixture(scope="module")
def cluster():
    """A real LocalCluster: 2 single-threaded worker processes."""
    import logging

    from distributed import LocalCluster

    me = psutil.Process()
    before = {p.pid for p in me.children(recursive=True)}
    c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                     dashboard_address=None, silence_logs=logging.WARNING,
                     scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
    try:
        yield c
    finally:
        c.close()
    _assert_no_leak(me, before)


def _assert_no_leak(me, before, timeout=20.0):
    deadline = time.monotonic() + timeout
    while True:
        left = [p for p in me.children(recursive=True)
                if p.pid not in before and _alive(p) and not _is_resource_tracker(p)]
        if not left or time.monotonic() > deadline:
            break
        time.sleep(0.2)
    assert not left, f"processes left running: {[(p.pid, _cmd(p)) for p in left]}"


def _alive(p):
    try:
        return p.is_running() and p.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def _cmd(p):
    try:
        return " ".join(p.cmdline())[:200]
    except psutil.Error:
        return "?"


def _is_resource_tracker(p):
    """multiprocessing's resource tracker: started with the first spawned
    process, it lives as long as this (pytest) process, by design."""
    return "resource_tracker" in _cmd(p)


@pytest.fixture
def client(cluster):
    from distributed import Client

    with Client(cluster, set_as_default=False) as c:
        yield c


# --- tests
def test_numeric_equals_serial(client, cluster):
    args = [(float(x), 0.5 + 0.1 * k) for k, x in enumerate(np.linspace(0.1, 7.0, 13))]
    serial = run_tasks(poly, args, scheduler="serial", progress=False)
    assert serial == [poly(*a) for a in args]
    on_client = run_tasks(poly, args, scheduler=client, progress=False)
    by_address = run_tasks(poly, args, scheduler=cluster.scheduler_address, progress=False)
    assert on_client == serial  # same process-independent float operations: exact
    assert by_address == serial
    # A single non-tuple argument is passed as is.
    assert run_tasks(poly, [2.0, 3.0], scheduler=client, progress=False) == [poly(2.0),
                                                                             poly(3.0)]
    assert run_tasks(poly, [], scheduler=client) == []
    # The workers really are other processes.
    pids = set(client.run(os.getpid).values())
    assert len(pids) == 2 and os.getpid() not in pids


def test_eigen_analysis_equals_serial(client):
    speeds = [30.0, 80.0, 120.0, 160.0]
    serial = run_tasks(eigen_task, speeds, scheduler="serial", progress=False)
    dist = run_tasks(eigen_task, speeds, scheduler=client, progress=False)
    assert len(dist) == len(serial) == len(speeds)
    for s, d in zip(serial, dist):
        assert [m[2:] for m in s] == [m[2:] for m in d]  # labels and phases
        np.testing.assert_allclose([m[:2] for m in d], [m[:2] for m in s],
                                   rtol=1e-9, atol=1e-12)


def test_stability_map_distributed_equals_serial(client):
    """The stability map with one task per speed on the cluster."""
    from orchestrator.analysis.stability import stability_map

    speeds = [15.0, 30.0, 50.0, 90.0, 140.0]
    serial = stability_map(speeds_kmh=speeds)
    dist = stability_map(speeds_kmh=speeds, scheduler=client)
    assert [(t["id"], t["label"], t["phase"]) for t in dist["tracks"]] == \
        [(t["id"], t["label"], t["phase"]) for t in serial["tracks"]]
    for a, b in zip(dist["tracks"], serial["tracks"]):
        np.testing.assert_allclose(a["frequency_hz"], b["frequency_hz"], rtol=1e-9)
        np.testing.assert_allclose(a["damping_ratio"], b["damping_ratio"], rtol=1e-7,
                                   atol=1e-12)
    assert [u["speed_range_kmh"] for u in dist["unstable"]] == \
        [u["speed_range_kmh"] for u in serial["unstable"]]


def test_task_that_raises_is_named(client, capsys):
    for scheduler in ("serial", client):
        with pytest.raises(TaskError) as info:
            run_tasks(always_fails, range(5), scheduler=scheduler, retries=1,
                      label="taguchi runs", progress=True)
        err = info.value
        text = str(err)
        assert "1 of 5 taguchi runs failed" in text
        assert "task 2 (args (2,))" in text
        assert "ValueError: resonance solver diverged for case 2" in text
        assert [f.index for f in err.failures] == [2]
        assert err.failures[0].attempts == 2
        assert err.results == [0, 1, None, 3, 4]  # the others are kept
    assert "taguchi runs: [" in capsys.readouterr().err  # the progress bar


def test_worker_death_is_retried_and_nothing_lost(tmp_path):
    """A local cluster made by run_tasks (scheduler=None, 2 workers): task 3
    kills its worker the first time; it is re-run, every result is there,
    and the tasks finished before the death are not recomputed."""
    me = psutil.Process()
    before = {p.pid for p in me.children(recursive=True)}
    folder = str(tmp_path)
    n, victim = 8, 3
    t0 = time.monotonic()
    res = run_tasks(dies_once, [(i, folder, victim) for i in range(n)], scheduler=None,
                    workers=2, retries=2, progress=False, label="unbalance cases")
    assert res == [i * i + 0.5 for i in range(n)]
    assert os.path.exists(os.path.join(folder, "died"))
    assert attempts(folder, victim) == 2  # died once, retried once
    # The others finished (fast) while the victim slept: fetched at once,
    # they were not lost with the dead worker.
    assert all(attempts(folder, i) == 1 for i in range(n) if i != victim)
    assert time.monotonic() - t0 < 60
    _assert_no_leak(me, before)


def test_task_that_always_kills_its_worker(capsys):
    """Past its retries, a task whose workers keep dying is a TaskError
    (KilledWorker) naming it; the other results are kept."""
    with pytest.raises(TaskError) as info:
        run_tasks(always_dies, range(4), scheduler=None, workers=2, retries=1,
                  progress=False, label="stability speeds")
    err = info.value
    assert [f.index for f in err.failures] == [1]
    assert err.failures[0].error_type == "KilledWorker"
    assert "task 1 (args (1,)): KilledWorker" in str(err)
    assert err.results == [0, None, 2, 3]


def test_summary_and_options():
    vehicle = {"vehicle": {"name": "BMW E90"}, **{f"k{i}": i for i in range(10)}}
    text = summarize_args((vehicle, 120.0, np.zeros((3, 4))))
    assert text == "(<vehicle 'BMW E90'>, 120.0, <array (3, 4) float64>)"
    assert len(summarize_args(tuple(range(1000)))) <= 200
    text = summarize_args(({"vehicle": vehicle, "levels": [1, 2, 3] * 4 + [1]},))
    assert text == ("({'vehicle': <vehicle 'BMW E90'>, "
                    "'levels': [1, 2, 3, 1, 2, 3, 1, 2, 3, 1, 2, 3, 1]},)")

    import argparse

    p = add_scheduler_options(argparse.ArgumentParser())
    assert scheduler_from_args(p.parse_args([])) is None
    assert scheduler_from_args(p.parse_args(["--serial"])) == "serial"
    assert scheduler_from_args(p.parse_args(["--scheduler", "tcp://h:8786"])) == "tcp://h:8786"
    with pytest.raises(SystemExit):
        p.parse_args(["--serial", "--scheduler", "tcp://h:8786"])


def test_unreachable_scheduler_is_a_clear_error(monkeypatch):
    from orchestrator.cosim import distributed as d
    from orchestrator.cosim.distributed import DistributedError

    monkeypatch.setattr(d, "CONNECT_TIMEOUT_S", 1.0)

    with pytest.raises(DistributedError, match="cannot connect to the dask scheduler"):
        run_tasks(poly, [1.0], scheduler="tcp://127.0.0.1:9", progress=False)


def test_scheduler_session_honours_workers():
    """--workers N gives one local cluster of exactly N workers for the
    whole command, closed on exit; --serial and no option are unchanged."""
    import argparse

    from orchestrator.cosim.distributed import scheduler_session

    p = add_scheduler_options(argparse.ArgumentParser())
    with scheduler_session(p.parse_args(["--serial"])) as s:
        assert s == "serial"
    with scheduler_session(p.parse_args([])) as s:
        assert s is None
    with scheduler_session(p.parse_args(["--workers", "1"])) as client:
        assert len(client.scheduler_info()["workers"]) == 1
        assert run_tasks(poly, [1.0, 2.0], scheduler=client, progress=False) == \
            [poly(1.0), poly(2.0)]
    assert client.status in ("closed", "closing")


def test_failed_task_is_quiet_unless_verbose(capfd):
    """A task that raises on a local cluster is reported once, by TaskError:
    no dask ERROR log lines on stderr (the workers' included) by default."""
    from orchestrator.cosim.distributed import set_verbose

    set_verbose(False)
    with pytest.raises(TaskError):
        run_tasks(always_fails, range(4), scheduler=None, workers=1, retries=0,
                  progress=False, label="run-up cases")
    err = capfd.readouterr().err
    assert "ERROR" not in err and "distributed." not in err, err
