"""Fixed-step co-simulation master on fmpy's ``FMU2Slave``.

:class:`Master` runs a :class:`~orchestrator.system.System` (any FMI 2.0
co-simulation FMUs, Real connections) on the integer grid
``t_n = t0 + n h`` (never a running sum).

Before any FMU is instantiated, :func:`orchestrator.cosim.plan.build_plan`
checks the system (with the rules :func:`orchestrator.cosim.ssp.
validate_system` applies) and decides the order, the evaluation points and
the recording; the master then extracts, allocates and runs.

Initialization (the libcosim convention)
-----------------------------------------
Every FMU file is extracted once (instances of one file share the folder),
instantiated, ``setupExperiment(start, stop)``, ``enterInitializationMode``;
the component's ``parameters`` are set by name with the setter of the
variable's type (Real, Integer, Boolean, String, Enumeration; inputs may be
given initial values the same way), ``exitInitializationMode``.  Then the
outputs are read and copied to the connected inputs once: *start values,
then one output-to-input exchange*, as libcosim does.  With
``algorithm="gauss-seidel"`` that exchange is done in the sequential order
and the outputs of a direct-feedthrough FMU are read again after its inputs
are set, so the initial values are consistent along the loop.

Algorithms
----------
``jacobi``
    Pure parallel Jacobi, libcosim's fixed-step algorithm: every FMU steps
    ``[t_n, t_n + h]`` with the inputs of the last exchange; outputs are
    read after ``doStep``; then one exchange.  A direct-feedthrough output
    read after ``doStep`` still reflects the inputs held over the step, so
    a loop through it has a one-step delay.
``gauss-seidel``
    Sequential, in the order of the feedthrough graph: connection
    ``A.y -> B.u`` is *direct* when an output of ``B`` that is connected
    depends directly on ``u`` (``ModelStructure/Outputs``); the FMUs are
    topologically sorted on the direct edges (ties in system order), so the
    FMUs without direct feedthrough on connected inputs come first.  An FMU
    with direct feedthrough gets its inputs at ``t_n + h`` (its sources have
    already stepped) *after* its ``doStep``, and its outputs are read then,
    consistent with its current inputs: no artificial one-step delay.  A
    cycle of direct edges (an algebraic loop) is broken in system order and
    reported in ``info["algebraic_loops"]``, as is an FMU with a direct
    connection from its own output (a self-loop, which keeps its place).

Extrapolation
-------------
Each FMU holds its inputs over a step.  The value set before ``doStep`` is
the polynomial through the latest samples of each source output (degree 0,
1, 2 for ``none``, ``linear``, ``quadratic``), evaluated at the FMU's
*evaluation point* ``t_n + theta h``.  The samples are the source's
communication points; in Gauss-Seidel a source earlier in the order has
already produced its sample at ``t_n + h``, so its value is interpolated,
not extrapolated.  Degree 0 is sample-and-hold: the latest sample at or
before the evaluation point (with ``theta = 1`` in Gauss-Seidel this is
the classical "newest value" scheme; with ``theta < 1`` the value at
``t_n``, which is also libcosim's Jacobi input).

``theta`` per FMU (``evaluation_point``): 0.5 by default -- an FMU that
integrates its inputs held constant over the step (zero-order hold, like the
Suspension and the Tire) is second-order accurate when the held value is the
mid-step value.  An FMU that integrates an input otherwise says so in its
modelDescription (a ``shimmy-cosim`` tool annotation ``HeldInput`` on the
variable, :func:`held_input_points`); its ``theta`` is used for that
variable.

Input derivatives
-----------------
An FMU that declares ``canInterpolateInputs`` (the shipped Steering) gets
its inputs at the step start, ``theta = 0``, and, with ``linear`` or
``quadratic`` extrapolation, the derivatives of orders 1 .. degree of the
same polynomial at the step start through ``fmi2SetRealInputDerivatives``
(FMI 2.0, section 4.2.1): the FMU then follows the polynomial itself
instead of a held value.  In Gauss-Seidel the polynomial interpolates the
source's samples up to ``t_n + h``.  ``input_derivatives=False`` turns this
off (the FMU then gets held values at its evaluation points, as from a
master that sends no derivatives, e.g. libcosim).  The derivatives are sent
before every ``doStep`` (an FMU may forget them when the step ends).

The default is ``gauss-seidel`` + ``quadratic``; the measured accuracy of
every scheme on the shipped system is the README's accuracy table
(``benchmarks/accuracy_table.py``).

Multirate: a component with ``step_ratio = r`` steps every ``r`` base steps
with step ``r h``; others see its samples at its own communication points
(the polynomial uses the actual sample times).  The run length and the
output interval must be multiples of every macro step.

Recording and failures
----------------------
Selected outputs are recorded every ``output_interval`` (a multiple of the
step; another interval is refused with a :class:`MasterError`) into a
preallocated array.  With ``keep`` the rows stream instead: they go into a
block of ``RECORD_BLOCK`` rows, which is appended to a temporary CSV
(:class:`~orchestrator.cosim.result.CsvSpool`, in ``spool_dir``) whenever it
is full and when the run ends, however it ends; in memory stay only the
times and the ``keep`` columns (full rate, float64: 8 bytes per column and
row, so a summary or a spectrum computed from them is the one of the full
table).  The memory of a run then no longer grows with its length but for
those columns; the result's ``csv_file`` is the whole table.  The kept
columns are the recorded rows: with an ``output_interval`` above the step
they are sampled at that interval, without an anti-aliasing filter.

A recorded output with direct feedthrough is consistent with the inputs
at the recording time (``consistent_outputs``, default): an FMU that was
read before all its sources had stepped (Jacobi; in Gauss-Seidel the
Suspension, whose tie-rod forces depend on the tire forces and the column
torque that come later in the order) gets the newest samples as inputs at
the recording point and is read again, in the order of the direct outputs'
graph (within an algebraic loop only approximately: its members are read
against each other's values as read), and only where a recorded output
needs it.  Record only: the dynamics are
untouched for FMUs whose fmi2SetReal and fmi2GetReal have no side effects
(ours; an FMU that iterates events or warm-starts a solver on a get may
differ).  ``consistent_outputs=False`` records the values as read after
doStep, as libcosim's observers do.
:meth:`Result.write` writes the CSV in the
FMI cross-check form (first column ``"time"``, then ``"instance.variable"``)
and ``summary.json``, both atomically (temporary file + ``os.replace``).
When an FMU call fails (status discard, error or fatal; or an instance that
cannot be created) or a recorded output becomes non-finite, the run stops:
the result keeps the rows recorded so far (streamed ones included: the
last block is flushed whatever ended the run), ``complete`` is False and
``failure`` names the component, the time, the FMI function, the status and
the FMU's last log messages (captured through fmpy's logger callbacks).

Divergence
----------
An unstable coupling (too large a step for the scheme) makes the coupled
signals grow geometrically long before a value overflows.  Every output the
master reads (all of ``G``, not only the recorded ones) is watched; the
run stops as incomplete with a :class:`~orchestrator.cosim.result.
Divergence` when

* an output's magnitude exceeds its bound: ``bounds`` given by the caller
  (``instance.variable`` -> largest physically possible magnitude, e.g. far
  beyond a travel or several orders above the static loads), else the
  larger magnitude of the output's declared ``min``/``max``; or
* the running maximum ``M_k`` of ``|y|`` over windows of
  ``DIVERGENCE_WINDOW`` steps grows by more than ``DIVERGENCE_GROWTH`` in
  each of ``DIVERGENCE_STREAK`` consecutive windows, ``M_k > G M_{k-1}``,
  after the first ``DIVERGENCE_TRANSIENT`` windows (the start transient,
  where signals rise from their start values).  With the defaults a trip
  needs an amplification above ``4^(1/5) = 1.32`` per step sustained over
  20 steps (a growth by 256); a stable run's running maximum grows by such
  factors only right after it leaves zero (a response from rest rising
  like ``t^p`` grows by ``((k+1)/k)^p`` in window ``k``: four windows in a
  row above 4 need ``p > 4.8``).  The factor is a step-count criterion on
  purpose: a coupling instability amplifies per step, whatever the step.
  A slow (physical) instability is caught by the bounds only.

The check costs two numpy calls per step and one comparison per window.
``divergence=False`` turns it off.

Interrupts
----------
During :meth:`Master.run` SIGINT and SIGTERM (main thread only) only set a
flag, so no FMU (a pythonfmu FMU runs Python in this interpreter) sees a
``KeyboardInterrupt``; the loop stops before the next step, every FMU is
terminated and freed, and the result is incomplete with an
:class:`~orchestrator.cosim.result.Interruption` ("interrupted at t = ...
s").  The previous handlers are restored when ``run`` returns.

Performance
-----------
Value references are resolved once; inputs and outputs live in preallocated
numpy arrays (one block per FMU, written by one ``fmi2GetReal`` and read by
one ``fmi2SetReal`` per FMU and step, through fmpy's loaded ctypes
functions, without per-call array conversion); an input vector is a
weighted sum of gathered history samples with precomputed weights (four
numpy calls with ``out=``, weights recomputed only during the first steps
or with multirate); nothing is allocated per step except the floats of
``doStep``.  Each FMI call into a pythonfmu FMU has a fixed cost at the
C/Python boundary, so the number of calls per step (Gauss-Seidel: set,
doStep, set again and get for each direct-feedthrough FMU) bounds the
real-time factor of any host driving these FMUs; ``benchmarks/run.py``
measures it.
"""

