"""Fixed-step co-simulation master on fmpy's ``FMU2Slave``.

:class:`Master` runs a :class:`~orchestrator.system.System` (any FMI 2.0
co-simulation FMUs, Real connections) on the integer grid
``t_n = t0 + n h`` (never a running sum).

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
    reported in ``info["algebraic_loops"]``.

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
step) into a preallocated array.  A recorded output with direct
feedthrough is consistent with the inputs at the recording time
(``consistent_outputs``, default): an FMU that was read before all its
sources had stepped (Jacobi; in Gauss-Seidel the Suspension, whose tie-rod
forces depend on the tire forces and the column torque that come later
in the order)
gets the newest samples as inputs at the recording point and is read again,
in the order of the direct outputs' graph (within an algebraic loop only
approximately: its members are read against each other's values as read),
and only where a recorded output needs it.  Record only: the dynamics are
untouched for FMUs whose fmi2SetReal and fmi2GetReal have no side effects
(ours; an FMU that iterates events or warm-starts a solver on a get may
differ).  ``consistent_outputs=False`` records the values as read after
doStep, as libcosim's observers do.
:meth:`Result.write` writes the CSV in the
FMI cross-check form (first column ``"time"``, then ``"instance.variable"``)
and ``summary.json``, both atomically (temporary file + ``os.replace``).
When an FMU call fails (status discard, error or fatal; or an instance that
cannot be created) or a recorded output becomes non-finite, the run stops:
the result keeps the rows recorded so far, ``complete`` is False and
``failure`` names the component, the time, the FMI function, the status and
the FMU's last log messages (captured through fmpy's logger callbacks).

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
import json
import math
import os
import sys
import tempfile
import time as _time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fmus.framework.variables import ANNOTATION_TOOL
from orchestrator.cosim.files import atomic_write_text  # noqa: F401 - re-exported for callers

__all__ = ["Master", "MasterError", "Result", "Failure", "simulate", "ALGORITHMS",
           "EXTRAPOLATIONS", "DEFAULT_ALGORITHM", "DEFAULT_EXTRAPOLATION",
           "held_input_points", "DEFAULT_EVALUATION_POINT", "write_csv",
           "atomic_write_text", "gauss_seidel_order"]

ALGORITHMS = ("jacobi", "gauss-seidel")
EXTRAPOLATIONS = ("none", "linear", "quadratic")
_DEGREE = {"none": 0, "linear": 1, "quadratic": 2}

#: The default scheme: the most accurate combination that stays stable
#: (the README's accuracy table).
DEFAULT_ALGORITHM = "gauss-seidel"
DEFAULT_EXTRAPOLATION = "quadratic"

#: Evaluation point (fraction of the step) of the held inputs of an FMU.
DEFAULT_EVALUATION_POINT = 0.5
# An FMU states where a held input should be sampled with a tool annotation
# (ANNOTATION_TOOL, "shimmy-cosim"; fmus.framework.variables.Var.evaluation_point),
# read by held_input_points():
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


class MasterError(ValueError):
    """The system or the run options cannot be run (a configuration error,
    raised before any FMU is stepped)."""


@dataclass
class Failure:
    """Why a run stopped early."""

    component: str
    time: float
    function: str
    status: str
    message: str
    log: list = field(default_factory=list)

    def __str__(self):
        text = f"{self.component} failed in {self.function} at t = {self.time:.9g} s " \
               f"(status {self.status})"
        if self.message:
            text += f": {self.message}"
        return text

    def as_dict(self):
        return {"component": self.component, "time": self.time, "function": self.function,
                "status": self.status, "message": self.message, "log": list(self.log)}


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


@dataclass
class Result:
    """Recorded outputs of a run.

    Attributes
    ----------
    time : ndarray
        Recorded times [s].
    columns : list of str
        ``instance.variable`` of each recorded output.
    data : ndarray, shape (len(time), len(columns))
    complete : bool
        False when the run stopped early (see ``failure``).
    failure : Failure or None
    info : dict
        Scheme, step, order, wall time, ... (the content of summary.json).
    """

    time: np.ndarray
    columns: list
    data: np.ndarray
    complete: bool
    failure: Failure | None
    info: dict

    def __getitem__(self, name):
        return self.data[:, self.columns.index(name)]

    @property
    def values(self):
        """``instance.variable`` -> recorded array."""
        return {c: self.data[:, j] for j, c in enumerate(self.columns)}

    def summary(self, extra=None):
        s = dict(self.info)
        s.update({"complete": self.complete,
                  "failure": self.failure.as_dict() if self.failure else None,
                  "rows": int(len(self.time)), "columns": list(self.columns),
                  "end_time": float(self.time[-1]) if len(self.time) else None})
        if extra:
            s.update(extra)
        return s

    def write(self, out_dir, extra=None, csv_name="results.csv",
              summary_name="summary.json"):
        """Write the CSV and ``summary.json`` into ``out_dir`` (atomically);
        returns ``{"csv": path, "summary": path}``."""
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        csv_path = out_dir / csv_name
        write_csv(csv_path, self.time, self.columns, self.data)
        summ = self.summary(extra)
        summ["csv"] = str(csv_path)
        summ_path = out_dir / summary_name
        from orchestrator.cosim.files import jsonable
        atomic_write_text(summ_path, json.dumps(jsonable(summ), indent=2, allow_nan=False)
                          + "\n")
        return {"csv": str(csv_path), "summary": str(summ_path)}


def write_csv(path, t, columns, data):
    """CSV in the FMI cross-check form: ``"time","inst.var",...`` then one
    row per time, ``%.17g`` (round-trip exact); written atomically."""
    header = ",".join(['"time"'] + [f'"{c}"' for c in columns])
    fmt = ",".join(["%.17g"] * (1 + len(columns)))
    table = np.column_stack([np.asarray(t, float),
                             np.asarray(data, float).reshape(len(t), len(columns))])
    lines = [header]
    lines.extend(fmt % tuple(row) for row in table.tolist())
    return atomic_write_text(path, "\n".join(lines) + "\n")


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


def gauss_seidel_order(names, edges):
    """Topological order of ``names`` on the direct edges ``(a, b)``
    (``a`` before ``b``), ties in the given order.  Returns ``(order,
    loops)``: members of cycles are appended in the given order and listed
    in ``loops``."""
    preds = {n: set() for n in names}
    for a, b in edges:
        if a != b:
            preds[b].add(a)
    order, placed = [], set()
    while len(order) < len(names):
        for n in names:
            if n not in placed and preds[n] <= placed:
                order.append(n)
                placed.add(n)
                break
        else:
            break
    loops = [n for n in names if n not in placed]
    return order + loops, loops


def held_input_points(folder, md):
    """Input name -> evaluation point from the ``shimmy-cosim``
    (``ANNOTATION_TOOL``) ``HeldInput`` annotations in
    ``folder/modelDescription.xml`` (``md``: its fmpy model description).
    Raises :class:`MasterError` naming the FMU, variable and
    value for one that is not a number in [0, 1] or not on a Real input."""
    from xml.etree import ElementTree as ET

    path = os.path.join(folder, "modelDescription.xml")
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise MasterError(f"{md.modelName}: cannot read {path}: {exc}") from None
    vars_ = {v.name: v for v in md.modelVariables}
    points = {}
    for sv in root.iter("ScalarVariable"):
        for tool in sv.findall("Annotations/Tool"):
            held = tool.find("HeldInput") if tool.get("name") == ANNOTATION_TOOL else None
            if held is None:
                continue
            name, text = sv.get("name"), held.get("evaluationPoint")
            try:
                theta = float(text)
            except (TypeError, ValueError):
                theta = math.nan
            v = vars_.get(name)
            if not 0.0 <= theta <= 1.0 or v is None or v.causality != "input" \
                    or v.type != "Real":
                raise MasterError(f"{md.modelName}: annotation HeldInput evaluationPoint="
                                  f"{text!r} on {name!r}: allowed a number in 0..1 on a "
                                  "Real input")
            points[name] = theta
    return points


def _evaluation_point(spec, u, name):
    """Evaluation point of input ``name`` of unit ``u`` (see Master)."""
    model = u.held_points.get(name, DEFAULT_EVALUATION_POINT)
    if spec is None:
        return model
    if isinstance(spec, dict):
        for key in (f"{u.name}.{name}", u.name):
            if key in spec:
                return spec[key]
        return model
    return spec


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
    """One FMU instance and its slices of the master's arrays."""

    __slots__ = ("name", "comp", "md", "path", "fmu", "vars", "log", "callbacks",
                 "out_names", "in_names", "in_src", "dft", "ratio", "theta", "g0", "g1",
                 "g2", "T", "count", "u", "u_ptr", "g0_ptr", "in_vr", "out_vr", "n_in",
                 "n_out", "set_real", "get_real", "do_step", "c", "W", "idx3", "tmp", "tmp_flat",
                 "tmp_rows",
                 "groups", "held_points",
                 "src_cols", "post_set", "skip_pre", "col0", "instantiated",
                 "interp", "Wd", "du", "du_ptr", "der_vr", "der_order", "n_der", "set_der",
                 "rf_ptr", "rf_u", "rf_uptr", "rf_names",
                 "tmp_d")

    def __init__(self, comp, md, path, held_points):
        self.name = comp.name
        self.comp = comp
        self.md = md
        self.path = path
        self.fmu = None
        self.instantiated = False
        self.vars = {v.name: v for v in md.modelVariables}
        self.log = deque(maxlen=50)
        self.ratio = int(comp.step_ratio)
        self.interp = False
        self.n_der = 0
        self.held_points = held_points  # input -> evaluation point (annotations)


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
    """

    def __init__(self, system, step=None, start_time=None, stop_time=None,
                 algorithm=DEFAULT_ALGORITHM, extrapolation=DEFAULT_EXTRAPOLATION,
                 evaluation_point=None, outputs=None, output_interval=None, unzip_dir=None,
                 order=None, input_derivatives=True, consistent_outputs=True):
        import fmpy

        order_arg = order
        exp = system.experiment
        self.system = system
        self.h = float(exp.step if step is None else step)
        self.t0 = float(exp.start if start_time is None else start_time)
        t_end = float(exp.stop if stop_time is None else stop_time)
        if not (math.isfinite(self.h) and self.h > 0):
            raise MasterError(f"step = {self.h!r} s: allowed > 0")
        if not (math.isfinite(self.t0) and math.isfinite(t_end)):
            raise MasterError(f"start/stop time {self.t0!r}/{t_end!r} s: allowed finite")
        if algorithm not in ALGORITHMS:
            raise MasterError(f"algorithm = {algorithm!r}: allowed {', '.join(ALGORITHMS)}")
        if extrapolation not in EXTRAPOLATIONS:
            raise MasterError(f"extrapolation = {extrapolation!r}: allowed "
                              f"{', '.join(EXTRAPOLATIONS)}")
        self.algorithm, self.extrapolation = algorithm, extrapolation
        self.degree = _DEGREE[extrapolation]
        n = (t_end - self.t0) / self.h
        self.n_steps = int(round(n))
        if self.n_steps < 1 or abs(n - self.n_steps) > 1e-6 * max(1.0, n):
            raise MasterError(f"stop_time - start_time = {t_end - self.t0!r} s must be a "
                              f"positive multiple of the step {self.h!r} s")
        self.t_end = self.t0 + self.n_steps * self.h

        # -- model descriptions, extraction (once per FMU file)
        self._own_dir = unzip_dir is None
        self._unzip_root = unzip_dir or tempfile.mkdtemp(prefix="shimmy-master-")
        extracted = {}
        self.units = []
        names = set()
        for comp in system.components:
            if comp.name in names:
                raise MasterError(f"duplicate component name {comp.name!r}")
            names.add(comp.name)
            src = os.path.abspath(os.fspath(comp.source))
            if src not in extracted:
                if not os.path.exists(src):
                    raise MasterError(f"component {comp.name!r}: FMU {src!r} not found")
                try:
                    md = fmpy.read_model_description(src)
                except Exception as exc:  # noqa: BLE001 - garbled FMU
                    raise MasterError(f"component {comp.name!r}: cannot read {src!r}: "
                                      f"{exc}") from None
                if md.coSimulation is None:
                    raise MasterError(f"component {comp.name!r}: {src!r} is not a "
                                      "co-simulation FMU")
                if os.path.isdir(src):
                    folder = src
                else:
                    folder = fmpy.extract(src, os.path.join(self._unzip_root,
                                                            f"fmu{len(extracted)}"))
                extracted[src] = (md, folder, held_input_points(folder, md))
            md, folder, points = extracted[src]
            if not (isinstance(comp.step_ratio, (int, np.integer)) and comp.step_ratio >= 1):
                raise MasterError(f"component {comp.name!r}: step_ratio = "
                                  f"{comp.step_ratio!r}: allowed integer >= 1")
            unit = _Unit(comp, md, folder, points)
            for pname in comp.parameters:
                v = unit.vars.get(pname)
                if v is None or v.causality not in ("parameter", "input",
                                                    "calculatedParameter") \
                        and v.variability != "constant":
                    raise MasterError(f"component {comp.name!r}: {pname!r} is not a "
                                      "parameter or input of "
                                      f"{md.modelName}")
            self.units.append(unit)
        self.by_name = {u.name: u for u in self.units}
        ratios = [u.ratio for u in self.units]
        self.lcm = 1
        for r in ratios:
            self.lcm = self.lcm * r // math.gcd(self.lcm, r)
        if self.n_steps % self.lcm:
            raise MasterError(f"the run ({self.n_steps} steps) must be a multiple of every "
                              f"macro step (step_ratio least common multiple {self.lcm})")

        # -- connections
        inputs = {u.name: [] for u in self.units}
        srcs = {u.name: [] for u in self.units}
        seen = set()
        for con in system.connections:
            for inst, var, caus in ((con.start, con.start_var, "output"),
                                    (con.end, con.end_var, "input")):
                if inst not in self.by_name:
                    raise MasterError(f"connection {con}: unknown component {inst!r}")
                v = self.by_name[inst].vars.get(var)
                if v is None:
                    raise MasterError(f"connection {con}: {inst} has no variable {var!r}")
                if v.causality != caus:
                    raise MasterError(f"connection {con}: {inst}.{var} is a {v.causality}, "
                                      f"not an {caus}")
                if v.type != "Real":
                    raise MasterError(f"connection {con}: {inst}.{var} is {v.type}; the "
                                      "master couples Real variables only")
            if (con.end, con.end_var) in seen:
                raise MasterError(f"connection {con}: input {con.end}.{con.end_var} is "
                                  "driven twice")
            seen.add((con.end, con.end_var))
            inputs[con.end].append(con.end_var)
            srcs[con.end].append((con.start, con.start_var))

        # -- outputs gathered per unit: connected ones, then recorded ones
        if outputs is None:
            record = [f"{u.name}.{v.name}" for u in self.units for v in u.md.modelVariables
                      if v.causality == "output" and v.type == "Real"]
        else:
            record = list(outputs)
        gathered = {u.name: [] for u in self.units}
        for con in system.connections:
            if con.start_var not in gathered[con.start]:
                gathered[con.start].append(con.start_var)
        for full in record:
            inst, _, var = full.partition(".")
            u = self.by_name.get(inst)
            v = u.vars.get(var) if u else None
            if v is None or v.type != "Real":
                raise MasterError(f"output {full!r}: no Real variable {var!r} in component "
                                  f"{inst!r}")
            if var not in gathered[inst]:
                gathered[inst].append(var)
        self.columns = record

        # -- global arrays: G (history x outputs), U (inputs)
        col = 0
        for u in self.units:
            u.out_names = gathered[u.name]
            u.n_out = len(u.out_names)
            u.col0 = col
            col += u.n_out
        self.nG = col
        self.G = np.zeros((_HIST, max(self.nG, 1)))
        self.g = self.G.reshape(-1)
        colof = {(u.name, n): u.col0 + i for u in self.units for i, n in enumerate(u.out_names)}
        self.rec_cols = np.array([colof[tuple(c.split(".", 1))] for c in record], dtype=np.intp)
        self.U = np.zeros(max(sum(len(v) for v in inputs.values()), 1))
        off = 0
        dptr = ctypes.POINTER(ctypes.c_double)
        for u in self.units:
            a, b = u.col0, u.col0 + u.n_out
            u.g0, u.g1, u.g2 = self.G[0, a:b], self.G[1, a:b], self.G[2, a:b]
            u.g0_ptr = u.g0.ctypes.data_as(dptr)
            u.in_names = inputs[u.name]
            u.in_src = srcs[u.name]
            u.n_in = len(u.in_names)
            u.u = self.U[off:off + u.n_in]
            u.u_ptr = u.u.ctypes.data_as(dptr)
            off += u.n_in
            vr_t = ctypes.c_uint * max(u.n_in, 1)
            u.in_vr = vr_t(*[u.vars[n].valueReference for n in u.in_names])
            vr_t = ctypes.c_uint * max(u.n_out, 1)
            u.out_vr = vr_t(*[u.vars[n].valueReference for n in u.out_names])
            u.src_cols = np.array([colof[s] for s in u.in_src], dtype=np.intp)
            # evaluation point of each input: "instance.variable", then the
            # instance, then the FMU's HeldInput annotation, then the default
            u.interp = bool(input_derivatives and self.degree >= 1 and u.n_in
                            and getattr(u.md.coSimulation, "canInterpolateInputs", False))
            u.theta = []
            for name in u.in_names:
                if u.interp:
                    if isinstance(evaluation_point, dict) and any(
                            k in evaluation_point for k in (f"{u.name}.{name}", u.name)):
                        raise MasterError(
                            f"evaluation point of {u.name}.{name}: {u.md.modelName} "
                            "interpolates its inputs (canInterpolateInputs); they are set at "
                            "the step start with their derivatives (input_derivatives=False "
                            "to hold them instead)")
                    u.theta.append(0.0)
                    continue
                theta = _evaluation_point(evaluation_point, u, name)
                if not (isinstance(theta, (int, float)) and 0.0 <= theta <= 1.0):
                    raise MasterError(f"evaluation point of {u.name}.{name} = {theta!r}: "
                                      "allowed 0..1")
                u.theta.append(float(theta))
            if u.interp:
                # derivatives of orders 1..degree of every input, one call
                u.n_der = self.degree * u.n_in
                u.Wd = np.zeros((self.degree, _HIST, u.n_in))
                u.tmp_d = np.zeros((_HIST, u.n_in))
                u.du = np.zeros(u.n_der)
                u.du_ptr = u.du.ctypes.data_as(dptr)
                u.der_vr = (ctypes.c_uint * u.n_der)(*(list(u.in_vr[:u.n_in]) * self.degree))
                u.der_order = (ctypes.c_int * u.n_der)(
                    *[d + 1 for d in range(self.degree) for _ in range(u.n_in)])
            # inputs grouped by (source unit, evaluation point)
            groups = {}
            for i, (s, _) in enumerate(u.in_src):
                groups.setdefault((s, u.theta[i]), []).append(i)
            u.groups = [(self.by_name[s], th, np.array(rows, dtype=np.intp),
                         u.src_cols[np.array(rows, dtype=np.intp)])
                        for (s, th), rows in groups.items()]
            nGc = self.G.shape[1]
            u.idx3 = np.concatenate([k * nGc + u.src_cols for k in range(_HIST)]) \
                .astype(np.intp)
            u.W = np.zeros((_HIST, u.n_in))
            u.tmp = np.zeros((_HIST, u.n_in))
            u.tmp_flat = u.tmp.reshape(-1)
            u.tmp_rows = tuple(u.tmp)
            u.T = [None] * _HIST
            u.count = 0

        # -- feedthrough graph
        connected_out = {u.name: set() for u in self.units}
        for con in system.connections:
            connected_out[con.start].add(con.start_var)
        deps = {}
        for u in self.units:
            d = {}
            for o in u.md.outputs:
                d[o.variable.name] = {x.name for x in (o.dependencies or [])} \
                    if o.dependencies is not None else None  # None: depends on all
            deps[u.name] = d
        edges = []
        for u in self.units:
            direct_inputs = set()
            for o in connected_out[u.name]:
                dd = deps[u.name].get(o, set())
                direct_inputs |= set(u.in_names) if dd is None else dd
            u.dft = bool(direct_inputs & set(u.in_names))
            for name, (s, _) in zip(u.in_names, u.in_src):
                if name in direct_inputs:
                    edges.append((s, u.name))
        order, loops = gauss_seidel_order([u.name for u in self.units], edges)
        if order_override := order_arg:
            if sorted(order_override) != sorted(order):
                raise MasterError(f"order {order_override!r}: must list every component once")
            order = list(order_override)
        self.loops = loops
        self.order = [self.by_name[n] for n in order] if algorithm == "gauss-seidel" \
            else list(self.units)
        pos = {u.name: i for i, u in enumerate(self.order)}
        for u in self.units:
            gs = algorithm == "gauss-seidel"
            u.post_set = gs and u.dft and u.n_in > 0
            # theta = 0 and every source stepped before: the pre-step values
            # are the samples at t_n, which the post-step set already gave it.
            u.skip_pre = (u.post_set and not any(u.theta) and self.lcm == 1
                          and all(pos[s] < pos[u.name] for s, _ in u.in_src))

        # -- consistent recording.  An output with direct feedthrough read
        # after doStep reflects the inputs set before the step, not those at
        # the recording time (Jacobi; Gauss-Seidel with a source later in
        # the order, or without the post-step set because no connected
        # output needs it).  At a recording point such an FMU gets the newest
        # samples as inputs and its outputs are read again, into a copy of
        # the exchange row: record only, the dynamics are not touched (the
        # next step sets its own inputs before doStep; a skip_pre unit, which
        # does not, gets its post-step inputs back in _record).  Only what a
        # recorded direct output needs, in the order of the graph of direct
        # outputs, so a refreshed output is read after those it depends on.
        self.refresh = []
        self.G_rec = np.zeros(max(self.nG, 1))
        direct = {}  # unit -> its gathered outputs that depend on a connected input
        for u in self.units:
            connected = set(u.in_names)
            direct[u.name] = {o for o in u.out_names
                              if u.n_in and (deps[u.name].get(o, set()) is None
                                             or deps[u.name].get(o, set()) & connected)}

        def direct_sources(u, o):
            """(source, var) of the connected inputs output o of u depends on."""
            d = deps[u.name].get(o, set())
            return [sv for name, sv in zip(u.in_names, u.in_src) if d is None or name in d]

        # the direct outputs a recorded direct output depends on, transitively
        needed = {(inst, var) for inst, var in (c.split(".", 1) for c in record)
                  if var in direct[inst]}
        todo = list(needed)
        while todo:
            inst, var = todo.pop()
            for src, v in direct_sources(self.by_name[inst], var):
                if v in direct[src] and (src, v) not in needed:
                    needed.add((src, v))
                    todo.append((src, v))
        edges = sorted({(src, inst) for inst, var in needed
                        for src, v in direct_sources(self.by_name[inst], var)
                        if (src, v) in needed})
        refresh_order, _ = gauss_seidel_order([u.name for u in self.units], edges)
        changed = set()
        for name in refresh_order:
            u = self.by_name[name]
            mine = {var for inst, var in needed if inst == name}
            if not (consistent_outputs and mine):
                continue
            # read at t_n+1 with every input newest: a post-step set after all
            # its sources stepped, at a single rate (with step ratios the set
            # came at the start of its macro step)
            as_read = (u.post_set and u.ratio == 1
                       and all(pos[s] < pos[name] and self.by_name[s].ratio == 1
                               for s, _ in u.in_src))
            if as_read and not any(sv in changed for o in mine
                                   for sv in direct_sources(u, o)):
                continue
            changed |= {(name, o) for o in direct[name]}
            u.rf_ptr = self.G_rec[u.col0:u.col0 + u.n_out].ctypes.data_as(dptr)
            u.rf_u = np.zeros(u.n_in)
            u.rf_uptr = u.rf_u.ctypes.data_as(dptr)
            u.rf_names = sorted(mine)
            self.refresh.append(u)

        # -- recording
        macro = self.lcm * self.h
        oi = macro if output_interval is None else float(output_interval)
        k = oi / self.h
        self.stride = int(round(k))
        if not (math.isfinite(k) and self.stride >= 1 and abs(k - self.stride) < 1e-6 * k
                and self.stride % self.lcm == 0):
            raise MasterError(f"output_interval = {oi!r} s: allowed a positive multiple of "
                              f"the macro step {macro!r} s")
        self.output_interval = self.stride * self.h
        n_rows = self.n_steps // self.stride + 1
        self.rec_t = np.zeros(n_rows)
        self.rec = np.zeros((n_rows, len(record)))
        self.rows = 0
        self._closed = False
        self._wall = 0.0

    # ------------------------------------------------------------ public
    @property
    def info(self):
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

    def run(self, progress=False):
        """Initialize and run to the stop time; returns a :class:`Result`
        (``complete`` False with ``failure`` when an FMU failed)."""
        t_wall = _time.perf_counter()
        failure = None
        n_done = 0
        try:
            self._initialize()
            n_done = self._loop(progress)
        except _Fail as f:
            log = list(f.unit.log) if f.unit is not None else []
            msg = f.message or _pick_message(log)
            if f.unit is not None and f.unit.n_in and f.function.startswith("fmi2SetReal"):
                sent = f.unit.rf_u if f.function.endswith("(recording)") else f.unit.u
                bad = [f"{name} = {x!r} from {src}.{var}" for name, x, (src, var)
                       in zip(f.unit.in_names, sent.tolist(), f.unit.in_src)
                       if not math.isfinite(x)]
                if bad:
                    msg += f" (non-finite coupling input {', '.join(bad[:3])})"
            failure = Failure(f.unit.name if f.unit is not None else "?", f.t, f.function,
                              f.status, msg, log)
        finally:
            self._wall = _time.perf_counter() - t_wall
            if progress:
                sys.stderr.write("\n")
            self.close()
        info = self.info
        info["steps_done"] = n_done
        info["real_time_factor"] = (n_done * self.h / self._wall) if self._wall > 0 else None
        r = self.rows
        return Result(self.rec_t[:r].copy(), list(self.columns), self.rec[:r].copy(),
                      failure is None, failure, info)

    def close(self):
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
            import shutil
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
                          modelIdentifier=u.md.coSimulation.modelIdentifier,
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
        v = u.vars[name]
        vr = [v.valueReference]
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
        for u in self.units:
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

    def _get(self, u, t):
        if u.n_out:
            _check(u.get_real(u.c, u.out_vr, u.n_out, u.g0_ptr), u, "fmi2GetReal", t)

    def _record(self, t):
        row = self.rec[self.rows]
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
        n = 0
        u = None
        try:
            for n in range(N):
                t = t0 + n * h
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


def simulate(system, step=None, stop_time=None, start_time=None, algorithm=DEFAULT_ALGORITHM,
             extrapolation=DEFAULT_EXTRAPOLATION, evaluation_point=None, outputs=None,
             output_interval=None, progress=False, out_dir=None, extra=None,
             input_derivatives=True):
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
