"""Independent study tasks (Taguchi runs, unbalance-mass cases, stability-map
speeds) on dask.distributed.

:func:`run_tasks` maps a pure, module-level function over a list of
argument tuples and returns the results in input order:

- ``scheduler=None``: a :class:`distributed.LocalCluster` created for the
  call -- one single-threaded worker *process* per core (``workers`` to
  override), dask's own logging silenced (:func:`set_verbose` shows it at
  warnings and above), no dashboard -- and closed afterwards;
- ``scheduler="serial"``: a plain in-process loop (same results; for
  debugging, profiling and tests);
- ``scheduler="tcp://host:port"``: an existing cluster (``dask scheduler`` +
  ``dask worker``), connected with ``Client(address)`` and left running;
- ``scheduler=<distributed.Client>``: an existing client (several
  ``run_tasks`` calls sharing one cluster, as ``shimmy report`` does); it is
  not closed either.

Each element of ``args_list`` is a tuple of positional arguments
(``func(*args)``); any other element is passed as the single argument
(``func(x)``) -- to pass one tuple as the only argument, wrap it: ``(t,)``.

Failure semantics
-----------------
A task is attempted at most ``1 + retries`` times:

- it *raises*: dask re-runs it (``client.submit(..., retries=retries)``);
  the serial loop does the same, so both modes behave alike;
- its *worker process dies* (segfault in a native library, ``os._exit``,
  out of memory): the scheduler re-runs it on a live worker (the nanny
  restarts the dead one).  For a cluster created here the scheduler allows
  ``retries`` such deaths per task (``distributed.scheduler.allowed-failures``)
  and gives each single-threaded worker one task at a time
  (``worker-saturation`` 1.0), so only the task that was running counts a
  death; an existing cluster keeps its own settings (dask's defaults: 3
  deaths, and a task queued on a dying worker counts its death too).

Every result is fetched to this process as soon as its task finishes
(:func:`distributed.as_completed`) and its future released, so a result is
never lost or recomputed when a worker that held it dies later.

A task that still fails does not stop the others.  When all have ended,
:class:`TaskError` is raised naming every failed task (index, summary of
its arguments, exception type and message, attempts); it carries the
complete list ``results`` (``None`` at the failed indices) and
``failures`` (:class:`TaskFailure` records).  Raising (rather than returning
marked results) means a caller can never mistake an incomplete study for a
complete one, while the finished work stays available in ``exc.results``.

Functions and their arguments and results must be picklable; worker
processes import the function's module (the installed project, or a test
module on the parent's ``sys.path``).  Worker processes are started with
the *spawn* method: a script calling :func:`run_tasks` with a local
cluster needs the usual ``if __name__ == "__main__":`` guard.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import time
import traceback as _traceback
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # for the annotation: dask.distributed is imported where a cluster is used
    from distributed import Client

__all__ = ["DistributedError", "TaskError", "TaskFailure", "run_tasks", "summarize_args",
           "add_scheduler_options", "scheduler_from_args", "scheduler_session",
           "local_client", "close_local", "set_verbose", "SERIAL"]

#: The ``scheduler`` value selecting the in-process loop.
SERIAL = "serial"

#: Level of dask's own loggers: a failed task is reported once, by
#: :class:`TaskError`, not by ~50 lines of worker and scheduler ERROR logs.
_QUIET, _VERBOSE = logging.CRITICAL + 1, logging.WARNING
_log_level = _QUIET


def set_verbose(verbose: bool) -> None:
    """Show dask's own log messages (warnings and above) or silence them
    (the default), in this process and in local clusters created after."""
    global _log_level
    _log_level = _VERBOSE if verbose else _QUIET
    for name in ("distributed", "dask"):
        logging.getLogger(name).setLevel(_log_level)


#: Seconds to wait for an existing scheduler (``scheduler="tcp://..."``).
CONNECT_TIMEOUT_S = 10.0


class DistributedError(RuntimeError):
    """The task scheduler cannot be used (bad address, cluster not reachable,
    bad options)."""


@dataclass
class TaskFailure:
    """One task that failed after all its attempts."""

    index: int           #: position in ``args_list``
    args: str            #: short summary of its arguments
    error_type: str      #: exception class name (``KilledWorker``: its workers kept dying)
    message: str         #: exception message
    attempts: int        #: attempts made (upper bound for a cluster)
    traceback: str = ""  #: formatted (remote) traceback, when known

    def describe(self):
        return (f"task {self.index} (args {self.args}): {self.error_type}: "
                f"{self.message or '(no message)'}")


class TaskError(DistributedError):
    """Some tasks failed after their retries; the others' results are kept.

    Attributes
    ----------
    label : str
        What the tasks are (``"taguchi runs"``).
    failures : list of TaskFailure
        The failed tasks, by index.
    results : list
        One entry per task in input order; ``None`` where the task failed.
    """

    def __init__(self, label, failures, results):
        self.label, self.failures, self.results = label, list(failures), list(results)
        super().__init__(self._message())

    def __reduce__(self):
        return (type(self), (self.label, self.failures, self.results))

    def _message(self):
        n = len(self.results)
        head = (f"{len(self.failures)} of {n} {self.label} failed after "
                f"{max(f.attempts for f in self.failures)} attempt(s): ")
        shown = "; ".join(f.describe() for f in self.failures[:5])
        more = f"; and {len(self.failures) - 5} more" if len(self.failures) > 5 else ""
        return head + shown + more


# ----------------------------------------------------------------- helpers
def summarize_args(args, width=200):
    """A one-line, bounded ``repr`` of a task's arguments: a vehicle data set
    shows as ``<vehicle 'name'>``, deeper dicts and long values abbreviated."""
    def short(x, depth=0):
        if isinstance(x, dict):
            veh = x.get("vehicle")
            if isinstance(veh, dict) and "name" in veh:
                return f"<vehicle {_clip(repr(veh['name']), 40)}>"
            if depth >= 2:
                return f"<dict with {len(x)} keys>"
            return "{" + ", ".join(f"{k!r}: {short(v, depth + 1)}" for k, v in x.items()) + "}"
        if isinstance(x, (list, tuple)) and depth < 3:
            inner = ", ".join(short(v, depth + 1) for v in x[:16])
            if len(x) > 16:
                inner += f", ... ({len(x)} items)"
            if isinstance(x, tuple):
                return f"({inner}{',' if len(x) == 1 else ''})"
            return f"[{inner}]"
        if hasattr(x, "shape") and hasattr(x, "dtype") and getattr(x, "ndim", 0) > 0:
            return f"<array {tuple(x.shape)} {x.dtype}>"
        return _clip(repr(x), 60)

    return _clip(short(args), width)


def _clip(text, width):
    return text if len(text) <= width else text[:width - 3] + "..."


def _as_args(item):
    return item if isinstance(item, tuple) else (item,)


def _call(func, args):
    """Run on a worker: ``func(*args)`` (module-level, so picklable)."""
    return func(*args)


class _Progress:
    """A small progress bar on stderr, driven by task completions.

    On a terminal it redraws one line; elsewhere (logs, CI) it prints a line
    at every 10 % step.
    """

    def __init__(self, total, label, enabled, stream=None):
        self.total, self.label = total, label
        self.stream = stream or sys.stderr
        self.enabled = bool(enabled) and total > 0
        self.tty = self.enabled and getattr(self.stream, "isatty", lambda: False)()
        self.done = self.failed = 0
        self.t0 = time.monotonic()
        self._last_decile = -1
        if self.enabled:
            self._draw()

    def update(self, failed=False):
        self.done += 1
        self.failed += bool(failed)
        if self.enabled:
            self._draw()

    def _line(self):
        width = 30
        fill = int(round(width * self.done / self.total))
        bad = f", {self.failed} failed" if self.failed else ""
        return (f"{self.label}: [{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total}"
                f"{bad} {time.monotonic() - self.t0:6.1f} s")

    def _draw(self):
        try:
            if self.tty:
                self.stream.write("\r" + self._line())
                if self.done == self.total:
                    self.stream.write("\n")
            else:
                decile = (10 * self.done) // self.total
                if decile != self._last_decile:
                    self._last_decile = decile
                    self.stream.write(self._line() + "\n")
            self.stream.flush()
        except (OSError, ValueError):  # closed or broken stderr: no progress
            self.enabled = False

    def close(self):
        if self.enabled and self.tty and self.done < self.total:
            try:
                self.stream.write("\n")
                self.stream.flush()
            except (OSError, ValueError):
                pass


# ---------------------------------------------------------------- clusters
def local_client(workers=None, allowed_failures=2):
    """A :class:`distributed.Client` on a new :class:`distributed.LocalCluster`
    (one single-threaded worker process per core, logging at warnings, no
    dashboard).  Close it with ``client.close(); client.cluster.close()``
    -- or use :func:`run_tasks` with ``scheduler=None``, which does."""
    import dask
    from distributed import Client, LocalCluster

    n = int(workers) if workers else (os.cpu_count() or 1)
    if n < 1:
        raise DistributedError(f"workers = {workers!r}: allowed an integer >= 1")
    # worker-saturation 1.0: a single-threaded worker holds only the task it
    # runs, so when a task kills its worker no queued innocent task is
    # blamed for that death (with dask's default 1.1 it holds two).
    with dask.config.set({"distributed.scheduler.allowed-failures": int(allowed_failures),
                          "distributed.scheduler.worker-saturation": 1.0}):
        # No dashboard; the scheduler's small HTTP server on a free port
        # (not 8787, which another cluster may hold).
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=_log_level,
                               scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})
        try:
            client = Client(cluster, set_as_default=False)
        except BaseException:
            cluster.close()
            raise
    return client


def _connect(address, timeout=None):
    from distributed import Client

    timeout = CONNECT_TIMEOUT_S if timeout is None else timeout
    try:
        return Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise DistributedError(f"cannot connect to the dask scheduler at {address!r}: "
                               f"{' '.join(str(exc).split()) or type(exc).__name__} "
                               "(start one with `dask scheduler` and `dask worker ADDRESS`, "
                               "or drop --scheduler to use a local cluster)") from None


# ------------------------------------------------------------------- main
def run_tasks(func: Callable, args_list: Iterable, scheduler: str | Client | None = None,
              workers: int | None = None, progress: bool = True, retries: int = 2,
              label: str = "tasks") -> list:
    """``[func(*args) for args in args_list]``, computed as independent tasks.

    Parameters
    ----------
    func : callable
        A pure, picklable (module-level) function.
    args_list : iterable
        One element per task: a tuple of positional arguments, or a single
        (non-tuple) argument.
    scheduler : None, "serial", str or distributed.Client
        None: a local cluster for this call; ``"serial"``: in-process loop;
        an address (``"tcp://host:8786"``): an existing cluster; a Client:
        use it as is.  Neither of the last two is closed.
    workers : int, optional
        Worker processes of the local cluster (default ``os.cpu_count()``);
        ignored otherwise.
    progress : bool
        Progress bar over the tasks on stderr.
    retries : int
        Further attempts of a task that raised or whose worker died.
    label : str
        Name of the tasks in the progress bar and in errors.

    Returns
    -------
    list
        The results in input order.

    Raises
    ------
    TaskError
        After every task has ended, if any failed; ``exc.results`` holds the
        others' results (``None`` at failed indices), ``exc.failures`` the
        failed tasks.
    DistributedError
        The scheduler cannot be reached or the options are invalid.
    """
    tasks = [_as_args(a) for a in args_list]
    retries = _check_retries(retries)
    if not tasks:
        return []
    bar = _Progress(len(tasks), label, progress)
    try:
        results, failures = _dispatch(func, tasks, scheduler, workers, retries, bar)
    finally:
        bar.close()
    if failures:
        raise TaskError(label, sorted(failures, key=lambda f: f.index), results)
    return results


def _check_retries(retries) -> int:
    try:
        retries = int(retries)
    except (TypeError, ValueError):
        raise DistributedError(f"retries = {retries!r}: allowed an integer >= 0") from None
    if retries < 0:
        raise DistributedError(f"retries = {retries!r}: allowed an integer >= 0")
    return retries


def _dispatch(func, tasks, scheduler, workers, retries, bar):
    """``(results, failures)`` of the tasks on the scheduler of
    :func:`run_tasks`; a client this call opens is closed at the end."""
    if isinstance(scheduler, str) and scheduler.strip().lower() == SERIAL:
        return _run_serial(func, tasks, retries, bar)
    if scheduler is None:
        client = local_client(workers, allowed_failures=retries)
        try:
            return _run_client(client, func, tasks, retries, bar)
        finally:
            close_local(client)
    if isinstance(scheduler, str):
        client = _connect(scheduler.strip())
        try:
            return _run_client(client, func, tasks, retries, bar)
        finally:
            client.close()
    if hasattr(scheduler, "submit") and hasattr(scheduler, "gather"):
        return _run_client(scheduler, func, tasks, retries, bar)
    raise DistributedError(f"scheduler = {scheduler!r}: allowed None (local cluster), "
                           "'serial', an address 'tcp://host:port' or a "
                           "distributed.Client")


def close_local(client) -> None:
    """Close a client of :func:`local_client` and the cluster it started."""
    cluster = client.cluster
    try:
        client.close()
    finally:
        if cluster is not None:
            cluster.close()


def _run_serial(func, tasks, retries, bar):
    results, failures = [None] * len(tasks), []
    for i, args in enumerate(tasks):
        failed = False
        for attempt in range(1, retries + 2):
            try:
                results[i] = func(*args)
                break
            except Exception as exc:  # noqa: BLE001 - reported with the task
                if attempt <= retries:
                    continue
                failed = True
                failures.append(TaskFailure(
                    i, summarize_args(args), type(exc).__name__, _one_line(exc), attempt,
                    "".join(_traceback.format_exception(type(exc), exc, exc.__traceback__))))
        bar.update(failed=failed)
    return results, failures


def _run_client(client, func, tasks, retries, bar):
    from distributed import as_completed

    results, failures = [None] * len(tasks), []
    index, live = {}, {}
    name = getattr(func, "__name__", "task")
    tag = os.urandom(4).hex()
    try:
        for i, args in enumerate(tasks):
            fut = client.submit(_call, func, args, pure=False, retries=retries,
                                key=f"{name}-{tag}-{i}")
            index[fut.key] = i
            live[fut.key] = fut
        for fut in as_completed(list(live.values()), loop=client.loop):
            i = index[fut.key]
            try:
                # Fetch now: a result held only on a worker would be lost
                # (and recomputed) if that worker died later.
                results[i] = fut.result()
                failed = False
            except Exception as exc:  # noqa: BLE001 - the task's own exception
                failures.append(TaskFailure(i, summarize_args(tasks[i]), type(exc).__name__,
                                            _one_line(exc), retries + 1, _remote_tb(fut)))
                failed = True
            live.pop(fut.key, None)
            fut.release()
            bar.update(failed=failed)
    finally:
        if live:  # interrupted (Ctrl-C, lost scheduler): do not leave work behind
            try:
                client.cancel(list(live.values()))
            except Exception:  # noqa: BLE001 - best effort on the way out
                pass
    return results, failures


def _remote_tb(fut):
    try:
        tb = fut.traceback()
        return "".join(_traceback.format_tb(tb)) if tb is not None else ""
    except Exception:  # noqa: BLE001
        return ""


def _one_line(exc):
    return " ".join(str(exc).split())


# ---------------------------------------------------------- command line
def add_scheduler_options(parser, what="tasks"):
    """``--serial``, ``--scheduler ADDRESS``, ``--workers N`` and
    ``--no-progress`` for a study command (see :func:`scheduler_from_args`)."""
    g = parser.add_argument_group("parallel execution (dask.distributed)")
    x = g.add_mutually_exclusive_group()
    x.add_argument("--serial", action="store_true",
                   help=f"run the {what} one after the other in this process "
                        "(default: a local cluster with one worker process per core)")
    x.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="use an existing dask cluster, e.g. tcp://10.0.0.5:8786 "
                        "(`dask scheduler` + `dask worker ADDRESS`)")
    g.add_argument("--workers", metavar="N", type=int, default=None,
                   help="worker processes of the local cluster (default: one per core)")
    g.add_argument("--no-progress", dest="progress", action="store_false",
                   help="no progress bar on stderr")
    g.add_argument("--verbose", action="store_true",
                   help="show dask's own log messages (default: quiet; a failed task is "
                        "reported in one line)")
    return parser


def scheduler_from_args(args):
    """The ``scheduler`` argument of :func:`run_tasks` from the options of
    :func:`add_scheduler_options`."""
    if getattr(args, "serial", False):
        return SERIAL
    address = getattr(args, "scheduler", None)
    if address:
        if "://" not in address and ":" not in address:
            raise DistributedError(f"--scheduler {address!r}: allowed an address such as "
                                   "tcp://host:8786")
        return address
    workers = getattr(args, "workers", None)
    if workers is not None and workers < 1:
        raise DistributedError(f"--workers {workers}: allowed an integer >= 1")
    return None


@contextlib.contextmanager
def scheduler_session(args):
    """The ``scheduler`` of :func:`run_tasks` for the options of
    :func:`add_scheduler_options`, honouring ``--workers`` and
    ``--verbose``: with ``--workers N`` one local cluster of N workers,
    shared by every :func:`run_tasks` call of the command and closed on
    exit; otherwise what :func:`scheduler_from_args` gives."""
    set_verbose(bool(getattr(args, "verbose", False)))
    scheduler = scheduler_from_args(args)
    workers = getattr(args, "workers", None)
    if scheduler is None and workers is not None:
        client = local_client(workers)
        try:
            yield client
        finally:
            close_local(client)
    else:
        yield scheduler