from __future__ import annotations

import ctypes
import math
import os
import shutil
import signal
import sys
import tempfile
import threading
import time as _time
from collections import deque

import numpy as np

from orchestrator.cosim.files import atomic_write_text  # noqa: F401 - re-exported for callers
from orchestrator.cosim.model_description import ModelDescriptionError, read_model_description
from orchestrator.cosim.plan import (  # noqa: F401 - re-exported for callers
    ALGORITHMS,
    DEFAULT_EVALUATION_POINT,
    EXTRAPOLATIONS,
    MasterError,
    Plan,
    UnitPlan,
    build_plan,
    gauss_seidel_order,
    held_input_points,
)
from orchestrator.cosim.result import (  # noqa: F401 - re-exported
    CsvSpool,
    Divergence,
    Failure,
    Interruption,
    Result,
    write_csv,
)
from orchestrator.cosim.system import System

__all__ = ["Master", "MasterError", "Result", "Failure", "Divergence", "Interruption",
           "simulate", "ALGORITHMS",
           "EXTRAPOLATIONS", "DEFAULT_ALGORITHM", "DEFAULT_EXTRAPOLATION",
           "held_input_points", "DEFAULT_EVALUATION_POINT", "write_csv",
           "atomic_write_text", "gauss_seidel_order"]

#: The default scheme: the most accurate combination that stays stable
#: (the README's accuracy table).
DEFAULT_ALGORITHM = "gauss-seidel"
DEFAULT_EXTRAPOLATION = "quadratic"

# An FMU states where a held input should be sampled with a tool annotation
# (ANNOTATION_TOOL, "shimmy-cosim"; fmus.framework.variables.Var.evaluation_point),
# read by orchestrator.cosim.plan.held_input_points():
#
#     <ScalarVariable name="column_angle" causality="input" ...>
#       <Real .../>
#       <Annotations><Tool name="shimmy-cosim">
#         <HeldInput evaluationPoint="0.0"/>
#       </Tool></Annotations>
#     </ScalarVariable>
#
# The shipped Steering asks 0 for column_angle and 0.5 for column_rate (used
# only without input derivatives): it integrates the column motion as
# angle + rate * tau from the step start.

_STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")
_HIST = 3  # samples kept per output (quadratic extrapolation needs 3)

#: Growth criterion of the divergence check (module docstring, "Divergence"):
#: window [steps], growth factor per window, consecutive windows, windows of
#: the start transient that are not judged.
DIVERGENCE_WINDOW = 5
DIVERGENCE_GROWTH = 4.0
DIVERGENCE_STREAK = 4
DIVERGENCE_TRANSIENT = 4

#: Rows of the recording block of a streamed run (module docstring,
#: "Recording and failures"): large enough that formatting and writing a
#: block costs little per row, small enough (~0.4 MB for the shipped
#: system's 48 outputs) not to matter in memory.
RECORD_BLOCK = 1024


class _Diverged(Exception):
    def __init__(self, t, variable, value):
        super().__init__(variable)
        self.t, self.variable, self.value = t, variable, value


class _Interrupted(Exception):
    def __init__(self, t, signum):
        super().__init__(signum)
        self.t, self.signum = t, signum


class _Fail(Exception):
    def __init__(self, unit, function, status, t, message=""):
        super().__init__(function)
        self.unit, self.function, self.status, self.t, self.message = \
            unit, function, status, t, message


def _check(st, u, function, t):
    """Raise :class:`_Fail` for an FMI status worse than warning (outside
    the step loop, which tests ``st > 1`` inline)."""
    if isinstance(st, int) and st > 1:
        raise _Fail(u, function, _STATUS[st] if st < 6 else str(st), t)


# ------------------------------------------------------------------ helpers
def _lagrange(ts, tau, degree):
    """Weights of the samples ``ts`` (newest first) for the value at
    ``tau``: Lagrange polynomial through the newest ``degree + 1`` samples;
    degree 0 is sample-and-hold (newest sample at or before ``tau``)."""
    m = len(ts)
    w = np.zeros(_HIST)
    if m == 0:
        return w
    if degree == 0:
        eps = 1e-9 * max(1.0, abs(tau))
        for i, ti in enumerate(ts):
            if ti <= tau + eps:
                w[i] = 1.0
                return w
        w[m - 1] = 1.0
        return w
    k = min(degree + 1, m)
    for i in range(k):
        li = 1.0
        for j in range(k):
            if j != i:
                li *= (tau - ts[j]) / (ts[i] - ts[j])
        w[i] = li
    return w


def _taylor_weights(ts, tau, degree, scale):
    """Weights of the samples ``ts`` (newest first) for the derivatives of
    orders ``1 .. degree`` at ``tau`` of the polynomial through the newest
    ``degree + 1`` samples (fewer while the history fills up: the orders it
    cannot resolve get zero weights).  ``scale`` [s] (the step) only
    conditions the solve.  Returns shape ``(degree, _HIST)``."""
    w = np.zeros((degree, _HIST))
    k = min(degree + 1, len(ts))
    if k < 2:
        return w
    s = (np.asarray(ts[:k], float) - tau) / scale
    # p(t) = sum_d c_d (t - tau)^d / d!  =>  c = M^-1 p(ts)
    M = np.array([[si ** d / math.factorial(d) for d in range(k)] for si in s])
    inv = np.linalg.inv(M)
    for d in range(1, k):
        w[d - 1, :k] = inv[d] / scale ** d
    return w


#: Instance name -> message deque.  fmpy's logger proxy (which formats the
#: variadic message) keeps one global callback, so every instance's messages
#: go through one dispatcher keyed by the instance name.
_LOG_SINKS = {}
_LOGGER = None


def _dispatch_log(component, instance, status, category, message):
    try:
        name = instance.decode(errors="replace") if instance else ""
        text = message.decode(errors="replace") if message else ""
    except Exception:  # noqa: BLE001 - never raise into the FMU
        return
    sink = _LOG_SINKS.get(name)
    if sink is not None:
        label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        sink.append(f"[{label}] {text}")


def _pick_message(log):
    """The most telling log line: the last error, else the last line."""
    for line in reversed(log):
        if line.startswith("[error] "):
            return line[len("[error] "):]
    return log[-1] if log else ""


def _raw(fmu, name):
    """fmpy's ctypes function ``name`` (returns the status; fmpy >= 0.3.2x
    keeps them in ``_functions``), else fmpy's checked wrapper."""
    funcs = getattr(fmu, "_functions", None)
    if funcs and name in funcs:
        return funcs[name]
    return getattr(fmu, name)


class _Unit:
    """Run-time side of one FMU instance: its :class:`~orchestrator.cosim.plan.
    UnitPlan` (``plan``), the FMU and its functions, and its slices of the
    master's arrays.  ``ratio`` .. ``src_cols`` are copies of plan fields
    read in the step loop (an attribute of a slot is cheaper than a chain)."""

    __slots__ = ("plan", "name", "path", "fmu", "log", "callbacks", "instantiated", "c",
                 "set_real", "get_real", "do_step", "set_der",
                 # plan fields read in the step loop
                 "ratio", "n_in", "n_out", "interp", "post_set", "skip_pre", "src_cols",
                 # exchange buffers and history
                 "g0", "g1", "g2", "g0_ptr", "u", "u_ptr", "in_vr", "out_vr", "T", "count",
                 "groups", "W", "idx3", "tmp", "tmp_flat", "tmp_rows",
                 # input derivatives
                 "Wd", "du", "du_ptr", "der_vr", "der_order", "n_der", "tmp_d",
                 # consistent recording
                 "rf_ptr", "rf_u", "rf_uptr")

    def __init__(self, plan: UnitPlan, path: str):
        self.plan = plan
        self.name = plan.name
        self.path = path
        self.fmu = None
        self.instantiated = False
        self.log = deque(maxlen=50)
        self.ratio, self.n_in, self.n_out = plan.ratio, plan.n_in, plan.n_out
        self.interp, self.post_set, self.skip_pre = plan.interp, plan.post_set, plan.skip_pre
        self.src_cols = plan.src_cols
        self.n_der = 0
        self.T = [None] * _HIST
        self.count = 0

    # static plan data, for messages and run information
    comp = property(lambda self: self.plan.comp)
    md = property(lambda self: self.plan.md)
    in_names = property(lambda self: self.plan.in_names)
    in_src = property(lambda self: self.plan.in_src)
    out_names = property(lambda self: self.plan.out_names)
    theta = property(lambda self: self.plan.theta)
    dft = property(lambda self: self.plan.dft)
    rf_names = property(lambda self: self.plan.rf_names)

    def allocate(self, G: np.ndarray, U: np.ndarray, off: int, degree: int) -> None:
        """Views of the exchange arrays ``G`` (history x outputs) and ``U``
        (inputs, this unit's from ``off``), value references and the
        weight buffers."""
        dptr = ctypes.POINTER(ctypes.c_double)
        p = self.plan
        a, b = p.col0, p.col0 + p.n_out
        self.g0, self.g1, self.g2 = G[0, a:b], G[1, a:b], G[2, a:b]
        self.g0_ptr = self.g0.ctypes.data_as(dptr)
        self.u = U[off:off + p.n_in]
        self.u_ptr = self.u.ctypes.data_as(dptr)
        var = p.md.variables
        self.in_vr = (ctypes.c_uint * max(p.n_in, 1))(
            *[var[n].value_reference for n in p.in_names])
        self.out_vr = (ctypes.c_uint * max(p.n_out, 1))(
            *[var[n].value_reference for n in p.out_names])
        if p.interp:
            # derivatives of orders 1..degree of every input, one call
            self.n_der = degree * p.n_in
            self.Wd = np.zeros((degree, _HIST, p.n_in))
            self.tmp_d = np.zeros((_HIST, p.n_in))
            self.du = np.zeros(self.n_der)
            self.du_ptr = self.du.ctypes.data_as(dptr)
            self.der_vr = (ctypes.c_uint * self.n_der)(*(list(self.in_vr[:p.n_in]) * degree))
            self.der_order = (ctypes.c_int * self.n_der)(
                *[d + 1 for d in range(degree) for _ in range(p.n_in)])
        nGc = G.shape[1]
        self.idx3 = np.concatenate([k * nGc + p.src_cols for k in range(_HIST)]) \
            .astype(np.intp)
        self.W = np.zeros((_HIST, p.n_in))
        self.tmp = np.zeros((_HIST, p.n_in))
        self.tmp_flat = self.tmp.reshape(-1)
        self.tmp_rows = tuple(self.tmp)

    def allocate_refresh(self, G_rec: np.ndarray) -> None:
        """Buffers of the re-read at a recording point (into ``G_rec``)."""
        dptr = ctypes.POINTER(ctypes.c_double)
        p = self.plan
        self.rf_ptr = G_rec[p.col0:p.col0 + p.n_out].ctypes.data_as(dptr)
        self.rf_u = np.zeros(p.n_in)
        self.rf_uptr = self.rf_u.ctypes.data_as(dptr)


def _kept(keep: list, columns: list) -> list:
    """The ``keep`` names (each once, in the given order), all recorded
    outputs; raises :class:`MasterError`."""
    names = list(dict.fromkeys(keep))
    unknown = [n for n in names if n not in columns]
    if unknown:
        raise MasterError(f"keep: {', '.join(unknown)}: not a recorded output")
    return names


def _read_models(system) -> tuple[dict, dict]:
    """Component name -> ModelDescription, and -> absolute FMU path (each
    file read once); raises :class:`MasterError`."""
    mds, sources, by_src = {}, {}, {}
    for comp in system.components:
        if comp.name in mds:
            raise MasterError(f"duplicate component name {comp.name!r}")
        src = os.path.abspath(os.fspath(comp.source))
        if src not in by_src:
            if not os.path.exists(src):
                raise MasterError(f"component {comp.name!r}: FMU {src!r} not found")
            try:
                md = read_model_description(src)
            except ModelDescriptionError as exc:
                raise MasterError(f"component {comp.name!r}: cannot read {src!r}: "
                                  f"{exc}") from None
            if not md.co_simulation:
                raise MasterError(f"component {comp.name!r}: {src!r} is not a "
                                  "co-simulation FMU")
            by_src[src] = md
        mds[comp.name], sources[comp.name] = by_src[src], src
    return mds, sources


# ------------------------------------------------------------------ master
class Master:
    """Fixed-step co-simulation of a :class:`~orchestrator.system.System`.

    Parameters
    ----------
    system : System
    step : float, optional
        Base communication step [s] (default: the system's experiment).
    start_time, stop_time : float, optional
        Default: the system's experiment.
    algorithm : ``"jacobi"`` or ``"gauss-seidel"``
    extrapolation : ``"none"``, ``"linear"`` or ``"quadratic"``
    evaluation_point : float or dict, optional
        ``theta`` (fraction of the step) where the held inputs of an FMU are
        evaluated: one value for all, or ``instance.variable`` or instance
        name -> value (others: the FMU's ``HeldInput`` annotation, see
        :func:`held_input_points`, else 0.5).
    outputs : list of str, optional
        ``instance.variable`` to record (default: every Real output).
    output_interval : float, optional
        Recording interval (default: the step, or the longest macro step
        with multirate); a multiple of it.
    unzip_dir : str, optional
        Folder to extract the FMUs into (default: a temporary folder,
        removed by :meth:`close`).
    order : list of str, optional
        Gauss-Seidel order override (default: from the feedthrough graph;
        for experiments -- steering before suspension diverges at 1 ms).
    input_derivatives : bool, optional
        True (default): an FMU that declares ``canInterpolateInputs`` gets
        its inputs at the step start and, with ``linear`` or ``quadratic``
        extrapolation, their time derivatives there from the same
        polynomial (``fmi2SetRealInputDerivatives``); its inputs have no
        evaluation point.  False: it is treated like any other FMU.
    consistent_outputs : bool, optional
        True (default): a recorded output with direct feedthrough is read
        after its FMU got the inputs of the recording time (see "Recording
        and failures"); False: as read after ``doStep`` (libcosim's
        observer values).
    bounds : dict, optional
        ``instance.variable`` -> largest magnitude the output can reach in
        a sound run [its unit]; beyond it the run stops as diverged (others:
        the output's declared ``min``/``max``, else unbounded; see
        "Divergence").
    divergence : bool, optional
        True (default): watch the outputs for divergence.
    keep : list of str, optional
        Stream the recording (see "Recording and failures") and hold in
        memory only these recorded outputs (``instance.variable``, e.g. what
        a summary needs); the others are in the result's ``csv_file``.
        Default None: every recorded output in memory, nothing streamed.
    spool_dir : str, optional
        Folder of the streamed CSV's temporary folder (default: the system's
        temporary folder); on the result folder's file system
        :meth:`Result.write` links the file instead of copying it.
    """
    def __init__(self, system: System, step: float | None = None,
                 start_time: float | None = None, stop_time: float | None = None,
                 algorithm: str = DEFAULT_ALGORITHM, extrapolation: str = DEFAULT_EXTRAPOLATION,
                 evaluation_point=None, outputs: list | None = None,
                 output_interval: float | None = None, unzip_dir: str | None = None,
                 order: list | None = None, input_derivatives: bool = True,
                 consistent_outputs: bool = True, bounds: dict | None = None,
                 divergence: bool = True, keep: list | None = None,
                 spool_dir: str | os.PathLike | None = None):
        self._closed = True  # nothing to close until the FMUs are extracted
        self.system = system
        mds, sources = _read_models(system)
        plan = build_plan(system, mds, step=step, start_time=start_time,
                          stop_time=stop_time, algorithm=algorithm,
                          extrapolation=extrapolation, evaluation_point=evaluation_point,
                          outputs=outputs, output_interval=output_interval, order=order,
                          input_derivatives=input_derivatives,
                          consistent_outputs=consistent_outputs)
        self.plan: Plan = plan
        self.h, self.t0, self.t_end, self.n_steps = plan.h, plan.t0, plan.t_end, plan.n_steps
        self.algorithm, self.extrapolation = plan.algorithm, plan.extrapolation
        self.degree, self.lcm, self.loops = plan.degree, plan.lcm, plan.loops
        self.columns, self.rec_cols = plan.columns, plan.rec_cols
        self.stride, self.output_interval = plan.stride, plan.output_interval
        self.keep = None if keep is None else _kept(keep, self.columns)
        self.spool_dir = spool_dir
        self._own_dir = unzip_dir is None
        self.units = []
        self._unzip_root = unzip_dir or tempfile.mkdtemp(prefix="shimmy-master-")
        self._closed = False
        try:
            folders = self._extract(sources)
            self.units = [_Unit(p, folders[sources[p.name]]) for p in plan.units]
            self.by_name = {u.name: u for u in self.units}
            self.order = [self.by_name[n] for n in plan.order]
            self.refresh = [self.by_name[n] for n in plan.refresh]
            self._allocate()
            self._watch_table(bounds or {}, divergence)
        except BaseException:
            # an unreadable archive, a bad bound, Ctrl-C: nothing to keep
            self.close()
            raise
        self._wall = 0.0
        self._stop = [0]  # the signal number once SIGINT/SIGTERM arrived

    def _extract(self, sources):
        """Absolute FMU path -> folder: each file extracted once (instances
        of one file share the folder); an FMU folder is used as it is."""
        import fmpy

        folders = {}
        for src in dict.fromkeys(sources.values()):
            folders[src] = src if os.path.isdir(src) else fmpy.extract(
                src, os.path.join(self._unzip_root, f"fmu{len(folders)}"))
        return folders

    def _allocate(self):
        """The exchange arrays G (history x outputs) and U (inputs), each
        unit's views and buffers, and the recording arrays."""
        self.nG = self.plan.n_cols
        self.G = np.zeros((_HIST, max(self.nG, 1)))
        self.g = self.G.reshape(-1)
        self.U = np.zeros(max(self.plan.n_inputs, 1))
        off = 0
        for u in self.units:
            u.allocate(self.G, self.U, off, self.degree)
            off += u.n_in
        for u in self.units:
            u.groups = [(self.by_name[s], th, rows, cols) for s, th, rows, cols in u.plan.groups]
        self.G_rec = np.zeros(max(self.nG, 1))
        for u in self.refresh:
            u.allocate_refresh(self.G_rec)
        n_rows = self.n_steps // self.stride + 1
        self.rec_t = np.zeros(n_rows)
        if self.keep is None:
            self.rec = np.zeros((n_rows, len(self.columns)))
        else:
            # a block of rows (the recording streams) and the kept columns
            self.rec = np.zeros((min(n_rows, RECORD_BLOCK), len(self.columns)))
            self.kept = np.zeros((n_rows, len(self.keep)))
            self.keep_idx = np.array([self.columns.index(c) for c in self.keep],
                                     dtype=np.intp)
        self.rows = 0     # rows recorded
        self.flushed = 0  # rows already in the spool (the block holds the rest)
        self.spool = None

    def _watch_table(self, bounds: dict, enabled: bool) -> None:
        """Names and magnitude bounds of the columns of ``G`` and the
        buffers of the divergence check (module docstring, "Divergence")."""
        n = self.G.shape[1]
        names = [""] * n
        limit = np.full(n, np.inf)
        for u in self.units:
            for i, name in enumerate(u.out_names):
                j = u.plan.col0 + i
                names[j] = f"{u.name}.{name}"
                v = u.md.variables[name]
                declared = [abs(x) for x in (v.min, v.max) if x is not None]
                if declared:
                    limit[j] = max(declared)
        unknown = sorted(set(bounds) - set(names))
        if unknown:
            raise MasterError(f"bounds for {', '.join(unknown)}: not an output of the "
                              "system")
        for name, b in bounds.items():
            b = float(b)
            if not b > 0:
                raise MasterError(f"bound of {name} must be > 0, not {b!r}")
            limit[names.index(name)] = b
        self.watch = enabled
        self.watch_names, self.watch_limit = names, limit
        self.w_abs = np.zeros(n)       # |G[0]| of the step
        self.w_max = np.zeros(n)       # max |y| in the current window
        self.w_run = np.zeros(n)       # running max up to the previous window
        self.w_streak = np.zeros(n, dtype=np.int64)
        self.w_count = 0               # windows judged so far

    def _judge(self, t: float) -> None:
        """End of a window: raise :class:`_Diverged` if a bound is exceeded
        or the running maximum grew too fast for too long."""
        win, run = self.w_max, self.w_run
        over = win > self.watch_limit
        if over.any():
            j = int(np.argmax(over))
            raise _Diverged(t, self.watch_names[j], float(win[j]))
        self.w_count += 1
        if self.w_count > DIVERGENCE_TRANSIENT:
            grew = win > DIVERGENCE_GROWTH * run
            self.w_streak[:] = np.where(grew, self.w_streak + 1, 0)
            tripped = self.w_streak >= DIVERGENCE_STREAK
            if tripped.any():
                j = int(np.argmax(np.where(tripped, win, -1.0)))
                raise _Diverged(t, self.watch_names[j], float(win[j]))
        np.maximum(run, win, out=run)
        win[:] = 0.0

    # ------------------------------------------------------------ public
    @property
    def info(self) -> dict:
        """The run information (the content of summary.json, without the
        figures of the run itself)."""
        return {"system": self.system.name, "algorithm": self.algorithm,
                "extrapolation": self.extrapolation, "step": self.h,
                "start_time": self.t0, "stop_time": self.t_end,
                "output_interval": self.output_interval,
                "order": [u.name for u in self.order],
                "evaluation_point": {f"{u.name}.{n}": th for u in self.units if not u.interp
                                     for n, th in zip(u.in_names, u.theta)},
                "input_derivatives": {u.name: self.degree for u in self.units if u.interp},
                "consistent_outputs": {u.name: u.rf_names for u in self.refresh},
                "step_ratio": {u.name: u.ratio for u in self.units},
                "direct_feedthrough": [u.name for u in self.units if u.dft],
                "algebraic_loops": list(self.loops),
                "wall_time_s": self._wall}

    def run(self, progress: bool = False) -> Result:
        """Initialize and run to the stop time; returns a :class:`Result`
        (``complete`` False with ``failure`` when an FMU failed, the run
        diverged or SIGINT/SIGTERM arrived)."""
        t_wall = _time.perf_counter()
        failure = None
        n_done = 0
        previous = self._install_handlers()
        try:
            try:
                self._open_spool()
                self._initialize()
                n_done = self._loop(progress)
            except _Fail as f:
                failure = self._fmu_failure(f)
                if self._stop[0]:
                    # the FMU failed because of the signal (e.g. an FMU that
                    # got it itself): report the interrupt, not its error
                    failure = Interruption("", f.t, f.function, "interrupted", "", [],
                                           signal=self._stop[0])
            except _Diverged as d:
                other = "gauss-seidel" if self.algorithm == "jacobi" else "jacobi"
                failure = Divergence("", d.t, "", "diverged", "", [], variable=d.variable,
                                     value=d.value,
                                     hint=f"try a smaller --step or --algorithm {other}")
            except (_Interrupted, KeyboardInterrupt) as exc:
                t = exc.t if isinstance(exc, _Interrupted) else self._now
                sig = exc.signum if isinstance(exc, _Interrupted) else int(signal.SIGINT)
                failure = Interruption("", t, "", "interrupted", "", [], signal=sig)
            # the rows of the last block, whatever ended the run
            failure = self._close_spool(failure)
        except BaseException:
            if self.spool is not None:
                self.spool.remove()
            raise
        finally:
            self._restore_handlers(previous)
            self._wall = _time.perf_counter() - t_wall
            if progress:
                sys.stderr.write("\n")
            self.close()
        info = self.info
        info["steps_done"] = n_done
        info["real_time_factor"] = (n_done * self.h / self._wall) if self._wall > 0 else None
        r = self.rows
        if self.spool is None:
            return Result(self.rec_t[:r].copy(), list(self.columns), self.rec[:r].copy(),
                          failure is None, failure, info)
        return Result(self.rec_t[:r].copy(), list(self.columns), self.kept[:r].copy(),
                      failure is None, failure, info, kept=list(self.keep),
                      csv_file=self.spool.path)

    def _open_spool(self) -> None:
        """The streamed CSV of a run with ``keep``; raises MasterError."""
        if self.keep is None:
            return
        try:
            self.spool = CsvSpool(self.columns, self.spool_dir)
        except OSError as exc:
            raise MasterError(f"cannot create the recording file in "
                              f"{self.spool_dir or tempfile.gettempdir()}: {exc}") from None

    def _flush(self, t: float) -> None:
        """Append the block's rows to the spool; raises :class:`_Fail`."""
        n = self.rows - self.flushed
        try:
            self.spool.append(self.rec_t[self.flushed:self.rows], self.rec[:n])
        except OSError as exc:
            raise _Fail(None, "recording", "error", t,
                        f"cannot write {self.spool.path}: {exc}") from None
        self.flushed = self.rows

    def _close_spool(self, failure: Failure | None) -> Failure | None:
        """Flush the last rows and close the spool; returns the failure of
        the run (a write error if the run had none)."""
        if self.spool is None:
            return failure
        try:
            self._flush(self._now)
            self.spool.close()
        except (_Fail, OSError) as exc:
            if failure is None:
                failure = self._fmu_failure(exc) if isinstance(exc, _Fail) else Failure(
                    "?", self._now, "recording", "error", str(exc), [])
        return failure

    @property
    def _now(self) -> float:
        """The last recorded time [s] (the start time before any record)."""
        return float(self.rec_t[self.rows - 1]) if self.rows else self.t0

    def _fmu_failure(self, f: _Fail) -> Failure:
        log = list(f.unit.log) if f.unit is not None else []
        msg = f.message or _pick_message(log)
        if f.unit is not None and f.unit.n_in and f.function.startswith("fmi2SetReal"):
            sent = f.unit.rf_u if f.function.endswith("(recording)") else f.unit.u
            bad = [f"{name} = {x!r} from {src}.{var}" for name, x, (src, var)
                   in zip(f.unit.in_names, sent.tolist(), f.unit.in_src)
                   if not math.isfinite(x)]
            if bad:
                msg += f" (non-finite coupling input {', '.join(bad[:3])})"
        return Failure(f.unit.name if f.unit is not None else "?", f.t, f.function,
                       f.status, msg, log)

    def _install_handlers(self) -> dict:
        """SIGINT and SIGTERM set ``self._stop`` for the duration of
        :meth:`run` (signal handlers exist only in the main thread);
        returns the previous handlers."""
        if threading.current_thread() is not threading.main_thread():
            return {}
        stop = self._stop

        def handler(signum, frame):  # noqa: ARG001 - signal handler signature
            if not stop[0]:
                stop[0] = signum

        previous = {}
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, handler)
        return previous

    @staticmethod
    def _restore_handlers(previous: dict) -> None:
        for sig, h in previous.items():
            signal.signal(sig, h if h is not None else signal.SIG_DFL)

    def close(self) -> None:
        """Terminate and free every instance; remove the extracted FMUs."""
        if self._closed:
            return
        self._closed = True
        for u in self.units:
            if u.fmu is None:
                continue
            try:
                if u.instantiated:
                    try:
                        u.fmu.terminate()
                    except Exception:  # noqa: BLE001 - already in an error state
                        pass
                    u.fmu.freeInstance()
                else:
                    u.fmu.freeLibrary()
            except Exception:  # noqa: BLE001
                pass
            u.fmu = None
            if _LOG_SINKS.get(u.name) is u.log:
                del _LOG_SINKS[u.name]
        if self._own_dir:
            shutil.rmtree(self._unzip_root, ignore_errors=True)

    # ----------------------------------------------------------- private
    def _instantiate(self, u):
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )
        from fmpy.logging import addLoggerProxy

        global _LOGGER
        if _LOGGER is None:
            _LOGGER = fmi2CallbackLoggerTYPE(_dispatch_log)
        _LOG_SINKS[u.name] = u.log
        cb = fmi2CallbackFunctions()
        cb.logger = _LOGGER
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(ctypes.byref(cb))
        u.callbacks = cb  # kept alive with the unit
        u.fmu = FMU2Slave(guid=u.md.guid, unzipDirectory=u.path,
                          modelIdentifier=u.md.model_identifier,
                          instanceName=u.name)
        try:
            u.fmu.instantiate(loggingOn=True, callbacks=cb)
        except Exception as exc:  # noqa: BLE001 - NULL instance
            raise _Fail(u, "fmi2Instantiate", "error", self.t0, str(exc)) from None
        u.instantiated = True
        u.set_real = _raw(u.fmu, "fmi2SetReal")
        u.get_real = _raw(u.fmu, "fmi2GetReal")
        u.do_step = _raw(u.fmu, "fmi2DoStep")
        u.set_der = _raw(u.fmu, "fmi2SetRealInputDerivatives") if u.interp else None
        u.c = u.fmu.component

    def _call(self, u, function, func, *args, t=None):
        from fmpy.fmi1 import FMICallException
        t = self.t0 if t is None else t
        try:
            st = func(*args)
        except FMICallException as exc:
            raise _Fail(u, function, _STATUS[exc.status] if exc.status < 6 else "?", t,
                        "") from None
        _check(st, u, function, t)
        return st

    def _set_value(self, u, name, value):
        v = u.md.variables[name]
        vr = [v.value_reference]
        f = u.fmu
        what = f"{v.type} {name} = {value!r}"
        if v.type == "Real":
            self._call(u, f"fmi2SetReal({what})", f.setReal, vr, [float(value)])
        elif v.type in ("Integer", "Enumeration"):
            self._call(u, f"fmi2SetInteger({what})", f.setInteger, vr, [int(value)])
        elif v.type == "Boolean":
            if isinstance(value, str):
                value = value.strip().lower() in ("1", "true", "yes")
            self._call(u, f"fmi2SetBoolean({what})", f.setBoolean, vr, [bool(value)])
        elif v.type == "String":
            self._call(u, f"fmi2SetString({what})", f.setString, vr, [str(value)])
        else:
            raise _Fail(u, "set", "error", self.t0, f"{name}: unsupported type {v.type}")

    def _initialize(self):
        for u in self.units:
            self._instantiate(u)
            self._check_stop(self.t0)
        for u in self.units:
            self._check_stop(self.t0)
            f = u.fmu
            self._call(u, "fmi2SetupExperiment", f.setupExperiment, None, self.t0, self.t_end)
            self._call(u, "fmi2EnterInitializationMode", f.enterInitializationMode)
            for name, value in u.comp.parameters.items():
                self._set_value(u, name, value)
            self._call(u, "fmi2ExitInitializationMode", f.exitInitializationMode)
        # outputs at t0 with the start values, then one exchange
        for u in self.units:
            self._get(u, self.t0)
            u.T[0] = self.t0
            u.count = 1
        gs = self.algorithm == "gauss-seidel"
        for u in self.order:
            if u.n_in:
                np.take(self.G[0], u.src_cols, out=u.u)
                self._call(u, "fmi2SetReal", u.set_real, u.c, u.in_vr, u.n_in, u.u_ptr)
                if gs and u.dft:
                    self._get(u, self.t0)
        self._record(self.t0)

    def _check_stop(self, t):
        if self._stop[0]:
            raise _Interrupted(t, self._stop[0])

    def _get(self, u, t):
        if u.n_out:
            _check(u.get_real(u.c, u.out_vr, u.n_out, u.g0_ptr), u, "fmi2GetReal", t)

    def _record(self, t):
        i = self.rows - self.flushed
        row = self.rec[i]
        if self.refresh:
            g = self.G_rec
            g[:] = self.G[0]
            for u in self.refresh:
                g.take(u.src_cols, out=u.rf_u)
                _check(u.set_real(u.c, u.in_vr, u.n_in, u.rf_uptr), u,
                       "fmi2SetReal (recording)", t)
                _check(u.get_real(u.c, u.out_vr, u.n_out, u.rf_ptr), u,
                       "fmi2GetReal (recording)", t)
                if u.skip_pre:
                    # it steps next with the inputs it holds: give it back
                    # the post-step values the loop would have left there
                    _check(u.set_real(u.c, u.in_vr, u.n_in, u.u_ptr), u, "fmi2SetReal", t)
        else:
            g = self.G[0]
        g.take(self.rec_cols, out=row)
        self.rec_t[self.rows] = t
        self.rows += 1
        if self.spool is not None:
            row.take(self.keep_idx, out=self.kept[self.rows - 1])
            if i + 1 == len(self.rec):
                self._flush(t)
        # The sum is non-finite if an entry is (NaN, inf), or if finite
        # entries near 1e308 overflow it: the entries decide then.  row . row
        # would be cheaper but overflows (and warns) already from 1e154.
        if not math.isfinite(float(np.add.reduce(row))):
            bad = [c for c, x in zip(self.columns, row.tolist()) if not math.isfinite(x)]
            if bad:
                name = bad[0]
                raise _Fail(self.by_name.get(name.split(".", 1)[0]), "fmi2GetReal", "error", t,
                            f"output {name} is not finite "
                            f"({row[self.columns.index(name)]!r})")

    def _coefficients(self, u, t, hj):
        """Fill the sample weights ``u.W`` (and ``u.Wd`` of the derivatives)
        for the step ``[t, t + hj]``."""
        for s, theta, rows, _cols in u.groups:
            w = _lagrange(s.T[:s.count], t + theta * hj, self.degree)
            for k in range(_HIST):
                u.W[k, rows] = w[k]
            if u.interp:
                u.Wd[:, :, rows] = _taylor_weights(s.T[:s.count], t, self.degree,
                                                   hj)[:, :, None]

    @staticmethod
    def _derivatives(u, g):
        """``u.du[d n + i] = sum_k Wd[d, k, i] * G[k, col_i]`` without
        allocation."""
        g.take(u.idx3, out=u.tmp_flat)
        n = u.n_in
        for d in range(u.Wd.shape[0]):
            np.multiply(u.tmp, u.Wd[d], out=u.tmp_d)
            out = u.du[d * n:(d + 1) * n]
            np.add(u.tmp_d[0], u.tmp_d[1], out=out)
            np.add(out, u.tmp_d[2], out=out)

    @staticmethod
    def _inputs(u, g):
        """``u.u[i] = sum_k W[k, i] * G[k, col_i]`` without allocation."""
        g.take(u.idx3, out=u.tmp_flat)
        np.multiply(u.tmp, u.W, out=u.tmp)
        t0, t1, t2 = u.tmp_rows  # (t0 + t1) + t2: what add.reduce(axis=0) computes
        out = u.u
        np.add(t0, t1, out=out)
        np.add(out, t2, out=out)

    # One function on purpose (~90 lines): the step loop keeps its state in
    # locals and calls nothing per FMU and step but the FMI functions and
    # the numpy kernels; a helper call per FMU and step would cost more than
    # a pythonfmu FMU's doStep of a small model.
    def _loop(self, progress):
        h, t0, N = self.h, self.t0, self.n_steps
        order = self.order
        jacobi = self.algorithm == "jacobi"
        static = self.lcm == 1
        stride = self.stride
        g = self.g
        G0 = self.G[0]
        take, inputs = G0.take, self._inputs
        bar = _Progress(N) if progress else None
        pstep = max(1, N // 200)
        from fmpy.fmi1 import FMICallException
        stop = self._stop
        watch, W = self.watch, DIVERGENCE_WINDOW
        w_abs, w_max = self.w_abs, self.w_max
        n = 0
        u = None
        try:
            for n in range(N):
                t = t0 + n * h
                if stop[0]:
                    raise _Interrupted(t, stop[0])
                warm = n < _HIST or not static
                if jacobi:
                    # every input from the last exchange, before any FMU steps
                    for u in order:
                        if n % u.ratio == 0 and u.n_in:
                            if warm:
                                self._coefficients(u, t, u.ratio * h)
                            inputs(u, g)
                            if u.interp:
                                self._derivatives(u, g)
                for u in order:
                    r = u.ratio
                    if n % r:
                        continue
                    hj = r * h
                    c = u.c
                    if u.n_in and not u.skip_pre:
                        if not jacobi:
                            if warm:
                                self._coefficients(u, t, hj)
                            inputs(u, g)
                        st = u.set_real(c, u.in_vr, u.n_in, u.u_ptr)
                        if st > 1:
                            raise _Fail(u, "fmi2SetReal", _STATUS[st], t)
                    if u.interp:
                        if not jacobi:
                            if warm and u.skip_pre:
                                self._coefficients(u, t, hj)
                            self._derivatives(u, g)
                        st = u.set_der(c, u.der_vr, u.n_der, u.der_order, u.du_ptr)
                        if st > 1:
                            raise _Fail(u, "fmi2SetRealInputDerivatives", _STATUS[st], t)
                    st = u.do_step(c, t, hj, 1)
                    if st > 1:
                        raise _Fail(u, "fmi2DoStep", _STATUS[st] if st < 6 else str(st), t)
                    # history shift, newest sample
                    u.g2[:] = u.g1
                    u.g1[:] = u.g0
                    T = u.T
                    T[2] = T[1]
                    T[1] = T[0]
                    T[0] = t0 + (n + r) * h
                    if u.count < _HIST:
                        u.count += 1
                    if u.post_set:
                        take(u.src_cols, out=u.u)
                        st = u.set_real(c, u.in_vr, u.n_in, u.u_ptr)
                        if st > 1:
                            raise _Fail(u, "fmi2SetReal", _STATUS[st], t + hj)
                    if u.n_out:
                        st = u.get_real(c, u.out_vr, u.n_out, u.g0_ptr)
                        if st > 1:
                            raise _Fail(u, "fmi2GetReal", _STATUS[st], t + hj)
                if (n + 1) % stride == 0:
                    self._record(t0 + (n + 1) * h)
                if watch:
                    np.abs(G0, out=w_abs)
                    np.maximum(w_max, w_abs, out=w_max)
                    if (n + 1) % W == 0:
                        self._judge(t0 + (n + 1) * h)
                if bar is not None and n % pstep == 0:
                    bar.update(n)
            n = N
        except FMICallException as exc:  # fmpy's checked wrappers (older fmpy)
            raise _Fail(u, exc.function, _STATUS[exc.status] if 0 <= exc.status < 6
                        else str(exc.status), t0 + n * h) from None
        finally:
            if bar is not None:
                bar.update(n)
        return n


class _Progress:
    """A one-line progress bar on stderr (redrawn at most 10 times a second)."""

    def __init__(self, total, width=30, stream=None):
        self.total, self.width = max(total, 1), width
        self.stream = stream or sys.stderr
        self.t_start = _time.perf_counter()
        self.t_last = -1.0

    def update(self, n):
        now = _time.perf_counter()
        if n < self.total and now - self.t_last < 0.1:
            return
        self.t_last = now
        frac = min(n / self.total, 1.0)
        done = int(frac * self.width)
        el = now - self.t_start
        eta = el / frac - el if frac > 0 else float("nan")
        self.stream.write(f"\r[{'#' * done}{'.' * (self.width - done)}] {100 * frac:5.1f} %"
                          f"  {el:6.1f} s  eta {eta:5.1f} s ")
        self.stream.flush()


def simulate(system: System, step: float | None = None, stop_time: float | None = None,
             start_time: float | None = None, algorithm: str = DEFAULT_ALGORITHM,
             extrapolation: str = DEFAULT_EXTRAPOLATION, evaluation_point=None,
             outputs: list | None = None, output_interval: float | None = None,
             progress: bool = False, out_dir=None, extra: dict | None = None,
             input_derivatives: bool = True) -> Result:
    """Run ``system`` with a :class:`Master`; write the CSV and summary into
    ``out_dir`` if given.  Returns the :class:`Result`."""
    m = Master(system, step=step, start_time=start_time, stop_time=stop_time,
               algorithm=algorithm, extrapolation=extrapolation,
               evaluation_point=evaluation_point, outputs=outputs,
               output_interval=output_interval, input_derivatives=input_derivatives)
    res = m.run(progress=progress)
    if out_dir is not None:
        res.write(out_dir, extra=extra)
    return res
